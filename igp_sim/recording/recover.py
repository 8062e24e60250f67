"""Turn an unfinished or damaged MCAP file into a complete, indexed one.

After SIGKILL or a power loss a recording ends after its last flushed chunk, without summary
or footer; after a disk error it may end in a partial record. ``recover`` reads every record up
to the first broken one (``reader.McapScanner``) and rewrites them with ``McapWriter``: same
profile, schemas, channels, messages (times, sequence numbers, bytes) and metadata, plus a
fresh Statistics record, indexes and, for ``ros2`` files, a ``rosbag2`` record whose counts
match. The new file replaces the old one atomically unless ``output`` is given.

Only regular files are read or replaced: an existing ``output`` is refused unless ``force``,
and a symlink, FIFO, device or folder is refused even then (``RecoverError`` says why).
A file that ends in a Footer is called complete only if the footer is sound (its summary
offsets point inside the file and its CRC matches); else it is rewritten like a cut file.
"""

from __future__ import annotations

import dataclasses
import os
import stat
from pathlib import Path

from igp_sim.recording.metadata import BagMetadata, FileInformation, TopicInformation, TopicMetadata
from igp_sim.recording.paths import kind
from igp_sim.recording.qos import from_yaml
from igp_sim.recording.reader import McapFormatError, McapScanner
from igp_sim.recording.writer import MAGIC, McapWriter

__all__ = ['RecoveryReport', 'RecoverError', 'recover']


class RecoverError(ValueError):
    """``recover`` refuses its input or output; the message names the path and why."""


def _check_paths(source: Path, target: Path, in_place: bool, force: bool) -> None:
    """Refuse anything but a regular input, and any output that is not safe to replace."""
    try:
        mode = os.lstat(source).st_mode
    except FileNotFoundError:
        raise RecoverError(f'{source}: no such file') from None
    if not stat.S_ISREG(mode):
        if in_place or not stat.S_ISLNK(mode) or not source.is_file():
            raise RecoverError(f'{source} is {kind(mode)}; only a regular .mcap file can be '
                               'recovered' + (' in place (give its target, or -o OUT)'
                                              if stat.S_ISLNK(mode) else ''))
    if in_place:
        return
    try:
        out_mode = os.lstat(target).st_mode
    except FileNotFoundError:
        return
    if not stat.S_ISREG(out_mode):
        raise RecoverError(f'output {target} is {kind(out_mode)}; refusing to replace it even '
                           'with --force (only a regular file is ever replaced)')
    if os.path.samefile(source, target):
        return
    if not force:
        raise RecoverError(f'output {target} exists; refusing to overwrite it (give --force to '
                           'replace it, or another -o)')


@dataclasses.dataclass(frozen=True)
class RecoveryReport:
    """What ``recover`` did: messages kept, where the input broke (if it did), the output."""

    source: Path
    output: Path
    message_count: int
    was_complete: bool
    problem: str | None

    def __str__(self) -> str:
        state = 'was complete' if self.was_complete else f'broke: {self.problem}'
        return f'{self.source}: {state}; wrote {self.message_count} messages to {self.output}'


def recover(path: str | Path, output: str | Path | None = None, *,
            compression: str = 'zstd', force: bool = False) -> RecoveryReport:
    """Rewrite ``path`` as a complete MCAP file (in place, or to ``output``).

    A file that is already complete is left alone (``was_complete``) unless ``force`` or an
    ``output`` is given. An existing ``output`` is replaced only with ``force`` and only if it
    is a regular file (``RecoverError`` otherwise). Raises ``McapFormatError`` if not even the
    MCAP header is readable.
    """
    source = Path(path)
    target = Path(output) if output is not None else source
    _check_paths(source, target, output is None, force)
    if output is None and not force and _has_footer(source):
        check = McapScanner(source)
        try:
            for _ in check.messages():
                pass
        except McapFormatError:
            pass
        if check.complete:
            return RecoveryReport(source, source, check.message_count, True, None)
    scanner = McapScanner(source)
    tmp = target.with_name(f'.{target.name}.recover-{os.getpid()}.tmp')
    writer: McapWriter | None = None
    problem: str | None = None
    channel_map: dict[int, int] = {}
    schema_map: dict[int, int] = {}
    counts: dict[int, int] = {}
    first = last = 0
    count = 0
    try:
        messages = scanner.messages()
        try:
            for message in messages:
                if writer is None:
                    writer = _open(tmp, scanner, compression)
                old = message.channel.id
                if old not in channel_map:
                    channel_map[old] = _add_channel(writer, scanner, old, schema_map)
                writer.add_message(channel_map[old], message.log_time, message.publish_time,
                                   message.data, message.sequence)
                counts[old] = counts.get(old, 0) + 1
                first = message.log_time if count == 0 else min(first, message.log_time)
                last = max(last, message.log_time)
                count += 1
        except McapFormatError as exc:
            if exc.offset <= 8 and scanner.header is None:
                raise
            if not scanner.complete:
                problem = f'{exc.reason} at byte {exc.offset}'
        if writer is None:
            writer = _open(tmp, scanner, compression)
        for old in scanner.channels:
            if old not in channel_map:
                channel_map[old] = _add_channel(writer, scanner, old, schema_map)
        for name, records in scanner.metadata.items():
            if name == 'rosbag2':
                continue
            for record in records:
                writer.add_metadata(name, record)
        if scanner.header is not None and scanner.header.profile == 'ros2':
            writer.add_metadata('rosbag2', _rosbag2_metadata(
                scanner, counts, first, last, count, target.name).mcap_record())
        writer.close()
        os.replace(tmp, target)
    except BaseException:
        if writer is not None and not writer.closed:
            writer.abort()
        tmp.unlink(missing_ok=True)
        raise
    return RecoveryReport(source, target, count, scanner.complete and problem is None, problem)


def _has_footer(path: Path) -> bool:
    """Whether ``path`` ends like a finished MCAP file (Footer record, then magic)."""
    try:
        with open(path, 'rb') as f:
            f.seek(0, os.SEEK_END)
            if f.tell() < 8 + 9 + 20 + 8:
                return False
            f.seek(-(9 + 20 + 8), os.SEEK_END)
            tail = f.read()
    except OSError:
        return False
    return tail[:9] == bytes([0x02]) + (20).to_bytes(8, 'little') and tail[-8:] == MAGIC


def _open(tmp: Path, scanner: McapScanner, compression: str) -> McapWriter:
    tmp.unlink(missing_ok=True)
    header = scanner.header
    return McapWriter(tmp, profile=header.profile if header else 'ros2',
                      library=header.library if header else 'igp_sim recover',
                      compression=compression)


def _add_channel(writer: McapWriter, scanner: McapScanner, old: int,
                 schema_map: dict[int, int]) -> int:
    channel = scanner.channels[old]
    schema_id = 0
    if channel.schema_id:
        if channel.schema_id not in schema_map:
            schema = scanner.schemas.get(channel.schema_id)
            schema_map[channel.schema_id] = (
                writer.add_schema(schema.name, schema.encoding, schema.data) if schema else 0)
        schema_id = schema_map[channel.schema_id]
    return writer.add_channel(channel.topic, channel.message_encoding, schema_id,
                              channel.metadata)


def _rosbag2_metadata(scanner: McapScanner, counts: dict[int, int], first: int, last: int,
                      count: int, name: str) -> BagMetadata:
    topics = []
    for channel_id, channel in scanner.channels.items():
        schema = scanner.schemas.get(channel.schema_id)
        try:
            qos = tuple(from_yaml(channel.metadata.get('offered_qos_profiles', '')))
        except ValueError:
            qos = ()
        topics.append(TopicInformation(TopicMetadata(
            name=channel.topic, type=schema.name if schema else '',
            serialization_format=channel.message_encoding, offered_qos_profiles=qos,
            type_description_hash=channel.metadata.get('topic_type_hash', '')),
            counts.get(channel_id, 0)))
    duration = max(0, last - first) if count else 0
    return BagMetadata(starting_time=first if count else 0, duration=duration,
                       message_count=count, topics_with_message_count=topics,
                       relative_file_paths=[name],
                       files=[FileInformation(name, first if count else 0, duration, count)])
