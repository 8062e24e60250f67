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
           'PENALTY']

PENALTY = 1e30
_OPS: dict[str, Callable[[float, float], bool]] = {
    '<=': operator.le, '>=': operator.ge, '<': operator.lt, '>': operator.gt}
#: Objectives beyond the stored metrics: ``peak`` = max(p1_peak, p2_peak).
DERIVED = {'peak': lambda r: max(r['p1_peak'], r['p2_peak'])}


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


def _metric_value(row: Mapping[str, Any], name: str) -> float:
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
        value = _metric_value(row, self.metric)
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
    clip = clip_mode(space.names)
    store = ResultStore(out) if out else None
    rows: dict[str, dict[str, Any]] = {}
    done_before = {r['point_id']: r for r in store.finished_rows()} if store else {}
    generations = 0
    bar = Progress((maxiter + 1) * popsize * len(dims), enabled=progress, label='evaluations')
    start = time.monotonic()

    def point_of(x: np.ndarray) -> dict[str, Any]:
        return space.point([int(round(value)) if spec(d.name).kind is int else float(value)
                            for d, value in zip(dims, x)])

    def score(row: Mapping[str, Any]) -> float:
        if row['status'] != 'ok':
            return PENALTY * 1e3
        violation = sum(c.violation(row) for c in constraints)
        if violation > 0:
            return PENALTY * (1.0 + min(violation, 1e3))
        value = sign * _metric_value(row, metric)
        return value if math.isfinite(value) else PENALTY * 1e3

    def evaluate_population(_func: Any, xs: Any) -> list[float]:
        nonlocal generations
        generations += 1
        points = [point_of(np.asarray(x)) for x in xs]
        ids = [point_id(p) for p in points]
        todo = {i: p for i, p in zip(ids, points) if i not in rows and i not in done_before}
        from igp_sim.study.executors import batches

        for batch_rows, _ in executor.run(batches(list(todo.values()), executor.workers),
                                          clip):
            for row in batch_rows:
                rows[row['point_id']] = row
            if store:
                store.add(batch_rows)
            bar.update(len(batch_rows))
        for i in ids:
            if i not in rows:
                rows[i] = done_before[i]
        return [score(rows[i]) for i in ids]

    try:
        result = differential_evolution(
            lambda x: 0.0, bounds, maxiter=maxiter, popsize=popsize, seed=seed, polish=False,
            updating='deferred', workers=evaluate_population, integrality=integrality,
            init='latinhypercube', tol=1e-3)
    finally:
        bar.close()
        if store:
            store.close()
    feasible = [r for r in rows.values() if score(r) < PENALTY]
    best = min(feasible, key=score) if feasible else None
    return {
        'objective': ('-' if sign < 0 else '') + metric,
        'value': _metric_value(best, metric) if best else None,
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
