"""The stream integrator against Radau references of the same equations.

Per-cycle peaks of p1 and p2, read on the stream's own 20 kHz sample grid, agree within 0.5 %
for the paper's three cases and a second gear set at 3000 and 6000 rpm, on a speed ramp with an
outlet-pressure step, and the pure-Python fallback (IGP_SIM_NO_JIT=1) computes the same numbers
as the compiled code.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from igp_sim.core.pressure import PressureModel
from igp_sim.parameters import ModelParameters

REPO = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location('bench_integrator',
                                               REPO / 'benchmarks' / 'integrator.py')
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)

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
    error, cycles = bench.cycle_peak_errors(model(case), rpm)
    print(f'case {case} {rpm} rpm: peak error {error:.2e} over {cycles} cycles')
    assert cycles >= 4
    assert error < PEAK_TOLERANCE


def test_the_peaks_are_the_papers_trapped_pressures() -> None:
    """The quantity compared is the physics of interest: case i is sealed (about 1.1 GPa),
    case ii the sealed V at its minimum (about 0.39 GPa), case iii relieved (tens of MPa)."""
    peaks = {}
    for case in ('i', 'ii', 'iii'):
        fast, _ = bench.stream_run(model(case), bench.constant(3000, 0.004))
        peaks[case] = float(np.nanmax(fast['p1']))
    assert 1.0e9 < peaks['i'] < 1.2e9
    assert 3.5e8 < peaks['ii'] < 4.2e8
    assert 5e7 < peaks['iii'] < 8e7


def test_ramp_with_an_outlet_pressure_step_matches_the_reference() -> None:
    """500 -> 6000 rpm in 20-sample speed steps, the outlet pressure stepped 10 -> 15 MPa on
    the way: every speed change cuts the pairs' pending steps back to the last sample."""
    segments = bench.ramp(500, 6000, 0.008)
    half = len(segments) // 2
    segments = segments[:half] + [(n, w, p_in, 1.5e7) for n, w, p_in, _ in segments[half:]]
    m = model('iii')
    fast, _ = bench.stream_run(m, segments)
    ref, _ = bench.reference_run(m, segments)
    error = bench.peak_error(m, fast, ref)
    print(f'ramp 500 -> 6000 rpm with an outlet step: peak error {error:.2e}')
    assert error < PEAK_TOLERANCE
    # and the waveform itself, away from the few samples inside a birth/death transient
    for name in ('p1', 'p2'):
        ok = np.isfinite(ref[name])
        np.testing.assert_array_equal(np.isfinite(fast[name]), ok)
        relative = np.abs(fast[name][ok] - ref[name][ok]) / np.nanmax(np.abs(ref[name]))
        assert np.quantile(relative, 0.95) < 2e-3


SCENARIO = '''
import json, math, sys
import numpy as np
from igp_sim.core.stream import PressureStream
from igp_sim.parameters import ModelParameters
params = ModelParameters()
s = PressureStream(params, 20000.0, start_time=3.0, start_angle=0.1)
chunks = [s.advance(37, 250.0, 0.0, 1e7), s.advance(40, 250.0, 0.0, 1e7),
          s.advance(30, 400.0, 0.0, 1e7), s.advance(25, 400.0, 2e5, 1.2e7)]
s.set_parameters(params.replace(backlash=4e-5))
chunks += [s.advance(60, 400.0, 2e5, 1.2e7), s.advance(5, 0.0, 2e5, 1.2e7),
           s.advance(60, -300.0, 2e5, 1.2e7), s.advance(40, 300.0, 0.0, 1e7)]
rows = np.vstack([np.vstack([c.pressure_rows().T, c.volume_rows().T[2:]]).T for c in chunks])
np.save(sys.argv[1], rows)
print(json.dumps({'status': s.status, 'angle': s.angle, 'n': s.samples_produced}))
'''


def run_scenario(path: Path, no_jit: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get('PYTHONPATH', '')) if p))
    env['IGP_SIM_NO_JIT'] = '1' if no_jit else '0'
    done = subprocess.run([sys.executable, '-c', SCENARIO, str(path)], env=env,
                          capture_output=True, text=True, timeout=120, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_pure_python_fallback_equals_the_compiled_code(tmp_path: Path) -> None:
    """Forward, speed and pressure steps, a new model, a stop, reverse and forward again."""
    compiled = run_scenario(tmp_path / 'jit.npy', no_jit=False)
    pure = run_scenario(tmp_path / 'python.npy', no_jit=True)
    a, b = np.load(tmp_path / 'jit.npy'), np.load(tmp_path / 'python.npy')
    assert a.shape == b.shape == (297, 7)
    assert compiled == pure
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=0.0)
    assert np.isfinite(a[:, 2:4]).mean() > 0.5  # the pressures compared are real ones
