"""Benchmark pump_node against a plain rclpy timer publisher of the same traffic.

For each configuration, pump_node is started as ``ros2 run`` would (the installed executable
``.venv/lib/igp_sim/pump_node``, else ``python -m``), and beside it, in the same run and at the
same time, ``benchmarks/plain_publisher.py`` twice, with no physics: a plain rclpy node
publishing the same message sizes and rates from a timer (namespace ``/plain_<name>``), and
the DDS floor, the cheapest rclpy publisher of that traffic (a thread publishing preallocated
serialized messages, ``--mode floor``, namespace ``/floor_<name>``). This process subscribes to
both (raw CDR, RELIABLE) and for ``--duration`` s measures:

- CPU of each process from /proc (user + system), % of one core;
- samples expected / received / missing at the subscriber (continuity of ``t``: the samples
  from the first to the last received, on the exact grid k / sample_rate);
- publish period p50/p99/max: intervals between the messages' source timestamps (written by
  the publisher), ms;
- latency p50/p99/max: the middleware's receive timestamp of a message minus the clock time
  of its last sample (``stream_start_s`` from /diagnostics + t; both on the wall clock), ms,
  and the publish delay (source timestamp minus that clock time) (pump_node only).

This process takes the messages by polling the subscriptions (raw CDR), not through an
executor, so that on a loaded machine it keeps up with both publishers.

Then ``--nodes`` pump_nodes (default 8) at the defaults in namespaces /pump0 ... /pump7: each
node's CPU and missing samples, and the total.

    python benchmarks/pump_node.py [--duration 10] [--json] [--nodes 8] [--skip-many]

Goals: at or below the plain publisher in every configuration, at most 5 % of a
core at the defaults, 10 % at 20 kHz / 1 kHz, 30 % at 100 kHz / 1 kHz / 6000 rpm, 0 samples
missing; eight pump_nodes in real time. DDS stays on loopback; ROS_DOMAIN_ID defaults to 90.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from igp_sim.cli.bench_command import stop_process  # noqa: E402
from igp_sim.speed_profile import RPM  # noqa: E402

TICKS = os.sysconf('SC_CLK_TCK')

#: (name, sample_rate Hz, publish_rate Hz, speed rpm)
CONFIGURATIONS = (
    ('defaults', 20_000.0, 100.0, 1500.0),
    ('rate20k_1k', 20_000.0, 1000.0, 3000.0),
    ('rate100k_1k', 100_000.0, 1000.0, 6000.0),
)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid``, s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def pump_command() -> list[str]:
    installed = Path(sys.prefix) / 'lib' / 'igp_sim' / 'pump_node'
    if installed.exists():
        return [str(installed)]
    return [sys.executable, '-m', 'igp_sim.nodes.pump_node']


#: Environment added to pump_node's (``--pump-env``), not to the baselines'.
PUMP_ENV: dict[str, str] = {}
#: Parameters added to pump_node's (``--pump-param``): ``-p`` arguments.
PUMP_PARAMS: list[str] = []


def start(command: list[str], ros_args: list[str],
          extra_env: dict[str, str] | None = None) -> subprocess.Popen:
    return subprocess.Popen([*command, '--ros-args', *ros_args], stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, env={**os.environ, **(extra_env or {})})


class Stream:
    """Raw CDR messages of one ``Float64MultiArray`` topic: t of each sample, arrival times."""

    def __init__(self, node: Any, topic: str, channels: int, n: int) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray

        self.channels, self.n = channels, n
        self.arrivals: list[float] = []  # received by the middleware, wall clock, s
        self.sent: list[float] = []  # written by the publisher, wall clock, s
        self.t_first: list[float] = []
        self.t_last: list[float] = []
        self.samples: list[int] = []
        self.recording = False
        qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        self.sub = node.create_subscription(Float64MultiArray, topic, self._on_message, qos,
                                            raw=True)

    def poll(self) -> None:
        """Take every message waiting (not through an executor: its cost per message would
        make this process, not the publisher, the bottleneck on a loaded machine)."""
        handle = self.sub.handle
        while True:
            with handle:
                taken = handle.take_message(self.sub.msg_type, True)
            if taken is None:
                return
            info = taken[1]
            self._on_message(taken[0], info['source_timestamp'] * 1e-9,
                             info['received_timestamp'] * 1e-9)

    def _on_message(self, data: bytes, sent: float = math.nan,
                    received: float = math.nan) -> None:
        if not self.recording:
            return
        self.sent.append(sent)
        # the doubles are the message's last field: the N x K rows end the buffer
        size = self.n * self.channels
        rows = np.frombuffer(data, dtype='<f8', count=size,
                             offset=len(data) - 8 * size).reshape(self.n, self.channels)
        self.arrivals.append(received)
        self.t_first.append(float(rows[0, 0]))
        self.t_last.append(float(rows[-1, 0]))
        self.samples.append(self.n)

    def figures(self, rate: float, stream_start: float | None) -> dict[str, Any]:
        """Samples expected / received / missing, publish periods and latencies."""
        arrivals = np.array(self.arrivals)
        first, last = np.array(self.t_first), np.array(self.t_last)
        samples = int(sum(self.samples))
        out: dict[str, Any] = {'messages': len(arrivals), 'samples_received': samples}
        if len(arrivals) < 2:
            return {**out, 'samples_expected': math.nan, 'samples_missing': math.nan}
        expected = int(round((last[-1] - first[0]) * rate)) + 1
        # continuity: each message starts one sample after the previous one ended
        gaps = np.round((first[1:] - last[:-1]) * rate).astype(np.int64) - 1
        out.update(samples_expected=expected, samples_missing=expected - samples,
                   gaps=int(np.sum(gaps != 0)))
        periods = np.diff(np.array(self.sent)) * 1e3  # publish period, at the publisher
        out.update(period_ms_p50=float(np.percentile(periods, 50)),
                   period_ms_p99=float(np.percentile(periods, 99)),
                   period_ms_max=float(periods.max()))
        if stream_start is not None:
            latency = (arrivals - (stream_start + last)) * 1e3
            out.update(latency_ms_p50=float(np.percentile(latency, 50)),
                       latency_ms_p99=float(np.percentile(latency, 99)),
                       latency_ms_max=float(latency.max()))
            delay = (np.array(self.sent) - (stream_start + last)) * 1e3
            out.update(publish_delay_ms_p50=float(np.percentile(delay, 50)),
                       publish_delay_ms_p99=float(np.percentile(delay, 99)),
                       publish_delay_ms_max=float(delay.max()))
        return out


class Client:
    """This process's node: the streams and pump_node's diagnostics."""

    def __init__(self, context: Any) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node('pump_node_benchmark', context=context)
        # the streams' node is polled, never spun
        self.raw_node = rclpy.create_node('pump_node_benchmark_streams', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.streams: dict[str, Stream] = {}
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def add(self, topic: str, channels: int, n: int) -> Stream:
        self.streams[topic] = Stream(self.raw_node, topic, channels, n)
        return self.streams[topic]

    def spin_for(self, seconds: float) -> None:
        """Take the streams' messages every 0.5 ms, diagnostics every 50 ms."""
        deadline = time.monotonic() + seconds
        next_spin = 0.0
        while (now := time.monotonic()) < deadline:
            for stream in self.streams.values():
                stream.poll()
            if now >= next_spin:
                self.executor.spin_once(timeout_sec=0.0)
                next_spin = now + 0.05
            time.sleep(0.0005)

    def wait_for(self, predicate: Any, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def close(self) -> None:
        self.executor.shutdown()
        self.raw_node.destroy_node()
        self.node.destroy_node()


def measure(client: Client, procs: dict[str, subprocess.Popen], streams: dict[str, Stream],
            duration: float) -> dict[str, float]:
    """CPU (% of a core) of each process over ``duration`` s of recording the streams."""
    for stream in streams.values():
        stream.recording = True
    cpu0 = {name: cpu_seconds(p.pid) for name, p in procs.items()}
    wall0 = time.monotonic()
    client.spin_for(duration)
    wall = time.monotonic() - wall0
    cpu = {name: 100.0 * (cpu_seconds(p.pid) - cpu0[name]) / wall for name, p in procs.items()}
    for stream in streams.values():
        stream.recording = False
    return cpu


def run_configuration(client: Client, name: str, rate: float, publish_rate: float, rpm: float,
                      duration: float, volume: bool = False) -> dict[str, Any]:
    """pump_node and the plain publisher side by side at one configuration."""
    rates = ['-p', f'sample_rate:={rate!r}', '-p', f'publish_rate:={publish_rate!r}']
    n = round(rate / publish_rate)
    spaces = {'pump_node': name, 'plain': f'plain_{name}', 'floor': f'floor_{name}'}
    streams = {who: client.add(f'/{space}/pressure', 4, n) for who, space in spaces.items()}
    if volume:  # subscribed as a recorder would (not counted); every publisher alike
        for space in spaces.values():
            client.add(f'/{space}/volume', 5, n)
    pump = start(pump_command(), [*rates, '-p', f'speed:={rpm * RPM!r}', *PUMP_PARAMS, '-r',
                                  f'__ns:=/{name}'], PUMP_ENV)
    baselines = {who: start([sys.executable, str(ROOT / 'benchmarks' / 'plain_publisher.py'),
                             '--sample-rate', repr(rate), '--publish-rate', repr(publish_rate),
                             '--mode', 'timer' if who == 'plain' else 'floor'],
                            ['-r', f'__ns:=/{spaces[who]}'])
                 for who in ('plain', 'floor')}
    procs = {'pump_node': pump, **baselines}
    try:
        if not client.wait_for(lambda: all(s.sub.get_publisher_count() for s in
                                           streams.values()) and
                               f'/{name}/pump_node' in client.diagnostics, 90):
            raise RuntimeError(f'{name}: the nodes did not come up within 90 s')
        client.spin_for(2.0)  # settle
        cpu = measure(client, procs, streams, duration)
        client.spin_for(0.3)
        diag = client.diagnostics.get(f'/{name}/pump_node', {})
    finally:
        codes = {who: stop_process(p) for who, p in procs.items()}
    start_s = float(diag.get('stream_start_s', 'nan'))
    result: dict[str, Any] = {'configuration': name, 'sample_rate_hz': rate,
                              'publish_rate_hz': publish_rate, 'rpm': rpm,
                              'duration_s': duration}
    for who in procs:
        figures = streams[who].figures(rate, start_s if who == 'pump_node' else None)
        result[who] = {'cpu_percent': cpu[who], 'exit_code': codes[who], **figures}
    result['pump_node']['diagnostics'] = {k: diag.get(k) for k in (
        'real_time_factor', 'lag_s', 'cpu_percent', 'solver_speed_x_realtime', 'samples_skipped')}
    return result


def run_many(client: Client, count: int, duration: float) -> dict[str, Any]:
    """``count`` pump_nodes at the defaults, in namespaces /pump0 ...; CPU and missing."""
    procs = {f'pump{i}': start(pump_command(), [*PUMP_PARAMS, '-r', f'__ns:=/pump{i}'],
                               PUMP_ENV)
             for i in range(count)}
    streams = {name: client.add(f'/{name}/pressure', 4, 200) for name in procs}
    try:
        if not client.wait_for(lambda: all(f'/{name}/pump_node' in client.diagnostics
                                           for name in procs), 180):
            raise RuntimeError(f'{count} pump_nodes did not come up within 180 s')
        client.spin_for(2.0)
        cpu = measure(client, procs, streams, duration)
        client.spin_for(0.3)
        lags = {name: float(client.diagnostics[f'/{name}/pump_node'].get('lag_s', 'nan'))
                for name in procs}
    finally:
        codes = {name: stop_process(p) for name, p in procs.items()}
    nodes = {}
    for name in procs:
        figures = streams[name].figures(20_000.0, None)
        nodes[name] = {'cpu_percent': cpu[name], 'lag_s': lags[name],
                       'exit_code': codes[name],
                       **{k: figures.get(k) for k in ('samples_expected', 'samples_received',
                                                       'samples_missing', 'period_ms_p99')}}
    return {'nodes': count, 'duration_s': duration,
            'cpu_percent_total': sum(cpu.values()),
            'cpu_percent_max': max(cpu.values()),
            'samples_missing_total': sum(n['samples_missing'] for n in nodes.values()),
            'lag_s_max': max(lags.values()), 'per_node': nodes}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=10.0, help='seconds per measurement')
    parser.add_argument('--nodes', type=int, default=8, help='pump_nodes in the many-node case')
    parser.add_argument('--configurations', nargs='+', default=[c[0] for c in CONFIGURATIONS],
                        choices=[c[0] for c in CONFIGURATIONS])
    parser.add_argument('--volume', action='store_true',
                        help='subscribe to volume as well (this process must keep up)')
    parser.add_argument('--skip-many', action='store_true', help='no many-node case')
    parser.add_argument('--pump-env', action='append', default=[], metavar='NAME=VALUE',
                        help="pump_node's environment only (A/B trials of a middleware "
                             'setting, say); repeatable')
    parser.add_argument('--pump-param', action='append', default=[], metavar='NAME:=VALUE',
                        help="a parameter of every pump_node (compiled_loop:=false, say); "
                             'repeatable')
    parser.add_argument('--json', action='store_true', help='print JSON')
    args = parser.parse_args()
    for item in args.pump_param:
        if ':=' not in item:
            parser.error(f'--pump-param {item!r}: expected NAME:=VALUE')
        PUMP_PARAMS.extend(['-p', item])
    for item in args.pump_env:
        name, sep, value = item.partition('=')
        if not sep or not name:
            parser.error(f'--pump-env {item!r}: expected NAME=VALUE')
        PUMP_ENV[name] = value
    os.environ.setdefault('ROS_DOMAIN_ID', '90')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(args=['pump_node_benchmark'], context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    client = Client(context)
    load0 = os.getloadavg()[0]
    try:
        results = [run_configuration(client, *c, args.duration, args.volume)
                   for c in CONFIGURATIONS
                   if c[0] in args.configurations]
        many = None if args.skip_many else run_many(client, args.nodes, args.duration)
    finally:
        client.close()
        context.try_shutdown()
    report = {'cpus': os.cpu_count(), 'load_average_1min': [load0, os.getloadavg()[0]],
              'configurations': results, 'many': many}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f'pump_node vs a plain rclpy timer publisher and the DDS floor, {args.duration:g} s '
          f'each, {os.cpu_count()} CPUs, load average {load0:.1f} -> {os.getloadavg()[0]:.1f}')
    print('configuration      cpu % node / plain / floor   samples expected / received / '
          'missing   period ms p50/p99/max   latency ms p50/p99/max')
    for r in results:
        p, q, f = r['pump_node'], r['plain'], r['floor']
        print(f'{r["configuration"]:<10} {r["rpm"]:5.0f} rpm  {p["cpu_percent"]:6.1f} / '
              f'{q["cpu_percent"]:5.1f} / {f["cpu_percent"]:5.1f}   {p["samples_expected"]:>9} / '
              f'{p["samples_received"]:>9} / {p["samples_missing"]:>4} (plain '
              f'{q["samples_missing"]}, floor {f["samples_missing"]})   '
              f'{p["period_ms_p50"]:.2f}/{p["period_ms_p99"]:.2f}/'
              f'{p["period_ms_max"]:.2f}   {p["latency_ms_p50"]:.2f}/{p["latency_ms_p99"]:.2f}/'
              f'{p["latency_ms_max"]:.2f}')
    if many:
        print(f'{many["nodes"]} pump_nodes at the defaults: {many["cpu_percent_total"]:.1f} % '
              f'of a core in all (max {many["cpu_percent_max"]:.1f} % per node), '
              f'{many["samples_missing_total"]} samples missing, max lag '
              f'{many["lag_s_max"]:.3f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
