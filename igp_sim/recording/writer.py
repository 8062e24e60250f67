"""A chunked, indexed MCAP file writer that stays readable if the process dies.

Layout: magic, Header, then Schema/Channel/Metadata records and compressed Chunks (each followed
by its Message Index records) in the data section, then DataEnd, the summary (schemas, channels,
Statistics, chunk and metadata indexes, summary offsets), Footer and magic, as the MCAP
specification describes and the C++ writer that rosbag2 uses lays it out.

Durability: Schema and Channel records are written to the file before any chunk that uses them,
chunks are written whole, and ``flush()`` closes the open chunk and ``fdatasync``s; so after a
crash the file holds a valid prefix of records up to the last flush (``recover.py`` completes
it). The writes and ``fdatasync`` run in a thread of their own, so a slow disk does not stall
the caller (up to 128 queued blocks). A failed write (disk full, file size limit) truncates
the file back to the end of the last complete record and raises ``McapWriteError`` from the
next call; ``close()`` then still writes the summary over the chunks already in the file if it
fits, and otherwise leaves the valid prefix.
"""

from __future__ import annotations

import array
import bisect
import os
import queue
import struct
import threading
import zlib
from collections.abc import Mapping
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

__all__ = ['McapWriter', 'McapWriteError', 'MAGIC', 'COMPRESSIONS', 'DEFAULT_CHUNK_SIZE']

MAGIC = b'\x89MCAP0\r\n'
#: Chunk compressions: parameter value -> the MCAP ``compression`` string.
COMPRESSIONS = {'zstd': 'zstd', 'lz4': 'lz4', 'none': ''}
#: The C++ MCAP writer's default chunk size (what rosbag2 uses), bytes.
DEFAULT_CHUNK_SIZE = 768 * 1024

_MESSAGE_HEADER = struct.Struct('<BQHIQQ')  # opcode, length, channel, sequence, log, publish
_CHUNK_HEADER = struct.Struct('<BQQQQI')  # opcode, length, start, end, uncompressed size, crc
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_MESSAGE_INDEX_HEADER = struct.Struct('<BQHI')  # opcode, length, channel id, array bytes
_COUNT = struct.Struct('<HI')  # channel id, message count (per chunk)


class McapWriteError(OSError):
    """Writing an MCAP file failed (disk full, size limit, I/O error); names the file."""


def _compressor(compression: str, level: int | None):
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdCompressor(level=1 if level is None else level).compress
    if compression == 'lz4':
        import lz4.frame
        return lambda data: lz4.frame.compress(data, compression_level=level or 0)
    if compression == '':
        return None
    raise ValueError(f'compression {compression!r} not supported; use one of '
                     f'{", ".join(COMPRESSIONS)}')


def _record(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


class _Sink(threading.Thread):
    """Writes byte blocks to the file, in order, and ``fdatasync``s on request.

    Runs beside the thread that builds records, so neither the disk nor ``fdatasync`` stalls
    it. After an error it truncates the file to the end of the last complete block (always a
    record boundary) and ignores the rest.
    """

    def __init__(self, fd: int, start: int) -> None:
        super().__init__(name='mcap-writer', daemon=True)
        self.fd = fd
        self.good = start  # end of the last block written completely
        self.error: OSError | None = None
        self.jobs: queue.Queue = queue.Queue(maxsize=_QUEUE_BLOCKS)

    def run(self) -> None:
        while True:
            job = self.jobs.get()
            try:
                if job is _STOP:
                    return
                if self.error is not None:
                    continue
                if job is _SYNC:
                    os.fdatasync(self.fd)
                else:
                    _write_all(self.fd, job)
                    self.good += sum(len(p) for p in job)
            except OSError as exc:
                self.error = exc
                try:
                    os.ftruncate(self.fd, self.good)
                    os.lseek(self.fd, self.good, os.SEEK_SET)
                except OSError:
                    pass
            finally:
                self.jobs.task_done()


_SYNC = object()
_STOP = object()
#: Blocks (chunks or small records) queued for the disk before ``add_message`` waits.
_QUEUE_BLOCKS = 128


def _write_all(fd: int, parts: list[bytes]) -> None:
    total = sum(len(p) for p in parts)
    written = os.writev(fd, parts) if len(parts) < 1000 else 0
    if written < total:
        rest = memoryview(b''.join(parts))[written:]
        while rest:
            rest = rest[os.write(fd, rest):]


class _ChunkTable:
    """What the summary needs of every chunk written, packed into a few flat buffers.

    A long recording writes several chunks a second (each flush closes one), and the summary
    at the end lists them all, so this table is the one part of the writer that grows with
    the recording: about 110 + 16 x channels bytes per chunk (~3 MB per hour at 4 chunks/s),
    where an object per chunk (ChunkIndex, dicts) cost about 1 KB.
    """

    def __init__(self) -> None:
        self.records = bytearray()  # serialized ChunkIndex records, in file order
        self.record_ends = array.array('Q')  # end of chunk i's record in ``records``
        self.ends = array.array('Q')  # file offset after chunk i and its message indexes
        self.starts_at = array.array('Q')  # file offset of chunk i
        self.first_times = array.array('Q')  # earliest log time in chunk i, ns
        self.last_times = array.array('Q')  # latest log time in chunk i, ns
        self.counts = bytearray()  # (channel id u16, message count u32) pairs
        self.count_ends = array.array('Q')  # end of chunk i's pairs in ``counts``

    def __len__(self) -> int:
        return len(self.ends)

    def append(self, index: ChunkIndex, counts: Mapping[int, int], end: int) -> None:
        self.records += _record(index)
        self.record_ends.append(len(self.records))
        self.ends.append(end)
        self.starts_at.append(index.chunk_start_offset)
        self.first_times.append(index.message_start_time)
        self.last_times.append(index.message_end_time)
        for channel_id, n in counts.items():
            self.counts += _COUNT.pack(channel_id, n)
        self.count_ends.append(len(self.counts))

    def within(self, offset: int) -> int:
        """How many chunks (from the first) end at or before file ``offset``."""
        return bisect.bisect_right(self.ends, offset)

    def truncate(self, n: int) -> None:
        """Keep the first ``n`` chunks only."""
        for column in (self.record_ends, self.ends, self.starts_at, self.first_times,
                       self.last_times, self.count_ends):
            del column[n:]
        del self.records[self.record_ends[-1] if n else 0:]
        del self.counts[self.count_ends[-1] if n else 0:]

    def channel_counts(self, n: int | None = None) -> dict[int, int]:
        """Messages per channel id in the first ``n`` chunks (default: all)."""
        n = len(self) if n is None else n
        totals: dict[int, int] = {}
        end = self.count_ends[n - 1] if n else 0
        for channel_id, count in _COUNT.iter_unpack(memoryview(self.counts)[:end]):
            totals[channel_id] = totals.get(channel_id, 0) + count
        return totals


class McapWriter:
    """Write one MCAP file. Call it from one thread; the disk writes happen in another.

    ``compression`` is an MCAP compression string (``'zstd'``, ``'lz4'`` or ``''``);
    ``chunk_size`` the uncompressed size at which a chunk is closed, bytes.
    """

    def __init__(self, path: str | Path, *, profile: str = 'ros2', library: str = 'igp_sim',
                 compression: str = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression_level: int | None = None, chunk_crc: bool = True) -> None:
        if chunk_size < 1:
            raise ValueError(f'chunk_size must be >= 1 byte, got {chunk_size}')
        self.path = Path(path)
        self._compress = _compressor(compression, compression_level)
        self._compression = compression
        self._chunk_size = int(chunk_size)
        self._chunk_crc = chunk_crc
        try:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except OSError as exc:
            raise McapWriteError(exc.errno, f'cannot create {self.path}: {exc.strerror}') from exc
        self._pos = 0  # bytes handed to the sink
        self.finished = False  # summary and footer written
        self._broken: McapWriteError | None = None
        self._closed = False
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunks = _ChunkTable()
        self._metadata: list[tuple[MetadataIndex, int]] = []
        self._sink = _Sink(self._fd, 0)
        self._sink.start()
        self._new_chunk()
        self._emit([MAGIC, _record(Header(profile=profile, library=library))])
        self.sync(wait=True)
        _sync_directory(self.path.parent)

    # -- data ---------------------------------------------------------------------------------

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Write a Schema record; return its id (ids start at 1)."""
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._emit([_record(schema)])
        self._schemas[schema.id] = schema
        return schema.id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: Mapping[str, str] | None = None) -> int:
        """Write a Channel record; return its id (ids start at 1)."""
        if schema_id and schema_id not in self._schemas:
            raise ValueError(f'channel {topic!r}: unknown schema id {schema_id}')
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=dict(metadata or {}))
        self._emit([_record(channel)])
        self._channels[channel.id] = channel
        return channel.id

    def add_message(self, channel_id: int, log_time: int, publish_time: int, data: bytes,
                    sequence: int = 0) -> None:
        """Add one message (times in ns) to the open chunk; close the chunk when it is full."""
        if self._broken is not None or self._sink.error is not None:
            self._raise()
        offset = self._chunk_len
        self._chunk_parts.append(_MESSAGE_HEADER.pack(
            0x05, 22 + len(data), channel_id, sequence & 0xFFFFFFFF, log_time, publish_time))
        self._chunk_parts.append(data)
        self._chunk_len = offset + 31 + len(data)
        index = self._chunk_index.get(channel_id)
        if index is None:
            if channel_id not in self._channels:
                raise ValueError(f'unknown channel id {channel_id}')
            index = self._chunk_index[channel_id] = []
        index.append(log_time)
        index.append(offset)
        if self._chunk_start is None or log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        if self._chunk_len >= self._chunk_size:
            self._write_chunk()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record (after closing the open chunk, so file order = call order)."""
        self._write_chunk()
        offset = self._pos
        record = _record(Metadata(name=name, metadata=dict(data)))
        self._emit([record])
        self._metadata.append((MetadataIndex(offset=offset, length=len(record), name=name),
                               offset + len(record)))

    # -- durability ---------------------------------------------------------------------------

    @property
    def size(self) -> int:
        """Bytes in the file so far, or on their way to it (not counting the open chunk)."""
        return self._pos

    @property
    def chunk_offsets(self) -> list[int]:
        """File offset of each chunk closed so far, in order."""
        return list(self._chunks.starts_at)

    @property
    def message_count(self) -> int:
        """Messages in closed chunks (after a write error: in chunks that reached the file)."""
        end = self._pos if self._sink.error is None else self._sink.good
        return sum(self._chunks.channel_counts(self._chunks.within(end)).values())

    def flush(self, wait: bool = False) -> None:
        """Close the open chunk, write it and ``fdatasync``; ``wait`` until that is done."""
        self._write_chunk()
        self.sync(wait)

    def sync(self, wait: bool = False) -> None:
        """``fdatasync`` what has been written (``wait`` for it; errors raise either way)."""
        if self._closed:
            return
        if self._broken is not None or self._sink.error is not None:
            self._raise()
        self._sink.jobs.put(_SYNC)
        if wait:
            self._sink.jobs.join()
            if self._sink.error is not None:
                self._raise()

    def close(self) -> None:
        """Finish the file: last chunk, DataEnd, summary, Footer, magic; then close it.

        After a write error, writes the summary over the chunks that reached the file if it
        fits (else leaves the valid prefix), closes the file and raises the error.
        """
        if self._closed:
            return
        try:
            if self._broken is None and self._sink.error is None:
                try:
                    self._write_chunk()
                    self._emit(self._summary(self._pos, self._metadata))
                    self._sink.jobs.put(_SYNC)
                except McapWriteError:
                    pass
            self._sink.jobs.join()
            if self._sink.error is None:
                self.finished = True
            else:
                self._finish_after_error()
        finally:
            self._stop()
        if self._broken is not None:
            raise self._broken

    def abort(self) -> None:
        """Close without writing the summary (the file stays a valid, unfinished prefix)."""
        if not self._closed:
            self._stop()

    @property
    def closed(self) -> bool:
        """True once ``close()`` or ``abort()`` ran."""
        return self._closed

    # -- internals ----------------------------------------------------------------------------

    def _stop(self) -> None:
        self._closed = True
        self._sink.jobs.put(_STOP)
        self._sink.join()
        os.close(self._fd)

    def _raise(self) -> None:
        if self._broken is None:
            exc = self._sink.error
            assert exc is not None
            self._broken = McapWriteError(
                exc.errno, f'writing {self.path} failed: {exc.strerror or exc}; the file keeps '
                           f'the {self._sink.good} bytes written before (readable; finish it '
                           f'with `igp-sim recover {self.path}`)')
        raise self._broken

    def _finish_after_error(self) -> None:
        """Summary over what reached the file, written directly; on failure the prefix stays."""
        try:
            self._raise()
        except McapWriteError:
            pass
        good = self._sink.good
        self._chunks.truncate(self._chunks.within(good))
        metadata = [m for m in self._metadata if m[1] <= good]
        try:
            os.lseek(self._fd, good, os.SEEK_SET)
            _write_all(self._fd, self._summary(good, metadata))
            os.fdatasync(self._fd)
            self.finished = True
        except OSError:
            try:
                os.ftruncate(self._fd, good)
            except OSError:
                pass

    def _new_chunk(self) -> None:
        self._chunk_parts: list[bytes] = []
        self._chunk_len = 0
        self._chunk_index: dict[int, list[int]] = {}
        self._chunk_start: int | None = None
        self._chunk_end = 0

    def _write_chunk(self) -> None:
        if self._broken is not None or self._sink.error is not None:
            self._raise()
        if not self._chunk_parts:
            return
        records = b''.join(self._chunk_parts)
        compressed = self._compress(records) if self._compress is not None else records
        crc = zlib.crc32(records) if self._chunk_crc else 0
        name = self._compression.encode()
        body_len = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed)
        chunk_start = self._pos
        start = self._chunk_start or 0
        parts = [_CHUNK_HEADER.pack(0x06, body_len, start, self._chunk_end, len(records), crc),
                 _U32.pack(len(name)), name, _U64.pack(len(compressed)), compressed]
        chunk_length = 9 + body_len
        offsets: dict[int, int] = {}
        counts: dict[int, int] = {}
        index_pos = index_start = chunk_start + chunk_length
        for channel_id in sorted(self._chunk_index):
            entries = self._chunk_index[channel_id]
            n = len(entries) // 2
            counts[channel_id] = n
            offsets[channel_id] = index_pos
            parts.append(_MESSAGE_INDEX_HEADER.pack(0x07, 6 + 16 * n, channel_id, 16 * n))
            parts.append(struct.pack(f'<{2 * n}Q', *entries))
            index_pos += 9 + 6 + 16 * n
        self._emit(parts)
        self._chunks.append(ChunkIndex(
            message_start_time=start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_start, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=index_pos - index_start,
            compression=self._compression, compressed_size=len(compressed),
            uncompressed_size=len(records)), counts, index_pos)
        self._new_chunk()

    def _summary(self, data_end: int, metadata: list[tuple[MetadataIndex, int]]) -> list[bytes]:
        """DataEnd, summary section, Footer and closing magic, starting at ``data_end``."""
        end_record = _record(DataEnd(data_section_crc=0))
        summary_start = data_end + len(end_record)
        pieces: list[bytes] = []
        offsets: list[SummaryOffset] = []
        position = summary_start

        def group(opcode: Opcode, data: bytes) -> None:
            nonlocal position
            if not data:
                return
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=position,
                                         group_length=len(data)))
            pieces.append(data)
            position += len(data)

        chunks = self._chunks
        counts = dict.fromkeys(self._channels, 0)
        counts.update(chunks.channel_counts())
        group(Opcode.SCHEMA, b''.join(_record(r) for r in self._schemas.values()))
        group(Opcode.CHANNEL, b''.join(_record(r) for r in self._channels.values()))
        group(Opcode.STATISTICS, _record(Statistics(
            message_count=sum(counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(metadata), chunk_count=len(chunks),
            message_start_time=min(chunks.first_times, default=0),
            message_end_time=max(chunks.last_times, default=0),
            channel_message_counts=counts)))
        group(Opcode.CHUNK_INDEX, bytes(chunks.records))
        group(Opcode.METADATA_INDEX, b''.join(_record(m) for m, _ in metadata))
        summary_offset_start = position
        pieces.extend(_record(offset) for offset in offsets)
        summary = b''.join(pieces)
        footer_fields = struct.pack('<BQQQ', Opcode.FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_fields, zlib.crc32(summary))
        footer = _record(Footer(summary_start=summary_start,
                                summary_offset_start=summary_offset_start, summary_crc=crc))
        return [end_record, summary, footer, MAGIC]

    def _emit(self, parts: list[bytes]) -> None:
        """Queue ``parts`` (whole records) for the file."""
        if self._broken is not None or self._sink.error is not None:
            self._raise()
        self._sink.jobs.put(parts)
        self._pos += sum(len(p) for p in parts)


def _sync_directory(path: Path) -> None:
    """``fsync`` a directory so a new file's entry survives a power loss (best effort)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
