"""Report figures of a recording (matplotlib, Agg backend; no display needed): the pressure
report (p1/p2 over the mesh cycle, cycles overlaid, over time, and the drive speed) and the
drive figure (outlet pressure, speed, torque and flow over time from the delivery topic).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from igp_sim.recording.analysis import CycleTable, summarize
from igp_sim.recording.dataset import PumpRecording
from igp_sim.recording.delivery import DeliveryTable, summarize_delivery

__all__ = ['plot_delivery', 'plot_recording']

_MAX_OVERLAID_CYCLES = 150
_MAX_TIME_POINTS = 4000
_MAX_RAW_CYCLES = 40
_MPA = 1e-6


def _envelope(t: np.ndarray, y: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Min/max decimation so a long trace keeps its peaks with few points."""
    n = len(t)
    if n <= points:
        return t, y
    bins = points // 2
    edges = np.linspace(0, n, bins + 1).astype(np.int64)
    edges = np.unique(edges[edges < n])
    with np.errstate(invalid='ignore'):
        lo = np.fmin.reduceat(y, edges)
        hi = np.fmax.reduceat(y, edges)
    tt = t[edges]
    return np.repeat(tt, 2), np.column_stack([lo, hi]).ravel()


def _speed_on_sim_time(recording: PumpRecording) -> tuple[np.ndarray, np.ndarray] | None:
    """The ``speed`` topic on the simulation time axis (through the pressure messages)."""
    speed = recording.scalars.get('speed')
    block = recording.pressure
    if speed is None or block is None or len(speed.value) == 0 or len(block) == 0:
        return None
    last_index = np.cumsum(block.message_samples) - 1
    t_last = block.column('t')[last_index]
    order = np.argsort(block.message_log_time, kind='stable')
    sim = np.interp(speed.log_time, block.message_log_time[order], t_last[order])
    return sim, speed.value


def plot_recording(recording: PumpRecording, table: CycleTable, output: str | Path,
                   title: str | None = None, samples: slice | None = None) -> Path:
    """Write the figure to ``output`` (format from the suffix: png, pdf, svg); return the path.

    ``samples`` restricts the figure to that range of the pressure samples (the part ``table``
    was computed for; its ``first`` indices count from the start of the whole block).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    block = recording.pressure
    if block is None or len(block) == 0:
        raise ValueError('no pressure samples to plot')
    samples = samples or slice(0, len(block))
    offset = samples.start or 0
    t = block.column('t')[samples]
    angle = block.column('angle')[samples]
    p1, p2 = block.column('p1')[samples], block.column('p2')[samples]
    cycle_angle = table.cycle_angle
    summary = summarize(table)

    fig = plt.figure(figsize=(11.69, 8.27), layout='constrained')  # A4 landscape
    grid = fig.add_gridspec(3, 2, height_ratios=(1.25, 1.0, 0.7), width_ratios=(1.6, 1.0))
    ax_cycle = fig.add_subplot(grid[0, 0])
    ax_text = fig.add_subplot(grid[0, 1])
    ax_time = fig.add_subplot(grid[1, :])
    ax_speed = fig.add_subplot(grid[2, :], sharex=ax_time)

    # p1/p2 over the drive angle within the mesh cycle, complete cycles overlaid.
    complete = np.flatnonzero(table.complete)
    chosen = complete if len(complete) else np.arange(len(table))
    if len(chosen) > _MAX_OVERLAID_CYCLES:
        chosen = chosen[np.linspace(0, len(chosen) - 1, _MAX_OVERLAID_CYCLES).astype(int)]
    phase_deg = np.degrees(np.mod(angle, cycle_angle))
    alpha = max(0.05, min(0.6, 8.0 / max(1, len(chosen))))
    for name, p, color in (('p1', p1, 'C0'), ('p2', p2, 'C3')):
        for i in chosen:
            begin = int(table.first[i]) - offset
            part = slice(begin, begin + int(table.samples[i]))
            ax_cycle.plot(phase_deg[part], p[part] * _MPA, color=color, lw=0.6, alpha=alpha)
        ax_cycle.plot([], [], color=color, label=f'{name} ({len(chosen)} cycles overlaid)')
        peak_phase = summary[f'{name}_max_phase_mean']
        if peak_phase is not None:
            ax_cycle.axvline(math.degrees(peak_phase), color=color, ls=':', lw=0.8)
    ax_cycle.set_xlim(0, math.degrees(cycle_angle))
    ax_cycle.set_xlabel('drive angle within mesh cycle [deg]')
    ax_cycle.set_ylabel('trapped-oil pressure (gauge) [MPa]')
    ax_cycle.set_title(f'Pressure over one mesh cycle (360/{table.teeth_pinion} = '
                       f'{math.degrees(cycle_angle):.2f} deg)')
    ax_cycle.grid(True, alpha=0.3)
    ax_cycle.legend(loc='best', fontsize='small')

    # Summary text.
    ax_text.axis('off')

    def fmt(stats: dict, scale: float = _MPA, unit: str = 'MPa') -> str:
        if stats['mean'] is None:
            return 'n/a'
        return (f'{stats["mean"] * scale:.3f} {unit} (min {stats["min"] * scale:.3f}, '
                f'max {stats["max"] * scale:.3f})')

    def phase(value: float | None) -> str:
        return 'n/a' if value is None else f'{math.degrees(value):.2f} deg'

    lines = [
        f'files: {", ".join(p.name for p in recording.files)[:60]}',
        f'pressure topic: {block.topic}',
        f'teeth (pinion): {table.teeth_pinion}',
        f'cycles: {summary["cycles"]} ({summary["complete_cycles"]} complete)',
        f'time: {t[0]:.4f} .. {t[-1]:.4f} s, {len(t)} samples',
        f'speed: {fmt(summary["speed"], 1.0, "rad/s")}',
        f'p1 peak: {fmt(summary["p1_max"])}',
        f'   at {phase(summary["p1_max_phase_mean"])} into the cycle',
        f'p1 min: {fmt(summary["p1_min"])}',
        f'p2 peak: {fmt(summary["p2_max"])}',
        f'   at {phase(summary["p2_max_phase_mean"])} into the cycle',
        f'p2 min: {fmt(summary["p2_min"])}',
    ]
    if summary['gaps'] or recording.lost_messages:
        lines.append(f'gaps: {summary["gaps"]}, lost messages: {recording.lost_messages}')
    for problem in recording.problems:
        lines.append(f'WARNING: {problem.path.name} broken at byte {problem.offset}')
    ax_text.text(0.0, 1.0, '\n'.join(lines), va='top', ha='left', family='monospace',
                 fontsize=8, transform=ax_text.transAxes)

    # Over time: the raw trace when it is short, else the per-cycle peak and minimum.
    t0 = float(t[0])
    mid = 0.5 * (table.t_start + table.t_end) - t0
    if len(table) <= _MAX_RAW_CYCLES:
        for name, p, color in (('p1', p1, 'C0'), ('p2', p2, 'C3')):
            tt, yy = _envelope(t - t0, p * _MPA, _MAX_TIME_POINTS)
            ax_time.plot(tt, yy, color=color, lw=0.7, label=name)
        ax_time.set_title('Trapped-oil pressures over time')
    else:
        use = table.complete if table.complete.any() else np.ones(len(table), dtype=bool)
        for name, color in (('p1', 'C0'), ('p2', 'C3')):
            ax_time.plot(mid[use], getattr(table, f'{name}_max')[use] * _MPA, color=color,
                         lw=0.9, label=f'{name} peak')
            ax_time.plot(mid[use], getattr(table, f'{name}_min')[use] * _MPA, color=color,
                         lw=0.9, ls='--', label=f'{name} minimum')
        ax_time.set_title('Trapped-oil pressures over time: peak and minimum of every mesh '
                          'cycle')
    ax_time.set_ylabel('pressure (gauge) [MPa]')
    ax_time.grid(True, alpha=0.3)
    ax_time.legend(loc='upper right', fontsize='small', ncol=2)
    plt.setp(ax_time.get_xticklabels(), visible=False)

    # Speed: per cycle from the drive angle, and the commanded speed topic if recorded.
    good = np.isfinite(table.speed)
    ax_speed.plot(mid[good], table.speed[good], '.', ms=2, color='k',
                  label='per mesh cycle (from drive angle)')
    commanded = _speed_on_sim_time(recording)
    if commanded is not None:
        times = np.append(commanded[0], max(float(t[-1]), float(commanded[0][-1]))) - t0
        values = np.append(commanded[1], commanded[1][-1])  # hold the last value to the end
        ax_speed.step(times, values, where='post', color='C2', lw=1.0,
                      label=f'{recording.scalars["speed"].topic} (commanded)')
    if good.any():
        low, high = float(table.speed[good].min()), float(table.speed[good].max())
        centre, span = 0.5 * (low + high), max(high - low, 0.02 * abs(0.5 * (low + high)), 1.0)
        ax_speed.set_ylim(centre - 0.6 * span, centre + 0.6 * span)
    ax_speed.ticklabel_format(axis='y', useOffset=False)
    ax_speed.set_xlabel(f'time since the first sample [s] (t0 = {t0:.6f} s)')
    ax_speed.set_ylabel('speed [rad/s]')
    ax_speed.grid(True, alpha=0.3)
    ax_speed.legend(loc='upper right', fontsize='small')
    rpm = ax_speed.secondary_yaxis('right', functions=(lambda w: w * 30 / math.pi,
                                                        lambda n: n * math.pi / 30))
    rpm.set_ylabel('[rpm]')
    rpm.ticklabel_format(axis='y', useOffset=False)

    fig.suptitle(title or f'Trapped-oil pressure: {recording.files[0].name}')
    output = Path(output)
    fig.savefig(output, dpi=150)
    plt.close(fig)
    return output


def _drive_speed(t: np.ndarray, angle: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """The shaft speed from the drive angle, averaged over ``points`` bins of the samples."""
    theta = np.unwrap(angle)
    edges = np.unique(np.linspace(0, len(t) - 1, min(points, len(t) - 1) + 1).astype(np.int64))
    a, b = edges[:-1], edges[1:]
    with np.errstate(invalid='ignore', divide='ignore'):
        speed = (theta[b] - theta[a]) / (t[b] - t[a])
    return 0.5 * (t[a] + t[b]), speed


def plot_delivery(recording: PumpRecording, table: DeliveryTable, output: str | Path,
                  title: str | None = None) -> Path:
    """The drive figure: outlet pressure, speed (from the drive angle, and the ``speed``
    topic), shaft torque and delivered flow over time, each the mean of every mesh cycle with
    its minimum-maximum band; written to ``output`` (format from the suffix). The recording
    must have been loaded with its samples (not ``index_only``).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    block = recording.delivery
    if block is None or len(block) < 2 or not len(table):
        raise ValueError('no delivery samples to plot')
    t = block.column('t')
    t0 = float(t[0])
    summary = summarize_delivery(table)
    mid = 0.5 * (table.t_start + table.t_end) - t0

    fig, (ax_p, ax_w, ax_m, ax_q) = plt.subplots(
        4, 1, sharex=True, figsize=(8.27, 9.0), layout='constrained',
        height_ratios=(1.2, 0.8, 1.0, 1.0))
    ax_p.plot(*_envelope(t - t0, block.column('outlet_pressure') * _MPA, _MAX_TIME_POINTS),
              color='C3', lw=0.8, label='outlet_pressure')
    ax_p.set_ylabel('outlet pressure\n(gauge) [MPa]')
    ax_p.legend(loc='best', fontsize='small')

    times, speed = _drive_speed(t, block.column('angle'), _MAX_TIME_POINTS // 4)
    ax_w.plot(times - t0, speed, color='k', lw=0.8, label='from the drive angle')
    commanded = _speed_on_sim_time(recording)
    if commanded is not None:
        ax_w.step(commanded[0] - t0, commanded[1], where='post', color='C2', lw=0.8,
                  label=f'{recording.scalars["speed"].topic} (commanded)')
    ax_w.set_ylabel('speed [rad/s]')
    ax_w.legend(loc='best', fontsize='small')

    for ax, name, scale, unit, color in ((ax_m, 'torque', 1.0, 'N m', 'C0'),
                                         (ax_q, 'flow', 6e4, 'L/min', 'C1')):
        low, high = getattr(table, f'{name}_min'), getattr(table, f'{name}_max')
        ax.fill_between(mid, low * scale, high * scale, color=color, alpha=0.25, lw=0,
                        label='min .. max of each mesh cycle')
        ax.plot(mid, getattr(table, f'{name}_mean') * scale, color=color, lw=0.9,
                label='mean of each mesh cycle')
        ripple = summary[f'{name}_ripple']['mean']
        ripple_text = '' if ripple is None else f', ripple {ripple:.3f} (peak to peak / mean)'
        ax.set_title(f'{name}: mean {summary[f"mean_{name}"] * scale:.4g} {unit}{ripple_text}',
                     fontsize='small')
        ax.set_ylabel(f'{name} [{unit}]')
        ax.legend(loc='best', fontsize='small')
    for ax in (ax_p, ax_w, ax_m, ax_q):
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis='y', useOffset=False)
    ax_q.set_xlabel(f'time since the first sample [s] (t0 = {t0:.6f} s)')
    fig.suptitle(title or f'Drive: {recording.files[0].name} ({block.topic})')
    output = Path(output)
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output
