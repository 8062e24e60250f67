"""Benchmark the bench instrument: the cost of the transducer model and of active faults.

Three configurations at 20 kHz, 200 samples per message (the node's defaults):

- ``ideal``: the defaults (the instrument passes p1/p2 through);
- ``transducer``: 5 kHz second-order response, 20 kPa rms noise, 10 kPa resolution, a
  0 .. 100 MPa range, gain and offset;
- ``transducer+faults``: the same with five faults in force the whole time (offset and
  stuck on p1, drift, noise and spikes on p2).

Offline (``Instrument.process`` on the node's 200-sample chunks of a real stream): ns per
sample and % of one core at 20 kHz. On the node (unless ``--offline-only``): pump_node at
1500 rpm for ``--duration`` s per configuration, CPU % of one core of the whole process (from
/proc), and the real-time factor of what a subscriber received.

    python benchmarks/instrument.py [--duration 10] [--offline-only] [--json]

DDS stays on loopback; ROS_DOMAIN_ID defaults to 71.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from igp_sim.core.stream import PressureStream  # noqa: E402
from igp_sim.instrument import Instrument, TransducerSettings, parse_faults  # noqa: E402
from igp_sim.parameters import ModelParameters  # noqa: E402

RATE = 20_000.0
N = 200
TRANSDUCER = {'sensor_bandwidth': 5000.0, 'sensor_noise': 2e4, 'sensor_resolution': 1e4,
              'sensor_range_min': -1e5, 'sensor_range_max': 1e8, 'sensor_gain': 1.01,
              'sensor_offset': 5e3}
FAULTS = ('[{channel: p1, kind: offset, value: 1e5}, {channel: p1, kind: stuck, start: 0.5}, '
          '{channel: p2, kind: drift, value: 1e5}, {channel: p2, kind: noise, value: 5e4}, '
          '{channel: p2, kind: spike, value: 1e7, rate: 20}]')
CONFIGS = {
    'ideal': ({}, '[]'),
    'transducer': (TRANSDUCER, '[]'),
    'transducer+faults': (TRANSDUCER, FAULTS),
}


def offline(seconds: float = 20.0, repeats: int = 3) -> dict[str, dict[str, float]]:
    """ns per sample of ``Instrument.process`` per configuration (best of ``repeats``)."""
    stream = PressureStream(ModelParameters(), RATE)
    chunk = stream.advance(int(seconds * RATE), 157.08, 0.0, 1e7)
    ideal = np.column_stack([chunk.p1, chunk.p2])
    out = {}
    for name, (sensor, faults) in CONFIGS.items():
        best = np.inf
        for _ in range(repeats):
            instrument = Instrument(TransducerSettings.from_parameters(sensor), RATE,
                                    parse_faults(faults))
            t0 = time.perf_counter()
            for k in range(0, len(ideal), N):
                instrument.process(k, ideal[k:k + N])
                instrument.message_fate(k, N)
            best = min(best, time.perf_counter() - t0)
        ns = best / len(ideal) * 1e9
        out[name] = {'ns_per_sample': ns, 'core_percent_at_20khz': ns * 1e-9 * RATE * 100}
    return out


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid``, s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def on_node(duration: float) -> dict[str, dict[str, float]]:
    """pump_node's CPU (% of a core, whole process) and real-time factor per configuration,
    1500 rpm, recorded by a subscriber for ``duration`` s."""
    os.environ.setdefault('ROS_DOMAIN_ID', '71')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from igp_sim.cli.bench_command import BenchClient, start_pump_node, stop_process

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    out = {}
    try:
        for name, (sensor, faults) in CONFIGS.items():
            extra = [a for k, v in sensor.items() for a in ('-p', f'{k}:={v!r}')]
            extra += ['-p', f"faults:='{faults}'"]
            proc = start_pump_node(extra)
            client = BenchClient(context)
            try:
                client.wait_ready(60.0, proc)
                client.spin_for(1.0)  # settled
                client.chunks.clear()
                cpu0, wall0 = cpu_seconds(proc.pid), time.monotonic()
                client.spin_for(duration)
                cpu1, wall1 = cpu_seconds(proc.pid), time.monotonic()
                samples = sum(len(c) for c in client.chunks)
            finally:
                stop_process(proc)
                client.close()
            out[name] = {'cpu_percent': 100.0 * (cpu1 - cpu0) / (wall1 - wall0),
                         'real_time_factor': samples / RATE / (wall1 - wall0)}
    finally:
        context.try_shutdown()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=10.0,
                        help='seconds of node run per configuration')
    parser.add_argument('--offline-only', action='store_true', help='skip the node runs')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args()
    result = {'offline': offline(), 'sample_rate_hz': RATE, 'samples_per_message': N,
              'cpus': os.cpu_count()}
    if not args.offline_only:
        result['node_1500_rpm'] = on_node(args.duration)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f'bench instrument, {RATE:g} Hz, {N} samples per message, {os.cpu_count()} CPUs')
    print('configuration        offline ns/sample  % core at 20 kHz'
          + ('   node cpu %   RTF' if 'node_1500_rpm' in result else ''))
    for name, r in result['offline'].items():
        line = f'{name:20s} {r["ns_per_sample"]:12.1f} {r["core_percent_at_20khz"]:14.2f}'
        if 'node_1500_rpm' in result:
            n = result['node_1500_rpm'][name]
            line += f' {n["cpu_percent"]:12.1f} {n["real_time_factor"]:7.3f}'
        print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
