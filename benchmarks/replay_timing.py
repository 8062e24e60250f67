"""Benchmark replay_node's timing: how far received messages stray from the recorded schedule.

A synthetic recording (``pressure`` in pump_node's layout at 100 messages/s and ``speed`` at
10/s, log times on an exact grid) is played by a replay_node process at each of ``--rates``
to a reliable subscriber in this process. Error of message *k*: its receive time (the DDS
reception stamp) minus the first message's, less ``(log_time_k - log_time_0) / rate``.
Figures per rate: messages expected / received, error median / p99 / max, the player's own
"latest ... behind schedule", and the machine's own scheduling stalls over the same time: a
probe thread here sleeps 1 ms at a time and records how late it wakes (on a virtual machine
whose vCPU the host deschedules, every process stalls together, the player included).

    python benchmarks/replay_timing.py [--duration 5] [--rates 1 4] [--runs 3] [--json]

DDS stays on loopback; ROS_DOMAIN_ID defaults to 92.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from igp_sim.recording.reader import McapScanner  # noqa: E402
from igp_sim.recording.synthetic import (  # noqa: E402
    RECORDING_PERIOD_NS,
    write_recording,
)

BEHIND = re.compile(r'latest ([0-9.]+) ms behind schedule')


class StallProbe:
    """A thread that sleeps ``period`` s at a time; ``overshoots()`` is how late it woke, s."""

    def __init__(self, period: float = 0.001) -> None:
        self.period = period
        self._late: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while True:
            due = time.monotonic() + self.period
            if self._stop.wait(self.period):
                return
            self._late.append(time.monotonic() - due)

    def __enter__(self) -> StallProbe:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def overshoots(self) -> np.ndarray:
        return np.asarray(self._late)


def play(context: object, file: Path, expected: int, rate: float) -> dict:
    """One playback at ``rate``: the figures of the module docstring."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64, Float64MultiArray

    node = rclpy.create_node('replay_timing', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    received: list[int] = []  # reception stamps of the pressure messages, ns
    qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    speeds: list[int] = []
    subs = [node.create_subscription(
                Float64MultiArray, '/pressure',
                lambda data, info: received.append(info['received_timestamp']), qos, raw=True),
            node.create_subscription(Float64, '/speed',
                                     lambda data, info: speeds.append(info['received_timestamp']),
                                     qos, raw=True)]
    command = [sys.executable, '-m', 'igp_sim.nodes.replay_node', '--ros-args',
               '-p', f'file:={file}', '-p', f'rate:={rate}']
    player = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, env=os.environ.copy())
    try:
        with StallProbe() as probe:
            deadline = time.monotonic() + 30 + expected * RECORDING_PERIOD_NS / 1e9 / rate
            while player.poll() is None and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
            for _ in range(20):  # what is still in flight
                executor.spin_once(timeout_sec=0.01)
        output = player.communicate(timeout=15)[0]
    finally:
        if player.poll() is None:
            player.kill()
        for sub in subs:
            node.destroy_subscription(sub)
        executor.shutdown()
        node.destroy_node()
    # pressure message k was logged at RECORDING_START_NS + k RECORDING_PERIOD_NS
    stamps = np.array(received, dtype=np.int64)
    log = np.arange(len(stamps)) * RECORDING_PERIOD_NS
    error = ((stamps - stamps[:1]) - log / rate) / 1e6 if len(stamps) else np.zeros(1)
    stalls = probe.overshoots() * 1e3
    behind = BEHIND.search(output)
    return {
        'rate': rate,
        'messages_expected': expected,
        'messages_received': len(received) + len(speeds),
        'error_ms_median': float(np.median(np.abs(error))),
        'error_ms_p99': float(np.percentile(np.abs(error), 99)),
        'error_ms_max': float(np.max(np.abs(error))),
        'player_behind_ms': float(behind.group(1)) if behind else None,
        'machine_stall_ms_p99': float(np.percentile(stalls, 99)) if stalls.size else None,
        'machine_stall_ms_max': float(stalls.max()) if stalls.size else None,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=5.0, help='recording length, s')
    parser.add_argument('--rates', type=float, nargs='+', default=[1.0, 4.0])
    parser.add_argument('--runs', type=int, default=3, help='playbacks per rate')
    parser.add_argument('--json', action='store_true', help='print the figures as JSON')
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', '92')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['PYTHONPATH'] = os.pathsep.join(
        p for p in (str(REPO), os.environ.get('PYTHONPATH', '')) if p)

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(args=['replay_timing'], context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        with tempfile.TemporaryDirectory() as folder:
            file = write_recording(Path(folder) / 'timing.mcap', args.duration)
            expected = sum(1 for _ in McapScanner(file).messages())
            results = [play(context, file, expected, rate)
                       for rate in args.rates for _ in range(args.runs)]
    finally:
        context.try_shutdown()
    if args.json:
        print(json.dumps({'duration_s': args.duration, 'runs': results}, indent=2))
        return 0
    print(f'replay_node timing, {args.duration:g} s recorded at 100 + 10 messages/s, '
          f'{os.cpu_count()} CPUs')
    print(' rate   messages expected / received   error ms median / p99 / max   '
          'player behind ms   machine stall ms p99 / max')
    for r in results:
        print(f'{r["rate"]:5g}   {r["messages_expected"]:>8} / {r["messages_received"]:<8}'
              f'           {r["error_ms_median"]:6.2f} / {r["error_ms_p99"]:5.2f} / '
              f'{r["error_ms_max"]:5.2f}        {r["player_behind_ms"] or float("nan"):8.2f}'
              f'          {r["machine_stall_ms_p99"]:5.2f} / {r["machine_stall_ms_max"]:5.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
