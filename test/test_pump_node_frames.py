"""The compiled filling of pump_node's message buffers: t = k / rate exactly, the channels in
place, and the hold of non-finite pressures of existing cells (no ROS)."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np

from igp_sim.nodes.frames import fill_rows, hold_nonfinite

RATE = 20_000.0


def test_fill_rows_puts_each_channel_in_place_on_the_exact_grid():
    out = np.random.default_rng(1).random((7, 30))
    p, v = np.zeros((40, 4)), np.zeros((40, 5))
    fill_rows(out, 557 * 20_000 - 10, 10, RATE, p, v)
    t = np.arange(557 * 20_000, 557 * 20_000 + 30) / RATE  # as the node's t always was
    assert p[10:, 0].tobytes() == t.tobytes() and v[10:, 0].tobytes() == t.tobytes()
    np.testing.assert_array_equal(p[10:, 1:], out[1:4].T)
    np.testing.assert_array_equal(v[10:, 1], out[1])
    np.testing.assert_array_equal(v[10:, 2:], out[4:].T)
    assert not p[:10].any() and not v[:10].any()  # rows before the offset untouched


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


def test_the_numpy_fallback_gives_the_same_bytes():
    code = ('import math, pickle, sys; import numpy as np; import igp_sim.nodes.frames as F\n'
            'out = np.random.default_rng(2).random((7, 50)); out[2, [3, 9]] = np.nan\n'
            'out[3, 7] = np.inf; out[5, :4] = np.nan\n'
            'p, v = np.zeros((60, 4)), np.zeros((60, 5)); F.fill_rows(out, 99, 10, 2e4, p, v)\n'
            'last = np.array([math.nan, 5.0]); h = F.hold_nonfinite(p, v, last, -1.0)\n'
            'sys.stdout.buffer.write(pickle.dumps((F.ENABLED, p, v, h, last)))')
    import pickle
    runs = [pickle.loads(subprocess.run([sys.executable, '-c', code], capture_output=True,
                                        check=True, env={**os.environ, **env}).stdout)
            for env in ({}, {'IGP_SIM_NO_JIT': '1'})]
    assert runs[1][0] is False
    for a, b in zip(runs[0][1:], runs[1][1:]):
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()
