"""Counter-based random numbers: a pure function of (seed, stream, sample index).

The transducer noise and the random faults draw from here, so a sample's noise depends only on
the seed, what it is for (``stream``) and the sample's index in the stream, never on how the
samples are grouped into messages. A splitmix64 hash of the three gives 53 uniform bits; the
inverse normal CDF turns them into a standard normal deviate. Vectorised over the indices.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

__all__ = ['uniform', 'standard_normal', 'stream_id']

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_MASK53 = 2.0 ** -53


def _splitmix(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser (wrapping uint64 arithmetic), elementwise."""
    with np.errstate(over='ignore'):
        x = (x ^ (x >> np.uint64(30))) * _MIX1
        x = (x ^ (x >> np.uint64(27))) * _MIX2
        return x ^ (x >> np.uint64(31))


def stream_id(*parts: int) -> int:
    """A 64-bit stream number from small integers (e.g. fault entry, channel)."""
    x = np.uint64(0x2545F4914F6CDD1D)
    with np.errstate(over='ignore'):
        for part in parts:
            x = _splitmix((x ^ np.uint64(part & 0xFFFFFFFFFFFFFFFF)) + _GOLDEN)
    return int(x)


def uniform(seed: int, stream: int, first: int, n: int) -> np.ndarray:
    """``n`` uniform deviates in (0, 1) for sample indices ``first .. first + n - 1``."""
    with np.errstate(over='ignore'):
        key = _splitmix(np.uint64(seed & 0xFFFFFFFFFFFFFFFF) + _GOLDEN)
        key = _splitmix(key ^ np.uint64(stream & 0xFFFFFFFFFFFFFFFF))
        index = np.arange(first, first + n, dtype=np.uint64)
        bits = _splitmix((index + np.uint64(1)) * _GOLDEN ^ key)
    return ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * _MASK53


def standard_normal(seed: int, stream: int, first: int, n: int) -> np.ndarray:
    """``n`` standard normal deviates for sample indices ``first .. first + n - 1``."""
    return ndtri(uniform(seed, stream, first, n))
