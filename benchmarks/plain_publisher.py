"""The baselines of benchmarks/pump_node.py: pump_node's traffic with no physics, every
1/publish_rate s one ``pressure`` message of N x 4 and one ``volume`` message of N x 5 doubles
(``std_msgs/Float64MultiArray``, the same layout and QoS), t = k / sample_rate on the same grid.

- ``--mode timer`` (the plain publisher): messages built from a timer callback, spun by
  rclpy's SingleThreadedExecutor, as most rclpy nodes do it;
- ``--mode floor``: the cheapest rclpy publisher we know, the DDS floor: a thread of its own
  sleeps until each message is due, writes t into preallocated serialized messages and
  publishes their bytes (pump_node's ``ArrayPublisher``), the executor idle beside it. What
  pump_node costs above it is the physics and its bookkeeping.

    python benchmarks/plain_publisher.py --sample-rate 20000 --publish-rate 1000 \
        [--mode timer|floor] --ros-args ...
"""

from __future__ import annotations

import argparse
import array
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sample-rate', type=float, default=20000.0)
    parser.add_argument('--publish-rate', type=float, default=100.0)
    parser.add_argument('--mode', choices=('timer', 'floor'), default='timer')
    args, ros_args = parser.parse_known_args()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Float64MultiArray

    from igp_sim.core.stream import PRESSURE_CHANNELS, VOLUME_CHANNELS
    from igp_sim.nodes.array_publisher import ArrayPublisher, layout

    rclpy.init(args=[sys.argv[0], *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = rclpy.create_node('plain_publisher')
    n = max(1, round(args.sample_rate / args.publish_rate))
    # pump_node's QoS: two seconds of messages, at least 100
    qos = QoSProfile(depth=max(100, round(2 * args.publish_rate)),
                     reliability=ReliabilityPolicy.RELIABLE)
    topics = (('pressure', PRESSURE_CHANNELS), ('volume', VOLUME_CHANNELS))
    buffers = [np.random.default_rng(0).random((n, len(channels))) for _, channels in topics]

    def timer_mode() -> None:
        pubs = [(node.create_publisher(Float64MultiArray, topic, qos), layout(channels, n))
                for topic, channels in topics]
        state = {'k': 0}

        def on_timer() -> None:
            k = state['k']
            t = np.arange(k, k + n) / args.sample_rate
            for (publisher, lay), rows in zip(pubs, buffers):
                rows[:, 0] = t
                publisher.publish(Float64MultiArray(layout=lay,
                                                    data=array.array('d', rows.tobytes())))
            state['k'] = k + n

        node.create_timer(1.0 / args.publish_rate, on_timer)

    def floor_mode() -> None:
        raw = [ArrayPublisher(node, topic, channels, n, qos) for topic, channels in topics]
        for publisher, rows in zip(raw, buffers):
            publisher.rows[...] = rows

        def floor() -> None:
            period = n / args.sample_rate
            due = time.monotonic()
            k = 0
            while not stop.is_set():
                due += period
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                t = np.arange(k, k + n) / args.sample_rate
                for publisher in raw:
                    publisher.rows[:, 0] = t
                    publisher.publish()
                k += n

        threading.Thread(target=floor, daemon=True).start()

    if args.mode == 'timer':
        timer_mode()
    else:
        floor_mode()
    node.get_logger().info(f'ready: {n} samples per message at {args.publish_rate:g} Hz '
                           f'({args.mode})')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
