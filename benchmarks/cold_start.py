"""Time from starting a pump_node to its first sample on /pressure, with the compiled cache as
it is (a start after ``igp-sim precompile``, ``scripts/bootstrap.sh`` or ``colcon build``) or
empty (``--empty-cache``: a fresh ``IGP_SIM_CACHE_DIR``, so the node compiles everything).

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=<id> python benchmarks/cold_start.py
    ... --empty-cache [--runs 1] [--json]

Prints, per run: seconds to "ready:" in the node's log, to the first /pressure message
received here, and the node's CPU seconds (user + system) up to then, with the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def first_sample(env: dict[str, str], timeout: float) -> dict[str, float]:
    """Start one pump_node; the times to its readiness and first message, and its CPU s."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(env.get('ROS_DOMAIN_ID', '0')))
    node = rclpy.create_node('cold_start_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    got: list[float] = []
    node.create_subscription(Float64MultiArray, '/pressure',
                             lambda _: got.append(time.monotonic()),
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    log = tempfile.NamedTemporaryFile(prefix='cold-start-', suffix='.log')  # noqa: SIM115
    began = time.monotonic()
    proc = subprocess.Popen([sys.executable, '-m', 'igp_sim.nodes.pump_node'], env=env,
                            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    ready = None
    try:
        while not got:
            if proc.poll() is not None or time.monotonic() - began > timeout:
                raise SystemExit(f'no sample within {timeout} s:\n'
                                 f'{Path(log.name).read_text(errors="replace")}')
            if ready is None and 'ready:' in Path(log.name).read_text(errors='replace'):
                ready = time.monotonic() - began
            executor.spin_once(timeout_sec=0.01)
        with open(f'/proc/{proc.pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    finally:
        proc.terminate()
        proc.wait(30)
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        log.close()
    return {'ready_s': ready if ready is not None else got[0] - began,
            'first_sample_s': got[0] - began, 'node_cpu_s': cpu,
            'load_average': os.getloadavg()[0]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--empty-cache', action='store_true',
                        help='start with an empty compiled cache (a temporary directory)')
    parser.add_argument('--runs', type=int, default=1)
    parser.add_argument('--timeout', type=float, default=600.0)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get('PYTHONPATH', '')) if p))
    results = []
    for _ in range(args.runs):
        with tempfile.TemporaryDirectory(prefix='igp-sim-cache-') as empty:
            if args.empty_cache:
                env['IGP_SIM_CACHE_DIR'] = empty
            results.append(first_sample(env, args.timeout))
    for r in results:
        print(json.dumps(r) if args.json else
              f'{"empty" if args.empty_cache else "as it is"} cache: ready {r["ready_s"]:.1f} s, '
              f'first sample {r["first_sample_s"]:.1f} s, node CPU {r["node_cpu_s"]:.1f} s '
              f'(load average {r["load_average"]:.1f})')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
