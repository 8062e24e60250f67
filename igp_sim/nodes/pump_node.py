"""pump_node: the trapped-oil pressures of the internal gear pump as a live sensor stream.

A thin ROS 2 adapter over ``igp_sim.core.stream.PressureStream``. Interface (relative names):

- subscribes ``speed`` (rad/s, REP 103), ``inlet_pressure``, ``outlet_pressure`` (Pa gauge),
  ``load_area`` (m^2, the load orifice of ``circuit: orifice``), all ``std_msgs/Float64``;
  until a message arrives the parameters of the same names apply;
- publishes ``pressure`` (channels ``t,angle,p1,p2``), ``volume`` (``t,angle,V1,V2,V``) and
  ``delivery`` (``t,angle,flow,torque,outlet_pressure``; unless ``publish_delivery`` is false)
  as ``std_msgs/Float64MultiArray``, N samples x K channels row-major, NaN where a cell does
  not exist; and ``/diagnostics`` at 1 Hz;
- bench instrument (``igp_sim.nodes.bench_instrument``): p1/p2 on ``pressure`` pass through
  the transducer model and the ``faults`` list; ``pressure_true`` (if
  ``publish_true_pressure``) has the ideal p1/p2; the ``~/reset`` service restarts at t = 0.

Timing: the stream starts at the first reading of the node clock (wall time, or the first
non-zero ``/clock`` with ``use_sim_time``), logged as "stream started at clock t=... s" and
reported as ``stream_start_s`` in diagnostics. The ``t`` channel is simulation time since the
stream's first sample: sample k has ``t = k / sample_rate`` exactly (t = 0 first) and lies at
clock time ``start + t``; a restart (the clock jumped back) starts again from t = 0. Every
message holds exactly N = round(sample_rate / publish_rate) samples and is published as soon
as the clock has passed its last sample. An input (message or parameter) received at clock
time T applies from the first sample after T. The samples are a function of the clock readings
at which inputs arrive, never of when the timer fires: with ``use_sim_time`` the output is
bit-identical for the same sequence of clock ticks and inputs. The runtime (clock, grid,
inputs, production thread, diagnostics) is ``igp_sim.nodes.pump_runtime.PumpRuntime``.
See docs/pump_node.md.
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.node import Node

from igp_sim import ros_params
from igp_sim.nodes import bench_instrument
from igp_sim.nodes.bench_instrument import BenchInstrument
from igp_sim.nodes.node_parameters import NodeParameters
from igp_sim.nodes.pump_runtime import ALL_PARAMETERS as RUNTIME_PARAMETERS
from igp_sim.nodes.pump_runtime import (
    INPUTS,
    PumpRuntime,
    layout,  # noqa: F401 - part of this module's interface
)
from igp_sim.nodes.pump_runtime import READ_ONLY as RUNTIME_READ_ONLY
from igp_sim.parameters import INSTRUMENT_PARAMETERS, MODEL_PARAMETERS

#: Every parameter of the node (runtime and instrument), in table order.
ALL_PARAMETERS = RUNTIME_PARAMETERS + INSTRUMENT_PARAMETERS
READ_ONLY = RUNTIME_READ_ONLY | bench_instrument.READ_ONLY
_MODEL_NAMES = frozenset(p.name for p in MODEL_PARAMETERS)


def build_runtime(node: Node, parameters: NodeParameters | None = None) -> PumpRuntime:
    """The pump runtime on ``node`` with the bench instrument as its message processor, on
    ``parameters`` (default: pump_node's, declared here); ``ParameterError`` listing every bad
    start-up value (before the model is built).
    """
    if parameters is None:
        parameters = NodeParameters(node, ALL_PARAMETERS, READ_ONLY)
    values = parameters.start_values()
    return PumpRuntime(node, BenchInstrument(node, values), parameters)


class PumpNode(Node):
    """Publish the simulated transducer signals p1/p2, cell volumes V1/V2/V and delivery."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('pump_node', **kwargs)
        self.runtime = build_runtime(self)
        self.runtime.start()

    def destroy_node(self) -> None:
        self.runtime.destroy()
        super().destroy_node()


PARAMS_FILE_HEADER = """\
Default parameters of pump_node, generated from the table in igp_sim/parameters.py by
  python -c "from igp_sim.nodes.pump_node import params_file; print(params_file(), end='')"
(test/test_ros_params.py checks that this file equals the table). Use:
  ros2 run igp_sim pump_node --ros-args --params-file config/pump.yaml"""


def params_file() -> str:
    """``config/pump.yaml``: every parameter of the node with its default, ROS params-file form."""
    return ros_params.params_file_text(ALL_PARAMETERS, header=PARAMS_FILE_HEADER)


def parameters_markdown() -> str:
    """The parameter table of docs/pump_node.md."""
    notes = {name: 'yes, like a message on the topic' for name in INPUTS}
    notes.update({name: 'yes, from the next cell birth' for name in _MODEL_NAMES
                  if name not in READ_ONLY and name not in INPUTS})
    return ros_params.markdown_table(ALL_PARAMETERS, READ_ONLY, notes)


def help_text() -> str:
    """``pump_node --help``: usage and the parameter table (from the one table)."""
    from igp_sim.instrument import faults
    from igp_sim.nodes.runner import usage_text

    return usage_text('pump_node', __doc__.split('\n\n')[0],
                      ros_params.text_table(ALL_PARAMETERS, READ_ONLY)) + '\n' + faults.help_text()


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (exit 0); a bad parameter exits with 2."""
    from igp_sim.nodes.dds_profile import use_writer_profile
    from igp_sim.nodes.runner import run_node

    note = use_writer_profile()  # (before rclpy.init: Fast DDS reads it then)

    def make() -> PumpNode:
        node = PumpNode()
        node.get_logger().info(note)
        return node

    return run_node('pump_node', make, args, help_text=help_text)


if __name__ == '__main__':
    sys.exit(main())
