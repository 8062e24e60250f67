"""Delivered flow and shaft torque (docs/model.md section 10) against independent references:
the outlines (polygon areas), the closed-form displacement, Radau, the energy balance, and
the stream's own samples.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from igp_sim.core import kernel as K
from igp_sim.core.cycle import simulate_cycle
from igp_sim.core.cycle_delivery import cycle_delivery, period_angles
from igp_sim.core.delivery import chamber_series
from igp_sim.core.displacement import displacement_per_period, displacement_per_revolution
from igp_sim.core.polygon import line_cut, outline_chain, shoelace
from igp_sim.core.stream import DELIVERY_CHANNELS, PressureStream
from igp_sim.parameters import ATMOSPHERIC_PRESSURE, ModelParameters
from igp_sim.study.life import pair_life
from igp_sim.study.metrics import passage_flows

RATE = 20_000.0


@pytest.fixture(scope='module')
def radau_delivery(model):
    """The default pump's delivery from the Radau cycle (10 MPa, 1500 rpm)."""
    r = simulate_cycle(model, angles=period_angles(model))
    return r, cycle_delivery(model, r.phi, r.p1, r.p2, r.speed, r.inlet_pressure,
                             r.outlet_pressure)


def _chamber_polygon_area(model, phi: float, ray_angle: float) -> tuple[float, float, float]:
    """Area (m^2) of the outlet chamber cut from the outlines between the outlet-most end of
    the trapped region and a fixed ray from O1 at ``ray_angle``, and the radii of the ray's
    hits on the pinion (about O1) and the ring (about O2)."""
    g, prof, c = model.geometry, model.profiles, model.constants
    rb, pb = g.base_radius_pinion, g.base_pitch
    aw = g.working_pressure_angle
    origin = np.array(g.pitch_point)
    first = g.contact_limits_drive()[0]
    newest = first - (first + rb * phi) % pb  # the newest drive contact's offset from P
    n = round((newest + rb * phi) / pb)  # its pair
    local = -newest / rb
    pin, ring = prof.pinion_polygon(phi), prof.ring_polygon(phi)
    if c[K.C_BIRTH1] <= local <= c[K.C_DEATH1]:  # its V1 open to the outlet: the gap cut
        coast = np.array([math.cos(aw), math.sin(aw)])
        u0 = g.back_flank_offset + n * pb - rb * phi
        mesh_pin = line_cut(pin, origin, coast, u0 - g.params.backlash)
        mesh_ring = line_cut(ring, origin, coast, u0)
    else:
        drive = np.array([math.cos(aw), -math.sin(aw)])
        mesh_pin = line_cut(pin, origin, drive, newest)
        mesh_ring = line_cut(ring, origin, drive, newest)
    ray = np.array([math.cos(ray_angle), math.sin(ray_angle)])
    hit_pin = line_cut(pin, np.zeros(2), ray, g.tip_radius_pinion)
    hit_ring = line_cut(ring, np.zeros(2), ray, float(np.linalg.norm(hit_pin.point)) + 1e-4)
    poly = np.vstack([outline_chain(pin, hit_pin, mesh_pin),
                      outline_chain(ring, hit_ring, mesh_ring)[::-1]])
    return (abs(shoelace(poly)), float(np.linalg.norm(hit_pin.point)),
            float(np.linalg.norm(hit_ring.point - np.array(g.ring_center))))


def test_outlet_chamber_rate_is_the_derivative_of_its_polygon(model):
    """-dA_out/dphi of the kinematic rule against the numerical derivative of the chamber's
    polygon cut from the outlines by a fixed ray on the outlet side (a fixed cut sweeps
    nothing; its ends' radii enter the rule as the tip radii do at the crescent)."""
    g = model.geometry
    k = g.speed_ratio
    ray_angle = math.pi / 2 - 0.7
    h = 2e-4
    phis = 0.3 + g.mesh_period * np.linspace(0.03, 0.97, 12)
    rates = np.zeros(len(phis))
    chamber_series(model.constants, phis, rates)
    for phi, rate in zip(phis, rates):
        _, r1, r2 = _chamber_polygon_area(model, phi, ray_angle)
        numeric = -(_chamber_polygon_area(model, phi + h, ray_angle)[0]
                    - _chamber_polygon_area(model, phi - h, ray_angle)[0]) / (2 * h)
        # the rule with the ray's hits in place of the tip circles
        expected = rate - 0.5 * (g.tip_radius_pinion**2 - r1**2) \
            + 0.5 * k * (g.tip_radius_ring**2 - r2**2)
        assert numeric == pytest.approx(expected, abs=1e-4 * abs(rate)), phi


def test_displacement_in_closed_form_is_the_volume_the_outlines_carry(build_model):
    for params in (ModelParameters(), ModelParameters(tip_convention='iso', backlash=0.0)):
        m = build_model(params)
        closed = displacement_per_revolution(m.geometry)
        outlines = params.teeth_pinion * displacement_per_period(m.profiles, m.cells)
        assert closed == pytest.approx(outlines, rel=1e-6)
    # the paper's pair: 15.59 cm^3 per revolution
    assert displacement_per_revolution(build_model().geometry) == pytest.approx(15.594e-6,
                                                                                rel=1e-4)


def _beta_eff(p: np.ndarray, prm: ModelParameters) -> np.ndarray:
    """The free-air bulk modulus of docs/model.md section 5, written out again."""
    u = np.maximum(p + ATMOSPHERIC_PRESSURE, 2000.0)
    x = prm.air_fraction * (ATMOSPHERIC_PRESSURE / u) ** (1 / prm.polytropic_index)
    return prm.bulk_modulus * (1 + x) / (1 + x * prm.bulk_modulus / (prm.polytropic_index * u))


def test_energy_balance_over_a_mesh_period(model, radau_delivery):
    """mean(T w) = (p_out - p_in) mean(Q) + the orifices' dissipation + the compression work of
    the trapped oil, each from the Radau cycle independently of the delivery code."""
    r, d = radau_delivery
    prm = model.params
    w, dp_ports = r.speed, r.outlet_pressure - r.inlet_pressure
    period = model.geometry.mesh_period
    flow, drop = passage_flows(model, r.phi, r.p1, r.p2)  # its own vectorised orifice law
    loss = np.trapezoid((flow * drop).sum(axis=0), r.phi) / period
    compression = 0.0
    for p, v in ((r.p1, r.V1), (r.p2, r.V2)):
        ok = ~np.isnan(p)
        pp, vv = p[ok], v[ok]
        f = (pp - r.inlet_pressure) * vv / _beta_eff(pp, prm)
        compression += float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(pp)))
    compression *= w / period  # one pair's life per mesh period
    power = float(np.mean(d.torque)) * w
    hydraulic = dp_ports * float(np.mean(d.flow))
    assert power > hydraulic
    assert compression < 0  # the oil compressed at the outlet expands into the inlet
    # (the means over the period's samples of a flow and a torque that jump at each birth:
    # about 0.2 W of quadrature error at 960 samples per period)
    assert power == pytest.approx(hydraulic + loss + compression, abs=0.05 * loss)
    assert float(np.mean(d.loss)) == pytest.approx(loss, rel=2e-3)


def test_summary_of_the_default_pump(radau_delivery):
    _, d = radau_delivery
    s = d.summary()
    assert s['displacement'] == pytest.approx(s['displacement_outlines'], rel=1e-6)
    ideal = s['displacement'] * d.speed / (2 * math.pi)
    assert s['flow_mean'] == pytest.approx(ideal, rel=3e-3)
    assert s['volumetric_efficiency'] == pytest.approx(s['flow_mean'] / ideal)
    assert 0.99 < s['volumetric_efficiency'] < 1.0
    # the torque of an ideal pump, D dp / (2 pi), plus the losses
    assert s['torque_mean'] == pytest.approx(s['displacement'] * 1e7 / (2 * math.pi), rel=2e-3)
    assert s['flow_ripple'] == pytest.approx(np.ptp(d.flow) / np.mean(d.flow))
    assert s['cross_port_flow'] == 0.0  # the default grooves never join the ports


def test_narrow_grooves_join_the_ports_through_the_cell(build_model, radau_delivery):
    """The optimiser's trap (edges 1.06 / 1.53 mm): flow from the outlet to the inlet through
    the cells, and the volumetric efficiency drops by about as much."""
    m = build_model(ModelParameters(groove_outlet_edge=1.06e-3, groove_inlet_edge=1.53e-3))
    phi, p1, p2, failures = pair_life(m, angles=period_angles(m))
    assert failures == 0
    s = cycle_delivery(m, phi, p1, p2, m.params.speed, 0.0, 1e7).summary()
    base = radau_delivery[1].summary()
    ideal = s['displacement'] * m.params.speed / (2 * math.pi)
    assert s['cross_port_flow'] > 0.01 * ideal
    lost = (base['volumetric_efficiency'] - s['volumetric_efficiency']) * ideal
    assert lost == pytest.approx(s['cross_port_flow'], rel=0.5)


def test_the_compiled_life_and_radau_agree(model, radau_delivery):
    _, d = radau_delivery
    phi, p1, p2, _ = pair_life(model, angles=period_angles(model))
    life = cycle_delivery(model, phi, p1, p2, model.params.speed, 0.0, 1e7)
    assert np.mean(life.flow) == pytest.approx(np.mean(d.flow), rel=1e-3)
    assert np.mean(life.torque) == pytest.approx(np.mean(d.torque), rel=1e-3)


def test_the_stream_delivers_what_the_cycle_does(model, radau_delivery):
    """Over whole mesh periods in steady state the stream's flow and torque have the cycle's
    means, and its samples follow the cycle's curve (periodic in the mesh period)."""
    _, d = radau_delivery
    s = PressureStream(model, RATE)
    period_samples = 1000  # 24 mesh periods of 1500 rpm... whole ones below
    chunk = s.advance(period_samples * 4, model.params.speed, 0.0, 1e7)
    t_period = model.geometry.mesh_period / model.params.speed
    whole = int(round(20 * t_period * RATE))
    rows = chunk.delivery_rows()
    assert rows.shape == (len(chunk), len(DELIVERY_CHANNELS))
    tail = slice(len(chunk) - whole, len(chunk))
    assert np.mean(chunk.flow[tail]) == pytest.approx(np.mean(d.flow), rel=2e-3)
    assert np.mean(chunk.torque[tail]) == pytest.approx(np.mean(d.torque), rel=2e-3)
    # the samples on the cycle's curve: the drive angle folded onto the cycle's period
    lo = d.phi[0]
    phase = np.mod(chunk.angle[tail] - lo, model.geometry.mesh_period) + lo
    curve = np.interp(phase, np.append(d.phi, lo + model.geometry.mesh_period),
                      np.append(d.flow, d.flow[0]))
    assert np.median(np.abs(chunk.flow[tail] - curve)) < 2e-3 * np.mean(d.flow)
    assert np.all(chunk.outlet_pressure == 1e7)


def test_delivery_leaves_the_pressures_bit_identical(model):
    """Integrating the pairs nobody reports (for the flow and torque) does not change the
    reported samples, bit for bit, through changes of the speed and the port pressures, in
    messages of 20 samples (only a reversal differs: the unseen cells are integrated rather
    than brought up at the mean speed); without delivery flow and torque are NaN."""
    segments = [(157.08, 0.0, 1e7, 4000), (300.0, 0.0, 1e7, 3000), (300.0, 1e5, 2e7, 2000),
                (420.0, 0.0, 1e7, 2000)]
    out = []
    for delivery in (True, False):
        s = PressureStream(model, RATE, delivery=delivery)
        p, v, d = np.zeros((20, 4)), np.zeros((20, 5)), np.zeros((20, 5))
        rows = []
        for w, p_in, p_out, n in segments:
            for _ in range(n // 20):
                s.advance_rows(20, w, p_in, p_out, p, v, delivery_rows=d)
                rows.append(np.hstack([p, v, d]))
        out.append(np.vstack(rows))
    with_delivery, without = out
    np.testing.assert_array_equal(with_delivery[:, :9], without[:, :9])
    assert np.isnan(without[:, 11:13]).all()
    assert np.isfinite(with_delivery[:, 11:14]).all()
    np.testing.assert_array_equal(with_delivery[:, 13], without[:, 13])  # the outlet pressure
