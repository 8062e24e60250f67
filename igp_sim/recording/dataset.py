"""Load the pump's streams from a recording (our files, split sets, rosbag2 bags) into arrays.

``pressure`` and ``volume`` are ``std_msgs/msg/Float64MultiArray`` blocks of N samples x K
channels (row-major; ``layout.dim[1].label`` names the channels, comma-separated); ``speed``,
``inlet_pressure`` and ``outlet_pressure`` are ``std_msgs/msg/Float64``. Topics are found by
their last name component (so ``/pressure`` and ``/pump/pressure`` both work) unless named.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from igp_sim.recording.cdr import CdrError, decode_float64, decode_float64_multi_array
from igp_sim.recording.reader import McapScanner, ScanProblem, iter_messages, recording_files

__all__ = ['Series', 'SampleBlock', 'PumpRecording', 'load_recording', 'teeth_pinion_of',
           'PUMP_METADATA']

ARRAY_TYPE = 'std_msgs/msg/Float64MultiArray'
SCALAR_TYPE = 'std_msgs/msg/Float64'
#: Name of the Metadata record in which the recorder stores the pump node's parameters.
PUMP_METADATA = 'pump_parameters'
_SCALARS = ('speed', 'inlet_pressure', 'outlet_pressure')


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

    def __len__(self) -> int:
        return int(self.message_samples.sum())

    def column(self, label: str) -> np.ndarray:
        """One channel; ``KeyError`` names the labels present."""
        try:
            return self.columns[label]
        except KeyError:
            raise KeyError(f'{self.topic} has no channel {label!r}; channels: '
                           f'{", ".join(self.labels)}') from None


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

    def parameter(self, name: str) -> str | None:
        """A pump parameter stored by the recorder (as text), if any."""
        return self.metadata.get(PUMP_METADATA, {}).get(name)


class _BlockBuilder:
    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.labels: tuple[str, ...] | None = None
        self.parts: list[np.ndarray] = []
        self.log_times: list[int] = []
        self.counts: list[int] = []

    def add(self, data: bytes, log_time: int) -> None:
        dims, offset, values = decode_float64_multi_array(data)
        if len(dims) < 2:
            raise CdrError(f'{self.topic}: message without a 2-D layout (dim = '
                           f'{[d.label for d in dims]}); expected sample x channel')
        n, k = dims[0].size, dims[1].size
        labels = tuple(s.strip() for s in dims[1].label.split(','))
        if len(labels) != k:
            raise CdrError(f'{self.topic}: {len(labels)} channel labels for {k} channels')
        if self.labels is None:
            self.labels = labels
        elif labels != self.labels:
            raise CdrError(f'{self.topic}: channels changed from {self.labels} to {labels}')
        if len(values) < offset + n * k:
            raise CdrError(f'{self.topic}: {len(values)} values for {n} x {k} samples')
        self.parts.append(values[offset:offset + n * k].reshape(n, k))
        self.log_times.append(log_time)
        self.counts.append(n)

    def build(self) -> SampleBlock | None:
        if self.labels is None:
            return None
        stacked = (np.concatenate(self.parts) if self.parts
                   else np.zeros((0, len(self.labels))))
        columns = {label: np.ascontiguousarray(stacked[:, i])
                   for i, label in enumerate(self.labels)}
        return SampleBlock(self.topic, self.labels, columns,
                           np.asarray(self.log_times, dtype=np.int64),
                           np.asarray(self.counts, dtype=np.int64))


def _role(topic: str, type_name: str, wanted: dict[str, str | None]) -> str | None:
    for role, name in wanted.items():
        expected = ARRAY_TYPE if role in ('pressure', 'volume') else SCALAR_TYPE
        if name is not None:
            if topic == name or topic == '/' + name.lstrip('/'):
                return role
        elif topic.rsplit('/', 1)[-1] == role and type_name == expected:
            return role
    return None


def load_recording(paths: Sequence[str | Path], *, pressure_topic: str | None = None,
                   volume_topic: str | None = None) -> PumpRecording:
    """Read ``paths`` (files, split files, bag folders). Broken files are listed in
    ``problems`` with what they held before the break; ``ValueError`` if no pressure data.
    """
    files = recording_files(paths)
    wanted: dict[str, str | None] = {'pressure': pressure_topic, 'volume': volume_topic}
    wanted.update({name: None for name in _SCALARS})
    problems: list[ScanProblem] = []
    scanners: list[McapScanner] = []
    builders: dict[str, _BlockBuilder] = {}
    scalars: dict[str, tuple[str, list[int], list[float]]] = {}
    roles: dict[tuple[Path, int], str | None] = {}
    topic_counts: dict[str, int] = {}
    topic_roles: dict[str, set[str]] = {}
    last_sequence: dict[tuple[str, int], int] = {}
    lost = 0
    for message in iter_messages(files, problems=problems, scanners=scanners):
        topic = message.topic
        topic_counts[topic] = topic_counts.get(topic, 0) + 1
        key = (message.path, message.channel.id)
        if key not in roles:
            type_name = message.schema.name if message.schema else ''
            roles[key] = _role(topic, type_name, wanted)
            if roles[key] is not None:
                topic_roles.setdefault(roles[key], set()).add(topic)
        role = roles[key]
        if role is None:
            continue
        if message.sequence:
            seq_key = (topic, message.channel.id)
            previous = last_sequence.get(seq_key)
            if previous is not None and message.sequence > previous + 1:
                lost += message.sequence - previous - 1
            last_sequence[seq_key] = message.sequence
        try:
            if role in ('pressure', 'volume'):
                builder = builders.setdefault(role, _BlockBuilder(topic))
                if builder.topic != topic:
                    continue
                builder.add(message.data, message.log_time)
            else:
                entry = scalars.setdefault(role, (topic, [], []))
                if entry[0] == topic:
                    entry[1].append(message.log_time)
                    entry[2].append(decode_float64(message.data))
        except CdrError as exc:
            raise ValueError(f'{message.path}: {exc}') from None
    for role, topics in topic_roles.items():
        if len(topics) > 1:
            raise ValueError(f'several {role} topics ({", ".join(sorted(topics))}); choose one '
                             f'with --topic')
    metadata: dict[str, dict[str, str]] = {}
    for scanner in scanners:
        for name, records in scanner.metadata.items():
            for record in records:
                metadata.setdefault(name, {}).update(record)
    return PumpRecording(
        files=files,
        pressure=builders['pressure'].build() if 'pressure' in builders else None,
        volume=builders['volume'].build() if 'volume' in builders else None,
        scalars={role: Series(topic, np.asarray(times, dtype=np.int64),
                              np.asarray(values, dtype=np.float64))
                 for role, (topic, times, values) in scalars.items()},
        metadata=metadata, topic_counts=topic_counts, lost_messages=lost, problems=problems)


def teeth_pinion_of(recording: PumpRecording, override: int | None = None,
                    default: int = 13) -> int:
    """``override`` if given, else the pump's stored ``teeth_pinion``, else ``default``."""
    if override is not None:
        return override
    stored = recording.parameter('teeth_pinion')
    if stored is not None:
        try:
            value = float(stored)
            if math.isfinite(value) and value == int(value) and value >= 1:
                return int(value)
        except ValueError:
            pass
    return default
