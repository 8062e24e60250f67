"""The orifice outlet circuit (docs/model.md section 10): an outlet volume filled by the
delivered flow and drained through a load orifice and a relief valve, the outlet pressure a
state of the stream. Checked against the orifice law, an independent ODE of the circuit, the
relief law, and for determinism and refusals.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from igp_sim.core.stream import PressureStream
from igp_sim.parameters import ATMOSPHERIC_PRESSURE, ModelParameters, ParameterError

RATE = 20_000.0
ORIFICE = ModelParameters(circuit='orifice')


@pytest.fixture(scope='module')
def model(build_model):
    return build_model(ORIFICE)


def _flow_coefficient(prm: ModelParameters) -> float:
    return prm.discharge_coeff * math.sqrt(2.0 / prm.density)


def _period_samples(model, periods: int = 10) -> int:
    return int(round(model.geometry.mesh_period / model.params.speed * RATE * periods))


@pytest.fixture(scope='module')
def steady(model):
    """A stream run into steady state (0.3 s), then 40 whole mesh periods."""
    s = PressureStream(model, RATE)
    s.advance(6000, model.params.speed, 0.0, 1e7)
    return s, s.advance(_period_samples(model, 40), model.params.speed, 0.0, 1e7)


def test_steady_outlet_pressure_obeys_the_orifice_law(model, steady):
    _, chunk = steady
    prm = model.params
    q = float(np.mean(chunk.flow))
    p = float(np.mean(chunk.outlet_pressure))
    # (the delivered volume of a sample interval is the trapezoid of the flow at its ends:
    # the mean over a mesh period scatters by about 1e-3 with where the samples fall)
    assert p == pytest.approx((q / (_flow_coefficient(prm) * prm.load_area)) ** 2, rel=5e-4)
    assert 9.9e6 < p < 1.01e7  # the defaults: about 10 MPa at 1500 rpm
    # the ripple the mesh puts on it, and the torque of a pump at that pressure
    assert 2e4 < np.ptp(chunk.outlet_pressure) < 3e5
    assert np.mean(chunk.torque) * prm.speed > p * q


def test_a_load_step_moves_the_pressure_with_the_circuit_time_constant(model, steady):
    """After a step of the load area the per-period mean of the outlet pressure follows the
    circuit's own ODE, (V_o / beta_eff(p)) dp/dt = Q - q_load(p), with Q the pump's mean
    flow (integrated here with scipy, independently of the stream's backward Euler)."""
    s, before = steady
    prm = model.params
    area = 4.6e-6
    q = float(np.mean(before.flow))
    per = _period_samples(model) // 10
    chunk = s.advance(per * 60, prm.speed, 0.0, 0.0, load_area=area)
    mean_p = chunk.outlet_pressure.reshape(60, per).mean(axis=1)
    t = np.arange(1, 60 * per + 1) / RATE  # sample j of the chunk ends interval j
    k = _flow_coefficient(prm)

    def beta(p: float) -> float:
        u = p + ATMOSPHERIC_PRESSURE
        x = prm.air_fraction * ATMOSPHERIC_PRESSURE / u
        return prm.bulk_modulus * (1 + x) / (1 + x * prm.bulk_modulus / u)

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        return np.array([(q - k * area * math.sqrt(max(y[0], 0.0))) * beta(y[0]) /
                         prm.outlet_volume])

    p0 = float(np.mean(before.outlet_pressure))
    ref = solve_ivp(rhs, (0.0, t[-1]), [p0], rtol=1e-9, atol=1.0, dense_output=True)
    expected = ref.sol(t)[0].reshape(60, per).mean(axis=1)
    step = p0 - expected[-1]
    assert step > 1.5e6
    assert np.max(np.abs(mean_p - expected)) < 0.02 * step


def test_a_small_load_step_has_the_time_constant_of_volume_and_bulk_modulus(build_model):
    """tau = (V_o / beta_eff) / (dq_load/dp) = (V_o / beta_eff) 2 p / Q for a small step (a
    larger outlet volume than the default, so that tau spans several mesh periods)."""
    m = build_model(ORIFICE.replace(outlet_volume=1e-3))
    prm = m.params
    s = PressureStream(m, RATE)
    s.advance(int(0.4 * RATE), prm.speed, 0.0, 1e7)
    per = _period_samples(m, 1)
    before = s.advance(per * 10, prm.speed, 0.0, 1e7)
    q = float(np.mean(before.flow))
    p0 = float(np.mean(before.outlet_pressure))
    area = prm.load_area * 1.02
    p1 = (q / (_flow_coefficient(prm) * area)) ** 2
    tau = prm.outlet_volume / prm.bulk_modulus * 2 * p1 / q  # (free air: beta_eff ~ beta)
    assert 0.02 < tau < 0.05
    chunk = s.advance(per * 60, prm.speed, 0.0, 1e7, load_area=area)
    mean_p = chunk.outlet_pressure[:per * 60].reshape(60, per).mean(axis=1)
    t_mid = (np.arange(60) + 0.5) * per / RATE
    fraction = (p0 - mean_p) / (p0 - p1)
    crossed = np.interp(1 - math.exp(-1), fraction, t_mid)  # (fraction increases)
    assert crossed == pytest.approx(tau, rel=0.05)


def test_a_closed_load_is_held_by_the_relief_valve(build_model):
    m = build_model(ORIFICE.replace(load_area=0.0))
    s = PressureStream(m, RATE)
    s.advance(4000, m.params.speed, 0.0, 1e7)
    chunk = s.advance(_period_samples(m, 40), m.params.speed, 0.0, 1e7)
    prm = m.params
    p = float(np.mean(chunk.outlet_pressure))
    expected = prm.relief_pressure + float(np.mean(chunk.flow)) / prm.relief_gradient
    assert p == pytest.approx(expected, rel=2e-4)


def test_samples_do_not_depend_on_the_chunking(model):
    def run(chunks: list[int]) -> np.ndarray:
        s = PressureStream(model, RATE)
        parts = []
        done = 0
        for n in chunks:
            area = 4.14e-6 if done < 700 else 3.5e-6  # a load step at sample 700
            c = s.advance(n, 300.0, 0.0, 0.0, load_area=area)
            done += n
            parts.append(np.vstack([c.p1, c.p2, c.flow, c.torque, c.outlet_pressure]))
        return np.hstack(parts)

    a = run([700, 700])
    b = run([1, 349, 350, 1, 699])
    np.testing.assert_array_equal(a, b)


def test_load_area_acts_from_the_next_interval(model):
    a, b = PressureStream(model, RATE), PressureStream(model, RATE)
    a.advance(200, 157.0, 0.0, 1e7)
    b.advance(200, 157.0, 0.0, 1e7)
    ca = a.advance(5, 157.0, 0.0, 1e7)
    cb = b.advance(5, 157.0, 0.0, 1e7, load_area=2e-6)
    assert ca.outlet_pressure[0] < cb.outlet_pressure[0]  # the interval up to sample 0 of it
    assert b.outlet_pressure == cb.outlet_pressure[-1]


def test_refusals(model):
    s = PressureStream(model, RATE)
    for bad in (-1e-6, math.nan, 1.0):
        with pytest.raises(ParameterError, match='load_area'):
            s.advance(10, 157.0, 0.0, 1e7, load_area=bad)
    with pytest.raises(ValueError, match='needs delivery'):
        PressureStream(model, RATE, delivery=False)
    s.advance(10, 157.0, 0.0, 1e7)
    with pytest.raises(ValueError, match='circuit cannot change'):
        s.set_parameters(model.params.replace(circuit='fixed'))
    with pytest.raises(ParameterError, match='circuit'):
        ModelParameters(circuit='tank')


def test_a_load_step_by_parameter_equals_one_by_argument(model):
    """``set_parameters`` with a new load area (the pairs' equations unchanged: the same model
    row, the record kept) gives the samples of ``advance(load_area=)``, bit for bit."""
    a, b = PressureStream(model, RATE), PressureStream(model, RATE)
    a.advance(500, 157.0, 0.0, 1e7)
    b.advance(500, 157.0, 0.0, 1e7)
    a.set_parameters(model.params.replace(load_area=3e-6))
    ca = a.advance(800, 157.0, 0.0, 1e7)
    cb = b.advance(800, 157.0, 0.0, 1e7, load_area=3e-6)
    for name in ('p1', 'p2', 'flow', 'torque', 'outlet_pressure'):
        np.testing.assert_array_equal(getattr(ca, name), getattr(cb, name))
    assert ca.outlet_pressure[-1] > 1.2e7
