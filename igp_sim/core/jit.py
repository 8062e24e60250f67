"""Optional compilation of the scalar kernels with numba.

``jit`` compiles with ``numba.njit(cache=True)`` when numba is importable and the environment
variable ``IGP_SIM_NO_JIT`` is not set to 1; otherwise it returns the plain Python function,
which computes the same numbers (slower).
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


def jit(func: F) -> F:
    """Compile ``func`` in nopython mode if enabled, else return it unchanged."""
    if not ENABLED:
        return func
    return numba.njit(cache=True, fastmath=False)(func)
