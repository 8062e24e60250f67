"""Benchmark recorder_node: throughput without drops, and CPU use while recording the pump.

1. Throughput: this process publishes ``std_msgs/Float64MultiArray`` messages of 400 doubles
   (3268 B serialized; reliable, keep-last 1000) at each of ``--rates`` for ``--duration`` s
   to a recorder_node process (default parameters); then it waits until every message is
   acknowledged, stops the recorder (SIGINT) and reads the file: each message carries its
   index, so drops, duplicates and reordering show. Figures: messages/s and MB/s of message
   data recorded (over the publishing time), drops, recorder CPU (% of one core, /proc, until
   the last acknowledgement) and peak memory.

   The same is done with a baseline subscriber that only takes the raw messages (no file) to
   separate what DDS loses from what the recorder loses, and with two transports: FastDDS's
   default shared memory (512 KiB segments, 512-deep port queues) and a profile with 32 MiB
   segments and 8192-deep port queues in both processes (``LARGE_SHM_PROFILE``).
2. Pump: pump_node and recorder_node at their defaults for ``--pump-duration`` s: recorder
   CPU, messages and bytes per second, chunks per second, and the memory the recording adds
   per hour: the writer's per-chunk summary table (bytes per chunk measured with tracemalloc,
   times chunks per hour) -- the one part of the recorder that grows with a recording -- and
   its RSS every tenth of the run (the RSS slope means something only over a long run, e.g.
   ``--pump-duration 600``: the allocator and the DDS sample pools grow in steps at first).

    python benchmarks/recorder_throughput.py [--rates 10000 20000 30000] [--json]

Goal: >= 20 000 messages/s of 400 doubles without a drop on 2 cores.
DDS stays on loopback; ROS_DOMAIN_ID defaults to 58.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
os.environ.setdefault('ROS_DOMAIN_ID', '58')
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['PYTHONPATH'] = os.pathsep.join(
    p for p in (str(REPO), os.environ.get('PYTHONPATH', '')) if p)

from mcap.reader import make_reader  # noqa: E402

from igp_sim.recording.cdr import Dimension, encode_float64_multi_array  # noqa: E402
from igp_sim.recording.reader import McapFormatError, McapScanner  # noqa: E402

TICKS = os.sysconf('SC_CLK_TCK')
DOUBLES = 400
TOPIC = '/bench'

#: FastDDS profile with larger shared-memory segments and port queues (docs/recording.md).
LARGE_SHM_PROFILE = '''<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>large_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
      <port_queue_capacity>8192</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="large_shm_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>large_shm</transport_id>
        <transport_id>udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
'''

#: The baseline: take every message raw and only remember its index (no file, no copy).
BASELINE = '''
import struct, sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray
import signal
stop = []
signal.signal(signal.SIGINT, lambda *a: stop.append(1))
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node('baseline_sink')
seen = []
def on_message(data, info):
    seen.append(data)
    with sub.handle:
        while (taken := sub.handle.take_message(sub.msg_type, True)) is not None:
            seen.append(taken[0])
sub = node.create_subscription(Float64MultiArray, sys.argv[1], on_message,
                               QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
                               raw=True)
print('recording ' + sys.argv[1], flush=True)
while not stop:
    rclpy.spin_once(node, timeout_sec=0.1)
with open(sys.argv[2], 'w') as f:
    f.write(' '.join(str(int(struct.unpack_from('<d', d, len(d) - 8)[0])) for d in seen))
'''


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid``, s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def chunk_table_bytes(channels: int = 4, chunks: int = 2000) -> float:
    """Heap bytes the MCAP writer keeps per chunk written (``channels`` channels per chunk)."""
    import tracemalloc

    from igp_sim.recording.writer import McapWriter
    with tempfile.TemporaryDirectory(prefix='chunk-table-') as tmp:
        writer = McapWriter(Path(tmp) / 'table.mcap', compression='')
        schema = writer.add_schema('std_msgs/msg/Float64', 'ros2msg', b'float64 data')
        ids = [writer.add_channel(f'/t{i}', 'cdr', schema) for i in range(channels)]
        tracemalloc.start()
        before = tracemalloc.get_traced_memory()[0]
        for k in range(chunks):
            for channel in ids:
                writer.add_message(channel, k * 1000 + channel, 0, bytes(12), sequence=k)
            writer.flush()
        writer.sync(wait=True)
        per_chunk = (tracemalloc.get_traced_memory()[0] - before) / chunks
        tracemalloc.stop()
        writer.close()
    return per_chunk


def rss_mb(pid: int) -> float:
    """Resident memory of ``pid`` (VmRSS), MB."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024
    return float('nan')


def peak_rss_mb(pid: int) -> float:
    """Peak resident memory of ``pid`` (VmHWM), MB."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) / 1024
    return float('nan')


class Process:
    """A child process in its own session, output in a temporary file."""

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.log = tempfile.NamedTemporaryFile(prefix='bench-', suffix='.log', delete=False)
        self.proc = subprocess.Popen([sys.executable, *args], stdout=self.log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True, env=env)

    def output(self) -> str:
        return Path(self.log.name).read_text(errors='replace')

    def wait_for(self, text: str, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.output():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f'no {text!r}:\n{self.output()}')
            time.sleep(0.02)

    def stop(self) -> int:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                return self.proc.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
        return self.proc.wait()

    def close(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self.log.close()
        os.unlink(self.log.name)


def payloads(count: int) -> list[bytes]:
    """``count`` messages of 400 smooth doubles; message ``i`` carries ``i`` in its last one."""
    import numpy as np
    base = 1e7 + 1e6 * np.sin(np.arange(DOUBLES) * 0.05)
    dims = [Dimension('sample', 100, DOUBLES), Dimension('t,angle,p1,p2', 4, 4)]
    template = encode_float64_multi_array(dims, base)
    return [template[:-8] + struct.pack('<d', float(i)) for i in range(count)]


def run_rate(context: object, rate: float, duration: float, folder: Path, env: dict[str, str],
             sink: str) -> dict:
    """Publish ``rate`` msg/s for ``duration`` s into ``sink`` (recorder or baseline)."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray
    count = round(rate * duration)
    data = payloads(count)
    output = folder / f'{sink}_{int(rate)}.out'
    if sink == 'recorder':
        args = ['-m', 'igp_sim.nodes.recorder_node', '--ros-args', '-p',
                f'output:={output.with_suffix(".mcap")}', '-p', f"topics:=['{TOPIC}']"]
    else:
        args = ['-c', BASELINE, TOPIC, str(output)]
    node = rclpy.create_node('bench_source', context=context)
    pub = node.create_publisher(Float64MultiArray, TOPIC,
                                QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    child = Process(args, env)
    try:
        child.wait_for(f'recording {TOPIC}')
        while pub.get_subscription_count() < 1:
            time.sleep(0.01)
        time.sleep(0.3)
        cpu0, wall0 = cpu_seconds(child.proc.pid), time.monotonic()
        for i, message in enumerate(data):
            pub.publish(message)
            ahead = wall0 + (i + 1) / rate - time.monotonic()
            if ahead > 0.0005:
                time.sleep(ahead)
        published = time.monotonic() - wall0
        pub.wait_for_all_acked(Duration(seconds=30))
        elapsed = time.monotonic() - wall0
        cpu = cpu_seconds(child.proc.pid) - cpu0
        rss = peak_rss_mb(child.proc.pid)
        code = child.stop()
    finally:
        child.close()
        node.destroy_node()
    seen: list[int] = []
    if sink == 'recorder':
        mcap = output.with_suffix('.mcap')
        try:
            for m in McapScanner(mcap).messages():
                seen.append(int(struct.unpack_from('<d', m.data, len(m.data) - 8)[0]))
        except McapFormatError as exc:
            print(f'warning: {exc}', file=sys.stderr)
        mcap.unlink(missing_ok=True)
    else:
        seen = [int(x) for x in output.read_text().split()]
        output.unlink()
    return {
        'sink': sink, 'offered_rate': rate, 'messages': count, 'received': len(seen),
        'drops': count - len(set(seen)), 'duplicates': len(seen) - len(set(seen)),
        'in_order': seen == sorted(seen), 'exit_code': code,
        'rate': round(len(seen) / published), 'mb_per_s': round(
            len(seen) * len(data[0]) / published / 1e6, 1),
        'ack_wait_s': round(elapsed - published, 3),
        'message_bytes': len(data[0]), 'cpu_percent': round(100 * cpu / elapsed, 1),
        'peak_rss_mb': round(rss, 1),
    }


def pump(duration: float, folder: Path, env: dict[str, str]) -> dict:
    """pump_node and recorder_node at their defaults."""
    output = folder / 'pump.mcap'
    pump_node = Process(['-m', 'igp_sim.nodes.pump_node'], env)
    recorder = None
    try:
        pump_node.wait_for('ready:')
        recorder = Process(['-m', 'igp_sim.nodes.recorder_node', '--ros-args', '-p',
                            f'output:={output}'], env)
        recorder.wait_for('recording /volume')
        time.sleep(1.0)
        cpu0, wall0 = cpu_seconds(recorder.proc.pid), time.monotonic()
        pump_cpu0 = cpu_seconds(pump_node.proc.pid)
        rss = [rss_mb(recorder.proc.pid)]
        for _ in range(10):  # RSS at every tenth of the run
            time.sleep(duration / 10)
            rss.append(rss_mb(recorder.proc.pid))
        cpu = cpu_seconds(recorder.proc.pid) - cpu0
        pump_cpu = cpu_seconds(pump_node.proc.pid) - pump_cpu0
        elapsed = time.monotonic() - wall0
        code = recorder.stop()
    finally:
        if recorder is not None:
            recorder.close()
        pump_node.stop()
        pump_node.close()
    messages: dict[str, int] = {}
    data_bytes = 0
    first = last = None
    for m in McapScanner(output).messages():
        messages[m.topic] = messages.get(m.topic, 0) + 1
        data_bytes += len(m.data)
        first = m.log_time if first is None else min(first, m.log_time)
        last = m.log_time if last is None else max(last, m.log_time)
    span = max(1e-9, ((last or 0) - (first or 0)) / 1e9)
    with open(output, 'rb') as f:
        chunks = make_reader(f).get_summary().statistics.chunk_count
    per_chunk = chunk_table_bytes(channels=len(messages))
    result = {
        'duration_s': duration, 'exit_code': code, 'messages': messages,
        'messages_per_s': round(sum(messages.values()) / span),
        'data_mb_per_s': round(data_bytes / span / 1e6, 2),
        'file_mb_per_s': round(output.stat().st_size / span / 1e6, 2),
        'recorder_cpu_percent': round(100 * cpu / elapsed, 1),
        'pump_cpu_percent': round(100 * pump_cpu / elapsed, 1),
        'chunks_per_s': round(chunks / span, 2),
        'chunk_table_bytes_per_chunk': round(per_chunk),
        'chunk_table_mb_per_hour': round(chunks / span * 3600 * per_chunk / 1e6, 2),
        'recorder_rss_mb': [round(r, 1) for r in rss],
        # slope over the second half (after start-up allocations), MB per hour
        'recorder_rss_mb_per_hour_2nd_half': round((rss[-1] - rss[5]) / (duration / 2) * 3600,
                                                   1),
    }
    output.unlink()
    return result


def describe(r: dict) -> str:
    """One line of figures."""
    order = 'in order' if r['in_order'] and not r['duplicates'] else 'OUT OF ORDER'
    return (f'  {r["sink"]:8s} {r["offered_rate"]:7.0f} msg/s offered: {r["received"]}/'
            f'{r["messages"]} received, {r["drops"]} dropped, {order}; {r["rate"]} msg/s, '
            f'{r["mb_per_s"]} MB/s; CPU {r["cpu_percent"]} % of a core, peak RSS '
            f'{r["peak_rss_mb"]} MB')


def main() -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[10000, 20000, 30000],
                        help='offered message rates, messages/s')
    parser.add_argument('--duration', type=float, default=4.0, help='s per rate')
    parser.add_argument('--transports', nargs='+', default=['default', 'large-shm'],
                        choices=['default', 'large-shm'])
    parser.add_argument('--no-baseline', action='store_true',
                        help='skip the no-file baseline subscriber')
    parser.add_argument('--pump-duration', type=float, default=10.0,
                        help='s of recording the pump (0: skip)')
    parser.add_argument('--json', action='store_true', help='print JSON')
    args = parser.parse_args()

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    results: dict = {'cores': os.cpu_count(), 'throughput': {}, 'pump': None}
    sinks = ['recorder'] if args.no_baseline else ['baseline', 'recorder']
    with tempfile.TemporaryDirectory(prefix='recorder-bench-') as tmp:
        folder = Path(tmp)
        profile = folder / 'large_shm.xml'
        profile.write_text(LARGE_SHM_PROFILE)
        for transport in args.transports:
            env = dict(os.environ)
            env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
            if transport == 'large-shm':
                env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
            os.environ.clear()
            os.environ.update(env)  # this process publishes: same transport
            context = rclpy.Context()
            rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
            rows = results['throughput'][transport] = []
            if not args.json:
                print(f'transport: {transport}', flush=True)
            try:
                for rate in args.rates:
                    for sink in sinks:
                        rows.append(run_rate(context, rate, args.duration, folder, env, sink))
                        if not args.json:
                            print(describe(rows[-1]), flush=True)
            finally:
                context.try_shutdown()
        if args.pump_duration > 0:
            env = dict(os.environ)
            env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
            try:
                results['pump'] = pump(args.pump_duration, folder, env)
            except (RuntimeError, OSError) as exc:
                results['pump'] = {'error': str(exc).splitlines()[0]}
    best = {}
    for transport, rows in results['throughput'].items():
        clean = [r['offered_rate'] for r in rows if r['sink'] == 'recorder' and
                 r['drops'] == 0 and r['in_order'] and not r['duplicates'] and
                 r['exit_code'] == 0]
        best[transport] = max(clean) if clean else None
    results['max_rate_without_drops'] = best
    results['goal_20000_met'] = {t: bool(v and v >= 20000) for t, v in best.items()}
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        p = results['pump']
        if p and 'error' in p:
            print(f'pump: {p["error"]}')
        elif p:
            print(f'pump at default rates: {p["messages_per_s"]} msg/s, {p["data_mb_per_s"]} '
                  f'MB/s of messages ({p["file_mb_per_s"]} MB/s on disk); recorder CPU '
                  f'{p["recorder_cpu_percent"]} % of a core (pump_node '
                  f'{p["pump_cpu_percent"]} %); {p["messages"]}')
            print(f'  {p["chunks_per_s"]} chunks/s; writer summary table '
                  f'{p["chunk_table_bytes_per_chunk"]} B/chunk = '
                  f'{p["chunk_table_mb_per_hour"]} MB/h; recorder RSS '
                  f'{p["recorder_rss_mb"][0]} -> {p["recorder_rss_mb"][-1]} MB over '
                  f'{p["duration_s"]:g} s ({p["recorder_rss_mb_per_hour_2nd_half"]} MB/h over '
                  'the second half)')
        for transport, value in best.items():
            goal = 'met' if results['goal_20000_met'][transport] else 'NOT met'
            print(f'{transport}: highest offered rate recorded without a drop: {value} msg/s '
                  f'(goal 20000: {goal})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
