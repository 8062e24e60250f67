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
compiled again (about a minute of CPU). Here every compiled function uses ``_ContentLocator``: its
cache is a directory of ``CACHE_DIR`` (``$IGP_SIM_CACHE_DIR``, else ``$NUMBA_CACHE_DIR``,
else ``~/.cache/igp_sim``) named after its module's digest (``digest``), which is also its
freshness stamp: a SHA-256 of the module's source, of the digests of the compiled modules it
imports, of this file and of the numba version. One compilation (``igp-sim precompile``,
which ``scripts/bootstrap.sh`` and ``colcon build`` run) therefore serves every install of the
same source, and
any change to a module, to one it calls into (directly or not), or to numba, starts a fresh
cache for it (numba's own check looks only at the file that defines a function, and would
reuse a function compiled against an old version of a function it calls from another file).
Parameters are data, never compiled in.

A module with compiled functions calls ``register(__name__)`` after its imports and before
its first ``@jit``: that computes its digest from the modules it imported (any of its
globals that is a registered module, or a function or class defined in one), so no module
here names the files of the layers above it, and ``@jit`` refuses a function whose module did
not register. A module whose compiled code reads only constants of another compiled module
imports that module (``from igp_sim.core import stepping as S``), not the constants alone.
"""

from __future__ import annotations

import hashlib
import os
import sys
import types
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar('F', bound=Callable)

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


def _cache_base() -> str:
    return os.environ.get('IGP_SIM_CACHE_DIR') or os.environ.get('NUMBA_CACHE_DIR') or \
        os.path.join(os.environ.get('XDG_CACHE_HOME') or os.path.expanduser('~/.cache'),
                     'igp_sim')


#: The directory of the compiled code ('' without numba): one directory in it per digest.
CACHE_DIR = _cache_base() if ENABLED else ''

#: Every function given to ``jit``, in the order of definition (the plain Python functions).
COMPILED: list[Callable] = []
#: Digest of each registered module, by module name (``register``).
_DIGESTS: dict[str, str] = {}
#: What every digest starts from: this file and the numba version.
_BASE = hashlib.sha256(Path(__file__).read_bytes() +
                       (numba.__version__.encode() if ENABLED else b''))


def _defined_in(value: object) -> str | None:
    """The module that ``value`` (a module, function, class or dispatcher) comes from."""
    if isinstance(value, types.ModuleType):
        return value.__name__
    module = getattr(value, '__module__', None)
    return module if isinstance(module, str) else None


def register(name: str) -> str:
    """Register module ``name`` (its ``__name__``) as a source of compiled code: its digest,
    which keys the cache of its compiled functions, from its source and the digests of the
    registered modules among its globals (call it after the imports). Returns the digest.
    """
    module = sys.modules[name]
    uses = sorted({m for m in map(_defined_in, vars(module).values())
                   if m is not None and m != name and m in _DIGESTS})
    digest = _BASE.copy()
    digest.update(Path(module.__file__).read_bytes())
    for used in uses:
        digest.update(f'{used}={_DIGESTS[used]}'.encode())
    _DIGESTS[name] = digest.hexdigest()
    return _DIGESTS[name]


def digest(name: str) -> str:
    """The digest of registered module ``name`` (``register``)."""
    return _DIGESTS[name]


def cache_dir(name: str) -> str:
    """Where the compiled code of registered module ``name`` is cached ('' without numba)."""
    return os.path.join(CACHE_DIR, f'numba-{_DIGESTS[name][:16]}') if ENABLED else ''


if ENABLED:
    class _ContentLocator(_caching._CacheLocator):
        """numba cache locator keyed by content: the directory (``cache_dir``) and the stamp
        (``digest``) of the function's module do not depend on where its source file is.
        """

        def __init__(self, py_func: Callable, py_file: str) -> None:
            self._lineno = py_func.__code__.co_firstlineno
            self._module = py_func.__module__

        def get_cache_path(self) -> str:
            return cache_dir(self._module)

        def get_source_stamp(self) -> str:
            return digest(self._module)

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
    if func.__module__ not in _DIGESTS:
        raise RuntimeError(f'{func.__module__} compiles {func.__qualname__} but did not call '
                           'igp_sim.core.jit.register(__name__) after its imports')
    COMPILED.append(func)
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


def specialise(dispatcher: Any, *args: Any) -> Callable:
    """The compiled code of ``dispatcher`` for the types of ``args`` (compiled now, or loaded
    from the cache), to be called with arguments of exactly those types: it skips numba's
    type dispatch, which costs microseconds per call for a NamedTuple argument (typed in
    Python, field by field). The plain function when not compiling.
    """
    if not ENABLED:
        return dispatcher
    from numba.core.typing.typeof import Purpose
    return dispatcher.compile(tuple(numba.typeof(a, Purpose.argument) for a in args))
