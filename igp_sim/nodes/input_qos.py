"""The QoS of pump_node's command inputs (``speed``, ``inlet_pressure``, ``outlet_pressure``,
``load_area``), and of pressure_controller's ``speed`` publisher.

``INPUT_QOS`` is RELIABLE, VOLATILE, KEEP_LAST 10: what ``ros2 topic pub`` and a default
rclpy/rclcpp publisher offer, and compatible with every reliable publisher, volatile or
transient-local. A command published once reaches each subscription its publisher has matched
when it sends; a subscription still in discovery at that moment misses it (DDS keeps no history
for a volatile writer, and ``ros2 topic pub --once`` exits 0.1 s after sending). So a publisher
of single commands waits until it has matched every subscriber -- on a bench, the pump and the
recorder: ``ros2 topic pub --once -w 2 ...`` (docs/pump_node.md, "Commands sent once").

Why not DDS's "best available" durability (``DurabilityPolicy.BEST_AVAILABLE``, rclpy of
jazzy): it is resolved once, when the subscription is created, against the publishers that
exist then. With none -- the pump's inputs at start -- it becomes TRANSIENT_LOCAL, which a
volatile publisher (``ros2 topic pub``'s default, ``igp-sim bench``'s, most nodes') cannot
match: every command of theirs would be lost, with an "incompatible QoS" warning on both sides
(``test_bench_commands.py`` checks both facts over DDS).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['INPUT_QOS', 'INPUT_DEPTH']

#: Commands kept per input subscription until the node takes them.
INPUT_DEPTH = 10

INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=INPUT_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
