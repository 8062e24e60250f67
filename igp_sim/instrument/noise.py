"""Counter-based random numbers: a pure function of (seed, stream, sample index).

The transducer noise and the random faults draw from here, so a sample's noise depends only on
the seed, what it is for (``stream``) and the sample's index in the stream, never on how the
samples are grouped into messages. A splitmix64 hash of the three gives 53 uniform bits; the
inverse normal CDF turns them into a standard normal deviate. Vectorised over the indices.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

__all__ = ['uniform', 'standard_normal', 'stream_id', 'key']

_M64 = (1 << 64) - 1
_GOLDEN_INT = 0x9E3779B97F4A7C15
_GOLDEN = np.uint64(_GOLDEN_INT)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = (np.uint64(n) for n in (30, 27, 31, 11))
_MASK53 = 2.0 ** -53


def _splitmix_int(x: int) -> int:
    """The splitmix64 finaliser on a Python int (mod 2^64)."""
    x &= _M64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _M64
    return x ^ (x >> 31)


def _splitmix(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser on a uint64 array (array arithmetic wraps silently)."""
    x = (x ^ (x >> _S30)) * _MIX1
    x = (x ^ (x >> _S27)) * _MIX2
    return x ^ (x >> _S31)


def stream_id(*parts: int) -> int:
    """A 64-bit stream number from small integers (e.g. fault entry, channel)."""
    x = 0x2545F4914F6CDD1D
    for part in parts:
        x = _splitmix_int((x ^ part) + _GOLDEN_INT)
    return x


def key(seed: int, stream: int) -> int:
    """The 64-bit key of (seed, stream) that the sample indices are hashed with."""
    return _splitmix_int(_splitmix_int(seed + _GOLDEN_INT) ^ (stream & _M64))


def uniform(seed: int, stream: int, first: int, n: int) -> np.ndarray:
    """``n`` uniform deviates in (0, 1) for sample indices ``first .. first + n - 1``."""
    index = np.arange(first + 1, first + n + 1, dtype=np.uint64)
    bits = _splitmix(index * _GOLDEN ^ np.uint64(key(seed, stream)))
    return ((bits >> _S11).astype(np.float64) + 0.5) * _MASK53


def standard_normal(seed: int, stream: int, first: int, n: int) -> np.ndarray:
    """``n`` standard normal deviates for sample indices ``first .. first + n - 1``."""
    return ndtri(uniform(seed, stream, first, n))
