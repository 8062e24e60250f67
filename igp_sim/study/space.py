"""The design space of a study: varied and fixed parameters, and the design points sampled in it.

``--vary NAME=START:STOP:N`` spans N values of a parameter of the one table
(``igp_sim.parameters``) evenly from START to STOP; ``--vary NAME=A,B,C`` lists them.
``--set NAME=VALUE`` fixes one. ``speed`` values may carry the suffix ``rpm`` (else rad/s).
A design point is a plain mapping name -> value of the parameters that differ from the
defaults (fixed and varied); its id is a hash of its complete parameter set, so a point is
recognised again (resume) whatever order it was produced in.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from igp_sim.parameters import (
    INSTRUMENT_PARAMETERS,
    MODEL_PARAMETERS,
    NODE_PARAMETERS,
    ParameterError,
    load_yaml,
    spec,
    validate_value,
)
from igp_sim.study.relative import Relative, resolve, split_basis

__all__ = ['Dimension', 'DesignSpace', 'parse_vary', 'parse_set', 'parse_value', 'model_spec',
           'params_file', 'study_space', 'point_id', 'full_values']

RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
SAMPLINGS = ('grid', 'lhs')
_MODEL_NAMES = tuple(row.name for row in MODEL_PARAMETERS)
#: Names a parameter file may carry beside the model parameters (pump_node's and the bench
#: instrument's, and ROS's use_sim_time): ignored by a study, as ``simulate`` ignores them.
_NOT_MODEL = frozenset({row.name for row in NODE_PARAMETERS + INSTRUMENT_PARAMETERS}
                       | {'use_sim_time'})


def model_spec(name: str):
    """The table row of model parameter ``name`` (``ParameterError`` naming the model
    parameters if it is not one: a study varies those, not the node's).
    """
    row = spec(name)  # names the known parameters if unknown
    if name not in _MODEL_NAMES:
        raise ParameterError(f'{name!r} is not a model parameter; a study varies the model '
                             f'parameters: {", ".join(_MODEL_NAMES)}')
    return row


def parse_value(name: str, text: str) -> float | int | str | Relative:
    """One value of parameter ``name`` from the command line (``rpm`` allowed for speed; a
    groove edge relative to the gear with the suffix ``module`` or ``pb``: ``relative``).
    """
    row = model_spec(name)
    text = text.strip()
    if row.kind is str:
        return text
    number, basis = split_basis(name, text)
    if basis is not None:
        return Relative(float(parse_value(name, number)), basis)
    scale = 1.0
    if text.lower().endswith('rpm'):
        if name != 'speed':
            raise ParameterError(f'parameter {name!r}: the unit rpm applies to speed only '
                                 f'(unit of {name}: {row.unit})')
        text, scale = text[:-3].strip(), RPM
    try:
        value = float(text) * scale
    except ValueError:
        raise ParameterError(f'parameter {name!r}: {text!r} is not a number '
                             f'({row.unit}{", or rpm" if name == "speed" else ""})') from None
    if not math.isfinite(value):
        raise ParameterError(f'parameter {name!r}: {text!r} is not finite')
    if row.kind is int:
        if value != round(value):
            raise ParameterError(f'parameter {name!r}: {text!r} is not an integer')
        return int(round(value))
    return value


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    name, sep, rest = text.partition('=')
    if not sep or not name.strip() or not rest.strip():
        raise ParameterError(f'{option} {text!r}: expected NAME=VALUE'
                             + (' or NAME=START:STOP:N' if option == '--vary' else ''))
    return name.strip().replace('-', '_'), rest.strip()


def params_file(path: str) -> dict[str, Any]:
    """The model parameters of a YAML parameter file, the one ``igp-sim simulate --params`` and
    pump_node read (a flat ``name: value`` mapping or a ROS 2 params file such as
    config/pump.yaml), each checked against the parameter table; pump_node's and the bench
    instrument's parameters in it are ignored. Returns the values that differ from the
    table's defaults (coerced: an integer parameter as int). ``ParameterError`` names the
    file, the key, the value and the valid range.
    """
    try:
        raw = load_yaml(path)
    except OSError as exc:
        raise ParameterError(f'--params {path}: cannot read it ({exc.strerror or exc})'
                             ) from None
    values: dict[str, Any] = {}
    for name, value in raw.items():
        if name in _NOT_MODEL:
            continue
        try:
            row = spec(str(name))
            value = validate_value(row.name, value)
        except ParameterError as exc:
            raise ParameterError(f'{path}: {exc}') from None
        if value != row.default:
            values[row.name] = value
    return values


@dataclasses.dataclass(frozen=True)
class Dimension:
    """One varied parameter: its values in SI units and its range for sampling.

    A list (``NAME=A,B,C``) holds its ``listed`` values; a range (``NAME=START:STOP:N``) only
    its ends and ``count``: ``values`` are generated when first asked for, so that the size of
    a study is known (``size``) before any value exists.
    """

    name: str
    listed: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None
    #: a range's number of values (None for a list)
    count: int | None = None
    #: a range's first and last value (START, STOP: STOP may be below START)
    start: float | None = None
    stop: float | None = None
    #: a range's values are factors of this length of each point's gears (``relative``)
    basis: str | None = None

    @property
    def is_range(self) -> bool:
        """Whether the dimension is a continuous range (START:STOP:N), not a list."""
        return self.low is not None

    @property
    def unit(self) -> str:
        return self.basis or spec(self.name).unit

    def value(self, raw: Any) -> Any:
        """The point's value for one of ``values``: a factor of a range with a basis as the
        ``Relative`` edge it stands for, else as it is.
        """
        return Relative(raw, self.basis) if self.basis else raw

    @property
    def size(self) -> int:
        """Number of distinct values (without generating them for a float range)."""
        if self.count is None:
            return len(self.listed)
        if spec(self.name).kind is int and self.count > 1:
            whole = abs(round(self.stop) - round(self.start)) + 1
            return whole if self.count >= whole else len(self.values)
        return self.count

    @functools.cached_property
    def values(self) -> tuple[Any, ...]:
        """Every value, in order (a range: N evenly spaced, integers rounded, repeats once)."""
        if self.count is None:
            return self.listed
        start, stop, count = self.start, self.stop, self.count
        if spec(self.name).kind is int:
            if count > 1 and count >= abs(round(stop) - round(start)) + 1:
                step = 1 if stop >= start else -1
                return tuple(range(round(start), round(stop) + step, step))
            spaced = np.linspace(start, stop, count) if count > 1 else [start]
            return tuple(dict.fromkeys(int(round(v)) for v in spaced))
        if count == 1:
            return (float(start),)
        return tuple(float(v) for v in np.linspace(start, stop, count))

    def sample(self, u: np.ndarray) -> list[Any]:
        """Values at unit-interval positions ``u`` (Latin hypercube): a range is scaled
        (integers rounded), a list indexed.
        """
        if self.is_range:
            values = self.low + u * (self.high - self.low)
            if spec(self.name).kind is int:
                return [int(round(v)) for v in values]
            return [float(v) for v in values]
        index = np.minimum((u * len(self.values)).astype(int), len(self.values) - 1)
        return [self.values[i] for i in index]


def parse_vary(text: str) -> Dimension:
    """``NAME=START:STOP:N`` or ``NAME=A,B,...`` -> Dimension (values unvalidated beyond type:
    an out-of-range value is a design point with status ``invalid``, not an error here).
    """
    name, rest = _split_assignment(text, '--vary')
    row = model_spec(name)
    if ':' in rest:
        parts = rest.split(':')
        if len(parts) != 3:
            raise ParameterError(f'--vary {text!r}: expected NAME=START:STOP:N')
        if row.kind is str:
            raise ParameterError(f'--vary {text!r}: {name} takes names '
                                 f'({row.range_text}): list them as {name}=A,B')
        ends = [parse_value(name, p) for p in parts[:2]]
        bases = {e.basis if isinstance(e, Relative) else None for e in ends}
        if len(bases) > 1:
            raise ParameterError(f'--vary {text!r}: START and STOP must be in the same unit')
        basis = bases.pop()
        start, stop = (float(e.factor if isinstance(e, Relative) else e) for e in ends)
        try:
            count = int(parts[2])
        except ValueError:
            count = 0
        if count < 1 or str(count) != parts[2].strip():
            raise ParameterError(f'--vary {text!r}: N must be a positive integer, '
                                 f'got {parts[2]!r}')
        return Dimension(name, (), min(start, stop), max(start, stop), count, start, stop,
                         basis)
    values = [parse_value(name, p) for p in rest.split(',') if p.strip()]
    if not values:
        raise ParameterError(f'--vary {text!r}: no values')
    return Dimension(name, tuple(dict.fromkeys(values)))


def parse_set(text: str) -> tuple[str, Any]:
    """``NAME=VALUE`` -> (name, value)."""
    name, rest = _split_assignment(text, '--set')
    return name, parse_value(name, rest)


@dataclasses.dataclass(frozen=True)
class DesignSpace:
    """Varied dimensions over fixed values (``fixed``: name -> value, over the defaults)."""

    dimensions: tuple[Dimension, ...]
    fixed: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    #: the ``--params`` file the fixed values came from (with ``--set`` over it), if any
    params_file: str | None = None

    def __post_init__(self) -> None:
        names = [d.name for d in self.dimensions]
        if not names:
            raise ParameterError('nothing to vary: give at least one --vary NAME=START:STOP:N')
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ParameterError(f'--vary given twice for {", ".join(twice)}')
        both = sorted(set(names) & set(self.fixed))
        if both:
            raise ParameterError(f'{", ".join(both)}: given with both --vary and --set')

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dimensions)

    def size(self, method: str = 'grid', points: int | None = None) -> int:
        """How many points ``sample`` gives at most, known before any is generated: the
        product of the dimensions' sizes for a grid, ``points`` for a Latin hypercube.
        """
        self._check_method(method, points)
        if method == 'lhs':
            return int(points)
        return math.prod(d.size for d in self.dimensions)

    def describe(self, method: str = 'grid', points: int | None = None) -> str:
        """What ``sample`` is asked for, in words (for messages)."""
        if method == 'lhs':
            return f'--sample lhs --points {points} over {", ".join(self.names)}'
        return 'a grid of ' + ' x '.join(f'{d.size} {d.name}' for d in self.dimensions)

    def grid(self) -> Iterator[dict[str, Any]]:
        """Every combination of the dimensions' values (the last dimension varies fastest),
        one point at a time.
        """
        for combo in itertools.product(*(d.values for d in self.dimensions)):
            yield self.point(combo)

    def lhs(self, points: int, seed: int = 0) -> Iterator[dict[str, Any]]:
        """``points`` Latin hypercube samples (scipy.stats.qmc, reproducible by ``seed``), a
        sample that repeats an earlier one (integer or listed parameters) left out.
        """
        from scipy.stats import qmc

        if points < 1:
            raise ParameterError(f'--points must be a positive integer, got {points}')
        u = qmc.LatinHypercube(d=len(self.dimensions), seed=seed).random(points)
        columns = [d.sample(u[:, i]) for i, d in enumerate(self.dimensions)]
        del u
        seen: set[tuple[Any, ...]] = set()
        for j in range(points):
            combo = tuple(col[j] for col in columns)
            if combo not in seen:
                seen.add(combo)
                yield self.point(combo)

    def sample(self, method: str = 'grid', points: int | None = None, seed: int = 0
               ) -> Iterator[dict[str, Any]]:
        """Design points by ``method``: 'grid' or 'lhs' (``points`` required), generated as
        they are taken (``size`` says how many beforehand).
        """
        self._check_method(method, points)
        if method == 'grid':
            return self.grid()
        return self.lhs(points, seed)

    @staticmethod
    def _check_method(method: str, points: int | None) -> None:
        if method not in SAMPLINGS:
            raise ParameterError(f'--sample {method!r}: valid: {", ".join(SAMPLINGS)}')
        if method == 'lhs':
            if points is None:
                raise ParameterError('--sample lhs needs --points N')
            if points < 1:
                raise ParameterError(f'--points must be a positive integer, got {points}')

    def point(self, combo: Sequence[Any]) -> dict[str, Any]:
        """The design point of one value per dimension (in ``dimensions`` order) over the
        fixed values, relative groove edges resolved to metres from the point's own gears.
        """
        point = dict(self.fixed)
        point.update((d.name, d.value(v)) for d, v in zip(self.dimensions, combo))
        return resolve(point)

    def points_at(self, xs: Sequence[Sequence[float]]) -> list[dict[str, Any]]:
        """The design points at the rows of ``xs`` (one coordinate per dimension, as an
        optimiser or a sampler proposes them): integer parameters rounded, relative edges
        resolved (``point``).
        """
        kinds = [spec(d.name).kind for d in self.dimensions]
        return [self.point([int(round(v)) if kind is int else float(v)
                            for v, kind in zip(x, kinds)]) for x in xs]

    @property
    def bases(self) -> dict[str, str | None]:
        """Varied name -> the basis its axis is in (``relative``), None for its own unit."""
        return {d.name: d.basis if d.count is not None else _listed_basis(d)
                for d in self.dimensions}


def _listed_basis(dimension: Dimension) -> str | None:
    """The basis shared by all of a listed dimension's values, if they are all relative."""
    bases = {v.basis if isinstance(v, Relative) else None for v in dimension.listed}
    return bases.pop() if len(bases) == 1 else None


def study_space(dimensions: Sequence[Dimension], fixed: Mapping[str, Any],
                file_values: Mapping[str, Any] | None = None, path: str | None = None
                ) -> DesignSpace:
    """The space of ``dimensions`` over the values of a ``--params`` file (``file_values``
    from ``params_file``) with the ``--set`` values (``fixed``) over them: ``--set`` overrides
    the file and ``--vary`` both (a varied name is not fixed by the file; given with both
    ``--vary`` and ``--set`` it is an error, as before).
    """
    names = {d.name for d in dimensions}
    base = {k: v for k, v in (file_values or {}).items() if k not in names}
    base.update(fixed)
    return DesignSpace(tuple(dimensions), base, path)


def full_values(point: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults of every model parameter, overridden by ``point`` (values not validated)."""
    values = {row.name: row.default for row in MODEL_PARAMETERS}
    values.update(point)
    return values


def point_id(point: Mapping[str, Any]) -> str:
    """Stable id of a design point: hash of its complete parameter set (16 hex digits)."""
    values = full_values(point)
    text = json.dumps({k: (repr(float(v)) if isinstance(v, float) else v)
                       for k, v in sorted(values.items())}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]
