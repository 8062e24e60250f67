"""Design studies under hostile conditions: a Dask cluster without workers, a killed command's
worker processes, an ``--out`` that cannot be a study file, a full disk, a file of another
version, missing metrics as null."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from igp_sim.cli.main import main
from igp_sim.study import provenance
from igp_sim.study.executors import DaskExecutor, NoWorkersError
from igp_sim.study.space import DesignSpace, parse_vary
from igp_sim.study.store import SCHEMA, ResultStore
from igp_sim.study.sweep import run_sweep

EDGES = ['--vary', 'groove_outlet_edge=0.002:0.006:3', '--vary', 'groove_inlet_edge=0.003,0.005']


@pytest.fixture(scope='module')
def empty_scheduler():
    """A Dask scheduler on 127.0.0.1 (in this process) with no worker of its own."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, protocol='tcp', host='127.0.0.1',
                      dashboard_address=None, silence_logs=40) as cluster:
        yield cluster.scheduler_address


def _children(pid):
    """Pids of the live (not zombie) processes whose parent is ``pid``."""
    out = []
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != 'Z':
            out.append(int(stat.parent.name))
    return out


def _alive(pid):
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return False
    return fields[0] != 'Z'


# --- Dask without workers ---------------------------------------------------------------------
def test_a_scheduler_without_workers_stops_with_a_message(tmp_path, capsys, empty_scheduler):
    out = tmp_path / 'none.parquet'
    began = time.monotonic()
    code = main(['sweep', '--vary', 'speed=100,200', '--out', str(out), '--dask',
                 empty_scheduler, '--worker-wait', '1', '--no-progress'])
    took = time.monotonic() - began
    err = capsys.readouterr().err
    assert code == 3 and 'Traceback' not in err
    assert 'the 0 finished rows are kept' in err
    assert 'no live worker for 1 s (--worker-wait)' in err and empty_scheduler in err
    assert took < 15


def _dask_worker(address):
    """A ``dask worker`` process (no nanny, one thread) on 127.0.0.1 for ``address``."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).resolve().parent.parent), os.environ.get('PYTHONPATH', '')]))
    return subprocess.Popen([str(Path(sys.executable).with_name('dask')), 'worker', address,
                             '--nthreads', '1', '--no-nanny', '--host', '127.0.0.1',
                             '--no-dashboard'], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def test_losing_one_worker_then_the_last_keeps_the_rows(tmp_path, empty_scheduler):
    """Two real ``dask worker`` processes on the scheduler: the first SIGKILLed once rows
    have come back (the other takes over its batches), the last a little later: the sweep
    stops within the wait, the file holds every row finished before."""
    workers = [_dask_worker(empty_scheduler), _dask_worker(empty_scheduler)]
    try:
        executor = DaskExecutor(empty_scheduler, worker_wait=60)  # waits for one to join
        deadline = time.monotonic() + 60
        while len(executor._live_workers()) < 2:
            assert time.monotonic() < deadline, 'the second worker did not join'
            time.sleep(0.2)
        executor.worker_wait = 1.0
        got = []

        class Killing:
            workers = 2

            def run(self, work, clip):
                for i, result in enumerate(executor.run(work, clip)):
                    got.append(len(result[0]))
                    if i in (0, 2):  # the first worker, then the last
                        workers[i // 2].kill()
                        workers[i // 2].wait()
                    yield result

        space = DesignSpace((parse_vary('groove_outlet_edge=0.002:0.006:10'),
                             parse_vary('groove_inlet_edge=0.003:0.005:10')))
        out = tmp_path / 'lost.parquet'
        began = time.monotonic()
        with pytest.raises(NoWorkersError, match='no live worker for 1 s'):
            run_sweep(list(space.grid()), Killing(), ResultStore(out, flush_rows=1),
                      clip=True, progress=False)
        assert time.monotonic() - began < 60
        executor.close()
    finally:
        for worker in workers:
            worker.kill()
            worker.wait()
    rows = pq.read_table(out).to_pylist()
    assert len(got) >= 3 and len(rows) == sum(got) < 100
    assert all(r['status'] == 'ok' for r in rows)


# --- local workers of a killed command ------------------------------------------------------
def test_local_workers_end_when_the_command_is_killed(tmp_path):
    out = tmp_path / 'k.parquet'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'igp_sim', 'sweep', '--vary', 'groove_outlet_edge=0.001:0.006:12',
         '--vary', 'groove_inlet_edge=0.001:0.006:12', '--out', str(out), '--workers', '2',
         '--no-progress'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(_children(proc.pid)) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, 'no workers started'
            time.sleep(0.1)
        workers = _children(proc.pid)
        time.sleep(1.0)  # the workers are busy with batches
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 10
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = [w for w in workers if _alive(w)]
    finally:
        proc.kill()
    for w in left:  # do not leave them running whatever the outcome
        os.kill(w, signal.SIGKILL)
    assert not left, f'worker processes {left} outlived the killed command'


def test_a_local_worker_killed_mid_sweep_stops_it_with_the_rows_kept(tmp_path):
    from igp_sim.study.executors import LocalExecutor

    executor = LocalExecutor(2)

    class KillingOneWorker:
        workers = 2

        def run(self, work, clip):
            for i, result in enumerate(executor.run(work, clip)):
                if i == 0:
                    os.kill(next(iter(executor._pool._processes)), signal.SIGKILL)
                yield result

    space = DesignSpace((parse_vary('groove_outlet_edge=0.002:0.006:8'),
                         parse_vary('groove_inlet_edge=0.003:0.005:8')))
    out = tmp_path / 'k.parquet'
    with pytest.raises(NoWorkersError, match='a local worker process died'):
        run_sweep(list(space.grid()), KillingOneWorker(), ResultStore(out, flush_rows=1),
                  clip=True, progress=False)
    executor.close()
    rows = pq.read_table(out).to_pylist()
    assert 0 < len(rows) < 64 and all(r['status'] == 'ok' for r in rows)


# --- --out that cannot be a study file, a full disk ------------------------------------------
def test_out_onto_a_directory_or_another_parquet_file_is_refused(tmp_path, capsys):
    directory = tmp_path / 'adir'
    directory.mkdir()
    assert main(['sweep', '--vary', 'speed=100,200', '--out', str(directory),
                 '--no-progress']) == 2
    err = capsys.readouterr().err
    assert f'--out {directory}: is a directory' in err and 'Traceback' not in err
    other = tmp_path / 'other.parquet'
    pq.write_table(pa.table({'a': [1, 2]}), other)
    assert main(['sweep', '--vary', 'speed=100,200', '--out', str(other),
                 '--no-progress']) == 2
    err = capsys.readouterr().err
    assert 'not the Parquet file of a study' in err and 'point_id' in err
    assert pq.read_table(other).column_names == ['a']  # left as it was


def test_a_full_disk_names_the_file(tmp_path, capsys, monkeypatch):
    def full(table, where, **kw):
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr(pq, 'write_table', full)
    out = tmp_path / 'full.parquet'
    code = main(['sweep', '--vary', 'speed=100,200', '--out', str(out), '--workers', '1',
                 '--no-progress'])
    err = capsys.readouterr().err
    assert code == 2 and 'Traceback' not in err
    assert f'cannot write {out}' in err and 'No space left on device' in err
    assert not list(tmp_path.glob('*.tmp'))


# --- provenance, resume across versions, null metrics ----------------------------------------
def test_the_file_records_its_provenance_as_json_and_missing_metrics_as_null(tmp_path):
    out = tmp_path / 'm.parquet'
    assert main(['sweep', '--vary', 'teeth_ring=14,19', '--out', str(out), '--workers', '1',
                 '--no-progress', '--json']) == 0
    metadata = pq.read_schema(out).metadata
    study = json.loads(metadata[b'igp_sim.study'])
    import igp_sim

    assert study['package_version'] == igp_sim.__version__
    assert study['source_digest'] == provenance.source_digest()
    assert len(study['source_digest']) == 64 and study['variant'] == 'consistent'
    assert study['created'] <= study['written'] and study['command']
    assert json.loads(metadata[b'igp_sim.units'])['p1_peak'] == 'Pa'
    table = pq.read_table(out)
    assert table.column('p1_peak').null_count == 1  # teeth_ring 14: invalid, no metrics
    assert pc.max(table.column('p1_peak')).as_py() > 1e6  # an aggregate ignores the null


def test_a_resume_by_another_version_is_refused(tmp_path, capsys, monkeypatch):
    out = tmp_path / 'v.parquet'
    monkeypatch.setattr(provenance, 'source_digest', lambda: 'ab' * 32)
    assert main(['sweep', '--vary', 'speed=100,200', '--out', str(out), '--workers', '1',
                 '--no-progress']) == 0
    monkeypatch.undo()
    capsys.readouterr()
    assert main(['sweep', '--vary', 'speed=100,200,300', '--out', str(out), '--workers', '1',
                 '--no-progress']) == 2
    err = capsys.readouterr().err
    assert 'holds rows of another version (source_digest abababababab' in err
    assert 'give another --out' in err and len(pq.read_table(out)) == 2
    # a file written before versions were recorded
    old = tmp_path / 'old.parquet'
    pq.write_table(pa.Table.from_pylist([], schema=SCHEMA), old)
    assert main(['sweep', '--vary', 'speed=100,200', '--out', str(old), '--no-progress']) == 2
    assert 'without a recorded igp_sim version' in capsys.readouterr().err


# --- the size of a study, known and bounded before it starts ----------------------------------
@pytest.mark.parametrize('vary, extra, asked, size', [
    (['speed=100:200:10000000'], [], 'a grid of 10000000 speed', '10,000,000'),
    (['speed=100:200:1000', 'backlash=0:6e-5:1000', 'groove_outlet_edge=0.001:0.006:1000'], [],
     'a grid of 1000 speed x 1000 backlash x 1000 groove_outlet_edge', '1,000,000,000'),
    (['speed=100:200:2', 'backlash=0:6e-5:2'], ['--sample', 'lhs', '--points', '100000000'],
     '--sample lhs --points 100000000 over speed, backlash', '100,000,000'),
])
def test_an_oversized_study_is_refused_with_its_size_before_anything_is_made(
        tmp_path, capsys, vary, extra, asked, size):
    import tracemalloc

    out = tmp_path / 'big.parquet'
    args = ['sweep', *sum((['--vary', v] for v in vary), []), *extra, '--out', str(out),
            '--no-progress']
    tracemalloc.start()
    began = time.monotonic()
    code = main(args)
    took = time.monotonic() - began
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    err = capsys.readouterr().err
    assert code == 2 and 'Traceback' not in err
    assert f'{asked} is {size} points; the limit is 1,000,000 points (--max-points)' in err
    assert peak < 50e6 and not out.exists()  # nothing generated: a few MB at most
    assert took < 60


def test_the_limit_can_be_set_and_memory_bounds_it(tmp_path, capsys, monkeypatch):
    from igp_sim.study import limits

    args = ['sweep', '--vary', 'speed=100:200:3', '--out', str(tmp_path / 's.parquet'),
            '--no-progress', '--workers', '1']
    assert main([*args, '--max-points', '2']) == 2
    assert 'a grid of 3 speed is 3 points; the limit is 2 points' in capsys.readouterr().err
    monkeypatch.setattr(limits, 'available_memory', lambda: 5 * limits.BYTES_PER_POINT)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert 'the limit is 2 points (half of the 0.0 GiB of memory available' in err


def test_points_are_generated_as_the_sweep_takes_them(tmp_path, monkeypatch):
    from igp_sim.study import sweep
    from igp_sim.study.executors import LocalExecutor

    monkeypatch.setattr(sweep, 'CHUNK', 2)
    space = DesignSpace((parse_vary('groove_outlet_edge=0.002:0.006:5'),))
    drawn = []

    def points():
        for point in space.grid():
            drawn.append(point)
            yield point

    seen = []

    class Watching(LocalExecutor):
        def run(self, work, clip):
            seen.append(len(drawn))
            yield from super().run(work, clip)

    result = sweep.run_sweep(points(), Watching(1), ResultStore(tmp_path / 'g.parquet'),
                             clip=True, progress=False, total=space.size())
    assert seen == [2, 4, 5] and len(result.rows) == 5


def test_the_progress_of_a_resumed_study_counts_only_what_is_left(tmp_path, capsys):
    out = tmp_path / 'p.parquet'
    args = ['sweep', '--out', str(out), '--workers', '1', '--json']
    assert main([*args, '--vary', 'speed=100,200', '--no-progress']) == 0
    capsys.readouterr()
    assert main([*args, '--vary', 'speed=100,200,300']) == 0  # a pipe: one line at the end
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines and lines[-1].split()[1] == '1/1'


@pytest.mark.slow
def test_a_local_cluster_beside_another_dask_on_8787_says_nothing(recwarn):
    """Another Dask's dashboard on 8787: the local cluster takes a free port, no warning."""
    import socket

    from igp_sim.study.executors import DaskExecutor

    with socket.socket() as other:
        other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            other.bind(('127.0.0.1', 8787))
        except OSError:
            pass  # already taken by something else: the same situation
        other.listen()
        executor = DaskExecutor('local:1')
        executor.close()
    assert not [w for w in recwarn if 'already in use' in str(w.message)]
