"""Design-study metrics: clipped groove tables, one pair's life against the stream and Radau,
the passage flows against the kernel, and invalid points recorded."""

import math

import numpy as np
import pytest
from radau_reference import cycle_reference

from igp_sim.core import kernel as K
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream import P_SCALE, PressureStream
from igp_sim.parameters import ModelParameters
from igp_sim.study.grooves import ModelCache
from igp_sim.study.life import pair_life
from igp_sim.study.metrics import evaluate, passage_flows, steady_metrics


@pytest.fixture(scope='module')
def clipping():
    cache = ModelCache(clip=True)
    cache.model(ModelParameters())
    return cache


@pytest.mark.parametrize('outlet, inlet, sides', [(0.002, 0.006, 1), (0.0, 0.0047, 2),
                                                  (-1.0, 0.003, 1), (0.008, -0.5, 2)])
def test_clipped_groove_tables_equal_a_fresh_build(clipping, outlet, inlet, sides):
    params = ModelParameters(groove_outlet_edge=outlet, groove_inlet_edge=inlet,
                             groove_sides=sides)
    fresh = PressureModel.build(params)
    built = clipping.stats['built']
    clipped = clipping.model(params)
    assert clipping.stats['built'] == built  # the geometry was not generated again
    for a, b in zip(clipped.tables, fresh.tables):
        assert np.abs(a - b).max() <= 1e-9 * max(np.abs(b).max(), 1e-12)
    np.testing.assert_array_equal(clipped.constants, fresh.constants)


def _stream_cycle_peaks(model, cycles=4, per_period=2000):
    """Per-cycle peaks of p1 and p2 as PressureStream reports them (cycles cut at each cell's
    birth, the first and the last left out), and the local angle of each peak."""
    period = model.geometry.mesh_period
    omega = model.params.speed
    stream = PressureStream(model, omega * per_period / period)
    chunk = stream.advance(cycles * per_period, omega, model.params.inlet_pressure,
                           model.params.outlet_pressure)
    theta = np.unwrap(chunk.angle)
    out = {}
    for name, (birth, _) in (('p1', model.life1), ('p2', model.life2)):
        p = getattr(chunk, name)
        pair = np.floor((theta - birth) / period).astype(int)
        peaks = []
        for k in np.unique(pair)[1:-1]:
            sel = pair == k
            i = int(np.nanargmax(np.where(sel, p, -np.inf)))
            peaks.append((p[i], theta[i] - k * period))
        out[name] = peaks
    return out


def test_pair_life_is_the_streams_steady_cycle():
    """The stream's per-cycle peaks repeat from the first complete cycle and equal the peaks
    of one pair's life (to the sampling of the two grids)."""
    model = PressureModel.build(ModelParameters(speed=300.0))
    metrics = steady_metrics(model)
    peaks = _stream_cycle_peaks(model)
    for name in ('p1', 'p2'):
        values = [v for v, _ in peaks[name]]
        assert len(values) >= 2
        # steady from the first cycle (the warm-started one within 1e-6, then to rounding)
        assert max(values) - min(values) <= 1e-5 * max(values)
        assert abs(values[-1] - values[-2]) <= 1e-12 * max(values)
        assert values[0] == pytest.approx(metrics[f'{name}_peak'], rel=1e-3)
        assert peaks[name][0][1] == pytest.approx(metrics[f'{name}_peak_angle'], abs=2e-3)


@pytest.mark.parametrize('changes', [
    {},
    {'groove_outlet_edge': 0.0035, 'groove_inlet_edge': 0.0025},
    {'speed': 400.0, 'outlet_pressure': 2e7},
    {'backlash': 4e-5, 'groove_outlet_edge': 0.004},
])
def test_peaks_within_half_a_percent_of_radau(changes, build_model):
    params = ModelParameters().replace(**changes)
    model = build_model(params)
    row = evaluate(changes, ModelCache(clip=True))
    ref = cycle_reference(model, params.speed, rtol=1e-8, atol=1e-2, points=4001)
    assert row['status'] == 'ok'
    for name in ('p1', 'p2'):
        p = np.where(np.isnan(ref[name]), -np.inf, ref[name])
        peak, angle = p.max(), ref['phi'][np.argmax(p)]
        assert row[f'{name}_peak'] == pytest.approx(peak, rel=5e-3)
        assert row[f'{name}_peak_angle'] == pytest.approx(angle, abs=0.01)
    # the minimum (a sharp dip as a cell opens to the inlet) to 1 % of the pressure scale of
    # the integrator's tolerance there, |p| + P_SCALE (11 kPa; 0.1-0.4 kPa off in these cases)
    low = min(np.nanmin(ref['p1']), np.nanmin(ref['p2']))
    assert row['p_min'] == pytest.approx(low, abs=1e-2 * (abs(low) + P_SCALE))


def test_passage_flows_balance_the_kernel_rates():
    """beta/V (-dV/dt - sum of the cell's passage flows) is the kernel's dp/dt."""
    # constant beta: the balance below is written with beta itself
    model = PressureModel.build(ModelParameters(groove_outlet_edge=0.003, air_fraction=0.0))
    phi, p1, p2, _ = pair_life(model, 801)
    flow, dp = passage_flows(model, phi, p1, p2)
    c = model.constants
    prm = model.params
    checked = 0
    for j in range(0, len(phi), 7):
        alive1, alive2 = not math.isnan(p1[j]), not math.isnan(p2[j])
        if not (alive1 or alive2) or phi[j] in model.events:
            continue
        f1, f2, *_ = K.pressure_rates(c, phi[j], p1[j] if alive1 else 0.0,
                                      p2[j] if alive2 else 0.0, prm.speed,
                                      prm.inlet_pressure, prm.outlet_pressure, alive1, alive2,
                                      *model.tables)
        v1, v2, _ = model.volumes(phi[j])
        beta = prm.bulk_modulus
        width = prm.face_width
        if alive1:
            rate = (c[K.C_A1 + 1] + 2 * phi[j] * c[K.C_A1 + 2]) * width * prm.speed
            mine = beta / v1 * (-rate - flow[0, j] - flow[1, j] - flow[2, j])
            assert mine == pytest.approx(f1, rel=1e-9, abs=1e-3)
        if alive2:
            rate = (c[K.C_A2 + 1] + 2 * phi[j] * c[K.C_A2 + 2]) * width * prm.speed
            mine = beta / v2 * (-rate - flow[3, j] - flow[4, j] + flow[2, j])
            assert mine == pytest.approx(f2, rel=1e-9, abs=1e-3)
        checked += 1
    assert checked > 50
    assert np.all(flow * dp >= 0)  # every passage dissipates


def test_loss_power_and_cavitation_respond_to_the_design():
    cache = ModelCache(clip=True)
    sealed = evaluate({'backlash': 0.0, 'groove_outlet_edge': -1.0, 'groove_inlet_edge': -1.0},
                      cache)
    assert sealed['status'] == 'ok'
    assert sealed['loss_power'] == 0.0  # no passage at all
    # constant beta, so that both designs cavitate (with the free-air default the wide inlet
    # groove refills the cells before they reach the cavitating pressure)
    wide = evaluate({'groove_outlet_edge': 0.002, 'groove_inlet_edge': 0.002,
                     'air_fraction': 0.0}, cache)
    narrow = evaluate({'groove_outlet_edge': 0.004, 'groove_inlet_edge': 0.004,
                       'air_fraction': 0.0}, cache)
    # grooves reaching further into the mesh throttle more flow at a lower peak
    assert wide['p1_peak'] < narrow['p1_peak']
    assert wide['loss_power'] > narrow['loss_power'] > 0
    period = 2 * math.pi / 13
    for row in (wide, narrow):
        assert 0.0 < row['cavitation_span'] <= period
    free_air = evaluate({'air_fraction': 0.01, 'inlet_pressure': -5e4}, cache)
    assert free_air['status'] == 'ok' and free_air['p_min'] >= 2000.0 - 101325.0 - 1.0


def test_invalid_points_are_recorded_with_their_reason():
    cache = ModelCache()
    row = evaluate({'teeth_ring': 14}, cache)
    assert row['status'].startswith('invalid: ') and 'teeth_ring' in row['status']
    assert math.isnan(row['p1_peak'])
    row = evaluate({'backlash': 5.0}, cache)
    assert 'backlash' in row['status'] and '[0, 0.001]' in row['status']
    assert evaluate({'speed': -10.0}, cache)['status'].startswith('invalid: speed')


def test_cavitating_angles_fold_onto_one_cycle():
    from igp_sim.study.metrics import _folded_span

    phi = np.linspace(-0.1, 0.7, 801)  # step 0.001 rad, a life longer than the period
    period = 0.5
    none = np.zeros_like(phi, dtype=bool)
    assert _folded_span(phi, none, period) == 0.0
    one = (phi >= 0.0995) & (phi <= 0.2005)  # 0.100 .. 0.200: 101 samples = 0.101 rad
    assert _folded_span(phi, one, period) == pytest.approx(0.101, abs=1e-3)
    # the same angles one period later (the next pair's cell) count once
    again = one | ((phi >= 0.5995) & (phi <= 0.7))
    assert _folded_span(phi, again, period) == pytest.approx(0.101, abs=1e-3)
    assert _folded_span(phi, ~none, period) == period
