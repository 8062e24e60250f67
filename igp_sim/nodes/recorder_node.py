"""recorder_node: record topics of any type into rosbag2-compatible MCAP files.

A thin ROS 2 adapter over ``igp_sim.recording.bag.BagWriter``. Every topic in ``topics`` is
subscribed with ``raw=True`` (the CDR bytes go to the file untouched) as soon as its type is
known: from a publisher, with the reliability and durability its publishers offer, or -- given
as ``NAME:pkg/msg/Type`` or announced by a subscriber -- before any publisher exists, so a
publisher that comes and goes between two graph polls is recorded too (the decisions are
``igp_sim.recording.discovery.TopicPlan``'s). Each message is stored with the time DDS received
it (log time) and the publisher's source time (publish time); its sequence number is the
publisher's, and a jump in it is reported as messages that never reached the recorder.

Every ``flush_interval / 2`` the open chunk is closed and the file ``fdatasync``ed, so after a
SIGKILL or power loss everything older than ``flush_interval`` is on disk (``igp-sim recover``
completes such a file). SIGINT/SIGTERM: the messages already received are taken and written,
the file is finished, exit code 0. A write error (disk full, size limit) is reported, the file
keeps what was written, exit code 1. See docs/recording.md.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from igp_sim.nodes.node_config import (
    ParameterError,
    Setting,
    declare,
    help_table,
    warn_unknown_arguments,
)
from igp_sim.nodes.pump_follower import PumpParameterFollower
from igp_sim.recording.bag import MIN_SPLIT_SIZE, BagWriter, OutputLayout
from igp_sim.recording.discovery import Action, Decision, TopicEntry, TopicPlan, parse_topic_entry
from igp_sim.recording.gaps import SequenceGaps
from igp_sim.recording.interfaces import InterfaceError, message_class
from igp_sim.recording.metadata import TopicMetadata
from igp_sim.recording.qos import from_rclpy, to_rclpy
from igp_sim.recording.schemas import normalize_type_name, type_hash
from igp_sim.recording.snapshots import PUMP_METADATA
from igp_sim.recording.writer import COMPRESSIONS, DEFAULT_CHUNK_SIZE, McapWriteError

#: The pump's topics (relative names resolve in the recorder's namespace); those a pump
#: publishes only on request (``pressure_true`` with ``publish_true_pressure``, ``faults/events``
#: of a bench instrument) are recorded once a publisher appears, like every other.
DEFAULT_TOPICS = ['pressure', 'volume', 'delivery', 'speed', 'inlet_pressure',
                  'outlet_pressure', 'load_area', '/diagnostics', 'pressure_true',
                  'faults/events']
#: Messages taken in one go from a subscription before other callbacks get a turn.
DRAIN_LIMIT = 2000


PARAMETERS: tuple[Setting, ...] = (
    Setting('topics', DEFAULT_TOPICS,
            'topics to record: NAME or NAME:pkg/msg/Type (relative names resolve in the node '
            'namespace); subscribed once the type is known (given, or from any publisher or '
            'subscriber), even before a publisher exists', kind=list),
    Setting('output', '',
            'NAME.mcap (a file; NAME_<i>.mcap when splitting), a folder (a rosbag2 bag: '
            'NAME_<i>.mcap and metadata.yaml) or empty (./igp_<date-time>.mcap)'),
    Setting('compression', 'zstd', 'chunk compression', choices=tuple(COMPRESSIONS)),
    Setting('chunk_size', DEFAULT_CHUNK_SIZE,
            'uncompressed chunk size at which a chunk is written [bytes]', kind=int, low=4096,
            high=1 << 30),
    Setting('flush_interval', 1.0, 'longest time a received message stays off disk [s]',
            kind=float, low=0.01, high=3600.0),
    Setting('split_size', 0,
            f'start a new file once a file reaches this size [bytes]; 0 = never, else >= '
            f'{MIN_SPLIT_SIZE}', kind=int, low=0, high=1 << 62),
    Setting('split_duration', 0.0,
            'start a new file once a file spans this much receive time [s]; 0 = never',
            kind=float, low=0.0, high=1e9),
    Setting('queue_depth', 1000, 'history depth of each subscription [messages]', kind=int,
            low=1, high=1_000_000),
    Setting('discovery_interval', 0.1, 'how often the graph is checked for new publishers [s]',
            kind=float, low=0.05, high=60.0),
)


class _Recorded:
    """A recorded topic: its type, subscription and bag channel (None until one is added)."""

    def __init__(self, topic: str, type_name: str, msg_type: Any) -> None:
        self.topic = topic
        self.type_name = type_name
        self.msg_type = msg_type
        self.subscription: Any = None
        self.handle: int | None = None


def _qos_text(decision: Decision) -> str:
    return f'{decision.request.reliability}, {decision.request.durability}'


class RecorderNode(Node):
    """Subscribe to ``topics`` as publishers appear and write every message to MCAP."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder_node', **kwargs)
        values = declare(self, PARAMETERS)
        _check(values)
        warn_unknown_arguments(self, PARAMETERS)
        self._plan = TopicPlan(self._resolve_topics(values['topics']), values['queue_depth'])
        self._topics = self._plan.topics
        layout = OutputLayout.resolve(values['output'])
        self._bag = BagWriter(
            layout, compression=values['compression'], chunk_size=values['chunk_size'],
            split_size=values['split_size'],
            split_duration=round(values['split_duration'] * 1e9))
        self.failed: Exception | None = None
        self._recorded: dict[str, _Recorded] = {}  # topic -> its subscription and channel
        self._gaps = SequenceGaps()  # messages publishers sent that never arrived
        # Steady time: the flush bound holds with use_sim_time too, whatever /clock does.
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pump = PumpParameterFollower(self, self._store_snapshot, self._steady)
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

    def _resolve_topics(self, entries: list[str]) -> list[TopicEntry]:
        topics: dict[str, TopicEntry] = {}
        for text in entries:
            try:
                entry = parse_topic_entry(text)
            except ValueError as exc:
                raise ParameterError(f'parameter topics: {exc}') from None
            try:
                resolved = self.resolve_topic_name(entry.name)
            except Exception as exc:
                raise ParameterError(f'parameter topics: {entry.name!r} is not a valid topic name '
                                  f'({exc})') from None
            if resolved not in topics or entry.type_name:
                topics[resolved] = TopicEntry(resolved, entry.type_name)
        return list(topics.values())

    # -- discovery ----------------------------------------------------------------------------

    def _discover(self) -> None:
        """One poll of the graph for the topics not settled yet (see ``TopicPlan``), and of
        the pump's publishers (a restart stores its parameters again) even when all are.
        """
        if self.failed is not None:
            return
        pending = self._plan.pending()
        graph = dict(self.get_topic_names_and_types()) if pending else {}
        for topic in pending:
            infos = self.get_publishers_info_by_topic(topic) if topic in graph else []
            recorded = self._recorded.get(topic)
            decision = self._plan.decide(
                topic, graph.get(topic, []),
                [(info.topic_type, from_rclpy(info.qos_profile)) for info in infos],
                received=recorded is not None and recorded.handle is not None)
            if decision is None:
                continue
            try:
                self._apply(topic, decision, infos)
            except (McapWriteError, OSError) as exc:
                self._fail(exc)
                return
        self._pump.check()

    def _apply(self, topic: str, decision: Decision, infos: list[Any]) -> None:
        log = self.get_logger()
        if decision.ignored_types:
            log.warning(f'{topic}: publishers of several types ({", ".join(decision.ignored_types)}'
                        f' besides {decision.type_name}); recording {decision.type_name} only')
        if decision.action is Action.SUBSCRIBE:
            self._subscribe(topic, decision, infos)
            return
        recorded = self._recorded[topic]
        if decision.action is Action.RESUBSCRIBE:
            old = recorded.subscription
            # A message that arrived since the poll keeps the subscription (replacing it now
            # could record a latched message twice); else old goes before new, so no message
            # reaches both (a transient-local publisher resends its history to the new one).
            if self._take_all(recorded, old):
                log.info(f'recording {topic} [{decision.type_name}] ({_qos_text(decision)} '
                         'offered; keeping the subscription made before, it has a message)')
            else:
                self.destroy_subscription(old)
                recorded.subscription = self._create_subscription(topic, recorded,
                                                                  decision.request)
                log.info(f'recording {topic} [{decision.type_name}] now {_qos_text(decision)}, '
                         f'as its {len(infos)} publisher(s) offer')
        else:
            log.info(f'recording {topic} [{decision.type_name}] ({_qos_text(decision)}, '
                     f'{len(infos)} publisher(s) now)')
            if decision.incompatible:
                log.warning(f'{topic}: a best-effort publisher does not connect to the reliable '
                            'subscription made before it appeared; its messages are not '
                            'recorded')
        self._pump.publishers_known(topic)

    def _subscribe(self, topic: str, decision: Decision, infos: list[Any]) -> None:
        log = self.get_logger()
        try:
            type_name = normalize_type_name(decision.type_name)
            # only a message of an installed interface package: a type name on the DDS graph
            # is whatever a participant announced, and importing its module would run it
            msg_type = message_class(type_name)
        except InterfaceError as exc:
            self._plan.drop(topic)
            log.error(f'cannot record {topic}: type {decision.type_name} is not installed ({exc})')
            return
        except ValueError as exc:
            self._plan.drop(topic)
            log.error(f'cannot record {topic}: {exc}')
            return
        recorded = _Recorded(topic, type_name, msg_type)
        if not decision.provisional:  # the publishers are known: the channel exists at once
            self._open_channel(recorded, infos)
        recorded.subscription = self._create_subscription(topic, recorded, decision.request)
        self._recorded[topic] = recorded
        if decision.provisional:
            log.info(f'recording {topic} [{type_name}] ({_qos_text(decision)}, subscribed before '
                     'any publisher exists)')
        else:
            log.info(f'recording {topic} [{type_name}] ({_qos_text(decision)}, {len(infos)} '
                     'publisher(s))')
            self._pump.publishers_known(topic)

    def _create_subscription(self, topic: str, recorded: _Recorded, request: Any) -> Any:
        return self.create_subscription(recorded.msg_type, topic, self._callback(recorded),
                                        to_rclpy(request), raw=True)

    def _open_channel(self, recorded: _Recorded, infos: list[Any] | None = None) -> int:
        """Add the topic's channel, with its publishers' QoS and type hash (looked up now if
        ``infos`` is None: a topic subscribed before its publishers, at its first message).
        """
        if infos is None:
            infos = self.get_publishers_info_by_topic(recorded.topic)
        infos = [i for i in infos if i.topic_type == recorded.type_name]
        hashes = sorted(h for h in {str(i.topic_type_hash) for i in infos}
                        if h.startswith('RIHS01_'))
        recorded.handle = self._bag.add_topic(TopicMetadata(
            name=recorded.topic, type=recorded.type_name, serialization_format='cdr',
            offered_qos_profiles=tuple(from_rclpy(i.qos_profile) for i in infos),
            type_description_hash=hashes[0] if hashes else type_hash(recorded.type_name)))
        return recorded.handle

    def _callback(self, recorded: _Recorded):
        store = self._store

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            store(recorded, data, info)
            # One executor wake-up per message is too slow at 20 000 messages/s: take what
            # else is queued right away.
            self._take_all(recorded, recorded.subscription, DRAIN_LIMIT)
        return on_message

    def _take_all(self, recorded: _Recorded, subscription: Any, limit: int | None = None,
                  until_ns: int | None = None) -> int:
        """Take and store queued messages of ``subscription`` (at most ``limit``; stop after
        the first one received after ``until_ns``); return how many.
        """
        count = 0
        with subscription.handle:
            while limit is None or count < limit:
                taken = subscription.handle.take_message(subscription.msg_type, True)
                if taken is None:
                    break
                self._store(recorded, taken[0], taken[1])
                count += 1
                if until_ns is not None and (taken[1].get('received_timestamp') or 0) > until_ns:
                    break
        return count

    def _store(self, recorded: _Recorded, data: bytes, info: dict[str, Any]) -> None:
        if self.failed is not None:
            return
        log_time = info.get('received_timestamp') or time.time_ns()
        publish_time = info.get('source_timestamp') or log_time
        sequence = info.get('publication_sequence_number') or 0
        skipped = self._gaps.skipped(recorded.topic, sequence)
        if skipped:
            self._count_lost(recorded, skipped, log_time)
        try:
            handle = recorded.handle if recorded.handle is not None else \
                self._open_channel(recorded)
            self._bag.write(handle, data, log_time, publish_time, sequence)
        except (McapWriteError, OSError) as exc:
            self._fail(exc)

    def _count_lost(self, recorded: _Recorded, skipped: int, now_ns: int) -> None:
        """A sequence-number jump: lost messages if the topic has one publisher (else the
        numbers of several publishers interleave); logged at once, then every 5 s at most.
        """
        if recorded.subscription.get_publisher_count() != 1:
            return
        self._gaps.count(recorded.topic, skipped)
        new = self._gaps.due(recorded.topic, now_ns)
        if new:
            self.get_logger().warning(
                f'{recorded.topic}: {new} message(s) never reached the recorder (the publisher\'s '
                f'sequence numbers skipped them; {self._gaps.lost[recorded.topic]} so far): DDS '
                'dropped them, e.g. a reliable publisher\'s history depth was full; see '
                'docs/recording.md')

    def drain(self, until_ns: int | None = None) -> int:
        """Take and write every message received before ``until_ns`` (default: now).

        Messages that keep arriving meanwhile do not make this endless: taking stops at the
        first one received after ``until_ns`` (which is still written).
        """
        until_ns = time.time_ns() if until_ns is None else until_ns
        return sum(self._take_all(recorded, recorded.subscription, until_ns=until_ns)
                   for recorded in self._recorded.values())

    # -- pump parameters ----------------------------------------------------------------------

    def _store_snapshot(self, data: dict[str, str]) -> bool:
        """Write a ``pump_parameters`` record (``PumpParameterFollower``'s callback)."""
        try:
            self._bag.set_metadata(PUMP_METADATA, data)
        except (McapWriteError, OSError) as exc:
            self._fail(exc)
            return False
        return True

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
        if self._gaps.summary():
            lost += f'; never reached the recorder: {self._gaps.summary()}'
        self.get_logger().info(
            f'stopped: {written} messages in {", ".join(map(str, paths))} ({drained} taken at '
            f'shutdown{lost})')
        for path in self._bag.unfinished:
            self.get_logger().error(f'{path} has no summary (readable in order; complete it '
                                    f'with `igp-sim recover {path}`)')
        return [str(p) for p in paths]


def _check(values: dict[str, Any]) -> None:
    """What the table's rows cannot say: at least one topic, a split size that is off or
    large enough.
    """
    topics = values['topics']
    if not topics:  # rclpy gives None for `topics:=[]`
        raise ParameterError('parameter topics: [] (an empty list); name at least one topic, '
                             "e.g. \"topics:=['pressure']\" (entries NAME or NAME:pkg/msg/Type)")
    if not all(t.strip() for t in topics):
        raise ParameterError(f'parameter topics: {topics!r}; expected a non-empty list of topic '
                             'names (NAME or NAME:pkg/msg/Type)')
    if 0 < values['split_size'] < MIN_SPLIT_SIZE:
        raise ParameterError(f'parameter split_size: {values["split_size"]} B; 0 (off) or >= '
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

    return usage_text('recorder_node', __doc__.split('\n\n')[0], help_table(PARAMETERS))


def main(args: list[str] | None = None) -> int:
    """Record until SIGINT/SIGTERM (exit 0); bad parameters or output exit 2, a write error 1."""
    from igp_sim.nodes.dds_profile import use_writer_profile
    from igp_sim.nodes.runner import run_node

    use_writer_profile()  # before rclpy.init (loopback-only transports with LOCALHOST)

    if hasattr(signal, 'SIGXFSZ'):  # a file size limit: get EFBIG, not death
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    return run_node('recorder_node', RecorderNode, args, help_text=help_text, spin=_spin)


__all__ = ['RecorderNode', 'main', 'DEFAULT_TOPICS', 'PARAMETERS']

if __name__ == '__main__':
    sys.exit(main())
