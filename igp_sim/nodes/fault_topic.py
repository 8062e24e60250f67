"""pump_node's ``faults/events`` publisher: each fault's start and end, latched.

One ``diagnostic_msgs/msg/DiagnosticStatus`` per event (the fields in
``igp_sim.recording.fault_events``), reliable and transient local with a keep-last depth of
``EVENTS_DEPTH``: a subscriber that comes late (a recorder, a bench script) gets the last
``EVENTS_DEPTH`` events at once. ``flush`` publishes what the instrument has gathered since
the last call, from whichever thread calls it (the stream's after each message, the
executor's after a service call and at each diagnostics tick), in the order they happened.
"""

from __future__ import annotations

import threading

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from igp_sim.instrument import Instrument
from igp_sim.recording.fault_events import EVENTS_DEPTH, EVENTS_TOPIC, event_status

__all__ = ['FaultEventTopic', 'EVENTS_QOS']

EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=EVENTS_DEPTH,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class FaultEventTopic:
    """The events topic of one node; ``published`` counts the events sent."""

    def __init__(self, node: Node, hardware_id: str) -> None:
        self.node = node
        self.hardware_id = hardware_id
        self.publisher = node.create_publisher(DiagnosticStatus, EVENTS_TOPIC, EVENTS_QOS)
        self.published = 0
        self._lock = threading.Lock()

    def flush(self, instrument: Instrument) -> int:
        """Publish the instrument's events since the last call; how many."""
        with self._lock:  # (taken and sent under one lock: two threads never reorder them)
            events = instrument.take_events()
            for event in events:
                fields = event_status(event, self.hardware_id)
                self.publisher.publish(DiagnosticStatus(
                    level=bytes([fields.level]), name=fields.name, message=fields.message,
                    hardware_id=fields.hardware_id,
                    values=[KeyValue(key=k, value=v) for k, v in fields.values]))
            self.published += len(events)
        return len(events)

    def release(self) -> None:
        self.node.destroy_publisher(self.publisher)
