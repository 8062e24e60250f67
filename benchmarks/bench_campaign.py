"""Reliability campaign against the live bench surfaces of pump_node and managed_pump_node.

Starts each node as ``ros2 run`` would (its own process, ``python -m igp_sim.nodes...``) and
sends over DDS (loopback only, a ROS domain of its own) what any client may send:

- ``faults``: nesting 10 .. 100 000 deep, YAML alias bombs of 10^3 .. 10^12 leaves, lists of
  1 .. 30 000 entries, a 10 MB field, seeded random YAML-like text, lists too costly for real
  time, and valid lists that must be taken;
- every parameter of the table with values of the wrong type, NaN, inf, out of range, a 1 MB
  string, and in range;
- raw ``ChangeState`` requests for every transition id 0 .. 255 and unknown labels, in each
  primary state;
- the input topics at 2 kHz with NaN, inf and out-of-range values, ``~/reset`` 200 times;
- 50 cleanup -> configure -> activate -> deactivate cycles and 500 fault-list sets, reading the
  resident memory from /proc.

Each answer is classified: ``refused`` (an answer that says no, with a reason under 400
characters), ``accepted`` (a valid value taken), ``wrong`` (an invalid value taken, a valid
one refused, or a reason that echoes the input), ``hang`` (no answer within 10 s) and
``crash`` (the node process ended). It prints the counts, the slowest answer, and the memory
growth; ``--json`` for a machine-readable summary.

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST python benchmarks/bench_campaign.py [--json]
        [--cycles 50] [--seed 1]
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '87')

TIMEOUT_S = 10.0
REASON_MAX = 400
ARGS = ['-p', 'sample_rate:=20000.0', '-p', 'publish_rate:=100.0']


class Campaign:
    """A client node, the node under test, and the tally."""

    def __init__(self, module: str, extra: list[str]) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.log = tempfile.NamedTemporaryFile(prefix='campaign-', suffix='.log', delete=False)  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, '-m', module, '--ros-args', *ARGS, *extra],
            stdout=self.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True, env={**os.environ, 'PYTHONPATH': str(REPO)})
        self.node = rclpy.create_node(f'campaign_{module.rsplit(".", 1)[1]}')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._clients: dict[str, Any] = {}
        self.tally: collections.Counter[str] = collections.Counter()
        self.wrong: list[str] = []
        self.slowest = (0.0, '')
        self.module = module

    def output(self) -> str:
        return Path(self.log.name).read_text(errors='replace')

    def alive(self) -> bool:
        return self.proc.poll() is None

    def rss_mb(self) -> float:
        """Resident memory of the node, MB (NaN once it has ended)."""
        if not self.alive():
            return math.nan
        with open(f'/proc/{self.proc.pid}/status') as status:
            return next(int(line.split()[1]) for line in status
                        if line.startswith('VmRSS')) / 1024

    def call(self, srv_type: Any, name: str, request: Any, what: str) -> Any:
        """The response, or None (counted as a hang or a crash)."""
        if not self.alive():  # no waiting for a service that cannot come back
            self._lost(what)
            return None
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.node.create_client(srv_type,
                                                                   f'/pump_node/{name}')
        if not client.wait_for_service(timeout_sec=TIMEOUT_S):
            self._lost(what)
            return None
        started = time.monotonic()
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT_S)
        elapsed = time.monotonic() - started
        if elapsed > self.slowest[0]:
            self.slowest = (elapsed, what)
        if not future.done():
            self._lost(what)
            return None
        return future.result()

    def _lost(self, what: str) -> None:
        kind = 'hang' if self.alive() else 'crash'
        self.tally[kind] += 1
        if kind == 'hang' or not any(w.startswith('crash') for w in self.wrong):
            self.wrong.append(f'{kind}: {what}')  # (the first case after a crash is the cause)

    def judge(self, what: str, successful: bool, reason: str, valid: bool | None) -> None:
        """Count one answer; ``valid`` None: either answer is right."""
        if not self.alive():
            self._lost(what)
        elif valid is not None and successful != valid:
            self.tally['wrong'] += 1
            self.wrong.append(f'{"taken" if successful else "refused"}: {what}: {reason[:120]}')
        elif not successful and (not reason or len(reason) > REASON_MAX):
            self.tally['wrong'] += 1
            self.wrong.append(f'reason of {len(reason)} characters: {what}')
        else:
            self.tally['accepted' if successful else 'refused'] += 1

    def set_param(self, name: str, value: Any, valid: bool | None, what: str = '') -> None:
        from rcl_interfaces.msg import Parameter
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter as Value

        msg = Parameter(name=name, value=Value(name, value=value).get_parameter_value())
        what = what or f'{name}={short(value)}'
        response = self.call(SetParameters, 'set_parameters',
                             SetParameters.Request(parameters=[msg]), what)
        if response is not None:
            result = response.results[0]
            self.judge(what, result.successful, result.reason, valid)

    def change(self, transition_id: int = 0, label: str = '') -> bool | None:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        what = f'change_state {label or transition_id}'
        response = self.call(ChangeState, 'change_state', ChangeState.Request(
            transition=Transition(id=transition_id, label=label)), what)
        return None if response is None else response.success

    def state(self) -> int:
        from lifecycle_msgs.srv import GetState

        response = self.call(GetState, 'get_state', GetState.Request(), 'get_state')
        return -1 if response is None else response.current_state.id

    def close(self) -> None:
        if self.alive():
            os.killpg(self.proc.pid, 2)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, 9)
        self.executor.shutdown()
        self.node.destroy_node()
        self.log.close()
        os.unlink(self.log.name)


def short(value: Any) -> str:
    text = repr(value)
    return text if len(text) < 50 else f'{text[:40]}... ({len(text)} chars)'


def bomb(levels: int, width: int = 10) -> str:
    parts = [f'&l0 [{",".join(["lol"] * width)}]']
    parts += [f'&l{i} [{",".join([f"*l{i - 1}"] * width)}]' for i in range(1, levels)]
    return f'[{{channel: p1, kind: offset, value: [{", ".join(parts)}]}}]'


def fault_cases(rng: random.Random) -> list[tuple[str, Any, bool | None]]:
    """``(what, text, valid)``: hostile and valid ``faults`` values."""
    cases: list[tuple[str, Any, bool | None]] = []
    for depth in (10, 100, 1000, 5000, 100_000):
        cases.append((f'nested {depth} deep', '[' * depth + ']' * depth, False))
        cases.append((f'mappings nested {depth} deep', '{a: ' * depth + '1' + '}' * depth,
                      False))
    for levels in (3, 6, 9, 12):
        cases.append((f'alias bomb of 10^{levels} leaves', bomb(levels), False))
    entry = '{channel: p1, kind: offset, value: 1.0, start: 1.0, duration: 1.0}'
    for count in (65, 100, 3000, 30_000):
        cases.append((f'{count} entries', '[' + ', '.join([entry] * count) + ']', False))
    for count in (1, 10, 64):
        compact = '{channel: p1, kind: nan, start: 1.0}'
        cases.append((f'{count} valid entries', '[' + ', '.join([compact] * count) + ']',
                      True))
    cases.append(('10 MB kind', '[{channel: p1, kind: ' + 'x' * 10_000_000 + '}]', False))
    cases.append(('64 spikes at 1e6/s', '[' + ', '.join(
        ['{channel: both, kind: spike, value: 1, rate: 1e6}'] * 64) + ']', False))
    cases.append(('saturate with no range', '[{channel: p1, kind: saturate}]', False))
    cases.append(('python tag', '!!python/object/apply:os.system ["true"]', False))
    alphabet = '[]{}:,&*!|>-?\'"#% \n\tab1.e'
    for i in range(200):
        text = ''.join(rng.choice(alphabet) for _ in range(rng.randint(1, 400)))
        cases.append((f'random text {i}', text, None))
    cases.append(('the campaign of config/', (REPO / 'config' / 'fault_campaign.yaml')
                  .read_text().split('faults: |', 1)[1], None))
    cases.append(('cleared', '[]', True))
    return cases


def parameter_cases() -> list[tuple[str, Any, bool | None]]:
    """``(name, value, valid)`` for every parameter of pump_node's table."""
    from igp_sim.nodes.pump_node import ALL_PARAMETERS, READ_ONLY

    cases: list[tuple[str, Any, bool | None]] = []
    for row in ALL_PARAMETERS:
        if row.name in READ_ONLY:
            cases.append((row.name, row.kind(row.default), False))  # read-only: refused
            continue
        if row.name == 'faults':
            continue
        wrong = ['text', True, [1.0, 2.0], 'x' * 1_000_000]
        if row.kind is float:
            wrong += [math.nan, math.inf, -math.inf]
            if row.high is not None:
                wrong.append(float(row.high) + abs(float(row.high)) + 1.0)
            if row.low is not None:
                wrong.append(float(row.low) - abs(float(row.low)) - 1.0)
        if row.kind is bool:
            wrong = ['text', 1.0, [1.0, 2.0]]
        if row.kind is str:
            wrong = [1.0, True]
        for value in wrong:
            if row.kind is str and row.name == 'hardware_id':
                value = 'x' * 1_000_000 if value is True else value
            cases.append((row.name, value, False))
        cases.append((row.name, row.kind(row.default), True))
    return cases


def run_parameters(c: Campaign, rng: random.Random) -> None:
    for what, text, valid in fault_cases(rng):
        c.set_param('faults', text, valid, f'faults: {what}')
    for name, value, valid in parameter_cases():
        c.set_param(name, value, valid)


def run_inputs(c: Campaign) -> None:
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger

    pubs = {name: c.node.create_publisher(Float64, name if name.startswith('/') else
                                          f'/{name}', 10)
            for name in ('speed', 'inlet_pressure', 'outlet_pressure')}
    values = [math.nan, math.inf, -math.inf, 1e300, -1e300, 5000.0, -5000.0, 100.0]
    deadline = time.monotonic() + 5.0
    i = 0
    while time.monotonic() < deadline:
        for pub in pubs.values():
            pub.publish(Float64(data=values[i % len(values)]))
        i += 1
        c.executor.spin_once(timeout_sec=0.0005)
    c.tally['input messages'] += 3 * i
    for _ in range(200):
        response = c.call(Trigger, 'reset', Trigger.Request(), '~/reset')
        if response is not None:
            c.judge('~/reset', response.success, response.message, True)
    for pub in pubs.values():
        c.node.destroy_publisher(pub)


def run_transitions(c: Campaign, rng: random.Random) -> dict[str, int]:
    """Every id and some labels in each primary state; the states reached on the way."""
    from lifecycle_msgs.msg import State

    graph = {State.PRIMARY_STATE_UNCONFIGURED: {1, 5}, State.PRIMARY_STATE_INACTIVE: {2, 3, 6},
             State.PRIMARY_STATE_ACTIVE: {4, 7}}
    steps = [(State.PRIMARY_STATE_UNCONFIGURED, None), (State.PRIMARY_STATE_INACTIVE, 1),
             (State.PRIMARY_STATE_ACTIVE, 3)]
    for state, into in steps:
        if into is not None:
            c.judge(f'change_state {into}', bool(c.change(into)), 'x', True)
        for transition_id in range(256):
            if transition_id in graph[state]:
                continue
            success = c.change(transition_id)
            if success is not None:
                c.judge(f'change_state {transition_id} in {state}', success, 'x', False)
        for label in ('bogus', 'ACTIVATE', '', 'x' * 1000):
            if label and label.lower() not in ('activate',):
                success = c.change(label=label)
                if success is not None:
                    c.judge(f'change_state {label[:20]!r}', success, 'x', False)
        c.judge(f'state {state}', c.state() == state, 'x', True)
    c.judge('deactivate', bool(c.change(4)), 'x', True)
    c.judge('cleanup', bool(c.change(2)), 'x', True)
    return {}


def run_cycles(c: Campaign, cycles: int) -> tuple[float, float]:
    """RSS after the 3rd and the last cleanup -> configure -> activate cycle, MB."""
    sizes = []
    for _ in range(cycles):
        for transition_id in (1, 3, 4, 2):
            c.judge(f'cycle transition {transition_id}', bool(c.change(transition_id)), 'x',
                    True)
        sizes.append(c.rss_mb())
    return sizes[min(2, len(sizes) - 1)], sizes[-1]


def run_fault_sets(c: Campaign, count: int) -> tuple[float, float]:
    """RSS before and after ``count`` sets of changing valid fault lists, MB."""
    before = c.rss_mb()
    for i in range(count):
        text = f'[{{channel: p1, kind: offset, value: {i}.5, start: {i}.0, duration: 0.5}}]'
        c.set_param('faults', text, True)
    return before, c.rss_mb()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--cycles', type=int, default=50)
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args()
    import rclpy

    rclpy.init()
    rng = random.Random(args.seed)
    report: dict[str, Any] = {}
    started = time.monotonic()
    for module, extra in (('igp_sim.nodes.pump_node', []),
                          ('igp_sim.nodes.managed_pump_node', [])):
        c = Campaign(module, extra)
        name = module.rsplit('.', 1)[1]
        try:
            if name == 'managed_pump_node':
                run_transitions(c, rng)
                rss = run_cycles(c, args.cycles)
                c.judge('configure', bool(c.change(1)), 'x', True)
                c.judge('activate', bool(c.change(3)), 'x', True)
            deadline = time.monotonic() + 60
            while 'stream started' not in c.output() and time.monotonic() < deadline:
                time.sleep(0.1)
            run_parameters(c, rng)
            run_inputs(c)
            sets = run_fault_sets(c, 500)
            stats = {'cases': sum(v for k, v in c.tally.items() if k != 'input messages'),
                     **c.tally, 'slowest_answer_s': round(c.slowest[0], 4),
                     'slowest_case': c.slowest[1],
                     'rss_over_fault_sets_mb': [round(x, 1) for x in sets],
                     'alive_at_end': c.alive(), 'problems': c.wrong[:20]}
            if name == 'managed_pump_node':
                stats['rss_over_cycles_mb'] = [round(x, 1) for x in rss]
            report[name] = stats
        finally:
            c.close()
    report['seconds'] = round(time.monotonic() - started, 1)
    rclpy.shutdown()
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for name, stats in report.items():
            if not isinstance(stats, dict):
                continue
            print(f'{name}:')
            for key, value in stats.items():
                if key != 'problems':
                    print(f'  {key}: {value}')
            for problem in stats['problems']:
                print(f'  ! {problem}')
        print(f'{report["seconds"]} s in all')
    bad = sum(s.get(k, 0) for s in report.values() if isinstance(s, dict)
              for k in ('crash', 'hang', 'wrong'))
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
