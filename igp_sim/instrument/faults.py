"""Sensor faults: the ``faults`` parameter (a YAML list) parsed, validated and applied.

Pure Python/numpy, no ROS. ``parse_faults(text, now)`` validates the whole list or raises
``ParameterError`` naming the entry and the field, so nothing is half-applied; ``[]`` (or an
empty string) clears. Each entry::

    {channel: p1|p2|both, kind: KIND, start: s, duration: s, value: V, rate: 1/s}

``start`` is stream time ``t`` in s (omitted = ``now``, the time the list is set);
``duration`` in s (omitted = until cleared). A fault acts on the samples with
``start <= t < start + duration``. Kinds and their ``value``:

===========  ====================================================================
``stuck``    holds the reading of the fault's first sample (no value)
``offset``   adds ``value`` Pa
``gain``     multiplies by ``value``
``drift``    adds ``value`` Pa/s times (t - start)
``noise``    adds white noise of ``value`` Pa rms
``spike``    adds ``value`` Pa at random samples, ``rate`` per s on average (default 1)
``saturate`` reads ``sensor_range_max`` (or ``sensor_range_min`` if ``value`` < 0)
``nan``      reads NaN (no value)
``dropout``  no ``pressure``/``volume`` messages: the samples are lost, t continues
``delay``    messages held back by ``value`` s
===========  ====================================================================

``dropout`` and ``delay`` act on whole messages (``channel`` omitted or ``both``); the others on
the samples of their channel. Random draws are functions of ``sensor_seed``, the entry's index
and the sample index (``igp_sim.instrument.noise``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from igp_sim.parameters import ParameterError

__all__ = ['Fault', 'parse_faults', 'KINDS', 'SIGNAL_KINDS', 'MESSAGE_KINDS', 'MAX_DELAY_S']

#: Kinds that change the samples of a channel, in the order they apply: additive and
#: multiplicative first (entry order), then those that replace the reading.
ADDITIVE_KINDS = ('offset', 'gain', 'drift', 'noise', 'spike')
REPLACING_KINDS = ('stuck', 'saturate', 'nan')
SIGNAL_KINDS = ADDITIVE_KINDS + REPLACING_KINDS
#: Kinds that act on whole messages.
MESSAGE_KINDS = ('dropout', 'delay')
KINDS = SIGNAL_KINDS + MESSAGE_KINDS
CHANNELS = ('p1', 'p2', 'both')
FIELDS = ('channel', 'kind', 'start', 'duration', 'value', 'rate')
#: Longest message delay, s (messages are held in memory meanwhile).
MAX_DELAY_S = 60.0
#: The largest magnitude of ``value`` accepted (Pa, Pa/s or a gain), a sanity bound.
MAX_VALUE = 1e12

_NEEDS_VALUE = {'offset', 'gain', 'drift', 'noise', 'spike', 'delay'}
_NO_VALUE = {'stuck', 'nan', 'dropout'}


@dataclasses.dataclass(frozen=True)
class Fault:
    """One validated fault entry; times in s of stream time, ``end`` = inf if until cleared."""

    index: int  #: position in the list (seeds its random draws)
    kind: str
    channels: tuple[int, ...]  #: 0 = p1, 1 = p2
    start: float
    end: float
    value: float
    rate: float

    @property
    def label(self) -> str:
        """``kind:channel`` as reported in ``active_faults``."""
        if self.kind in MESSAGE_KINDS:
            return self.kind
        names = {(0,): 'p1', (1,): 'p2', (0, 1): 'both'}
        return f'{self.kind}:{names[self.channels]}'


def parse_faults(text: str, now: float = 0.0) -> tuple[Fault, ...]:
    """Parse and validate the ``faults`` parameter; ``now`` (s) is the start of entries
    without ``start``. Raises ``ParameterError`` naming the first bad entry and field.
    """
    import yaml

    if not isinstance(text, str):
        raise ParameterError(f'parameter faults must be a string holding a YAML list, '
                             f'not {type(text).__name__}')
    if not text.strip():
        return ()
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        at = f' at line {where.line + 1} column {where.column + 1}' if where else ''
        raise ParameterError(f'parameter faults: not valid YAML{at}: '
                             f'{getattr(exc, "problem", None) or exc}') from None
    if data is None:
        return ()
    if isinstance(data, dict):
        data = [data]
    if not isinstance(data, list):
        raise ParameterError(
            f'parameter faults: expected a YAML list of fault entries such as '
            f'"[{{channel: p1, kind: stuck, duration: 1.0}}]", got {data!r}')
    return tuple(_entry(i, item, now) for i, item in enumerate(data))


def _entry(index: int, item: Any, now: float) -> Fault:
    where = f'parameter faults: entry {index}'

    def bad(field: str, value: Any, allowed: str) -> ParameterError:
        return ParameterError(f'{where} ({item!r}): field {field!r}: invalid value {value!r}; '
                              f'valid: {allowed}')

    if not isinstance(item, dict):
        raise ParameterError(f'{where}: expected a mapping such as {{channel: p1, kind: '
                             f'stuck}}, got {item!r}')
    unknown = [k for k in item if k not in FIELDS]
    if unknown:
        raise ParameterError(f'{where} ({item!r}): unknown field {unknown[0]!r}; fields: '
                             f'{", ".join(FIELDS)}')
    if 'kind' not in item:
        raise ParameterError(f'{where} ({item!r}): field \'kind\' is missing; one of '
                             f'{", ".join(KINDS)}')
    kind = item['kind']
    if kind not in KINDS:
        raise bad('kind', kind, 'one of ' + ', '.join(KINDS))
    if kind in MESSAGE_KINDS:
        channel = item.get('channel', 'both')
        if channel != 'both':
            raise bad('channel', channel, f"'both' or omitted ({kind} acts on whole messages)")
    else:
        if 'channel' not in item:
            raise ParameterError(f'{where} ({item!r}): field \'channel\' is missing; one of '
                                 f'{", ".join(CHANNELS)}')
        channel = item['channel']
        if channel not in CHANNELS:
            raise bad('channel', channel, 'one of ' + ', '.join(CHANNELS))
    channels = {'p1': (0,), 'p2': (1,), 'both': (0, 1)}[channel]

    def number(field: str, default: float, low: float, high: float, low_open: bool = False
               ) -> float:
        value = item.get(field, default)
        if value is None and field in item:
            value = default
        if isinstance(value, str):  # YAML 1.1 reads 1e5 (no dot) as a string
            try:
                value = float(value)
            except ValueError:
                pass
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if ok:
            value = float(value)
            ok = math.isfinite(value) and low <= value <= high and not (low_open and value == low)
        if not ok:
            lo = '(' if low_open else '['
            raise bad(field, item.get(field), f'a number in {lo}{low:g}, {high:g}]')
        return value

    start = number('start', now, 0.0, 1e9)
    duration = number('duration', math.inf, 0.0, 1e9, low_open=True) \
        if item.get('duration') is not None else math.inf
    if kind in _NO_VALUE and item.get('value') is not None:
        raise bad('value', item['value'], f'omitted ({kind} takes no value)')
    if kind in _NEEDS_VALUE and item.get('value') is None:
        raise ParameterError(f'{where} ({item!r}): field \'value\' is missing; {kind} needs '
                             + _VALUE_TEXT[kind])
    if kind == 'noise':
        value = number('value', 0.0, 0.0, MAX_VALUE)
    elif kind == 'delay':
        value = number('value', 0.0, 0.0, MAX_DELAY_S)
    else:
        value = number('value', 0.0, -MAX_VALUE, MAX_VALUE)
    if 'rate' in item and kind != 'spike':
        raise bad('rate', item['rate'], 'omitted (only spike takes a rate)')
    rate = number('rate', 1.0, 0.0, 1e6, low_open=True) if kind == 'spike' else 0.0
    return Fault(index, kind, channels, start, start + duration, value, rate)


_VALUE_TEXT = {
    'offset': 'an offset in Pa', 'gain': 'a gain factor', 'drift': 'a drift rate in Pa/s',
    'noise': 'a noise level in Pa rms (>= 0)', 'spike': 'a spike height in Pa',
    'delay': f'a delay in s, [0, {MAX_DELAY_S:g}]',
}
