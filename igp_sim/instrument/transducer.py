"""A pressure transducer: second-order response, gain and offset, noise, range and resolution.

Pure numpy/scipy, no ROS. ``Transducer`` turns the ideal pressure of one channel (Pa gauge, on
the stream's sample grid) into what a real sensor reads, a chunk of samples at a time with its
filter state carried across chunks, so that the result does not depend on how the samples are
grouped into messages. The chain, in the order a sensor and its electronics apply it:

1. the sensing element's dynamics: ``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` with
   ``wn = 2 pi sensor_bandwidth`` (0 = ideal), discretised exactly for a zero-order-hold input
   (the matrix exponential of the state-space form) and run as a biquad with its state
   carried (``sensor_kernel.respond``: the arithmetic of ``scipy.signal.lfilter``);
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

from igp_sim.core import ccall
from igp_sim.core.jit import ENABLED
from igp_sim.instrument import sensor_kernel
from igp_sim.parameters import ParameterError, validate_value

__all__ = ['TransducerSettings', 'Transducer', 'SETTING_PARAMETERS', 'biquad']

#: The table rows (igp_sim/parameters.py) that make up ``TransducerSettings``.
SETTING_PARAMETERS = {
    'bandwidth': 'sensor_bandwidth', 'damping': 'sensor_damping', 'noise': 'sensor_noise',
    'seed': 'sensor_seed', 'resolution': 'sensor_resolution', 'range_min': 'sensor_range_min',
    'range_max': 'sensor_range_max', 'offset': 'sensor_offset', 'gain': 'sensor_gain',
}
#: The settings one channel may have of its own (``sensor_p1_bandwidth``, ...): all but seed.
CHANNEL_FIELDS = tuple(field for field in SETTING_PARAMETERS if field != 'seed')
CHANNELS = ('p1', 'p2')


def channel_parameter(channel: int, field: str) -> str:
    """The table row of ``field`` for channel 0 (p1) or 1 (p2) alone: ``sensor_p1_gain``."""
    return f'sensor_{CHANNELS[channel]}_{field}'


@dataclasses.dataclass(frozen=True)
class TransducerSettings:
    """Validated transducer settings (defaults ideal); units as in the parameter table.

    The fields are the shared settings; ``p1`` and ``p2`` hold a channel's own settings
    (``(field, value)`` pairs, sorted: those of its ``sensor_p1_*`` rows that are set), which
    override the shared ones on that channel (``channel(c)``).
    """

    bandwidth: float = 0.0  #: natural frequency of the response, Hz; 0 = ideal
    damping: float = 1.0 / math.sqrt(2.0)  #: damping ratio zeta
    noise: float = 0.0  #: white noise, Pa rms
    seed: int = 0  #: noise seed
    resolution: float = 0.0  #: Pa per count; 0 = no quantisation
    range_min: float = -1e12  #: Pa gauge; the output saturates here
    range_max: float = 1e12  #: Pa gauge
    offset: float = 0.0  #: Pa
    gain: float = 1.0  #: -
    p1: tuple[tuple[str, float], ...] = ()  #: p1's own settings over the shared ones
    p2: tuple[tuple[str, float], ...] = ()  #: p2's own settings over the shared ones

    def __post_init__(self) -> None:
        for field, name in SETTING_PARAMETERS.items():
            object.__setattr__(self, field, validate_value(name, getattr(self, field)))
        for c, own in enumerate((self.p1, self.p2)):
            checked = {}
            for field, value in dict(own).items():
                if field not in CHANNEL_FIELDS:
                    raise ParameterError(f'transducer setting {field!r} of {CHANNELS[c]}: not '
                                         f'a setting of one channel; one of '
                                         f'{", ".join(CHANNEL_FIELDS)}')
                value = validate_value(channel_parameter(c, field), value)
                if not math.isnan(value):
                    checked[field] = value
            object.__setattr__(self, CHANNELS[c], tuple(sorted(checked.items())))
        for c, own in enumerate((dict(self.p1), dict(self.p2))):
            low, high = own.get('range_min', self.range_min), own.get('range_max', self.range_max)
            if own.keys() & {'range_min', 'range_max'} and not low < high:
                raise ParameterError(
                    f'parameters {_name(c, "range_min", self)}={low:g} Pa and '
                    f'{_name(c, "range_max", self)}={high:g} Pa: the minimum must be below the '
                    f'maximum')
        if not self.range_min < self.range_max:
            raise ParameterError(
                f'parameters sensor_range_min={self.range_min:g} Pa and sensor_range_max='
                f'{self.range_max:g} Pa: the minimum must be below the maximum')

    @property
    def shared(self) -> bool:
        """True when both channels have the shared settings (no channel of its own)."""
        return not (self.p1 or self.p2)

    def channel(self, c: int) -> TransducerSettings:
        """The settings of channel 0 (p1) or 1 (p2): the shared ones with its own over them."""
        return self._channels[c]

    @functools.cached_property
    def _channels(self) -> tuple[TransducerSettings, TransducerSettings]:
        if self.shared:
            return self, self
        return tuple(dataclasses.replace(self, p1=(), p2=(), **dict(own))
                     for own in (self.p1, self.p2))

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any],
                        base: TransducerSettings | None = None) -> TransducerSettings:
        """Build from ``{sensor_*: value}`` (other names ignored) over ``base``; a channel
        row set to NaN gives that setting back to the shared one.
        """
        base = base or cls()
        merged = {field: getattr(base, field) for field in SETTING_PARAMETERS}
        for field, name in SETTING_PARAMETERS.items():
            if name in values:
                merged[field] = values[name]
        for c, key in enumerate(CHANNELS):
            own = dict(getattr(base, key))
            for field in CHANNEL_FIELDS:
                name = channel_parameter(c, field)
                if name in values:
                    value = validate_value(name, values[name])
                    if math.isnan(value):
                        own.pop(field, None)
                    else:
                        own[field] = value
            merged[key] = tuple(own.items())
        return cls(**merged)


def _name(c: int, field: str, settings: TransducerSettings) -> str:
    """The row a channel's setting comes from: its own, or the shared one."""
    own = dict(settings.p1 if c == 0 else settings.p2)
    return channel_parameter(c, field) if field in own else SETTING_PARAMETERS[field]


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
    """The transducers of a stream's channels (the columns of the arrays it is given), with
    shared settings or each its own (``TransducerSettings.channel``), stateful across chunks
    (see the module docstring). The arithmetic is ``sensor_kernel``'s, which pump_node's
    compiled loop runs too: ``coefficients``, ``state`` and ``key`` are the arrays it is given
    (``coefficients`` one block for all channels, or one per channel).
    """

    def __init__(self, settings: TransducerSettings, sample_rate: float,
                 channels: int = 2) -> None:
        self._sample_rate = float(sample_rate)
        #: filter state (2 x channels); NaN = at rest on the next finite input
        self.state = np.full((2, channels), np.nan)
        self._filters: list[tuple] = []
        self.settings = settings

    @property
    def settings(self) -> TransducerSettings:
        """The settings in force; new bandwidth or damping restarts that channel's filter at
        rest.
        """
        return self._settings

    @settings.setter
    def settings(self, settings: TransducerSettings) -> None:
        self._settings = settings
        blocks = [settings] if settings.shared else [settings.channel(c) for c in (0, 1)]
        known = {f[0]: f for f in self._filters}
        filters = []
        for s in blocks:
            dynamics = (s.bandwidth, s.damping)
            if dynamics not in known:
                if s.bandwidth > 0:
                    b, a = biquad(s.bandwidth, s.damping, self._sample_rate)
                    known[dynamics] = (dynamics, (b, a, _steady_state(b, a)))
                else:
                    known[dynamics] = (dynamics, (None, None, None))
            filters.append(known[dynamics])
        for c in range(self.state.shape[1]):  # a channel's new dynamics: at rest again
            before = self._filters[min(c, len(self._filters) - 1)][0] if self._filters else None
            if before != filters[min(c, len(filters) - 1)][0]:
                self.state[:, c] = np.nan
        self._filters = filters
        self.coefficients = np.concatenate([sensor_kernel.coefficients(
            *f[1], s.gain, s.offset, s.noise, s.resolution, s.range_min, s.range_max)
            for f, s in zip(filters, blocks, strict=True)])
        self.key = sensor_kernel.seed_key(settings.seed)

    def reset(self) -> None:
        """Forget the filter state (a power cycle)."""
        self.state[:] = np.nan

    def _columns(self, x: np.ndarray) -> np.ndarray:
        """``x`` as n x channels (a view), the state sized to match."""
        columns = x.reshape(len(x), -1)
        if columns.shape[1] != self.state.shape[1]:
            self.state = np.full((2, columns.shape[1]), np.nan)
        return columns

    def respond(self, ideal: np.ndarray) -> np.ndarray:
        """Steps 1-2: the sensing element's dynamics, gain and offset, Pa; ``ideal`` is
        n samples (x channels); a new array of the same shape.
        """
        out = np.array(ideal, dtype=np.float64, copy=True)
        if len(out):
            sensor_kernel.respond(self._columns(out), self.coefficients, self.state)
        return out

    def add_noise(self, reading: np.ndarray, first: int) -> np.ndarray:
        """Step 3's white noise for stream samples ``first ..``, added to ``reading`` (n x
        channels) in place. Channel c of sample k is deviate ``k * channels + c`` of the
        seed's sequence.
        """
        if len(reading):
            sensor_kernel.add_noise(self._columns(reading), first, self.coefficients, self.key,
                                    ndtri_address())
        return reading

    def digitise(self, reading: np.ndarray) -> np.ndarray:
        """Step 4: quantise and saturate, in place; NaN stays NaN."""
        if len(reading):
            sensor_kernel.digitise(self._columns(reading), self.coefficients)
        return reading


@functools.lru_cache(maxsize=16)
def _steady_state_cached(b: tuple[float, ...], a: tuple[float, ...]) -> np.ndarray:
    return steady_state(np.array(b), np.array(a))


def _steady_state(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Filter state (transposed direct form II, as lfilter) at rest for a unit input."""
    return _steady_state_cached(tuple(b), tuple(a))


def steady_state(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``scipy.signal.lfilter_zi(b, a)`` for ``len(b) == len(a) >= 2``, to the bit: the same
    system ``(I - companion(a)^T) zi = b[1:] - a[1:] b[0]``, solved the same way, without
    importing scipy.signal (about 1 s, the better part of pump_node's start-up).
    """
    b, a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
    if a[0] != 1.0:
        b, a = b / a[0], a / a[0]
    n = len(a)
    companion = np.zeros((n - 1, n - 1))
    companion[0] = -a[1:]  # (scipy's companion divides by a[0], here 1.0: the same bits)
    companion[np.arange(1, n - 1), np.arange(0, n - 2)] = 1.0
    return np.linalg.solve(np.eye(n - 1) - companion.T, b[1:] - a[1:] * b[0])


@functools.cache
def ndtri_address() -> int:
    """Address of scipy's ndtri for ``sensor_kernel.add_noise`` (0 without numba: unused)."""
    return ccall.ndtri_address() if ENABLED else 0
