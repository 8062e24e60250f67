"""pressure_controller's PI law without ROS: the closed loop with a first-order plant against its
closed form, the limits and the anti-windup, retuning without a bump, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from igp_sim.nodes.pi_control import PILaw


def closed_loop(law: PILaw, gain: float, tau: float, setpoint: float, dt: float, steps: int,
                y0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The law on the plant tau y' = gain u - y, exactly discretised (the command held over
    each period); the plant's output and the command at each step."""
    a = math.exp(-dt / tau)
    y, ys, us = y0, [], []
    for _ in range(steps):
        u = law.step(setpoint - y, dt)
        ys.append(y)
        us.append(u)
        y = a * y + (1.0 - a) * gain * u
    return np.array(ys), np.array(us)


def test_step_response_with_the_plants_pole_cancelled_is_the_first_order_closed_form():
    """ki = kp / tau: the loop is y' = (K kp / tau)(r - y), y = r (1 - exp(-t K kp / tau))."""
    gain, tau, kp, r = 2.0e5, 0.05, 2.0e-5, 1.0e7  # Pa per rad/s, s, rad/s per Pa, Pa
    dt = tau / 2000
    law = PILaw(kp, kp / tau, -1e9, 1e9)
    y, _ = closed_loop(law, gain, tau, r, dt, 4000)
    t = np.arange(len(y)) * dt
    expected = r * (1.0 - np.exp(-t * gain * kp / tau))
    # the controller's sample-and-hold delays the loop by about dt / 2
    assert np.max(np.abs(y - expected)) < 2e-3 * r
    assert abs(y[-1] - r) < 1e-3 * r


def test_without_integral_action_the_loop_keeps_the_proportional_offset():
    gain, tau, kp, r = 4.0, 0.1, 0.5, 1.0
    law = PILaw(kp, 0.0, -100.0, 100.0)
    y, _ = closed_loop(law, gain, tau, r, 1e-3, 5000)
    assert y[-1] == pytest.approx(r * gain * kp / (1 + gain * kp), rel=1e-6)


def test_with_integral_action_the_steady_error_vanishes_for_any_plant_gain():
    for gain in (0.5, 3.0):
        law = PILaw(0.2, 5.0, -100.0, 100.0)
        y, u = closed_loop(law, gain, 0.1, 2.0, 1e-3, 20000)
        assert y[-1] == pytest.approx(2.0, rel=1e-6)
        assert u[-1] == pytest.approx(2.0 / gain, rel=1e-6)


def test_the_command_stays_within_its_limits_and_leaves_a_limit_when_the_error_turns():
    law = PILaw(1.0, 100.0, 10.0, 20.0, output=15.0)
    for _ in range(10_000):  # a long saturation: an unguarded integral would reach 1e4
        assert law.step(10.0, 0.01) == 20.0
    assert law.integral == 20.0
    assert law.step(-0.5, 0.01) == pytest.approx(19.5)  # off the limit at the first sign change
    for _ in range(10_000):
        assert law.step(-10.0, 0.01) == 10.0
    assert law.step(0.5, 0.01) == pytest.approx(10.5)


def test_the_loop_recovers_from_saturation_without_overshoot_from_windup():
    """A setpoint the plant can reach only at the limit, then one within reach: the plant
    settles on the second one without the overshoot a wound-up integral would give."""
    gain, tau = 1.0, 0.1
    law = PILaw(0.5, 0.5 / tau, 0.0, 5.0)
    y, u = closed_loop(law, gain, tau, 50.0, 1e-3, 3000)
    assert u.max() == 5.0 and y[-1] == pytest.approx(5.0, rel=1e-3)
    y2, _ = closed_loop(law, gain, tau, 3.0, 1e-3, 5000, y0=y[-1])
    assert y2[-1] == pytest.approx(3.0, rel=1e-4)
    assert 3.0 - y2.min() < 0.01 * 3.0  # (a wound-up integral: far below, for seconds)


def test_retune_keeps_the_command_and_reset_starts_from_a_given_one():
    law = PILaw(0.5, 2.0, 0.0, 100.0, output=40.0)
    for _ in range(10):
        law.step(3.0, 0.01)
    before = law.output
    law.retune(2.0, 4.0, 0.0, 100.0)
    assert law.kp * 3.0 + law.integral == pytest.approx(before)  # the same error: no bump
    law.retune(2.0, 4.0, 0.0, 30.0)
    assert law.output == 30.0
    law.reset(12.0)
    assert law.output == law.integral == 12.0
    assert law.step(0.0, 0.01) == 12.0


@pytest.mark.parametrize('args, text', [
    ((math.nan, 1.0, 0.0, 1.0), 'kp must be finite'),
    ((1.0, -1.0, 0.0, 1.0), 'gains must be >= 0'),
    ((1.0, 1.0, 2.0, 1.0), 'must be below the upper limit'),
    ((1.0, 1.0, 0.0, math.inf), 'high must be finite'),
])
def test_bad_settings_are_refused(args, text):
    with pytest.raises(ValueError, match=text):
        PILaw(*args)


@pytest.mark.parametrize('error, dt', [(math.nan, 0.01), (1.0, 0.0), (1.0, -1.0),
                                       (math.inf, 0.01)])
def test_a_bad_step_is_refused_and_changes_nothing(error, dt):
    law = PILaw(1.0, 1.0, 0.0, 10.0, output=5.0)
    with pytest.raises(ValueError, match='finite error and dt > 0'):
        law.step(error, dt)
    assert law.output == law.integral == 5.0


def test_the_measurement_is_the_mean_of_the_finite_samples_since_the_last_take():
    from igp_sim.nodes.pi_control import SampleMean

    mean = SampleMean()
    assert mean.take() is None
    mean.add(np.array([1.0, 2.0, math.nan]))
    mean.add([3.0, math.inf])
    assert mean.take() == pytest.approx(2.0)
    assert mean.nonfinite == 2
    assert mean.take() is None


def test_a_messages_stream_time_counts_from_the_last_sample_before_it():
    from igp_sim.nodes.pi_control import message_dt

    t = np.arange(200, 400) / 20_000.0
    assert message_dt(t, 199 / 20_000.0) == pytest.approx(0.01, rel=1e-12)
    assert message_dt(t, None) == pytest.approx(0.01, rel=1e-12)  # its span, one sample more
    assert message_dt(np.arange(200) / 20_000.0, 0.5) == pytest.approx(0.01, rel=1e-12)
    assert message_dt(np.array([3.0]), None) == 0.0
