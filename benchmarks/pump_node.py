"""Benchmark pump_node: CPU, real-time factor, publish jitter and speed-step latency.

For each speed (rpm) it starts pump_node at the default rates (20 kHz, 100 messages/s), records
``pressure`` for ``--duration`` s from a second node, and steps the speed by +10 % halfway:

- CPU use of the node process (from /proc, user + system), % of one core;
- real-time factor: simulated time received / wall time, and the node's final lag;
- publish-period jitter: p50/p99/max of the message inter-arrival times at the subscriber;
- step latency: from publishing the step to receiving the first sample that reflects it, and
  the sample's own clock time (``stream_start_s`` from diagnostics + its ``t``) minus the
  publish time (both on the wall clock).

    python benchmarks/pump_node.py [--duration 30] [--speeds 1500 3000 6000] [--json]

Goals (issue 3): real time at 3000 rpm on one core; under 50 % of a core at 1500 rpm.
DDS stays on loopback; ROS_DOMAIN_ID defaults to 70.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from igp_sim.cli.bench_command import BenchClient, start_pump_node, stop_process  # noqa: E402
from igp_sim.speed_profile import RPM  # noqa: E402

TICKS = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid``, s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def measure(context: object, rpm: float, duration: float, extra: list[str]) -> dict:
    """One run at ``rpm``: the figures of the module docstring."""
    speed = rpm * RPM
    step_to = 1.1 * speed
    proc = start_pump_node(['-p', f'speed:={speed!r}', *extra])
    client = BenchClient(context)
    try:
        client.wait_ready(60.0, proc)
        cpu0, wall0 = cpu_seconds(proc.pid), time.monotonic()
        step_mono = step_wall = math.nan
        while (now := time.monotonic()) < wall0 + duration:
            if math.isnan(step_mono) and now >= wall0 + duration / 2:
                step_wall, step_mono = time.time(), time.monotonic()
                client.publish_speed(step_to)
            client.executor.spin_once(timeout_sec=0.005)
        cpu1, wall1 = cpu_seconds(proc.pid), time.monotonic()
        client.spin_for(1.0)  # messages still in flight (a lagging node catches up)
        diag = dict(client.diagnostics)
    finally:
        code = stop_process(proc)
        client.close()
    chunks, arrivals = client.chunks, np.array(client.arrivals)
    rows = np.concatenate(chunks)
    rate = float(diag.get('sample_rate_hz', 20000.0))
    w = np.diff(np.unwrap(rows[:, 1])) * rate
    hit = np.flatnonzero(np.abs(w - step_to) < 1e-6 * step_to)
    latency_delivery = latency_sample = math.nan
    if len(hit):
        sample = hit[0] + 1  # w[i] is the interval that ends at sample i + 1
        message = np.searchsorted(np.cumsum([len(c) for c in chunks]), sample, side='right')
        latency_delivery = arrivals[message] - step_mono
        # t is s since the stream start: back to the (wall) clock
        latency_sample = float(diag.get('stream_start_s', 'nan')) + rows[sample, 0] - step_wall
    periods = np.diff(arrivals[arrivals <= wall1]) * 1e3
    in_window = arrivals <= wall1
    n_window = int(sum(len(c) for c, keep in zip(chunks, in_window) if keep))
    return {
        'rpm': rpm, 'duration_s': duration, 'node_exit_code': code,
        'cpu_percent': 100.0 * (cpu1 - cpu0) / (wall1 - wall0),
        'real_time_factor': n_window / rate / (wall1 - wall0),
        'final_lag_s': float(diag.get('lag_s', 'nan')),
        'node_diagnostics': diag.get('message'),
        'messages': len(chunks), 'samples': len(rows),
        'period_ms_p50': float(np.percentile(periods, 50)),
        'period_ms_p99': float(np.percentile(periods, 99)),
        'period_ms_max': float(periods.max()),
        'step_latency_delivery_ms': 1e3 * latency_delivery,
        'step_latency_sample_ms': 1e3 * latency_sample,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=30.0, help='seconds per speed')
    parser.add_argument('--speeds', type=float, nargs='+', default=[1500.0, 3000.0, 6000.0],
                        help='speeds in rpm')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='extra pump_node parameter (repeatable)')
    parser.add_argument('--json', action='store_true', help='print JSON')
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', '70')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    extra = [x for item in args.param for x in ('-p', item)]
    try:
        results = [measure(context, rpm, args.duration, extra) for rpm in args.speeds]
    finally:
        context.try_shutdown()
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(f'pump_node, default rates, {args.duration:g} s per speed, {os.cpu_count()} CPUs')
    print(' rpm   cpu %   RTF   final lag s   period ms p50/p99/max    step latency ms '
          '(delivery / sample)')
    for r in results:
        print(f'{r["rpm"]:5.0f} {r["cpu_percent"]:6.1f} {r["real_time_factor"]:6.3f} '
              f'{r["final_lag_s"]:10.3f}   {r["period_ms_p50"]:6.2f} / {r["period_ms_p99"]:6.2f}'
              f' / {r["period_ms_max"]:6.2f}   {r["step_latency_delivery_ms"]:8.1f} / '
              f'{r["step_latency_sample_ms"]:6.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
