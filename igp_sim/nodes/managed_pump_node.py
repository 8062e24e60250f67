"""managed_pump_node: pump_node as a managed (lifecycle) node, for sequenced bench start-up.

Same parameters, topics and services as ``pump_node`` (node name ``pump_node`` by default, so a
bench addresses either the same way), driven by the lifecycle transitions
(``ros2 lifecycle set /pump_node configure`` ...):

- construction: declares every parameter (visible and settable while unconfigured, each set
  checked against the table and the others, as on pump_node);
- ``configure``: checks the parameters as a whole, builds the pump model and compiles the
  integrator, creates the topics and ``~/reset``; nothing is published yet (bad parameters
  fail the transition with every reason in the log, and the node stays unconfigured until
  they are set right and configure is asked again);
- ``activate``: starts the stream at t = 0 on the node clock, and /diagnostics at 1 Hz;
- ``deactivate``: stops publishing (the message in production is finished first);
- ``cleanup`` / ``shutdown``: release the stream, topics, service and timers, and the memory
  of the model (parameters keep their values for the next ``configure``; those fixed while
  configured, such as ``sample_rate`` and the geometry, can be set again).

A transition the current state does not have (``cleanup`` while active, ``activate`` while
unconfigured, an unknown id or label), sent by any client, is refused (``success: false``,
and a warning naming the state and the transitions it has); the node goes on as it was.
"""

from __future__ import annotations

import gc
import sys
from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from igp_sim.nodes.node_parameters import NodeParameters
from igp_sim.nodes.pump_node import ALL_PARAMETERS, READ_ONLY, build_runtime
from igp_sim.nodes.pump_runtime import PumpRuntime
from igp_sim.parameters import ParameterError


class ManagedPumpNode(LifecycleNode):
    """pump_node's runtime, created on configure and started on activate."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('pump_node', **kwargs)
        self.runtime: PumpRuntime | None = None
        # every parameter now, none read-only in its descriptor: those fixed at start are
        # refused by the runtime while configured, and settable again after cleanup
        self.parameters = NodeParameters(self, ALL_PARAMETERS)
        guard_transitions(self)
        self.get_logger().info('unconfigured: waiting for the configure transition')

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.runtime = build_runtime(self, self.parameters)
        except ParameterError as exc:
            self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        except Exception as exc:  # noqa: BLE001 - the node stays up, unconfigured
            self.get_logger().error(f'configure failed: {type(exc).__name__}: {exc}')
            self._release()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.runtime.start()
        self.get_logger().info('active: streaming from t = 0')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.runtime.stop()
        self.get_logger().info('inactive: publishing stopped')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        runtime, self.runtime = self.runtime, None
        if runtime is not None:
            runtime.release()
            del runtime
        gc.collect()  # the runtime and its model (tens of MB) are in reference cycles

    def destroy_node(self) -> None:
        self._release()
        super().destroy_node()


def guard_transitions(node: LifecycleNode) -> None:
    """Refuse, instead of dying of, a ``change_state`` request for a transition that the
    current state does not have.

    rclpy's service callback lets rcl's error ("Transition is not registered") escape into
    the executor, which ends the process; ``ros2 lifecycle set`` checks on the client side,
    but any DDS client can send the request. The wrapped callback answers it with
    ``success: false`` and a warning that names the state and its transitions.
    """
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    service = node._service_change_state
    original = service.callback

    def change_state(request: Any, response: Any) -> Any:
        state_id, label = node._state_machine.current_state
        available = node._state_machine.available_transitions
        asked = request.transition.label or request.transition.id
        if request.transition.label:
            known = any(t[1] == request.transition.label for t in available)
        else:
            known = any(t[0] == request.transition.id for t in available)
        if not known:
            names = ', '.join(f'{t[1]} ({t[0]})' for t in available) or 'none'
            node.get_logger().warning(
                f'change_state: transition {asked!r} is not available in state {label!r}; '
                f'available: {names}', throttle_duration_sec=1.0)
            response.success = False
            return response
        try:
            return original(request, response)
        except _rclpy.RCLError as exc:
            node.get_logger().warning(f'change_state: transition {asked!r} refused: '
                                      f'{" ".join(str(exc).split())[:200]}')
            response.success = False
            return response

    service.callback = change_state


def help_text() -> str:
    """``managed_pump_node --help``: usage and the parameter table."""
    from igp_sim import ros_params
    from igp_sim.instrument import faults
    from igp_sim.nodes.runner import usage_text

    return usage_text('managed_pump_node', __doc__.split('\n\n')[0],
                      ros_params.text_table(ALL_PARAMETERS, READ_ONLY)) + '\n' + faults.help_text()


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (exit 0)."""
    from igp_sim.nodes.dds_profile import use_writer_profile
    from igp_sim.nodes.runner import run_node

    note = use_writer_profile()  # (before rclpy.init: Fast DDS reads it then)

    def make() -> ManagedPumpNode:
        node = ManagedPumpNode()
        node.get_logger().info(note)
        return node

    return run_node('managed_pump_node', make, args, help_text=help_text)


if __name__ == '__main__':
    sys.exit(main())
