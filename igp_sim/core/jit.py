"""Optional compilation of the scalar kernels with numba.

``jit`` compiles with ``numba.njit(cache=True)`` when numba is importable and the environment
variable ``IGP_SIM_NO_JIT`` is not set to 1; otherwise it returns the plain Python function,
which computes the same numbers (slower).

The compiled functions never allocate, so numba's reference-counting runtime (NRT) is switched
off for them: with it, every call that passes an array costs two atomic reference-count
updates per array, which made the integrator three times slower. ``@jit(inline=True)`` marks a
small function that numba inlines into its callers (one copy per call site, so only for the
leaves of the call tree: inlining everything would take half a minute to compile).

Compiled code is cached on disk in ``CACHE_DIR`` (``$IGP_SIM_CACHE_DIR``, else
``$NUMBA_CACHE_DIR``, else ``~/.cache/igp_sim``), in a directory named after a hash of the
sources of every module that is compiled together (``SOURCES``) and of the numba version.
numba's own check looks only at the file that defines a function, so a function cached with
an old version of a function it calls from another file would be reused; the hash makes any
change to any of these files, or to numba, start a fresh cache. Parameters are data, never
compiled in, so they need no invalidation.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

F = TypeVar('F', bound=Callable)

#: Modules whose functions are compiled into each other (their sources key the cache).
SOURCES = ('jit.py', 'kernel.py', 'stepping.py', 'stream.py')

ENABLED = os.environ.get('IGP_SIM_NO_JIT', '0') != '1'
try:
    if ENABLED:
        import numba
        import numba.core.config
except ImportError:  # pragma: no cover - numba is an optional accelerator
    ENABLED = False


def _cache_dir() -> str:
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for name in SOURCES:
        digest.update((here / name).read_bytes())
    digest.update(numba.__version__.encode() if ENABLED else b'')
    base = os.environ.get('IGP_SIM_CACHE_DIR') or os.environ.get('NUMBA_CACHE_DIR') or \
        os.path.join(os.environ.get('XDG_CACHE_HOME') or os.path.expanduser('~/.cache'),
                     'igp_sim')
    return os.path.join(base, f'numba-{digest.hexdigest()[:16]}')


CACHE_DIR = _cache_dir() if ENABLED else ''


def jit(func: F | None = None, *, inline: bool = False) -> F | Callable[[F], F]:
    """Compile ``func`` in nopython mode if enabled, else return it unchanged.

    Use as ``@jit`` or ``@jit(inline=True)``.
    """
    if func is None:
        return lambda f: jit(f, inline=inline)
    if not ENABLED:
        return func
    config = numba.core.config
    saved = config.CACHE_DIR
    config.CACHE_DIR = CACHE_DIR  # read when the dispatcher sets up its cache, just below
    try:
        return numba.njit(cache=True, fastmath=False, inline='always' if inline else 'never',
                          _nrt=False)(func)
    finally:
        config.CACHE_DIR = saved
