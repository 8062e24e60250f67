"""PumpRuntime composed into a plain rclpy node in this process, over real DDS: the processing
hook sees every message before it is published (and may drop, hold and release, or change it),
restart() starts the stream again at t = 0, stop()/start() a new stream."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Listener
from rclpy.parameter import Parameter

from igp_sim.core.stream import PressureStream
from igp_sim.nodes.processor import MessageProcessor
from igp_sim.parameters import ModelParameters

ROS_DOMAIN_ID = 72
RATE = 5000.0
N = 100


class HoldEveryThird(MessageProcessor):
    """Holds messages 1, 4, 7, ... (pressure and volume) and releases each with the next;
    adds 1 Pa to p2."""

    def __init__(self) -> None:
        self.held = None
        self.restarts: list[int] = []
        self.seen: list[int] = []

    def process(self, rows, first_index, volume):
        self.seen.append(first_index)
        rows[:, 3] += 1.0
        if (first_index // N) % 3 == 1:
            self.held = (rows.copy(), volume.copy())
            return []
        out = [(rows, volume)] if self.held is None else [self.held, (rows, volume)]
        self.held = None
        return out

    def restart(self, first_index):
        self.restarts.append(first_index)
        self.held = None


@pytest.fixture(scope='module')
def runtime(rclpy_context):
    import rclpy

    from igp_sim.nodes.pump_runtime import PumpRuntime

    node = rclpy.create_node('composed_pump', context=rclpy_context, parameter_overrides=[
        Parameter('sample_rate', value=RATE), Parameter('publish_rate', value=RATE / N)])
    processor = HoldEveryThird()
    rt = PumpRuntime(node, processor)
    yield rt, processor
    rt.destroy()
    node.destroy_node()


def test_processor_holds_and_releases_in_order(runtime, rclpy_context):
    rt, processor = runtime
    lis = Listener(rclpy_context, 'runtime_listener', topics=('pressure', 'volume'),
                   diag_prefix=None)
    try:
        assert lis.spin_until(lambda: all(s.get_publisher_count() for s in lis.subs), 10)
        rt.start()
        assert lis.spin_until(lambda: len(lis.streams['volume']) >= 9, 15)
        lis.spin_for(0.1)
        p, v = lis.rows('pressure'), lis.rows('volume')
        assert processor.restarts == [0] and processor.seen[:3] == [0, N, 2 * N]
        n = (len(p) // (3 * N)) * 3 * N
        # every sample, in order, though every third message was held back a period
        np.testing.assert_array_equal(p[:n, 0], np.arange(n) / RATE)
        np.testing.assert_array_equal(p[:n, :2], v[:n, :2])
        assert rt.messages >= 9
        # the processed p2 went out (+1 Pa on the offline stream's), p1 and volumes as they are
        stream = PressureStream(ModelParameters(), RATE)
        chunks = [stream.advance(N, 157.08, 0.0, 1e7) for _ in range(n // N)]
        np.testing.assert_array_equal(p[:n, 2], np.concatenate([c.p1 for c in chunks]))
        np.testing.assert_array_equal(p[:n, 3], np.concatenate([c.p2 for c in chunks]) + 1.0)
        np.testing.assert_array_equal(v[:n, 4], np.concatenate([c.V for c in chunks]))

        rt.restart('reset requested')  # t from 0 again, the processor told
        lis.streams['pressure'].clear()
        got = lis.streams['pressure']
        assert lis.spin_until(lambda: any(r[0, 0] == 0.0 for _, _, r in got), 10)
        start = next(i for i, (_, _, r) in enumerate(got) if r[0, 0] == 0.0)
        assert lis.spin_until(lambda: len(got) >= start + 3, 10)
        t = np.concatenate([r[:, 0] for _, _, r in got[start:start + 3]])
        np.testing.assert_array_equal(t, np.arange(3 * N) / RATE)
        assert processor.restarts == [0, 0]

        rt.stop()
        count = rt.messages
        lis.spin_for(0.3)
        assert rt.messages == count  # stopped
        rt.start()
        assert lis.spin_until(lambda: rt.messages > count + 2, 10)
        assert processor.restarts == [0, 0, 0]
    finally:
        rt.stop()
        lis.close()
