"""pressure_controller: a reference PI controller that holds pump_node's outlet pressure.

The stand-in for the drive controller under test on a HIL bench (relative names):

- subscribes ``delivery`` (``std_msgs/Float64MultiArray``, pump_node's ``t, angle, flow,
  torque, outlet_pressure``); the measurement of a control step is the mean outlet pressure
  of the samples received since the step before (the mesh ripple averaged out);
- publishes ``speed`` (``std_msgs/Float64``, rad/s) at ``control_rate`` on the node clock
  (sim time with ``use_sim_time``: the loop then runs in lockstep with /clock), or, with
  ``control_rate`` 0, once per delivery message with dt its stream time (a function of the
  messages alone: the loop repeats bit for bit in lockstep).

The law (``igp_sim.nodes.pi_control.PILaw``): speed = clip(kp e + I, speed_min, speed_max)
with e = setpoint - measurement and the integral kept within the same limits (anti-windup);
until the first measurement, and while none has come for ``measurement_timeout``, the speed is
held. Gains, setpoint, limits and the time-out can be set at run time (the command goes on
without a bump). See docs/drive.md.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Float64MultiArray

from igp_sim.nodes.input_qos import INPUT_QOS
from igp_sim.nodes.node_parameters import NodeParameters
from igp_sim.nodes.pi_control import PILaw, SampleMean, message_dt
from igp_sim.nodes.throttle import WarningThrottle
from igp_sim.parameters import CONTROLLER_PARAMETERS, ParameterError

__all__ = ['PressureController', 'main']

#: The channel of ``delivery`` the controller regulates.
MEASURED = 'outlet_pressure'
#: Shortest interval between two warnings of one kind, s (steady time).
WARN_S = 2.0
#: Parameters fixed at start (read-only): the timer's rate.
READ_ONLY = frozenset(row.name for row in CONTROLLER_PARAMETERS if not row.live)


def check_limits(values: Mapping[str, Any]) -> None:
    """``ParameterError`` unless ``speed_min`` < ``speed_max``."""
    if not values['speed_min'] < values['speed_max']:
        raise ParameterError(
            f'speed_min {values["speed_min"]:g} rad/s must be below speed_max '
            f'{values["speed_max"]:g} rad/s')


class PressureController(Node):
    """Hold the outlet pressure on ``delivery`` at ``setpoint`` by publishing ``speed``."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('pressure_controller', **kwargs)
        self.parameters = NodeParameters(self, CONTROLLER_PARAMETERS, READ_ONLY)
        values = self.parameters.start_values()
        check_limits(values)
        self.values = values
        self.law = PILaw(values['kp'], values['ki'], values['speed_min'], values['speed_max'],
                         output=values['speed_start'])
        self.measurement = SampleMean()
        self._warnings = WarningThrottle(self.get_logger().warning, WARN_S)
        self._last_step: int | None = None  # clock time of the last control step, ns
        self._last_sample: int | None = None  # clock time of the last delivery message, ns
        self.publisher = self.create_publisher(Float64, 'speed', INPUT_QOS)
        self.create_subscription(Float64MultiArray, 'delivery', self.on_delivery,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self._last_t: float | None = None  # t of the last message's last sample (rate 0)
        self.period = 1.0 / values['control_rate'] if values['control_rate'] else None
        if self.period is not None:
            self.create_timer(self.period, self.step)
        self.parameters.listen(self)
        self.get_logger().info(
            f'ready: holding {MEASURED} of {self.resolve_topic_name("delivery")} at '
            f'{values["setpoint"]:g} Pa with speed on {self.publisher.topic_name}, '
            f'{values["control_rate"]:g} steps/s' if self.period else
            'one step per delivery message')

    def on_delivery(self, msg: Float64MultiArray) -> None:
        dims = msg.layout.dim
        labels = dims[1].label.split(',') if len(dims) == 2 else []
        if MEASURED not in labels or dims[0].size * dims[1].size != len(msg.data) or \
                dims[1].size != len(labels):
            self._warnings.warn('layout', f'delivery: ignored a message without a '
                                f'{MEASURED} channel in an N x K layout (labels '
                                f'{[d.label for d in dims][:3]!r}, {len(msg.data)} values)')
            return
        rows = np.frombuffer(msg.data, dtype=np.float64).reshape(dims[0].size, dims[1].size)
        self.measurement.add(rows[:, labels.index(MEASURED)])
        self._last_sample = self.get_clock().now().nanoseconds
        if self.period is None and 't' in labels and len(rows):
            self.step_on_message(rows[:, labels.index('t')])

    def step_on_message(self, t: np.ndarray) -> None:
        """One control step per message (``control_rate`` 0): dt is the stream time since the
        last message's last sample (the message's own span, one sample more, for the first
        message of a stream; held for a single-sample first message).
        """
        dt = message_dt(t, self._last_t)
        self._last_t = float(t[-1])
        measured = self.measurement.take()
        if measured is None or not (dt > 0.0 and np.isfinite(dt)):
            self.publisher.publish(Float64(data=self.law.output))
            return
        self.publisher.publish(Float64(data=self.law.step(self.values['setpoint'] - measured,
                                                          dt)))

    def step(self) -> None:
        """One control step: the PI law on the mean since the last step, published."""
        now = self.get_clock().now().nanoseconds
        dt = self.period if self._last_step is None else \
            min(2.0 * self.period, max(0.0, (now - self._last_step) * 1e-9))
        self._last_step = now
        measured = self.measurement.take()
        if measured is None:
            if self._last_sample is None:
                self._last_sample = now  # (the time-out counts from the first step)
            waited = (now - self._last_sample) * 1e-9
            if waited > self.values['measurement_timeout']:
                self._warnings.warn('stale', f'no {MEASURED} on '
                                    f'{self.resolve_topic_name("delivery")} for {waited:.3g} '
                                    f's: holding speed {self.law.output:g} rad/s')
            self.publisher.publish(Float64(data=self.law.output))
            return
        if dt <= 0.0:  # (the clock stood still: nothing to integrate over)
            return
        self.publisher.publish(Float64(data=self.law.step(self.values['setpoint'] - measured,
                                                          dt)))

    def check(self, changes: Mapping[str, Any]) -> None:
        check_limits({**self.values, **changes})

    def apply(self, changes: Mapping[str, Any]) -> None:
        self.values = {**self.values, **changes}
        v = self.values
        self.law.retune(v['kp'], v['ki'], v['speed_min'], v['speed_max'])


PARAMS_FILE_HEADER = """\
Default parameters of pressure_controller, generated from the table in igp_sim/parameters.py by
  python -c "from igp_sim.nodes.pressure_controller import params_file as f; print(f(), end='')"
(test/test_pressure_controller.py checks that this file equals the table). Use:
  ros2 run igp_sim pressure_controller --ros-args --params-file config/controller.yaml"""


def params_file() -> str:
    """``config/controller.yaml``: every parameter of the node with its default."""
    from igp_sim import ros_params

    return ros_params.params_file_text(CONTROLLER_PARAMETERS, header=PARAMS_FILE_HEADER)


def help_text() -> str:
    """``pressure_controller --help``: usage and the parameter table (from the one table)."""
    from igp_sim import ros_params
    from igp_sim.nodes.runner import usage_text

    return usage_text('pressure_controller', __doc__.split('\n\n')[0],
                      ros_params.text_table(CONTROLLER_PARAMETERS, READ_ONLY))


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (exit 0); a bad parameter exits with 2."""
    from igp_sim.nodes.runner import run_node

    return run_node('pressure_controller', PressureController, args, help_text=help_text)


if __name__ == '__main__':
    sys.exit(main())
