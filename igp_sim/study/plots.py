"""Figures of a study and a short Markdown report (``igp-sim sweep --plot DIR``).

- 2 varied parameters on a grid: a heat map with contours of each metric, the optimum marked
  (star) and points that are not ok crossed out;
- 1 varied parameter: each metric against it, the optimum marked;
- otherwise (more parameters, or a Latin hypercube): the peak pressure against the cavitation
  span of every ok point, coloured by the loss power, with the Pareto front (no other point
  has both a lower peak and less cavitation).

Shown in engineering units (MPa, mm, rpm, W); the Parquet file keeps SI.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from igp_sim.parameters import spec
from igp_sim.study.metrics import METRICS
from igp_sim.study.relative import BASES, Relative, axis_value
from igp_sim.study.space import DesignSpace

__all__ = ['write_report', 'pareto_front', 'PLOTTED', 'display', 'save',
           'write_markdown']

#: Metrics drawn, with their titles.
PLOTTED = {
    'p1_peak': 'peak pressure p1 (V1)', 'p2_peak': 'peak pressure p2 (V2)',
    'p_min': 'lowest cell pressure', 'cavitation_span': 'cavitation span per cycle',
    'loss_power': 'power lost in the passages',
    'volumetric_efficiency': 'volumetric efficiency',
    'cross_port_flow': 'flow from outlet to inlet through the cells',
}
_LOWER_IS_BETTER = {'p1_peak': True, 'p2_peak': True, 'p_min': False,
                    'cavitation_span': True, 'loss_power': True,
                    'volumetric_efficiency': False, 'cross_port_flow': True}


def display(name: str, basis: str | None = None) -> tuple[float, str]:
    """(scale, unit) to show a parameter or metric in (``basis``: a groove edge relative to
    the gears, shown as the factor of that length).
    """
    if basis:
        return 1.0, {'module': 'x m', 'pb': 'x p_b'}[basis]
    unit = METRICS.get(name) or spec(name).unit
    if name == 'speed':
        return 60.0 / (2.0 * math.pi), 'rpm'
    return {'Pa': (1e-6, 'MPa'), 'm': (1e3, 'mm'), 'm^2': (1e6, 'mm^2'),
            'rad': (1.0, 'rad'), 'W': (1.0, 'W'),
            'm^3/s': (6e4, 'L/min')}.get(unit, (1.0, unit))


def _label(name: str, basis: str | None = None) -> str:
    scale, unit = display(name, basis)
    return f'{name} [{unit}]' if unit not in ('-', '') else name


def _values(rows: Sequence[Mapping[str, Any]], name: str) -> np.ndarray:
    return np.array([r[name] if r[name] is not None else np.nan for r in rows], dtype=float)


def _best_index(rows: Sequence[Mapping[str, Any]], metric: str) -> int | None:
    values = _values(rows, metric)
    ok = np.array([r['status'] == 'ok' for r in rows]) & np.isfinite(values)
    if not ok.any():
        return None
    masked = np.where(ok, values if _LOWER_IS_BETTER[metric] else -values, np.inf)
    return int(np.argmin(masked))


def pareto_front(peak: np.ndarray, cavitation: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats in both (lower peak and less cavitation),
    sorted by peak.
    """
    order = np.lexsort((cavitation, peak))
    front, best = [], math.inf
    for i in order:
        if cavitation[i] < best:
            front.append(int(i))
            best = cavitation[i]
    return np.array(front, dtype=int)


def _on_axes(rows: Sequence[Mapping[str, Any]], bases: Mapping[str, str | None]
             ) -> list[dict[str, Any]]:
    """The rows with each varied relative groove edge as its axis shows it (a factor of the
    row's module or base pitch, ``relative.axis_value``), rounded to 12 digits so that one
    factor is one grid line whatever the module.
    """
    relative = {n: b for n, b in bases.items() if b}
    if not relative:
        return list(rows)
    out = []
    for r in rows:
        r = dict(r)
        for name, basis in relative.items():
            r[name] = float(f'{axis_value(r, name, basis):.12g}')
        out.append(r)
    return out


def _norm(values: np.ndarray, log: bool) -> Any:
    """The colour scale: linear, or logarithmic (``log``) for positive values, symmetric-log
    for values of both signs (p_min), so one extreme point does not darken the whole map.
    """
    from matplotlib.colors import LogNorm, SymLogNorm

    finite = values[np.isfinite(values)]
    if not log or not finite.size or finite.max() == finite.min():
        return None
    if finite.min() > 0:
        return LogNorm(vmin=finite.min(), vmax=finite.max())
    small = np.abs(finite[finite != 0])
    return SymLogNorm(linthresh=float(small.min()) if small.size else 1.0,
                      vmin=finite.min(), vmax=finite.max())


def _heatmaps(rows: Sequence[Mapping[str, Any]], names: Sequence[str], out: Path,
              bases: Mapping[str, str | None], log: bool = False) -> list[Path]:
    import matplotlib.pyplot as plt

    xs_name, ys_name = names
    xs = np.unique(_values(rows, xs_name))
    ys = np.unique(_values(rows, ys_name))
    sx, _ = display(xs_name, bases.get(xs_name))
    sy, _ = display(ys_name, bases.get(ys_name))
    files = []
    for metric, title in PLOTTED.items():
        grid = np.full((len(ys), len(xs)), np.nan)
        bad = []
        for r in rows:
            i = int(np.searchsorted(ys, r[ys_name]))
            j = int(np.searchsorted(xs, r[xs_name]))
            if r['status'] == 'ok':
                grid[i, j] = r[metric]
            else:
                bad.append((xs[j], ys[i]))
        scale, unit = display(metric)
        fig, ax = plt.subplots(figsize=(6.4, 5.0))
        cmap = plt.get_cmap('viridis' if _LOWER_IS_BETTER[metric] else 'viridis_r')
        cmap = cmap.with_extremes(bad='#dddddd')
        norm = _norm(grid * scale, log)
        mesh = ax.pcolormesh(xs * sx, ys * sy, np.ma.masked_invalid(grid * scale),
                             shading='nearest', cmap=cmap, norm=norm)
        bar = fig.colorbar(mesh, ax=ax)
        bar.set_label(f'{metric} [{unit}]' + (', log scale' if norm is not None else ''))
        finite = np.isfinite(grid)
        if len(xs) > 2 and len(ys) > 2 and finite.sum() > 4 and \
                np.nanmax(grid) > np.nanmin(grid):
            levels = (np.geomspace(norm.vmin, norm.vmax, 8)[1:-1]
                      if norm is not None and norm.vmin > 0 else 6)
            contours = ax.contour(xs * sx, ys * sy, grid * scale, levels=levels,
                                  colors='white', linewidths=0.7, alpha=0.8)
            ax.clabel(contours, fontsize=7, fmt='%.3g')
        if bad:
            bx, by = np.array(bad).T
            ax.plot(bx * sx, by * sy, 'x', color='#c0392b', ms=8, mew=2,
                    label='not ok (see status)')
        best = _best_index(rows, metric)
        if best is not None:
            r = rows[best]
            ax.plot(r[xs_name] * sx, r[ys_name] * sy, marker='*', ms=18, color='#ff4136',
                    mec='black', ls='none',
                    label=f'optimum {r[metric] * scale:.4g} {unit}')
        ax.set_xlabel(_label(xs_name, bases.get(xs_name)))
        ax.set_ylabel(_label(ys_name, bases.get(ys_name)))
        ax.set_title(title)
        ax.legend(loc='upper right', fontsize=8, framealpha=0.85)
        files.append(save(fig, out / f'{metric}.png'))
    return files


def _lines(rows: Sequence[Mapping[str, Any]], name: str, out: Path, basis: str | None
           ) -> list[Path]:
    import matplotlib.pyplot as plt

    sx, _ = display(name, basis)
    order = np.argsort(_values(rows, name))
    rows = [rows[i] for i in order]
    x = _values(rows, name) * sx
    ok = np.array([r['status'] == 'ok' for r in rows])
    fig, axes = plt.subplots(len(PLOTTED), 1, sharex=True, figsize=(6.4, 2.0 * len(PLOTTED)))
    for ax, (metric, title) in zip(axes, PLOTTED.items()):
        scale, unit = display(metric)
        y = np.where(ok, _values(rows, metric), np.nan) * scale
        ax.plot(x, y, 'o-', color='#2471a3', ms=4)
        best = _best_index(rows, metric)
        if best is not None:
            ax.plot(x[best], y[best], marker='*', ms=14, color='#ff4136', mec='black',
                    ls='none', label=f'optimum {y[best]:.4g} {unit}')
            ax.legend(fontsize=8, loc='best')
        if (~ok).any():
            for xb in x[~ok]:
                ax.axvline(xb, color='#c0392b', alpha=0.3, lw=1)
        ax.set_ylabel(f'{metric}\n[{unit}]', fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(_label(name, basis))
    return [save(fig, out / 'metrics.png')]


def _pareto(rows: Sequence[Mapping[str, Any]], out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r['status'] == 'ok']
    if not ok:
        return []
    peak = np.maximum(_values(ok, 'p1_peak'), _values(ok, 'p2_peak'))
    cav = _values(ok, 'cavitation_span')
    loss = _values(ok, 'loss_power')
    front = pareto_front(peak, cav)
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    sc = ax.scatter(peak * 1e-6, cav, c=loss, cmap='plasma', s=22, edgecolors='none')
    bar = fig.colorbar(sc, ax=ax)
    bar.set_label('loss_power [W]')
    ax.plot(peak[front] * 1e-6, cav[front], '-', color='black', lw=1.2, drawstyle='steps-post',
            label=f'Pareto front ({len(front)} points)')
    ax.plot(peak[front] * 1e-6, cav[front], 'o', mfc='none', mec='black', ms=8)
    ax.set_xlabel('peak pressure max(p1_peak, p2_peak) [MPa]')
    ax.set_ylabel('cavitation_span [rad per mesh cycle]')
    ax.set_title(f'{len(ok)} design points: peak against cavitation')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return [save(fig, out / 'pareto.png')]


def save(fig: Any, path: Path) -> Path:
    """Write a figure (tight layout, 120 dpi) to ``path`` and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _is_grid(rows: Sequence[Mapping[str, Any]], names: Sequence[str]) -> bool:
    counts = [len(np.unique(_values(rows, n))) for n in names]
    return math.prod(counts) == len(rows)


def figures(rows: Sequence[Mapping[str, Any]], space: DesignSpace, out: str | Path,
            log: bool = False) -> list[Path]:
    """Write the figures of the study to ``out``; returns their paths. ``log``: heat maps
    on a logarithmic colour scale (``_norm``).
    """
    from igp_sim import plots  # noqa: F401  (selects the Agg backend)

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = [n for n in space.names if spec(n).kind is not str]
    if not rows:
        return []
    bases = space.bases
    shown = _on_axes(rows, bases)
    if len(names) == 2 and _is_grid(shown, names):
        return _heatmaps(shown, names, out, bases, log) + _pareto(rows, out)
    if len(names) == 1:
        return _lines(shown, names[0], out, bases.get(names[0])) + _pareto(rows, out)
    return _pareto(rows, out)


def _shown_value(value: Any, scale: float) -> str:
    """A varied value as the report lists it (a relative edge: its factor)."""
    if isinstance(value, Relative):
        return f'{value.factor:.4g}'
    return f'{value * scale:.4g}' if isinstance(value, (int, float)) else str(value)


def write_report(rows: Sequence[Mapping[str, Any]], space: DesignSpace, out: str | Path,
                 summary: Mapping[str, Any] | None = None, executor: str = '',
                 log: bool = False) -> Path:
    """Figures plus ``report.md`` (the study, the best points, the figures) in ``out``."""
    out = Path(out)
    files = figures(rows, space, out, log)
    bases = space.bases
    lines = ['# Design study', '']
    for d in space.dimensions:
        scale, unit = display(d.name, bases.get(d.name))
        values = ', '.join(_shown_value(v, scale) for v in d.values[:8]) + \
            (' ...' if d.size > 8 else '')
        span = (f'{d.low * scale:.4g} .. {d.high * scale:.4g} {unit}' if d.is_range
                else f'{values} {unit}')
        lines.append(f'- varied `{d.name}`: {span} ({d.size} values)'
                     + (f' of the {BASES[bases[d.name]]} of each point' if bases[d.name]
                        else ''))
    if space.params_file:
        lines.append(f'- parameters from `{space.params_file}` (where they differ from the '
                     'defaults: fixed below, unless varied or set)')
    for name, value in space.fixed.items():
        scale, unit = display(name)
        shown = f'{value * scale:.6g} {unit}' if isinstance(value, (int, float)) else str(value)
        if isinstance(value, Relative):
            shown += f' ({BASES[value.basis]} of each point)'

        lines.append(f'- fixed `{name}` = {shown}')
    lines.append('- everything else at the defaults of the parameter table')
    if summary:
        lines.append(f"- {summary['points']} points, {summary['failed']} not ok; "
                     f"{summary['seconds']:.1f} s ({summary['points_per_second']:.1f} "
                     f"points/s) on {executor or 'local processes'}")
    lines += ['', '## Best points', '', '| metric | value | at |', '|---|---|---|']
    for metric in PLOTTED:
        best = _best_index(rows, metric)
        if best is None:
            continue
        r = rows[best]
        scale, unit = display(metric)
        where = ', '.join(f'{n} = {r[n] * display(n)[0]:.4g} {display(n)[1]}'
                          for n in space.names if not isinstance(r[n], str))
        lines.append(f'| {metric} | {r[metric] * scale:.4g} {unit} | {where} |')
    bad = [r for r in rows if r['status'] != 'ok']
    if bad:
        lines += ['', f'## Points not ok ({len(bad)})', '']
        for r in bad[:20]:
            where = ', '.join(f'{n}={r[n]}' for n in space.names)
            lines.append(f'- {where}: {r["status"]}')
    return write_markdown(out, lines, files)


def write_markdown(out: Path, lines: list[str], files: Sequence[Path]) -> Path:
    """``out/report.md``: ``lines``, then a Figures section showing ``files``."""
    lines = [*lines, '', '## Figures', '']
    for path in files:
        lines += [f'![{path.stem}]({path.name})', '']
    report = out / 'report.md'
    report.write_text('\n'.join(lines) + '\n')
    return report
