"""Sensor faults: the ``faults`` parameter (a YAML list) parsed, validated and applied.

Pure Python/numpy, no ROS. ``parse_faults(text, now)`` validates the whole list or raises
``ParameterError`` naming the entry and the field, so nothing is half-applied; ``[]`` (or an
empty string) clears. Each entry::

    {name: N, channel: p1|p2|both, kind: KIND, start: s, duration: s, value: V, rate: 1/s,
     trigger: p1|p2|angle|mesh|external, above: L, below: L,
     period: s, duty: 0..1, length: s, ramp: s}

``name`` is unique in the list (default ``<kind>-<index>``); events, services and the random
draws know a fault by it. ``start`` is stream time ``t`` in s (omitted = ``now``, the time the
list is set); ``duration`` in s (omitted = until cleared). A fault acts on the samples with
``start <= t < start + duration``, or, with a ``trigger`` (armed from ``start``), for
``duration`` from the sample the trigger fires on: the first whose true pressure on ``p1`` /
``p2`` or drive angle (rad, [0, 2 pi)) is ``above`` (or ``below``) the level, the first after
more than ``above`` mesh cycles since it was armed, or (``external``) the first sample of the
next chunk processed after ``Instrument.trigger(name)``. Within its window a fault is on all
the time, or on/off: ``period`` and ``duty`` (on for the first ``duty`` of each period), or
random bursts of mean ``length`` s starting at ``rate`` per s of the time it is off
(``igp_sim.instrument.activity`` states the rules to the sample). ``ramp``: ``value`` is
reached linearly over ``ramp`` s from the start (a drift's rate, an offset, a gain's or gain
step's deviation from 1, a noise's rms). Kinds and their ``value``:

===============  ================================================================
``stuck``        holds the reading of the first sample of each on-time (no value)
``offset``       adds ``value`` Pa
``gain``         multiplies the reading by ``value``
``drift``        adds ``value`` Pa/s times (t - start)
``noise``        adds white noise of ``value`` Pa rms
``spike``        adds ``value`` Pa at random samples, ``rate`` per s on average (default 1)
``noise_drift``  adds white noise of ``value`` Pa rms per s times (t - start)
``gain_step``    multiplies the sensitivity by ``value``; the zero offset stays
``saturate``     reads ``sensor_range_max`` (or ``sensor_range_min`` if ``value`` < 0)
``nan``          reads NaN (no value)
``wire_break``   reads ``value`` Pa (omitted: ``sensor_range_min``)
``freeze``       channel ``t``, ``angle`` or ``both``: holds them (an encoder fault)
``dropout``      no ``pressure``/``volume`` messages: the samples are lost, t continues
``delay``        messages held back by ``value`` s
===============  ================================================================

``dropout`` and ``delay`` act on whole messages (``channel`` omitted or ``both``); ``freeze``
on the t/angle columns; the others on the samples of their channel, in the order: gain step,
then the additive and multiplicative kinds (entry order), the transducer's noise and
quantisation, then the kinds that replace the reading. The "start" of a drift or ramp is when
the fault's window began (a trigger's sample). Random draws are functions of ``sensor_seed``,
the fault's name and the sample index (``igp_sim.instrument.noise``).

Limits (a client may send anything): at most ``MAX_TEXT`` characters and ``MAX_ENTRIES``
entries, flat mappings of scalars (a list or mapping as a field's value is refused without
being expanded, so YAML alias bombs cost nothing), and a processing cost (``check_cost``) that
keeps the stream in real time. A refusal names the entry and field and quotes at most a short
piece of the value. A text is parsed once (``_entries`` is memoised); ``parse_faults`` only
resolves omitted starts to ``now``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

from igp_sim.parameters import ParameterError

if TYPE_CHECKING:
    from igp_sim.instrument.transducer import TransducerSettings

__all__ = ['Fault', 'parse_faults', 'check_cost', 'check_saturation', 'cost', 'KINDS',
           'SIGNAL_KINDS', 'MESSAGE_KINDS', 'MAX_DELAY_S', 'MAX_ENTRIES', 'MAX_TEXT']

#: Kinds that change the samples of a channel, in the order they apply: the sensitivity step
#: (on the sensing element's output), the additive and multiplicative ones (entry order), then
#: those that replace the reading.
SENSITIVITY_KINDS = ('gain_step',)
ADDITIVE_KINDS = ('offset', 'gain', 'drift', 'noise', 'spike', 'noise_drift')
REPLACING_KINDS = ('stuck', 'saturate', 'nan', 'wire_break')
SIGNAL_KINDS = SENSITIVITY_KINDS + ADDITIVE_KINDS + REPLACING_KINDS
#: Kinds that act on the t and angle columns (an encoder fault).
CLOCK_KINDS = ('freeze',)
#: Kinds that act on whole messages.
MESSAGE_KINDS = ('dropout', 'delay')
#: All kinds, in the order they are listed (the older ones first).
KINDS = ('stuck', 'offset', 'gain', 'drift', 'noise', 'spike', 'saturate', 'nan', 'dropout',
         'delay', 'wire_break', 'gain_step', 'noise_drift', 'freeze')
CHANNELS = ('p1', 'p2', 'both')
CLOCK_CHANNELS = ('t', 'angle', 'both')
#: What a trigger watches: the ideal (true) pressure of a channel, the drive angle (rad,
#: wrapped to [0, 2 pi)), the mesh cycles since the trigger was armed, or a call by name.
TRIGGERS = ('p1', 'p2', 'angle', 'mesh', 'external')
LEVEL_TRIGGERS = ('p1', 'p2', 'angle', 'mesh')
FIELDS = ('name', 'channel', 'kind', 'start', 'duration', 'value', 'rate', 'trigger', 'above',
          'below', 'period', 'duty', 'length', 'ramp')
#: Kinds whose ``value`` can be reached over a ``ramp``.
RAMP_KINDS = ('offset', 'gain', 'drift', 'noise', 'gain_step')
#: Longest message delay, s (messages are held in memory meanwhile).
MAX_DELAY_S = 60.0
#: The largest magnitude of ``value`` accepted (Pa, Pa/s or a gain), a sanity bound.
MAX_VALUE = 1e12
#: Shortest on/off ``period``, s (each on-time is two events).
MIN_PERIOD = 1e-3
#: Longest time field (start, duration, period, length, ramp), s.
MAX_TIME = 1e9
#: A name: letters, digits, ``_ . -``, at most ``MAX_FIELD_TEXT`` characters.
NAME_CHARACTERS = frozenset('abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-')

_NEEDS_VALUE = {'offset', 'gain', 'drift', 'noise', 'spike', 'delay', 'noise_drift',
                'gain_step'}
_NO_VALUE = {'stuck', 'nan', 'dropout', 'freeze'}


@dataclasses.dataclass(frozen=True)
class Fault:
    """One validated fault entry; times in s of stream time, ``end`` = inf if until cleared
    (for a triggered fault ``start`` is when its trigger is armed and ``end`` = inf: it acts
    for ``duration`` from the sample its trigger fires on).
    """

    index: int  #: position in its list
    kind: str
    channels: tuple[int, ...]  #: 0 = p1, 1 = p2 (``freeze``: 0 = t, 1 = angle)
    start: float
    end: float
    value: float
    rate: float
    name: str = ''  #: unique in its list (default ``<kind>-<index>``); seeds its random draws
    duration: float = math.inf  #: s
    trigger: str | None = None  #: ``p1``, ``p2``, ``angle``, ``mesh``, ``external`` or None
    above: float | None = None  #: the trigger fires on the first sample above this ...
    below: float | None = None  #: ... or below this
    period: float | None = None  #: on/off period, s (with ``duty``)
    duty: float | None = None  #: fraction of each period it is on, from the period's start
    length: float | None = None  #: random bursts: their mean length, s (``rate`` per s off)
    ramp: float = 0.0  #: s over which ``value`` is reached from its start (0: at once)

    def __post_init__(self) -> None:
        if not self.name:
            object.__setattr__(self, 'name', f'{self.kind}-{self.index}')

    @property
    def channel(self) -> str:
        """The channel as the entry names it (``both`` for the message kinds)."""
        names = CLOCK_CHANNEL_NAMES if self.kind in CLOCK_KINDS else CHANNEL_NAMES
        return names[self.channels]

    @functools.cached_property
    def label(self) -> str:
        """``kind:channel`` as reported in ``active_faults``."""
        if self.kind in MESSAGE_KINDS:
            return self.kind
        return f'{self.kind}:{self.channel}'


CHANNEL_NAMES = {(0,): 'p1', (1,): 'p2', (0, 1): 'both'}
CLOCK_CHANNEL_NAMES = {(0,): 't', (1,): 'angle', (0, 1): 'both'}


#: Limits of the ``faults`` parameter: its length in characters, the number of entries, and
#: the length of a text field. A list within them parses and validates in a few milliseconds
#: (libyaml), so a parameter set never holds the executor up for long.
MAX_TEXT = 8192
MAX_ENTRIES = 64
MAX_FIELD_TEXT = 32
#: The processing budget of an accepted list, in seconds of CPU per second of stream: the
#: estimate (``cost``) of the faults acting at once must stay below it, so the stream keeps
#: up with the clock whatever list is accepted (a list beyond it is refused, not run late).
MAX_COST = 0.25
#: Estimated CPU per channel-sample (s) of a fault kind in force, and per fault and message
#: (numpy on this 2-core class of machine, with a margin of about 1.5; benchmarks/
#: instrument.py measures them).
_SAMPLE_COST = {'noise': 250e-9, 'spike': 300e-9, 'noise_drift': 250e-9}
_DEFAULT_SAMPLE_COST = 80e-9
_MESSAGE_COST = 8e-6
#: ... and per sample of a fault for its schedule (a trigger watched, an on/off pattern,
#: random bursts drawn, a ramp), and per event (each on-time is two, published by the node).
_WHEN_COST = {'trigger': 60e-9, 'period': 60e-9, 'length': 300e-9, 'ramp': 80e-9}
_EVENT_COST = 50e-6


def _short(value: Any) -> str:
    """A client's value as a refusal may quote it: scalars cut to ``MAX_FIELD_TEXT``
    characters, containers by their kind and size only (never expanded: YAML aliases can make
    a small text a structure of 10^9 leaves).
    """
    if isinstance(value, dict):
        return f'a mapping of {len(value)} keys'
    if isinstance(value, list | tuple | set):
        return f'a list of {len(value)} items'
    text = repr(value)
    return text if len(text) <= MAX_FIELD_TEXT else text[:MAX_FIELD_TEXT] + '...'


def _load(text: str) -> Any:
    """The YAML value of ``text`` (libyaml's safe loader where present); ``ParameterError``
    for text that is too long, not YAML, or nested too deeply.
    """
    import yaml

    if len(text) > MAX_TEXT:
        raise ParameterError(f'parameter faults: {len(text)} characters, more than the '
                             f'{MAX_TEXT} allowed (at most {MAX_ENTRIES} entries)')
    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
    try:
        return yaml.load(text, Loader=loader)  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        at = f' at line {where.line + 1} column {where.column + 1}' if where else ''
        problem = ' '.join(str(getattr(exc, 'problem', None) or exc).split())
        raise ParameterError(f'parameter faults: not valid YAML{at}: '
                             f'{problem[:80]}') from None
    except RecursionError:
        raise ParameterError('parameter faults: nested too deeply; expected a list of '
                             'flat mappings such as "[{channel: p1, kind: stuck}]"') from None


@functools.lru_cache(maxsize=8)
def _entries(text: str) -> tuple[tuple[Fault, bool], ...]:
    """The validated entries of ``text``, each with whether its start is given (else it is
    ``now``, resolved by ``parse_faults``): parsed once per text, however often the list is
    (re)applied.
    """
    if not text.strip():
        return ()
    data = _load(text)
    if data is None:
        return ()
    if isinstance(data, dict):
        data = [data]
    if not isinstance(data, list):
        raise ParameterError(
            f'parameter faults: expected a YAML list of fault entries such as '
            f'"[{{channel: p1, kind: stuck, duration: 1.0}}]", got {_short(data)}')
    if len(data) > MAX_ENTRIES:
        raise ParameterError(f'parameter faults: {len(data)} entries, more than the '
                             f'{MAX_ENTRIES} allowed')
    entries = tuple(_entry(i, item) for i, item in enumerate(data))
    check_names(fault for fault, _ in entries)
    return entries


def check_names(faults: Iterable[Fault], taken: Iterable[str] = ()) -> None:
    """``ParameterError`` naming the entry if two faults (or one and a name in ``taken``)
    share a name.
    """
    seen = dict.fromkeys(taken, -1)
    for fault in faults:
        if fault.name in seen:
            other = seen[fault.name]
            also = f'entry {other}' if other >= 0 else 'a fault already listed'
            raise ParameterError(
                f'parameter faults: entry {fault.index}: field \'name\': invalid value '
                f'{_short(fault.name)}; valid: a name no other fault has ({also} has it)')
        seen[fault.name] = fault.index


def parse_faults(text: str, now: float = 0.0) -> tuple[Fault, ...]:
    """Parse and validate the ``faults`` parameter; ``now`` (s) is the start of entries
    without ``start``. Raises ``ParameterError`` naming the first bad entry and field (the
    refusal quotes at most a short piece of a value, never the input itself).
    """
    if not isinstance(text, str):
        raise ParameterError(f'parameter faults must be a string holding a YAML list, '
                             f'not {type(text).__name__}')
    return tuple(fault if given else _started(fault, now) for fault, given in _entries(text))


def _started(fault: Fault, start: float) -> Fault:
    """``fault`` starting (or armed) at ``start``."""
    end = math.inf if fault.trigger else start + fault.duration
    return dataclasses.replace(fault, start=start, end=end)


def cost(faults: tuple[Fault, ...], sample_rate: float, message_rate: float) -> float:
    """Estimated CPU (s per s of stream) of ``faults`` all in force at once: per channel and
    sample for the signal faults, per sample for their schedules, per message for each entry,
    and per event at the most events a second their on/off patterns can make.
    """
    samples = sum(_SAMPLE_COST.get(f.kind, _DEFAULT_SAMPLE_COST) * len(f.channels)
                  for f in faults if f.kind not in MESSAGE_KINDS)
    samples += sum(_WHEN_COST['trigger'] * (f.trigger in LEVEL_TRIGGERS) +
                   _WHEN_COST['period'] * (f.period is not None) +
                   _WHEN_COST['length'] * (f.length is not None) +
                   _WHEN_COST['ramp'] * (f.ramp > 0) for f in faults)
    events = sum(2.0 * (1.0 / f.period if f.period is not None else
                        f.rate if f.length is not None else 0.0) for f in faults)
    return (samples * sample_rate + _MESSAGE_COST * len(faults) * message_rate +
            _EVENT_COST * events)


def check_cost(faults: tuple[Fault, ...], sample_rate: float, message_rate: float) -> None:
    """``ParameterError`` if ``faults`` together could cost more than ``MAX_COST`` of a core
    at this sample and message rate (the stream would fall behind the clock).
    """
    estimate = cost(faults, sample_rate, message_rate)
    if estimate > MAX_COST:
        random = sum(f.kind in _SAMPLE_COST or f.length is not None for f in faults)
        raise ParameterError(
            f'parameter faults: {len(faults)} entries ({random} of them drawing random numbers) '
            f'would '
            f'take about {100 * estimate:.0f} % of a core at {sample_rate:g} samples/s and '
            f'{message_rate:g} messages/s, more than the {100 * MAX_COST:.0f} % that keeps the '
            f'stream in real time; use fewer entries (or channel both instead of two), or a '
            f'lower sample_rate')


def check_saturation(faults: tuple[Fault, ...], settings: TransducerSettings) -> None:
    """``ParameterError`` if a ``saturate`` fault, or a ``wire_break`` without a value, would
    read a range bound of its channel left at its default (+-1e12 Pa, "no range"): a
    saturating sensor reads the end of its range, so it needs one.
    """
    for f in faults:
        if f.kind == 'saturate':
            field = 'range_min' if f.value < 0 else 'range_max'
            other = '' if f.value < 0 else ' (or give value < 0 to read sensor_range_min)'
        elif f.kind == 'wire_break' and math.isnan(f.value):
            field, other = 'range_min', ' (or give the value it reads)'
        else:
            continue
        for c in f.channels:
            bound = getattr(settings.channel(c), field)
            if abs(bound) >= NO_RANGE:
                ch = ('p1', 'p2')[c]
                own = field in dict(settings.p1 if c == 0 else settings.p2)
                name = f'sensor_{ch}_{field}' if own else f'sensor_{field}'
                raise ParameterError(
                    f'parameter faults: entry {f.index} ({f.kind}) reads {name}, which is not '
                    f'set ({bound:g} Pa, no range) on {ch}: set {name} to the transducer\'s '
                    f'range' + ('' if own else f' (sensor_{ch}_{field} for {ch} alone)') + other)


#: A range bound at or beyond this (Pa) is "no range" (the table's default).
NO_RANGE = 1e12


def _entry(index: int, item: Any) -> tuple[Fault, bool]:
    where = f'parameter faults: entry {index}'

    def bad(field: str, value: Any, allowed: str) -> ParameterError:
        return ParameterError(f'{where}: field {field!r}: invalid value {_short(value)}; '
                              f'valid: {allowed}')

    def given(field: str) -> bool:
        return item.get(field) is not None

    def refuse_unless(ok: bool, field: str, allowed: str) -> None:
        if given(field) and not ok:
            raise bad(field, item[field], allowed)

    def missing(field: str, what: str) -> ParameterError:
        return ParameterError(f'{where} ({kind}): field {field!r} is missing; {what}')

    if not isinstance(item, dict):
        raise ParameterError(f'{where}: expected a mapping such as {{channel: p1, kind: '
                             f'stuck}}, got {_short(item)}')
    unknown = [k for k in item if k not in FIELDS]
    if unknown:
        raise ParameterError(f'{where}: unknown field {_short(unknown[0])}; fields: '
                             f'{", ".join(FIELDS)}')
    if 'kind' not in item:
        raise ParameterError(f'{where}: field \'kind\' is missing; one of '
                             f'{", ".join(KINDS)}')
    kind = item['kind']
    if not isinstance(kind, str) or kind not in KINDS:
        raise bad('kind', kind, 'one of ' + ', '.join(KINDS))
    if kind in MESSAGE_KINDS:
        channel = item.get('channel', 'both')
        if channel != 'both':
            raise bad('channel', channel, f"'both' or omitted ({kind} acts on whole messages)")
    else:
        allowed = CLOCK_CHANNELS if kind in CLOCK_KINDS else CHANNELS
        if 'channel' not in item:
            raise missing('channel', 'one of ' + ', '.join(allowed))
        channel = item['channel']
        if not isinstance(channel, str) or channel not in allowed:
            raise bad('channel', channel, 'one of ' + ', '.join(allowed))
    channels = {'p1': (0,), 'p2': (1,), 't': (0,), 'angle': (1,), 'both': (0, 1)}[channel]

    def number(field: str, default: float, low: float, high: float, low_open: bool = False,
               high_open: bool = False) -> float:
        value = item.get(field, default)
        if value is None and field in item:
            value = default
        if isinstance(value, str) and len(value) <= MAX_FIELD_TEXT:
            try:  # YAML 1.1 reads 1e5 (no dot) as a string
                value = float(value)
            except ValueError:
                pass
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if ok:
            value = float(value)
            ok = (math.isfinite(value) and low <= value <= high and
                  not (low_open and value == low) and not (high_open and value == high))
        if not ok:
            lo, hi = '(' if low_open else '[', ')' if high_open else ']'
            raise bad(field, item.get(field), f'a number in {lo}{low:g}, {high:g}{hi}')
        return value

    name = item.get('name')
    if name is not None and not (isinstance(name, str) and 0 < len(name) <= MAX_FIELD_TEXT
                                 and set(name) <= NAME_CHARACTERS):
        raise bad('name', name, f'a name of 1 to {MAX_FIELD_TEXT} letters, digits, _ . -')
    start = number('start', 0.0, 0.0, MAX_TIME) if given('start') else None
    duration = number('duration', math.inf, 0.0, MAX_TIME, low_open=True) \
        if given('duration') else math.inf
    if kind in _NO_VALUE and given('value'):
        raise bad('value', item['value'], f'omitted ({kind} takes no value)')
    if kind in _NEEDS_VALUE and not given('value'):
        raise missing('value', f'{kind} needs ' + _VALUE_TEXT[kind])
    if kind in ('noise', 'noise_drift'):
        value = number('value', 0.0, 0.0, MAX_VALUE)
    elif kind == 'delay':
        value = number('value', 0.0, 0.0, MAX_DELAY_S)
    elif kind == 'wire_break' and not given('value'):
        value = math.nan  # reads sensor_range_min
    else:
        value = number('value', 0.0, -MAX_VALUE, MAX_VALUE)

    # when: a trigger, then an on/off pattern within the window
    trigger = item.get('trigger')
    if trigger is not None and (not isinstance(trigger, str) or trigger not in TRIGGERS):
        raise bad('trigger', trigger, 'one of ' + ', '.join(TRIGGERS))
    for field in ('above', 'below'):
        refuse_unless(trigger in LEVEL_TRIGGERS, field,
                      'omitted (only with trigger: ' + ', '.join(LEVEL_TRIGGERS) + ')')
    above = below = None
    if trigger in LEVEL_TRIGGERS:
        if given('above') == given('below'):
            raise ParameterError(f'{where} ({kind}): trigger {trigger} needs one of the fields '
                                 f'\'above\' or \'below\' (the level it fires on)')
        low, high, unit = {'angle': (0.0, 2 * math.pi, 'rad'), 'mesh': (0.0, MAX_TIME, '')}.get(
            trigger, (-MAX_VALUE, MAX_VALUE, 'Pa'))
        if trigger == 'mesh':
            refuse_unless(False, 'below', 'omitted (the mesh count only grows: use above)')
        if given('above'):
            above = number('above', 0.0, low, high, high_open=trigger == 'angle')
        else:
            below = number('below', 0.0, low, high, high_open=trigger == 'angle')
    period = duty = length = None
    if given('period') or given('duty'):
        if not (given('period') and given('duty')):
            field = 'duty' if given('period') else 'period'
            raise missing(field, 'an on/off fault needs both period (s) and duty (0 < duty < 1)')
        period = number('period', 0.0, MIN_PERIOD, MAX_TIME)
        duty = number('duty', 0.0, 0.0, 1.0, low_open=True, high_open=True)
    if given('length'):
        refuse_unless(False, 'period', 'omitted with length (random bursts have no period)')
        refuse_unless(kind != 'spike', 'length',
                      'omitted for spike (its rate is the rate of the spikes)')
        length = number('length', 0.0, 0.0, MAX_TIME, low_open=True)
        if not given('rate'):
            raise missing('rate', 'random bursts need a mean rate, bursts per s while off')
        rate = number('rate', 1.0, 0.0, 1e6, low_open=True)
    elif kind == 'spike':
        rate = number('rate', 1.0, 0.0, 1e6, low_open=True)
    else:
        refuse_unless(False, 'rate', 'omitted (only spike, or random bursts with length, take '
                      'a rate)')
        rate = 0.0
    ramp = 0.0
    if given('ramp'):
        refuse_unless(kind in RAMP_KINDS, 'ramp',
                      'omitted (only ' + ', '.join(RAMP_KINDS) + ' take a ramp)')
        ramp = number('ramp', 0.0, 0.0, MAX_TIME, low_open=True)
    at = 0.0 if start is None else start
    fault = Fault(index, kind, channels, at, math.inf if trigger else at + duration, value, rate,
                  name=name or '', duration=duration, trigger=trigger, above=above, below=below,
                  period=period, duty=duty, length=length, ramp=ramp)
    return fault, start is not None


_VALUE_TEXT = {
    'offset': 'an offset in Pa', 'gain': 'a gain factor', 'drift': 'a drift rate in Pa/s',
    'noise': 'a noise level in Pa rms (>= 0)', 'spike': 'a spike height in Pa',
    'noise_drift': 'a growth of the noise in Pa rms per s (>= 0)',
    'gain_step': 'the factor on the sensitivity',
    'delay': f'a delay in s, [0, {MAX_DELAY_S:g}]',
}


#: What each kind does (``pump_node --help``; the docstring's table says the same).
EFFECTS = {
    'stuck': 'holds the reading of the first sample of each on-time (no value)',
    'offset': 'adds value Pa',
    'gain': 'multiplies by value',
    'drift': 'adds value Pa/s times (t - start)',
    'noise': 'adds white noise of value Pa rms',
    'spike': 'adds value Pa at random samples, rate per s on average (default 1)',
    'saturate': 'reads sensor_range_max (sensor_range_min if value < 0); needs that range set',
    'nan': 'reads NaN (no value)',
    'wire_break': 'reads value Pa (omitted: sensor_range_min, which must then be set)',
    'gain_step': 'multiplies the sensitivity by value, the zero offset kept (a damaged diaphragm)',
    'noise_drift': 'adds white noise of value Pa rms per s times (t - start)',
    'freeze': 'holds t and/or angle at their first sample of each on-time (an encoder fault)',
    'dropout': 'no pressure/volume messages: the samples are lost, t continues',
    'delay': f'pressure/volume messages held back by value s (<= {MAX_DELAY_S:g})',
}


def help_text() -> str:
    """The fault list's syntax, kinds and limits, for ``--help``."""
    width = max(map(len, KINDS))
    kinds = '\n'.join(f'  {kind:<{width}}  {EFFECTS[kind]}' for kind in KINDS)
    return (
        'faults (a YAML list, one string parameter; [] clears):\n'
        '  [{name: N, channel: p1|p2|both, kind: KIND, start: s, duration: s, value: V, '
        'rate: 1/s,\n'
        '    trigger: p1|p2|angle|mesh|external, above: L, below: L, period: s, duty: 0..1,\n'
        '    length: s, ramp: s}, ...]\n'
        '  name: unique (default <kind>-<index>); start: stream time t, s (omitted: the first\n'
        '  sample after the list is set); duration: s (omitted: until cleared); acts on\n'
        '  start <= t < start + duration.\n'
        '  trigger (armed from start; then duration from the sample it fires on): p1/p2: the\n'
        '  first sample whose true pressure is above/below L Pa; angle: whose drive angle is\n'
        '  above/below L rad; mesh: after more than L mesh cycles; external: the first sample\n'
        '  of the next message after the bench calls it by name.\n'
        '  period + duty: on for duty x period at the start of each period; rate + length:\n'
        '  random bursts of mean length s, rate per s while off; ramp: value reached over\n'
        f'  ramp s ({", ".join(RAMP_KINDS)}).\n'
        '  dropout and delay act on whole messages (channel omitted or both); freeze on\n'
        '  channel t|angle|both.\n'
        f'kinds:\n{kinds}\n'
        f'limits: {MAX_TEXT} characters, {MAX_ENTRIES} entries, flat mappings; period >= '
        f'{MIN_PERIOD:g} s; the faults together at most {100 * MAX_COST:.0f} % of a core if '
        f'all in force\n')
