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

import dataclasses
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


@dataclasses.dataclass
class _ChunkInfo:
    index: ChunkIndex
    counts: dict[int, int]
    end: int  # file offset after the chunk and its message indexes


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
        self._chunks: list[_ChunkInfo] = []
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
    def message_count(self) -> int:
        """Messages in closed chunks (after a write error: in chunks that reached the file)."""
        end = self._pos if self._sink.error is None else self._sink.good
        return sum(sum(c.counts.values()) for c in self._chunks if c.end <= end)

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
                    self._emit(self._summary(self._pos, self._chunks, self._metadata))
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
        chunks = [c for c in self._chunks if c.end <= good]
        metadata = [m for m in self._metadata if m[1] <= good]
        self._chunks = chunks
        try:
            os.lseek(self._fd, good, os.SEEK_SET)
            _write_all(self._fd, self._summary(good, chunks, metadata))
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
        self._chunks.append(_ChunkInfo(ChunkIndex(
            message_start_time=start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_start, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=index_pos - index_start,
            compression=self._compression, compressed_size=len(compressed),
            uncompressed_size=len(records)), counts, index_pos))
        self._new_chunk()

    def _summary(self, data_end: int, chunks: list[_ChunkInfo],
                 metadata: list[tuple[MetadataIndex, int]]) -> list[bytes]:
        """DataEnd, summary section, Footer and closing magic, starting at ``data_end``."""
        end_record = _record(DataEnd(data_section_crc=0))
        summary_start = data_end + len(end_record)
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list) -> None:
            if not records:
                return
            start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=builder.count - start))

        counts = dict.fromkeys(self._channels, 0)
        for chunk in chunks:
            for channel_id, n in chunk.counts.items():
                counts[channel_id] += n
        total = sum(counts.values())
        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [Statistics(
            message_count=total, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(metadata), chunk_count=len(chunks),
            message_start_time=min((c.index.message_start_time for c in chunks), default=0),
            message_end_time=max((c.index.message_end_time for c in chunks), default=0),
            channel_message_counts=counts)])
        group(Opcode.CHUNK_INDEX, [c.index for c in chunks])
        group(Opcode.METADATA_INDEX, [m for m, _ in metadata])
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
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
