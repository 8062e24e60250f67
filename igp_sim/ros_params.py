"""Adapter from the parameter table (``igp_sim.parameters``) to ROS 2 parameters.

The one place that turns ``ParameterSpec`` rows into ``ParameterDescriptor``s, declares them on
a node, validates values set at run time, and writes the table as a ROS params file or a
Markdown table. Nodes pass the rows they use and which of them are read-only.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

from igp_sim.parameters import ParameterError, ParameterSpec, validate_value

__all__ = [
    'as_double',
    'declare_all',
    'declare_parameters',
    'descriptor',
    'fixed_descriptor',
    'markdown_table',
    'params_file_text',
    'descriptors_text',
    'text_table',
    'ros_type',
    'validate_changes',
    'yaml_scalar',
]

_TYPES = {
    float: ParameterType.PARAMETER_DOUBLE,
    int: ParameterType.PARAMETER_INTEGER,
    str: ParameterType.PARAMETER_STRING,
    bool: ParameterType.PARAMETER_BOOL,
}
_TYPE_NAMES = {float: 'a number (e.g. 300, 1.5 or 5e6)', int: 'an integer',
               str: 'a string', bool: 'true or false'}


def ros_type(row: ParameterSpec) -> int:
    """The ``rcl_interfaces/ParameterType`` of a table row."""
    return _TYPES[row.kind]


def default_value(row: ParameterSpec) -> Any:
    """The row's default coerced to its kind (a float row's default is always a float)."""
    return row.kind(row.default)


def descriptor(row: ParameterSpec, read_only: bool = False) -> ParameterDescriptor:
    """ROS descriptor of a table row: type, description with unit, range, read-only flag.

    ROS ranges are inclusive; an open bound (e.g. ``(0, 1]``) is stated in
    ``additional_constraints`` and enforced by ``validate_changes``.
    """
    unit = f' [{row.unit}]' if row.unit not in ('', '-') else ''
    desc = ParameterDescriptor(
        name=row.name, type=ros_type(row), description=f'{row.description}{unit}',
        additional_constraints=f'valid: {row.range_text}' +
        (f' {row.unit}' if row.unit not in ('', '-') and row.choices is None else ''),
        read_only=read_only)
    if row.kind is float and (row.low is not None or row.high is not None) and not row.inherits:
        # (a row that may be NaN, "not set", states its range in the constraints only)
        desc.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if row.low is None else float(row.low),
            to_value=math.inf if row.high is None else float(row.high), step=0.0)]
    elif row.kind is int:
        values = row.choices
        if values is not None and list(values) == list(range(min(values), max(values) + 1)):
            desc.integer_range = [IntegerRange(from_value=min(values), to_value=max(values),
                                               step=1)]
        elif values is None and row.low is not None and row.high is not None:
            desc.integer_range = [IntegerRange(from_value=int(row.low), to_value=int(row.high),
                                               step=1)]
    return desc


def fixed_descriptor(description: str, low: float | None = None, high: float | None = None,
                     integer: bool = False, constraints: str = '') -> ParameterDescriptor:
    """Read-only descriptor for a node's own start-up parameter (recorder, replay): the
    description, an inclusive range if both bounds are given, extra constraints text.
    """
    desc = ParameterDescriptor(description=description, additional_constraints=constraints,
                               read_only=True)
    if integer and low is not None and high is not None:
        desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    elif low is not None and high is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                        to_value=float(high), step=0.0)]
    return desc


def as_double(param: Any) -> Any:
    """An rclpy ``Parameter`` holding an integer or a numeric string (``300``, ``'5e6'``, what
    ``ros2 param set`` and ``-p name:=300`` send) as the same value of type DOUBLE; any other
    parameter unchanged (a non-numeric string is then refused by its type).
    """
    from rclpy.parameter import Parameter

    if param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    if param.type_ == Parameter.Type.STRING:
        try:
            return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
        except ValueError:
            return param
    return param


def declare_parameters(node: Any, rows: Iterable[ParameterSpec],
                       read_only: Iterable[str] = ()) -> dict[str, Any]:
    """Declare ``rows`` on ``node`` with defaults and descriptors; return validated values.

    Raises ``ParameterError`` listing every override that has the wrong type or is out of
    range (``declare_all`` declares them all the same and returns the problems instead).
    """
    values, errors = declare_all(node, rows, read_only)
    if errors:
        raise ParameterError('; '.join(errors.values()))
    return values


def declare_all(node: Any, rows: Iterable[ParameterSpec], read_only: Iterable[str] = ()
                ) -> tuple[dict[str, Any], dict[str, str]]:
    """Declare every row on ``node``, whatever the overrides; ``(values, problems)``.

    Values come from overrides (``-p``, ``--params-file``) where given; a parameter already
    declared (a managed node configured again) keeps its current value. Integers and numeric
    strings are accepted for every floating-point row, at start-up and when set at run time (a
    pre-set-parameters callback converts them; the ranges are checked on the converted value).
    An override of the wrong type or out of range is not taken: the parameter is declared with
    its default (so that it exists and can be set right), and ``problems[name]`` says what was
    wrong; ``values`` then holds the default.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    read_only = frozenset(read_only)
    rows = list(rows)
    doubles = frozenset(row.name for row in rows if row.kind is float)
    # rclpy has no public access to the overrides and calls no pre-set callback on declare
    overrides = getattr(node, '_parameter_overrides', None)
    if isinstance(overrides, dict):
        for name in doubles & overrides.keys():
            overrides[name] = as_double(overrides[name])
    # One pre-set callback per node for every call (rclpy concatenates the lists that several
    # callbacks return, so a second one would pass each parameter twice, one unconverted).
    converted = getattr(node, '_igp_sim_doubles', None)
    if converted is None:
        converted = node._igp_sim_doubles = set()
        node.add_pre_set_parameters_callback(
            lambda params: [as_double(p) if p.name in converted else p for p in params])
    converted |= doubles
    values: dict[str, Any] = {}
    problems: dict[str, str] = {}
    for row in rows:
        desc = descriptor(row, row.name in read_only)
        if node.has_parameter(row.name):  # a managed node configured again: keep the value
            param = node.get_parameter(row.name)
        else:
            try:
                param = node.declare_parameter(row.name, default_value(row), desc)
            except InvalidParameterTypeException as exc:
                problems[row.name] = (f'parameter {row.name!r} must be {_TYPE_NAMES[row.kind]}: '
                                      f'{_cut(exc)}')
            except InvalidParameterValueException as exc:
                problems[row.name] = f'parameter {row.name!r}: {_cut(exc)}; valid: {row.valid_text}'
            if row.name in problems:
                param = node.declare_parameter(row.name, default_value(row), desc,
                                               ignore_override=True)
                values[row.name] = default_value(row)
                continue
        try:
            values[row.name] = validate_value(row.name, param.value)
        except ParameterError as exc:
            problems[row.name] = str(exc)
            values[row.name] = default_value(row)
    return values, problems


def _cut(exc: BaseException, limit: int = 200) -> str:
    """An exception's text, at most ``limit`` characters (rclpy's quote the value sent)."""
    text = ' '.join(str(exc).split())
    return text if len(text) <= limit else text[:limit] + '...'


def validate_changes(parameters: Sequence[Any], names: Iterable[str]) -> dict[str, Any]:
    """Validate rclpy ``Parameter``s set at run time against the table; ``{name: value}``.

    Parameters whose name is not in ``names`` (e.g. ``use_sim_time``) are left out. Raises
    ``ParameterError`` (its text names the value and the valid range) on the first bad one.
    """
    names = frozenset(names)
    return {p.name: validate_value(p.name, p.value) for p in parameters if p.name in names}


def yaml_scalar(value: Any) -> str:
    """YAML text of a value that both PyYAML and the rcl params-file parser read back as the
    same type (a float always has a '.', so ``1e7`` is not read as a string or an int).
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return '.nan'
        if math.isinf(value):
            return '.inf' if value > 0 else '-.inf'
        text = repr(value)
        if 'e' in text and '.' not in text.split('e')[0]:
            mantissa, exponent = text.split('e')
            text = f'{mantissa}.0e{exponent}'
        return text
    return f"'{value}'"


def params_file_text(rows: Iterable[ParameterSpec], node_name: str = '/**',
                     header: str = '') -> str:
    """A ROS 2 params file (``--ros-args --params-file``) with the defaults of ``rows``."""
    lines = [f'# {line}'.rstrip() for line in header.splitlines()]
    lines += [f'{node_name}:', '  ros__parameters:']
    for row in rows:
        unit = f' {row.unit}' if row.unit not in ('', '-') else ''
        lines.append(f'    # {row.description}; valid {row.range_text}{unit}')
        lines.append(f'    {row.name}: {yaml_scalar(default_value(row))}')
    return '\n'.join(lines) + '\n'


def markdown_table(rows: Iterable[ParameterSpec], read_only: Iterable[str] = (),
                   notes: Mapping[str, str] | None = None) -> str:
    """A Markdown table of ``rows``: name, type, unit, default, valid range, run-time change."""
    read_only = frozenset(read_only)
    notes = notes or {}
    out = ['| name | type | unit | default | valid | run-time change | description |',
           '| --- | --- | --- | --- | --- | --- | --- |']
    for row in rows:
        change = 'read-only' if row.name in read_only else notes.get(row.name, 'yes')
        out.append(f'| `{row.name}` | {row.kind.__name__} | {row.unit} | '
                   f'`{yaml_scalar(default_value(row))}` | {row.range_text} | {change} | '
                   f'{row.description} |')
    return '\n'.join(out) + '\n'


def text_table(rows: Iterable[ParameterSpec], read_only: Iterable[str] = ()) -> str:
    """A plain-text table of ``rows`` for ``--help``: name, default, unit, valid range, and
    whether it can change at run time, then the description.
    """
    read_only = frozenset(read_only)
    rows = list(rows)
    width = max(len(row.name) for row in rows)
    out = []
    for row in rows:
        unit = '' if row.unit in ('', '-') else f' {row.unit}'
        fixed = ', read-only' if row.name in read_only else ''
        out.append(f'  {row.name:<{width}}  {yaml_scalar(default_value(row))}{unit} '
                   f'(valid {row.range_text}{fixed}): {row.description}')
    return '\n'.join(out) + '\n'


def descriptors_text(parameters: Mapping[str, tuple[Any, ParameterDescriptor]]) -> str:
    """A plain-text table for ``--help`` of a node's own ``{name: (default, descriptor)}``."""
    width = max(len(name) for name in parameters)
    out = []
    for name, (default, desc) in parameters.items():
        shown = repr(default) if isinstance(default, (str, bool, int, float, list)) else 'unset'
        extra = f' ({desc.additional_constraints})' if desc.additional_constraints else ''
        for r in desc.floating_point_range or desc.integer_range:
            extra += f' (valid [{r.from_value:g}, {r.to_value:g}])'
        fixed = ', read-only' if desc.read_only else ''
        out.append(f'  {name:<{width}}  {shown}{fixed}: {desc.description}{extra}')
    return '\n'.join(out) + '\n'
