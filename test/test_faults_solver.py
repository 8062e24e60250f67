"""Fault injection for the stream integrator: fast input changes, Newton failures, near-zero
speeds and rest.

- Speed alternating 100/200 rad/s every 2 samples with outlet-pressure steps stays within
  1 % of the peak of a converged Radau reference at every sample (a cubic interpolant of a
  long step started right after an input change would overshoot the fast pressure shift the
  change causes, by up to 16 % of the peak).
- A step whose Newton solve fails is rejected and retried shorter, never accepted (pure-Python
  path with Newton starved of iterations); the status counts steps accepted unconverged since
  its last read, so it recovers.
- Speed 0 and near-zero speeds (down to 1e-300 rad/s, where a warm start that divides by the
  speed would fail) run without error, their pressures settle, and at rest steps grow long.
"""

from __future__ import annotations

import numpy as np
import pytest
import radau_reference as radau
import stream_check as check

from igp_sim.core import stepping as S
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream import PressureStream
from igp_sim.parameters import ModelParameters

RATE = 20_000.0


@pytest.fixture(scope='module')
def model(build_model) -> PressureModel:
    # constant beta (the paper's model): the rest and settling figures below are its own; with
    # free air a cavitated cell refills more slowly (its bulk modulus is small near vacuum)
    return build_model(ModelParameters(air_fraction=0.0))


def test_fast_input_changes_stay_near_a_converged_reference(model: PressureModel) -> None:
    segments = radau.alternating(200)
    stream = PressureStream(model, RATE)
    chunks = [stream.advance(n, w, p_in, p_out) for n, w, p_in, p_out in segments]
    assert stream.failures == 0 and stream.status == 'ok'
    fast = {name: np.concatenate([getattr(c, name) for c in chunks]) for name in ('p1', 'p2')}
    ref, _ = radau.reference_run(model, segments, rtol=1e-8)
    for name in ('p1', 'p2'):
        ok = np.isfinite(ref[name])
        np.testing.assert_array_equal(np.isfinite(fast[name]), ok)
        peak = np.nanmax(np.abs(ref[name]))
        assert peak > 5e7  # the trapped-pressure peaks are in the comparison
        error = np.abs(fast[name][ok] - ref[name][ok]) / peak
        print(f'{name}: largest error {error.max():.2%} of the {peak / 1e6:.1f} MPa peak')
        assert error.max() < 0.01
        assert np.quantile(error, 0.95) < 3e-3
    fast['phi'] = ref['phi']
    assert check.peak_error(model, fast, ref) < 5e-3


def test_a_step_whose_newton_fails_is_retried_shorter_not_accepted(pure_python: dict) -> None:
    normal, starved = pure_python['newton_normal'], pure_python['newton_starved']
    # the fault took effect: many stages failed, and every one of them was retried
    assert starved['calls'][1] > 20 and starved['calls'][1] > 10 * normal['calls'][1]
    assert starved['failures'] == 0 and starved['status'] == 'ok'
    a, b = normal['rows'], starved['rows']
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    ok = np.isfinite(a[:, 2:])
    scale = np.nanmax(np.abs(a[:, 2:]))
    # shorter steps, same solution within the integrator's accuracy
    assert np.max(np.abs(a[:, 2:][ok] - b[:, 2:][ok])) / scale < 0.01


def test_the_status_reports_unconverged_steps_and_recovers(pure_python: dict) -> None:
    broken = pure_python['newton_broken']
    assert broken['failures'] > 0
    assert broken['status'] == (f'Newton did not converge in {broken["failures"]} steps since '
                                f'the last status read ({broken["failures"]} since the start)')
    # the fault is gone: the next read is ok again, the lifetime count stays
    assert broken['status_after'] == 'ok'
    assert broken['failures_after'] == broken['failures']


@pytest.mark.parametrize('speed', [0.0, 1e-12, 1e-9, -1e-9, 1e-300])
def test_near_zero_speeds_settle(model: PressureModel, speed: float) -> None:
    s = PressureStream(model, RATE)
    out = [s.advance(n, speed, 0.0, 1e7) for n in (1, 999, 1000)]
    assert s.failures == 0 and s.status == 'ok'
    p = np.concatenate([np.column_stack([c.p1, c.p2]) for c in out])
    v = np.concatenate([np.column_stack([c.V1, c.V2]) for c in out])
    np.testing.assert_array_equal(np.isnan(p), np.isnan(v))
    assert np.isfinite(p).any()
    late = p[1000:]
    # the cells hardly move: volumes and pressures settle (within 1 kPa over 50 ms)
    np.testing.assert_allclose(np.ptp(v[1000:], axis=0)[np.isfinite(v[-1])], 0.0, atol=1e-15)
    assert np.nanmax(np.ptp(late, axis=0)) < 1e3
    assert np.nanmax(np.abs(late)) < 2e8


def test_at_rest_the_pressures_reach_equilibrium_and_steps_grow_long(
        model: PressureModel) -> None:
    """At speed 0 the cells keep their volume: a cell open to one port only relaxes to that
    port's pressure, and once settled each pair's steps are longer than the whole rest so far
    (0.1 s, 2000 samples): a standing pump costs almost nothing per sample."""
    s = PressureStream(model, RATE)
    s.advance(300, 150.0, 0.0, 1e7)
    rest = s.advance(2000, 0.0, 0.0, 1e7)
    assert s.failures == 0
    np.testing.assert_array_equal(rest.angle, rest.angle[0])
    for p in (rest.p1, rest.p2):
        if np.isfinite(p[-1]):
            assert np.min(np.abs(p[-1] - np.array([0.0, 1e7]))) < 1e4 or \
                abs(p[-1] - p[-2]) < 1.0  # at a port pressure, or sealed and still
    active = s.slots.ints[:, 0] == 1
    # the last step reaches past the sample, and the next is longer than the rest so far
    # (where the last one ends depends on where the rest began in its step sequence)
    assert (s.slots.state[active, S.S_END] > 0.0).all()
    steps = s.slots.state[active, S.S_STEP_TIME]
    assert (steps > 0.1).all(), steps
    # and a new speed cuts those long steps back: the stream moves on as before
    moving = s.advance(200, 150.0, 0.0, 1e7)
    assert s.failures == 0 and np.isfinite(moving.p1).any()
    assert np.nanmax(moving.p1) > 2e7
