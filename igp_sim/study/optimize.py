"""Minimise a metric over the varied parameters, with constraints on metrics.

scipy's ``differential_evolution`` (a global optimiser) proposes a population per generation;
the whole population is evaluated as one batch of design points on the study's executor (its
``workers`` argument is a map over the executor), with no local polish (which would evaluate
one point at a time here). Constraints (``cavitation_span<=0``) enter as a penalty: a point
that breaks one, or is not ok, scores ``PENALTY * (1 + violation)`` with the violation
relative to the bound's scale, so every feasible point beats every infeasible one and among
infeasible ones the nearer is better. The optimum reported is the best feasible point of all
evaluations (each evaluation is a full row, kept in memory and, with ``out``, in a study file).
"""

from __future__ import annotations

import math
import operator
import re
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from igp_sim.parameters import ParameterError, spec
from igp_sim.study.metrics import METRICS
from igp_sim.study.progress import Progress
from igp_sim.study.relative import Relative
from igp_sim.study.space import DesignSpace, Dimension, model_spec, parse_value, point_id
from igp_sim.study.store import ResultStore
from igp_sim.study.sweep import clip_mode

__all__ = ['parse_bounds', 'parse_constraint', 'parse_objective', 'optimize', 'Constraint',
           'PENALTY', 'optimize_pareto', 'pareto_indices', 'knee', 'metric_value']

PENALTY = 1e30
_OPS: dict[str, Callable[[float, float], bool]] = {
    '<=': operator.le, '>=': operator.ge, '<': operator.lt, '>': operator.gt}
#: Objectives beyond the stored metrics: ``peak`` = max(p1_peak, p2_peak).
DERIVED = {'peak': lambda r: max(r['p1_peak'], r['p2_peak'])}


class _Evaluations:
    """Every row an optimiser asked for, by point id: each new point evaluated once on the
    executor (in batches), stored in ``out`` if given; points already in ``out`` read back.
    """

    def __init__(self, executor: Any, clip: bool, out: str | None, bar: Progress) -> None:
        self.executor, self.clip, self.bar = executor, clip, bar
        self.store = ResultStore(out) if out else None
        self.before = {r['point_id']: r for r in self.store.finished_rows()} \
            if self.store else {}
        self.rows: dict[str, dict[str, Any]] = {}

    def __call__(self, points: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
        """The rows of ``points``, in their order."""
        from igp_sim.study.executors import batches

        ids = [point_id(p) for p in points]
        todo = {i: p for i, p in zip(ids, points) if i not in self.rows and
                i not in self.before}
        for rows, _ in self.executor.run(batches(list(todo.values()), self.executor.workers),
                                         self.clip):
            for row in rows:
                self.rows[row['point_id']] = row
            if self.store:
                self.store.add(rows)
            self.bar.update(len(rows))
        for i in ids:
            self.rows.setdefault(i, self.before.get(i))
        return [self.rows[i] for i in ids]

    def close(self) -> None:
        self.bar.close()
        if self.store:
            self.store.close()


def parse_bounds(text: str) -> Dimension:
    """``NAME=LOW:HIGH`` (a trailing ``:N`` is accepted and ignored) -> a range Dimension."""
    name, sep, rest = text.partition('=')
    name = name.strip().replace('-', '_')
    parts = rest.split(':')
    if not sep or len(parts) not in (2, 3):
        raise ParameterError(f'--vary {text!r}: expected NAME=LOW:HIGH')
    row = model_spec(name)
    if row.kind is str:
        raise ParameterError(f'--vary {text!r}: {name} is not numeric ({row.range_text})')
    ends = [parse_value(name, p) for p in parts[:2]]
    bases = {e.basis if isinstance(e, Relative) else None for e in ends}
    if len(bases) > 1:
        raise ParameterError(f'--vary {text!r}: LOW and HIGH must be in the same unit')
    low, high = sorted(float(e.factor if isinstance(e, Relative) else e) for e in ends)
    if not high > low:
        raise ParameterError(f'--vary {text!r}: HIGH must be greater than LOW')
    return Dimension(name, (low, high), low, high, basis=bases.pop())


def metric_value(row: Mapping[str, Any], name: str) -> float:
    value = DERIVED[name](row) if name in DERIVED else row[name]
    return float(value) if value is not None else math.nan


def _check_metric(name: str, what: str) -> None:
    if name not in METRICS and name not in DERIVED:
        raise ParameterError(f'{what} {name!r}: not a metric; valid: '
                             f'{", ".join(list(METRICS) + list(DERIVED))}')


class Constraint:
    """``metric op bound``, e.g. ``cavitation_span <= 0``."""

    def __init__(self, metric: str, op: str, bound: float) -> None:
        _check_metric(metric, '--subject-to')
        self.metric, self.op, self.bound = metric, op, bound

    def __str__(self) -> str:
        return f'{self.metric}{self.op}{self.bound:g}'

    def violation(self, row: Mapping[str, Any]) -> float:
        """0 if met, else how far off, relative to max(|bound|, scale of the value)."""
        value = metric_value(row, self.metric)
        if not math.isfinite(value):
            return math.inf
        if _OPS[self.op](value, self.bound):
            return 0.0
        scale = max(abs(self.bound), abs(value), 1e-12)
        return abs(value - self.bound) / scale + (1e-9 if self.op in '<>' else 0.0)


def parse_constraint(text: str) -> Constraint:
    """``"METRIC<=VALUE"`` (also >=, <, >) -> Constraint."""
    match = re.fullmatch(r'\s*([A-Za-z_0-9]+)\s*(<=|>=|<|>)\s*(\S+)\s*', text)
    if not match:
        raise ParameterError(f'--subject-to {text!r}: expected METRIC<=VALUE (or >=, <, >)')
    metric, op, bound = match.groups()
    try:
        value = float(bound)
    except ValueError:
        raise ParameterError(f'--subject-to {text!r}: {bound!r} is not a number') from None
    return Constraint(metric, op, value)


def parse_objective(text: str) -> tuple[str, float]:
    """``METRIC`` (minimised) or ``-METRIC`` (maximised) -> (metric, sign)."""
    name = text.strip()
    sign = 1.0
    if name.startswith('-'):
        name, sign = name[1:], -1.0
    _check_metric(name, '--minimize')
    return name, sign


def optimize(space: DesignSpace, objective: tuple[str, float], constraints: Sequence[Constraint],
             executor: Any, maxiter: int = 15, popsize: int = 8, seed: int = 0,
             out: str | None = None, progress: bool = True) -> dict[str, Any]:
    """Run differential evolution; returns the optimum row, how it was found and all rows."""
    from scipy.optimize import differential_evolution

    dims = space.dimensions
    bounds = [(d.low, d.high) for d in dims]
    integrality = [spec(d.name).kind is int for d in dims]
    metric, sign = objective
    generations = 0
    evaluations = _Evaluations(executor, clip_mode(space.names), out,
                               Progress((maxiter + 1) * popsize * len(dims), enabled=progress,
                                        label='evaluations'))
    rows = evaluations.rows
    start = time.monotonic()

    def score(row: Mapping[str, Any]) -> float:
        if row['status'] != 'ok':
            return PENALTY * 1e3
        violation = sum(c.violation(row) for c in constraints)
        if violation > 0:
            return PENALTY * (1.0 + min(violation, 1e3))
        value = sign * metric_value(row, metric)
        return value if math.isfinite(value) else PENALTY * 1e3

    def evaluate_population(_func: Any, xs: Any) -> list[float]:
        nonlocal generations
        generations += 1
        return [score(row) for row in evaluations(space.points_at(np.asarray(xs)))]

    try:
        result = differential_evolution(
            lambda x: 0.0, bounds, maxiter=maxiter, popsize=popsize, seed=seed, polish=False,
            updating='deferred', workers=evaluate_population, integrality=integrality,
            init='latinhypercube', tol=1e-3)
    finally:
        evaluations.close()
    feasible = [r for r in rows.values() if score(r) < PENALTY]
    best = min(feasible, key=score) if feasible else None
    return {
        'objective': ('-' if sign < 0 else '') + metric,
        'value': metric_value(best, metric) if best else None,
        'constraints': [str(c) for c in constraints],
        'best': best,
        'method': f'scipy.optimize.differential_evolution (popsize {popsize} per parameter, '
                  f'maxiter {maxiter}, seed {seed}, Latin hypercube start, no polish; '
                  f'constraints as penalties)',
        'evaluations': len(rows),
        'generations': generations,
        'converged': bool(result.success),
        'message': str(result.message),
        'seconds': time.monotonic() - start,
    }


def pareto_indices(values: np.ndarray) -> np.ndarray:
    """Indices of the rows of ``values`` (points x objectives, all minimised, finite) that no
    other row dominates (no worse in every objective, better in one); a repeated row once.
    """
    values = np.asarray(values, dtype=float)
    order = np.lexsort(values.T[::-1])
    kept: list[int] = []
    for i in order:
        v = values[i]
        if any(np.all(values[j] <= v) for j in kept):
            continue
        kept.append(int(i))
    return np.array(sorted(kept, key=lambda i: tuple(values[i])), dtype=int)


def knee(values: np.ndarray) -> int:
    """Index of the row nearest the ideal point, each objective scaled to [0, 1] over
    ``values`` (the compromise a designer would look at first).
    """
    values = np.asarray(values, dtype=float)
    low, high = values.min(axis=0), values.max(axis=0)
    scaled = (values - low) / np.where(high > low, high - low, 1.0)
    return int(np.argmin(np.sqrt((scaled ** 2).sum(axis=1))))


def optimize_pareto(space: DesignSpace, objectives: Sequence[tuple[str, float]],
                    constraints: Sequence[Constraint], executor: Any, generations: int = 15,
                    popsize: int = 8, seed: int = 0, out: str | None = None,
                    progress: bool = True) -> dict[str, Any]:
    """Several objectives at once with pymoo's NSGA-II (Deb et al. 2002): a population of
    ``popsize`` per varied parameter (at least 8) for ``generations`` generations, each
    population evaluated as one batch on the executor (ask and tell); constraints as
    inequality constraints (relative violation, as ``Constraint.violation``), a point that is
    not ok infeasible. The Pareto set is that of every feasible evaluation (``pareto_indices``),
    sorted by the first objective; ``chosen`` its knee (``knee``).
    """
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.evaluator import Evaluator
    from pymoo.core.problem import Problem
    from pymoo.problems.static import StaticProblem

    dims = space.dimensions
    size = max(8, popsize * len(dims))
    evaluations = _Evaluations(executor, clip_mode(space.names), out,
                               Progress(generations * size, enabled=progress,
                                        label='evaluations'))
    problem = Problem(n_var=len(dims), n_obj=len(objectives), n_ieq_constr=len(constraints),
                      xl=np.array([d.low for d in dims]), xu=np.array([d.high for d in dims]))
    algorithm = NSGA2(pop_size=size)
    algorithm.setup(problem, termination=('n_gen', generations), seed=seed, verbose=False)
    start = time.monotonic()
    count = 0

    def objective_values(row: Mapping[str, Any]) -> list[float]:
        if row['status'] != 'ok':
            return [PENALTY] * len(objectives)
        values = [sign * metric_value(row, name) for name, sign in objectives]
        return [v if math.isfinite(v) else PENALTY for v in values]

    def constraint_values(row: Mapping[str, Any]) -> list[float]:
        if row['status'] != 'ok':
            return [PENALTY] * len(constraints)
        return [min(c.violation(row), PENALTY) if c.violation(row) > 0 else
                -_slack(c, row) for c in constraints]

    try:
        while algorithm.has_next():
            population = algorithm.ask()
            found = evaluations(space.points_at(population.get('X')))
            count += 1
            f = np.array([objective_values(row) for row in found])
            g = np.array([constraint_values(row) for row in found]) if constraints else None
            static = StaticProblem(problem, F=f, G=g) if constraints else \
                StaticProblem(problem, F=f)
            Evaluator().eval(static, population)
            algorithm.tell(infills=population)
    finally:
        evaluations.close()
    feasible = [r for r in evaluations.rows.values() if r['status'] == 'ok'
                and all(c.violation(r) == 0 for c in constraints)
                and all(v < PENALTY for v in objective_values(r))]
    front: list[dict[str, Any]] = []
    chosen = None
    if feasible:
        values = np.array([objective_values(r) for r in feasible])
        index = pareto_indices(values)
        front = [feasible[i] for i in index]
        chosen = front[knee(values[index])]
    names = [('-' if sign < 0 else '') + name for name, sign in objectives]
    return {
        'objectives': names,
        'constraints': [str(c) for c in constraints],
        'pareto': front,
        'chosen': chosen,
        'method': f'pymoo NSGA-II (population {size}, {generations} generations, seed '
                  f'{seed}; constraints as inequality constraints)',
        'evaluations': len(evaluations.rows),
        'generations': count,
        'seconds': time.monotonic() - start,
    }


def _slack(constraint: Constraint, row: Mapping[str, Any]) -> float:
    """How far inside a met constraint the row is, relative as ``Constraint.violation``."""
    value = metric_value(row, constraint.metric)
    scale = max(abs(constraint.bound), abs(value), 1e-12)
    return abs(value - constraint.bound) / scale
