"""pump_node's stream counters and its diagnostic status, without ROS.

``StreamCounters`` counts what the stream did (messages, samples, rejected inputs, held
pressures, solver failures, skipped samples), in all and over the window since the last
status; ``RateWindow`` turns two readings into the real-time factor, the solver's speed and the
process's CPU share; ``stream_status`` is the pure function from a ``StreamReport`` to the
status's level, problems and key/values (``/diagnostics``, docs/pump_node.md).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ['LAG_ERROR_S', 'LAG_WARN_S', 'RateWindow', 'StreamCounters', 'StreamReport',
           'clock_text', 'stream_status']

#: Lag behind the clock (s) above which diagnostics say WARN / ERROR.
LAG_WARN_S = 0.1
LAG_ERROR_S = 1.0
#: Status levels (those of ``diagnostic_msgs/DiagnosticStatus``).
OK, WARN, ERROR = 0, 1, 2


@dataclasses.dataclass
class StreamCounters:
    """What the stream did: totals since the node started, and ``*_window`` counts since the
    last status (``end_window`` clears them).
    """

    inputs: Iterable[str] = ()
    messages: int = 0
    loop_messages: int = 0  #: of ``messages``, published by the compiled loop
    samples: int = 0  #: produced since the node started, over every (re)start
    held: int = 0  #: non-finite pressures replaced by the last finite one
    compute_s: float = 0.0  #: time spent computing samples, s
    solver_error: str = ''  #: the last failure of the solver
    rejected: dict[str, int] = dataclasses.field(default_factory=dict)
    rejected_window: int = 0
    held_window: int = 0
    skipped_window: int = 0
    solver_errors_window: int = 0

    def __post_init__(self) -> None:
        self.rejected = dict.fromkeys(self.inputs, 0) | self.rejected

    def reject(self, name: str) -> None:
        self.rejected[name] = self.rejected.get(name, 0) + 1
        self.rejected_window += 1

    def hold(self, count: int) -> None:
        self.held += count
        self.held_window += count

    def solver_failed(self, text: str) -> None:
        self.solver_error = text
        self.solver_errors_window += 1

    def end_window(self) -> None:
        self.rejected_window = self.held_window = self.solver_errors_window = 0
        self.skipped_window = 0


class RateWindow:
    """Rates over the time between two status readings (wall time, CPU, samples, compute)."""

    def __init__(self) -> None:
        self._last = (time.monotonic(), time.process_time(), 0, 0.0, None)

    def measure(self, sim_now: float | None, produced: int, compute_s: float,
                sample_rate: float) -> tuple[float, float, float]:
        """``(real_time_factor, solver_speed_x_realtime, cpu_percent)`` since the last call;
        ``sim_now`` is the node clock in s (None before the stream starts).
        """
        wall, cpu, produced0, compute0, sim_now0 = self._last
        wall1, cpu1 = time.monotonic(), time.process_time()
        d_sim = (produced - produced0) / sample_rate
        d_clock = None if sim_now0 is None or sim_now is None else sim_now - sim_now0
        rtf = d_sim / d_clock if d_clock else math.nan
        d_compute = compute_s - compute0
        speedup = d_sim / d_compute if d_compute > 0 else math.nan
        cpu_percent = 100.0 * (cpu1 - cpu) / max(wall1 - wall, 1e-9)
        self._last = (wall1, cpu1, produced, compute_s, sim_now)
        return rtf, speedup, cpu_percent


@dataclasses.dataclass(frozen=True)
class StreamReport:
    """Everything a status says, read at one time."""

    now_ns: int  #: node clock
    started: bool  #: a stream runs (its grid is set)
    waiting: bool  #: sim time, and no /clock yet
    lag_s: float  #: clock now - (stream start + t of the last sample)
    message_period: float  #: s
    solver: str  #: the stream's solver status ('ok' or what went wrong)
    messages: int
    samples: int
    loop_messages: int
    n: int
    sample_rate: float
    rates: tuple[float, float, float]  #: ``RateWindow.measure``
    counters: StreamCounters
    clock: Mapping[str, int]  #: clock_jumps, clock_source_changes, clock_skips, samples_skipped
    stream_start_ns: int | None
    inputs: Mapping[str, float]


def stream_status(report: StreamReport) -> tuple[int, list[str], dict[str, Any]]:
    """``(level, problems, values)`` of the stream's diagnostic status."""
    r, c = report, report.counters
    level, problems = OK, []
    if not r.started or r.waiting:
        level = WARN
        problems.append('waiting for /clock' if r.waiting else 'not started')
    if r.lag_s > max(LAG_WARN_S, 5 * r.message_period) and not r.waiting:
        level = max(level, WARN)
        problems.append(f'{r.lag_s:.3f} s behind the clock')
    if r.lag_s > LAG_ERROR_S and not r.waiting:
        level = ERROR
    if r.started and r.solver != 'ok':
        level = max(level, WARN)
        problems.append(f'solver: {r.solver}')
    if c.rejected_window:
        level = max(level, WARN)
        problems.append(f'{c.rejected_window} inputs rejected')
    if c.skipped_window:
        level = max(level, WARN)
        problems.append(f'stream skipped ahead: {c.skipped_window} samples skipped')
    if c.solver_errors_window:
        level = ERROR
        problems.append(f'solver failed: {c.solver_error}')
    if c.held_window:
        level = ERROR
        problems.append(f'{c.held_window} non-finite pressures held')
    rtf, speedup, cpu_percent = r.rates
    values = {
        'real_time_factor': rtf,
        'lag_s': r.lag_s,
        'samples_produced': r.samples,
        'messages_published': r.messages,
        'messages_from_compiled_loop': r.loop_messages,
        'samples_per_message': r.n,
        'sample_rate_hz': r.sample_rate,
        'inputs_rejected': sum(c.rejected.values()),
        **{f'rejected_{name}': count for name, count in c.rejected.items()},
        'solver_status': r.solver,
        'solver_speed_x_realtime': speedup,
        'cpu_percent': cpu_percent,
        'nonfinite_pressures_held': c.held,
        **r.clock,
        'sim_time_s': clock_text(r.now_ns),
        'stream_start_s': (clock_text(r.stream_start_ns) if r.stream_start_ns is not None
                           else math.nan),
        'speed_rad_s': r.inputs['speed'],
        'inlet_pressure_pa': r.inputs['inlet_pressure'],
        'outlet_pressure_pa': r.inputs['outlet_pressure'],
        'load_area_m2': r.inputs.get('load_area', math.nan),
    }
    return level, problems, values


def clock_text(ns: int) -> str:
    """A clock time in s, exact to the ns (a double would round epoch seconds to 0.24 us)."""
    sign, ns = ('-', -ns) if ns < 0 else ('', ns)
    return f'{sign}{ns // 10**9}.{ns % 10**9:09d}'


def value_text(value: Any) -> str:
    """A status value as text (floats to 9 significant digits, NaN as 'nan')."""
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else f'{value:.9g}'
    return str(value)
