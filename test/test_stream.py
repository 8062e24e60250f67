"""Semantics of ``PressureStream``: the sample grid, chunking, cell lives, the channel choice,
model changes at the next cell birth, warm start, and reverse rotation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from igp_sim.core import kernel as K
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream import PressureStream, StreamChunk
from igp_sim.parameters import ModelParameters

RATE = 20_000.0
W = 2500 * 2 * math.pi / 60  # rad/s


@pytest.fixture(scope='module')
def model() -> PressureModel:
    return PressureModel.build(ModelParameters())


def concat(chunks: list[StreamChunk]) -> dict[str, np.ndarray]:
    return {name: np.concatenate([getattr(c, name) for c in chunks])
            for name in ('t', 'angle', 'p1', 'p2', 'V1', 'V2', 'V')}


def run(model: PressureModel, sizes: list[int], speed: float = W, **kw) -> dict:
    s = PressureStream(model, RATE, **kw)
    return concat([s.advance(n, speed, 0.0, 1e7) for n in sizes])


def test_samples_lie_on_the_exact_grid_and_angles_are_wrapped(model: PressureModel) -> None:
    s = PressureStream(model, RATE, start_time=12.5, start_angle=6.0)
    out = concat([s.advance(n, W, 0.0, 1e7) for n in (1, 99, 300)])
    k = np.arange(400)
    np.testing.assert_array_equal(out['t'], 12.5 + k * (1.0 / RATE))
    assert s.samples_produced == 400 and s.next_time == pytest.approx(12.5 + 400 / RATE)
    unwrapped = 6.0 + np.concatenate([[0.0], np.cumsum(np.full(399, W / RATE))])
    np.testing.assert_allclose(s.angle, unwrapped[-1], rtol=1e-12)
    np.testing.assert_allclose(out['angle'], np.mod(unwrapped, 2 * math.pi), atol=1e-9)
    assert ((out['angle'] >= 0) & (out['angle'] < 2 * math.pi)).all()
    assert s.status == 'ok'


def test_result_does_not_depend_on_the_chunking(model: PressureModel) -> None:
    """At constant inputs the steps are chosen independently of the sample grouping."""
    whole = run(model, [600])
    rng = np.random.default_rng(5)
    sizes = [int(n) for n in rng.integers(1, 30, 20)]
    sizes.append(600 - sum(sizes))
    pieces = run(model, sizes)
    ones = run(model, [1] * 600)
    for name in whole:
        np.testing.assert_array_equal(whole[name], pieces[name])
        np.testing.assert_array_equal(whole[name], ones[name])


def test_each_channel_reports_the_newest_cell(model: PressureModel) -> None:
    """p is NaN exactly where its volume is; V1/V2 are the volumes of the most recently born
    cell of the kind (forward: the highest pair whose cell exists), V is V1 + V2 of the pair
    in which both exist."""
    out = run(model, [800])
    for p, v in (('p1', 'V1'), ('p2', 'V2')):
        np.testing.assert_array_equal(np.isnan(out[p]), np.isnan(out[v]))
    # each channel reports the most recently born cell: the highest pair whose cell exists
    period = model.geometry.mesh_period
    phi = np.concatenate([[0.0], np.cumsum(np.full(799, W / RATE))])
    for name, base, (birth, death) in (('V1', K.C_A1, model.life1), ('V2', K.C_A2, model.life2)):
        pair = np.floor((phi - birth) / period)
        local = phi - pair * period
        c = model.constants
        area = c[base] + local * (c[base + 1] + local * c[base + 2])
        expect = np.where(local <= death, area * c[K.C_FACE_WIDTH], np.nan)
        np.testing.assert_allclose(out[name], expect, rtol=1e-12)
    # V: V1 + V2 of the (newest) pair in which both exist
    v1, v2, both = model.volumes(phi - np.floor((phi - model.life2[0]) / period) * period)
    np.testing.assert_allclose(out['V'], both, rtol=1e-12)


def test_warm_start_puts_the_first_cells_on_their_periodic_solution(model: PressureModel
                                                                  ) -> None:
    """A stream started at angle a equals, within the integrator's accuracy, one started
    many samples earlier that arrives at a (its samples then fall on the same angles)."""
    early = PressureStream(model, RATE, start_angle=0.0)
    chunks = [early.advance(2001, W, 0.0, 1e7)]
    late = PressureStream(model, RATE, start_angle=early.angle)
    long = concat(chunks + [early.advance(199, W, 0.0, 1e7)])
    short = concat([late.advance(200, W, 0.0, 1e7)])
    np.testing.assert_array_equal(long['angle'][2000:], short['angle'])
    for name in ('p1', 'p2'):
        a, b = long[name][2000:2200], short[name][:200]
        np.testing.assert_array_equal(np.isnan(a[:1]), np.isnan(b[:1]))
        ok = np.isfinite(a) & np.isfinite(b)
        assert ok.sum() > 100
        scale = np.nanmax(np.abs(a))
        assert np.nanmax(np.abs(a[ok] - b[ok])) / scale < 5e-3


def test_a_new_model_applies_from_the_next_pair(model: PressureModel) -> None:
    changed = PressureModel.build(model.params.replace(backlash=3e-5))
    plain = PressureStream(model, RATE)
    other = PressureStream(model, RATE)
    first = [plain.advance(80, W, 0.0, 1e7), other.advance(80, W, 0.0, 1e7)]
    np.testing.assert_array_equal(first[0].p1, first[1].p1)
    other.set_model(changed)
    assert other.model is changed and other.params.backlash == 3e-5
    a = concat([plain.advance(400, W, 0.0, 1e7)])
    b = concat([other.advance(400, W, 0.0, 1e7)])
    # the pairs already admitted keep the old model: identical until the next pair enters
    period = model.geometry.mesh_period
    phi = plain.angle - (399 - np.arange(400)) * W / RATE
    entry = (math.floor((phi[0] - 1e-12 - model.span[0]) / period) + 1) * period + \
        changed.span[0]
    before = phi < entry - 1e-9
    assert before.sum() > 5 and (~before).sum() > 100
    for name in ('p1', 'p2', 'V1', 'V2', 'V'):
        np.testing.assert_array_equal(a[name][before], b[name][before])
    assert not np.allclose(a['p1'][~before], b['p1'][~before], equal_nan=True)
    with pytest.raises(ValueError, match='teeth_pinion'):
        other.set_parameters(model.params.replace(teeth_pinion=15, teeth_ring=21))


def test_inputs_are_checked(model: PressureModel) -> None:
    s = PressureStream(model, RATE)
    for bad in ((math.nan, 0.0, 1e7), (W, math.inf, 1e7), (W, 0.0, -math.inf)):
        with pytest.raises(ValueError, match='finite'):
            s.advance(1, *bad)
    with pytest.raises(ValueError):
        s.advance(-1, W, 0.0, 1e7)
    with pytest.raises(ValueError):
        PressureStream(model, 0.0)
    assert len(s.advance(0, W, 0.0, 1e7)) == 0 and s.samples_produced == 0


def test_standing_still_and_starting_again(model: PressureModel) -> None:
    s = PressureStream(model, RATE)
    a = concat([s.advance(50, W, 0.0, 1e7), s.advance(50, 0.0, 0.0, 1e7),
                s.advance(100, W, 0.0, 1e7)])
    np.testing.assert_array_equal(a['angle'][50:100], a['angle'][49])
    assert np.isfinite(a['p1'][:100]).all() or np.isfinite(a['p2'][:100]).all()
    # at rest the cells keep their volume and settle (their pressures stay bounded)
    assert np.nanmax(np.abs(a['p1'][50:100])) < 2e8
    assert s.status == 'ok'


@pytest.mark.parametrize('stop, settled', [
    (3000, 'outlet'),  # both cells open to the outlet groove
    (3120, 'sealed'),  # both trapped: they share their pressure through the backlash
    (3360, 'split'),  # V1 on the outlet, V2 on the inlet
])
def test_a_standing_pump_settles_each_cell_onto_its_equilibrium(model: PressureModel, stop: int,
                                                               settled: str) -> None:
    """At rest (free air, the default) each cell relaxes to the pressure its passages hold it
    at, and stays there: no NaN, no failed step, and no drift beyond the cell's own error
    tolerance (RTOL (|p| + P_SCALE), 4.8 kPa at 0.2 MPa). A cell on the inlet holds the inlet
    pressure to 1 %: with the tolerance scaled by the outlet pressure (40 kPa) it wandered
    0.193-0.204 MPa."""
    from igp_sim.core.stream import P_SCALE, RTOL
    p_in, p_out = 2e5, 1e7
    s = PressureStream(model, RATE)
    moving = s.advance(stop, W, p_in, p_out)
    rest = concat([s.advance(20_000, 0.0, p_in, p_out) for _ in range(3)])
    assert s.status == 'ok'
    p1, p2 = rest['p1'][-20_000:], rest['p2'][-20_000:]  # the third second at rest
    assert np.isfinite(p1).all() and np.isfinite(p2).all()
    tolerance = RTOL * (p_in + P_SCALE)
    if settled == 'outlet':
        assert abs(moving.p1[-1] - p_out) > 5e5  # it had somewhere to go
        np.testing.assert_allclose([p1[-1], p2[-1]], p_out, rtol=1e-6)
    elif settled == 'sealed':
        assert moving.p1[-1] > 5e7 and moving.p1[-1] != moving.p2[-1]
        np.testing.assert_allclose(p2, p1, rtol=1e-9)  # equal through the backlash
        assert np.ptp(p1) < 1e-6 * p1[0]  # and held: nothing leaks to a port
    else:
        np.testing.assert_allclose(p1[-1], p_out, rtol=1e-6)
        assert np.max(np.abs(p2 - p_in)) < min(tolerance, 0.01 * p_in)
        assert np.ptp(p2) < 0.005 * p_in


def backward_reference(model: PressureModel, omega: float, p_in: float, p_out: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One pair turning backward at constant omega < 0 from the top of its span, cells born at
    the inlet pressure: Radau (rtol 1e-10) in drive angle, p1 and p2 on a fine grid."""
    lo_span, hi_span = model.span
    events = sorted(model.events, reverse=True)
    (b1, d1), (b2, d2) = model.life1, model.life2
    grid = np.linspace(hi_span, lo_span, 40001)
    out = np.full((2, len(grid)), np.nan)
    state = [math.nan, math.nan]
    for hi, lo in zip(events[:-1], events[1:]):
        mid = 0.5 * (hi + lo)
        alive = (b1 <= mid <= d1, b2 <= mid <= d2)
        state = [(p_in if math.isnan(x) else x) if a else math.nan
                 for x, a in zip(state, alive)]

        def rates(phi, y, _a=alive, _lo=lo, _hi=hi):
            phi = min(max(phi, _lo + 1e-12), _hi - 1e-12)
            r = K.pressure_rates(model.constants, phi, y[0], y[1], omega, p_in, p_out, _a[0],
                                 _a[1], *model.tables)
            return np.array(r[:2]) / omega, np.array([[r[2], r[3]], [r[4], r[5]]]) / omega

        y0 = [x if a else 0.0 for x, a in zip(state, alive)]
        sol = solve_ivp(lambda p, y: rates(p, y)[0], (hi, lo), y0, method='Radau',
                        jac=lambda p, y: rates(p, y)[1], rtol=1e-10, atol=1e-3,
                        dense_output=True)
        assert sol.success
        inside = (grid <= hi) & (grid >= lo)
        values = sol.sol(grid[inside])
        for i in range(2):
            if alive[i]:
                out[i, inside] = values[i]
        state = [sol.y[i, -1] if alive[i] else math.nan for i in range(2)]
    return grid[::-1], out[0, ::-1], out[1, ::-1]


def test_reverse_rotation_matches_a_backward_reference(model: PressureModel) -> None:
    """Turning backward, pairs enter from the top of their span, cells are born at the inlet
    pressure and each channel reports the cell that entered last (the lowest pair)."""
    omega = -W
    s = PressureStream(model, RATE, start_angle=10.0)
    out = concat([s.advance(200, omega, 0.0, 1e7) for _ in range(4)])
    assert s.status == 'ok'
    grid, r1, r2 = backward_reference(model, omega, 0.0, 1e7)
    period = model.geometry.mesh_period
    phi = 10.0 + np.concatenate([[0.0], np.cumsum(np.full(799, omega / RATE))])
    for name, ref, (birth, death) in (('p1', r1, model.life1), ('p2', r2, model.life2)):
        pair = np.ceil((phi - death) / period)  # the lowest pair whose cell exists
        local = phi - pair * period
        expect = np.where(local >= birth, np.interp(local, grid, ref), np.nan)
        got = out[name]
        np.testing.assert_array_equal(np.isnan(got), np.isnan(expect))
        # per-cycle peaks within 0.5 % (the first cycle may have been cut by the start)
        peaks_got, peaks_ref = [], []
        for k in np.unique(pair)[1:-1]:
            sel = pair == k
            peaks_got.append(np.nanmax(got[sel]))
            peaks_ref.append(np.nanmax(expect[sel]))
        assert len(peaks_ref) >= 3
        np.testing.assert_allclose(peaks_got, peaks_ref, rtol=5e-3)


def test_reversing_keeps_every_existing_cell_reported(model: PressureModel) -> None:
    """Forward, then backward over the same cells: the pairs that were not reported (and not
    integrated) going forward are brought back when their cells are the newest again."""
    s = PressureStream(model, RATE)
    fwd = concat([s.advance(200, W, 0.0, 1e7) for _ in range(3)])
    back = concat([s.advance(200, -W, 0.0, 1e7) for _ in range(3)])
    assert s.status == 'ok'
    for name, vol in (('p1', 'V1'), ('p2', 'V2')):
        for out in (fwd, back):
            np.testing.assert_array_equal(np.isnan(out[name]), np.isnan(out[vol]))
        assert np.nanmax(np.abs(back[name])) < 2e8
    # backward, the angle retraces the forward samples
    np.testing.assert_allclose(np.diff(np.unwrap(back['angle'])), -W / RATE, rtol=1e-9)
    np.testing.assert_allclose(back['angle'][398], fwd['angle'][200], atol=1e-9)


def test_running_out_of_pair_slots_grows_them_without_changing_the_samples(
        model: PressureModel) -> None:
    """White box: the slots are sized from the models' spans; if they were too few, the warm
    start is redone, or the chunk resumed at the sample where a new pair found none free,
    with more slots."""
    # at angle 0 two pairs are alive (the warm start is short of a slot); at 0.25 rad one is,
    # and the next one enters 0.1 rad later (the chunk is short of one)
    for start, first in ((0.0, 0), (0.25, 1)):
        a = concat([PressureStream(model, RATE, start_angle=start).advance(400, W, 0.0, 1e7)])
        s = PressureStream(model, RATE, start_angle=start)
        chunks = [s.advance(first, W, 0.0, 1e7)]
        s._slots = s._slots._replace(ints=s._slots.ints[:1].copy(),
                                     state=s._slots.state[:1].copy())
        if first == 0:
            s._warm = False  # redo the warm start with the single slot
        chunks.append(s.advance(400 - first, W, 0.0, 1e7))
        b = concat(chunks)
        assert s.slots.ints.shape[0] > 1
        for name in a:
            np.testing.assert_array_equal(a[name], b[name])
