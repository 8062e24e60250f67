"""What the first stream of a process costs, so that a start-up can say what it does.

- ``needs_compiling()``: whether the compiled integrator must be compiled first (numba with
  no cached code for this source on this machine: about a minute of one core, once;
  see ``jit``);
- ``precompile()``: compile (or load from the cache) every compiled entry point of
  ``PressureStream``, and how long it took (``igp-sim precompile``, ``scripts/bootstrap.sh``
  and the pump node's warm-up use it);
- ``realtime_speed_limit()``: the highest speed the integrator, as it runs in this process
  (compiled or pure Python), keeps in real time, from two brief measurements;
- ``warm_up()``: all of that for a node, with what it does said on the console.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from igp_sim.core import hold, jit
from igp_sim.core import stream as _stream
from igp_sim.core import stream_kernels as _kernels
from igp_sim.core.pressure import PressureModel
from igp_sim.parameters import ModelParameters

#: The compiled functions ``PressureStream`` calls from Python (they compile their callees).
ENTRY_POINTS = (_kernels.advance_chunk, _kernels.advance_rows, _kernels.warm_start,
                _kernels.truncate, hold.hold_nonfinite)
#: Speed of the exercise and of the reference measurement, rad/s (1500 rpm).
REFERENCE_SPEED = 50.0 * math.pi


def needs_compiling() -> bool:
    """Whether the first stream of this process will compile the integrator (seconds, not
    a fraction of one): numba is in use and its cache holds no code for this source.
    """
    return jit.ENABLED and not jit.is_cached(ENTRY_POINTS)


def exercise(model: PressureModel, sample_rate: float = 20_000.0) -> None:
    """Run every compiled entry point once on a throw-away stream: a warm start, forward
    rotation, an input change (the cut-back of pending steps), reverse rotation (frozen pairs
    brought back), rest, and samples written into message rows (and held where not finite).
    """
    stream = _stream.PressureStream(model, sample_rate)
    stream.advance(200, REFERENCE_SPEED, 0.0, 1e7)
    stream.advance(200, -REFERENCE_SPEED, 0.0, 1e7)
    stream.advance(20, 0.0, 0.0, 1e7)
    # rows as a node's message buffers hold them: a bytearray's memory, and plain arrays
    for make in (lambda k: np.frombuffer(bytearray(8 * 20 * k)).reshape(20, k),
                 lambda k: np.zeros((20, k))):
        p_rows, v_rows = make(4), make(5)
        stream.advance_rows(20, REFERENCE_SPEED, 0.0, 1e7, p_rows, v_rows)
        hold.hold_nonfinite(p_rows, v_rows, np.full(2, math.nan), 0.0)


def precompile(model: PressureModel | None = None) -> float:
    """Compile every compiled entry point of the stream (or load it from the cache); the
    wall time it took, s (the model build, when no model is given, not included).
    """
    model = model if model is not None else PressureModel.build(ModelParameters())
    began = time.perf_counter()
    exercise(model)
    return time.perf_counter() - began


def _cpu_per_second(model: PressureModel, sample_rate: float, speed: float,
                    samples: int) -> float:
    """CPU seconds per simulated second of a stream at ``speed`` (rad/s), warm start
    excluded.
    """
    stream = _stream.PressureStream(model, sample_rate)
    stream.advance(1, speed, 0.0, 1e7)
    began = time.process_time()
    stream.advance(samples, speed, 0.0, 1e7)
    return (time.process_time() - began) * sample_rate / samples


def realtime_speed_limit(model: PressureModel, sample_rate: float,
                         seconds: float = 0.02) -> float:
    """Highest |speed| (rad/s) at which the integrator keeps real time on one core.

    The cost per simulated second is taken as a + b |speed| (a per sample, b per tooth-pair
    life), measured over ``seconds`` of simulated time at rest and at REFERENCE_SPEED (about
    a tenth of a second of CPU for the pure-Python integrator at 20 kHz, far less compiled).
    0 if even a standing pump costs more than real time; inf if the cost does not grow.
    """
    samples = max(int(seconds * sample_rate), 10)
    rest = _cpu_per_second(model, sample_rate, 0.0, samples)
    moving = _cpu_per_second(model, sample_rate, REFERENCE_SPEED, samples)
    if rest >= 1.0:
        return 0.0
    per_speed = (moving - rest) / REFERENCE_SPEED
    if per_speed <= 0.0:
        return math.inf
    return (1.0 - rest) / per_speed


def speed_text(speed: float) -> str:
    """A speed in rad/s and rpm, e.g. '314 rad/s (3000 rpm)'."""
    if math.isinf(speed):
        return 'any speed'
    return f'{speed:.0f} rad/s ({speed * 30.0 / math.pi:.0f} rpm)'


def warm_up(params: ModelParameters, sample_rate: float, samples: int,
            inputs: Sequence[float], info: Callable[[str], object],
            warning: Callable[[str], object]) -> PressureModel:
    """Build the model and run the integrator once on a throw-away stream (``samples`` at
    ``inputs``: speed rad/s, inlet and outlet pressure Pa), so that the geometry and any
    compilation are done before a node's clock starts; the model.

    Says what it does through ``info`` and ``warning`` (a node's logger): at once that it
    compiles, when it must, and afterwards how long that took; and, without the compiled
    integrator, a warning with the speed the pure-Python one still keeps in real time
    (measured here, about 0.1 s).
    """
    compiling = needs_compiling()
    if compiling:
        info(f'compiling the integrator (numba; once per version of the source, about a minute '
             f'on 2 cores; '
             f'`igp-sim precompile` does it ahead); cache {jit.CACHE_DIR}')
    began = time.perf_counter()
    stream = _stream.PressureStream(params, sample_rate)
    stream.advance(samples, *inputs)
    if compiling:
        exercise(stream.model)
        info(f'compiled the integrator in {time.perf_counter() - began:.1f} s '
             f'(cached: the next start loads it)')
    if not jit.ENABLED:
        limit = realtime_speed_limit(stream.model, sample_rate)
        warning(f'compiled integrator unavailable ({jit.DISABLED_REASON}): the pure-Python '
                f'integrator keeps real time only up to about {speed_text(limit)} at '
                f'{sample_rate:g} samples/s on this machine (measured at start-up); faster, '
                f'the stream falls behind the clock. Install numba: '
                f'pip install -r requirements.txt')
    return stream.model
