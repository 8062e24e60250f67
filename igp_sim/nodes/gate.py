"""The pump node's checks on what a client sends, without ROS: parameters and input messages.

``ParameterGate`` holds the values in force of the node's parameters (the rows of the one
table, ``igp_sim.parameters``) and checks a set of changes as a whole before any of it is
applied: each value against its row (type and range), then the checks across values that no
row can state alone:

- a negative ``speed`` needs ``allow_reverse`` (and ``allow_reverse`` cannot be turned off
  while the speed is negative);
- the transducer settings together (``sensor_range_min`` below ``sensor_range_max``);
- the ``faults`` list: its syntax and limits (``igp_sim.instrument.faults``), a ``saturate``
  fault only with a range to saturate at, and a processing cost that keeps the stream in real
  time at the node's sample and message rates;
- ``hardware_id`` no longer than ``MAX_ID`` characters.

``problems(values)`` lists every problem of a whole set of values (a node's start-up values:
the user sees all of them in one message, not the first only); ``check(changes)`` raises
``ParameterError`` naming the first problem of a change, ``commit(changes)`` takes accepted
changes in. A refusal quotes at most a short piece of the value sent.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from igp_sim.instrument.faults import check_cost, check_saturation, parse_faults
from igp_sim.instrument.transducer import TransducerSettings
from igp_sim.parameters import ParameterError, spec, validate_value

__all__ = ['MAX_ID', 'ParameterGate', 'samples_per_message']

#: Longest ``hardware_id``, characters (it goes out in every /diagnostics status).
MAX_ID = 256


def samples_per_message(sample_rate: float, publish_rate: float) -> int:
    """N: the samples of each message, ``round(sample_rate / publish_rate)``, at least 1."""
    return max(1, round(sample_rate / publish_rate))


def check_speed(value: Any, allow_reverse: bool) -> float:
    """``value`` as a valid speed, rad/s; the refusal quotes the range that applies."""
    if allow_reverse:
        return validate_value('speed', value)
    row = spec('speed')
    try:
        number = validate_value('speed', value)
    except ParameterError as exc:
        raise ParameterError(str(exc).replace(row.range_text, f'[0, {row.high:g}]') +
                             ' (negative only with allow_reverse true)') from None
    if number < 0:
        raise ParameterError(
            f'speed {number!r} rad/s is negative (reverse rotation); valid: '
            f'[0, {row.high:g}] rad/s unless allow_reverse is true')
    return number


class ParameterGate:
    """The values in force and the checks a change must pass (see the module docstring).

    ``values`` holds every parameter the checks read that the node has (rows it does not
    have are not checked across: a runtime without the bench instrument has no ``faults``).
    """

    def __init__(self, values: Mapping[str, Any]) -> None:
        self.values = dict(values)

    def input(self, name: str, value: Any) -> float:
        """An input message's value (``speed``, ``inlet_pressure``, ``outlet_pressure``),
        checked as the parameter of the same name; ``ParameterError`` if refused.
        """
        if name == 'speed':
            return check_speed(value, self.values.get('allow_reverse', False))
        return validate_value(name, value)

    def check(self, changes: Mapping[str, Any]) -> dict[str, Any]:
        """The validated (coerced) ``changes``; ``ParameterError`` naming the first problem
        of the values in force with the changes applied.
        """
        changed = {name: validate_value(name, value) for name, value in changes.items()}
        merged = {**self.values, **changed}
        for problem in self._across(merged, changed):
            raise ParameterError(problem)
        return changed

    def commit(self, changes: Mapping[str, Any]) -> None:
        """Take checked ``changes`` in (they are the values in force from now)."""
        self.values.update(changes)

    def problems(self, values: Mapping[str, Any] | None = None) -> list[str]:
        """Every problem of a whole set of ``values`` (default: those in force)."""
        values = dict(self.values if values is None else values)
        out = []
        for name in list(values):
            try:
                values[name] = validate_value(name, values[name])
            except ParameterError as exc:
                out.append(str(exc))
                del values[name]
        return out + list(self._across(values, values))

    def _across(self, values: Mapping[str, Any], changed: Iterable[str]) -> Iterable[str]:
        """The problems across ``values`` that a change of ``changed`` may cause."""
        changed = frozenset(changed)
        if changed & {'speed', 'allow_reverse'} and 'speed' in values:
            try:
                check_speed(values['speed'], values.get('allow_reverse', False))
            except ParameterError as exc:
                if 'speed' in changed:
                    yield str(exc)
                else:
                    yield (f'cannot set allow_reverse false while the speed is '
                           f'{values["speed"]:g} rad/s; set a speed >= 0 first')
        if 'hardware_id' in changed and len(values.get('hardware_id', '')) > MAX_ID:
            yield (f'parameter \'hardware_id\': {len(values["hardware_id"])} characters, '
                   f'more than the {MAX_ID} allowed')
        sensor = any(name.startswith('sensor_') for name in changed)
        settings = None
        if sensor or 'faults' in changed:
            try:
                settings = TransducerSettings.from_parameters(values)
            except ParameterError as exc:
                if sensor:
                    yield str(exc)
        if 'faults' in values and (sensor or changed & {'faults', 'sample_rate',
                                                        'publish_rate'}):
            try:
                faults = parse_faults(values['faults'])
                if settings is not None:
                    check_saturation(faults, settings)
                if 'sample_rate' in values and 'publish_rate' in values:
                    rate = values['sample_rate']
                    n = samples_per_message(rate, values['publish_rate'])
                    check_cost(faults, rate, rate / n)
            except ParameterError as exc:
                yield str(exc)
