"""The one table of igp_sim parameters: names, units, defaults and valid ranges.

Everything that takes a parameter reads this module: the physics core (``ModelParameters``),
YAML loading, the ``igp-sim`` command line (``--<name-with-dashes>``) and the ROS nodes
(parameter descriptors). Names follow ``docs/model.md`` section 6; all values are SI.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = [
    'ParameterSpec', 'ParameterError', 'MODEL_PARAMETERS', 'NODE_PARAMETERS',
    'INSTRUMENT_PARAMETERS', 'CONTROLLER_PARAMETERS', 'ModelParameters',
    'spec', 'validate_value', 'load_yaml', 'ATMOSPHERIC_PRESSURE',
]

#: Reference atmospheric pressure used to turn gauge into absolute pressure, Pa.
ATMOSPHERIC_PRESSURE = 101_325.0


class ParameterError(ValueError):
    """A parameter value outside its valid range, of the wrong type, or an unknown name."""


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One row of the parameter table.

    ``low``/``high`` bound numeric values (inclusive unless ``low_open``/``high_open``);
    ``choices`` lists the allowed values of a string or enumerated integer parameter.
    ``live`` is False for what cannot change while the pump runs: the gear and side-plate
    geometry (the cells would have to be generated anew) and the stream's sample grid.
    ``inherits`` names the row whose value applies while this (float) one is NaN, "not set"
    (its default): a per-channel setting over the shared one.
    """

    name: str
    unit: str
    default: float | int | str | bool
    description: str
    kind: type = float
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[Any, ...] | None = None
    live: bool = True
    inherits: str | None = None

    @property
    def range_text(self) -> str:
        """Human-readable valid range, used in error messages and documentation."""
        if self.choices is not None:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.kind is bool:
            return 'true or false'
        if self.kind is str:
            return 'any text'
        lo = '(' if self.low_open else '['
        hi = ')' if self.high_open else ']'
        low = '-inf' if self.low is None else f'{self.low:g}'
        high = 'inf' if self.high is None else f'{self.high:g}'
        unset = f' or nan (as {self.inherits})' if self.inherits else ''
        return f'{lo}{low}, {high}{hi}{unset}'

    @property
    def valid_text(self) -> str:
        """``range_text`` with the unit where there is one: ``(0, 1] m``, ``[6, 200]``."""
        if self.unit in ('', '-') or self.choices is not None or self.kind is bool:
            return self.range_text
        return f'{self.range_text} {self.unit}'

    @property
    def cli_flag(self) -> str:
        """The command-line flag of this parameter, e.g. ``--face-width``."""
        return '--' + self.name.replace('_', '-')


def _p(name: str, unit: str, default: Any, description: str, **kw: Any) -> ParameterSpec:
    return ParameterSpec(name, unit, default, description, **kw)


_DEG = math.pi / 180.0

#: Model parameters (docs/model.md section 6), in table order.
MODEL_PARAMETERS: tuple[ParameterSpec, ...] = (
    _p('module', 'm', 0.003, 'gear module m', low=1e-4, high=0.05, live=False),
    _p('pressure_angle', 'rad', 20 * _DEG, 'reference pressure angle alpha', low=10 * _DEG,
       high=35 * _DEG, live=False),
    _p('teeth_pinion', '-', 13, 'teeth z1 of the external pinion (driver)', kind=int, low=6,
       high=200, live=False),
    _p('teeth_ring', '-', 19, 'teeth z2 of the internal ring gear', kind=int, low=8, high=400,
       live=False),
    _p('shift_pinion', '-', 0.432, 'profile shift coefficient x1 of the pinion', low=-1.0,
       high=2.0, live=False),
    _p('shift_ring', '-', 0.504, 'profile shift coefficient x2 of the ring', low=-1.0, high=2.0,
       live=False),
    _p('addendum_coeff', '-', 1.0, 'addendum coefficient ha*', low=0.5, high=1.5, live=False),
    _p('clearance_coeff', '-', 0.25, 'tip clearance coefficient c*', low=0.0, high=0.6, live=False),
    _p('tool_fillet_coeff', '-', 0.25, 'rack cutter tip fillet radius rho_f / m', low=0.0,
       high=0.5, live=False),
    _p('tip_convention', '-', 'paper', 'tip radii: paper (shortened by dy m) or iso',
       kind=str, choices=('paper', 'iso'), live=False),
    _p('face_width', 'm', 0.020, 'face width B', low=0.0, high=1.0, low_open=True, live=False),
    _p('backlash', 'm', 6e-5, 'normal backlash hj (pinion thinned by hj/cos(alpha))', low=0.0,
       high=1e-3, live=False),
    _p('groove_outlet_edge', 'm', 0.5 * math.pi * 0.003,
       'outlet relief groove edge, x >= edge; negative = no groove', low=-1.0, high=0.2,
       live=False),
    _p('groove_inlet_edge', 'm', 0.5 * math.pi * 0.003,
       'inlet relief groove edge, x <= -edge; negative = no groove', low=-1.0, high=0.2,
       live=False),
    _p('groove_sides', '-', 1, 'number of grooved side plates', kind=int, choices=(1, 2),
       live=False),
    _p('leak_area_outlet', 'm^2', 0.0, 'lumped clearance leakage area of each cell to the outlet',
       low=0.0, high=1e-4),
    _p('leak_area_inlet', 'm^2', 0.0, 'lumped clearance leakage area of each cell to the inlet',
       low=0.0, high=1e-4),
    _p('bulk_modulus', 'Pa', 1.5e9, 'oil bulk modulus beta', low=1e6, high=1e11),
    _p('density', 'kg/m^3', 870.0, 'oil density rho', low=100.0, high=3000.0),
    _p('discharge_coeff', '-', 0.62, 'orifice discharge coefficient Cd', low=0.0, high=1.0,
       low_open=True),
    _p('transition_pressure', 'Pa', 1000.0, 'laminar/turbulent transition pressure dp_t',
       low=1e-3, high=1e6),
    _p('air_fraction', '-', 0.005, 'free air volume fraction at p_atm (0 = constant beta)',
       low=0.0, high=0.5),
    _p('polytropic_index', '-', 1.0, 'polytropic index n of the free air', low=1.0, high=1.4),
    _p('inlet_pressure', 'Pa', 0.0, 'inlet port pressure (gauge)', low=-9e4, high=1e8),
    _p('outlet_pressure', 'Pa', 1e7, 'outlet port pressure (gauge)', low=-9e4, high=1e8),
    _p('speed', 'rad/s', 157.08, 'drive shaft speed (REP 103, positive = pumping)',
       low=-1100.0, high=1100.0),
    _p('circuit', '-', 'fixed', 'outlet circuit: fixed (the outlet pressure is an input) or '
       'orifice (an outlet volume drained by a load orifice and a relief valve; the outlet '
       'pressure is a state)', kind=str, choices=('fixed', 'orifice'), live=False),
    _p('outlet_volume', 'm^3', 1e-4, 'oil volume of the outlet circuit (orifice circuit)',
       low=1e-8, high=1.0),
    _p('load_area', 'm^2', 4.14e-6, 'flow area of the load orifice from the outlet to tank '
       '(orifice circuit; 0 = closed)', low=0.0, high=1e-2),
    _p('relief_pressure', 'Pa', 1.5e7, 'cracking pressure of the relief valve (gauge, orifice '
       'circuit)', low=0.0, high=1e8),
    _p('relief_gradient', 'm^3/(s Pa)', 4e-10, 'relief valve flow per Pa above its cracking '
       'pressure (orifice circuit)', low=0.0, high=1e-6, low_open=True),
)

#: Parameters of the real-time stream and its node, beside the model.
NODE_PARAMETERS: tuple[ParameterSpec, ...] = (
    _p('sample_rate', 'Hz', 20_000.0, 'sampling rate of the simulated pressure transducer',
       low=100.0, high=1e6, live=False),
    _p('publish_rate', 'Hz', 100.0, 'messages per second on pressure and volume', low=1.0,
       high=10_000.0, live=False),
    _p('allow_reverse', '-', False, 'accept negative speed (pump turned backwards)', kind=bool),
    _p('hardware_id', '-', 'igp_sim', 'hardware_id of the /diagnostics status (e.g. the rig or '
       'transducer)', kind=str),
    _p('compiled_loop', '-', True, 'in steady state, sleep, compute and publish in one compiled '
       'loop with no Python per message (false: every message from Python; the same samples)',
       kind=bool, live=False),
    _p('publish_delivery', '-', True, 'publish delivery (t, angle, flow, torque, outlet_pressure '
       'on the sample grid of pressure); false saves its messages', kind=bool, live=False),
    _p('reseed_on_reset', '-', False, 'bench instrument: each restart of the stream (~/reset, '
       're-activation, a clock jumping back) adds 1 to sensor_seed, so no run repeats the noise '
       'of another (false: every run repeats it bit for bit)', kind=bool),
)

#: The transducer settings of both channels (the per-channel rows below override them).
_SHARED_SENSOR: tuple[ParameterSpec, ...] = (
    _p('sensor_bandwidth', 'Hz', 0.0,
       'natural frequency of the transducer second-order response (0 = ideal)', low=0.0,
       high=1e6),
    _p('sensor_damping', '-', 1.0 / math.sqrt(2.0),
       'damping ratio of the transducer second-order response', low=0.0, high=10.0,
       low_open=True),
    _p('sensor_noise', 'Pa', 0.0, 'white noise of the reading, rms', low=0.0, high=1e9),
    _p('sensor_seed', '-', 0, 'seed of the transducer noise and the random faults', kind=int,
       low=0, high=2**31 - 1),
    _p('sensor_resolution', 'Pa', 0.0, 'transducer resolution, Pa per count (0 = none)',
       low=0.0, high=1e8),
    _p('sensor_range_min', 'Pa', -1e12, 'transducer range minimum (gauge); readings saturate',
       low=-1e12, high=1e12),
    _p('sensor_range_max', 'Pa', 1e12, 'transducer range maximum (gauge); readings saturate',
       low=-1e12, high=1e12),
    _p('sensor_offset', 'Pa', 0.0, 'transducer zero offset', low=-1e9, high=1e9),
    _p('sensor_gain', '-', 1.0, 'transducer gain (sensitivity error)', low=-100.0, high=100.0),
)

#: The bench instrument of pump_node (igp_sim/instrument): the transducers between the ideal
#: cell pressures and the published ``pressure`` topic (defaults ideal; ``sensor_p1_*`` and
#: ``sensor_p2_*`` give one channel its own setting) and the fault list.
INSTRUMENT_PARAMETERS: tuple[ParameterSpec, ...] = (
    *_SHARED_SENSOR,
    *(_p(f'sensor_{channel}_{row.name[7:]}', row.unit, math.nan,
         f'{channel} only: {row.description} (nan: sensor_{row.name[7:]} applies)',
         low=row.low, high=row.high, low_open=row.low_open, inherits=row.name)
      for channel in ('p1', 'p2') for row in _SHARED_SENSOR if row.name != 'sensor_seed'),
    _p('publish_true_pressure', '-', False,
       'also publish pressure_true, the ideal p1/p2 on the same sample grid', kind=bool,
       live=False),
    _p('faults', '-', '[]', 'sensor faults, a YAML list of {name, channel, kind, start, '
       'duration, value, ...} (see --help and docs/pump_node.md)', kind=str),
)

#: pressure_controller, the reference PI controller of the drive (igp_sim/nodes): it holds the
#: outlet pressure of pump_node's ``delivery`` at ``setpoint`` by commanding ``speed``.
CONTROLLER_PARAMETERS: tuple[ParameterSpec, ...] = (
    _p('setpoint', 'Pa', 1e7, 'outlet pressure to hold (gauge)', low=-9e4, high=1e8),
    _p('kp', '(rad/s)/Pa', 2e-6, 'proportional gain: speed per pressure error', low=0.0,
       high=1.0),
    _p('ki', '(rad/s)/(Pa s)', 1e-4, 'integral gain: speed per pressure error and second',
       low=0.0, high=100.0),
    _p('speed_min', 'rad/s', 0.0, 'lowest speed commanded', low=-1100.0, high=1100.0),
    _p('speed_max', 'rad/s', 600.0, 'highest speed commanded (above speed_min)', low=-1100.0,
       high=1100.0),
    _p('speed_start', 'rad/s', 157.08, 'speed commanded before the first measurement, and the '
       "integral's start", low=-1100.0, high=1100.0),
    _p('control_rate', 'Hz', 100.0, 'control steps per second on the node clock (sim time with '
       'use_sim_time); 0 = one step per delivery message, over its stream time', low=0.0,
       high=10_000.0, live=False),
    _p('measurement_timeout', 's', 0.5, 'no delivery for this long: the command is held and a '
       'warning logged', low=0.001, high=3600.0),
)

_ALL = {p.name: p for p in MODEL_PARAMETERS + NODE_PARAMETERS + INSTRUMENT_PARAMETERS +
        CONTROLLER_PARAMETERS}


def spec(name: str) -> ParameterSpec:
    """Return the table row of ``name``; ``ParameterError`` names the known parameters."""
    try:
        return _ALL[name]
    except KeyError:
        raise ParameterError(
            f'unknown parameter {name!r}; known parameters: {", ".join(sorted(_ALL))}') from None


def validate_value(name: str, value: Any) -> Any:
    """Check and coerce one value against its table row; return the coerced value.

    Raises ``ParameterError`` with the parameter name, the value and the valid range.
    """
    row = spec(name)
    bad = f'parameter {name!r}: invalid value {_shown(row, value)}'
    if row.kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ('true', 'false'):
            return value.lower() == 'true'
        raise ParameterError(f'{bad}; valid: {row.valid_text}')
    if row.kind is str:
        if not isinstance(value, str) or (row.choices and value not in row.choices):
            raise ParameterError(f'{bad}; valid: {row.valid_text}')
        return value
    if isinstance(value, bool):
        raise ParameterError(f'{bad} (a boolean); valid: {row.valid_text}')
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{bad} (not a number); valid: {row.valid_text}') from None
    if math.isnan(number) and row.inherits and row.kind is float:
        return number  # not set: the row it inherits applies
    if not math.isfinite(number):
        raise ParameterError(f'{bad} (not finite); valid: {row.valid_text}')
    if row.kind is int:
        if number != int(number):
            raise ParameterError(f'{bad} (not an integer); valid: {row.valid_text}')
        number = int(number)
    if row.choices is not None:
        if number not in row.choices:
            raise ParameterError(f'{bad}; valid: {row.valid_text}')
        return number
    too_low = row.low is not None and (number < row.low or (row.low_open and number == row.low))
    too_high = row.high is not None and (number > row.high or
                                         (row.high_open and number == row.high))
    if too_low or too_high:
        raise ParameterError(f'{bad}; valid range {row.valid_text}')
    return number


def _shown(row: ParameterSpec, value: Any) -> str:
    """``value`` as the user meant it: an integral float of an integer parameter as ``3``; a
    long value cut to ``SHOWN_MAX`` characters (a refusal never echoes a whole input back).
    """
    if (row.kind is int and isinstance(value, float) and math.isfinite(value)
            and value == int(value)):
        return repr(int(value))
    text = repr(value) if not isinstance(value, list | tuple | dict) else \
        f'a {type(value).__name__} of {len(value)} items'
    return text if len(text) <= SHOWN_MAX else f'{text[:SHOWN_MAX]}... ({len(text)} characters)'


#: Longest piece of a refused value that a refusal quotes, characters.
SHOWN_MAX = 60


@dataclasses.dataclass(frozen=True)
class ModelParameters:
    """A validated, immutable set of model parameters (docs/model.md section 6), SI units."""

    module: float = 0.003
    pressure_angle: float = 20 * _DEG
    teeth_pinion: int = 13
    teeth_ring: int = 19
    shift_pinion: float = 0.432
    shift_ring: float = 0.504
    addendum_coeff: float = 1.0
    clearance_coeff: float = 0.25
    tool_fillet_coeff: float = 0.25
    tip_convention: str = 'paper'
    face_width: float = 0.020
    backlash: float = 6e-5
    groove_outlet_edge: float = 0.5 * math.pi * 0.003
    groove_inlet_edge: float = 0.5 * math.pi * 0.003
    groove_sides: int = 1
    leak_area_outlet: float = 0.0
    leak_area_inlet: float = 0.0
    bulk_modulus: float = 1.5e9
    density: float = 870.0
    discharge_coeff: float = 0.62
    transition_pressure: float = 1000.0
    air_fraction: float = 0.005
    polytropic_index: float = 1.0
    inlet_pressure: float = 0.0
    outlet_pressure: float = 1e7
    speed: float = 157.08
    circuit: str = 'fixed'
    outlet_volume: float = 1e-4
    load_area: float = 4.14e-6
    relief_pressure: float = 1.5e7
    relief_gradient: float = 4e-10

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            object.__setattr__(self, field.name,
                               validate_value(field.name, getattr(self, field.name)))
        if self.teeth_ring - self.teeth_pinion < 2:
            raise ParameterError(
                f'parameters teeth_ring={self.teeth_ring} and teeth_pinion={self.teeth_pinion}: '
                'an internal pair needs teeth_ring >= teeth_pinion + 2')

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], base: ModelParameters | None = None
                     ) -> ModelParameters:
        """Build from ``values`` over ``base`` (defaults); unknown names are an error."""
        model_names = {f.name for f in dataclasses.fields(cls)}
        for name in values:
            if name not in model_names:
                spec(name)  # raises for unknown names
                raise ParameterError(f'parameter {name!r} is not a model parameter')
        merged = dataclasses.asdict(base or cls())
        merged.update(values)
        return cls(**merged)

    def replace(self, **changes: Any) -> ModelParameters:
        """Return a copy with ``changes`` applied and validated as a whole."""
        return self.from_mapping(changes, base=self)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict of name -> value (for JSON, YAML and ROS)."""
        return dataclasses.asdict(self)


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read parameter values from a YAML file.

    Accepts a flat mapping ``{name: value}`` or the ROS 2 params-file layout
    ``{<node or /**>: {ros__parameters: {...}}}``; returns the flat mapping, values unvalidated.
    """
    import yaml

    text = Path(path).read_text()
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:  # syntax errors and tags such as !!python/object
        where = getattr(exc, 'problem_mark', None)
        at = f' at line {where.line + 1}, column {where.column + 1}' if where else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise ParameterError(f'{path}: not a valid parameter file{at}: {problem}; expected plain '
                             'YAML: name: value, or a ROS 2 params file') from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ParameterError(f'{path}: expected a mapping of parameter names to values, '
                             f'got {type(data).__name__}')
    sections = [v for v in data.values() if isinstance(v, dict) and 'ros__parameters' in v]
    if not sections:
        return data
    merged: dict[str, Any] = {}
    for node_name, section in data.items():
        params = section.get('ros__parameters') if isinstance(section, dict) else None
        if not isinstance(params, dict):
            raise ParameterError(f'{path}: section {node_name!r} of a ROS 2 params file needs '
                                 'ros__parameters: a mapping of parameter names to values')
        merged.update(params)
    return merged
