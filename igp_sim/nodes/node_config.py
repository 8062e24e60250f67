"""The start-up configuration of recorder_node and replay_node, built from one table each.

Each node lists its parameters once, as ``Setting`` rows: name, default, description and the
valid values. ``declare`` declares them read-only on the node (the ROS descriptor says the
range), checks each value against its row and returns ``{name: value}``; anything a client
gave that the node cannot use is one ``ParameterError`` (the project's one configuration
error type) naming the parameter, the value and what is allowed. The checks are ROS-free
(``Setting.check``) and tested without a node. ``unknown_arguments`` names the ``-p NAME:=``
of the command line that the node does not have (rclpy ignores them without a word).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from typing import Any

from igp_sim.parameters import ParameterError

__all__ = ['Setting', 'declare', 'help_table', 'unknown_arguments', 'warn_unknown_arguments',
           'ParameterError']


@dataclasses.dataclass(frozen=True)
class Setting:
    """One start-up parameter of a node.

    ``kind`` is ``float``, ``int``, ``str``, ``bool`` or ``list`` (of strings; ``default``
    None: unset). ``low``/``high`` bound numbers (inclusive), ``choices`` lists the allowed
    strings.
    """

    name: str
    default: Any
    description: str
    kind: type = str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None

    def descriptor(self) -> Any:
        """The read-only ROS descriptor: description, range or allowed values."""
        from igp_sim.ros_params import fixed_descriptor

        constraints = ', '.join(self.choices[:-1]) + f' or {self.choices[-1]}' \
            if self.choices else ''
        return fixed_descriptor(self.description, self.low, self.high,
                                integer=self.kind is int, constraints=constraints)

    def check(self, value: Any) -> Any:
        """``value`` as the node uses it (an integer of a ``float`` row as a float, an unset
        list as ``[]``); ``ParameterError`` if it is not allowed.
        """
        bad = f'parameter {self.name}: {value!r}'
        if self.kind is list:
            if value is None:
                return []
            if not isinstance(value, (list, tuple)) or not all(isinstance(v, str)
                                                               for v in value):
                raise ParameterError(f'{bad}; expected a list of strings')
            return list(value)
        if self.kind is float:
            if isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if not isinstance(value, float) or not math.isfinite(value):
                raise ParameterError(f'{bad} is not a finite number')
        elif self.kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(f'{bad} is not an integer')
        elif not isinstance(value, self.kind):
            raise ParameterError(f'{bad} is not a {self.kind.__name__}')
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f'{bad}; allowed: {", ".join(self.choices)}')
        if self.low is not None and self.high is not None and not self.low <= value <= self.high:
            raise ParameterError(f'{bad} is outside [{self.low}, {self.high}]')
        return value


def declare(node: Any, table: Sequence[Setting]) -> dict[str, Any]:
    """Declare ``table`` on ``node`` (read-only, overrides from ``-p`` and params files) and
    return the checked values; ``ParameterError`` for the first one the node cannot use.
    """
    from rclpy.parameter import Parameter

    values: dict[str, Any] = {}
    for row in table:
        default = row.default
        if row.kind is list and default is None:
            default = Parameter.Type.STRING_ARRAY
        descriptor = row.descriptor()
        try:
            value = node.declare_parameter(row.name, default, descriptor).value
        except Exception as exc:  # wrong type or outside the descriptor's range
            raise ParameterError(f'parameter {row.name!r}: {exc}; {row.description}') from None
        values[row.name] = row.check(value)
    return values


def help_table(table: Sequence[Setting]) -> str:
    """The ``--help`` table of ``table``."""
    from igp_sim.ros_params import descriptors_text

    return descriptors_text({row.name: (row.default, row.descriptor()) for row in table})


def unknown_arguments(argv: Sequence[str], known: Iterable[str]) -> list[str]:
    """The names given with ``-p``/``--param NAME:=VALUE`` inside ``--ros-args`` that are not
    in ``known`` (a mistyped name that rclpy would ignore silently).
    """
    known = set(known)
    unknown: list[str] = []
    in_ros = False
    args = list(argv)
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--' and in_ros:
            in_ros = False
        elif in_ros and arg in ('-p', '--param') and i + 1 < len(args):
            name = args[i + 1].split(':=', 1)[0]
            if name not in known and name not in unknown:
                unknown.append(name)
    return unknown


def warn_unknown_arguments(node: Any, table: Sequence[Setting],
                           argv: Sequence[str] | None = None) -> list[str]:
    """Log a warning for each ``-p NAME:=`` of the command line (``sys.argv``) that is no
    parameter of ``node``; return those names. Names from params files are not checked: a
    wildcard file (``/**``) serves several nodes, each taking what it knows.
    """
    import sys

    names = [row.name for row in table]
    unknown = [name for name in unknown_arguments(sys.argv if argv is None else argv, names)
               if not node.has_parameter(name)]
    for name in unknown:
        node.get_logger().warning(
            f'-p {name}:=...: {node.get_name()} has no parameter {name!r} (ignored); its '
            f'parameters: {", ".join(names)} (see --help)')
    return unknown
