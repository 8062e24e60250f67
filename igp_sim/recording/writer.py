"""A chunked, indexed MCAP file writer that stays readable if the process dies.

Layout: magic, Header, then Schema/Channel/Metadata records and compressed Chunks (each followed
by its Message Index records) in the data section, then DataEnd, the summary (schemas, channels,
Statistics, chunk and metadata indexes, summary offsets), Footer and magic, as the MCAP
specification describes and the C++ writer that rosbag2 uses lays it out.

Durability: Schema and Channel records are written to the file before any chunk that uses them,
chunks are written whole, and ``flush()`` closes the open chunk and ``fdatasync``s; so after a
crash the file holds a valid prefix of records up to the last flush (``recover.py`` completes
it). A failed write (disk full, file size limit) truncates the file back to the end of the
last complete record and raises ``McapWriteError``; ``close()`` afterwards still tries to write
the summary over the chunks already on disk, and if that fails too, leaves the valid prefix.
"""

from __future__ import annotations

import os
import struct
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


class McapWriter:
    """Write one MCAP file. Not thread-safe: call from one thread.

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
        self._pos = 0  # bytes written and known good
        self.finished = False  # summary and footer written
        self._broken: McapWriteError | None = None
        self._closed = False
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._channel_counts: dict[int, int] = {}
        self.message_count = 0
        self.message_start_time = 0
        self.message_end_time = 0
        self.metadata_count = 0
        self._new_chunk()
        self._emit([MAGIC, _record(Header(profile=profile, library=library))])
        self.sync()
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
        self._channel_counts[channel.id] = 0
        return channel.id

    def add_message(self, channel_id: int, log_time: int, publish_time: int, data: bytes,
                    sequence: int = 0) -> None:
        """Add one message (times in ns) to the open chunk; close the chunk when it is full."""
        if self._broken is not None:
            raise self._broken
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
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))
        self.metadata_count += 1

    # -- durability ---------------------------------------------------------------------------

    @property
    def size(self) -> int:
        """Bytes in the file so far (not counting the open chunk)."""
        return self._pos

    @property
    def pending_bytes(self) -> int:
        """Uncompressed bytes in the open chunk."""
        return self._chunk_len

    @property
    def channel_message_counts(self) -> dict[int, int]:
        """Messages per channel id, including the open chunk."""
        return dict(self._channel_counts_with_open())

    def flush(self) -> None:
        """Close the open chunk and write it; then ``fdatasync`` the file."""
        self._write_chunk()
        self.sync()

    def sync(self) -> None:
        """``fdatasync`` what has been written."""
        if self._broken is not None or self._closed:
            return
        try:
            os.fdatasync(self._fd)
        except OSError as exc:
            self._fail(exc)

    def close(self) -> None:
        """Finish the file: last chunk, DataEnd, summary, Footer, magic; then close it.

        If the file is already broken (or breaks now), keeps the valid prefix, closes the file
        and re-raises the error.
        """
        if self._closed:
            return
        try:
            if self._broken is None:
                try:
                    self._write_chunk()
                except McapWriteError:
                    pass
            self._finish_summary()
        finally:
            self._closed = True
            os.close(self._fd)
        if self._broken is not None:
            raise self._broken

    def _finish_summary(self) -> None:
        """Write the summary over what is on disk; after a failure, try once, quietly."""
        broken, self._broken = self._broken, None
        try:
            self._emit(self._summary())
            os.fdatasync(self._fd)
            self.finished = True
        except OSError as exc:
            try:
                os.ftruncate(self._fd, self._pos)
            except OSError:
                pass
            if broken is None:
                broken = exc if isinstance(exc, McapWriteError) else McapWriteError(
                    exc.errno, f'finishing {self.path} failed: {exc.strerror or exc}')
        self._broken = broken

    def abort(self) -> None:
        """Close without writing the summary (the file stays a valid, unfinished prefix)."""
        if not self._closed:
            self._closed = True
            os.close(self._fd)

    @property
    def closed(self) -> bool:
        """True once ``close()`` or ``abort()`` ran."""
        return self._closed

    # -- internals ----------------------------------------------------------------------------

    def _channel_counts_with_open(self) -> dict[int, int]:
        counts = dict(self._channel_counts)
        for channel_id, index in self._chunk_index.items():
            counts[channel_id] += len(index) // 2
        return counts

    def _new_chunk(self) -> None:
        self._chunk_parts: list[bytes] = []
        self._chunk_len = 0
        self._chunk_index: dict[int, list[int]] = {}
        self._chunk_start: int | None = None
        self._chunk_end = 0

    def _write_chunk(self) -> None:
        if self._broken is not None:
            raise self._broken
        if not self._chunk_parts:
            return
        records = b''.join(self._chunk_parts)
        compressed = self._compress(records) if self._compress is not None else records
        crc = zlib.crc32(records) if self._chunk_crc else 0
        name = self._compression.encode()
        body_len = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed)
        chunk_start = self._pos
        parts = [_CHUNK_HEADER.pack(0x06, body_len, self._chunk_start or 0, self._chunk_end,
                                    len(records), crc),
                 _U32.pack(len(name)), name, _U64.pack(len(compressed)), compressed]
        chunk_length = 9 + body_len
        offsets: dict[int, int] = {}
        index_pos = chunk_start + chunk_length
        index_start = index_pos
        count = 0
        for channel_id in sorted(self._chunk_index):
            entries = self._chunk_index[channel_id]
            n = len(entries) // 2
            count += n
            offsets[channel_id] = index_pos
            parts.append(_MESSAGE_INDEX_HEADER.pack(0x07, 6 + 16 * n, channel_id, 16 * n))
            parts.append(struct.pack(f'<{2 * n}Q', *entries))
            index_pos += 9 + 6 + 16 * n
        self._emit(parts)
        for channel_id, entries in self._chunk_index.items():
            self._channel_counts[channel_id] += len(entries) // 2
        if self.message_count == 0 or (self._chunk_start or 0) < self.message_start_time:
            self.message_start_time = self._chunk_start or 0
        self.message_end_time = max(self.message_end_time, self._chunk_end)
        self.message_count += count
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start or 0, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_start, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=index_pos - index_start,
            compression=self._compression, compressed_size=len(compressed),
            uncompressed_size=len(records)))
        self._new_chunk()

    def _summary(self) -> list[bytes]:
        """DataEnd, summary section, Footer and closing magic."""
        data_end = _record(DataEnd(data_section_crc=0))
        summary_start = self._pos + len(data_end)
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

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [Statistics(
            message_count=self.message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=self.metadata_count, chunk_count=len(self._chunk_indexes),
            message_start_time=self.message_start_time, message_end_time=self.message_end_time,
            channel_message_counts=dict(self._channel_counts))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        footer_fields = struct.pack('<BQQQ', Opcode.FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_fields, zlib.crc32(summary))
        footer = _record(Footer(summary_start=summary_start,
                                summary_offset_start=summary_offset_start, summary_crc=crc))
        return [data_end, summary, footer, MAGIC]

    def _emit(self, parts: list[bytes]) -> None:
        """Append ``parts`` to the file; on failure restore the last good end and raise."""
        if self._broken is not None:
            raise self._broken
        total = sum(len(p) for p in parts)
        try:
            written = os.writev(self._fd, parts)
            if written < total:
                rest = memoryview(b''.join(parts))[written:]
                while rest:
                    n = os.write(self._fd, rest)
                    rest = rest[n:]
        except OSError as exc:
            self._fail(exc)
        self._pos += total

    def _fail(self, exc: OSError) -> None:
        try:
            os.ftruncate(self._fd, self._pos)
            os.lseek(self._fd, self._pos, os.SEEK_SET)
        except OSError:
            pass
        self._broken = McapWriteError(
            exc.errno, f'writing {self.path} failed: {exc.strerror or exc}; the file keeps the '
                       f'{self._pos} bytes written before (readable; finish it with '
                       f'`igp-sim recover {self.path}`)')
        raise self._broken from exc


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
