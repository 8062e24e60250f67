"""Compilation of the scalar kernels with numba, cached on disk by content.

``jit`` compiles with ``numba.njit`` when numba is importable and the environment variable
``IGP_SIM_NO_JIT`` is not set to 1; otherwise it returns the plain Python function, which
computes the same numbers (about 250 times slower; ``igp_sim.core.startup`` measures what
speed it still keeps in real time). numba is a declared dependency: the fallback is for a
broken install or for debugging, and the pump node says loudly when it is in use.

The compiled functions never allocate, so numba's reference-counting runtime (NRT) is switched
off for them: with it, every call that passes an array costs two atomic reference-count
updates per array, which made the integrator three times slower. ``@jit(inline=True)`` marks a
small function that numba inlines into its callers (one copy per call site, so only for the
leaves of the call tree: inlining everything would take half a minute to compile).

The cache is keyed by content, not by path. numba's own cache lives in a directory named
after the path of the source file and checks the file's modification time, so the same
source installed elsewhere (a colcon install, ``--symlink-install``, another checkout)
compiled again for about 20 s. Here every compiled function uses ``_ContentLocator``: its
cache is ``CACHE_DIR`` (``$IGP_SIM_CACHE_DIR``, else ``$NUMBA_CACHE_DIR``, else
``~/.cache/igp_sim``, in a directory named after ``SOURCE_DIGEST``) and its freshness stamp
is ``SOURCE_DIGEST`` itself: a SHA-256 of the sources of every module compiled together
(``SOURCES``) and of the numba version. One compilation (``igp-sim precompile``, which
``scripts/bootstrap.sh`` runs) therefore serves every install of the same source, and any
change to any of these files, or to numba, starts a fresh cache (numba's own check looks only
at the file that defines a function, and would reuse a function compiled against an old
version of a function it calls from another file). Parameters are data, never compiled in.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar('F', bound=Callable)

#: Sources of every compiled function (relative to this folder): they key the one cache, so a
#: change to any of them (the design studies' pair life in ``study/life.py``, the transducer's
#: ``instrument/sensor_kernel.py`` and pump_node's publishing loop in
#: ``nodes/publishing_loop.py`` included) compiles afresh.
SOURCES = ('jit.py', 'ccall.py', 'kernel.py', 'stepping.py', 'stream.py', 'hold.py',
           '../study/life.py', '../instrument/sensor_kernel.py', '../nodes/publishing_loop.py')

ENABLED = os.environ.get('IGP_SIM_NO_JIT', '0') != '1'
#: Why the compiled integrator is not in use ('' when it is).
DISABLED_REASON = '' if ENABLED else 'IGP_SIM_NO_JIT=1 is set'
try:
    if ENABLED:
        import numba
        from numba.core import caching as _caching
except ImportError as exc:  # pragma: no cover - numba is a declared dependency
    ENABLED = False
    DISABLED_REASON = f'numba cannot be imported ({exc})'


def _source_digest() -> str:
    """SHA-256 (hex) of the jointly compiled sources and of the numba version."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for name in SOURCES:
        digest.update((here / name).read_bytes())
    digest.update(numba.__version__.encode() if ENABLED else b'')
    return digest.hexdigest()


def _cache_dir(digest: str) -> str:
    base = os.environ.get('IGP_SIM_CACHE_DIR') or os.environ.get('NUMBA_CACHE_DIR') or \
        os.path.join(os.environ.get('XDG_CACHE_HOME') or os.path.expanduser('~/.cache'),
                     'igp_sim')
    return os.path.join(base, f'numba-{digest[:16]}')


SOURCE_DIGEST = _source_digest()
CACHE_DIR = _cache_dir(SOURCE_DIGEST) if ENABLED else ''

if ENABLED:
    class _ContentLocator(_caching._CacheLocator):
        """numba cache locator keyed by content: the directory ``CACHE_DIR`` and the stamp
        ``SOURCE_DIGEST`` do not depend on where the source file is.
        """

        def __init__(self, py_func: Callable, py_file: str) -> None:
            self._lineno = py_func.__code__.co_firstlineno

        def get_cache_path(self) -> str:
            return CACHE_DIR

        def get_source_stamp(self) -> str:
            return SOURCE_DIGEST

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func: Callable, py_file: str) -> _ContentLocator | None:
            locator = cls(py_func, py_file)
            try:
                locator.ensure_cache_path()
            except OSError:  # not writable: numba's own locators are tried next
                return None
            return locator

    class _ContentCacheImpl(_caching.CompileResultCacheImpl):
        _locator_classes = [_ContentLocator, *_caching.CompileResultCacheImpl._locator_classes]

    class _ContentCache(_caching.FunctionCache):
        _impl_class = _ContentCacheImpl


def jit(func: F | None = None, *, inline: bool = False,
        nogil: bool = False) -> F | Callable[[F], F]:
    """Compile ``func`` in nopython mode if enabled, else return it unchanged.

    Use as ``@jit``, ``@jit(inline=True)`` or ``@jit(nogil=True)`` (the call releases the
    GIL: for a loop that runs for a while on a thread of its own).
    """
    if func is None:
        return lambda f: jit(f, inline=inline, nogil=nogil)
    if not ENABLED:
        return func
    dispatcher = numba.njit(cache=False, fastmath=False, nogil=nogil,
                            inline='always' if inline else 'never', _nrt=False)(func)
    try:
        dispatcher._cache = _ContentCache(dispatcher.py_func)
    except RuntimeError:  # no writable cache anywhere: compile in every process
        pass
    return dispatcher


def is_cached(dispatchers: Iterable[Any]) -> bool:
    """Whether every one of the compiled ``dispatchers`` has compiled code for this machine
    in the cache (so calling them loads it instead of compiling); False if not compiling.
    """
    if not ENABLED:
        return False
    try:
        for dispatcher in dispatchers:
            overloads = dispatcher._cache._cache_file._load_index()
            magic = dispatcher.targetctx.codegen().magic_tuple()
            if not any(key[1] == magic for key in overloads):
                return False
    except Exception:  # noqa: BLE001 - a numba internal changed: assume it must compile
        return False
    return True
