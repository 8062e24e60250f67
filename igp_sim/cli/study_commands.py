"""``igp-sim sweep``, ``optimize``, ``sensitivity`` and ``tolerance``: design studies over the
parameter table.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
from pathlib import Path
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


def _add_files(p: argparse.ArgumentParser, what: str, plots: str) -> None:
    """--seed, --max-points, --out and --plot of a study that samples ``what``."""
    p.add_argument('--seed', type=int, default=0, help='random seed [0]')
    p.add_argument('--max-points', type=int, default=MAX_POINTS, metavar='N',
                   help=f'refuse a study of more {what} (also refused: more than half the '
                        'available memory holds) [%(default)s]')
    p.add_argument('--out', required=True, metavar='FILE.parquet',
                   help=f'study file of the {what} (resumed if it exists)')
    p.add_argument('--plot', metavar='DIR', help=f'{plots} and report.md in DIR')


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sweep``, ``optimize``, ``sensitivity`` and ``tolerance`` sub-commands."""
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
    _add_files(p, 'points', 'figures')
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
    o.add_argument('--minimize', required=True, action='append', metavar='METRIC',
                   help='metric to minimise (p1_peak, p2_peak, peak, cavitation_span, '
                        'loss_power, flow_ripple, torque_ripple, cross_port_flow; -p_min '
                        'maximises p_min, -volumetric_efficiency the efficiency); given twice '
                        'or more: several objectives at once (NSGA-II), the Pareto set the '
                        'result')
    o.add_argument('--subject-to', dest='constraints', action='append', default=[],
                   metavar='"METRIC<=VALUE"', help='constraint (<=, >=, <, >) on a metric')
    o.add_argument('--maxiter', type=int, default=15, help='generations at most [15]')
    o.add_argument('--popsize', type=int, default=8,
                   help='population per varied parameter [8]')
    o.add_argument('--seed', type=int, default=0, help='random seed [0]')
    o.add_argument('--out', metavar='FILE.parquet', help='also store every evaluated point')
    o.add_argument('--pareto', metavar='FILE.parquet',
                   help='several objectives: write the Pareto set to this study file '
                        '(replaced if it is one)')
    o.add_argument('--plot', metavar='DIR',
                   help='several objectives: the Pareto front figure and report.md in DIR')
    _add_common(o)
    o.set_defaults(func=run_optimize_command)

    metrics_help = ('metrics to analyse, comma-separated [p1_peak,p2_peak,p_min,'
                    'cavitation_span,loss_power]')
    s = sub.add_parser(
        'sensitivity', help='Morris screening or Sobol indices of the metrics',
        description='Global sensitivity of the steady-state metrics to parameters varied '
                    'uniformly over ranges: Morris screening (mu*, sigma) or Sobol first '
                    'and total indices, with SALib; the runs on the chosen executor, stored '
                    'in a resumable study file.')
    s.add_argument('--vary', action='append', default=[], metavar='NAME=LOW:HIGH',
                   help='a parameter and its range (rpm for speed; module or pb for a '
                        'groove edge)')
    s.add_argument('--method', choices=('morris', 'sobol'), default='morris',
                   help='morris: a ranking in (D+1) runs per trajectory; sobol: variance '
                        'shares in N (D+2) runs [%(default)s]')
    s.add_argument('--samples', type=int, default=None, metavar='N',
                   help='Morris trajectories [10] or Sobol base points, a power of 2 [64]')
    s.add_argument('--metrics', default=None, metavar='LIST', help=metrics_help)
    _add_files(s, 'runs', 'bar charts')
    _add_common(s)
    s.set_defaults(func=run_sensitivity_command)

    t = sub.add_parser(
        'tolerance', help='propagate tolerances (distributions) to the metrics',
        description='Manufacturing tolerances and operating scatter as distributions of '
                    'parameters, propagated by Monte Carlo or a Latin hypercube to the '
                    'distribution of each metric and the probability of exceeding limits, '
                    'with 95 % intervals.')
    t.add_argument('--dist', action='append', default=[], metavar='NAME=KIND:ARGS',
                   help='a distribution: normal:MEAN:SD, truncnormal:MEAN:SD:LOW:HIGH, '
                        'uniform:LOW:HIGH or triangular:LOW:MODE:HIGH (SI; rpm for speed; '
                        'module or pb for a groove edge)')
    t.add_argument('--samples', type=int, default=1000, metavar='N',
                   help='points drawn [%(default)s]')
    t.add_argument('--design', choices=('mc', 'lhs'), default='mc',
                   help='mc: independent draws; lhs: a Latin hypercube [%(default)s]')
    t.add_argument('--limit', action='append', default=[], metavar='"METRIC>VALUE"',
                   help='a limit (>, >=, <, <=) whose probability is estimated, e.g. '
                        '"p1_peak>40e6"')
    t.add_argument('--metrics', default=None, metavar='LIST', help=metrics_help)
    _add_files(t, 'points', 'histograms')
    _add_common(t)
    t.set_defaults(func=run_tolerance_command)


def _stops_without_workers(command: Any) -> Any:
    """``command`` (``args -> exit status``), which exits with status 3 and says how many
    finished rows ``--out`` keeps when its Dask cluster has no live worker
    (``executors.NoWorkersError``): the run resumes once workers are back.
    """
    @functools.wraps(command)
    def run(args: argparse.Namespace) -> int:
        from igp_sim.study.executors import NoWorkersError

        try:
            return command(args)
        except NoWorkersError as exc:
            out = getattr(args, 'out', None)
            kept = ''
            if out:
                from igp_sim.study.store import read_rows

                count = len(read_rows(out)) if Path(out).exists() else 0
                kept = f'; the {count} finished rows are kept in {out}'
            print(f'igp-sim {args.command}: error: {exc}{kept}', file=sys.stderr)
            return 3
    return run


def _fixed(args: argparse.Namespace) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """(values of the --params file, --set values)."""
    file_values = params_file(args.params) if args.params else None
    return file_values, dict(parse_set(text) for text in args.fixed)


def _space(args: argparse.Namespace, ranges: bool = False) -> DesignSpace:
    file_values, fixed = _fixed(args)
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


@_stops_without_workers
def run_sweep_command(args: argparse.Namespace) -> int:
    """Run the sweep, print its summary, write the plots."""
    from igp_sim.study.executors import make_executor
    from igp_sim.study.limits import check_size
    from igp_sim.study.store import ResultStore
    from igp_sim.study.sweep import clip_mode, process_start, run_sweep

    started = process_start()  # the time it took is the command's, imports and workers in
    space = _space(args)
    total = check_size(space, args.sample, args.points, args.max_points)
    points = space.sample(args.sample, args.points, args.seed)
    store = ResultStore(args.out)
    executor = make_executor(args.workers, args.dask, args.worker_wait)
    try:
        result = run_sweep(points, executor, store, clip_mode(space.names), args.progress,
                           started, total)
    finally:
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


@_stops_without_workers
def run_optimize_command(args: argparse.Namespace) -> int:
    """Run the optimisation and print the optimum."""
    from igp_sim.study.executors import make_executor
    from igp_sim.study.optimize import optimize, parse_constraint, parse_objective

    space = _space(args, ranges=True)
    objectives = [parse_objective(text) for text in args.minimize]
    constraints = [parse_constraint(text) for text in args.constraints]
    if len(objectives) > 1:
        return _run_pareto(args, space, objectives, constraints)
    if args.pareto or args.plot:
        raise ValueError('--pareto and --plot need two or more --minimize objectives')
    objective = objectives[0]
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
    from igp_sim.study.metrics import METRICS

    metrics = ', '.join(f'{k}={best[k]:.6g}' for k in METRICS if not k.endswith('_angle'))
    print(f'  metrics: {metrics}')
    return 0


def _run_pareto(args: argparse.Namespace, space: DesignSpace, objectives: list,
                constraints: list) -> int:
    """``optimize`` with several objectives: NSGA-II, the Pareto set printed and stored."""
    from igp_sim.study.executors import make_executor
    from igp_sim.study.optimize import optimize_pareto
    from igp_sim.study.store import ResultStore, write_rows

    if args.pareto:
        ResultStore(args.pareto, resume=False)  # refuse a directory or a non-study file now
    executor = make_executor(args.workers, args.dask, args.worker_wait)
    try:
        report = optimize_pareto(space, objectives, constraints, executor,
                                 generations=args.maxiter, popsize=args.popsize,
                                 seed=args.seed, out=args.out, progress=args.progress)
    finally:
        executor.close()
    if args.pareto:
        write_rows(args.pareto, report['pareto'])
    if args.plot:
        from igp_sim.study.store import read_rows
        from igp_sim.study.study_reports import pareto_report

        rows = read_rows(args.out) if args.out else report['pareto']
        pareto_report(report, rows, space.names, args.plot)
    if args.json:
        json.dump(_clean(report), sys.stdout, allow_nan=False)
        sys.stdout.write('\n')
        return 0 if report['pareto'] else 1
    if not report['pareto']:
        print(f"no feasible point found in {report['evaluations']} evaluations "
              f"({report['method']})")
        return 1
    names = report['objectives']
    print(f"Pareto set of {', '.join(names)}: {len(report['pareto'])} points of "
          f"{report['evaluations']} evaluations ({report['method']}, "
          f"{report['seconds']:.1f} s on {executor.description})")
    for row in report['pareto']:
        mark = '  <- chosen (knee)' if row is report['chosen'] else ''
        print('  ' + ', '.join(f'{n}={row[n]:.6g}' for n in space.names) + ': '
              + ', '.join(f'{m}={_objective(row, m):.6g}' for m in names) + mark)
    if args.pareto:
        print(f'  Pareto set in {args.pareto}')
    return 0


def _objective(row: dict[str, Any], name: str) -> float:
    from igp_sim.study.optimize import metric_value

    return metric_value(row, name.lstrip('-'))


def _metrics(args: argparse.Namespace) -> list[str]:
    from igp_sim.study.optimize import DERIVED
    from igp_sim.study.plots import PLOTTED

    if not args.metrics:
        return list(PLOTTED)
    from igp_sim.study.metrics import METRICS

    names = [m.strip() for m in args.metrics.split(',') if m.strip()]
    valid = list(METRICS) + list(DERIVED)
    wrong = [m for m in names if m not in valid]
    if wrong or not names:
        raise ValueError(f'--metrics {args.metrics!r}: {", ".join(wrong) or "none given"} '
                         f'not metrics; valid: {", ".join(valid)}')
    return names


def _sweep_evaluator(args: argparse.Namespace, executor: Any, names: Any) -> Any:
    """``evaluate(points) -> rows`` by a sweep on ``executor`` into ``--out``."""
    from igp_sim.study.store import ResultStore
    from igp_sim.study.sweep import clip_mode, run_sweep

    store = ResultStore(args.out)

    def evaluate(points: list[dict[str, Any]]) -> list[dict[str, Any]]:
        return run_sweep(points, executor, store, clip_mode(names), args.progress).rows

    return evaluate


def _emit(args: argparse.Namespace, result: dict[str, Any], text: list[str]) -> None:
    if args.json:
        json.dump(_clean(result), sys.stdout, allow_nan=False)
        sys.stdout.write('\n')
    else:
        print('\n'.join(text))


@_stops_without_workers
def run_sensitivity_command(args: argparse.Namespace) -> int:
    """Sample, evaluate and analyse; print the indices per metric."""
    from igp_sim.study.executors import make_executor
    from igp_sim.study.limits import check_count
    from igp_sim.study.sensitivity import run_sensitivity

    space = _space(args, ranges=True)
    metrics = _metrics(args)
    samples = args.samples or (10 if args.method == 'morris' else 64)
    d = len(space.dimensions)
    runs = samples * (d + 1 if args.method == 'morris' else d + 2)
    check_count(runs, f'--method {args.method} --samples {samples} over {d} parameters',
                args.max_points)
    executor = make_executor(args.workers, args.dask, args.worker_wait)
    try:
        evaluate = _sweep_evaluator(args, executor, space.names)
        result = run_sensitivity(space, args.method, samples, metrics, evaluate, args.seed)
    finally:
        executor.close()
    if args.plot:
        from igp_sim.study.study_reports import sensitivity_report

        sensitivity_report(result, args.plot)
    key = 'ST' if args.method == 'sobol' else 'mu_star'
    text = [f"{result['how']}; {result['runs']} runs ({result['distinct_points']} distinct) "
            f"on {executor.description}; rows in {args.out}"]
    for metric, entry in result['metrics'].items():
        if entry['indices'] is None:
            text.append(f'  {metric}: {entry["reason"]}')
            continue
        ranked = sorted(entry['indices'].items(), key=lambda kv: -kv[1][key])
        text.append(f'  {metric} ({key}): ' + ', '.join(
            f"{n} {i[key]:.3g}" + (f" (S1 {i['S1']:.3g})" if key == 'ST' else '')
            for n, i in ranked))
    _emit(args, result, text)
    return 0


@_stops_without_workers
def run_tolerance_command(args: argparse.Namespace) -> int:
    """Draw, evaluate and summarise; print each metric's distribution and probabilities."""
    from igp_sim.study.executors import make_executor
    from igp_sim.study.limits import check_count
    from igp_sim.study.metrics import METRICS
    from igp_sim.study.tolerance import parse_distribution, parse_limit, run_tolerance

    if not args.dist:
        raise ValueError('nothing to propagate: give at least one --dist NAME=KIND:ARGS')
    distributions = [parse_distribution(text) for text in args.dist]
    limits = [parse_limit(text, list(METRICS)) for text in args.limit]
    metrics = _metrics(args)
    metrics += [lim.metric for lim in limits if lim.metric not in metrics]
    file_values, fixed = _fixed(args)
    names = {d.name for d in distributions}
    base = {k: v for k, v in (file_values or {}).items() if k not in names}
    base.update(fixed)
    warning = gear_scale_warning({d.name: d.basis for d in distributions}, base)
    if warning:
        print(f'igp-sim tolerance: {warning}', file=sys.stderr)
    check_count(args.samples, f'--samples {args.samples}', args.max_points)
    executor = make_executor(args.workers, args.dask, args.worker_wait)
    try:
        evaluate = _sweep_evaluator(args, executor, sorted(names))
        result = run_tolerance(distributions, base, args.samples, metrics, limits, evaluate,
                               args.design, args.seed)
    finally:
        executor.close()
    if args.plot:
        from igp_sim.study.study_reports import tolerance_report

        tolerance_report(result, args.plot)
    text = [f"{args.samples} points ({args.design}, seed {args.seed}), {result['not_ok']} not "
            f"ok, on {executor.description}; rows in {args.out}"]
    for metric, entry in result['metrics'].items():
        text.append(f"  {metric}: mean {entry['mean']:.6g}, sd {entry['std']:.3g}, "
                    f"5/50/95 % {entry['q05']:.6g} / {entry['median']:.6g} / "
                    f"{entry['q95']:.6g}")
        for limit, p in entry['limits'].items():
            text.append(f"    P({limit}) = {p['probability']:.4g} (95 %: {p['ci95'][0]:.4g}"
                        f" .. {p['ci95'][1]:.4g}; {p['beyond']} of {p['of']})")
    result = {k: v for k, v in result.items() if k != 'values'}
    _emit(args, result, text)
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
