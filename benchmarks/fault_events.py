"""Benchmark pump_node's ``faults/events`` topic: what one event costs to publish, what the
latched history holds in memory, and how long a late subscriber takes to get it.

One process, two rclpy nodes on loopback: the publisher (``FaultEventTopic``, as the bench
instrument has it) and a subscriber. Measured:

- CPU per event of ``FaultEventTopic.flush`` (``time.thread_time``), events sent in batches
  of ``--batch`` as the instrument hands them over, with a subscriber from the start;
- the resident memory the process gains while the keep-last history fills (``EVENTS_DEPTH``
  events, then as many again: the history stays full, memory should stay flat);
- a late transient-local subscriber: seconds until it holds the whole history.

    python benchmarks/fault_events.py [--events 20000] [--batch 2] [--json]

DDS stays on loopback; ROS_DOMAIN_ID defaults to 79.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def rss_mb() -> float:
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE') / 1e6


class Source:
    """An instrument stand-in: ``take_events`` hands over the next batch."""

    def __init__(self, batch: int) -> None:
        from igp_sim.instrument.fault_events import FaultEvent

        self.batch, self.k, self.FaultEvent = batch, 0, FaultEvent

    def take_events(self):
        out = []
        for _ in range(self.batch):
            edge = 'start' if self.k % 2 == 0 else 'end'
            out.append(self.FaultEvent('burst-3', 'offset', 'p1', edge, self.k * 10,
                                       self.k * 10 / 20_000.0))
            self.k += 1
        return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--events', type=int, default=20_000)
    parser.add_argument('--batch', type=int, default=2)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', '79')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor

    from igp_sim.nodes.fault_topic import EVENTS_QOS, FaultEventTopic
    from igp_sim.recording.fault_events import EVENTS_DEPTH, EVENTS_TOPIC

    rclpy.init()
    pub_node = rclpy.create_node('events_publisher')
    sub_node = rclpy.create_node('events_subscriber')
    executor = SingleThreadedExecutor()
    executor.add_node(pub_node)
    executor.add_node(sub_node)
    topic = FaultEventTopic(pub_node, 'bench')
    got: list[int] = [0]
    sub_node.create_subscription(DiagnosticStatus, EVENTS_TOPIC,
                                 lambda _m: got.__setitem__(0, got[0] + 1), EVENTS_QOS)
    deadline = time.monotonic() + 10
    while topic.publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    source = Source(args.batch)
    rss = [rss_mb()]
    cpu = 0.0
    sent = 0
    while sent < args.events:
        t0 = time.thread_time()
        sent += topic.flush(source)
        cpu += time.thread_time() - t0
        wait = time.monotonic() + 1.0
        while got[0] < sent and time.monotonic() < wait:  # the subscriber keeps up
            executor.spin_once(timeout_sec=0.01)
        if sent in (EVENTS_DEPTH, 2 * EVENTS_DEPTH) or abs(sent - EVENTS_DEPTH) < args.batch:
            rss.append(rss_mb())
    deadline = time.monotonic() + 30
    while got[0] < sent and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    late_node = rclpy.create_node('events_late')
    executor.add_node(late_node)
    late: list[int] = [0]
    t0 = time.monotonic()
    late_node.create_subscription(DiagnosticStatus, EVENTS_TOPIC,
                                  lambda _m: late.__setitem__(0, late[0] + 1), EVENTS_QOS)
    deadline = t0 + 60
    while late[0] < EVENTS_DEPTH and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    late_s = time.monotonic() - t0
    rss.append(rss_mb())
    out = {
        'events': sent, 'batch': args.batch, 'depth': EVENTS_DEPTH,
        'cpu_us_per_event': 1e6 * cpu / sent, 'received': got[0],
        'rss_mb': [round(r, 1) for r in rss], 'late_subscriber_events': late[0],
        'late_subscriber_s': round(late_s, 3),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f'{sent} events in batches of {args.batch}: {out["cpu_us_per_event"]:.1f} us of '
              f'CPU per event; {got[0]} received by the subscriber from the start')
        print(f'resident memory, MB: start {rss[0]:.1f}, history full {rss[1]:.1f}, '
              f'after {sent} events {rss[-2]:.1f}, with a late subscriber {rss[-1]:.1f}')
        print(f'late subscriber: {late[0]} of the {EVENTS_DEPTH} latched events in '
              f'{late_s:.2f} s')
    executor.shutdown()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
