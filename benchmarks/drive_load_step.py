"""A load step held by pressure_controller in real time: the drive of docs/drive.md, recorded.

Starts pump_node (``circuit: orifice``), pressure_controller and recorder_node as three
processes (what ``launch/drive.launch.py`` starts), lets the loop settle, sends a load step on
``load_area`` (the orifice's area times ``--step``) and records ``delivery``, ``speed``,
``pressure`` and ``load_area`` to ``--output``; then reads the recording back and prints the
outlet pressure before and after the step, its peak, the time it took back into a band of
``--band`` around the setpoint, and the speed and torque before and after.

    python benchmarks/drive_load_step.py --output /tmp/drive.mcap [--step 0.7] [--seconds 4]
    igp-sim plot /tmp/drive.mcap --delivery -o docs/drive_load_step.png

DDS stays on loopback; ROS_DOMAIN_ID defaults to 91.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def start(module: str, *args: str, env: dict[str, str], log: Path) -> subprocess.Popen:
    """``python -m module --ros-args ARGS``, its output in ``log``."""
    with open(log, 'w') as out:
        return subprocess.Popen([sys.executable, '-m', module, '--ros-args', *args], env=env,
                                stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)


def wait_for(proc: subprocess.Popen, log: Path, text: str, timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while text not in log.read_text(errors='replace'):
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f'no {text!r} from {proc.args}:\n{log.read_text()}')
        time.sleep(0.1)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--output', required=True, help='the recording (.mcap)')
    parser.add_argument('--setpoint', type=float, default=1e7, help='Pa (default 1e7)')
    parser.add_argument('--step', type=float, default=0.7,
                        help='the load area after the step, as a fraction of the model default')
    parser.add_argument('--seconds', type=float, default=4.0, help='recorded after the step')
    parser.add_argument('--band', type=float, default=0.02, help='settled: within this share')
    parser.add_argument('--sample-rate', type=float, default=20_000.0)
    parser.add_argument('--publish-rate', type=float, default=100.0)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '91'),
               PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get('PYTHONPATH'))
                                          if p))
    os.environ.update(env)
    import rclpy
    from std_msgs.msg import Float64

    from igp_sim.parameters import spec
    from igp_sim.recording.dataset import delivery_cycles, load_recording
    from igp_sim.recording.delivery import summarize_delivery

    load = spec('load_area').default
    output = Path(args.output)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.unlink(missing_ok=True)
    logs = [output.with_suffix(f'.{name}.log') for name in ('pump', 'controller', 'recorder')]
    procs = [
        start('igp_sim.nodes.pump_node', '-p', 'circuit:=orifice',
              '-p', f'sample_rate:={args.sample_rate}', '-p', f'publish_rate:={args.publish_rate}',
              env=env, log=logs[0]),
        start('igp_sim.nodes.pressure_controller', '-p', f'setpoint:={args.setpoint}', env=env,
              log=logs[1]),
        start('igp_sim.nodes.recorder_node', '-p', f'output:={output}',
              '-p', 'topics:=[delivery, speed, pressure, load_area]', env=env, log=logs[2]),
    ]
    rclpy.init()
    node = rclpy.create_node('drive_load_step')
    try:
        for proc, log in zip(procs, logs):
            wait_for(proc, log, 'ready:')
        publisher = node.create_publisher(Float64, 'load_area', 10)
        deadline = time.monotonic() + 20
        while publisher.get_subscription_count() < 2 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)  # the pump and the recorder
        time.sleep(3.0)  # the loop settles
        stepped_at = time.time()
        publisher.publish(Float64(data=load * args.step))
        time.sleep(args.seconds)
    finally:
        for proc in reversed(procs):  # the recorder first: it finishes its file
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(20)
        node.destroy_node()
        rclpy.shutdown()

    recording = load_recording([output])
    block = recording.delivery
    t, p_out = block.column('t'), block.column('outlet_pressure')
    torque = block.column('torque')
    theta = np.unwrap(block.column('angle'))
    # the step's sample: the load_area message's receive time on the pressure message axis
    step_log = recording.scalars['load_area'].log_time[0]
    ends = np.cumsum(block.message_samples) - 1
    t_step = float(np.interp(step_log, block.message_log_time, t[ends]))
    before = (t > t_step - 1.0) & (t < t_step)
    after = (t > t[-1] - 1.0)
    out_of_band = np.flatnonzero((t >= t_step) &
                                 (np.abs(p_out - args.setpoint) > args.band * args.setpoint))
    settled = float(t[out_of_band[-1]] - t_step) if len(out_of_band) else 0.0

    def speed(mask: np.ndarray) -> float:
        return float(np.polyfit(t[mask], theta[mask], 1)[0])

    summary = summarize_delivery(delivery_cycles(recording))
    result = {
        'output': str(output), 'sample_rate': args.sample_rate, 'setpoint_pa': args.setpoint,
        'load_area_before': load, 'load_area_after': load * args.step,
        'stepped_at_clock_s': stepped_at, 'step_t_s': t_step,
        'outlet_pressure_before_pa': float(p_out[before].mean()),
        'outlet_pressure_peak_pa': float(p_out[t >= t_step].max()),
        'outlet_pressure_after_pa': float(p_out[after].mean()),
        'back_within_band_s': settled, 'band': args.band,
        'speed_before_rad_s': speed(before), 'speed_after_rad_s': speed(after),
        'torque_before_nm': float(torque[before].mean()),
        'torque_after_nm': float(torque[after].mean()),
        'flow_ripple': summary['flow_ripple']['mean'],
        'torque_ripple': summary['torque_ripple']['mean'],
        'lost_messages': recording.lost_messages,
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for key, value in result.items():
            print(f'{key:28s} {value:.6g}' if isinstance(value, float) else f'{key:28s} {value}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
