"""A node's rows of the parameter table on ROS: declared at once, guarded, handed on.

``NodeParameters(node, rows, read_only)`` declares every row on the node at construction,
whatever the overrides (a bad override is declared with its default and kept as a problem, so
that it can be set right: a managed node whose configure failed is fixed by a parameter set,
not a restart), and guards every later set with a ``ParameterGate`` and the checks of its
listeners (the runtime, the bench instrument) before any of it is taken. Accepted changes go
to the gate and then to every listener's ``apply``. ``start_values()`` is the whole set of
values to start with, or ``ParameterError`` listing every problem at once.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, Protocol

from rcl_interfaces.msg import SetParametersResult

from igp_sim import ros_params
from igp_sim.nodes.gate import ParameterGate
from igp_sim.nodes.node_config import warn_unknown_arguments
from igp_sim.parameters import ParameterError, ParameterSpec

__all__ = ['NodeParameters', 'ParameterListener']


class ParameterListener(Protocol):
    """An owner of some of the parameters: refuses what it cannot take, applies the rest."""

    def check(self, changes: Mapping[str, Any]) -> None: ...

    def apply(self, changes: Mapping[str, Any]) -> None: ...


class NodeParameters:
    """The declared parameters of one node (see the module docstring)."""

    def __init__(self, node: Any, rows: Iterable[ParameterSpec],
                 read_only: Iterable[str] = ()) -> None:
        self.node = node
        self.rows = tuple(rows)
        self.names = frozenset(row.name for row in self.rows)
        #: the rows fixed at start (``live=False``): refused while a pump runs on them, read-only
        #: in their descriptors where ``read_only`` says so (pump_node), settable between runs
        #: otherwise (a managed node after cleanup)
        self.fixed = frozenset(row.name for row in self.rows if not row.live)
        values, self._problems = ros_params.declare_all(node, self.rows, read_only)
        self.gate = ParameterGate(values)
        self._listeners: list[ParameterListener] = []
        warn_unknown_arguments(node, self.rows)  # a mistyped -p name is ignored by rclpy
        # (after declaring: rclpy calls these callbacks for the declarations too)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._on_post_set)

    @property
    def values(self) -> dict[str, Any]:
        """The values in force."""
        return dict(self.gate.values)

    def start_values(self) -> dict[str, Any]:
        """The values to start with; ``ParameterError`` listing every problem (overrides that
        were not taken, and problems across values).
        """
        problems = list(self._problems.values())
        problems += [p for p in self.gate.problems() if p not in problems]
        if problems:
            raise ParameterError('; '.join(problems))
        return self.values

    def listen(self, listener: ParameterListener) -> None:
        self._listeners.append(listener)

    def unlisten(self, listener: ParameterListener) -> None:
        if listener in self._listeners:
            self._listeners.remove(listener)

    def _changes(self, parameters: list[Any]) -> dict[str, Any]:
        return {p.name: p.value for p in parameters if p.name in self.names}

    def _on_set(self, parameters: list[Any]) -> SetParametersResult:
        try:
            changes = self.gate.check(self._changes(parameters))
            for listener in tuple(self._listeners):
                listener.check(changes)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_post_set(self, parameters: list[Any]) -> None:
        changes = ros_params.validate_changes(parameters, self.names)
        if not changes:
            return
        self.gate.commit(changes)
        for name in changes:
            self._problems.pop(name, None)
        for listener in tuple(self._listeners):
            listener.apply(changes)
