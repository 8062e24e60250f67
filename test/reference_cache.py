"""Expensive independent references (Radau solutions) kept on disk between test runs.

A reference is stored under a key made of everything that decides its numbers: the digest of
the source of the module that computes it and of every igp_sim module that module imports
(followed transitively, including imports inside functions), the versions of Python, numpy,
scipy and numba (or the plain-Python kernels), the model's own arrays, and the call's
arguments. A change to any of them is a new key, so the reference is computed again; nothing
is ever read back for a source it was not computed from.

Where: ``$IGP_SIM_TEST_REFS`` if set, else ``~/.cache/igp_sim/test-refs`` (outside the
repository). ``IGP_SIM_TEST_REFS=off`` computes every reference afresh and stores nothing.
Each entry is one ``.npz`` file written atomically; an unreadable one is computed again.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import os
import platform
import sys
import tempfile
import zipfile
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import scipy

REPO = Path(__file__).resolve().parent.parent
TEST = Path(__file__).resolve().parent
#: The environment variable naming the cache directory (``off``: no cache).
VARIABLE = 'IGP_SIM_TEST_REFS'


def cache_directory() -> Path | None:
    """Where references are kept, or None when caching is off."""
    value = os.environ.get(VARIABLE, '')
    if value.lower() in ('off', '0', 'none'):
        return None
    return Path(value) if value else Path.home() / '.cache' / 'igp_sim' / 'test-refs'


def _module_file(name: str) -> Path | None:
    """The source file of module ``name`` if it is igp_sim's or a test helper's."""
    parts = name.split('.')
    roots = [REPO] if parts[0] == 'igp_sim' else [TEST]
    for root in roots:
        base = root.joinpath(*parts)
        for candidate in (base.with_suffix('.py'), base / '__init__.py'):
            if candidate.is_file():
                return candidate
    return None


def _imports(path: Path) -> Iterable[str]:
    """The module names ``path`` imports anywhere (and their parent packages)."""
    package = '.'.join(path.relative_to(REPO).with_suffix('').parts[:-1]) \
        if path.is_relative_to(REPO / 'igp_sim') else ''
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ''
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                module = '.'.join([*base, module] if module else base)
            # ``from package import module`` imports the submodule too
            names = [module, *(f'{module}.{alias.name}' for alias in node.names)]
        for name in names:
            parts = name.split('.')
            yield from ('.'.join(parts[:i]) for i in range(1, len(parts) + 1))


def source_files(*modules: str) -> list[Path]:
    """The source files of ``modules`` and of the igp_sim and test modules they import,
    transitively (imports inside functions too: they decide the numbers as well), sorted."""
    seen: dict[Path, None] = {}
    todo = [path for path in map(_module_file, modules) if path is not None]
    if len(todo) != len(modules):
        raise ValueError(f'not all of {modules} are igp_sim or test modules')
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen[path] = None
        todo.extend(p for p in map(_module_file, _imports(path)) if p is not None)
    return sorted(seen)


@functools.cache
def source_digest(*modules: str) -> str:
    """sha256 of ``source_files(*modules)``: their paths and contents."""
    digest = hashlib.sha256()
    for path in source_files(*modules):
        digest.update(str(path.relative_to(REPO)).encode() + b'\0' + path.read_bytes() + b'\0')
    return digest.hexdigest()


def model_key(model: object) -> tuple:
    """What a pressure reference reads from a ``PressureModel``: its parameters, variant, the
    constants and tables, the lives and span, the mesh period (the arrays by digest)."""
    arrays = hashlib.sha256()
    for array in (model.constants, *model.tables):
        arrays.update(np.ascontiguousarray(array).tobytes())
    return (repr(model.params), model.variant, arrays.hexdigest(), model.life1, model.life2,
            model.span, model.geometry.mesh_period)


def _compiler() -> str:
    """What runs igp_sim's kernels here: numba and its version, or their plain-Python twins."""
    if os.environ.get('IGP_SIM_NO_JIT', '0') == '1':
        return 'python'
    try:
        import numba
    except ImportError:
        return 'python'
    return f'numba {numba.__version__}'


def cached(module: str, name: str, arguments: tuple,
           compute: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The arrays ``compute()`` returns, read from the cache when this source, these versions
    and ``arguments`` produced them before; computed (and stored) otherwise. ``module`` is the
    module whose source (with its imports) computes them, ``name`` the kind of reference."""
    key = hashlib.sha256(repr((
        source_digest(module), name, arguments, platform.python_version(), np.__version__,
        scipy.__version__, _compiler(), sys.byteorder)).encode()).hexdigest()
    directory = cache_directory()
    path = None if directory is None else directory / f'{name}-{key[:32]}.npz'
    if path is not None and path.is_file():
        try:
            with np.load(path) as stored:
                return {k: stored[k] for k in stored.files}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
            pass  # torn or foreign: computed again below
    result = compute()
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix='.npz', delete=False) as tmp:
            np.savez(tmp, **result)
        os.replace(tmp.name, path)
    return result
