"""The stream integrator against the Radau reference (``radau_reference``): the same runs
through ``PressureStream.advance`` and the per-cycle peaks compared."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from radau_reference import (
    RPM,
    SAMPLE_RATE,
    Segment,
    angles,
    constant,
    cycle_peaks,
    cycle_reference,
)

from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream import PressureStream


def stream_run(model: PressureModel, segments: Sequence[Segment], sample_rate: float =
               SAMPLE_RATE) -> tuple[dict[str, np.ndarray], float]:
    """The stream's samples over ``segments`` and the CPU time its advance calls took, s."""
    stream = PressureStream(model, sample_rate)
    chunks = []
    cpu = time.process_time()
    for n, w, p_in, p_out in segments:
        chunks.append(stream.advance(n, w, p_in, p_out))
    cpu = time.process_time() - cpu
    out = {name: np.concatenate([getattr(c, name) for c in chunks])
           for name in ('t', 'angle', 'p1', 'p2')}
    out['phi'] = angles(segments, sample_rate)
    return out, cpu


def peak_error(model: PressureModel, fast: dict[str, np.ndarray],
               ref: dict[str, np.ndarray]) -> float:
    """Largest relative difference of the per-cycle peaks of p1 and p2."""
    worst = 0.0
    period = model.geometry.mesh_period
    for name, (birth, _) in (('p1', model.life1), ('p2', model.life2)):
        a = cycle_peaks(ref['phi'], fast[name], birth, period)
        b = cycle_peaks(ref['phi'], ref[name], birth, period)
        for k in b:
            worst = max(worst, abs(a[k] - b[k]) / abs(b[k]))
    return worst


def cycle_peak_errors(model: PressureModel, rpm: float, periods: float = 4.0
                      ) -> tuple[float, int]:
    """Largest relative per-cycle peak error of p1 and p2 of the stream at constant speed and
    the model's port pressures against ``cycle.simulate_cycle`` (Radau, rtol 1e-10: the
    ``cycle_reference``) read at the same angles, and the number of cycles compared."""
    w = rpm * RPM
    period = model.geometry.mesh_period
    prm = model.params
    fast, _ = stream_run(model, constant(rpm, periods * period / w, p_in=prm.inlet_pressure,
                                         p_out=prm.outlet_pressure))
    ref = cycle_reference(model, w, rtol=1e-10, atol=1e-3, points=40001)
    worst, cycles = 0.0, 0
    for name, (birth, _) in (('p1', model.life1), ('p2', model.life2)):
        pair = np.floor((fast['phi'] - birth) / period)
        exact = np.interp(fast['phi'] - pair * period, ref['phi'], ref[name])
        a = cycle_peaks(fast['phi'], fast[name], birth, period)
        b = cycle_peaks(fast['phi'], exact, birth, period)
        if a.keys() != b.keys():
            raise RuntimeError(f'{name}: the stream has peaks in cycles {sorted(a)}, the '
                               f'reference in {sorted(b)}')
        cycles += len(b)
        worst = max([worst] + [abs(a[k] - b[k]) / abs(b[k]) for k in b])
    return worst, cycles
