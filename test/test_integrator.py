"""The stream integrator against Radau references of the same equations.

Per-cycle peaks of p1 and p2, read on the stream's own 20 kHz sample grid, agree within 0.5 %
for the paper's three cases and a second gear set at 3000 and 6000 rpm, on a speed ramp with an
outlet-pressure step, and the pure-Python fallback (IGP_SIM_NO_JIT=1) computes the same numbers
as the compiled code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import radau_reference as radau
import stream_check as check
import twins

from igp_sim.core.pressure import PressureModel
from igp_sim.parameters import ModelParameters

PEAK_TOLERANCE = 5e-3
CASES = {
    'i': dict(backlash=0.0, groove_outlet_edge=-1.0, groove_inlet_edge=-1.0),
    'ii': dict(backlash=6e-5, groove_outlet_edge=-1.0, groove_inlet_edge=-1.0),
    'iii': dict(),
    'z17/23': dict(teeth_pinion=17, teeth_ring=23, shift_pinion=0.3, shift_ring=0.4,
                   module=0.002, groove_outlet_edge=0.5 * math.pi * 0.002,
                   groove_inlet_edge=0.5 * math.pi * 0.002),
}
_models: dict[str, PressureModel] = {}


def model(case: str) -> PressureModel:
    if case not in _models:
        _models[case] = PressureModel.build(ModelParameters().replace(**CASES[case]))
    return _models[case]


@pytest.mark.parametrize('rpm', [3000, 6000])
@pytest.mark.parametrize('case', list(CASES))
def test_peaks_match_the_radau_reference(case: str, rpm: int) -> None:
    error, cycles = check.cycle_peak_errors(model(case), rpm)
    print(f'case {case} {rpm} rpm: peak error {error:.2e} over {cycles} cycles')
    assert cycles >= 4
    assert error < PEAK_TOLERANCE


def test_the_peaks_are_the_papers_trapped_pressures() -> None:
    """The quantity compared is the physics of interest: case i is sealed (about 1.1 GPa),
    case ii the sealed V at its minimum (about 0.39 GPa), case iii relieved (tens of MPa)."""
    peaks = {}
    for case in ('i', 'ii', 'iii'):
        fast, _ = check.stream_run(model(case), radau.constant(3000, 0.004))
        peaks[case] = float(np.nanmax(fast['p1']))
    assert 1.0e9 < peaks['i'] < 1.2e9
    assert 3.5e8 < peaks['ii'] < 4.2e8
    assert 5e7 < peaks['iii'] < 8e7


def test_ramp_with_an_outlet_pressure_step_matches_the_reference() -> None:
    """500 -> 6000 rpm in 20-sample speed steps, the outlet pressure stepped 10 -> 15 MPa on
    the way: every speed change cuts the pairs' pending steps back to the last sample."""
    segments = radau.ramp(500, 6000, 0.008)
    half = len(segments) // 2
    segments = segments[:half] + [(n, w, p_in, 1.5e7) for n, w, p_in, _ in segments[half:]]
    m = model('iii')
    fast, _ = check.stream_run(m, segments)
    ref, _ = radau.reference_run(m, segments)
    error = check.peak_error(m, fast, ref)
    print(f'ramp 500 -> 6000 rpm with an outlet step: peak error {error:.2e}')
    assert error < PEAK_TOLERANCE
    # and the waveform itself, away from the few samples inside a birth/death transient
    for name in ('p1', 'p2'):
        ok = np.isfinite(ref[name])
        np.testing.assert_array_equal(np.isfinite(fast[name]), ok)
        relative = np.abs(fast[name][ok] - ref[name][ok]) / np.nanmax(np.abs(ref[name]))
        assert np.quantile(relative, 0.95) < 2e-3


def test_pure_python_fallback_equals_the_compiled_code(pure_python: dict) -> None:
    """Forward, speed and pressure steps, a new model, a stop, reverse and forward again."""
    compiled, pure = twins.stream_steps(), pure_python['stream_steps']
    a, b = compiled.pop('rows'), pure.pop('rows')
    assert a.shape == b.shape == (297, 7)
    assert compiled == pure
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=0.0)
    assert np.isfinite(a[:, 2:4]).mean() > 0.5  # the pressures compared are real ones
