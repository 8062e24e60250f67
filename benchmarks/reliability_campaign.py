"""Reliability campaign: bad input, parameter extremes and crafted files against igp_sim.

Every case runs one command in a subprocess (``python -m igp_sim ...`` or a node module) with a
timeout and is classified by what came back:

- ``ok``: exit 0 and, where the case has a check, the numbers are consistent;
- ``refused``: exit 1 or 2 with a message on stderr and no traceback (a clean refusal);
- ``traceback``: a Python traceback was printed (goal: none);
- ``crash``: killed by a signal or an unexpected exit code (goal: none);
- ``hang``: still running at the timeout (goal: none);
- ``wrong``: exit 0 with inconsistent numbers, or input that should be refused accepted
  silently (goal: none);
- ``unexpected``: a valid input refused.

Cases: every numeric model parameter below, at and above its range, NaN, inf and text; random
gear sets across the ranges (seeded); malformed parameter files; bad CLI options; damaged,
crafted and foreign recording files and bag folders for analyze/plot/export/recover/replay;
``recover -o`` onto existing files, symlinks, FIFOs and device nodes (in a scratch folder);
malformed ROS arguments for the three nodes. DDS stays on loopback (own ROS_DOMAIN_ID).

    python benchmarks/reliability_campaign.py [--json] [--quick] [--only GROUP]

``--quick`` skips the slow in-range simulations (edges and random gear sets).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import math
import os
import random
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from igp_sim.parameters import MODEL_PARAMETERS  # noqa: E402

TRACEBACK = 'Traceback (most recent call last)'
Check = Callable[[subprocess.CompletedProcess], str | None]


@dataclasses.dataclass
class Case:
    """One command and what it should do: 'ok', 'refuse' or 'either' (ok or clean refusal)."""

    group: str
    name: str
    argv: list[str]
    expect: str = 'refuse'
    check: Check | None = None
    timeout: float = 60.0
    setup: Callable[[], None] | None = None


@dataclasses.dataclass
class Outcome:
    case: Case
    verdict: str
    seconds: float
    detail: str


def run_case(case: Case, env: dict[str, str]) -> Outcome:
    """Run and classify one case."""
    if case.setup is not None:
        case.setup()
    t0 = time.monotonic()
    try:
        proc = subprocess.run(case.argv, env=env, capture_output=True, text=True,
                              timeout=case.timeout, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return Outcome(case, 'hang', time.monotonic() - t0, f'no exit within {case.timeout} s')
    seconds = time.monotonic() - t0
    text = proc.stdout + proc.stderr
    last = (proc.stderr.strip().splitlines() or [''])[-1][:200]
    if TRACEBACK in text:
        return Outcome(case, 'traceback', seconds, last)
    if proc.returncode < 0 or proc.returncode not in (0, 1, 2):
        return Outcome(case, 'crash', seconds, f'exit {proc.returncode}: {last}')
    if proc.returncode == 0:
        if case.expect == 'refuse':
            return Outcome(case, 'wrong', seconds, 'accepted input that should be refused')
        problem = case.check(proc) if case.check else None
        if problem:
            return Outcome(case, 'wrong', seconds, problem)
        return Outcome(case, 'ok', seconds, '')
    if not proc.stderr.strip():
        return Outcome(case, 'crash', seconds, f'exit {proc.returncode} with no message')
    if case.expect == 'ok':
        return Outcome(case, 'unexpected', seconds, last)
    return Outcome(case, 'refused', seconds, last)


# --- checks ------------------------------------------------------------------------------------

def simulate_consistent(proc: subprocess.CompletedProcess) -> str | None:
    """``simulate --json``: finite peaks and positive cell minima, V1 + V2 = V at V's minimum."""
    try:
        report = json.loads(proc.stdout)
    except json.JSONDecodeError as exc:
        return f'not JSON: {exc}'
    cells, pressure = report['cells'], report['pressure']
    for name, c in cells.items():
        if not (math.isfinite(c['min']) and c['min'] > 0):
            return f'{name} min {c["min"]!r}'
    for name, p in pressure.items():
        if not (math.isfinite(p['peak']) and math.isfinite(p['min'])):
            return f'{name} peak/min not finite: {p}'
    if cells['V']['min'] + 1e-15 < max(cells['V1']['min'], cells['V2']['min']):
        return (f'V min {cells["V"]["min"]:.3e} below a part: V1 {cells["V1"]["min"]:.3e}, '
                f'V2 {cells["V2"]["min"]:.3e}')
    return None


def json_object(proc: subprocess.CompletedProcess) -> str | None:
    try:
        json.loads(proc.stdout)
    except json.JSONDecodeError as exc:
        return f'not JSON: {exc}'
    return None


# --- case groups -------------------------------------------------------------------------------

PY = [sys.executable, '-m', 'igp_sim']


def parameter_cases(quick: bool) -> Iterator[Case]:
    """Each numeric model parameter: out of range, non-finite, text; in-range edges."""
    for row in MODEL_PARAMETERS:
        flag = row.cli_flag
        base = [*PY, 'simulate', '--json']
        if row.kind is str:
            yield Case('parameters', f'{row.name}=bogus', [*base, flag, 'bogus'])
            continue
        if row.choices is not None:
            yield Case('parameters', f'{row.name}=99', [*base, flag, '99'])
            continue
        for text in ('nan', 'inf', '-inf', 'abc', ''):
            yield Case('parameters', f'{row.name}={text!r}', [*base, flag, text])
        if row.low is not None:
            below = row.low - max(abs(row.low), 1.0) * 0.5
            yield Case('parameters', f'{row.name} below range', [*base, flag, repr(below)])
        if row.high is not None:
            above = row.high + max(abs(row.high), 1.0) * 0.5
            yield Case('parameters', f'{row.name} above range', [*base, flag, repr(above)])
        if row.kind is int:
            yield Case('parameters', f'{row.name}=13.5', [*base, flag, '13.5'])
        if quick:
            continue
        for edge in (row.low, row.high):
            if edge is None:
                continue
            value = edge
            if (edge == row.low and row.low_open) or (edge == row.high and row.high_open):
                value = edge + (1e-9 if edge == row.low else -1e-9) * max(abs(edge), 1.0)
            yield Case('parameter edges', f'{row.name}={value:g}', [*base, flag, repr(value)],
                       expect='either', check=simulate_consistent, timeout=120)


def gear_set_cases(count: int, seed: int = 20261215) -> Iterator[Case]:
    """Random gear sets across the table's geometry ranges: valid results or clean refusal.

    Half are drawn from the practical region (the ring's shift at least the pinion's, a
    pressure angle of 17-25 deg, backlash below 0.2 m), half from the whole table range, where
    most sets cannot be built (and must be refused with their parameters named).
    """
    rng = random.Random(seed)
    for i in range(count):
        practical = i % 2 == 0
        z1 = rng.randint(8, 30) if practical else rng.randint(6, 40)
        m = rng.uniform(1e-3, 6e-3) if practical else rng.uniform(5e-4, 0.01)
        x1 = rng.uniform(0.0, 0.6) if practical else rng.uniform(-0.5, 1.0)
        values = {
            'module': m,
            'teeth_pinion': z1,
            'teeth_ring': z1 + (rng.randint(4, 10) if practical else rng.randint(2, 12)),
            'shift_pinion': x1,
            'shift_ring': x1 + rng.uniform(0.0, 0.3) if practical else rng.uniform(-0.5, 1.0),
            'pressure_angle': math.radians(rng.uniform(17, 25) if practical
                                           else rng.uniform(14, 30)),
            'addendum_coeff': rng.uniform(0.9, 1.05) if practical else rng.uniform(0.7, 1.2),
            'tool_fillet_coeff': rng.uniform(0.1, 0.3) if practical else rng.uniform(0.0, 0.4),
            'backlash': rng.uniform(0, 0.2 if practical else 0.4) * m,
        }
        values['groove_outlet_edge'] = rng.choice([-1.0, rng.uniform(0.3, 0.7) * math.pi * m])
        values['groove_inlet_edge'] = rng.choice([-1.0, rng.uniform(0.3, 0.7) * math.pi * m])
        argv = [*PY, 'simulate', '--json']
        for name, value in values.items():
            argv += ['--' + name.replace('_', '-'), repr(value)]
        kind = 'practical' if practical else 'anywhere'
        yield Case('random gear sets', f'set {i} ({kind})', argv, expect='either',
                   check=simulate_consistent, timeout=180)


def params_file_cases(tmp: Path) -> Iterator[Case]:
    """Malformed and hostile --params files."""
    files = {
        'malformed YAML': 'module: [0.003\n',
        'python object tag': 'module: !!python/object/apply:os.system ["echo pwned"]\n',
        'top-level list': '- module\n- 0.003\n',
        'scalar document': '42\n',
        'unknown name': 'modul: 0.003\n',
        'wrong type': 'teeth_pinion: thirteen\n',
        'list value': 'module: [0.003, 0.004]\n',
        'ros file, list section': '/**:\n  ros__parameters: [1, 2]\n',
        'ros file, null section': '/**:\n  ros__parameters:\n',
        'binary': '\x00\x01\x02\xff',
        'huge number': 'module: 1e400\n',
    }
    for name, text in files.items():
        path = tmp / f'params-{len(name)}-{abs(hash(name)) % 10**6}.yaml'
        path.write_bytes(text.encode('latin-1'))
        expect = 'either' if name == 'ros file, null section' else 'refuse'
        yield Case('params files', name, [*PY, 'simulate', '--json', '--params', str(path)],
                   expect=expect, check=simulate_consistent)
    yield Case('params files', 'nonexistent', [*PY, 'simulate', '--params', str(tmp / 'none')])
    yield Case('params files', 'a directory', [*PY, 'simulate', '--params', str(tmp)])


def option_cases(tmp: Path) -> Iterator[Case]:
    """Bad options of simulate and friends."""
    sim = [*PY, 'simulate']
    for rtol in ('-1', '0', 'nan', 'inf', '2'):
        yield Case('options', f'simulate --rtol {rtol}', [*sim, '--rtol', rtol])
    yield Case('options', 'simulate --variant bogus', [*sim, '--variant', 'bogus'])
    yield Case('options', 'simulate unknown flag', [*sim, '--no-such-flag'])
    yield Case('options', 'simulate flag without value', [*sim, '--module'])
    yield Case('options', 'simulate --csv into a missing folder',
               [*sim, '--csv', str(tmp / 'missing' / 'x.csv')], timeout=20)
    yield Case('options', 'simulate --plot into a missing folder',
               [*sim, '--plot', str(tmp / 'missing' / 'x.png')], timeout=20)
    yield Case('options', 'no command', [*PY])
    yield Case('options', 'unknown command', [*PY, 'frobnicate'])
    yield Case('options', 'bench --duration -1', [*PY, 'bench', '--duration', '-1'])
    profile = tmp / 'profile.yaml'
    profile.write_text('steps: [oops\n')
    yield Case('options', 'bench malformed --profile', [*PY, 'bench', '--profile', str(profile)],
               timeout=60)
    yield Case('options', 'bench -p speed:=abc', [*PY, 'bench', '-p', 'speed:=abc'], timeout=60)


def _write_recording(path: Path, messages: int = 60, labels: tuple[str, ...] | None = None,
                     teeth: str | None = None) -> Path:
    from igp_sim.recording import schemas
    from igp_sim.recording.bag import BagWriter, OutputLayout
    from igp_sim.recording.cdr import Dimension, encode_float64_multi_array
    from igp_sim.recording.dataset import PUMP_METADATA
    from igp_sim.recording.metadata import TopicMetadata
    from igp_sim.recording.synthetic import PRESSURE_LABELS, VOLUME_LABELS, SyntheticPump

    pump = SyntheticPump()
    bag = BagWriter(OutputLayout.resolve(str(path)))
    if teeth is not None:
        bag.set_metadata(PUMP_METADATA, {'node': '/pump_node', 'teeth_pinion': teeth})
    array = 'std_msgs/msg/Float64MultiArray'
    pressure = bag.add_topic(TopicMetadata('/pressure', array,
                                           type_description_hash=schemas.type_hash(array)))
    volume = bag.add_topic(TopicMetadata('/volume', array))
    t0 = 1_700_000_000_000_000_000
    n = pump.samples_per_message
    for i in range(messages):
        log = t0 + i * pump.message_period_ns()
        body = pump.message_bytes(i)
        if labels is not None:  # the pressure columns under other channel names
            columns = pump.samples(i * n, n)
            rows = np.column_stack([columns[label] for label in PRESSURE_LABELS])
            body = encode_float64_multi_array(
                [Dimension('sample', n, n * len(labels)),
                 Dimension(','.join(labels), len(labels), len(labels))], rows)
        bag.write(pressure, body, log, log, sequence=i + 1)
        bag.write(volume, pump.message_bytes(i, VOLUME_LABELS), log, log, sequence=i + 1)
    bag.close()
    return path


def recording_cases(tmp: Path) -> Iterator[Case]:
    """Damaged, crafted and foreign files for analyze / plot / export / recover."""
    good = _write_recording(tmp / 'good.mcap')
    data = good.read_bytes()
    files: dict[str, Path] = {'good': good}

    def put(name: str, content: bytes) -> None:
        path = tmp / f'{name.replace(" ", "_")}.mcap'
        path.write_bytes(content)
        files[name] = path

    put('empty', b'')
    put('text', b'hello, this is not a recording\n' * 10)
    put('random bytes', random.Random(1).randbytes(4096))
    put('magic only', data[:8])
    for fraction in (0.1, 0.5, 0.9, 0.999):
        put(f'truncated {fraction:g}', data[:int(len(data) * fraction)])
    rng = random.Random(2)
    for i in range(6):
        flipped = bytearray(data)
        for _ in range(4):
            flipped[rng.randrange(8, len(data) - 8)] ^= 0xFF
        put(f'byte flips {i}', bytes(flipped))
    put('footer corrupt', data[:-40] + bytes(32) + data[-8:])
    files['wrong labels'] = _write_recording(tmp / 'labels.mcap', labels=('a', 'b', 'c', 'd'))
    for teeth in ('1e300', '-5', 'nan', 'abc'):
        files[f'teeth metadata {teeth}'] = _write_recording(tmp / f'teeth{teeth}.mcap',
                                                            teeth=teeth)
    for name, meta in (('malformed metadata.yaml', 'rosbag2_bagfile_information: [\n'),
                       ('list metadata.yaml', '- 1\n- 2\n'),
                       ('escaping paths', 'rosbag2_bagfile_information:\n  version: 9\n'
                        '  storage_identifier: mcap\n  relative_file_paths: [../../etc/passwd]\n'),
                       ('absolute paths', 'rosbag2_bagfile_information:\n  version: 9\n'
                        '  storage_identifier: mcap\n  relative_file_paths: [/etc/passwd]\n')):
        folder = tmp / f'bag-{name.replace(" ", "_").replace(".", "_")}'
        folder.mkdir()
        (folder / 'metadata.yaml').write_text(meta)
        (folder / 'x_0.mcap').write_bytes(data)
        files[name] = folder
    files['missing'] = tmp / 'does-not-exist.mcap'
    files['a plain folder'] = tmp

    for name, path in files.items():
        expect = 'ok' if name == 'good' else 'refuse'
        if name.startswith('teeth metadata') or name == 'wrong labels':
            expect = 'either'
        yield Case('recordings', f'analyze {name}', [*PY, 'analyze', str(path), '--json'],
                   expect=expect, check=json_object)
        yield Case('recordings', f'export {name}',
                   [*PY, 'export', str(path), '--csv', str(tmp / 'out.csv')], expect=expect)
        if name in ('good', 'wrong labels', 'truncated 0.5', 'text', 'escaping paths'):
            yield Case('recordings', f'plot {name}',
                       [*PY, 'plot', str(path), '-o', str(tmp / 'out.png')], expect=expect)
    yield Case('recordings', 'analyze --topic /volume',
               [*PY, 'analyze', str(good), '--topic', '/volume'], expect='either')
    yield Case('recordings', 'analyze --topic /nope', [*PY, 'analyze', str(good), '--topic',
                                                       '/nope'])
    yield Case('recordings', 'analyze same file twice', [*PY, 'analyze', str(good), str(good),
                                                         '--json'], expect='either',
               check=json_object)
    for name in ('truncated 0.5', 'footer corrupt', 'byte flips 0', 'text', 'empty'):
        out = tmp / f'recovered-{name.replace(" ", "_")}.mcap'
        yield Case('recover', f'recover {name}', [*PY, 'recover', str(files[name]), '-o',
                                                   str(out)], expect='either')
    yield from recover_target_cases(tmp, good)


def recover_target_cases(tmp: Path, good: Path) -> Iterator[Case]:
    """``recover -o`` onto things that exist: refuse without --force, never replace non-files."""
    src = tmp / 'truncated_0.5.mcap'
    existing = tmp / 'existing.mcap'
    link = tmp / 'link.mcap'
    fifo = tmp / 'fifo.mcap'
    device = tmp / 'null-device'

    def make_existing() -> None:
        existing.write_bytes(good.read_bytes())

    def fresh(path: Path) -> None:  # an earlier case may have replaced it: start again
        if path.is_symlink() or path.exists():
            path.unlink()

    def make_link() -> None:
        fresh(link)
        link.symlink_to(good)

    def make_fifo() -> None:
        fresh(fifo)
        os.mkfifo(fifo)

    def make_device() -> None:
        fresh(device)
        os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 3))

    def unchanged(path: Path, kind: Callable[[os.stat_result], bool]) -> Check:
        def check(proc: subprocess.CompletedProcess) -> str | None:
            return None if kind(os.lstat(path)) else f'{path.name} was replaced'
        return check

    yield Case('recover', '-o existing file, no --force',
               [sys.executable, '-c', _KEEP.format(src=str(src), out=str(existing), force='')],
               setup=make_existing)
    yield Case('recover', '-o symlink', [*PY, 'recover', str(src), '-o', str(link)],
               setup=make_link, check=unchanged(link, lambda s: stat.S_ISLNK(s.st_mode)))
    yield Case('recover', '-o symlink --force', [*PY, 'recover', str(src), '-o', str(link),
                                                  '--force'], setup=make_link,
               check=unchanged(link, lambda s: stat.S_ISLNK(s.st_mode)))
    yield Case('recover', '-o FIFO --force', [*PY, 'recover', str(src), '-o', str(fifo),
                                               '--force'], setup=make_fifo, timeout=20,
               check=unchanged(fifo, lambda s: stat.S_ISFIFO(s.st_mode)))
    if os.geteuid() == 0:
        yield Case('recover', '-o character device --force',
                   [*PY, 'recover', str(src), '-o', str(device), '--force'], setup=make_device,
                   check=unchanged(device, lambda s: stat.S_ISCHR(s.st_mode)))


# recover -o onto an existing complete recording must refuse and leave it byte-identical
_KEEP = """\
import hashlib, subprocess, sys
before = hashlib.sha256(open({out!r}, 'rb').read()).hexdigest()
proc = subprocess.run([sys.executable, '-m', 'igp_sim', 'recover', {src!r}, '-o', {out!r}{force}],
                      capture_output=True, text=True)
after = hashlib.sha256(open({out!r}, 'rb').read()).hexdigest()
sys.stderr.write(proc.stderr)
if before != after:
    sys.stderr.write('the existing file was replaced\\n')
    sys.exit(3)
sys.exit(proc.returncode)
"""


def node_argument_cases(tmp: Path) -> Iterator[Case]:
    """Malformed ROS arguments for the three nodes: a message and exit 2, no traceback."""
    bad_yaml = tmp / 'bad-params.yaml'
    bad_yaml.write_text('/**:\n  ros__parameters: {speed: [\n')
    nodes = ('igp_sim.nodes.pump_node', 'igp_sim.nodes.recorder_node',
             'igp_sim.nodes.replay_node')
    variants = {
        'nonexistent --params-file': ['--ros-args', '--params-file', str(tmp / 'none.yaml')],
        'malformed --params-file': ['--ros-args', '--params-file', str(bad_yaml)],
        'trailing -p': ['--ros-args', '-p'],
        'unknown --flag': ['--ros-args', '--no-such-flag'],
        'empty value': ['--ros-args', '-p', 'output:='],
    }
    for module in nodes:
        for name, args in variants.items():
            yield Case('node arguments', f'{module.rsplit(".", 1)[1]} {name}',
                       [sys.executable, '-m', module, *args], timeout=30)
    yield Case('node arguments', 'pump_node speed:=abc',
               [sys.executable, '-m', nodes[0], '--ros-args', '-p', 'speed:=abc'], timeout=30)
    yield Case('node arguments', 'pump_node teeth_ring:=15',
               [sys.executable, '-m', nodes[0], '--ros-args', '-p', 'teeth_ring:=15'],
               timeout=60)
    yield Case('node arguments', 'pump_node --help', [sys.executable, '-m', nodes[0], '--help'],
               expect='ok', timeout=30)
    yield Case('node arguments', 'replay_node of a text file',
               [sys.executable, '-m', nodes[2], '--ros-args', '-p',
                f'file:={tmp / "text.mcap"}'], timeout=30)


GROUPS = ('parameters', 'options', 'params files', 'recordings', 'recover', 'node arguments',
          'random gear sets', 'parameter edges')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--quick', action='store_true', help='skip in-range simulations')
    parser.add_argument('--gear-sets', type=int, default=20, help='random gear sets [20]')
    parser.add_argument('--only', choices=GROUPS, action='append', help='run only GROUP')
    args = parser.parse_args()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '231'), MPLBACKEND='Agg',
               PYTHONPATH=str(REPO))
    outcomes: list[Outcome] = []
    with tempfile.TemporaryDirectory(prefix='igp-reliability-') as folder:
        tmp = Path(folder)
        cases: list[Case] = [
            *parameter_cases(args.quick), *params_file_cases(tmp), *option_cases(tmp),
            *recording_cases(tmp), *node_argument_cases(tmp)]
        if not args.quick:
            cases += list(gear_set_cases(args.gear_sets))
        if args.only:
            cases = [c for c in cases if c.group in args.only]
        for i, case in enumerate(cases, 1):
            outcome = run_case(case, env)
            outcomes.append(outcome)
            if not args.json:
                mark = '' if outcome.verdict in ('ok', 'refused') else '  <<<'
                print(f'[{i:3d}/{len(cases)}] {case.group:16s} {case.name:45s} '
                      f'{outcome.verdict:10s} {outcome.seconds:5.1f} s {outcome.detail[:90]}'
                      f'{mark}', flush=True)
    totals = collections.Counter(o.verdict for o in outcomes)
    by_group: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for o in outcomes:
        by_group[o.case.group][o.verdict] += 1
    bad = [o for o in outcomes if o.verdict not in ('ok', 'refused')]
    summary = {
        'cases': len(outcomes),
        'verdicts': dict(totals),
        'groups': {g: dict(c) for g, c in by_group.items()},
        'failures': [{'group': o.case.group, 'case': o.case.name, 'verdict': o.verdict,
                      'detail': o.detail} for o in bad],
        'seconds': round(sum(o.seconds for o in outcomes), 1),
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f'\n{len(outcomes)} cases: ' + ', '.join(f'{k} {v}' for k, v in totals.items()))
        for o in bad:
            print(f'  {o.verdict:10s} {o.case.group}: {o.case.name}: {o.detail}')
    return 0 if not bad else 1


if __name__ == '__main__':
    sys.exit(main())
