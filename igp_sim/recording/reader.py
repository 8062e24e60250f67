"""Read MCAP files record by record, in file order, and say exactly where a broken file breaks.

``McapScanner`` walks the data section of one file (ours, rosbag2's or any chunked or
unchunked MCAP), yields its messages, and collects schemas, channels and metadata. It needs no
summary, so it reads files whose writer was killed. A damaged record in the middle (a chunk
whose CRC or compression fails, a record whose length is garbage) is skipped: the scanner goes
on at the next intact record -- the record after it when its frame is sound, else the next
chunk the summary's chunk index lists, else the next place that holds a whole, sound chunk --
so the intact data after the damage is read too. At the end ``McapFormatError`` names the file,
the byte offset and what is wrong with the first damage (``problems`` lists all of them); a
file cut short is read up to the cut. ``recording_files`` expands a recording
given as files, split files or a rosbag2 bag folder into its ``.mcap`` files, in order.
"""

from __future__ import annotations

import dataclasses
import io
import os
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, ChunkIndex, Header, Metadata, MetadataIndex, Schema

from igp_sim.recording.writer import MAGIC

__all__ = ['McapFormatError', 'RawMessage', 'McapScanner', 'recording_files', 'iter_messages',
           'ScanProblem', 'continues']

_RECORD_HEADER = struct.Struct('<BQ')
_MESSAGE = struct.Struct('<HIQQ')
_CHUNK_FIXED = struct.Struct('<QQQI')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_FOOTER = struct.Struct('<QQI')  # summary_start, summary_offset_start, summary_crc
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_CHUNK_INDEX, _OP_METADATA, _OP_METADATA_INDEX, _OP_DATA_END = 0x08, 0x0C, 0x0D, 0x0F
_MAX_RECORD = 1 << 36  # 64 GiB: anything longer is a corrupt length field
#: Opcodes a record of the data section may have (0x80-0xff: private records, skipped).
_DATA_OPCODES = frozenset(range(0x03, 0x10)) - {0x08, 0x0A, 0x0B, 0x0D, 0x0E}
_COMPRESSIONS = (b'', b'zstd', b'lz4')
_SCAN_BLOCK = 1 << 20  # bytes read at a time when looking for the next sound chunk
#: Where a Chunk record may start: opcode 0x06, a length below 2^40, and (after the start
#: and end times, the uncompressed size and the CRC) a compression name of at most 8 bytes;
#: a lookahead, so that candidates may overlap. Only these are checked further, so a file
#: full of 0x06 bytes is scanned at the speed of the regular expression.
_CHUNK_CANDIDATE = re.compile(rb'\x06(?=.{5}\x00\x00\x00.{28}[\x00-\x08]\x00\x00\x00)',
                              re.DOTALL)


class McapFormatError(ValueError):
    """A file is not MCAP, or is truncated or corrupt at ``offset``; ``effect`` says what the
    reader did about it when it went on (empty: nothing after ``offset`` was read).
    """

    def __init__(self, path: Path, offset: int, reason: str, effect: str = '') -> None:
        super().__init__(f'{path}: {reason} at byte {offset}' + (f'; {effect}' if effect else ''))
        self.path = path
        self.offset = offset
        self.reason = reason
        self.effect = effect


@dataclasses.dataclass(frozen=True)
class ScanProblem:
    """Where a file is damaged (kept by ``iter_messages`` so callers can report all of them);
    ``effect`` says what was skipped when reading went on after it (empty: the file's readable
    part ends there).
    """

    path: Path
    offset: int
    reason: str
    effect: str = ''

    def __str__(self) -> str:
        return f'{self.path}: {self.reason} at byte {self.offset}' + \
            (f'; {self.effect}' if self.effect else '')


@dataclasses.dataclass(frozen=True)
class RawMessage:
    """One message: its channel and schema, times in ns, CDR bytes, and where it was read.

    ``payload`` is a read-only view of the CDR bytes inside the record or chunk that was read
    (no copy: a message of 80 MB is held once); ``data`` is a copy as ``bytes``.
    """

    channel: Channel
    schema: Schema | None
    log_time: int
    publish_time: int
    sequence: int
    payload: memoryview
    path: Path
    #: Byte offset of the record holding the message (its chunk's, in a chunked file).
    offset: int = 0

    @property
    def data(self) -> bytes:
        """The CDR bytes (a copy of ``payload``)."""
        return self.payload.tobytes()

    @property
    def topic(self) -> str:
        """The channel's topic."""
        return self.channel.topic


def _why(exc: BaseException) -> str:
    """An exception in words, never empty (some parsers raise without a message)."""
    text = str(exc).strip()
    name = type(exc).__name__
    if not text:
        return f'its fields do not parse ({name})'
    return text if name in ('ValueError', 'McapError') else f'{text} ({name})'


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(data)
    raise ValueError(f'unsupported chunk compression {compression!r}')


class McapScanner:
    """Scan one MCAP file. Iterate ``messages()``; afterwards ``complete`` tells whether the
    file ended with a Footer and the closing magic; ``schemas``, ``channels``, ``metadata``
    (name -> list of dicts, in file order) and ``header`` describe what was read.
    """

    def __init__(self, path: str | Path, *, check_crc: bool = True,
                 on_metadata: Callable[[str, dict[str, str]], None] | None = None) -> None:
        self.path = Path(path)
        self.check_crc = check_crc
        self.on_metadata = on_metadata  # called with each Metadata record, in file order
        self.header: Header | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: dict[str, list[dict[str, str]]] = {}
        self.complete = False
        self.data_end_offset: int | None = None
        self.good_offset = 0  # end of the last complete data-section record read
        self.message_count = 0
        #: Every damage met, in file order (skipped regions, then a break at the end, if any).
        self.problems: list[ScanProblem] = []
        self._size = 0
        self._summary: _Summary | None = None  # read at the first damage

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Yield messages (only of ``topics`` if given) in file order.

        Damage is skipped (see the module's docstring) and listed in ``problems``; at the end
        ``McapFormatError`` is raised for the first one. A file that simply ends after a
        complete record (no summary: the writer was killed) is reported as "ends without a
        footer".
        """
        wanted = None if topics is None else set(topics)
        try:
            f = open(self.path, 'rb')
        except OSError as exc:
            raise McapFormatError(self.path, 0, f'cannot open: {exc.strerror}') from None
        self.problems = []
        with f:
            self._size = os.fstat(f.fileno()).st_size
            magic = f.read(8)
            if magic != MAGIC:
                raise McapFormatError(self.path, 0, 'not an MCAP file (bad magic)')
            offset = 8
            self.good_offset = 8
            in_summary = False
            summary_start = 0  # where the summary section begins (after DataEnd)
            summary_crc = 0  # running CRC-32 of the summary section
            while True:
                head = f.read(9)
                if not head:
                    break
                if len(head) < 9:
                    self.problems.append(ScanProblem(self.path, offset,
                                                     'truncated record header'))
                    break
                opcode, length = _RECORD_HEADER.unpack(head)
                if not in_summary and not self._plausible(offset, opcode, length):
                    resume = self._resync(f, offset, self._framing_text(offset, opcode, length))
                    if resume is None:
                        break
                    offset = resume
                    f.seek(offset)
                    continue
                if length > _MAX_RECORD:
                    raise McapFormatError(self.path, offset,
                                          f'corrupt record (opcode 0x{opcode:02x}, length '
                                          f'{length})')
                body = f.read(length)
                if len(body) < length:
                    raise McapFormatError(self.path, offset,
                                          f'truncated record (opcode 0x{opcode:02x}: '
                                          f'{len(body)} of {length} bytes)')
                if opcode == _OP_FOOTER:
                    tail = f.read(8)
                    if tail != MAGIC:
                        raise McapFormatError(self.path, offset + 9 + length,
                                              'missing closing magic after the footer')
                    self._check_footer(head + body, offset, summary_start, summary_crc)
                    self.complete = not self.problems
                    break
                if in_summary:
                    summary_crc = zlib.crc32(body, zlib.crc32(head, summary_crc))
                if opcode == _OP_DATA_END:
                    self.data_end_offset = offset
                    summary_start = offset + 9 + length
                    in_summary = True
                elif not in_summary:
                    try:
                        found = self._record(opcode, body, offset, wanted)
                    except McapFormatError as exc:  # its frame is sound: go on after it
                        self._skipped(exc.offset, exc.reason, offset + 9 + length)
                        found = []
                    body = b''  # a chunk's compressed bytes are not needed any more
                    yield from found
                    del found
                offset += 9 + length
                if not in_summary:
                    self.good_offset = offset
            if not head and not self.complete:  # the file ends after a whole record
                self.problems.append(ScanProblem(
                    self.path, offset, 'ends without a footer (the recording was not finished; '
                    '`igp-sim recover` completes it)'))
        if self.problems:
            first = self.problems[0]
            more = f' ({len(self.problems) - 1} more in the file)' if len(self.problems) > 1 \
                else ''
            raise McapFormatError(self.path, first.offset, first.reason,
                                  first.effect + more)

    # -- damage ------------------------------------------------------------------------------

    def _plausible(self, offset: int, opcode: int, length: int) -> bool:
        """Whether a data-section record header at ``offset`` can be believed: a known opcode
        where it may stand, and a record that ends within the file.
        """
        if opcode == _OP_FOOTER:
            ok = length == _FOOTER.size
        else:
            ok = opcode in _DATA_OPCODES or opcode >= 0x80 or (opcode == _OP_HEADER and
                                                               offset == 8)
        return ok and length <= _MAX_RECORD and offset + 9 + length <= self._size

    def _framing_text(self, offset: int, opcode: int, length: int) -> str:
        if length > _MAX_RECORD or (opcode not in _DATA_OPCODES and opcode < 0x80 and
                                    opcode not in (_OP_HEADER, _OP_FOOTER)):
            return f'corrupt record (opcode 0x{opcode:02x}, length {length})'
        if opcode == _OP_HEADER:
            return 'corrupt record (a Header record after the start)'
        if opcode == _OP_FOOTER and length != _FOOTER.size:
            return f'corrupt footer ({length} bytes, expected 20)'
        return (f'truncated record (opcode 0x{opcode:02x}: {self._size - offset - 9} of '
                f'{length} bytes)')

    def _skipped(self, offset: int, reason: str, resume: int) -> None:
        """A damaged record whose frame is sound: reading goes on after it."""
        self._use_summary()
        self.problems.append(ScanProblem(self.path, offset, reason,
                                         f'skipped it, read on from byte {resume}'))

    def _resync(self, f: Any, offset: int, reason: str) -> int | None:
        """Where reading goes on after a record whose frame is lost at ``offset``: the next
        chunk of the summary's chunk index, else the next whole, sound chunk found by scanning
        (or the summary's DataEnd record); None if there is none (the problem is then final).
        """
        summary = self._use_summary()
        resume = None
        if summary is not None:
            later = [start for start in summary.chunk_starts if start > offset]
            resume = min(later) if later else summary.data_end
        if resume is None or resume <= offset:
            resume = self._scan_for_chunk(f, offset + 1)
        if resume is None:
            self.problems.append(ScanProblem(self.path, offset, reason))
            return None
        self.problems.append(ScanProblem(
            self.path, offset, reason,
            f'skipped {resume - offset} bytes to the next intact record at byte {resume}'))
        return resume

    def _use_summary(self) -> _Summary | None:
        """The summary section (read once, at the first damage), its channels and schemas
        added to those known: a damaged chunk may have held the Channel record of messages
        after it.
        """
        if self._summary is None:
            self._summary = _read_summary(self.path, self._size) or _Summary((), None, {}, {})
            for key, schema in self._summary.schemas.items():
                self.schemas.setdefault(key, schema)
            for key, channel in self._summary.channels.items():
                self.channels.setdefault(key, channel)
        return self._summary if self._summary.chunk_starts or self._summary.data_end else None

    def _scan_for_chunk(self, f: Any, start: int) -> int | None:
        """Offset of the first whole chunk at or after ``start`` whose records decompress and
        match their CRC, or None.
        """
        fd = f.fileno()
        pos = start
        while pos < self._size:
            block = os.pread(fd, _SCAN_BLOCK + 64, pos)
            for match in _CHUNK_CANDIDATE.finditer(block, 0, _SCAN_BLOCK + 1):
                if match.start() >= _SCAN_BLOCK:
                    break
                if self._sound_chunk(fd, pos + match.start()):
                    return pos + match.start()
            pos += _SCAN_BLOCK
        return None

    def _sound_chunk(self, fd: int, offset: int) -> bool:
        head = os.pread(fd, 9 + _CHUNK_FIXED.size + 4, offset)
        if len(head) < 9 + _CHUNK_FIXED.size + 4:
            return False
        _, length = _RECORD_HEADER.unpack_from(head)
        start, end, size, _crc = _CHUNK_FIXED.unpack_from(head, 9)
        (name_len,) = _U32.unpack_from(head, 9 + _CHUNK_FIXED.size)
        if (offset + 9 + length > self._size or start > end or size > _MAX_RECORD
                or name_len > 8 or length < _CHUNK_FIXED.size + 12 + name_len):
            return False
        body = os.pread(fd, length, offset + 9)
        name = body[_CHUNK_FIXED.size + 4:_CHUNK_FIXED.size + 4 + name_len]
        if name not in _COMPRESSIONS or _U64.unpack_from(
                body, _CHUNK_FIXED.size + 4 + name_len)[0] != length - _CHUNK_FIXED.size - 12 \
                - name_len:
            return False
        known = dict(self.channels), dict(self.schemas), self.message_count
        try:
            self._chunk(body, offset, None)
        except McapFormatError:
            return False
        finally:
            self.channels, self.schemas, self.message_count = known
        return True

    def _check_footer(self, record: bytes, offset: int, summary_start: int,
                      summary_crc: int) -> None:
        """Raise ``McapFormatError`` unless the Footer at ``offset`` describes the file: its
        summary offsets where the summary is, its CRC that of the summary section read.
        """
        if len(record) != 9 + _FOOTER.size:
            raise McapFormatError(self.path, offset,
                                  f'corrupt footer ({len(record) - 9} bytes, expected 20)')
        start, offsets_start, crc = _FOOTER.unpack_from(record, 9)
        if start:
            if summary_start == 0:
                raise McapFormatError(self.path, offset, 'corrupt footer (it points to a summary '
                                                         'but the file has no DataEnd record)')
            if start != summary_start:
                raise McapFormatError(self.path, offset,
                                      f'corrupt footer (summary starts at byte {summary_start}, '
                                      f'the footer says {start})')
            if offsets_start and not start <= offsets_start <= offset:
                raise McapFormatError(self.path, offset,
                                      f'corrupt footer (summary offsets at byte '
                                      f'{offsets_start}, outside the summary section)')
            if crc and zlib.crc32(record[:9 + 16], summary_crc) != crc:
                raise McapFormatError(self.path, offset, 'corrupt footer (summary CRC mismatch)')
        elif offsets_start:
            raise McapFormatError(self.path, offset, 'corrupt footer (summary offsets without a '
                                                     'summary)')

    # -- records ------------------------------------------------------------------------------

    def _record(self, opcode: int, body: bytes, offset: int,
                wanted: set[str] | None) -> list[RawMessage]:
        """The messages of one data-section record (schemas, channels, metadata noted)."""
        try:
            if opcode == _OP_MESSAGE:
                message = self._message(body, 0, len(body), wanted, offset)
                return [] if message is None else [message]
            if opcode == _OP_CHUNK:
                return self._chunk(body, offset, wanted)
            if opcode == _OP_SCHEMA:
                self._schema(body)
            elif opcode == _OP_CHANNEL:
                self._channel(body)
            elif opcode == _OP_METADATA:
                record = Metadata.read(ReadDataStream(io.BytesIO(body)))
                self.metadata.setdefault(record.name, []).append(dict(record.metadata))
                if self.on_metadata is not None:
                    self.on_metadata(record.name, dict(record.metadata))
            elif opcode == _OP_HEADER:
                self.header = Header.read(ReadDataStream(io.BytesIO(body)))
        except McapFormatError:
            raise
        except Exception as exc:  # a record whose fields do not parse
            raise McapFormatError(self.path, offset,
                                  f'corrupt record (opcode 0x{opcode:02x}): {_why(exc)}') from None
        return []

    def _schema(self, body: bytes) -> None:
        schema = Schema.read(ReadDataStream(io.BytesIO(body)))
        if schema.id:
            self.schemas[schema.id] = schema

    def _channel(self, body: bytes) -> None:
        channel = Channel.read(ReadDataStream(io.BytesIO(body)))
        self.channels[channel.id] = channel

    def _message(self, buf: bytes, start: int, end: int, wanted: set[str] | None,
                 offset: int) -> RawMessage | None:
        channel_id, sequence, log_time, publish_time = _MESSAGE.unpack_from(buf, start)
        channel = self.channels.get(channel_id)
        if channel is None:
            raise ValueError(f'message on channel {channel_id} before its Channel record')
        self.message_count += 1
        if wanted is not None and channel.topic not in wanted:
            return None
        return RawMessage(channel, self.schemas.get(channel.schema_id), log_time, publish_time,
                          sequence, memoryview(buf).toreadonly()[start + 22:end], self.path,
                          offset)

    def _chunk(self, body: bytes, offset: int, wanted: set[str] | None) -> list[RawMessage]:
        _start, _end, size, crc = _CHUNK_FIXED.unpack_from(body, 0)
        pos = _CHUNK_FIXED.size
        (name_len,) = _U32.unpack_from(body, pos)
        compression = body[pos + 4:pos + 4 + name_len].decode()
        pos += 4 + name_len
        (data_len,) = _U64.unpack_from(body, pos)
        pos += 8
        if pos + data_len > len(body):
            raise McapFormatError(self.path, offset, 'corrupt chunk (records past its end)')
        try:
            records = _decompress(compression, body[pos:pos + data_len], size)
        except Exception as exc:
            raise McapFormatError(self.path, offset,
                                  f'corrupt chunk ({compression} data does not decompress: '
                                  f'{_why(exc)})') from None
        if len(records) != size:
            raise McapFormatError(self.path, offset, f'corrupt chunk ({len(records)} bytes '
                                                     f'decompressed, header says {size})')
        if self.check_crc and crc and zlib.crc32(records) != crc:
            raise McapFormatError(self.path, offset, 'corrupt chunk (CRC mismatch)')
        # Parse all records first, so a chunk is used whole or not at all.
        out: list[RawMessage] = []
        pos = 0
        while pos < size:
            if pos + 9 > size:
                raise McapFormatError(self.path, offset, 'corrupt chunk (truncated record)')
            opcode, length = _RECORD_HEADER.unpack_from(records, pos)
            end = pos + 9 + length
            if end > size:
                raise McapFormatError(self.path, offset, 'corrupt chunk (record past its end)')
            try:
                if opcode == _OP_MESSAGE:
                    message = self._message(records, pos + 9, end, wanted, offset)
                    if message is not None:
                        out.append(message)
                elif opcode == _OP_SCHEMA:
                    self._schema(records[pos + 9:end])
                elif opcode == _OP_CHANNEL:
                    self._channel(records[pos + 9:end])
            except Exception as exc:
                raise McapFormatError(self.path, offset,
                                      f'corrupt chunk (record at +{pos}: {_why(exc)})') from None
            pos = end
        return out


class _Summary(NamedTuple):
    """What a damaged file's summary section tells: where its chunks and Metadata records
    start, where its DataEnd record is, its channels and schemas.
    """

    chunk_starts: tuple[int, ...]
    data_end: int | None
    channels: dict[int, Channel]
    schemas: dict[int, Schema]


def _read_summary(path: Path, size: int) -> _Summary | None:
    """The summary section of ``path`` if its Footer and records are sound, else None."""
    tail_size = 9 + _FOOTER.size + 8
    if size < 8 + tail_size:
        return None
    try:
        with open(path, 'rb') as f:
            f.seek(size - tail_size)
            tail = f.read(tail_size)
            opcode, length = _RECORD_HEADER.unpack_from(tail)
            if opcode != _OP_FOOTER or length != _FOOTER.size or tail[-8:] != MAGIC:
                return None
            start = _FOOTER.unpack_from(tail, 9)[0]
            footer = size - tail_size
            if not 8 + 13 <= start <= footer or footer - start > _MAX_RECORD:
                return None
            f.seek(start - 13)
            data_end = start - 13 if f.read(9) == bytes([_OP_DATA_END]) + _U64.pack(4) else None
            f.seek(start)
            section = f.read(footer - start)
    except OSError:
        return None
    starts: list[int] = []
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    pos = 0
    try:
        while pos < len(section):
            opcode, length = _RECORD_HEADER.unpack_from(section, pos)
            body = section[pos + 9:pos + 9 + length]
            if len(body) < length:
                return None
            stream = ReadDataStream(io.BytesIO(body))
            if opcode in (_OP_CHUNK_INDEX, _OP_METADATA_INDEX):
                record = (ChunkIndex.read(stream).chunk_start_offset if opcode == _OP_CHUNK_INDEX
                          else MetadataIndex.read(stream).offset)
                if 8 <= record < start:
                    starts.append(record)
            elif opcode == _OP_CHANNEL:
                channel = Channel.read(stream)
                channels[channel.id] = channel
            elif opcode == _OP_SCHEMA:
                schema = Schema.read(stream)
                if schema.id:
                    schemas[schema.id] = schema
            pos += 9 + length
    except Exception:  # noqa: BLE001 - a summary that does not parse is not used
        return None
    return _Summary(tuple(sorted(starts)), data_end, channels, schemas)


_INDEX_RE = re.compile(r'^(.*?)(\d+)$')


def _natural_key(path: Path) -> tuple:
    match = _INDEX_RE.match(path.stem)
    if match:
        return (str(path.parent), match.group(1), int(match.group(2)), path.name)
    return (str(path.parent), path.stem, -1, path.name)


def _bag_listing(folder: Path) -> list[Path]:
    """The files a bag folder's ``metadata.yaml`` lists; ``ValueError`` names what is wrong
    with it (not YAML, not a rosbag2 mapping, a path that leaves the folder).
    """
    meta = folder / 'metadata.yaml'
    try:
        doc = yaml.safe_load(meta.read_text(encoding='utf-8'))
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        line = f' (line {where.line + 1})' if where is not None else ''
        raise ValueError(f'{meta}: not valid YAML{line}: '
                         f'{getattr(exc, "problem", None) or exc}') from None
    except UnicodeDecodeError:
        raise ValueError(f'{meta}: not UTF-8 text') from None
    if doc is None:
        doc = {}
    info = doc.get('rosbag2_bagfile_information', {}) if isinstance(doc, dict) else doc
    if not isinstance(info, dict):
        raise ValueError(f'{meta}: expected a mapping with rosbag2_bagfile_information '
                         f'(rosbag2 metadata), found a {type(info).__name__}')
    storage = info.get('storage_identifier')
    if storage not in (None, 'mcap'):
        raise ValueError(f'{folder}: storage {storage!r} is not MCAP; record with '
                         '`ros2 bag record -s mcap` or convert with `ros2 bag convert`')
    names = info.get('relative_file_paths', [])
    if names is None:
        names = []
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise ValueError(f'{meta}: relative_file_paths must be a list of file names, found '
                         f'{names!r:.80}')
    root = folder.resolve()
    listed = []
    for name in names:
        candidate = folder / name
        resolved = candidate.resolve()
        if Path(name).is_absolute() or (resolved != root and root not in resolved.parents):
            raise ValueError(f'{meta}: relative_file_paths entry {name!r} points outside the '
                             'bag folder; refused (a bag lists only files inside its folder)')
        listed.append(candidate)
    return listed


def _identity(path: Path) -> tuple:
    """What makes two paths the same file: device and inode (the path if it cannot be read)."""
    try:
        info = path.stat()
    except OSError:
        return ('path', str(path))
    return ('inode', info.st_dev, info.st_ino)


def _fingerprint(path: Path, size: int = 1 << 16) -> tuple:
    """Size and hash of the first and last ``size`` bytes: equal for copies of one file."""
    import hashlib
    try:
        with open(path, 'rb') as f:
            f.seek(0, 2)
            length = f.tell()
            f.seek(0)
            head = f.read(size)
            f.seek(max(0, length - size))
            tail = f.read(size)
    except OSError:
        return ('path', str(path))
    return (length, hashlib.sha256(head + tail).hexdigest())


def recording_files(paths: Sequence[str | Path], notes: list[str] | None = None) -> list[Path]:
    """The ``.mcap`` files of a recording given as files and/or bag folders, in order.

    A folder with ``metadata.yaml`` (a rosbag2 bag) gives its ``relative_file_paths`` (which
    must stay inside the folder); any other folder its ``*.mcap`` files. Split files
    (``NAME_0.mcap``, ``NAME_1.mcap``, ...) are put in index order. A file given twice (by
    another path, or a byte-identical copy) is used once; ``notes`` (if given) says which
    were left out. Only regular files are read. Raises ``FileNotFoundError``/``ValueError``
    naming the bad path.
    """
    files: list[Path] = []
    for item in paths:
        path = Path(item)
        if path.is_dir():
            if (path / 'metadata.yaml').exists():
                listed = _bag_listing(path)
                present = [p for p in listed if p.is_file()]
                extra = sorted((p for p in path.glob('*.mcap') if p not in listed),
                               key=_natural_key)
                files.extend(present + extra)
            else:
                found = sorted(path.glob('*.mcap'), key=_natural_key)
                if not found:
                    raise FileNotFoundError(f'{path}: folder holds no .mcap files')
                files.extend(found)
        elif path.is_file():
            files.append(path)
        elif path.exists():
            raise ValueError(f'{path}: not a regular file (a FIFO, device or socket); give an '
                             '.mcap file or a bag folder')
        else:
            raise FileNotFoundError(f'{path}: no such file or folder')
    if len(files) > 1:
        unique: dict[tuple, Path] = {}
        copies: dict[tuple, Path] = {}
        for path in files:
            first = unique.setdefault(_identity(path), path)
            if first is not path:
                if notes is not None and str(first) != str(path):
                    notes.append(f'{path} is the same file as {first}; read once')
                continue
            key = _fingerprint(path)
            original = copies.setdefault(key, path)
            if original is not path:
                del unique[_identity(path)]
                if notes is not None:
                    notes.append(f'{path} is a copy of {original} (same size and bytes); '
                                 'read once')
        files = sorted(unique.values(), key=_natural_key)
    return files


def continues(previous: Path, path: Path) -> bool:
    """Whether ``path`` is a later part of the split set ``previous`` belongs to
    (``NAME_<i>.mcap``, then ``NAME_<j>.mcap``, j > i, in one folder): only then do sequence
    numbers carry over from one file to the next (a missing part is lost messages; another
    recording is not).
    """
    a, b = _INDEX_RE.match(previous.stem), _INDEX_RE.match(path.stem)
    return (a is not None and b is not None and previous.parent == path.parent
            and a.group(1) == b.group(1) and int(b.group(2)) > int(a.group(2)))


def iter_messages(files: Sequence[Path], topics: Iterable[str] | None = None,
                  problems: list[ScanProblem] | None = None,
                  scanners: list[McapScanner] | None = None,
                  on_metadata: Callable[[str, dict[str, str]], None] | None = None
                  ) -> Iterator[RawMessage]:
    """Messages of ``files`` one file after the other; a broken file is reported in
    ``problems`` (if given, else raised at its end) and reading goes on with the next file.
    ``on_metadata`` is called with every Metadata record where it stands among the messages.
    """
    wanted = None if topics is None else list(topics)
    for path in files:
        scanner = McapScanner(path, on_metadata=on_metadata)
        if scanners is not None:
            scanners.append(scanner)
        try:
            yield from scanner.messages(wanted)
        except McapFormatError as exc:
            if problems is None:
                raise
            found = list(scanner.problems)
            if not any((p.offset, p.reason) == (exc.offset, exc.reason) for p in found):
                found.append(ScanProblem(exc.path, exc.offset, exc.reason, exc.effect))
            problems.extend(found)
