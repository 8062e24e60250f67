"""What produced a study file: package version, source digest, model variant, command, dates.

Stored as JSON in the Parquet file's key-value metadata (key ``igp_sim.study``; the units
under ``igp_sim.units``), so that any Parquet reader sees it::

    json.loads(pyarrow.parquet.read_schema(path).metadata[b'igp_sim.study'])

A row's ``point_id`` hashes only its parameters, so rows of two versions of the model would
be indistinguishable: the store refuses to resume a file whose ``source_digest`` (or package
version, or variant) differs from this installation's (``mismatch``).

``source_digest`` is a SHA-256 of the sources that decide a row's numbers: every module of
``igp_sim/core`` (geometry, cells, kernels, integrator), the parameter table and the study's
point, model and metric modules (``RESULT_SOURCES``). Figures, the command line and the
executors are not in it: changing them leaves the rows as they were.
"""

from __future__ import annotations

import datetime
import functools
import hashlib
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import igp_sim

__all__ = ['KEY', 'RESULT_SOURCES', 'source_digest', 'provenance', 'mismatch', 'read',
           'FORMAT']

#: Parquet metadata key of the JSON provenance.
KEY = b'igp_sim.study'
#: Version of the layout of a study file (columns and metadata).
FORMAT = 2
_PACKAGE = Path(igp_sim.__file__).resolve().parent
#: Sources (relative to the package; directories: their .py files) that decide a row.
RESULT_SOURCES = ('core', 'parameters.py', 'study/space.py', 'study/grooves.py',
                  'study/life.py', 'study/metrics.py', 'study/relative.py')
#: The fields two files must share for their rows to be comparable.
_SAME = ('package_version', 'source_digest', 'variant')


@functools.cache
def source_digest() -> str:
    """SHA-256 (hex) of ``RESULT_SOURCES`` (relative paths and contents, in sorted order)."""
    digest = hashlib.sha256()
    files: list[Path] = []
    for name in RESULT_SOURCES:
        path = _PACKAGE / name
        files.extend(sorted(path.rglob('*.py')) if path.is_dir() else
                     [path] if path.exists() else [])
    for path in sorted(files):
        digest.update(path.relative_to(_PACKAGE).as_posix().encode() + b'\0')
        digest.update(path.read_bytes() + b'\0')
    return digest.hexdigest()


def provenance(command: Sequence[str] | None = None, variant: str = 'consistent',
               created: str | None = None) -> dict[str, Any]:
    """The provenance of rows computed now by this installation (``command``: the argument
    vector, default ``sys.argv``; ``created``: when the file was first written, default now).
    """
    now = datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds')
    return {
        'format': FORMAT,
        'package': 'igp_sim',
        'package_version': igp_sim.__version__,
        'source_digest': source_digest(),
        'variant': variant,
        'python': sys.version.split()[0],
        'command': list(sys.argv if command is None else command),
        'created': created or now,
        'written': now,
    }


def read(metadata: Mapping[bytes, bytes] | None) -> dict[str, Any] | None:
    """The provenance in a Parquet schema's metadata (None if absent or not JSON)."""
    raw = (metadata or {}).get(KEY)
    if raw is None:
        return None
    try:
        value = json.loads(raw)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def mismatch(found: Mapping[str, Any] | None, mine: Mapping[str, Any], where: str
             ) -> str | None:
    """Why rows with provenance ``found`` (in ``where``) must not be resumed by ``mine``
    (None if they may).
    """
    if found is None:
        return (f'{where} holds rows without a recorded igp_sim version (written before '
                f'versions were recorded): a resume would mix them with the rows of igp_sim '
                f'{mine["package_version"]} (source {mine["source_digest"][:12]}); give '
                'another --out to start afresh')
    differ = [k for k in _SAME if found.get(k) != mine.get(k)]
    if not differ:
        return None
    theirs = ', '.join(f'{k} {found.get(k)!s:.12}' for k in differ)
    ours = ', '.join(f'{k} {mine.get(k)!s:.12}' for k in differ)
    return (f'{where} holds rows of another version ({theirs}, written '
            f'{found.get("written", "?")} by {" ".join(found.get("command", [])) or "?"}); '
            f'this is {ours}: a resume would mix the results of two versions; give another '
            '--out to start afresh (both files stay readable)')
