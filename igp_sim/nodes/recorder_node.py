"""recorder_node: record topics of any type into rosbag2-compatible MCAP files.

A thin ROS 2 adapter over ``igp_sim.recording.bag.BagWriter``. Every topic in ``topics`` is
subscribed with ``raw=True`` (the CDR bytes go to the file untouched) as soon as a publisher
for it appears (the graph is polled every ``discovery_interval``), with the reliability and
durability its publishers offer. Each message is stored with the time DDS received it (log
time) and the publisher's source time (publish time); its sequence number is the publisher's.

Every ``flush_interval / 2`` the open chunk is closed and the file ``fdatasync``ed, so after a
SIGKILL or power loss everything older than ``flush_interval`` is on disk (``igp-sim recover``
completes such a file). SIGINT/SIGTERM: the messages already received are taken and written,
the file is finished, exit code 0. A write error (disk full, size limit) is reported, the file
keeps what was written, exit code 1. See docs/recording.md.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from importlib import import_module
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from igp_sim.recording.bag import MIN_SPLIT_SIZE, BagWriter, OutputLayout
from igp_sim.recording.dataset import PUMP_METADATA
from igp_sim.recording.metadata import TopicMetadata
from igp_sim.recording.qos import from_rclpy, request_for_offers, to_rclpy
from igp_sim.recording.schemas import normalize_type_name, type_hash
from igp_sim.recording.writer import COMPRESSIONS, DEFAULT_CHUNK_SIZE, McapWriteError
from igp_sim.ros_params import fixed_descriptor as _describe

#: The pump's topics (relative names resolve in the recorder's namespace).
DEFAULT_TOPICS = ['pressure', 'volume', 'speed', 'inlet_pressure', 'outlet_pressure',
                  '/diagnostics']
#: Messages taken in one go from a subscription before other callbacks get a turn.
DRAIN_LIMIT = 2000


class ConfigError(ValueError):
    """A parameter value the recorder cannot use; the message says what is allowed."""




PARAMETERS: dict[str, tuple[Any, ParameterDescriptor]] = {
    'topics': (DEFAULT_TOPICS, _describe(
        'topics to record (relative names resolve in the node namespace); each is subscribed '
        'once a publisher exists')),
    'output': ('', _describe(
        'NAME.mcap (a file; NAME_<i>.mcap when splitting), a folder (a rosbag2 bag: '
        'NAME_<i>.mcap and metadata.yaml) or empty (./igp_<date-time>.mcap)')),
    'compression': ('zstd', _describe('chunk compression', constraints='zstd, lz4 or none')),
    'chunk_size': (DEFAULT_CHUNK_SIZE, _describe(
        'uncompressed chunk size at which a chunk is written [bytes]', low=4096, high=1 << 30,
        integer=True)),
    'flush_interval': (1.0, _describe(
        'longest time a received message stays off disk [s]', low=0.01, high=3600.0)),
    'split_size': (0, _describe(
        f'start a new file once a file reaches this size [bytes]; 0 = never, else >= '
        f'{MIN_SPLIT_SIZE}', low=0, high=1 << 62, integer=True)),
    'split_duration': (0.0, _describe(
        'start a new file once a file spans this much receive time [s]; 0 = never',
        low=0.0, high=1e9)),
    'queue_depth': (1000, _describe(
        'history depth of each subscription [messages]', low=1, high=1_000_000, integer=True)),
    'discovery_interval': (0.5, _describe(
        'how often the graph is checked for new publishers [s]', low=0.05, high=60.0)),
}


class RecorderNode(Node):
    """Subscribe to ``topics`` as publishers appear and write every message to MCAP."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder_node', **kwargs)
        values = self._declare()
        self._topics = self._resolve_topics(values['topics'])
        layout = OutputLayout.resolve(values['output'])
        self._bag = BagWriter(
            layout, compression=values['compression'], chunk_size=values['chunk_size'],
            split_size=values['split_size'],
            split_duration=round(values['split_duration'] * 1e9))
        self.failed: Exception | None = None
        self._subs: dict[str, tuple[Any, int]] = {}  # topic -> (subscription, bag handle)
        self._unusable: dict[str, str] = {}  # topic -> why it cannot be recorded (warned once)
        self._queue_depth: int = values['queue_depth']
        self._pump_params_pending = False
        # Steady time: the flush bound holds with use_sim_time too, whatever /clock does.
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(values['flush_interval'] / 2, self._flush,
                                              clock=self._steady)
        self._discovery_timer = self.create_timer(values['discovery_interval'], self._discover,
                                                  clock=self._steady)
        self._discover()
        self.get_logger().info(
            f'ready: recording to {self._bag.path} ({len(self._topics)} topics: '
            f'{", ".join(self._topics)}; {values["compression"]}, flush every '
            f'{values["flush_interval"]:g} s)')

    # -- parameters ---------------------------------------------------------------------------

    def _declare(self) -> dict[str, Any]:
        values: dict[str, Any] = {}
        for name, (default, descriptor) in PARAMETERS.items():
            try:
                value = self.declare_parameter(name, default, descriptor).value
            except Exception as exc:  # wrong type or outside the descriptor's range
                raise ConfigError(f'parameter {name!r}: {exc}; {descriptor.description}') from None
            values[name] = value
        _check(values)
        return values

    def _resolve_topics(self, names: list[str]) -> list[str]:
        topics = []
        for name in names:
            try:
                resolved = self.resolve_topic_name(name)
            except Exception as exc:
                raise ConfigError(f'parameter topics: {name!r} is not a valid topic name '
                                  f'({exc})') from None
            if resolved not in topics:
                topics.append(resolved)
        return topics

    # -- discovery ----------------------------------------------------------------------------

    def _discover(self) -> None:
        if self.failed is not None:
            return
        for topic in self._topics:
            if topic in self._subs or topic in self._unusable:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            try:
                self._subscribe(topic, infos)
            except (McapWriteError, OSError) as exc:
                self._fail(exc)
                return

    def _subscribe(self, topic: str, infos: list[Any]) -> None:
        types = sorted({info.topic_type for info in infos})
        try:
            type_name = normalize_type_name(types[0])
        except ValueError as exc:
            self._unusable[topic] = str(exc)
            self.get_logger().error(f'cannot record {topic}: {exc}')
            return
        if len(types) > 1:
            self.get_logger().warning(
                f'{topic}: publishers of several types ({", ".join(types)}); recording '
                f'{type_name} only')
        infos = [i for i in infos if i.topic_type == types[0]]
        try:
            package, namespace, name = type_name.split('/')
            msg_type = getattr(import_module(f'{package}.{namespace}'), name)
        except (ImportError, AttributeError) as exc:
            self._unusable[topic] = f'type {type_name} is not installed ({exc})'
            self.get_logger().error(f'cannot record {topic}: {self._unusable[topic]}')
            return
        offers = [from_rclpy(info.qos_profile) for info in infos]
        request = request_for_offers(offers, depth=self._queue_depth)
        hashes = {str(info.topic_type_hash) for info in infos}
        hashes = {h for h in hashes if h.startswith('RIHS01_')}
        digest = sorted(hashes)[0] if hashes else type_hash(type_name)
        handle = self._bag.add_topic(TopicMetadata(
            name=topic, type=type_name, serialization_format='cdr',
            offered_qos_profiles=tuple(offers), type_description_hash=digest))
        holder: list[Any] = []
        subscription = self.create_subscription(
            msg_type, topic, self._callback(handle, holder), to_rclpy(request), raw=True)
        holder.append(subscription)
        self._subs[topic] = (subscription, handle)
        self.get_logger().info(f'recording {topic} [{type_name}] ({request.reliability}, '
                               f'{request.durability}, {len(infos)} publisher(s))')
        if topic.rsplit('/', 1)[-1] == 'pressure' and not self._pump_params_pending:
            self._fetch_pump_parameters(topic)

    def _callback(self, handle: int, holder: list[Any]):
        store = self._store

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            store(handle, data, info)
            subscription = holder[0]
            # One executor wake-up per message is too slow at 20 000 messages/s: take what
            # else is queued right away.
            with subscription.handle:
                for _ in range(DRAIN_LIMIT):
                    taken = subscription.handle.take_message(subscription.msg_type, True)
                    if taken is None:
                        break
                    store(handle, taken[0], taken[1])
        return on_message

    def _store(self, handle: int, data: bytes, info: dict[str, Any]) -> None:
        if self.failed is not None:
            return
        log_time = info.get('received_timestamp') or time.time_ns()
        publish_time = info.get('source_timestamp') or log_time
        sequence = info.get('publication_sequence_number') or 0
        try:
            self._bag.write(handle, data, log_time, publish_time, sequence)
        except (McapWriteError, OSError) as exc:
            self._fail(exc)

    def drain(self, until_ns: int | None = None) -> int:
        """Take and write every message received before ``until_ns`` (default: now).

        Messages that keep arriving meanwhile do not make this endless: taking stops at the
        first one received after ``until_ns`` (which is still written).
        """
        until_ns = time.time_ns() if until_ns is None else until_ns
        count = 0
        for subscription, handle in self._subs.values():
            with subscription.handle:
                while True:
                    taken = subscription.handle.take_message(subscription.msg_type, True)
                    if taken is None:
                        break
                    self._store(handle, taken[0], taken[1])
                    count += 1
                    if (taken[1].get('received_timestamp') or 0) > until_ns:
                        break
        return count

    # -- pump parameters ----------------------------------------------------------------------

    def _fetch_pump_parameters(self, topic: str) -> None:
        """Store the parameters of the node publishing ``topic`` (async, best effort).

        Discovery can report a publisher before its node's name (``_NODE_NAME_UNKNOWN_``): the
        name is looked up again until it is known.
        """
        self._pump_params_pending = True
        deadline = time.monotonic() + 10.0

        def find_node() -> None:
            for info in self.get_publishers_info_by_topic(topic):
                if 'UNKNOWN' not in info.node_name:
                    lookup.cancel()
                    self._ask_parameters(f'{info.node_namespace.rstrip("/")}/{info.node_name}',
                                         deadline)
                    return
            if time.monotonic() > deadline:
                lookup.cancel()
                self.get_logger().info(f'the node publishing {topic} stayed unnamed; its '
                                       'parameters are not stored')

        lookup = self.create_timer(0.2, find_node, clock=self._steady)

    def _ask_parameters(self, remote: str, deadline: float) -> None:
        from rclpy.parameter import parameter_value_to_python
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self, remote)

        def got_values(names: list[str], future: Any) -> None:
            response = future.result()
            if response is None:
                return
            data = {'node': remote}
            for name, value in zip(names, response.values):
                data[name] = repr(parameter_value_to_python(value))
            try:
                self._bag.set_metadata(PUMP_METADATA, data)
            except (McapWriteError, OSError) as exc:
                self._fail(exc)
                return
            self.get_logger().info(f'stored {len(names)} parameters of {remote}')

        def got_names(future: Any) -> None:
            response = future.result()
            if response is None:
                return
            names = sorted(response.result.names)
            client.get_parameters(names).add_done_callback(
                lambda f: got_values(names, f))

        def ask() -> None:
            if client.services_are_ready():
                timer.cancel()
                client.list_parameters().add_done_callback(got_names)
            elif time.monotonic() > deadline:
                timer.cancel()
                self.get_logger().info(f'{remote} offers no parameter services; its parameters '
                                       'are not stored')

        timer = self.create_timer(0.2, ask, clock=self._steady)

    # -- durability ---------------------------------------------------------------------------

    def _flush(self) -> None:
        if self.failed is not None:
            return
        try:
            self._bag.flush()
        except (McapWriteError, OSError) as exc:
            self._fail(exc)

    def _fail(self, exc: Exception) -> None:
        if self.failed is None:
            self.failed = exc
            self.get_logger().error(f'recording stopped: {exc}')

    def finish(self) -> list[str]:
        """Write what was received, finish the files; return their paths."""
        self._flush_timer.cancel()
        self._discovery_timer.cancel()
        drained = self.drain()
        try:
            self._bag.close()
        except (McapWriteError, OSError) as exc:
            self._fail(exc)
        paths = list(self._bag.paths)
        written, received = self._bag.messages_written, self._bag.message_count
        lost = f', {received - written} received but not written' if received > written else ''
        self.get_logger().info(
            f'stopped: {written} messages in {", ".join(map(str, paths))} ({drained} taken at '
            f'shutdown{lost})')
        for path in self._bag.unfinished:
            self.get_logger().error(f'{path} has no summary (readable in order; complete it '
                                    f'with `igp-sim recover {path}`)')
        return [str(p) for p in paths]


def _check(values: dict[str, Any]) -> None:
    """Range and consistency checks the descriptors cannot express."""
    topics = values['topics']
    if not isinstance(topics, list) or not topics or not all(isinstance(t, str) and t.strip()
                                                             for t in topics):
        raise ConfigError(f'parameter topics: {topics!r}; expected a non-empty list of topic '
                          'names')
    if values['compression'] not in COMPRESSIONS:
        raise ConfigError(f'parameter compression: {values["compression"]!r}; allowed: '
                          f'{", ".join(COMPRESSIONS)}')
    for name in ('chunk_size', 'split_size', 'queue_depth'):
        if isinstance(values[name], bool) or not isinstance(values[name], int):
            raise ConfigError(f'parameter {name}: {values[name]!r} is not an integer')
    for name in ('flush_interval', 'split_duration', 'discovery_interval'):
        value = values[name]
        if isinstance(value, int) and not isinstance(value, bool):
            values[name] = float(value)
        elif not isinstance(value, float) or not math.isfinite(value):
            raise ConfigError(f'parameter {name}: {value!r} is not a finite number of seconds')
    limits = {'chunk_size': (4096, 1 << 30), 'flush_interval': (0.01, 3600.0),
              'split_size': (0, 1 << 62), 'split_duration': (0.0, 1e9),
              'queue_depth': (1, 1_000_000), 'discovery_interval': (0.05, 60.0)}
    for name, (low, high) in limits.items():
        if not low <= values[name] <= high:
            raise ConfigError(f'parameter {name}: {values[name]!r} is outside [{low}, {high}]')
    if 0 < values['split_size'] < MIN_SPLIT_SIZE:
        raise ConfigError(f'parameter split_size: {values["split_size"]} B; 0 (off) or >= '
                          f'{MIN_SPLIT_SIZE} B')


def _spin(node: RecorderNode, executor: Any, stop: threading.Event) -> int:
    while not stop.is_set() and node.failed is None:
        executor.spin_once(timeout_sec=0.1)
    node.finish()
    executor.remove_node(node)
    return 1 if node.failed is not None else 0


def help_text() -> str:
    """``recorder_node --help``: usage and the node's parameters."""
    from igp_sim.nodes.runner import usage_text
    from igp_sim.ros_params import descriptors_text

    return usage_text('recorder_node', __doc__.split('\n\n')[0], descriptors_text(PARAMETERS))


def main(args: list[str] | None = None) -> int:
    """Record until SIGINT/SIGTERM (exit 0); bad parameters or output exit 2, a write error 1."""
    from igp_sim.nodes.runner import run_node

    if hasattr(signal, 'SIGXFSZ'):  # a file size limit: get EFBIG, not death
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    return run_node('recorder_node', RecorderNode, args, help_text=help_text, spin=_spin)


__all__ = ['RecorderNode', 'main', 'DEFAULT_TOPICS', 'PARAMETERS', 'ConfigError']

if __name__ == '__main__':
    sys.exit(main())
