"""The on-disk cache of the tests' Radau references: keyed by the source that computes them
(and what it imports), the versions and the arguments; recomputed when any of them changes, when
the stored file is unreadable, and always when the cache is off."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import reference_cache


def counted(calls: list[int]):
    def compute() -> dict[str, np.ndarray]:
        calls.append(1)
        return {'x': np.arange(3.0) * len(calls)}
    return compute


@pytest.fixture
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(reference_cache.VARIABLE, str(tmp_path / 'refs'))
    return tmp_path / 'refs'


def test_a_reference_is_computed_once_and_read_back(cache_dir: Path) -> None:
    calls: list[int] = []
    first = reference_cache.cached('radau_reference', 'probe', (1, 2.5), counted(calls))
    again = reference_cache.cached('radau_reference', 'probe', (1, 2.5), counted(calls))
    assert len(calls) == 1
    np.testing.assert_array_equal(first['x'], again['x'])
    assert len(list(cache_dir.glob('probe-*.npz'))) == 1
    reference_cache.cached('radau_reference', 'probe', (1, 2.6), counted(calls))
    assert len(calls) == 2  # other arguments: another reference


def test_a_changed_source_or_a_torn_file_is_computed_again(
        cache_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    reference_cache.cached('radau_reference', 'probe', (), counted(calls))
    (stored,) = cache_dir.glob('probe-*.npz')
    stored.write_bytes(stored.read_bytes()[:20])
    reference_cache.cached('radau_reference', 'probe', (), counted(calls))
    assert len(calls) == 2
    monkeypatch.setattr(reference_cache, 'source_digest', lambda *modules: 'edited')
    out = reference_cache.cached('radau_reference', 'probe', (), counted(calls))
    assert len(calls) == 3 and out['x'][1] == 3.0


def test_off_computes_every_time(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(reference_cache.VARIABLE, 'off')
    calls: list[int] = []
    for _ in range(2):
        reference_cache.cached('radau_reference', 'probe', (), counted(calls))
    assert len(calls) == 2 and reference_cache.cache_directory() is None


def test_the_source_digest_follows_imports_to_what_computes_the_numbers(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The reference's digest covers the equations it integrates (kernel, cycle, pressure, the
    parameters) and not the stream it checks; a changed file anywhere in it changes it."""
    files = {p.relative_to(reference_cache.REPO).as_posix()
             for p in reference_cache.source_files('radau_reference')}
    assert {'test/radau_reference.py', 'test/reference_cache.py', 'igp_sim/core/kernel.py',
            'igp_sim/core/cycle.py', 'igp_sim/core/pressure.py',
            'igp_sim/parameters.py', 'igp_sim/__init__.py'} <= files
    assert 'igp_sim/core/stream.py' not in files
    before = reference_cache.source_digest('radau_reference')
    kernel = reference_cache.REPO / 'igp_sim' / 'core' / 'kernel.py'
    real_read = Path.read_bytes
    monkeypatch.setattr(Path, 'read_bytes', lambda self: real_read(self) + (
        b'\n# edited\n' if self == kernel else b''))
    reference_cache.source_digest.cache_clear()
    try:
        assert reference_cache.source_digest('radau_reference') != before
    finally:
        monkeypatch.undo()
        reference_cache.source_digest.cache_clear()
    assert reference_cache.source_digest('radau_reference') == before
