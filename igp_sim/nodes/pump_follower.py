"""The recorder's follower of the pump's parameters: which node publishes the pump's pressure
topic, when to fetch its parameters (at first, after a restart, after a change) and how.

``PumpParameterFollower`` asks the node publishing ``.../pressure`` for its parameters
(``list_parameters``, ``get_parameters``, asynchronously), again when a new publisher appears
on the topic (the pump restarted, perhaps with another ``teeth_pinion``), and follows
``/parameter_events`` for changes. Each snapshot goes to the ``store`` callback (the recorder
writes it; it returns False if it could not). The decisions without ROS are
``igp_sim.recording.snapshots``'s (``SnapshotTracker``, ``snapshot_of``); a node that is no
pump (a replay_node playing a recording, any other publisher) gives what it carries of the
recorded pump (replay_node: ``recorded_pump_parameters``) or nothing.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from igp_sim.recording.snapshots import SnapshotTracker, is_pump_topic, snapshot_of

__all__ = ['PumpParameterFollower']

#: How long the node publishing the topic may stay unnamed or without parameter services, s.
LOOKUP_S = 10.0
#: Poll period of the name and service lookups, s.
POLL_S = 0.2


class PumpParameterFollower:
    """Store the parameters of the pump publishing the first ``.../pressure`` topic seen."""

    def __init__(self, node: Any, store: Callable[[dict[str, str]], bool], clock: Any) -> None:
        self._node = node
        self._store = store
        self._clock = clock  # steady: the lookups time out whatever /clock does
        self.topic: str | None = None
        self.tracker = SnapshotTracker()
        self._pending = False
        self._events: Any = None

    def publishers_known(self, topic: str) -> None:
        """``topic``'s publishers are known: follow it if it is the pump's."""
        if self.topic is None and is_pump_topic(topic):
            self.topic = topic
        if topic == self.topic:
            self.check()

    def check(self) -> None:
        """Fetch the pump's parameters if a new publisher appeared on its topic."""
        topic = self.topic
        if topic is None or self._pending:
            return
        infos = self._node.get_publishers_info_by_topic(topic)
        if self.tracker.new_publisher(bytes(info.endpoint_gid) for info in infos):
            if self.tracker.stored:
                self._node.get_logger().info(f'a new publisher on {topic} (the pump '
                                             'restarted?): storing its parameters again')
            self._fetch(topic)

    def _fetch(self, topic: str) -> None:
        """Discovery can report a publisher before its node's name (``_NODE_NAME_UNKNOWN_``):
        the name is looked up again until it is known.
        """
        self._pending = True
        deadline = time.monotonic() + LOOKUP_S

        def find_node() -> None:
            for info in self._node.get_publishers_info_by_topic(topic):
                if 'UNKNOWN' not in info.node_name:
                    lookup.cancel()
                    self._ask(f'{info.node_namespace.rstrip("/")}/{info.node_name}', deadline)
                    return
            if time.monotonic() > deadline:
                lookup.cancel()
                self._pending = False
                self._node.get_logger().info(f'the node publishing {topic} stayed unnamed; its '
                                             'parameters are not stored')

        lookup = self._node.create_timer(POLL_S, find_node, clock=self._clock)

    def _ask(self, remote: str, deadline: float) -> None:
        from rclpy.parameter import parameter_value_to_python
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self._node, remote)
        log = self._node.get_logger()

        def take(values: dict[str, Any]) -> None:
            self._pending = False
            data = snapshot_of(remote, values)
            if data is None:
                log.info(f'{remote} publishes {self.topic} but has no pump parameters '
                         '(teeth_pinion): none stored')
                return
            if self._store(data):
                self.tracker.store(data)
                count = len(data.keys() - {'node', 'replayed_by'})
                log.info(f'stored {count} parameters of {data.get("node", remote)}'
                         + (f' (as recorded; replayed by {remote})' if data['node'] != remote
                            else ''))
                self._follow_events()

        def got_values(names: list[str], future: Any) -> None:
            response = future.result()
            if response is None:
                self._pending = False
                return
            if len(response.values) == len(names):
                take({name: parameter_value_to_python(value)
                      for name, value in zip(names, response.values)})
                return
            # rclpy answers nothing at all when one of the names is unset (a string list
            # without a default): ask for each name on its own, keep those that answer
            values: dict[str, Any] = {}
            left = set(names)

            def got_one(name: str, one: Any) -> None:
                answer = one.result()
                if answer is not None and len(answer.values) == 1:
                    values[name] = parameter_value_to_python(answer.values[0])
                left.discard(name)
                if not left:
                    take(values)

            for name in names:
                client.get_parameters([name]).add_done_callback(
                    lambda f, name=name: got_one(name, f))

        def got_names(future: Any) -> None:
            response = future.result()
            if response is None:
                self._pending = False
                return
            names = sorted(response.result.names)
            client.get_parameters(names).add_done_callback(lambda f: got_values(names, f))

        def ask() -> None:
            if client.services_are_ready():
                timer.cancel()
                client.list_parameters().add_done_callback(got_names)
            elif time.monotonic() > deadline:
                timer.cancel()
                self._pending = False
                log.info(f'{remote} offers no parameter services; its parameters are not '
                         'stored')

        timer = self._node.create_timer(POLL_S, ask, clock=self._clock)

    def _follow_events(self) -> None:
        """Store a new snapshot whenever the pump node's parameters change."""
        if self._events is not None:
            return
        from rcl_interfaces.msg import ParameterEvent
        from rclpy.parameter import parameter_value_to_python
        from rclpy.qos import qos_profile_parameter_events

        def on_event(event: Any) -> None:
            changes = {p.name: repr(parameter_value_to_python(p.value))
                       for p in list(event.new_parameters) + list(event.changed_parameters)}
            data = self.tracker.after_event(event.node, changes,
                                            [p.name for p in event.deleted_parameters])
            if data is not None and self._store(data):
                self.tracker.store(data)
                self._node.get_logger().info(f'stored the parameters of {event.node} again '
                                             f'({", ".join(sorted(changes))} changed)')

        self._events = self._node.create_subscription(
            ParameterEvent, '/parameter_events', on_event, qos_profile_parameter_events)
