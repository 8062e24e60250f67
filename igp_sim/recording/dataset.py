"""Load the pump's streams from a recording (our files, split sets, rosbag2 bags) into arrays.

``pressure``, ``volume`` and ``delivery`` are ``std_msgs/msg/Float64MultiArray`` blocks of N
samples x K channels (row-major; ``layout.dim[1].label`` names the channels, comma-separated);
``speed``, ``inlet_pressure``, ``outlet_pressure`` and ``load_area`` are
``std_msgs/msg/Float64``. Topics are found by their last name component (so ``/pressure`` and
``/pump/pressure`` both work) unless named.

A bench instrument's ``faults/events`` (``diagnostic_msgs/msg/DiagnosticStatus``, one per start
or end of a fault; ``igp_sim.recording.fault_events``) are kept for the topic in the pressure
topic's namespace, each with the number of pressure samples recorded before it.

The recorder stores the pump's parameters as a ``pump_parameters`` Metadata record, again after
every restart or parameter change; ``snapshots`` keeps each with its place in the pressure
stream, and ``teeth_parts`` gives the ``teeth_pinion`` in force for each part of the recording,
checked against the parameter table.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from igp_sim.parameters import ParameterError, spec, validate_value
from igp_sim.recording.analysis import CycleAccumulator, CycleTable
from igp_sim.recording.cdr import (
    CdrError,
    decode_diagnostic_status,
    decode_float64,
    decode_float64_multi_array,
)
from igp_sim.recording.delivery import DELIVERY_CHANNELS, DeliveryCycles, DeliveryTable
from igp_sim.recording.fault_events import EVENT_TYPE, EVENTS_TOPIC, event_of
from igp_sim.recording.reader import (
    McapScanner,
    RawMessage,
    ScanProblem,
    continues,
    iter_messages,
    recording_files,
)
from igp_sim.recording.snapshots import PUMP_METADATA

__all__ = ['Series', 'SampleBlock', 'PumpRecording', 'load_recording', 'teeth_pinion_of',
           'PUMP_METADATA', 'MissingChannel', 'TeethPart', 'teeth_parts', 'PRESSURE_CHANNELS',
           'stream_cycles', 'decode_samples', 'delivery_cycles']

ARRAY_TYPE = 'std_msgs/msg/Float64MultiArray'
SCALAR_TYPE = 'std_msgs/msg/Float64'
_SCALARS = ('speed', 'inlet_pressure', 'outlet_pressure', 'load_area')
#: The sample topics, found by their last name component.
_ARRAYS = ('pressure', 'volume', 'delivery')
#: The end of an events topic's name (``/faults/events``, ``/bench1/faults/events``).
EVENTS_SUFFIX = '/' + EVENTS_TOPIC
#: The channels analysis and plots need, in pump_node's order.
PRESSURE_CHANNELS = ('t', 'angle', 'p1', 'p2')


class MissingChannel(ValueError):
    """A sample topic lacks a channel the command needs; the message names what it has."""


@dataclasses.dataclass
class Series:
    """A scalar topic: receive times (ns since the epoch) and values."""

    topic: str
    log_time: np.ndarray
    value: np.ndarray


@dataclasses.dataclass
class SampleBlock:
    """A multi-channel sample stream: ``columns[label]`` arrays, plus per-message receive time
    (ns) and sample count, so samples can be put on the receive time axis.
    """

    topic: str
    labels: tuple[str, ...]
    columns: dict[str, np.ndarray]
    message_log_time: np.ndarray
    message_samples: np.ndarray
    #: First and last ``t`` of each message, shape (messages, 2), when only an index was
    #: loaded (``load_recording(index_only=True)``: ``columns`` is then empty).
    message_t: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.message_samples.sum())

    def column(self, label: str) -> np.ndarray:
        """One channel; ``MissingChannel`` names the labels present."""
        try:
            return self.columns[label]
        except KeyError:
            raise MissingChannel(f'{self.topic} has no channel {label!r}; channels: '
                                 f'{", ".join(self.labels)}') from None

    def require(self, labels: Sequence[str], what: str) -> None:
        """``MissingChannel`` unless every one of ``labels`` is present (``what`` needs them)."""
        missing = [label for label in labels if label not in self.labels]
        if missing:
            raise MissingChannel(
                f'{self.topic} has channels {",".join(self.labels)}, not '
                f'{",".join(missing)}: {what} needs {",".join(labels)} (pump_node\'s pressure '
                'topic); name that topic with --topic')

    def message_starts(self) -> np.ndarray:
        """Index of each message's first sample."""
        return np.concatenate(([0], np.cumsum(self.message_samples)[:-1])).astype(np.int64)

    def stream_segments(self) -> list[slice]:
        """Sample ranges of one stream each: a new one starts where ``t`` does not increase
        (the publisher restarted, or another recording follows).
        """
        if 't' not in self.columns and self.message_t is not None:  # index only
            bounds = self.message_t
            if not len(bounds):
                return []
            breaks = self.message_starts()[np.flatnonzero(~(bounds[1:, 0] > bounds[:-1, 1])) + 1]
            total = len(self)
        else:
            t = self.column('t')
            if not len(t):
                return []
            breaks = np.flatnonzero(~(np.diff(t) > 0)) + 1
            total = len(t)
        edges = np.concatenate(([0], breaks, [total]))
        return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


@dataclasses.dataclass
class PumpRecording:
    """Everything the analysis reads from a recording."""

    files: list[Path]
    pressure: SampleBlock | None
    volume: SampleBlock | None
    scalars: dict[str, Series]
    metadata: dict[str, dict[str, str]]
    topic_counts: dict[str, int]
    lost_messages: int
    problems: list[ScanProblem]
    #: Each stored ``pump_parameters`` record with the number of pressure samples before it.
    snapshots: list[tuple[int, dict[str, str]]] = dataclasses.field(default_factory=list)
    #: Things the reader decided that the user should hear of (files read once, ...).
    notes: list[str] = dataclasses.field(default_factory=list)
    #: The ``delivery`` topic (t, angle, flow, torque, outlet_pressure), if recorded.
    delivery: SampleBlock | None = None
    #: The ``faults/events`` topic beside the pressure topic (None if not recorded), and its
    #: events in recording order, each with the number of pressure samples before it.
    events_topic: str | None = None
    fault_events: list[tuple[int, Any]] = dataclasses.field(default_factory=list)

    def parameter(self, name: str) -> str | None:
        """A pump parameter stored by the recorder (as text; the last snapshot), if any."""
        return self.metadata.get(PUMP_METADATA, {}).get(name)


def decode_samples(topic: str, data: bytes | memoryview) -> tuple[tuple[str, ...], np.ndarray]:
    """Channel labels and the N x K sample rows of one sample message (``CdrError`` if the
    message is not an N x K ``Float64MultiArray`` with one label per channel).
    """
    dims, offset, values = decode_float64_multi_array(data)
    if len(dims) < 2:
        raise CdrError(f'{topic}: message without a 2-D layout (dim = '
                       f'{[d.label for d in dims]}); expected sample x channel')
    n, k = dims[0].size, dims[1].size
    labels = tuple(s.strip() for s in dims[1].label.split(','))
    if len(labels) != k:
        raise CdrError(f'{topic}: {len(labels)} channel labels for {k} channels')
    if len(values) < offset + n * k:
        raise CdrError(f'{topic}: {len(values)} values for {n} x {k} samples')
    return labels, values[offset:offset + n * k].reshape(n, k)


class _BlockBuilder:
    def __init__(self, topic: str, keep: bool = True) -> None:
        self.topic = topic
        self.keep = keep  # keep the samples, else only each message's first and last t
        self.labels: tuple[str, ...] | None = None
        self.parts: list[np.ndarray] = []
        self.bounds: list[tuple[float, float]] = []
        self.log_times: list[int] = []
        self.counts: list[int] = []

    def add(self, data: bytes | memoryview, log_time: int) -> None:
        """Add one message (``CdrError`` if it does not decode: nothing is added then)."""
        labels, rows = decode_samples(self.topic, data)
        if self.labels is None:
            self.labels = labels
        elif labels != self.labels:
            raise ValueError(f'{self.topic}: channels changed from {self.labels} to {labels}')
        if self.keep:  # a copy: a view would keep the whole chunk read alive
            self.parts.append(rows.copy())
        elif 't' in labels and len(rows):
            i = labels.index('t')
            self.bounds.append((float(rows[0, i]), float(rows[-1, i])))
        else:
            self.bounds.append((math.nan, math.nan))
        self.log_times.append(log_time)
        self.counts.append(len(rows))

    def build(self) -> SampleBlock | None:
        if self.labels is None:
            return None
        total = sum(self.counts)
        if not self.keep:
            return SampleBlock(self.topic, self.labels, {},
                               np.asarray(self.log_times, dtype=np.int64),
                               np.asarray(self.counts, dtype=np.int64),
                               np.asarray(self.bounds, dtype=np.float64).reshape(-1, 2))
        # Column by column, dropping each message once copied: about one copy of the data is
        # held at once, not three.
        columns = {label: np.empty(total) for label in self.labels}
        at = 0
        parts, self.parts = self.parts[::-1], []
        while parts:
            part = parts.pop()
            n = len(part)
            for i, label in enumerate(self.labels):
                columns[label][at:at + n] = part[:, i]
            at += n
        return SampleBlock(self.topic, self.labels, columns,
                           np.asarray(self.log_times, dtype=np.int64),
                           np.asarray(self.counts, dtype=np.int64))


class _Undecodable:
    """Messages of a topic used by the analysis that do not decode (empty, cut, not the
    type): skipped, and reported once per file and topic with the first one's reason.
    """

    def __init__(self) -> None:
        self._seen: dict[tuple[Path, str], tuple[int, int, str]] = {}

    def add(self, message: RawMessage, exc: Exception) -> None:
        key = (message.path, message.topic)
        count, offset, reason = self._seen.get(key, (0, message.offset, str(exc)))
        self._seen[key] = (count + 1, offset, reason)

    def problems(self) -> list[ScanProblem]:
        out = []
        for (path, topic), (count, offset, reason) in self._seen.items():
            what = (f'a message on {topic} does not decode ({reason})' if count == 1 else
                    f'{count} messages on {topic} do not decode (the first: {reason})')
            out.append(ScanProblem(path, offset, what,
                                   'skipped it' if count == 1 else 'skipped them'))
        return out


def _role(topic: str, type_name: str, wanted: dict[str, str | None]) -> str | None:
    for role, name in wanted.items():
        expected = ARRAY_TYPE if role in _ARRAYS else SCALAR_TYPE
        if name is not None:
            if topic == name or topic == '/' + name.lstrip('/'):
                return role
        elif topic.rsplit('/', 1)[-1] == role and type_name == expected:
            return role
    return None


def load_recording(paths: Sequence[str | Path], *, pressure_topic: str | None = None,
                   volume_topic: str | None = None, volume: bool = True,
                   index_only: bool = False, delivery_topic: str | None = None
                   ) -> PumpRecording:
    """Read ``paths`` (files, split files, bag folders). Broken files are listed in
    ``problems`` with what they held before the break; ``volume=False`` skips the volume topic
    (less memory when it is not needed); ``index_only`` keeps of the pressure samples only
    each message's first and last ``t`` (``SampleBlock.message_t``), for ``stream_cycles``,
    and so of the delivery samples (``delivery_cycles`` reads them again).

    Sequence numbers count lost messages within one publisher's stream: they carry over from
    a file to the next part of its split set only, and a sequence that goes back (a new
    publisher) starts counting afresh.
    """
    notes: list[str] = []
    files = recording_files(paths, notes)
    wanted: dict[str, str | None] = {'pressure': pressure_topic, 'volume': volume_topic,
                                     'delivery': delivery_topic}
    wanted.update({name: None for name in _SCALARS})
    problems: list[ScanProblem] = []
    scanners: list[McapScanner] = []
    builders: dict[str, _BlockBuilder] = {}
    scalars: dict[str, tuple[str, list[int], list[float]]] = {}
    roles: dict[tuple[Path, int], str | None] = {}
    topic_counts: dict[str, int] = {}
    topic_roles: dict[str, set[str]] = {}
    last_sequence: dict[tuple[str, int], int] = {}
    snapshots: list[tuple[int, dict[str, str]]] = []
    lost = 0
    current: Path | None = None
    events: dict[str, list[tuple[int, Any]]] = {}

    undecodable = _Undecodable()

    def pressure_samples() -> int:
        builder = builders.get('pressure')
        return sum(builder.counts) if builder is not None else 0

    def on_metadata(name: str, record: dict[str, str]) -> None:
        if name == PUMP_METADATA:
            snapshots.append((pressure_samples(), record))

    for message in iter_messages(files, problems=problems, scanners=scanners,
                                 on_metadata=on_metadata):
        if message.path != current:
            if current is None or not continues(current, message.path):
                last_sequence.clear()
            current = message.path
        topic = message.topic
        topic_counts[topic] = topic_counts.get(topic, 0) + 1
        key = (message.path, message.channel.id)
        if key not in roles:
            type_name = message.schema.name if message.schema else ''
            roles[key] = _role(topic, type_name, wanted)
            if roles[key] in _ARRAYS and type_name not in (ARRAY_TYPE, ''):
                raise ValueError(f'{topic} is a {type_name} topic, not {ARRAY_TYPE}: name a '
                                 'sample topic (t,angle,p1,p2 like pump_node\'s pressure) with '
                                 '--topic')
            if roles[key] is not None:
                topic_roles.setdefault(roles[key], set()).add(topic)
        role = roles[key]
        if role is None and topic.endswith(EVENTS_SUFFIX) and \
                message.schema is not None and message.schema.name == EVENT_TYPE:
            try:
                event = event_of(decode_diagnostic_status(message.payload))
            except (CdrError, ValueError) as exc:
                undecodable.add(message, exc)
            else:
                events.setdefault(topic, []).append((pressure_samples(), event))
            continue
        if role is None or (role == 'volume' and not volume):
            continue
        if message.sequence:
            seq_key = (topic, message.channel.id)
            previous = last_sequence.get(seq_key)
            if previous is not None and message.sequence > previous + 1:
                lost += message.sequence - previous - 1
            last_sequence[seq_key] = message.sequence
        try:
            if role in _ARRAYS:
                builder = builders.get(role)
                if builder is None:
                    builder = builders[role] = _BlockBuilder(topic, keep=not index_only)
                if builder.topic != topic:
                    continue
                builder.add(message.payload, message.log_time)
            else:
                entry = scalars.setdefault(role, (topic, [], []))
                if entry[0] == topic:
                    value = decode_float64(message.payload)
                    entry[1].append(message.log_time)
                    entry[2].append(value)
        except CdrError as exc:
            undecodable.add(message, exc)
    problems.extend(undecodable.problems())
    for role, topics in topic_roles.items():
        if len(topics) > 1:
            raise ValueError(f'several {role} topics ({", ".join(sorted(topics))}); choose one '
                             f'with --topic')
    pressure = builders['pressure'].build() if 'pressure' in builders else None
    # the events of the pump whose pressure is analysed: the topic in its namespace
    events_topic = None if pressure is None else \
        pressure.topic.rsplit('/', 1)[0] + '/' + EVENTS_SUFFIX.lstrip('/')
    metadata: dict[str, dict[str, str]] = {}
    for scanner in scanners:
        for name, records in scanner.metadata.items():
            for record in records:
                metadata.setdefault(name, {}).update(record)
    return PumpRecording(
        files=files,
        pressure=pressure,
        volume=builders['volume'].build() if 'volume' in builders else None,
        delivery=builders['delivery'].build() if 'delivery' in builders else None,
        scalars={role: Series(topic, np.asarray(times, dtype=np.int64),
                              np.asarray(values, dtype=np.float64))
                 for role, (topic, times, values) in scalars.items()},
        metadata=metadata, topic_counts=topic_counts, lost_messages=lost, problems=problems,
        snapshots=snapshots, notes=notes,
        events_topic=events_topic if events_topic in events else None,
        fault_events=events.get(events_topic, []))


@dataclasses.dataclass(frozen=True)
class TeethPart:
    """Samples ``[start, stop)`` analysed with ``teeth_pinion``; ``source`` says where that
    number came from (``--teeth-pinion``, ``recording``, ``default``); ``note`` why a stored
    value was not used.
    """

    start: int
    stop: int
    teeth_pinion: int
    source: str
    note: str | None = None


def _stored_teeth(snapshot: dict[str, str]) -> tuple[int | None, str | None]:
    """The snapshot's ``teeth_pinion`` checked against the parameter table, or why not."""
    text = snapshot.get('teeth_pinion')
    if text is None:
        return None, None
    try:
        return int(validate_value('teeth_pinion', text.strip())), None
    except ParameterError as exc:
        return None, str(exc)


def teeth_parts(recording: PumpRecording, override: int | None = None) -> list[TeethPart]:
    """The pressure samples cut into parts of one ``teeth_pinion`` each.

    ``override`` applies to all. Else each stream segment (``SampleBlock.stream_segments``)
    uses the last snapshot stored before its end (the recorder stores one after every restart
    or parameter change, shortly after it), the first snapshot if none precedes it, and the
    table's default if there is none or the stored value is invalid (``note`` says so).
    """
    block = recording.pressure
    n = len(block) if block is not None else 0
    default = int(spec('teeth_pinion').default)
    if override is not None:
        return [TeethPart(0, n, override, '--teeth-pinion')]
    if not recording.snapshots or block is None or n == 0:
        return [TeethPart(0, n, default, 'default')]
    parts: list[TeethPart] = []
    for segment in block.stream_segments():
        before = [snap for at, snap in recording.snapshots if at < segment.stop]
        snapshot = before[-1] if before else recording.snapshots[0][1]
        teeth, problem = _stored_teeth(snapshot)
        if teeth is not None:
            part = TeethPart(segment.start, segment.stop, teeth, 'recording')
        elif problem is not None:
            part = TeethPart(segment.start, segment.stop, default, 'default',
                             f"the recording's {problem}; used the default {default} (give "
                             '--teeth-pinion to set it)')
        else:
            part = TeethPart(segment.start, segment.stop, default, 'default')
        last = parts[-1] if parts else None
        if last is not None and (last.teeth_pinion, last.source, last.note) == \
                (part.teeth_pinion, part.source, part.note):
            parts[-1] = dataclasses.replace(last, stop=part.stop)
        else:
            parts.append(part)
    return parts


def teeth_pinion_of(recording: PumpRecording, override: int | None = None,
                    default: int = 13) -> int:
    """``override`` if given, else the stored ``teeth_pinion`` of the recording's first part
    (if valid), else ``default``.
    """
    if override is not None:
        return override
    part = teeth_parts(recording)[0]
    return part.teeth_pinion if part.source == 'recording' else default


def stream_cycles(recording: PumpRecording, override: int | None = None,
                  block_samples: int = 1 << 16) -> list[tuple[TeethPart, CycleTable]]:
    """The mesh-cycle table of each part of ``recording`` (loaded with ``index_only``),
    reading its pressure samples again message by message: memory stays at about
    ``block_samples`` samples plus the tables (and the message being read), whatever the length
    of the recording or of one message.
    """
    block = recording.pressure
    if block is None:
        return []
    parts = teeth_parts(recording, override)
    labels = block.labels
    columns = [labels.index(name) for name in PRESSURE_CHANNELS]
    current = 0
    accumulators = [CycleAccumulator(part.teeth_pinion, first_index=part.start)
                    for part in parts]
    held: list[np.ndarray] = []
    held_count = 0
    at = 0  # index of the first held sample

    def flush() -> None:
        nonlocal held, held_count, at, current
        if not held:
            return
        rows = np.concatenate(held) if len(held) > 1 else held[0]
        held, held_count = [], 0
        start = 0
        while start < len(rows):
            while current < len(parts) - 1 and at + start >= parts[current].stop:
                current += 1
            stop = min(len(rows), parts[current].stop - at) if current < len(parts) - 1 \
                else len(rows)
            # at most block_samples at a time, even out of one huge message: the
            # accumulator's working arrays stay that small
            stop = min(stop, start + block_samples)
            piece = rows[start:stop]
            accumulators[current].add(*(piece[:, c] for c in columns))
            start = stop
        at += len(rows)

    for message in iter_messages(recording.files, topics=[block.topic], problems=[]):
        try:
            message_labels, rows = decode_samples(block.topic, message.payload)
        except CdrError:  # skipped, as load_recording did (and reported)
            continue
        if message_labels != labels:
            raise ValueError(f'{message.path}: {block.topic}: channels changed from {labels} '
                             f'to {message_labels}')
        held.append(rows)
        held_count += len(rows)
        if held_count >= block_samples:
            flush()
    flush()
    return list(zip(parts, (a.finish() for a in accumulators)))


def delivery_cycles(recording: PumpRecording, override: int | None = None
                    ) -> DeliveryTable | None:
    """The per-mesh-cycle delivery table (``igp_sim.recording.delivery``) of ``recording``
    with the ``teeth_pinion`` of ``teeth_pinion_of``, or None without a delivery topic. A
    recording loaded ``index_only`` is read again message by message (bounded memory).
    """
    block = recording.delivery
    if block is None or len(block) == 0:
        return None
    block.require(DELIVERY_CHANNELS, 'the delivery analysis')
    columns = [block.labels.index(name) for name in DELIVERY_CHANNELS]
    cycles = DeliveryCycles(teeth_pinion_of(recording, override))
    if block.message_t is None:
        cycles.add(*(block.column(name) for name in DELIVERY_CHANNELS))
        return cycles.finish()
    for message in iter_messages(recording.files, topics=[block.topic], problems=[]):
        try:
            labels, rows = decode_samples(block.topic, message.payload)
        except CdrError:  # skipped, as load_recording did (and reported)
            continue
        if labels != block.labels:
            raise ValueError(f'{message.path}: {block.topic}: channels changed from '
                             f'{block.labels} to {labels}')
        cycles.add(*(rows[:, c] for c in columns))
    return cycles.finish()
