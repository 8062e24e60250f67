"""rosbag2-style recording on top of ``McapWriter``: topics, the ``rosbag2`` record, splits.

A file written here is what rosbag2's MCAP storage writes: profile ``ros2``, one ``ros2msg``
Schema per type (``schemas.message_definition``), one ``cdr`` Channel per topic with metadata
``offered_qos_profiles`` and ``topic_type_hash``, a ``rosbag2`` Metadata record (written when
the file is opened and again, complete, when it is closed), a Statistics record and indexes.

Output layout (``OutputLayout.resolve``):

* ``''``: ``./igp_<YYYY_MM_DD-HH_MM_SS>.mcap``;
* ``NAME.mcap``: that file; with splitting on, ``NAME_0.mcap``, ``NAME_1.mcap``, ...;
* anything else: a rosbag2 bag folder ``NAME/`` with ``NAME_0.mcap``, ``NAME_1.mcap``, ... and
  ``metadata.yaml`` (rewritten after every file, so ``ros2 bag play NAME`` works).

A split happens between two messages, so every message goes to exactly one file; every file
gets all channels known at the time.
"""

from __future__ import annotations

import dataclasses
import datetime
from collections.abc import Mapping, Sequence
from pathlib import Path

from igp_sim.recording import schemas
from igp_sim.recording.metadata import (
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    write_metadata_yaml,
)
from igp_sim.recording.qos import to_yaml
from igp_sim.recording.writer import COMPRESSIONS, DEFAULT_CHUNK_SIZE, McapWriteError, McapWriter

__all__ = ['OutputLayout', 'BagWriter', 'MIN_SPLIT_SIZE']

#: Smallest ``split_size`` accepted (rosbag2's MCAP storage minimum), bytes.
MIN_SPLIT_SIZE = 1024


@dataclasses.dataclass(frozen=True)
class OutputLayout:
    """Where the files of one recording go."""

    directory: Path
    stem: str
    folder_mode: bool

    @classmethod
    def resolve(cls, output: str, now: datetime.datetime | None = None,
                cwd: Path | None = None) -> OutputLayout:
        """Interpret the ``output`` parameter (see the module docstring)."""
        base = cwd or Path.cwd()
        if not output.strip():
            stamp = (now or datetime.datetime.now()).strftime('%Y_%m_%d-%H_%M_%S')
            return cls(base, f'igp_{stamp}', folder_mode=False)
        path = Path(output).expanduser()
        if not path.is_absolute():
            path = base / path
        if path.suffix == '.mcap':
            return cls(path.parent, path.stem, folder_mode=False)
        return cls(path, path.name, folder_mode=True)

    def file_path(self, index: int, split: bool) -> Path:
        """Path of file ``index`` (0-based) of the recording."""
        if self.folder_mode or split:
            return self.directory / f'{self.stem}_{index}.mcap'
        return self.directory / f'{self.stem}.mcap'

    def prepare(self, split: bool) -> None:
        """Create the directory; refuse to overwrite an existing recording."""
        try:
            self._prepare(split)
        except (FileExistsError, McapWriteError):
            raise
        except OSError as exc:
            raise OSError(exc.errno, f'output {self.file_path(0, split)}: cannot create '
                                     f'{exc.filename or self.directory}: {exc.strerror}'
                          ) from None

    def _prepare(self, split: bool) -> None:
        if self.folder_mode:
            if self.directory.exists() and not self.directory.is_dir():
                raise FileExistsError(f'output {self.directory} exists and is not a folder')
            self.directory.mkdir(parents=True, exist_ok=True)
            taken = [p.name for p in self.directory.iterdir()
                     if p.name == 'metadata.yaml' or p.suffix in ('.mcap', '.db3')]
            if taken:
                raise FileExistsError(f'output folder {self.directory} already holds a '
                                      f'recording ({", ".join(sorted(taken)[:3])}); choose '
                                      'another output')
        else:
            self.directory.mkdir(parents=True, exist_ok=True)
            first = self.file_path(0, split)
            if first.exists():
                raise FileExistsError(f'output file {first} exists; choose another output')


@dataclasses.dataclass
class _Topic:
    metadata: TopicMetadata
    message_count: int = 0


class BagWriter:
    """Record topics into one or more rosbag2-compatible MCAP files.

    ``compression`` is ``zstd``, ``lz4`` or ``none``; ``split_size`` (bytes) and
    ``split_duration`` (ns of log time) start a new file when reached; 0 means never.
    """

    def __init__(self, layout: OutputLayout, *, compression: str = 'zstd',
                 chunk_size: int = DEFAULT_CHUNK_SIZE, split_size: int = 0,
                 split_duration: int = 0, custom_data: Mapping[str, str] | None = None) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression {compression!r} not supported; use one of '
                             f'{", ".join(COMPRESSIONS)}')
        if split_size and split_size < MIN_SPLIT_SIZE:
            raise ValueError(f'split_size {split_size} B is below the minimum {MIN_SPLIT_SIZE} B '
                             '(0 = no size split)')
        if split_size < 0 or split_duration < 0:
            raise ValueError('split_size and split_duration must be >= 0 (0 = off)')
        self.layout = layout
        self._split = bool(split_size or split_duration)
        self._mcap_compression = COMPRESSIONS[compression]
        self._chunk_size = chunk_size
        self._split_size = split_size
        self._split_duration = split_duration
        self.custom_data = dict(custom_data or {})
        self._extra_metadata: dict[str, dict[str, str]] = {}
        self._topics: list[_Topic] = []
        self._files: list[FileInformation] = []
        self._written_closed = 0
        self._unfinished: list[Path] = []
        self.paths: list[Path] = []
        layout.prepare(self._split)
        self._writer: McapWriter | None = None
        self._channel_ids: list[int] = []
        self._schema_ids: dict[str, int] = {}
        self._file_counts: list[int] = []
        self._file_first: int | None = None
        self._file_last = 0
        self._open_file()

    # -- public -------------------------------------------------------------------------------

    @property
    def path(self) -> Path:
        """The file being written (the last one, once closed)."""
        return self.paths[-1]

    @property
    def message_count(self) -> int:
        """Messages accepted so far, all files."""
        return sum(t.message_count for t in self._topics)

    @property
    def messages_written(self) -> int:
        """Messages in chunks on disk, all files (less than accepted after a write error)."""
        current = self._writer.message_count if self._writer is not None else 0
        return self._written_closed + current

    @property
    def size(self) -> int:
        """Bytes of the current file so far, or on their way to it (not counting the open
        chunk): what is on disk once the last ``flush`` is done.
        """
        return self._writer.size if self._writer is not None else 0

    @property
    def chunk_offsets(self) -> list[int]:
        """File offset of each chunk of the current file closed so far, in order."""
        return self._writer.chunk_offsets if self._writer is not None else []

    @property
    def unfinished(self) -> list[Path]:
        """Files that were closed without a summary (``igp-sim recover`` completes them)."""
        return list(self._unfinished)

    def add_topic(self, topic: TopicMetadata) -> int:
        """Register a topic; returns the handle for ``write``."""
        self._topics.append(_Topic(topic))
        self._file_counts.append(0)
        self._channel_ids.append(self._add_channel(topic))
        return len(self._topics) - 1

    def set_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record ``name`` now, and into every later file of a split."""
        self._extra_metadata[name] = {str(k): str(v) for k, v in data.items()}
        assert self._writer is not None
        self._writer.add_metadata(name, self._extra_metadata[name])

    def write(self, handle: int, data: bytes, log_time: int, publish_time: int,
              sequence: int = 0) -> None:
        """Write one serialized message of topic ``handle``; times in ns since the epoch."""
        if self._split and self._file_first is not None and self._should_split(log_time):
            self._next_file()
        assert self._writer is not None
        self._writer.add_message(self._channel_ids[handle], log_time, publish_time, data,
                                 sequence)
        self._topics[handle].message_count += 1
        self._file_counts[handle] += 1
        if self._file_first is None or log_time < self._file_first:
            self._file_first = log_time
        if log_time > self._file_last:
            self._file_last = log_time

    def flush(self, wait: bool = False) -> None:
        """Put everything received so far on disk (close the chunk, fdatasync); ``wait`` for it.

        Without ``wait`` the write and fdatasync happen in the writer's thread, shortly after.
        """
        assert self._writer is not None
        self._writer.flush(wait)

    def close(self) -> list[Path]:
        """Finish the current file (and ``metadata.yaml``); returns all files written."""
        if self._writer is not None:
            self._close_file()
        return list(self.paths)

    def abort(self) -> None:
        """Stop without finishing (used after a write error the file could not survive)."""
        if self._writer is not None:
            self._writer.abort()

    def bag_metadata(self, files: Sequence[FileInformation] | None = None,
                     per_topic: Sequence[int] | None = None) -> BagMetadata:
        """rosbag2 metadata: of the bag (default), or of one file given its topic counts."""
        files = list(self._files if files is None else files)
        counts = [t.message_count for t in self._topics] if per_topic is None else per_topic
        start = min((f.starting_time for f in files if f.message_count), default=0)
        end = max((f.starting_time + f.duration for f in files if f.message_count), default=0)
        return BagMetadata(
            starting_time=start, duration=max(0, end - start), message_count=sum(counts),
            topics_with_message_count=[TopicInformation(t.metadata, n)
                                       for t, n in zip(self._topics, counts)],
            relative_file_paths=[f.path for f in files], files=files,
            custom_data=self.custom_data,
            compression_format='', compression_mode='')

    # -- internals ----------------------------------------------------------------------------

    def _should_split(self, log_time: int) -> bool:
        assert self._writer is not None and self._file_first is not None
        if self._split_duration and log_time - self._file_first >= self._split_duration:
            return True
        return bool(self._split_size) and self._writer.size >= self._split_size

    def _open_file(self) -> None:
        path = self.layout.file_path(len(self.paths), self._split)
        self._writer = McapWriter(path, compression=self._mcap_compression,
                                  chunk_size=self._chunk_size)
        self.paths.append(path)
        self._schema_ids = {}
        self._file_counts = [0] * len(self._topics)
        self._file_first = None
        self._file_last = 0
        info = self._file_info(path)
        self._writer.add_metadata('rosbag2', self.bag_metadata(
            self._files + [info], per_topic=self._file_counts).mcap_record())
        for name, data in self._extra_metadata.items():
            self._writer.add_metadata(name, data)
        self._channel_ids = [self._add_channel(t.metadata) for t in self._topics]

    def _file_info(self, path: Path) -> FileInformation:
        first = self._file_first or 0
        count = sum(self._file_counts)
        duration = max(0, self._file_last - first) if count else 0
        return FileInformation(path.name, first, duration, count)

    def _add_channel(self, topic: TopicMetadata) -> int:
        assert self._writer is not None
        schema_id = self._schema_ids.get(topic.type)
        if schema_id is None:
            definition = schemas.message_definition(topic.type)
            schema_id = self._writer.add_schema(topic.type, definition.encoding,
                                                definition.text.encode())
            self._schema_ids[topic.type] = schema_id
        return self._writer.add_channel(topic.name, topic.serialization_format, schema_id, {
            'offered_qos_profiles': to_yaml(topic.offered_qos_profiles),
            'topic_type_hash': topic.type_description_hash,
        })

    def _close_file(self) -> None:
        assert self._writer is not None
        writer = self._writer
        info = self._file_info(writer.path)
        try:
            writer.add_metadata('rosbag2', self.bag_metadata(
                self._files + [info], per_topic=self._file_counts).mcap_record())
        finally:
            self._files.append(info)
            try:
                writer.close()
            finally:
                self._written_closed += writer.message_count
                self._writer = None
                if not writer.finished:
                    self._unfinished.append(writer.path)
                if self.layout.folder_mode:
                    write_metadata_yaml(self.layout.directory, self.bag_metadata())

    def _next_file(self) -> None:
        self._close_file()
        self._open_file()
