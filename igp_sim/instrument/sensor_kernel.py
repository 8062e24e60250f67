"""The transducer's arithmetic on a chunk of samples, compiled: what ``Transducer`` runs, and
what pump_node's compiled publishing loop runs on each message without Python.

Three in-place steps over ``x`` (n samples x C channels, Pa), in the order of
``igp_sim.instrument.transducer``:

- ``respond``: the biquad (transposed direct form II, the arithmetic of
  ``scipy.signal.lfilter`` for ``a[0] = 1``, so the same bits) with its state ``zi`` (2 x C)
  carried across chunks; a NaN state starts at rest at the next finite sample (``ZS0``, ``ZS1``
  x that sample: ``lfilter_zi``'s steady state), and a non-finite sample passes unchanged and
  leaves the state at NaN. Then gain and offset.
- ``add_noise``: white noise, ``NOISE`` Pa rms, deviate ``k * C + c`` of the seed's counter
  sequence for channel c of stream sample k (``noise.standard_normal`` with stream 0: the
  splitmix64 hash and scipy's ``ndtri``, called by address).
- ``digitise``: quantisation to ``RESOLUTION`` Pa per count (round half to even, as
  ``np.round``), then saturation at ``RANGE_MIN`` / ``RANGE_MAX``; NaN stays NaN.

``sense`` runs all three. The settings are one float64 array (``coefficients``, layout below);
nothing allocates. With channels of their own settings the array holds one such block per
channel (``block``). Without numba the same functions run on numpy and scipy, with the same
numbers.
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core.jit import ENABLED, jit
from igp_sim.instrument.noise import key as noise_key
from igp_sim.instrument.noise import standard_normal

if ENABLED:
    from igp_sim.core.ccall import c_call_double

_jit.register(__name__)

__all__ = ['coefficients', 'block', 'respond', 'add_noise', 'digitise', 'sense', 'SIZE']

# --- layout of the settings array ---------------------------------------------------------
FILTER = 0  # 1 if the biquad runs
B0, B1, B2, A1, A2 = 1, 2, 3, 4, 5  # its coefficients (a0 = 1)
ZS0, ZS1 = 6, 7  # its state at rest for a unit input
GAIN = 8
OFFSET = 9
NOISE = 10  # Pa rms; 0 = off
RESOLUTION = 11  # Pa per count; 0 = none
RANGE_MIN = 12
RANGE_MAX = 13
SIZE = 14

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = (np.uint64(n) for n in (30, 27, 31, 11))
_MASK53 = 2.0 ** -53


def coefficients(b: np.ndarray | None, a: np.ndarray | None, rest: np.ndarray | None,
                 gain: float, offset: float, noise: float, resolution: float,
                 range_min: float, range_max: float) -> np.ndarray:
    """The settings array: biquad ``(b, a)`` with ``a[0] = 1`` and its unit steady state
    ``rest`` (all None: no filter), then the linear and digital settings (Pa, -).
    """
    out = np.zeros(SIZE)
    if b is not None:
        if a[0] != 1.0:
            raise ValueError(f'the biquad must have a[0] = 1, got {a[0]!r}')
        out[FILTER] = 1.0
        out[[B0, B1, B2, A1, A2]] = b[0], b[1], b[2], a[1], a[2]
        out[[ZS0, ZS1]] = rest
    out[[GAIN, OFFSET, NOISE, RESOLUTION, RANGE_MIN, RANGE_MAX]] = (
        gain, offset, noise, resolution, range_min, range_max)
    return out


@jit(inline=True)
def block(coef: np.ndarray, c: int) -> int:
    """The index of channel ``c``'s settings in ``coef``: 0 with one block for all channels,
    else ``c * SIZE`` (the last block for a channel beyond the blocks).

    Parameters
    ----------
    coef : numpy.ndarray
        The settings (``SIZE`` or ``C * SIZE``; ``coefficients``).
    c : int
        The channel.
    """
    return min(c, coef.shape[0] // SIZE - 1) * SIZE


@jit
def respond(x: np.ndarray, coef: np.ndarray, zi: np.ndarray) -> None:
    """The sensing element's dynamics, gain and offset, in place on ``x`` (n x C, Pa); the
    filter state ``zi`` (2 x C) is carried (NaN: at rest at the next finite sample).

    Parameters
    ----------
    x : numpy.ndarray
        Samples (n x C, Pa), in place.
    coef : numpy.ndarray
        The settings (``SIZE``, or ``SIZE`` per channel; ``coefficients``).
    zi : numpy.ndarray
        The filter state (2 x C), carried across calls.
    """
    n, channels = x.shape
    for c in range(channels):
        o = block(coef, c)
        if coef[o + FILTER] != 0.0:
            b0, b1, b2 = coef[o + B0], coef[o + B1], coef[o + B2]
            a1, a2 = coef[o + A1], coef[o + A2]
            z0, z1 = zi[0, c], zi[1, c]
            for i in range(n):
                v = x[i, c]
                if not math.isfinite(v):
                    z0 = z1 = math.nan
                    continue
                if math.isnan(z0):
                    z0 = coef[o + ZS0] * v
                if math.isnan(z1):
                    z1 = coef[o + ZS1] * v
                y = z0 + b0 * v
                z0 = z1 + v * b1 - y * a1
                z1 = v * b2 - y * a2
                x[i, c] = y
            zi[0, c], zi[1, c] = z0, z1
        gain, offset = coef[o + GAIN], coef[o + OFFSET]
        if gain != 1.0:
            for i in range(n):
                x[i, c] *= gain
        if offset != 0.0:
            for i in range(n):
                x[i, c] += offset


@jit
def add_noise(x: np.ndarray, first: int, coef: np.ndarray, key: np.ndarray,
              ndtri: int) -> None:
    """Add the white noise of stream samples ``first ..`` to ``x`` (n x C) in place; ``key``
    the seed's key (uint64[1], ``noise.key``), ``ndtri`` the address of scipy's ndtri.

    Parameters
    ----------
    x : numpy.ndarray
        Samples (n x C, Pa), in place.
    first : int
        Stream index of the first sample.
    coef : numpy.ndarray
        The settings (``SIZE``, or ``SIZE`` per channel).
    key : numpy.ndarray
        The seed's key (uint64, ``noise.key``).
    ndtri : int
        Address of scipy's ``ndtri`` (``ccall.ndtri_address``).
    """
    n, channels = x.shape
    k = key[0]
    for c in range(channels):
        scale = coef[block(coef, c) + NOISE]
        if scale == 0.0:
            continue
        for i in range(n):
            index = np.uint64((first + i) * channels + c + 1)
            bits = index * _GOLDEN ^ k
            bits = (bits ^ (bits >> _S30)) * _MIX1
            bits = (bits ^ (bits >> _S27)) * _MIX2
            bits = bits ^ (bits >> _S31)
            u = (np.float64(bits >> _S11) + 0.5) * _MASK53
            x[i, c] += scale * c_call_double(ndtri, u, np.int32(0))


@jit
def digitise(x: np.ndarray, coef: np.ndarray) -> None:
    """Quantise and saturate ``x`` (n x C) in place; NaN stays NaN.

    Parameters
    ----------
    x : numpy.ndarray
        Samples (n x C, Pa), in place.
    coef : numpy.ndarray
        The settings (``SIZE``, or ``SIZE`` per channel).
    """
    n, channels = x.shape
    for c in range(channels):
        o = block(coef, c)
        resolution, low, high = coef[o + RESOLUTION], coef[o + RANGE_MIN], coef[o + RANGE_MAX]
        for i in range(n):
            v = x[i, c]
            if resolution > 0.0:
                v = np.rint(v / resolution) * resolution
            if v < low:
                v = low
            elif v > high:
                v = high
            x[i, c] = v


@jit
def sense(x: np.ndarray, first: int, coef: np.ndarray, zi: np.ndarray, key: np.ndarray,
          ndtri: int) -> None:
    """The whole transducer (no faults) on stream samples ``first ..`` of ``x``, in place.

    Parameters
    ----------
    x : numpy.ndarray
        Samples (n x C, Pa), in place.
    first : int
        Stream index of the first sample.
    coef : numpy.ndarray
        The settings (``SIZE``).
    zi : numpy.ndarray
        The filter state (2 x C), carried across calls.
    key : numpy.ndarray
        The seed's key (uint64, ``noise.key``).
    ndtri : int
        Address of scipy's ``ndtri``.
    """
    respond(x, coef, zi)
    add_noise(x, first, coef, key, ndtri)
    digitise(x, coef)


if not ENABLED:  # without numba: numpy and scipy, the same numbers
    def block(coef: np.ndarray, c: int) -> int:  # noqa: F811
        """The index of channel ``c``'s settings in ``coef`` (see above)."""
        return min(c, coef.shape[0] // SIZE - 1) * SIZE

    def respond(x: np.ndarray, coef: np.ndarray, zi: np.ndarray) -> None:  # noqa: F811
        """The sensing element's dynamics, gain and offset, in place (see above)."""
        for c in range(x.shape[1]):
            o = block(coef, c)
            if coef[o + FILTER] != 0.0:
                from scipy.signal import lfilter  # (here: scipy.signal takes about 1 s)

                b = coef[[o + B0, o + B1, o + B2]]
                a = np.array([1.0, coef[o + A1], coef[o + A2]])
                rest = coef[[o + ZS0, o + ZS1]]
                ok = np.isfinite(x[:, c])
                edges = np.flatnonzero(np.diff(np.concatenate(([0], ok, [0]))))
                for begin, end in zip(edges[::2], edges[1::2], strict=True):
                    if begin > 0:
                        zi[:, c] = np.nan
                    state = np.where(np.isnan(zi[:, c]), rest * x[begin, c], zi[:, c])
                    x[begin:end, c], zi[:, c] = lfilter(b, a, x[begin:end, c], zi=state)
                if len(ok) and not ok[-1]:
                    zi[:, c] = np.nan
            if coef[o + GAIN] != 1.0:
                x[:, c] *= coef[o + GAIN]
            if coef[o + OFFSET] != 0.0:
                x[:, c] += coef[o + OFFSET]

    def add_noise(x: np.ndarray, first: int, coef: np.ndarray, key: np.ndarray,  # noqa: F811
                  ndtri: int) -> None:
        """Add the white noise of stream samples ``first ..`` in place (see above)."""
        n, channels = x.shape
        scales = np.array([coef[block(coef, c) + NOISE] for c in range(channels)])
        if not scales.any():
            return
        draws = standard_normal(int(key[1]), 0, first * channels, n * channels)
        draws = draws.reshape(n, channels)
        for c in np.flatnonzero(scales):
            x[:, c] += scales[c] * draws[:, c]

    def digitise(x: np.ndarray, coef: np.ndarray) -> None:  # noqa: F811
        """Quantise and saturate in place (see above)."""
        for c in range(x.shape[1]):
            o = block(coef, c)
            if coef[o + RESOLUTION] > 0.0:
                x[:, c] = np.round(x[:, c] / coef[o + RESOLUTION]) * coef[o + RESOLUTION]
            np.clip(x[:, c], coef[o + RANGE_MIN], coef[o + RANGE_MAX], out=x[:, c])

    def sense(x: np.ndarray, first: int, coef: np.ndarray, zi: np.ndarray,  # noqa: F811
              key: np.ndarray, ndtri: int) -> None:
        """The whole transducer (no faults), in place (see above)."""
        respond(x, coef, zi)
        add_noise(x, first, coef, key, ndtri)
        digitise(x, coef)


def seed_key(seed: int) -> np.ndarray:
    """``add_noise``'s key array for ``seed``: [key of stream 0, seed] as uint64."""
    return np.array([noise_key(seed, 0), seed & ((1 << 64) - 1)], dtype=np.uint64)
