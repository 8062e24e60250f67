"""Tolerance studies: manufacturing tolerances and operating scatter, given as distributions,
propagated to the distribution of each metric and the probability of exceeding a limit.

``--dist NAME=KIND:ARGS`` (values in the parameter's SI unit; ``rpm`` for speed, ``module``
or ``pb`` for a groove edge as in ``--vary``):

- ``normal:MEAN:SD``, ``truncnormal:MEAN:SD:LOW:HIGH`` (a normal cut to [LOW, HIGH], e.g. a
  tolerance band), ``uniform:LOW:HIGH``, ``triangular:LOW:MODE:HIGH``;

the parameters are independent. ``--design mc`` draws ``samples`` independent points (plain
Monte Carlo); ``--design lhs`` a Latin hypercube of ``samples`` points through each
distribution's inverse CDF (a sparse design: the same accuracy of mean and spread with fewer
points). Per metric: mean, standard deviation, the 5 / 50 / 95 % quantiles, and for each
``--limit "METRIC>VALUE"`` (also >=, <, <=) the fraction of points beyond it with a 95 %
Wilson score interval (exact enough for Monte Carlo; conservative for a Latin hypercube).
Points that are not ok (a drawn backlash below zero, a geometry that does not mesh) are
counted apart and left out of the distributions; the report says how many.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from igp_sim.parameters import ParameterError, spec
from igp_sim.study.relative import Relative
from igp_sim.study.space import model_spec, parse_value, point_id

__all__ = ['Distribution', 'Limit', 'parse_distribution', 'parse_limit', 'draw',
           'wilson_interval', 'summarize', 'run_tolerance', 'DESIGNS', 'KINDS']

#: Distribution kinds and their arguments.
KINDS = {'normal': ('MEAN', 'SD'), 'truncnormal': ('MEAN', 'SD', 'LOW', 'HIGH'),
         'uniform': ('LOW', 'HIGH'), 'triangular': ('LOW', 'MODE', 'HIGH')}
DESIGNS = ('mc', 'lhs')
_OPS: dict[str, Callable[[Any, Any], Any]] = {'>': operator.gt, '>=': operator.ge,
                                              '<': operator.lt, '<=': operator.le}
#: z of a two-sided 95 % interval.
Z95 = 1.959963984540054


@dataclasses.dataclass(frozen=True)
class Distribution:
    """A parameter's distribution (``kind`` of ``KINDS``, ``args`` in SI units or, with a
    ``basis``, as factors of the point's module or base pitch).
    """

    name: str
    kind: str
    args: tuple[float, ...]
    basis: str | None = None

    def frozen(self) -> Any:
        """The scipy.stats frozen distribution."""
        from scipy import stats

        a = self.args
        if self.kind == 'normal':
            return stats.norm(a[0], a[1])
        if self.kind == 'truncnormal':
            mean, sd, low, high = a
            return stats.truncnorm((low - mean) / sd, (high - mean) / sd, loc=mean, scale=sd)
        if self.kind == 'uniform':
            return stats.uniform(a[0], a[1] - a[0])
        low, mode, high = a
        return stats.triang((mode - low) / (high - low), loc=low, scale=high - low)

    def __str__(self) -> str:
        unit = self.basis or spec(self.name).unit
        return f'{self.name} ~ {self.kind}({", ".join(f"{v:g}" for v in self.args)}) {unit}'


def parse_distribution(text: str) -> Distribution:
    """``NAME=KIND:A:B[:C[:D]]`` -> Distribution (``ParameterError`` naming what is wrong)."""
    name, sep, rest = text.partition('=')
    name = name.strip().replace('-', '_')
    kind, _, args = rest.partition(':')
    kind = kind.strip().lower()
    if not sep or not name:
        raise ParameterError(f'--dist {text!r}: expected NAME=KIND:ARGS, e.g. '
                             'backlash=normal:6e-5:5e-6')
    row = model_spec(name)
    if row.kind is str:
        raise ParameterError(f'--dist {text!r}: {name} is not numeric ({row.range_text})')
    if kind not in KINDS:
        raise ParameterError(f'--dist {text!r}: unknown distribution {kind!r}; valid: '
                             + ', '.join(f'{k}:{":".join(v)}' for k, v in KINDS.items()))
    parts = args.split(':') if args else []
    if len(parts) != len(KINDS[kind]):
        raise ParameterError(f'--dist {text!r}: {kind} takes {":".join(KINDS[kind])}')
    values = [parse_value(name, p) for p in parts]
    bases = {v.basis if isinstance(v, Relative) else None for v in values}
    if len(bases) > 1:
        raise ParameterError(f'--dist {text!r}: give all values in the same unit')
    numbers = tuple(float(v.factor if isinstance(v, Relative) else v) for v in values)
    _check_args(text, kind, numbers)
    return Distribution(name, kind, numbers, bases.pop())


def _check_args(text: str, kind: str, a: tuple[float, ...]) -> None:
    if kind in ('normal', 'truncnormal') and not a[1] > 0:
        raise ParameterError(f'--dist {text!r}: SD must be > 0, got {a[1]:g}')
    if kind == 'truncnormal' and not a[2] < a[3]:
        raise ParameterError(f'--dist {text!r}: LOW must be below HIGH')
    if kind == 'uniform' and not a[0] < a[1]:
        raise ParameterError(f'--dist {text!r}: LOW must be below HIGH')
    if kind == 'triangular' and not (a[0] <= a[1] <= a[2] and a[0] < a[2]):
        raise ParameterError(f'--dist {text!r}: expected LOW <= MODE <= HIGH, LOW < HIGH')


@dataclasses.dataclass(frozen=True)
class Limit:
    """``metric op value``: a point beyond the limit is one where ``op`` holds."""

    metric: str
    op: str
    value: float

    def __str__(self) -> str:
        return f'{self.metric}{self.op}{self.value:g}'

    def beyond(self, values: np.ndarray) -> np.ndarray:
        return _OPS[self.op](values, self.value)


def parse_limit(text: str, metrics: Sequence[str]) -> Limit:
    """``"METRIC>VALUE"`` (also >=, <, <=) -> Limit."""
    match = re.fullmatch(r'\s*([A-Za-z_0-9]+)\s*(>=|<=|>|<)\s*(\S+)\s*', text)
    if not match:
        raise ParameterError(f'--limit {text!r}: expected METRIC>VALUE (or >=, <, <=), '
                             'e.g. "p1_peak>40e6"')
    metric, op, value = match.groups()
    if metric not in metrics:
        raise ParameterError(f'--limit {text!r}: {metric!r} is not a metric; valid: '
                             f'{", ".join(metrics)}')
    try:
        number = float(value)
    except ValueError:
        raise ParameterError(f'--limit {text!r}: {value!r} is not a number') from None
    if not math.isfinite(number):
        raise ParameterError(f'--limit {text!r}: the value must be finite')
    return Limit(metric, op, number)


def draw(distributions: Sequence[Distribution], samples: int, design: str = 'mc',
         seed: int = 0) -> np.ndarray:
    """``samples`` x len(distributions) values: independent draws (``mc``) or a Latin
    hypercube through the inverse CDFs (``lhs``), reproducible by ``seed``.
    """
    if design not in DESIGNS:
        raise ParameterError(f'--design {design!r}: valid: {", ".join(DESIGNS)}')
    if samples < 2:
        raise ParameterError(f'--samples must be at least 2, got {samples}')
    if design == 'lhs':
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=len(distributions), seed=seed).random(samples)
    else:
        u = np.random.default_rng(seed).random((samples, len(distributions)))
    return np.column_stack([d.frozen().ppf(u[:, i]) for i, d in enumerate(distributions)])


def wilson_interval(hits: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion ``hits / n``."""
    if n == 0:
        return (0.0, 1.0)
    p = hits / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(values: np.ndarray, limits: Sequence[Limit] = ()) -> dict[str, Any]:
    """Distribution of one metric's finite ``values`` and the probability of each limit."""
    values = np.asarray(values, dtype=float)
    n = len(values)
    mean = float(values.mean()) if n else math.nan
    sd = float(values.std(ddof=1)) if n > 1 else math.nan
    half = Z95 * sd / math.sqrt(n) if n > 1 else math.nan
    q = np.quantile(values, [0.05, 0.5, 0.95]) if n else [math.nan] * 3
    out: dict[str, Any] = {'n': n, 'mean': mean, 'mean_ci': [mean - half, mean + half],
                           'std': sd, 'q05': float(q[0]), 'median': float(q[1]),
                           'q95': float(q[2]), 'min': float(values.min()) if n else math.nan,
                           'max': float(values.max()) if n else math.nan}
    probabilities = {}
    for limit in limits:
        hits = int(np.count_nonzero(limit.beyond(values)))
        low, high = wilson_interval(hits, n)
        probabilities[str(limit)] = {'value': limit.value,
                                     'probability': hits / n if n else math.nan,
                                     'ci95': [low, high], 'beyond': hits, 'of': n}
    out['limits'] = probabilities
    return out


def run_tolerance(distributions: Sequence[Distribution], fixed: Mapping[str, Any],
                  samples: int, metrics: Sequence[str], limits: Sequence[Limit],
                  evaluate: Callable[[list[dict[str, Any]]], list[dict[str, Any]]],
                  design: str = 'mc', seed: int = 0) -> dict[str, Any]:
    """Draw the points, evaluate them (``evaluate(points) -> rows``, e.g. a sweep on an
    executor), summarise each metric (``summarize``); returns the study's results.
    """
    from igp_sim.study.relative import resolve

    names = [d.name for d in distributions]
    twice = sorted({n for n in names if names.count(n) > 1} | (set(names) & set(fixed)))
    if twice:
        raise ParameterError(f'{", ".join(twice)}: given more than once (--dist, --set)')
    x = draw(distributions, samples, design, seed)
    points = []
    for row in x:
        point = dict(fixed)
        for d, value in zip(distributions, row):
            value = int(round(value)) if spec(d.name).kind is int else float(value)
            point[d.name] = Relative(value, d.basis) if d.basis else value
        points.append(resolve(point))
    rows = evaluate(points)
    by_id = {r['point_id']: r for r in rows}
    ordered = [by_id[point_id(p)] for p in points]
    ok = [r for r in ordered if r['status'] == 'ok']
    out = {}
    for metric in metrics:
        values = np.array([r[metric] for r in ok], dtype=float)
        out[metric] = summarize(values[np.isfinite(values)],
                                [lim for lim in limits if lim.metric == metric])
    return {
        'design': design, 'samples': samples, 'seed': seed,
        'distributions': [str(d) for d in distributions],
        'not_ok': len(ordered) - len(ok),
        'statuses': sorted({r['status'] for r in ordered if r['status'] != 'ok'})[:5],
        'metrics': out,
        'values': {m: [r[m] for r in ok] for m in metrics},
    }
