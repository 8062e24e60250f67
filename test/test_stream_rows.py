"""Samples written straight into pump_node's message rows (``PressureStream.advance_rows``):
the channels in place, t = k / rate exactly, bit-identical to ``advance``; and the hold of
non-finite pressures of existing cells (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from igp_sim.core import jit
from igp_sim.core.hold import hold_nonfinite
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream import PressureStream
from igp_sim.parameters import ModelParameters

RATE = 20_000.0


@pytest.fixture(scope='module')
def model() -> PressureModel:
    return PressureModel.build(ModelParameters())


def _both(model: PressureModel, inputs: list[tuple[int, float, float, float]], index: int,
          row: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The same input sequence through ``advance`` (stacked) and ``advance_rows`` (into rows
    ``row ..`` of one pair of arrays, t counted from ``index``)."""
    a, b = PressureStream(model, RATE), PressureStream(model, RATE)
    chunks = [a.advance(n, *u) for n, *u in inputs]
    total = sum(n for n, *_ in inputs)
    p, v = np.full((row + total, 4), -7.0), np.full((row + total, 5), -7.0)
    done = 0
    for n, *u in inputs:
        b.advance_rows(n, *u, p, v, row + done, index + done)
        done += n
    ref_p = np.vstack([c.pressure_rows() for c in chunks])
    ref_v = np.vstack([c.volume_rows() for c in chunks])
    return p, v, ref_p, ref_v


def test_advance_rows_writes_the_same_samples_as_advance_on_the_exact_grid(model):
    """Bit-identical to ``advance`` across input changes and chunk boundaries; t is
    (index + j) / rate exactly (as np.arange(...) / rate); rows before ``row`` untouched."""
    inputs = [(25, 157.0, 0.0, 1e7), (1, 157.0, 0.0, 1e7), (34, 314.0, 2e5, 5e6),
              (20, 0.0, 0.0, 5e6), (40, -100.0, 0.0, 5e6)]
    index, row = 557 * 20_000 - 10, 3
    p, v, ref_p, ref_v = _both(model, inputs, index, row)
    t = np.arange(index, index + 120) / RATE
    assert p[row:, 0].tobytes() == t.tobytes() and v[row:, 0].tobytes() == t.tobytes()
    assert p[row:, 1:].tobytes() == np.ascontiguousarray(ref_p[:, 1:]).tobytes()
    assert v[row:, 1:].tobytes() == np.ascontiguousarray(ref_v[:, 1:]).tobytes()
    assert np.isfinite(p[row:, 2]).sum() > 50  # real pressures, not a blank copy
    assert (p[:row] == -7.0).all() and (v[:row] == -7.0).all()


def test_advance_rows_refuses_rows_that_do_not_fit(model):
    stream = PressureStream(model, RATE)
    with pytest.raises(ValueError, match='rows 15 .. 24 do not fit arrays of 20 and 20 rows'):
        stream.advance_rows(10, 157.0, 0.0, 1e7, np.zeros((20, 4)), np.zeros((20, 5)), 15)
    assert stream.samples_produced == 0


def test_hold_replaces_only_nonfinite_pressures_of_existing_cells():
    p, v = np.zeros((6, 4)), np.ones((6, 5))
    p[:, 2] = [1.0, math.nan, math.inf, 4.0, math.nan, 6.0]
    p[:, 3] = [math.nan, math.nan, 3.0, math.nan, 5.0, math.nan]
    v[4, 2] = math.nan  # cell 1 absent at sample 4: its NaN pressure is right
    v[5, 3] = math.nan
    last = np.array([math.nan, 7.0])
    assert hold_nonfinite(p, v, last, -1.0) == 5
    np.testing.assert_array_equal(p[:, 2], [1.0, 1.0, 1.0, 4.0, math.nan, 6.0])
    np.testing.assert_array_equal(p[:, 3], [7.0, 7.0, 3.0, 3.0, 5.0, math.nan])
    np.testing.assert_array_equal(last, [6.0, 5.0])
    p2, v2, fresh = np.full((2, 4), math.nan), np.ones((2, 5)), np.full(2, math.nan)
    assert hold_nonfinite(p2, v2, fresh, -1.0) == 4  # nothing finite yet: the fallback
    np.testing.assert_array_equal(p2[:, 2:], -1.0)


def test_the_numpy_fallback_gives_the_same_bytes(pure_python):
    import twins

    runs = [twins.held_rows(), pure_python['held_rows']]
    assert runs[0][0] is jit.ENABLED and runs[1][0] is False
    for a, b in zip(runs[0][1:], runs[1][1:]):
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()


def test_delivery_rows_are_advances_flow_torque_and_outlet_pressure(model):
    """``advance_rows(..., delivery_rows=)`` writes t, angle, flow, torque, outlet_pressure
    (``DELIVERY_CHANNELS``) bit-identical to ``advance``, the fixed and the orifice circuit."""
    from igp_sim.core.stream import DELIVERY_CHANNELS

    for m in (model, model.with_parameters(model.params.replace(circuit='orifice'))):
        a, b = PressureStream(m, RATE), PressureStream(m, RATE)
        chunk = a.advance(60, 157.0, 0.0, 1e7)
        p, v, d = np.zeros((60, 4)), np.zeros((60, 5)), np.zeros((60, len(DELIVERY_CHANNELS)))
        b.advance_rows(60, 157.0, 0.0, 1e7, p, v, delivery_rows=d)
        expected = chunk.delivery_rows()
        np.testing.assert_array_equal(d[:, 1:], expected[:, 1:])
        np.testing.assert_array_equal(d[:, 0], np.arange(60) / RATE)
        with pytest.raises(ValueError, match='do not fit delivery rows of 20 rows'):
            b.advance_rows(30, 157.0, 0.0, 1e7, p, v, delivery_rows=d[:20])
