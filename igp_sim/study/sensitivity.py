"""Global sensitivity of the metrics to the varied parameters: Morris screening, Sobol indices.

Both come from SALib (Herman and Usher, JOSS 2017) over the ranges of ``--vary NAME=LOW:HIGH``
(uniform; integer parameters rounded, groove edges possibly relative to the gears):

- ``morris``: ``samples`` trajectories of D + 1 points on a 4-level grid (Morris 1991, with
  Campolongo's mu*); per parameter ``mu_star`` (mean |elementary effect|, in the metric's unit
  per whole range: a parameter's effect), ``sigma`` (their spread: non-linearity or
  interaction) and ``mu_star_conf`` (95 % bootstrap half-width). Cheap: a ranking;
- ``sobol``: Saltelli's sampling of ``samples`` (a power of 2) base points, N (D + 2) model
  runs; per parameter ``S1`` (the share of the metric's variance it explains alone) and
  ``ST`` (alone and with all its interactions), each with a 95 % bootstrap half-width
  (``S1_conf``, ``ST_conf``). Jansen's estimators, as SALib computes them.

``sample`` and ``analyze`` know nothing of the pump (tested on functions with known indices);
``run_sensitivity`` evaluates the samples as a sweep does (any executor, the resumable
Parquet store: a repeated point, frequent in Morris trajectories, is evaluated once) and
analyses each metric. A metric with points that are not ok (or not finite) has no indices:
its entry says how many points failed, as an estimator over the rest would be biased.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from igp_sim.parameters import ParameterError
from igp_sim.study.space import DesignSpace, point_id

__all__ = ['METHODS', 'problem', 'sample', 'analyze', 'run_sensitivity']

METHODS = ('morris', 'sobol')
#: Levels of the Morris grid (p = 4, the usual choice with a step of p / (2 (p - 1))).
MORRIS_LEVELS = 4
#: What ``analyze`` reports per parameter, by method.
INDICES = {'morris': ('mu_star', 'mu_star_conf', 'sigma', 'mu'),
           'sobol': ('S1', 'S1_conf', 'ST', 'ST_conf')}


def problem(names: Sequence[str], bounds: Sequence[tuple[float, float]]) -> dict[str, Any]:
    """SALib's problem description of uniform ranges."""
    return {'num_vars': len(names), 'names': list(names), 'bounds': [list(b) for b in bounds]}


def sample(method: str, space: Mapping[str, Any], samples: int, seed: int = 0
           ) -> np.ndarray:
    """The sample matrix (runs x parameters) of ``method`` for the SALib problem ``space``:
    ``samples`` Morris trajectories, or ``samples`` Sobol base points (a power of 2).
    """
    if method not in METHODS:
        raise ParameterError(f'--method {method!r}: valid: {", ".join(METHODS)}')
    if samples < 2:
        raise ParameterError(f'--samples must be at least 2, got {samples}')
    if method == 'morris':
        from SALib.sample import morris

        return morris.sample(space, samples, num_levels=MORRIS_LEVELS, seed=seed)
    if samples & (samples - 1):
        raise ParameterError(f'--samples {samples}: Sobol sampling needs a power of 2 '
                             f'(e.g. {1 << max(1, samples.bit_length() - 1)} or '
                             f'{1 << samples.bit_length()})')
    from SALib.sample import sobol

    return sobol.sample(space, samples, calc_second_order=False, seed=seed)


def analyze(method: str, space: Mapping[str, Any], x: np.ndarray, y: np.ndarray,
            seed: int = 0) -> dict[str, dict[str, float]]:
    """Per parameter the indices of ``method`` (``INDICES``) of the outputs ``y`` at the
    sample ``x`` (``sample``'s matrix, in its order).
    """
    y = np.asarray(y, dtype=float)
    if method == 'morris':
        from SALib.analyze import morris

        found = morris.analyze(space, np.asarray(x), y, num_levels=MORRIS_LEVELS, seed=seed)
    else:
        from SALib.analyze import sobol

        found = sobol.analyze(space, y, calc_second_order=False, seed=seed)
    return {name: {key: float(np.asarray(found[key])[i]) for key in INDICES[method]}
            for i, name in enumerate(space['names'])}


def run_sensitivity(space: DesignSpace, method: str, samples: int, metrics: Sequence[str],
                    evaluate: Callable[[list[dict[str, Any]]], list[dict[str, Any]]],
                    seed: int = 0) -> dict[str, Any]:
    """Sample, evaluate (``evaluate(points) -> rows``, e.g. a sweep on an executor) and
    analyse each metric; returns the indices per metric and how they were found.
    """
    dims = space.dimensions
    salib = problem([d.name for d in dims], [(d.low, d.high) for d in dims])
    x = sample(method, salib, samples, seed)
    points = space.points_at(x)
    rows = evaluate(points)
    by_id = {r['point_id']: r for r in rows}
    ordered = [by_id[point_id(p)] for p in points]
    out: dict[str, Any] = {}
    for metric in metrics:
        y = np.array([r[metric] if r['status'] == 'ok' and r[metric] is not None
                      else math.nan for r in ordered], dtype=float)
        bad = int(np.count_nonzero(~np.isfinite(y)))
        if bad:
            out[metric] = {'indices': None, 'reason': f'{bad} of {len(y)} runs are not ok '
                                                      'or not finite: no unbiased estimate'}
            continue
        if np.ptp(y) == 0:
            out[metric] = {'indices': None, 'reason': f'constant ({y[0]:g}) over the ranges'}
            continue
        out[metric] = {'indices': analyze(method, salib, x, y, seed),
                       'mean': float(y.mean()), 'std': float(y.std(ddof=1))}
    return {
        'method': method,
        'runs': len(points),
        'distinct_points': len(by_id),
        'samples': samples,
        'seed': seed,
        'ranges': {d.name: [d.low, d.high] + ([d.basis] if d.basis else []) for d in dims},
        'metrics': out,
        'how': (f'SALib {method}: ' + (f'{samples} trajectories on a {MORRIS_LEVELS}-level '
                                       'grid, mu* with 95 % bootstrap intervals'
                                       if method == 'morris' else
                                       f'Saltelli sampling of {samples} base points, first '
                                       'and total indices with 95 % bootstrap intervals')),
    }
