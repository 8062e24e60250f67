"""``igp-sim bench``: run pump_node, drive its speed with a profile, summarise what came out.

The bench starts pump_node as a child process (unless ``--no-launch``), and a second node in
this process publishes the speed profile on ``speed`` and records ``pressure`` and
``/diagnostics``. After ``--duration`` s it stops the node with SIGINT and prints the samples
received, their continuity, the peaks of p1/p2 and the real-time factor seen. Sample times
are pump_node's ``t``: s since the stream's first sample (its clock time is the node's
``stream_start_s`` diagnostic).

DDS traffic stays on this machine: ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to LOCALHOST.
The bench runs in a DDS domain of its own (``--domain``, default ``auto``: the first domain of
1-101 that no other bench and no DDS participant on this machine uses; it says which), so two
benches at once, or a bench beside another ROS stack, never mix; ``--no-launch`` drives the
node in ``ROS_DOMAIN_ID`` (or ``--domain N``).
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
from typing import Any

import numpy as np

from igp_sim.cli.bench_domain import DomainError, DomainLease, parse_domains
from igp_sim.speed_profile import RPM, SpeedProfile

DEFAULT_PROFILE = '0:1500rpm, 5:3000rpm'
DEFAULT_DURATION = 10.0
NODE_MODULE = 'igp_sim.nodes.pump_node'


def register(subparsers: Any) -> None:
    """Add the ``bench`` sub-command."""
    p = subparsers.add_parser(
        'bench', help='run pump_node with a speed profile and summarise its output',
        description=__doc__.split('\n\n')[1], formatter_class=argparse.RawTextHelpFormatter,
        epilog='profile: TIME:TARGET segments separated by commas; TARGET is a speed (a step) '
               'or\n"ramp SPEED over DURATION"; speeds in rpm or rad/s, e.g.\n'
               '  --profile "0:1500rpm, 5:ramp 3000rpm over 2s"\n'
               'or a YAML file (see igp_sim/speed_profile.py).')
    p.add_argument('--profile', default=DEFAULT_PROFILE,
                   help=f'speed profile, inline or a .yaml file (default: "{DEFAULT_PROFILE}")')
    p.add_argument('--duration', type=float, default=None,
                   help=f'seconds to run (default: the YAML duration, else {DEFAULT_DURATION:g})')
    p.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                   help='a pump_node parameter, as after --ros-args -p (repeatable)')
    p.add_argument('--params-file', help='a ROS params file for pump_node')
    p.add_argument('--namespace', default='', help='namespace of the topics (default: none)')
    p.add_argument('--no-launch', action='store_true',
                   help='drive a pump_node that is already running instead of starting one')
    p.add_argument('--rate', type=float, default=50.0,
                   help='messages per second on speed (default 50)')
    p.add_argument('--domain', default=None, metavar='auto|N|FIRST-LAST',
                   help='DDS domain of the bench (default: auto, the first free one of 1-101; '
                        'with --no-launch: ROS_DOMAIN_ID)')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.set_defaults(func=run)


def local_env() -> dict[str, str]:
    """The environment, with DDS discovery kept on this machine unless already set."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return dict(os.environ)


def start_pump_node(ros_args: list[str], env: dict[str, str] | None = None
                    ) -> subprocess.Popen:
    """Start pump_node in its own session with ``--ros-args ros_args``."""
    return subprocess.Popen([sys.executable, '-m', NODE_MODULE, '--ros-args', *ros_args],
                            env=env or local_env(), stdin=subprocess.DEVNULL,
                            stdout=sys.stderr, start_new_session=True)


def stop_process(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 10.0
                 ) -> int:
    """Signal ``proc``'s process group; kill it if it has not exited after ``timeout`` s."""
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode


class NodeExited(RuntimeError):
    """The pump_node the bench started exited before it streamed."""


class BenchClient:
    """The bench's own node: publishes ``speed`` and records ``pressure`` and diagnostics."""

    def __init__(self, context: Any, namespace: str = '') -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64, Float64MultiArray

        self._Float64 = Float64
        self.node = rclpy.create_node('igp_bench', namespace=namespace or None, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.speed = self.node.create_publisher(Float64, 'speed', 10)
        self.chunks: list[np.ndarray] = []
        self.arrivals: list[float] = []  # monotonic receive time of each message
        self.diagnostics: dict[str, str] = {}
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.sub = self.node.create_subscription(Float64MultiArray, 'pressure', self._on_pressure,
                                                 qos)
        self.diag_sub = self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                                      self._on_diagnostics, 10)

    def _on_pressure(self, msg: Any) -> None:
        self.arrivals.append(time.monotonic())
        k = msg.layout.dim[1].size if len(msg.layout.dim) > 1 else 4
        self.chunks.append(np.frombuffer(msg.data, dtype=np.float64).reshape(-1, k).copy())

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if 'pump_node' in status.name:
                values = {kv.key: kv.value for kv in status.values}
                level = status.level
                values['level'] = str(level[0] if isinstance(level, bytes) else int(level))
                values['message'] = status.message
                self.diagnostics = values

    def publish_speed(self, value: float) -> None:
        self.speed.publish(self._Float64(data=float(value)))

    def wait_ready(self, timeout: float, proc: subprocess.Popen | None = None) -> None:
        """Until pump_node listens on ``speed`` and publishes ``pressure``."""
        deadline = time.monotonic() + timeout
        while not (self.speed.get_subscription_count() and self.sub.get_publisher_count()
                   and self.chunks):
            if proc is not None and proc.poll() is not None:
                raise NodeExited(f'pump_node exited with {proc.returncode} at start (its '
                                 'message is above)')
            if time.monotonic() > deadline:
                raise RuntimeError(f'no pump_node answered on {self.speed.topic_name} and '
                                   f'{self.sub.topic_name} within {timeout:g} s')
            self.executor.spin_once(timeout_sec=0.05)
        self.chunks.clear()
        self.arrivals.clear()

    def drive(self, profile: SpeedProfile, duration: float, rate: float) -> None:
        """Publish ``profile`` at ``rate`` Hz for ``duration`` s, recording meanwhile."""
        start = time.monotonic()
        next_pub = start
        while (now := time.monotonic()) < start + duration:
            if now >= next_pub:
                self.publish_speed(profile.speed_at(now - start))
                next_pub += 1.0 / rate
            self.executor.spin_once(timeout_sec=max(0.0, min(next_pub - time.monotonic(),
                                                             0.01)))

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def summarise(chunks: list[np.ndarray], arrivals: list[float], sample_rate: float | None
              ) -> dict[str, Any]:
    """Continuity, peaks and real-time factor of recorded ``t,angle,p1,p2`` rows (``t`` in s
    since the stream start; only differences of it are used, and it is reported as is).
    """
    out: dict[str, Any] = {'messages': len(chunks)}
    if not chunks:
        return {**out, 'samples': 0}
    rows = np.concatenate(chunks)
    t = rows[:, 0]
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    rate = sample_rate or ((len(t) - 1) / span if span > 0 else math.nan)
    steps = np.round(np.diff(t) * rate).astype(np.int64) if len(t) > 1 else np.zeros(0, int)
    out.update(samples=len(rows), sample_rate_hz=rate, t_first=float(t[0]),
               t_last=float(t[-1]), missing=int(np.sum(np.maximum(steps - 1, 0))),
               duplicated_or_back=int(np.sum(steps <= 0)))
    for i, name in ((2, 'p1'), (3, 'p2')):
        col = rows[:, i]
        finite = np.isfinite(col)
        if finite.any():
            j = int(np.nanargmax(col))
            out[f'{name}_max_pa'] = float(col[j])
            out[f'{name}_max_at_s'] = float(t[j])
            out[f'{name}_min_pa'] = float(np.nanmin(col))
        out[f'{name}_nan_fraction'] = float(1.0 - finite.mean())
    wall = arrivals[-1] - arrivals[0] if len(arrivals) > 1 else math.nan
    sim = (t[-1] - t[0]) if len(t) > 1 else math.nan
    out['real_time_factor_seen'] = sim / wall if wall and wall > 0 else math.nan
    return out


def _param_args(args: argparse.Namespace, profile: SpeedProfile) -> list[str]:
    ros_args = ['-p', f'speed:={profile.speed_at(0.0)!r}']
    if any(seg.target < 0 for seg in profile.segments):
        ros_args += ['-p', 'allow_reverse:=true']
    if args.namespace:
        ros_args += ['-r', f'__ns:={args.namespace}']
    if args.params_file:
        ros_args += ['--params-file', args.params_file]
    for item in args.param:
        if ':=' not in item:
            raise ValueError(f'bad --param {item!r}: expected NAME:=VALUE')
        ros_args += ['-p', item]
    return ros_args


def run(args: argparse.Namespace) -> int:
    """The ``bench`` sub-command."""
    profile = SpeedProfile.load(args.profile)
    duration = args.duration if args.duration is not None else (
        profile.duration or DEFAULT_DURATION)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f'--duration must be > 0 s, got {duration!r}')
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise ValueError(f'--rate must be > 0 Hz, got {args.rate!r}')
    env = local_env()
    lease = _domain(args, env)
    try:
        return _run(args, profile, duration, env, lease.domain if lease else None)
    finally:
        if lease is not None:
            lease.release()


def _domain(args: argparse.Namespace, env: dict[str, str]) -> DomainLease | None:
    """The bench's own domain, leased and set in ``env`` (None: the environment's, for
    ``--no-launch`` without ``--domain``); its number is said on stderr.
    """
    if args.no_launch and args.domain is None:
        print(f'igp-sim bench: DDS domain {env.get("ROS_DOMAIN_ID") or 0} (ROS_DOMAIN_ID: '
              'that of the running pump_node)', file=sys.stderr)
        return None
    domains = parse_domains(args.domain or 'auto')
    if args.no_launch and len(domains) != 1:
        raise DomainError('--no-launch drives a running pump_node: give its domain as '
                          '--domain N (or leave --domain out for ROS_DOMAIN_ID)')
    lease = DomainLease(domains)
    env['ROS_DOMAIN_ID'] = str(lease.domain)
    why = ('as given' if len(domains) == 1 else
           f'its own: no other bench or DDS participant here uses it; of {domains.start}-'
           f'{domains.stop - 1}')
    print(f'igp-sim bench: DDS domain {lease.domain} ({why})', file=sys.stderr)
    if lease.busy and not args.no_launch:
        print(f'igp-sim bench: warning: DDS participants already use domain {lease.domain}: '
              'the bench may mix with them', file=sys.stderr)
    return lease


def _run(args: argparse.Namespace, profile: SpeedProfile, duration: float,
         env: dict[str, str], domain: int | None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    proc = None if args.no_launch else start_pump_node(_param_args(args, profile), env)
    context = rclpy.Context()
    # args: the bench's own command line is not ROS arguments (rclpy would read sys.argv)
    rclpy.init(args=['igp-sim'], context=context,
               domain_id=domain if domain is not None else int(env.get('ROS_DOMAIN_ID') or 0),
               signal_handler_options=SignalHandlerOptions.NO)
    client = BenchClient(context, args.namespace)
    exit_code = None
    try:
        try:
            client.wait_ready(60.0, proc)
        except NodeExited as exc:  # its reason is on stderr already (its own output)
            print(f'igp-sim bench: error: {exc}', file=sys.stderr)
            return 2
        t0 = time.monotonic()
        client.drive(profile, duration, args.rate)
        client.spin_for(0.3)  # the last messages in flight
        wall = time.monotonic() - t0
    finally:
        if proc is not None:
            exit_code = stop_process(proc)
        client.close()
        context.try_shutdown()
    summary = {'duration_s': duration, 'wall_s': wall, 'profile': profile.describe(),
               'ros_domain_id': int(env.get('ROS_DOMAIN_ID') or 0),
               **summarise(client.chunks, client.arrivals, _float(
                   client.diagnostics.get('sample_rate_hz'))),
               'node_exit_code': exit_code, 'diagnostics': client.diagnostics}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
    healthy = summary['samples'] > 0 and summary['missing'] == 0 and \
        summary['duplicated_or_back'] == 0 and exit_code in (0, None)
    return 0 if healthy else 1


def _float(text: str | None) -> float | None:
    try:
        return float(text) if text is not None else None
    except ValueError:
        return None


def format_summary(s: dict[str, Any]) -> str:
    """The human-readable summary."""
    d = s.get('diagnostics') or {}
    lines = [f'igp-sim bench: {s["duration_s"]:g} s with speed profile "{s["profile"]}" '
             f'(speeds in rpm; 1 rpm = {RPM:.6f} rad/s), DDS domain {s.get("ros_domain_id")}']
    if not s.get('samples'):
        return '\n'.join(lines + ['  no samples received'])
    lines += [
        f'  samples received    {s["samples"]} in {s["messages"]} messages at '
        f'{s["sample_rate_hz"]:g} Hz ({s["missing"]} missing, {s["duplicated_or_back"]} '
        'duplicated or out of order)',
        f'  sim time            {s["t_first"]:.6f} .. {s["t_last"]:.6f} s since the stream '
        f'start (clock t={d.get("stream_start_s", "?")} s)',
    ]
    for name in ('p1', 'p2'):
        if f'{name}_max_pa' in s:
            lines.append(f'  {name} peak             {s[f"{name}_max_pa"] / 1e6:.3f} MPa at '
                         f't = {s[f"{name}_max_at_s"]:.6f} s (min '
                         f'{s[f"{name}_min_pa"] / 1e6:.3f} MPa; cell absent '
                         f'{100 * s[f"{name}_nan_fraction"]:.0f} % of samples)')
    lines.append(f'  real-time factor    {s["real_time_factor_seen"]:.3f} (sim time received / '
                 'wall time)')
    if d:
        level = {'0': 'OK', '1': 'WARN', '2': 'ERROR', '3': 'STALE'}.get(d.get('level'), '?')
        lines.append(f'  node diagnostics    {level}: {d.get("message")}; lag '
                     f'{d.get("lag_s")} s, cpu {d.get("cpu_percent")} %, '
                     f'{d.get("inputs_rejected")} inputs rejected')
    if s.get('node_exit_code') is not None:
        lines.append(f'  pump_node exit code {s["node_exit_code"]}')
    return '\n'.join(lines)
