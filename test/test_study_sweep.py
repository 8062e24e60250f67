"""``igp-sim sweep`` / ``optimize``: design space, resumable store, executors (local processes,
a Dask LocalCluster, a scheduler started here on 127.0.0.1), JSON, plots, the optimiser."""

import json
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from radau_reference import cycle_reference

from igp_sim.cli.main import main
from igp_sim.parameters import ModelParameters, ParameterError
from igp_sim.study.executors import LocalExecutor, batches
from igp_sim.study.space import RPM, DesignSpace, parse_set, parse_vary, point_id
from igp_sim.study.store import ResultStore, read_rows
from igp_sim.study.sweep import run_sweep

GROOVES = ['--vary', 'groove_outlet_edge=0.002:0.006:2', '--vary',
           'groove_inlet_edge=0.003:0.005:2']


# --- design space --------------------------------------------------------------------------------
def test_vary_ranges_lists_and_rpm():
    d = parse_vary('groove_outlet_edge=0.002:0.006:3')
    assert d.values == (0.002, 0.004, 0.006) and d.is_range
    s = parse_vary('speed=1000rpm:3000rpm:2')
    assert s.values == pytest.approx((1000 * RPM, 3000 * RPM))
    assert parse_vary('teeth_ring=18,19,19').values == (18, 19)
    assert parse_vary('tip_convention=paper,iso').values == ('paper', 'iso')
    assert parse_set('speed=1500rpm') == ('speed', pytest.approx(1500 * RPM))


@pytest.mark.parametrize('text, words', [
    ('nonsense=1:2:3', 'unknown parameter'), ('sample_rate=1:2:2', 'not a model parameter'),
    ('backlash=1rpm:2rpm:2', 'rpm applies to speed only'), ('speed=1:2:0', 'positive integer'),
    ('speed=a:2:2', 'not a number'), ('speed', 'NAME=VALUE'),
])
def test_vary_errors_name_the_problem(text, words):
    with pytest.raises(ParameterError, match=words):
        parse_vary(text)


def test_grid_lhs_and_ids():
    space = DesignSpace((parse_vary('backlash=4e-5:6e-5:2'),
                         parse_vary('speed=100:300:3')), {'outlet_pressure': 5e6})
    assert space.size() == 6 and space.size('lhs', 10) == 10
    grid = list(space.grid())
    assert len(grid) == 6 and grid[1] == {'outlet_pressure': 5e6, 'backlash': 4e-5,
                                          'speed': 200.0}
    lhs = list(space.lhs(10, seed=3))
    assert lhs == list(space.lhs(10, seed=3)) and len(lhs) == 10
    assert all(4e-5 <= p['backlash'] <= 6e-5 and 100 <= p['speed'] <= 300 for p in lhs)
    # the id is of the complete parameter set: a default given explicitly is the same point
    assert point_id({'speed': 157.08}) == point_id({})
    assert point_id({'speed': 157.0}) != point_id({})
    with pytest.raises(ParameterError, match='both --vary and --set'):
        DesignSpace((parse_vary('speed=1:2:2'),), {'speed': 3.0})


def test_batches_keep_one_geometry_each():
    points = [{'backlash': b, 'speed': s} for b in (4e-5, 6e-5) for s in range(100, 110)]
    work = batches(points, workers=2)
    assert sum(len(b) for b in work) == 20
    assert all(len({p['backlash'] for p in b}) == 1 for b in work)


# --- store and resume ------------------------------------------------------------------------
class _Interrupting(LocalExecutor):
    """Runs in this process and raises KeyboardInterrupt (Ctrl-C) after ``after`` batches."""

    def __init__(self, after):
        super().__init__(1)
        self.after = after

    def run(self, work, clip):
        for i, result in enumerate(super().run(work, clip)):
            if i == self.after:
                raise KeyboardInterrupt
            yield result


def test_resume_after_an_interrupted_run(tmp_path):
    out = tmp_path / 'study.parquet'
    space = DesignSpace((parse_vary('groove_outlet_edge=0.002:0.006:3'),
                         parse_vary('groove_inlet_edge=0.003:0.005:2')))
    points = list(space.grid())
    with pytest.raises(KeyboardInterrupt):
        run_sweep(points, _Interrupting(after=2), ResultStore(out, flush_rows=1), clip=True,
                  progress=False)
    partial = pq.read_table(out)  # a valid file with what was done
    done = set(partial.column('point_id').to_pylist())
    assert 0 < len(done) < len(points)
    assert not (tmp_path / 'study.parquet.parts').exists()
    evaluated = []

    class Counting(LocalExecutor):
        def run(self, work, clip):
            for rows, cpu in super().run(work, clip):
                evaluated.extend(r['point_id'] for r in rows)
                yield rows, cpu

    result = run_sweep(points, Counting(1), ResultStore(out), clip=True, progress=False)
    assert set(evaluated) == {point_id(p) for p in points} - done  # finished ones skipped
    assert [r['point_id'] for r in result.rows] == [point_id(p) for p in points]
    assert len(pq.read_table(out)) == len(points)
    again = run_sweep(points, Counting(1), ResultStore(out), clip=True, progress=False)
    assert again.evaluated == 0 and len(again.rows) == len(points)


def test_parts_of_a_killed_run_are_read_back(tmp_path):
    out = tmp_path / 's.parquet'
    store = ResultStore(out, flush_rows=1)
    store.add([{'point_id': 'abc', 'status': 'ok', 'p1_peak': 1.0, 'teeth_pinion': 13}])
    (store.parts / 'cut.parquet.tmp').write_bytes(b'PAR1 half a file')  # died mid-write
    # no close(): as after SIGKILL
    rows = read_rows(out)
    assert [r['point_id'] for r in rows] == ['abc'] and rows[0]['p1_peak'] == 1.0
    assert ResultStore(out).close() == 1 and len(pq.read_table(out)) == 1


def test_a_file_that_is_not_a_study_is_refused(tmp_path):
    bad = tmp_path / 'x.parquet'
    bad.write_text('hello')
    assert main(['sweep', '--vary', 'speed=100:200:2', '--out', str(bad)]) == 2


# --- executors ----------------------------------------------------------------------------------
def _sweep_json(capsys, tmp_path, name, *extra):
    out = tmp_path / f'{name}.parquet'
    code = main(['sweep', *GROOVES, '--vary', 'teeth_ring=14,19', '--out', str(out), '--json',
                 '--no-progress', *extra])
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1  # exactly one JSON object
    return json.loads(lines[0]), pq.read_table(out).to_pylist()


def _by_id(rows):
    return {r['point_id']: r for r in rows}


@pytest.mark.slow
def test_local_processes_and_a_local_cluster_give_identical_rows(tmp_path, capsys):
    local, rows_local = _sweep_json(capsys, tmp_path, 'local', '--workers', '2')
    dask, rows_dask = _sweep_json(capsys, tmp_path, 'dask', '--dask', 'local:2')
    assert set(local) == {'points', 'failed', 'seconds', 'points_per_second', 'best'}
    assert local['points'] == 8 and local['failed'] == 4  # teeth_ring 14 is no internal pair
    a, b = _by_id(rows_local), _by_id(rows_dask)
    assert a.keys() == b.keys()
    for key in a:  # NaN == NaN for the invalid rows' metrics: compare as strings
        assert repr(a[key]) == repr(b[key])
    invalid = [r for r in rows_local if r['teeth_ring'] == 14]
    assert all('teeth_ring >= teeth_pinion + 2' in r['status'] for r in invalid)
    assert local['best']['p1_peak']['status'] == 'ok'
    assert local['points_per_second'] > 0 and dask['seconds'] > 0


def test_the_seconds_it_reports_are_the_time_the_command_took(tmp_path):
    """``seconds`` runs from the process start (interpreter, imports, workers) to the file
    closed: a user who times the command sees about that (the exit after it aside)."""
    import time

    began = time.monotonic()
    done = subprocess.run(
        [sys.executable, '-m', 'igp_sim', 'sweep', '--vary', 'groove_outlet_edge=0.001:0.006:2',
         '--out', str(tmp_path / 't.parquet'), '--workers', '1', '--json', '--no-progress'],
        capture_output=True, text=True, check=True)
    took = time.monotonic() - began
    summary = json.loads(done.stdout)
    assert 0.6 * took < summary['seconds'] <= took
    assert summary['points_per_second'] == pytest.approx(2 / summary['seconds'])


def test_process_start_is_before_now_and_not_long_ago():
    """In this process (started whenever the suite began) the start lies before now; in a
    process started just now, its age is that of its interpreter start and imports.
    """
    import subprocess
    import sys
    import time

    from igp_sim.study.sweep import process_start

    assert process_start() <= time.monotonic()
    before = time.monotonic()
    age = float(subprocess.run(
        [sys.executable, '-c', 'import time; from igp_sim.study.sweep import process_start; '
         'print(time.monotonic() - process_start())'],
        check=True, capture_output=True, text=True).stdout)
    assert 0.0 < age <= time.monotonic() - before


@pytest.mark.slow
def test_a_scheduler_started_on_loopback(tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        out = tmp_path / 'remote.parquet'
        code = main(['sweep', '--vary', 'groove_outlet_edge=0.003,0.004', '--out', str(out),
                     '--dask', cluster.scheduler_address, '--no-progress', '--json'])
    assert code == 0
    rows = pq.read_table(out).to_pylist()
    assert [r['status'] for r in rows] == ['ok', 'ok']


def test_unreachable_scheduler_is_a_clear_error(tmp_path, capsys):
    code = main(['sweep', '--vary', 'speed=100,200', '--out', str(tmp_path / 'x.parquet'),
                 '--dask', 'tcp://127.0.0.1:9', '--no-progress'])
    assert code == 2
    assert 'cannot reach the scheduler' in capsys.readouterr().err


# --- rows against simulate, plots ---------------------------------------------------------
def test_sweep_rows_equal_simulate_and_plots(tmp_path, build_model):
    out, plots = tmp_path / 'g.parquet', tmp_path / 'plots'
    assert main(['sweep', *GROOVES, '--out', str(out), '--plot', str(plots), '--workers', '1',
                 '--no-progress']) == 0
    rows = pq.read_table(out).to_pylist()
    assert len(rows) == 4 and all(r['status'] == 'ok' for r in rows)
    for row in rows[::3]:  # two of the four points, against what `igp-sim simulate` runs
        model = build_model(ModelParameters(groove_outlet_edge=row['groove_outlet_edge'],
                                            groove_inlet_edge=row['groove_inlet_edge']))
        ref = cycle_reference(model, model.params.speed, rtol=1e-8, atol=1e-2, points=4001)
        for name in ('p1', 'p2'):
            assert row[f'{name}_peak'] == pytest.approx(np.nanmax(ref[name]), rel=5e-3)
    names = {p.name for p in plots.iterdir()}
    assert {'p1_peak.png', 'p2_peak.png', 'p_min.png', 'cavitation_span.png',
            'loss_power.png', 'pareto.png', 'report.md'} <= names
    report = (plots / 'report.md').read_text()
    assert '![p1_peak](p1_peak.png)' in report and 'groove_outlet_edge' in report


def test_optimize_finds_the_best_feasible_point(tmp_path, capsys):
    out = tmp_path / 'opt.parquet'
    code = main(['optimize', '--vary', 'groove_outlet_edge=0.0015:0.005', '--minimize',
                 'p1_peak', '--subject-to', 'loss_power<=5', '--maxiter', '2',
                 '--popsize', '4', '--workers', '1', '--out', str(out), '--json',
                 '--no-progress'])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    best = report['best']
    assert best['loss_power'] <= 5 and report['value'] == best['p1_peak']
    rows = pq.read_table(out).to_pylist()
    assert len(rows) == report['evaluations'] >= 4
    feasible = [r for r in rows if r['status'] == 'ok' and r['loss_power'] <= 5]
    assert len(feasible) < len(rows)  # the constraint binds
    assert best['p1_peak'] == min(r['p1_peak'] for r in feasible)
    assert 'differential_evolution' in report['method']


def test_ctrl_c_leaves_a_valid_file(tmp_path):
    """SIGINT to the process group (a terminal's Ctrl-C) mid-sweep: exit 130, no traceback,
    the file valid with the finished rows."""
    import os
    import signal
    import time

    out = tmp_path / 'c.parquet'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'igp_sim', 'sweep', '--vary', 'groove_outlet_edge=0.001:0.006:8',
         '--vary', 'groove_inlet_edge=0.001:0.006:8', '--out', str(out), '--workers', '2'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    parts = tmp_path / 'c.parquet.parts'
    deadline = time.monotonic() + 120
    while not (parts.is_dir() and any(parts.glob('*.parquet'))) and proc.poll() is None:
        assert time.monotonic() < deadline, 'no rows written in 120 s'
        time.sleep(0.2)
    try:
        os.killpg(proc.pid, signal.SIGINT)
    except ProcessLookupError:  # it finished (and its process group is gone) first
        pass
    _, err = proc.communicate(timeout=120)
    rows = pq.read_table(out).to_pylist()
    if proc.returncode == 0:  # finished before the signal arrived
        assert len(rows) == 64
        return
    assert proc.returncode == 130
    assert 'Traceback' not in err, err
    assert 0 < len(rows) <= 64 and all(r['status'] == 'ok' for r in rows)
    assert not parts.exists()


# --- --params FILE ---------------------------------------------------------------------------
PARAMS = ('/**:\n  ros__parameters:\n    backlash: 4.0e-05\n    outlet_pressure: 5000000.0\n'
          '    speed: 200.0\n    groove_outlet_edge: 0.005\n    sample_rate: 20000.0\n'
          '    use_sim_time: false\n')


def test_params_file_fixes_every_point_and_set_and_vary_override_it(tmp_path, capsys):
    f = tmp_path / 'pump.yaml'
    f.write_text(PARAMS)
    out = tmp_path / 'p.parquet'
    assert main(['sweep', '--params', str(f), '--vary', 'groove_outlet_edge=0.003,0.004',
                 '--set', 'outlet_pressure=6e6', '--out', str(out), '--workers', '1',
                 '--no-progress', '--json']) == 0
    capsys.readouterr()
    rows = pq.read_table(out).to_pylist()
    assert [r['groove_outlet_edge'] for r in rows] == [0.003, 0.004]  # --vary over the file
    for r in rows:
        assert r['status'] == 'ok'
        assert (r['backlash'], r['speed']) == (4e-5, 200.0)  # from the file
        assert r['outlet_pressure'] == 6e6  # --set over the file
    # the row is simulate's with the same file and overrides
    assert main(['simulate', '--json', '--params', str(f), '--outlet-pressure', '6e6',
                 '--groove-outlet-edge', '0.004']) == 0
    ref = json.loads(capsys.readouterr().out)
    assert ref['parameters']['backlash'] == 4e-5 and ref['parameters']['speed'] == 200.0
    for name in ('p1', 'p2'):
        assert rows[1][f'{name}_peak'] == pytest.approx(ref['pressure'][name]['peak'],
                                                        rel=5e-3)
    # the same points as with the values given by --set: resumed, nothing evaluated again
    assert main(['sweep', '--vary', 'groove_outlet_edge=0.003,0.004', '--set', 'backlash=4e-5',
                 '--set', 'speed=200', '--set', 'outlet_pressure=6e6', '--out', str(out),
                 '--workers', '1', '--no-progress', '--json']) == 0
    again = json.loads(capsys.readouterr().out)
    assert again['points'] == 2 and again['points_per_second'] == 0.0


def test_the_nodes_own_params_file_is_the_defaults():
    from pathlib import Path

    from igp_sim.study.space import params_file, study_space

    pump_yaml = Path(__file__).resolve().parent.parent / 'config' / 'pump.yaml'
    assert params_file(str(pump_yaml)) == {}
    space = study_space((parse_vary('speed=100,200'),), {}, params_file(str(pump_yaml)))
    assert [point_id(p) for p in space.grid()] == [point_id({'speed': 100.0}),
                                                   point_id({'speed': 200.0})]


def test_optimize_evaluates_every_point_over_the_params_file(tmp_path, capsys):
    f = tmp_path / 'flat.yaml'
    f.write_text('backlash: 4.0e-05\noutlet_pressure: 5.0e+6\nteeth_pinion: 13\n')
    out = tmp_path / 'opt.parquet'
    assert main(['optimize', '--params', str(f), '--vary', 'groove_outlet_edge=0.0015:0.005',
                 '--minimize', 'p1_peak', '--maxiter', '1', '--popsize', '2', '--workers', '1',
                 '--out', str(out), '--json', '--no-progress']) == 0
    report = json.loads(capsys.readouterr().out)
    rows = pq.read_table(out).to_pylist()
    assert len(rows) == report['evaluations'] >= 2
    assert all((r['backlash'], r['outlet_pressure']) == (4e-5, 5e6) for r in rows)
    assert all(0.0015 <= r['groove_outlet_edge'] <= 0.005 for r in rows)


@pytest.mark.parametrize('command', ['sweep', 'optimize'])
@pytest.mark.parametrize('text, words', [
    ('backlash: 0.5\n', ["'backlash'", '0.5', 'valid range [0, 0.001] m']),
    ('/**:\n  ros__parameters:\n    teeth_ring: 18.5\n', ["'teeth_ring'", 'not an integer',
                                                          '[8, 400]']),
    ('backlas: 1.0e-5\n', ["'backlas'", 'unknown parameter']),
    ('speed: fast\n', ["'speed'", 'not a number']),
    ('backlash: [0.0\n', ['line 2', 'expected plain YAML']),
])
def test_bad_params_file_names_the_file_the_key_and_the_range(tmp_path, capsys, command,
                                                              text, words):
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    out = tmp_path / 'never.parquet'
    vary = 'speed=100,200' if command == 'sweep' else 'speed=100:200'
    args = [command, '--params', str(f), '--vary', vary, '--no-progress', '--out', str(out)]
    if command == 'optimize':
        args += ['--minimize', 'p1_peak']
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f'igp-sim {command}: error: {f}') and 'Traceback' not in err
    for word in words:
        assert word in err
    assert not out.exists()  # refused before anything ran


def test_missing_params_file_is_named(tmp_path, capsys):
    missing = tmp_path / 'none.yaml'
    assert main(['sweep', '--params', str(missing), '--vary', 'speed=100,200', '--out',
                 str(tmp_path / 'x.parquet'), '--no-progress']) == 2
    err = capsys.readouterr().err
    assert f'--params {missing}' in err and 'No such file' in err


# --- groove edges relative to the gears ------------------------------------------------------
def test_relative_groove_edges_resolve_per_point_from_its_own_gears():
    import math

    from igp_sim.study.relative import Relative

    d = parse_vary('groove_outlet_edge=0.4pb:0.6pb:3')
    assert d.basis == 'pb' and d.values == pytest.approx((0.4, 0.5, 0.6)) and d.unit == 'pb'
    assert parse_set('groove_inlet_edge=1.5module') == ('groove_inlet_edge',
                                                        Relative(1.5, 'module'))
    space = DesignSpace((parse_vary('module=0.002,0.004'), d),
                        dict([parse_set('groove_inlet_edge=1.5module')]))
    for point in space.grid():
        m = point['module']
        pb = math.pi * m * math.cos(math.radians(20))
        assert point['groove_inlet_edge'] == 1.5 * m
        assert min(abs(point['groove_outlet_edge'] / pb - f) for f in (0.4, 0.5, 0.6)) < 1e-12
    assert space.bases == {'module': None, 'groove_outlet_edge': 'pb'}
    # 0.5 pi modules at m = 3 mm is the default edge, to the bit: the same point
    half_pi = DesignSpace((parse_vary(f'groove_outlet_edge={0.5 * math.pi!r}module,0.003'),),
                          {'groove_inlet_edge': Relative(0.5 * math.pi, 'module')})
    assert point_id(next(half_pi.grid())) == point_id({})


@pytest.mark.parametrize('text, words', [
    ('backlash=1pb:2pb:2', "'pb' applies to groove_outlet_edge and groove_inlet_edge only"),
    ('groove_outlet_edge=0.4pb:0.002:2', 'START and STOP must be in the same unit'),
    ('groove_outlet_edge=xpb:1pb:2', 'not a number'),
])
def test_relative_edge_errors_name_the_problem(text, words):
    with pytest.raises(ParameterError, match=words):
        parse_vary(text)


def test_a_module_sweep_warns_of_absolute_edges_and_plots_relative_ones(tmp_path, capsys):
    args = ['sweep', '--vary', 'module=0.0025,0.0035', '--out', str(tmp_path / 'a.parquet'),
            '--workers', '1', '--no-progress', '--json']
    assert main(args) == 0
    err = capsys.readouterr().err
    absolute = [r['p1_peak'] for r in pq.read_table(tmp_path / 'a.parquet').to_pylist()]
    assert absolute[0] > 5 * absolute[1]  # 159 against 17.6 MPa: mostly the groove's doing
    assert 'warning: the study varies module' in err
    assert 'groove_outlet_edge = 4.712 mm' in err and '0.532pb' in err
    plots = tmp_path / 'plots'
    out = tmp_path / 'r.parquet'
    assert main(['sweep', '--vary', 'module=0.0025,0.0035', '--vary',
                 'groove_outlet_edge=0.45pb,0.55pb', '--set', 'groove_inlet_edge=0.532pb',
                 '--out', str(out), '--workers', '1', '--no-progress', '--json', '--plot',
                 str(plots), '--color-scale', 'log']) == 0
    assert 'warning' not in capsys.readouterr().err
    rows = pq.read_table(out).to_pylist()
    assert len(rows) == 4 and all(r['status'] == 'ok' for r in rows)
    # the groove scales with the gears: at one factor the two modules' peaks are within
    # 5 % (15.8 and 70-73 MPa at 0.45 and 0.55 p_b)
    for small, large in ((rows[0], rows[2]), (rows[1], rows[3])):
        assert small['groove_outlet_edge'] / small['module'] == pytest.approx(
            large['groove_outlet_edge'] / large['module'])
        assert small['p1_peak'] == pytest.approx(large['p1_peak'], rel=0.05)
    assert (plots / 'p1_peak.png').exists()  # a grid of module x factor: heat maps
    report = (plots / 'report.md').read_text()
    assert '0.45, 0.55 x p_b' in report and 'base pitch' in report


def test_log_colour_scale_of_the_heat_maps():
    import numpy as np
    from matplotlib.colors import LogNorm, SymLogNorm

    from igp_sim.study.plots import _norm

    assert _norm(np.array([10.0, 665.0, np.nan]), log=False) is None
    positive = _norm(np.array([10.0, 665.0, np.nan]), log=True)
    assert isinstance(positive, LogNorm) and (positive.vmin, positive.vmax) == (10.0, 665.0)
    assert isinstance(_norm(np.array([-0.2, 0.0, 0.5]), log=True), SymLogNorm)
