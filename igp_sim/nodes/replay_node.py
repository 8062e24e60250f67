"""replay_node: play an MCAP recording (ours or rosbag2's) back onto its topics.

A thin ROS 2 adapter over ``igp_sim.recording.reader``. The serialized bytes of every message
are published as they were recorded (no deserialization), each at its recorded log time
relative to the first one, divided by ``rate``. Publishers are created for all topics first,
with the QoS the recording's publishers offered; playback starts ``delay`` later so subscribers
can match. ``publish_clock`` publishes the playback time on ``/clock`` (``clock_rate`` Hz), so
nodes with ``use_sim_time`` follow the recording.

A truncated or corrupt file is played up to the break; then the error names the file and the
byte where it breaks and the node exits with 1. SIGINT/SIGTERM stop playback (exit 0). A
recording with no playable channel (types not installed, or none of ``topics``) is refused at
start (exit 2); one whose channels hold no message exits 1. Types are resolved only as
``pkg/msg/Type`` of installed interface packages (``igp_sim.recording.interfaces``): nothing a
file names is imported otherwise.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from pathlib import Path
from typing import Any

from rclpy.duration import Duration
from rclpy.node import Node

from igp_sim.nodes.node_config import (
    ParameterError,
    Setting,
    declare,
    help_table,
    warn_unknown_arguments,
)
from igp_sim.recording.interfaces import InterfaceError, message_class
from igp_sim.recording.qos import from_yaml, offer_for_recording, to_rclpy
from igp_sim.recording.reader import (
    McapFormatError,
    McapScanner,
    ScanProblem,
    iter_messages,
    recording_files,
)
from igp_sim.recording.snapshots import PUMP_METADATA, RECORDED_PARAMETER

#: Longest single sleep while waiting for a message's time, s (keeps stop requests and /clock
#: responsive).
MAX_SLEEP = 0.05
#: Sleeping ends this early and the rest is spun, for sub-millisecond timing, s.
SPIN_MARGIN = 0.0015
#: Below this ``queue_depth`` a subscriber that falls behind loses messages easily (warned).
SMALL_QUEUE = 10


PARAMETERS: tuple[Setting, ...] = (
    Setting('file', '', 'recording to play: an .mcap file, or a bag folder / split set '
                        '(NAME_0.mcap, NAME_1.mcap, ...) played in order'),
    Setting('rate', 1.0, 'playback speed factor (2.0 = twice as fast)', kind=float, low=1e-3,
            high=1000.0),
    Setting('loop', False, 'play again from the start when the end is reached', kind=bool),
    Setting('topics', None, 'topics to play (default: all)', kind=list),
    Setting('start_offset', 0.0, 'skip this much of the recording [s]', kind=float, low=0.0,
            high=1e9),
    Setting('publish_clock', False, 'publish the playback time on /clock', kind=bool),
    Setting('clock_rate', 100.0, '/clock messages per second of wall time [Hz]', kind=float,
            low=1.0, high=10000.0),
    Setting('delay', 1.0, 'wait between creating the publishers and the first message, so '
                          'subscribers can match [s]', kind=float, low=0.0, high=3600.0),
    Setting('queue_depth', 100, 'history depth of each publisher [messages]', kind=int, low=1,
            high=1_000_000),
)


class ReplayNode(Node):
    """Publish the messages of a recording with their recorded timing."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('replay_node', **kwargs)
        values = self._declare()
        self._files = self._open(values['file'])
        # the recording's pump parameters, for a recorder that records this replay (they are
        # the pump's, not this player's); read-only, never taken from the command line
        self.declare_parameter(
            RECORDED_PARAMETER, json.dumps(_pump_parameters(self._files) or {}, sort_keys=True),
            _recorded_descriptor(), ignore_override=True)
        self._rate: float = values['rate']
        self._loop: bool = values['loop']
        self._offset_ns = round(values['start_offset'] * 1e9)
        self._delay: float = values['delay']
        self._clock_period = 1.0 / values['clock_rate']
        wanted = values['topics']
        self._filter = None if not wanted else {'/' + t.strip().lstrip('/') for t in wanted}
        self._topic_pubs: dict[str, Any] = {}
        self._depth: int = values['queue_depth']
        self.unacknowledged: list[str] = []
        self._first_log_time = self._create_publishers(values['queue_depth'])
        self._clock_pub = None
        if values['publish_clock']:
            from rosgraph_msgs.msg import Clock
            self._clock_type = Clock
            self._clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.stop = threading.Event()
        self.done = threading.Event()
        self.problems: list[ScanProblem] = []
        self.published = 0
        self.max_late = 0.0
        self._thread = threading.Thread(target=self._run, name='replay', daemon=True)
        self.get_logger().info(
            f'ready: playing {", ".join(str(f) for f in self._files)} at rate {self._rate:g} '
            f'({len(self._topic_pubs)} topics: {", ".join(sorted(self._topic_pubs))})')

    def start(self) -> None:
        """Start playback in a background thread."""
        self._thread.start()

    # -- set-up -------------------------------------------------------------------------------

    def _declare(self) -> dict[str, Any]:
        values = declare(self, PARAMETERS)
        if not values['file']:
            raise ParameterError('parameter file is required: the .mcap file or bag folder to '
                                 'play (-p file:=run.mcap)')
        warn_unknown_arguments(self, PARAMETERS)
        return values

    def _open(self, name: str) -> list[Path]:
        try:
            files = recording_files([name])
        except (OSError, ValueError) as exc:
            raise ParameterError(f'parameter file: {exc}') from None
        if not files:
            raise ParameterError(f'parameter file: {name} holds no .mcap file')
        return files

    def _create_publishers(self, depth: int) -> int | None:
        """Publishers for every (wanted) channel of every file; returns the first log time."""
        channels: dict[str, tuple[str, str]] = {}
        first: int | None = None
        for path in self._files:
            scanned = _channels(path)
            if scanned is None:
                continue
            found, start = scanned
            channels.update({topic: v for topic, v in found.items() if topic not in channels})
            if start is not None:
                first = start if first is None else min(first, start)
        unplayable: list[str] = []
        for topic, (type_name, qos_text) in sorted(channels.items()):
            if self._filter is not None and topic not in self._filter:
                continue
            try:
                msg_type = message_class(type_name)
            except InterfaceError as exc:
                unplayable.append(f'{topic} ({exc})')
                self.get_logger().error(f'cannot play {topic}: type {type_name!r}: {exc}')
                continue
            try:
                offers = from_yaml(qos_text)
            except ValueError as exc:
                self.get_logger().warning(f'{topic}: unreadable offered_qos_profiles ({exc}); '
                                          'using the default QoS')
                offers = []
            qos = to_rclpy(offer_for_recording(offers, depth=depth))
            self._topic_pubs[topic] = self.create_publisher(msg_type, topic, qos)
        missing = set() if self._filter is None else self._filter - set(channels)
        if missing:
            self.get_logger().warning(f'not in the recording: {", ".join(sorted(missing))}')
        if not self._topic_pubs:
            reasons = unplayable + [f'{t} (not in the recording)' for t in sorted(missing)]
            raise ParameterError(
                f'nothing to play in {", ".join(str(f) for f in self._files)}: '
                + ('; '.join(reasons) if reasons else 'the recording has no channels'))
        if depth < SMALL_QUEUE:
            self.get_logger().warning(
                f'queue_depth {depth}: a subscriber more than {depth} message(s) behind loses '
                'messages without notice (KEEP_LAST history; a publisher cannot count them); '
                'raise queue_depth, or count them in a recording with `igp-sim analyze` '
                '(lost messages)')
        return first

    # -- playback -----------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            if self._delay and self.stop.wait(self._delay):
                return
            while not self.stop.is_set():
                self._play_once()
                if not self._loop or self.problems or self.published == 0:
                    break
        except Exception as exc:  # noqa: BLE001 - reported, then the node exits with 1
            self.problems.append(ScanProblem(Path(str(self._files[0])), 0, f'playback: {exc}'))
        finally:
            self._linger()
            if self.published == 0 and not self.stop.is_set() and not self.problems:
                self.problems.append(ScanProblem(
                    Path(str(self._files[0])), 0,
                    f'no message to play on {", ".join(sorted(self._topic_pubs))}'
                    + (f' after start_offset {self._offset_ns / 1e9:g} s'
                       if self._offset_ns else '')))
            self.done.set()

    def _play_once(self) -> None:
        topics = set(self._topic_pubs)
        begin = None if self._first_log_time is None else self._first_log_time + self._offset_ns
        wall0 = 0.0
        last_clock = -math.inf
        problems: list[ScanProblem] = []
        for message in iter_messages(self._files, topics=topics, problems=problems):
            if self.stop.is_set():
                return
            if begin is None:
                begin = message.log_time + self._offset_ns
            if message.log_time < begin:
                continue
            if wall0 == 0.0:
                wall0 = time.monotonic()
            target = wall0 + (message.log_time - begin) / 1e9 / self._rate
            while True:
                now = time.monotonic()
                if self._clock_pub is not None and now - last_clock >= self._clock_period:
                    self._publish_clock(begin + (now - wall0) * self._rate * 1e9)
                    last_clock = now
                remaining = target - now
                if remaining <= 0:
                    break
                if remaining > SPIN_MARGIN:
                    if self.stop.wait(min(remaining - SPIN_MARGIN, MAX_SLEEP)):
                        return
            late = time.monotonic() - target
            self.max_late = max(self.max_late, late)
            self._topic_pubs[message.topic].publish(message.data)
            self.published += 1
        self.problems.extend(problems)

    def _publish_clock(self, playback_ns: float) -> None:
        msg = self._clock_type()
        ns = int(playback_ns)
        msg.clock.sec, msg.clock.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        self._clock_pub.publish(msg)

    def _linger(self) -> None:
        """Give reliable subscribers the last messages before the process exits; name the
        topics whose subscribers did not acknowledge everything (messages were lost to them).
        """
        unacked = []
        for topic, publisher in self._topic_pubs.items():
            try:
                if not publisher.wait_for_all_acked(Duration(seconds=2)):
                    unacked.append(topic)
            except Exception:  # noqa: BLE001 - best effort (best-effort QoS has no acks)
                pass
        if unacked:
            self.unacknowledged = unacked
            self.get_logger().warning(
                f'not every message was acknowledged by the subscribers of '
                f'{", ".join(sorted(unacked))} within 2 s: they may have missed messages '
                f'(queue_depth {self._depth})')


def _recorded_descriptor() -> Any:
    from igp_sim.ros_params import fixed_descriptor

    return fixed_descriptor('the pump parameters stored in the recording (its first '
                            'pump_parameters record, JSON; {} if none): recorder_node stores '
                            'them when it records this replay')


def _pump_parameters(files: list[Path]) -> dict[str, str] | None:
    """The first ``pump_parameters`` Metadata record of the recording (from the files'
    summaries; None if there is none or no file is finished).
    """
    from mcap.reader import make_reader

    for path in files:
        try:
            with open(path, 'rb') as f:
                for record in make_reader(f).iter_metadata():
                    if record.name == PUMP_METADATA:
                        return dict(record.metadata)
        except Exception:  # noqa: BLE001 - unfinished or damaged: no summary to ask
            continue
    return None


def _channels(path: Path) -> tuple[dict[str, tuple[str, str]], int | None] | None:
    """``{topic: (type, offered_qos_profiles)}`` and the first log time of one file.

    From the summary when the file is finished, else by scanning it.
    """
    try:
        from mcap.reader import make_reader

        with open(path, 'rb') as f:
            summary = make_reader(f).get_summary()
        if summary is not None and summary.statistics is not None:
            out = {}
            for channel in summary.channels.values():
                schema = summary.schemas.get(channel.schema_id)
                out[channel.topic] = (schema.name if schema else '',
                                      channel.metadata.get('offered_qos_profiles', ''))
            start = summary.statistics.message_start_time if summary.statistics.message_count \
                else None
            return out, start
    except Exception:  # noqa: BLE001 - unfinished or damaged: scan instead
        pass
    scanner = McapScanner(path)
    first = None
    try:
        for message in scanner.messages():
            first = message.log_time if first is None else min(first, message.log_time)
    except McapFormatError:
        pass
    out = {}
    for channel in scanner.channels.values():
        schema = scanner.schemas.get(channel.schema_id)
        out[channel.topic] = (schema.name if schema else '',
                              channel.metadata.get('offered_qos_profiles', ''))
    return out, first


def _spin(node: ReplayNode, executor: Any, stop: threading.Event) -> int:
    node.start()
    while not stop.is_set() and not node.done.is_set():
        executor.spin_once(timeout_sec=0.05)
    node.stop.set()
    node.done.wait(5.0)
    logger = node.get_logger()
    for problem in node.problems:
        logger.error(f'{problem} (played the {node.published} messages before it)')
    logger.info(f'done: published {node.published} messages, latest '
                f'{node.max_late * 1e3:.2f} ms behind schedule')
    return 1 if node.problems else 0


def help_text() -> str:
    """``replay_node --help``: usage and the node's parameters."""
    from igp_sim.nodes.runner import usage_text

    return usage_text('replay_node', __doc__.split('\n\n')[0], help_table(PARAMETERS))


def main(args: list[str] | None = None) -> int:
    """Play, then exit 0; 1 if the recording is broken; 2 for bad parameters."""
    from igp_sim.nodes.dds_profile import use_writer_profile
    from igp_sim.nodes.runner import run_node

    use_writer_profile()  # before rclpy.init (loopback-only transports with LOCALHOST)

    return run_node('replay_node', ReplayNode, args, help_text=help_text, spin=_spin)


__all__ = ['ReplayNode', 'main', 'PARAMETERS']

if __name__ == '__main__':
    sys.exit(main())
