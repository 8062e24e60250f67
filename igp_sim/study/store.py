"""The resumable Parquet store of a study's rows.

Rows are written as they complete: every ``flush_seconds`` seconds (or ``flush_rows`` rows) a
small Parquet part file lands in ``<out>.parts/`` (written to a temporary name, then renamed,
so a part is whole or absent). ``close`` (also on Ctrl-C, from a ``finally``) merges the
existing ``<out>`` and all parts into a new ``<out>`` (temporary file, ``os.replace``) and
removes the parts: the file is always a valid Parquet file with everything finished (a
Ctrl-C during the merge waits for it, then interrupts as usual). After a
hard kill the parts survive; the next run with the same ``--out`` reads them too. A point
whose ``point_id`` is in the file or a part is finished and skipped.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import threading
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from igp_sim.parameters import MODEL_PARAMETERS
from igp_sim.study import provenance as prov
from igp_sim.study.metrics import METRICS, row_columns

__all__ = ['ResultStore', 'read_rows', 'read_provenance', 'write_rows', 'SCHEMA']


@contextlib.contextmanager
def _sigint_deferred():
    """Hold SIGINT (main thread only) for the body; raise KeyboardInterrupt after it if one
    came. Elsewhere (another thread) the body runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []
    try:
        previous = signal.signal(signal.SIGINT, lambda signum, frame: came.append(signum))
    except ValueError:  # not the main interpreter's main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if came:
        raise KeyboardInterrupt


def _schema() -> pa.Schema:
    kinds = {int: pa.int64(), float: pa.float64(), str: pa.string(), bool: pa.bool_()}
    types = {row.name: kinds[row.kind] for row in MODEL_PARAMETERS}
    types.update({name: pa.float64() for name in METRICS})
    fields = [pa.field(name, types.get(name, pa.string())) for name in row_columns()]
    units = {row.name: row.unit for row in MODEL_PARAMETERS} | METRICS
    metadata = {b'igp_sim.units': json.dumps(units).encode()}
    return pa.schema(fields, metadata=metadata)


#: Arrow schema of a study file: point_id, every model parameter, the metrics, status.
SCHEMA = _schema()


def _coerce(row: Mapping[str, Any]) -> dict[str, Any]:
    """A row in the schema's types (an invalid parameter value that does not fit its column's
    type, e.g. 13.5 teeth, is stored as null: the reason is in ``status``).
    """
    out: dict[str, Any] = {}
    for field in SCHEMA:
        value = row.get(field.name)
        if value is None:
            out[field.name] = None
            continue
        try:
            if pa.types.is_integer(field.type):
                number = float(value)
                value = int(number) if number == int(number) else None
            elif pa.types.is_floating(field.type):
                value = float(value)
                if math.isnan(value):
                    value = None  # missing, as SQL aggregates expect (max ignores null)
            elif pa.types.is_string(field.type):
                value = str(value)
        except (TypeError, ValueError, OverflowError):
            value = None
        out[field.name] = value
    return out


def _table(rows: Iterable[Mapping[str, Any]], provenance: Mapping[str, Any]) -> pa.Table:
    schema = SCHEMA.with_metadata({**SCHEMA.metadata,
                                   prov.KEY: json.dumps(provenance).encode()})
    return pa.Table.from_pylist([_coerce(r) for r in rows], schema=schema)


def _read(path: Path) -> pa.Table | None:
    """The study rows of ``path``, or None if it is not a study's Parquet file."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid):
        return None  # a part cut short by a hard kill before its rename never exists; ignore
    if not set(SCHEMA.names) <= set(table.schema.names):
        return None
    try:
        return table.select(SCHEMA.names).cast(SCHEMA)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        return None


def _check_target(path: Path) -> None:
    """Refuse an ``--out`` that cannot be a study file (a directory, a file that is not a
    study's Parquet file, a place that cannot be written) before anything is evaluated.
    """
    if path.is_dir():
        raise ValueError(f'--out {path}: is a directory; give a file name such as '
                         f'{path / "study.parquet"}')
    if path.exists():
        if not path.is_file():
            raise ValueError(f'--out {path}: is not a regular file')
        if _read(path) is None:
            raise ValueError(f'--out {path}: exists but is not the Parquet file of a study '
                             f'(it needs the columns {", ".join(SCHEMA.names[:3])}, ... '
                             f'status); choose another --out')
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise ValueError(f'--out {path}: {parent} is not a directory')


def _write(table: pa.Table, path: Path, final: Path) -> None:
    """Write ``table`` to ``path`` (a temporary name) and rename it to ``final``; an OSError
    (disk full, no permission) names the file and leaves no temporary file behind.
    """
    try:
        pq.write_table(table, path)
        os.replace(path, final)
    except OSError as exc:
        with contextlib.suppress(OSError):
            path.unlink()
        raise OSError(exc.errno, f'cannot write {final} ({exc.strerror or exc}); the rows '
                                 'written before are kept') from None


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """All rows of a study file (and of any parts a killed run left), whatever version wrote
    them; missing metrics (null in the file) as NaN.
    """
    return ResultStore(path, resume=False).finished_rows()


def write_rows(path: str | Path, rows: Iterable[Mapping[str, Any]]) -> int:
    """Write ``rows`` as a whole study file at ``path`` (replacing a study file there,
    refusing anything else, as ``--out``), with this installation's provenance; returns the
    number of rows.
    """
    path = Path(path)
    _check_target(path)
    table = _table(list(rows), prov.provenance())
    path.parent.mkdir(parents=True, exist_ok=True)
    _write(table, path.with_name(path.name + '.tmp'), path)
    return table.num_rows


def read_provenance(path: str | Path) -> dict[str, Any] | None:
    """The provenance (``provenance.provenance``) stored in a study file, None if it has none."""
    try:
        return prov.read(pq.read_schema(path).metadata)
    except (OSError, pa.ArrowInvalid):
        return None


class ResultStore:
    """Appends rows to ``path`` (a ``.parquet`` file) as they complete; see the module doc.

    ``command``: the argument vector recorded in the file's provenance (default
    ``sys.argv``). ``resume`` (default): refuse, with ``ValueError``, a file or part written
    by another version (``provenance.mismatch``); ``resume=False`` only reads.
    """

    def __init__(self, path: str | Path, flush_rows: int = 4096, flush_seconds: float = 2.0,
                 command: list[str] | None = None, resume: bool = True) -> None:
        self.path = Path(path)
        self.parts = self.path.with_name(self.path.name + '.parts')
        self.flush_rows = flush_rows
        self.flush_seconds = flush_seconds
        self._pending: list[dict[str, Any]] = []
        self._last_flush = time.monotonic()
        self._part_count = 0
        _check_target(self.path)
        found = read_provenance(self.path) if self.path.exists() else None
        self.provenance = prov.provenance(command, created=(found or {}).get('created'))
        if resume:
            self._check_versions()

    def _check_versions(self) -> None:
        """Refuse rows of another version in the file or its parts (see the class doc)."""
        files = [self.path] if self.path.exists() else []
        if self.parts.is_dir():
            files += sorted(self.parts.glob('*.parquet'))
        for path in files:
            if _read(path) is None:
                continue  # a part cut short: ignored when reading as well
            why = prov.mismatch(read_provenance(path), self.provenance, str(path))
            if why:
                raise ValueError(why)

    # --- reading -----------------------------------------------------------------------------
    def _tables(self) -> list[pa.Table]:
        tables = []
        if self.path.exists():
            table = _read(self.path)
            if table is not None:
                tables.append(table)
        if self.parts.is_dir():
            for part in sorted(self.parts.glob('*.parquet')):
                table = _read(part)
                if table is not None:
                    tables.append(table)
        return tables

    def finished_table(self) -> pa.Table:
        """Rows already stored (file and parts), plus pending, as one Arrow table: the first
        row of a repeated id, in the order written.
        """
        tables = self._tables()
        if self._pending:
            tables.append(_table(self._pending, self.provenance))
        if not tables:
            return _table([], self.provenance)
        table = pa.concat_tables([t.cast(SCHEMA) for t in tables])
        ids = table.column('point_id').to_numpy(zero_copy_only=False)
        _, first = np.unique(ids, return_index=True)
        if len(first) < len(ids):
            table = table.take(pa.array(np.sort(first)))
        return table

    def finished_rows(self) -> list[dict[str, Any]]:
        """``finished_table`` as row mappings, missing metrics (null in the file) as NaN."""
        rows = self.finished_table().to_pylist()
        for row in rows:
            for name in METRICS:
                if row[name] is None:
                    row[name] = math.nan
        return rows

    def finished_ids(self) -> set[str]:
        """Ids of the points already stored."""
        return set(self.finished_table().column('point_id').to_pylist())

    # --- writing -----------------------------------------------------------------------------
    def add(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Queue finished rows; a part file is written when enough are queued or time passed."""
        self._pending.extend(dict(r) for r in rows)
        if len(self._pending) >= self.flush_rows or \
                time.monotonic() - self._last_flush >= self.flush_seconds:
            self.flush()

    def flush(self) -> None:
        """Write the queued rows as one part file (atomically)."""
        self._last_flush = time.monotonic()
        if not self._pending:
            return
        self.parts.mkdir(parents=True, exist_ok=True)
        self._part_count += 1
        name = f'{time.time_ns():020d}-{os.getpid()}-{self._part_count:06d}.parquet'
        _write(_table(self._pending, self.provenance), self.parts / (name + '.tmp'),
               self.parts / name)
        self._pending = []

    def close(self) -> int:
        """Merge file and parts into ``path`` (atomically) and remove the parts; returns the
        number of rows in the file. A SIGINT during it (Ctrl-C, e.g. just as a short sweep
        ends) is held until the file is whole, then raised as KeyboardInterrupt.
        """
        with _sigint_deferred():
            return self._merge()

    def _merge(self) -> int:
        self.flush()
        table = self.finished_table().replace_schema_metadata(_table([], self.provenance)
                                                              .schema.metadata)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        _write(table, self.path.with_name(self.path.name + '.tmp'), self.path)
        if self.parts.is_dir():
            for part in self.parts.iterdir():
                part.unlink()
            self.parts.rmdir()
        return table.num_rows
