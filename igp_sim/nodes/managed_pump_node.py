"""managed_pump_node: pump_node as a managed (lifecycle) node, for sequenced bench start-up.

Same parameters, topics and services as ``pump_node`` (node name ``pump_node`` by default, so a
bench addresses either the same way), driven by the lifecycle transitions
(``ros2 lifecycle set /pump_node configure`` ...):

- ``configure``: declares the parameters, builds the pump model and compiles the integrator,
  creates the topics and ``~/reset``; nothing is published yet (a bad parameter fails the
  transition with the reason in the log, and the node stays unconfigured);
- ``activate``: starts the stream at t = 0 on the node clock, and /diagnostics at 1 Hz;
- ``deactivate``: stops publishing (the message in production is finished first);
- ``cleanup`` / ``shutdown``: release the stream, topics, service and timers (parameters keep
  their values for the next ``configure``).
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from igp_sim.nodes.pump_node import ALL_PARAMETERS, READ_ONLY, build_runtime
from igp_sim.nodes.pump_runtime import PumpRuntime
from igp_sim.parameters import ParameterError


class ManagedPumpNode(LifecycleNode):
    """pump_node's runtime, created on configure and started on activate."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('pump_node', **kwargs)
        self.runtime: PumpRuntime | None = None
        self.get_logger().info('unconfigured: waiting for the configure transition')

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.runtime = build_runtime(self)
        except ParameterError as exc:
            self.get_logger().error(f'configure failed: {exc}')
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
            runtime.processor.release()

    def destroy_node(self) -> None:
        self._release()
        super().destroy_node()


def help_text() -> str:
    """``managed_pump_node --help``: usage and the parameter table."""
    from igp_sim import ros_params
    from igp_sim.nodes.runner import usage_text

    return usage_text('managed_pump_node', __doc__.split('\n\n')[0],
                      ros_params.text_table(ALL_PARAMETERS, READ_ONLY))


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
