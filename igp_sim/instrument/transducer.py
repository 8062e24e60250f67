"""A pressure transducer: second-order response, gain and offset, noise, range and resolution.

Pure numpy/scipy, no ROS. ``Transducer`` turns the ideal pressure of one channel (Pa gauge, on
the stream's sample grid) into what a real sensor reads, a chunk of samples at a time with its
filter state carried across chunks, so that the result does not depend on how the samples are
grouped into messages. The chain, in the order a sensor and its electronics apply it:

1. the sensing element's dynamics: ``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` with
   ``wn = 2 pi sensor_bandwidth`` (0 = ideal), discretised exactly for a zero-order-hold input
   (the matrix exponential of the state-space form) and run as a biquad
   (``scipy.signal.lfilter`` with its state carried);
2. ``sensor_gain * p + sensor_offset``;
3. additive signal faults (``igp_sim.instrument.faults``), then white noise of
   ``sensor_noise`` Pa rms, a function of ``sensor_seed`` and the sample index;
4. quantisation to ``sensor_resolution`` Pa per count, then saturation at
   ``sensor_range_min`` / ``sensor_range_max``.

NaN input (the cell does not exist) gives NaN output; the filter restarts at rest on the next
finite sample, as a sensor port that is uncovered would.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.linalg import expm
from scipy.signal import lfilter

from igp_sim.instrument.noise import standard_normal
from igp_sim.parameters import ParameterError, validate_value

__all__ = ['TransducerSettings', 'Transducer', 'SETTING_PARAMETERS', 'biquad']

#: The table rows (igp_sim/parameters.py) that make up ``TransducerSettings``.
SETTING_PARAMETERS = {
    'bandwidth': 'sensor_bandwidth', 'damping': 'sensor_damping', 'noise': 'sensor_noise',
    'seed': 'sensor_seed', 'resolution': 'sensor_resolution', 'range_min': 'sensor_range_min',
    'range_max': 'sensor_range_max', 'offset': 'sensor_offset', 'gain': 'sensor_gain',
}


@dataclasses.dataclass(frozen=True)
class TransducerSettings:
    """Validated transducer settings (defaults ideal); units as in the parameter table."""

    bandwidth: float = 0.0  #: natural frequency of the response, Hz; 0 = ideal
    damping: float = 1.0 / math.sqrt(2.0)  #: damping ratio zeta
    noise: float = 0.0  #: white noise, Pa rms
    seed: int = 0  #: noise seed
    resolution: float = 0.0  #: Pa per count; 0 = no quantisation
    range_min: float = -1e12  #: Pa gauge; the output saturates here
    range_max: float = 1e12  #: Pa gauge
    offset: float = 0.0  #: Pa
    gain: float = 1.0  #: -

    def __post_init__(self) -> None:
        for field, name in SETTING_PARAMETERS.items():
            object.__setattr__(self, field, validate_value(name, getattr(self, field)))
        if not self.range_min < self.range_max:
            raise ParameterError(
                f'parameters sensor_range_min={self.range_min:g} Pa and sensor_range_max='
                f'{self.range_max:g} Pa: the minimum must be below the maximum')

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any],
                        base: TransducerSettings | None = None) -> TransducerSettings:
        """Build from ``{sensor_*: value}`` (other names ignored) over ``base``."""
        merged = dataclasses.asdict(base or cls())
        for field, name in SETTING_PARAMETERS.items():
            if name in values:
                merged[field] = values[name]
        return cls(**merged)


def biquad(bandwidth: float, damping: float, sample_rate: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """``(b, a)`` of the exact zero-order-hold discretisation of
    ``wn^2 / (s^2 + 2 zeta wn s + wn^2)``, ``wn = 2 pi bandwidth`` (Hz), at ``sample_rate`` Hz.

    The step response at the sample times equals the continuous one (up to rounding).
    """
    wn = 2.0 * math.pi * bandwidth
    a_c = np.array([[0.0, 1.0], [-wn * wn, -2.0 * damping * wn]])
    b_c = np.array([0.0, wn * wn])
    dt = 1.0 / sample_rate
    # exp([[A, B], [0, 0]] dt) gives Ad and Bd = int_0^dt exp(A s) ds B in one go
    block = np.zeros((3, 3))
    block[:2, :2] = a_c * dt
    block[:2, 2] = b_c * dt
    e = expm(block)
    ad, bd = e[:2, :2], e[:2, 2]
    # output y = x0: transfer function c (zI - Ad)^-1 bd with c = [1, 0]
    a = np.array([1.0, -np.trace(ad), np.linalg.det(ad)])
    b = np.array([0.0, bd[0], ad[0, 1] * bd[1] - ad[1, 1] * bd[0]])
    return b, a


class Transducer:
    """The transducers of a stream's channels (the columns of the arrays it is given), all
    with the same settings, stateful across chunks (see the module docstring).
    """

    def __init__(self, settings: TransducerSettings, sample_rate: float) -> None:
        self._sample_rate = float(sample_rate)
        self._zi: np.ndarray | None = None  # filter state; None = at rest on the next input
        self.settings = settings

    @property
    def settings(self) -> TransducerSettings:
        """The settings in force; new bandwidth or damping restarts the filter at rest."""
        return self._settings

    @settings.setter
    def settings(self, settings: TransducerSettings) -> None:
        old = getattr(self, '_settings', None)
        self._settings = settings
        if old is None or (settings.bandwidth, settings.damping) != (old.bandwidth, old.damping):
            self._ba = (biquad(settings.bandwidth, settings.damping, self._sample_rate)
                        if settings.bandwidth > 0 else None)
            self._zi = None

    def reset(self) -> None:
        """Forget the filter state (a power cycle)."""
        self._zi = None

    def respond(self, ideal: np.ndarray) -> np.ndarray:
        """Steps 1-2: the sensing element's dynamics, gain and offset, Pa; ``ideal`` is
        n samples (x channels); a new array of the same shape.
        """
        s = self._settings
        out = np.array(ideal, dtype=np.float64, copy=True)
        if self._ba is not None and len(out):
            finite = np.isfinite(out)
            if finite.all():
                out = self._filter(out, slice(None))
            else:  # runs of finite samples; the filter restarts at rest after each gap
                columns = out.reshape(len(out), -1)
                ok = finite.reshape(len(out), -1)
                if self._zi is None:
                    self._zi = np.full((2, columns.shape[1]), np.nan)
                for c in range(columns.shape[1]):
                    edges = np.flatnonzero(np.diff(np.concatenate(([0], ok[:, c], [0]))))
                    for begin, end in zip(edges[::2], edges[1::2], strict=True):
                        if begin > 0:
                            self._zi[:, c] = np.nan
                        columns[begin:end, c] = self._filter(columns[begin:end, c], c)
                    if not ok[-1, c]:
                        self._zi[:, c] = np.nan
        if s.gain != 1.0:
            out *= s.gain
        if s.offset != 0.0:
            out += s.offset
        return out

    def _filter(self, x: np.ndarray, column: int | slice) -> np.ndarray:
        """Filter ``x`` (all columns, or the 1-D ``column``) from the carried state; a state
        of NaN (or none) starts at rest at the first value.
        """
        b, a = self._ba
        if self._zi is None:
            self._zi = np.full((2,) + x.shape[1:], np.nan)
        whole = isinstance(column, slice)
        zi = self._zi if whole else self._zi[:, column]
        if np.isnan(zi).any():  # at rest at the first value: the steady state of a step
            zi = np.where(np.isnan(zi), np.multiply.outer(_steady_state(b, a), x[0]), zi)
        y, zf = lfilter(b, a, x, axis=0, zi=zi)
        if whole:
            self._zi = zf
        else:
            self._zi[:, column] = zf
        return y

    def noise(self, first: int, n: int, channels: int) -> np.ndarray:
        """Step 3's white noise for sample indices ``first ..`` (n x channels), Pa; None if
        off. Channel c of sample k is deviate ``k * channels + c`` of the seed's sequence.
        """
        s = self._settings
        if s.noise == 0.0:
            return None
        draws = standard_normal(s.seed, 0, first * channels, n * channels)
        return s.noise * draws.reshape(n, channels)

    def digitise(self, reading: np.ndarray) -> np.ndarray:
        """Step 4: quantise and saturate, in place; NaN stays NaN."""
        s = self._settings
        if s.resolution > 0.0:
            np.round(reading / s.resolution, out=reading)
            reading *= s.resolution
        np.clip(reading, s.range_min, s.range_max, out=reading)
        return reading


@functools.lru_cache(maxsize=16)
def _steady_state_cached(b: tuple[float, ...], a: tuple[float, ...]) -> np.ndarray:
    from scipy.signal import lfilter_zi

    return lfilter_zi(np.array(b), np.array(a))


def _steady_state(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Filter state (transposed direct form II, as lfilter) at rest for a unit input."""
    return _steady_state_cached(tuple(b), tuple(a))
