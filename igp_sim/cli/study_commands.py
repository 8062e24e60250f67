"""``igp-sim sweep`` and ``igp-sim optimize``: design studies over the parameter table."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from igp_sim.study.limits import MAX_POINTS, WORKER_WAIT
from igp_sim.study.relative import gear_scale_warning
from igp_sim.study.space import (
    SAMPLINGS,
    DesignSpace,
    params_file,
    parse_set,
    parse_vary,
    study_space,
)

_EXECUTION = ('execution: --workers N local processes (default: all cores), --dask ADDRESS a '
              'running Dask scheduler, --dask local:N a LocalCluster of N processes on '
              '127.0.0.1')


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument('--params', metavar='FILE.yaml',
                   help='parameter file, as simulate and pump_node read it (flat name: value '
                        'or a ROS 2 params file such as config/pump.yaml; the node\'s own '
                        'parameters in it are ignored): the model parameters of every point; '
                        '--set and --vary override it')
    p.add_argument('--set', dest='fixed', action='append', default=[], metavar='NAME=VALUE',
                   help='fix a parameter for every point, over --params (speed may be given '
                        'in rpm; a groove edge in modules or base pitches, e.g. '
                        'groove_inlet_edge=0.532pb)')
    run = p.add_argument_group('execution', _EXECUTION)
    run.add_argument('--workers', type=int, default=None, metavar='N',
                     help='local worker processes [all cores]')
    run.add_argument('--dask', metavar='ADDRESS',
                     help='Dask scheduler address, or local:N for a LocalCluster')
    run.add_argument('--worker-wait', type=float, default=WORKER_WAIT, metavar='SECONDS',
                     help='with --dask: how long to wait for a live worker, at the start '
                          'or after the cluster lost them all, before stopping with the '
                          'finished rows kept [%(default)g]')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.add_argument('--no-progress', dest='progress', action='store_false',
                   help='no progress bar on stderr')


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` and ``optimize`` sub-commands."""
    p = sub.add_parser(
        'sweep', help='evaluate a grid or Latin hypercube of design points',
        description='Steady-state trapped-pressure metrics for many design points: any model '
                    'parameter may be varied; rows go to a Parquet file as they complete '
                    '(re-run with the same --out to resume). Invalid combinations are '
                    'recorded with their reason. SI units; pressures gauge.')
    p.add_argument('--vary', action='append', default=[], metavar='NAME=START:STOP:N',
                   help='vary a parameter over N values from START to STOP (or NAME=A,B,C); '
                        'speed values may carry rpm, e.g. speed=1000rpm:3000rpm:3; groove '
                        'edges may be relative to each point\'s gears, in modules or base '
                        'pitches: groove_outlet_edge=0.4pb:0.7pb:4 or =1.2module,1.6module')
    p.add_argument('--sample', choices=SAMPLINGS, default='grid',
                   help='grid: every combination; lhs: --points Latin hypercube samples '
                        '[%(default)s]')
    p.add_argument('--points', type=int, default=None, metavar='N',
                   help='number of points of --sample lhs')
    p.add_argument('--seed', type=int, default=0, help='seed of --sample lhs [0]')
    p.add_argument('--max-points', type=int, default=MAX_POINTS, metavar='N',
                   help='refuse a study of more points (also refused: more than half the '
                        'available memory holds) [%(default)s]')
    p.add_argument('--out', required=True, metavar='FILE.parquet',
                   help='result file (resumed if it exists)')
    p.add_argument('--plot', metavar='DIR', help='write figures and report.md to DIR')
    p.add_argument('--color-scale', choices=('linear', 'log'), default='linear',
                   help='colour scale of the heat maps: log when a few extreme points '
                        '(a 600 MPa peak) would darken the rest (p_min: symmetric log) '
                        '[%(default)s]')
    _add_common(p)
    p.set_defaults(func=run_sweep_command)

    o = sub.add_parser(
        'optimize', help='minimise a metric over varied parameters, with constraints',
        description='Minimise a steady-state metric over the varied parameters with '
                    "scipy's differential evolution, the population evaluated on the chosen "
                    'executor; constraints on any metric. Prints the optimum and how it was '
                    'found.')
    o.add_argument('--vary', action='append', default=[], metavar='NAME=LOW:HIGH',
                   help='a parameter and its bounds (speed may be given in rpm)')
    o.add_argument('--minimize', required=True, metavar='METRIC',
                   help='metric to minimise (p1_peak, p2_peak, peak, cavitation_span, '
                        'loss_power; -p_min maximises p_min)')
    o.add_argument('--subject-to', dest='constraints', action='append', default=[],
                   metavar='"METRIC<=VALUE"', help='constraint (<=, >=, <, >) on a metric')
    o.add_argument('--maxiter', type=int, default=15, help='generations at most [15]')
    o.add_argument('--popsize', type=int, default=8,
                   help='population per varied parameter [8]')
    o.add_argument('--seed', type=int, default=0, help='random seed [0]')
    o.add_argument('--out', metavar='FILE.parquet', help='also store every evaluated point')
    _add_common(o)
    o.set_defaults(func=run_optimize_command)


def _space(args: argparse.Namespace, ranges: bool = False) -> DesignSpace:
    file_values = params_file(args.params) if args.params else None
    fixed = dict(parse_set(text) for text in args.fixed)
    if ranges:
        from igp_sim.study.optimize import parse_bounds
        dims = tuple(parse_bounds(text) for text in args.vary)
    else:
        dims = tuple(parse_vary(text) for text in args.vary)
    space = study_space(dims, fixed, file_values, args.params)
    warning = gear_scale_warning(space.bases, space.fixed)
    if warning:
        print(f'igp-sim {args.command}: {warning}', file=sys.stderr)
    return space


def run_sweep_command(args: argparse.Namespace) -> int:
    """Run the sweep, print its summary, write the plots."""
    from igp_sim.study.executors import NoWorkersError, make_executor
    from igp_sim.study.limits import check_size
    from igp_sim.study.store import ResultStore
    from igp_sim.study.sweep import clip_mode, process_start, run_sweep

    started = process_start()  # the time it took is the command's, imports and workers in
    space = _space(args)
    total = check_size(space, args.sample, args.points, args.max_points)
    points = space.sample(args.sample, args.points, args.seed)
    store = ResultStore(args.out)
    executor = None
    try:
        executor = make_executor(args.workers, args.dask, args.worker_wait)
        result = run_sweep(points, executor, store, clip_mode(space.names), args.progress,
                           started, total)
    except NoWorkersError as exc:
        kept = len(store.finished_ids())
        print(f'igp-sim sweep: error: {exc}; the {kept} finished rows are kept in '
              f'{args.out}', file=sys.stderr)
        return 3
    finally:
        if executor is not None:
            executor.close()
    summary = result.summary()
    if args.plot:
        from igp_sim.study.plots import write_report
        write_report(result.rows, space, args.plot, summary=summary,
                     executor=executor.description, log=args.color_scale == 'log')
    if args.json:
        json.dump(_clean(summary), sys.stdout, allow_nan=False)
        sys.stdout.write('\n')
    else:
        _print_summary(summary, space, result, executor.description, args)
    return 0


def _print_summary(summary: dict[str, Any], space: DesignSpace, result: Any,
                   executor: str, args: argparse.Namespace) -> None:
    print(f"{summary['points']} points ({summary['failed']} not ok), {result.evaluated} "
          f"evaluated now in {summary['seconds']:.2f} s on {executor} "
          f"({summary['points_per_second']:.1f} points/s); rows in {args.out}")
    for metric, row in summary['best'].items():
        where = ', '.join(f'{n}={row[n]:.6g}' for n in space.names)
        print(f"  best {metric:<16} {row[metric]:.6g}  at {where}")
    if args.plot:
        print(f'  figures and report.md in {args.plot}')


def run_optimize_command(args: argparse.Namespace) -> int:
    """Run the optimisation and print the optimum."""
    from igp_sim.study.executors import make_executor
    from igp_sim.study.optimize import optimize, parse_constraint, parse_objective

    space = _space(args, ranges=True)
    objective = parse_objective(args.minimize)
    constraints = [parse_constraint(text) for text in args.constraints]
    executor = make_executor(args.workers, args.dask, args.worker_wait)
    try:
        report = optimize(space, objective, constraints, executor, maxiter=args.maxiter,
                          popsize=args.popsize, seed=args.seed, out=args.out,
                          progress=args.progress)
    finally:
        executor.close()
    if args.json:
        json.dump(_clean(report), sys.stdout, allow_nan=False)
        sys.stdout.write('\n')
        return 0
    best = report['best']
    if best is None:
        print(f"no feasible point found in {report['evaluations']} evaluations "
              f"({report['method']})")
        return 1
    print(f"optimum: {report['objective']} = {report['value']:.6g} at "
          + ', '.join(f'{n}={best[n]:.6g}' for n in space.names))
    print(f"  constraints: {', '.join(report['constraints']) or 'none'} (all met)")
    print(f"  found by {report['method']}: {report['evaluations']} evaluations, "
          f"{report['generations']} generations, {report['seconds']:.1f} s on "
          f"{executor.description}; {report['message']}")
    metrics = ', '.join(f'{k}={best[k]:.6g}' for k in
                        ('p1_peak', 'p2_peak', 'p_min', 'cavitation_span', 'loss_power'))
    print(f'  metrics: {metrics}')
    return 0


def _clean(value: Any) -> Any:
    """JSON-ready: NaN and infinities as null, numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, 'item') and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
