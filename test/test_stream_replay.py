"""Replay of a recorded tooth-pair life (``PressureStream`` at constant inputs): the samples
equal those of a stream that integrates every pair (``replay=False``) to rounding, across
speeds, both directions, input changes in the middle of a life, rest, model changes and a
record that has to grow; and they stay independent of the grouping into calls."""

from __future__ import annotations

import math

import numpy as np
import pytest

from igp_sim.core import stepping as S
from igp_sim.core import stream_layout as M
from igp_sim.core.bundles import Inputs, PairModel, Tolerance
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream import PressureStream
from igp_sim.parameters import ModelParameters
from igp_sim.study import life as L

RPM = 2 * math.pi / 60
P_OUT = 1e7
#: replayed and integrated samples agree to this, relative to the outlet pressure
RELATIVE = 1e-9


@pytest.fixture(scope='module')
def model() -> PressureModel:
    return PressureModel.build(ModelParameters())


@pytest.fixture(scope='module')
def other(model: PressureModel) -> PressureModel:
    return PressureModel.build(model.params.replace(backlash=3e-5))


def run(model: PressureModel, rate: float, plan: list, replay: bool = True,
        watch: list | None = None) -> np.ndarray:
    """p1, p2, V1, V2, V (5 x n) over ``plan``: (n, speed, p_in, p_out) chunks, or a model
    (set_model). ``watch`` collects, after each chunk, the replaying slots' count."""
    s = PressureStream(model, rate, replay=replay)
    out = []
    for item in plan:
        if isinstance(item, PressureModel):
            s.set_model(item)
            continue
        c = s.advance(*item)
        out.append(np.vstack([c.p1, c.p2, c.V1, c.V2, c.V]))
        if watch is not None:
            ints = s.slots.ints
            active = ints[:, M.I_ACTIVE] == 1
            watch.append(int(((ints[:, M.I_REPLAY] >= 0) & active).sum()))
    return np.hstack(out)


def assert_same(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_array_equal(a[2:], b[2:])  # volumes: no integration
    assert np.nanmax(np.abs(a[:2] - b[:2])) <= RELATIVE * P_OUT


@pytest.mark.parametrize('rpm', [1500, 3000, 6000, -1500, -3000, -6000])
def test_replay_equals_integration_at_constant_inputs(model: PressureModel, rpm: int) -> None:
    """Over about 100 mesh periods at 20 kHz, most pairs replaying the record."""
    watch: list[int] = []
    plan = [(200, rpm * RPM, 0.0, P_OUT)] * int(40 * 1500 / abs(rpm))
    fast = run(model, 20_000.0, plan, watch=watch)
    assert sum(watch) > 0.8 * len(watch)  # replaying pairs after almost every chunk
    assert_same(fast, run(model, 20_000.0, plan, replay=False))


def test_replay_equals_integration_at_100_khz(model: PressureModel) -> None:
    plan = [(100, 6000 * RPM, 0.0, P_OUT)] * 200
    assert_same(run(model, 100_000.0, plan), run(model, 100_000.0, plan, replay=False))


def test_replay_through_input_changes_rest_and_reversal(model: PressureModel) -> None:
    """Inputs changing in the middle of replayed lives (speed, port pressures, rest, reverse
    rotation): the replaying pairs are integrated on from their states and a new record is
    made at the new inputs."""
    w = 3000 * RPM
    plan = ([(200, w, 0.0, P_OUT)] * 5 + [(37, 1.3 * w, 0.0, P_OUT)] +
            [(200, 1.3 * w, 1e5, 2e7)] * 4 + [(13, 0.0, 0.0, P_OUT)] +
            [(200, w, 0.0, P_OUT)] * 4 + [(200, -w, 0.0, P_OUT)] * 5 +
            [(7, -w, 0.0, 1.5e7)] + [(200, -w, 0.0, 1.5e7)] * 3 +
            [(200, 0.5 * w, 0.0, P_OUT)] * 4 +
            [(20, w * (0.5 + 0.01 * i), 0.0, P_OUT) for i in range(100)])
    watch: list[int] = []
    fast = run(model, 20_000.0, plan, watch=watch)
    assert sum(watch) > 0
    slow = run(model, 20_000.0, plan, replay=False)
    np.testing.assert_array_equal(np.isnan(fast), np.isnan(slow))
    assert np.nanmax(np.abs(fast[:2] - slow[:2])) <= RELATIVE * 2e7


def test_replay_across_model_changes(model: PressureModel, other: PressureModel) -> None:
    """A new model applies from the next pair on; pairs of the old model finish their lives
    as before, and the pairs of the new one are recorded and replayed afresh."""
    w = 3000 * RPM
    plan = ([(200, w, 0.0, P_OUT)] * 5 + [other] + [(150, w, 0.0, P_OUT)] * 5 + [model] +
            [(3, w, 0.0, P_OUT), other, (200, w, 0.0, P_OUT)] + [(111, w, 0.0, P_OUT)] * 6)
    watch: list[int] = []
    fast = run(model, 20_000.0, plan, watch=watch)
    assert sum(watch) > 0
    assert_same(fast, run(model, 20_000.0, plan, replay=False))


def test_a_record_too_short_grows(model: PressureModel, monkeypatch: pytest.MonkeyPatch
                                  ) -> None:
    """With room for 4 state changes the first recording overflows, the record is made
    longer (doubled) until a life fits, and the samples do not change."""
    monkeypatch.setattr(M, 'RECORD_ROWS', 4)
    s = PressureStream(model, 20_000.0)
    plan = [(200, 3000 * RPM, 0.0, P_OUT)] * 20
    chunks = [s.advance(*item) for item in plan]
    fast = np.vstack([np.concatenate([c.p1 for c in chunks]),
                      np.concatenate([c.p2 for c in chunks])])
    assert s.slots.record.shape[0] >= 32 and s.slots.counters[M.N_RECORD] == M.REC_DONE
    slow = run(model, 20_000.0, plan, replay=False)[:2]
    np.testing.assert_array_equal(np.isnan(fast), np.isnan(slow))
    assert np.nanmax(np.abs(fast - slow)) <= RELATIVE * P_OUT


def test_replay_does_not_depend_on_the_grouping_and_repeats_bit_for_bit(
        model: PressureModel) -> None:
    rng = np.random.default_rng(11)
    sizes = [int(n) for n in rng.integers(1, 60, 150)]
    total = sum(sizes)
    w = 6000 * RPM
    pieces = run(model, 20_000.0, [(n, w, 0.0, P_OUT) for n in sizes])
    whole = run(model, 20_000.0, [(total, w, 0.0, P_OUT)])
    again = run(model, 20_000.0, [(total, w, 0.0, P_OUT)])
    rows = np.empty((total, 4)), np.empty((total, 5))
    s = PressureStream(model, 20_000.0)
    done = 0
    for n in sizes:
        s.advance_rows(n, w, 0.0, P_OUT, *rows, row=done)
        done += n
    np.testing.assert_array_equal(whole, pieces)
    np.testing.assert_array_equal(whole, again)
    np.testing.assert_array_equal(whole[:2], rows[0][:, 2:].T)


def test_a_pair_life_takes_the_same_steps_on_any_sample_grid() -> None:
    """What replay rests on: one pair's life read on a coarse grid and on that grid with 2000
    more points in between agrees to rounding (the layer step of a birth or a switch no
    longer ends on a sample inside it)."""
    for speed in (157.0, 628.0):
        model = PressureModel.build(ModelParameters(speed=speed))
        lo, hi = model.span
        kinks = S.area_kinks(model.constants, *model.tables)

        def life(phi: np.ndarray, _m: PressureModel = model, _k: np.ndarray = kinks,
                 _w: float = speed) -> np.ndarray:
            out = np.empty((2, len(phi)))
            L._life(PairModel(_m.constants, *_m.tables, _k), phi, Inputs(_w, 0.0, P_OUT),
                    Tolerance(M.RTOL, P_OUT, M.MAX_STEP_ANGLE), np.zeros(S.S_SIZE), out)
            return out

        coarse = np.linspace(lo, hi, 201)
        fine = np.sort(np.concatenate(
            [coarse, np.random.default_rng(1).uniform(lo, hi, 2000)]))
        a = life(coarse)
        b = life(fine)[:, np.searchsorted(fine, coarse)]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        assert np.nanmax(np.abs(a - b)) <= 1e-12 * P_OUT
