"""Optional compilation of the scalar kernels with numba.

``jit`` compiles with ``numba.njit(cache=True)`` when numba is importable and the environment
variable ``IGP_SIM_NO_JIT`` is not set to 1; otherwise it returns the plain Python function,
which computes the same numbers (slower).

The compiled functions never allocate, so numba's reference-counting runtime (NRT) is switched
off for them: with it, every call that passes an array costs two atomic reference-count
updates per array, which made the integrator three times slower. ``@jit(inline=True)`` marks a
small function that numba inlines into its callers (one copy per call site, so only for the
leaves of the call tree: inlining everything would take half a minute to compile).

The on-disk cache (``__pycache__/*.nbi, *.nbc`` next to the sources, or ``NUMBA_CACHE_DIR``)
is invalidated by numba when a source file changes; it is not when only the options here
change, so delete it after editing them.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TypeVar

F = TypeVar('F', bound=Callable)

ENABLED = os.environ.get('IGP_SIM_NO_JIT', '0') != '1'
try:
    if ENABLED:
        import numba
except ImportError:  # pragma: no cover - numba is an optional accelerator
    ENABLED = False


def jit(func: F | None = None, *, inline: bool = False) -> F | Callable[[F], F]:
    """Compile ``func`` in nopython mode if enabled, else return it unchanged.

    Use as ``@jit`` or ``@jit(inline=True)``.
    """
    if func is None:
        return lambda f: jit(f, inline=inline)
    if not ENABLED:
        return func
    return numba.njit(cache=True, fastmath=False, inline='always' if inline else 'never',
                      _nrt=False)(func)
