"""Speed and accuracy of design studies (``igp-sim sweep``), on the paper's gear set.

    python benchmarks/sweep.py          # a readable table
    python benchmarks/sweep.py --json   # one JSON object

- ``grooves``: points per core-second when only the groove edges change (a grid of outlet x
  inlet edges; clip mode: the cells' polygons of the geometry built once, each design clipped
  from them), in one process: ``steady`` without, ``with_setup`` with the one-time polygons;
- ``ports_speed``: the same when only port pressures and speed change (``with_parameters``);
- ``geometry``: points per core-second when the gear geometry changes at every point
  (backlash and shift of the pinion: the gears, cells and groove tables generated anew; only
  the ring's rack envelope, which these leave unchanged, is memoised, ~3 % of a build);
- ``parallel``: a groove sweep on a pool of 1 and of 2 local worker processes (wall time of
  the whole ``run_sweep``, pool start-up and each worker's first geometry included, best of
  ``--repeats``) and on a Dask
  ``LocalCluster`` of 2 workers on 127.0.0.1 (cluster start-up not included); efficiency =
  speed-up / 2. On a shared machine the wall time also measures the other jobs: ``cpu_ratio``
  (the workers' CPU seconds with 2 workers over those with 1: 1.0 = no parallel overhead;
  ``cpu_efficiency`` = 1 / cpu_ratio, the efficiency if each worker had a core of its own)
  and ``workers_2_core_share`` (how much of two cores the two workers got) tell them apart;
- ``accuracy``: the largest relative difference of p1/p2 peaks from ``igp-sim simulate``
  (scipy Radau, rtol 1e-8) over a few sampled points of each kind.

CPU times are of this process (``time.process_time``) or, for the workers, what they report.
The machine may be shared: run it twice and read the better figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from igp_sim.core.cycle import simulate_cycle  # noqa: E402
from igp_sim.core.pressure import PressureModel  # noqa: E402
from igp_sim.parameters import ModelParameters  # noqa: E402
from igp_sim.study.executors import DaskExecutor, LocalExecutor  # noqa: E402
from igp_sim.study.grooves import ModelCache  # noqa: E402
from igp_sim.study.metrics import evaluate  # noqa: E402
from igp_sim.study.store import ResultStore  # noqa: E402
from igp_sim.study.sweep import run_sweep  # noqa: E402


def groove_points(n: int) -> list[dict[str, Any]]:
    """An n x n grid of outlet x inlet groove edges, 1 .. 6 mm."""
    edges = np.linspace(0.001, 0.006, n)
    return [{'groove_outlet_edge': float(a), 'groove_inlet_edge': float(b)}
            for a in edges for b in edges]


def port_points(n: int) -> list[dict[str, Any]]:
    """An n x n grid of speed (500 .. 6000 rpm) x outlet pressure (1 .. 20 MPa)."""
    return [{'speed': float(w), 'outlet_pressure': float(p)}
            for w in np.linspace(52.4, 628.3, n) for p in np.linspace(1e6, 2e7, n)]


def geometry_points(n: int) -> list[dict[str, Any]]:
    """n gear geometries: backlash 20 .. 100 um and pinion shift 0.40 .. 0.46."""
    return [{'backlash': float(b), 'shift_pinion': float(x)}
            for b, x in zip(np.linspace(2e-5, 1e-4, n), np.linspace(0.40, 0.46, n))]


def rate(points: Sequence[dict[str, Any]], clip: bool) -> dict[str, float]:
    """Points per core-second in this process: first point (setup) apart, and all."""
    cache = ModelCache(clip=clip)
    start = time.process_time()
    rows = [evaluate(points[0], cache)]
    setup = time.process_time() - start
    rows += [evaluate(p, cache) for p in points[1:]]
    total = time.process_time() - start
    steady = (len(points) - 1) / max(total - setup, 1e-9)
    bad = [r['status'] for r in rows if r['status'] != 'ok']
    return {'points': len(points), 'steady': steady, 'with_setup': len(points) / total,
            'first_point_seconds': setup, 'not_ok': len(bad)}


def parallel(points: Sequence[dict[str, Any]], dask: bool, repeats: int) -> dict[str, float]:
    """Wall time of the same clip-mode sweep on a pool of 1 and of 2 local processes (and a
    LocalCluster of 2), best of ``repeats`` (alternating, so that a burst of load elsewhere
    hits both)."""
    out: dict[str, float] = {}
    runs = [('workers_1', lambda: LocalExecutor(1, pool=True)),
            ('workers_2', lambda: LocalExecutor(2))]
    if dask:
        runs.append(('dask_local_2', lambda: DaskExecutor('local:2')))
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(repeats):
            for name, make in runs:
                executor = make()
                try:
                    result = run_sweep(points, executor,
                                       ResultStore(Path(tmp) / f'{name}-{repeat}.parquet'),
                                       clip=True, progress=False)
                finally:
                    executor.close()
                if result.seconds < out.get(f'{name}_seconds', float('inf')):
                    out[f'{name}_seconds'] = result.seconds
                    out[f'{name}_points_per_second'] = result.evaluated / result.seconds
                    out[f'{name}_cpu_seconds'] = result.cpu_seconds
    out['speedup'] = out['workers_1_seconds'] / out['workers_2_seconds']
    out['efficiency'] = out['speedup'] / 2.0
    # the share of two cores the two workers got (the rest went to other jobs on the machine)
    out['workers_2_core_share'] = out['workers_2_cpu_seconds'] / (2 * out['workers_2_seconds'])
    out['cpu_ratio'] = out['workers_2_cpu_seconds'] / out['workers_1_cpu_seconds']
    # the efficiency the CPU seconds imply if each worker had a core of its own (balanced
    # batches): wall time ~ CPU seconds / workers
    out['cpu_efficiency'] = 1.0 / out['cpu_ratio']
    out['points'] = len(points)
    return out


def accuracy(samples: Sequence[dict[str, Any]]) -> float:
    """Largest relative difference of the p1/p2 peaks from the Radau cycle."""
    worst = 0.0
    cache = ModelCache(clip=True)
    for point in samples:
        row = evaluate(point, cache)
        ref = simulate_cycle(PressureModel.build(ModelParameters().replace(**point)))
        for name in ('p1', 'p2'):
            peak = ref.peak(name)[0]
            worst = max(worst, abs(row[f'{name}_peak'] - peak) / abs(peak))
    return worst


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--grid', type=int, default=20,
                        help='n of the n x n groove and port grids [20]')
    parser.add_argument('--geometries', type=int, default=8, help='geometries [8]')
    parser.add_argument('--parallel-grid', type=int, default=40,
                        help='n of the n x n groove grid of the parallel runs [40]')
    parser.add_argument('--no-dask', action='store_true', help='skip the LocalCluster run')
    parser.add_argument('--repeats', type=int, default=2,
                        help='repeats of the parallel runs, best taken [2]')
    args = parser.parse_args(argv)
    evaluate({}, ModelCache())  # load the compiled code
    results: dict[str, Any] = {
        'grooves': rate(groove_points(args.grid), clip=True),
        'ports_speed': rate(port_points(args.grid), clip=False),
        'geometry': rate(geometry_points(args.geometries), clip=False),
        'parallel': parallel(groove_points(args.parallel_grid), dask=not args.no_dask,
                             repeats=args.repeats),
    }
    results['geometry']['steady'] = results['geometry']['with_setup']  # every point is new
    sampled = [groove_points(4)[5], groove_points(4)[10], port_points(3)[7],
               geometry_points(3)[2]]
    results['accuracy'] = {'points': len(sampled), 'peak_error': accuracy(sampled)}
    if args.json:
        print(json.dumps(results))
        return 0
    print('igp_sim design studies, paper gear set (points per core-second, one process)')
    for key, label in (('grooves', 'groove edges only'), ('ports_speed', 'ports and speed'),
                       ('geometry', 'gear geometry')):
        r = results[key]
        print(f'  {label:<18} {r["steady"]:8.1f} steady, {r["with_setup"]:8.1f} with setup '
              f'({r["points"]} points, first {r["first_point_seconds"]:.2f} s)')
    p = results['parallel']
    line = (f'  parallel ({p["points"]} groove points, wall): 1 worker '
            f'{p["workers_1_points_per_second"]:.1f}/s, 2 workers '
            f'{p["workers_2_points_per_second"]:.1f}/s, efficiency {p["efficiency"] * 100:.0f} %')
    if 'dask_local_2_points_per_second' in p:
        line += f', LocalCluster(2) {p["dask_local_2_points_per_second"]:.1f}/s'
    print(line)
    print(f'    CPU seconds 2 workers / 1 worker: {p["cpu_ratio"]:.2f} (efficiency with a core '
          f'per worker: {p["cpu_efficiency"] * 100:.0f} %); share of 2 cores the 2 workers '
          f'got: {p["workers_2_core_share"] * 100:.0f} %')
    print(f'  largest peak difference from igp-sim simulate over '
          f'{results["accuracy"]["points"]} points: '
          f'{results["accuracy"]["peak_error"] * 100:.3f} %')
    return 0


if __name__ == '__main__':
    sys.exit(main())
