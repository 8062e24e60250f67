"""Groove edges relative to the gear's size: in modules or in base pitches, resolved per point.

The parameter table holds the groove edges in metres (``groove_outlet_edge``,
``groove_inlet_edge``; the default 4.712 mm is 0.5 pi m only for m = 3 mm). A study that
changes the gear's size (``module``, or ``pressure_angle`` for the base pitch) with fixed
edges in metres mostly measures a groove that does not scale with the gear. On the command
line an edge may be given relative instead, with a suffix:

- ``1.5708module``: 1.5708 times the point's module m;
- ``0.532pb``: 0.532 times the point's base pitch p_b = pi m cos(alpha);

e.g. ``--vary groove_outlet_edge=0.4pb:0.7pb:7`` or ``--set groove_inlet_edge=0.5pb``. Each
design point's edge is resolved to metres from that point's own module and pressure angle
(``resolve``), so the rows, the ids and the file hold metres as always; a relative axis is
drawn in its own unit (``axis_value``). ``gear_scale_warning`` says when a study varies the
gear's size but keeps an edge in metres.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from igp_sim.parameters import MODEL_PARAMETERS, ParameterError

__all__ = ['Relative', 'RELATIVE_NAMES', 'BASES', 'split_basis', 'resolve', 'basis_length',
           'axis_value', 'gear_scale_warning', 'SCALE_NAMES']

#: Parameters that may be given relative to the gear's size.
RELATIVE_NAMES = ('groove_outlet_edge', 'groove_inlet_edge')
#: Suffix -> what it multiplies (in words, for messages and axes).
BASES = {'module': 'module m', 'pb': 'base pitch p_b = pi m cos(alpha)'}
#: Parameters that change the size of the cells (the lengths a relative edge scales with).
SCALE_NAMES = ('module', 'pressure_angle')
_DEFAULTS = {row.name: row.default for row in MODEL_PARAMETERS}


@dataclasses.dataclass(frozen=True)
class Relative:
    """An edge of ``factor`` times a length of the point's gears (``basis``: a key of
    ``BASES``); a negative factor is no groove, as a negative edge in metres.
    """

    factor: float
    basis: str

    def __str__(self) -> str:
        return f'{self.factor:g}{self.basis}'

    def resolve(self, values: Mapping[str, Any]) -> float:
        """The edge in metres for the parameter values ``values`` (defaults where absent)."""
        return self.factor * basis_length(self.basis, values)


def basis_length(basis: str, values: Mapping[str, Any]) -> float:
    """Length (m) of ``basis`` for the parameter values ``values`` (defaults where absent)."""
    module = float(values.get('module', _DEFAULTS['module']))
    if basis == 'module':
        return module
    return math.pi * module * math.cos(float(values.get('pressure_angle',
                                                        _DEFAULTS['pressure_angle'])))


def split_basis(name: str, text: str) -> tuple[str, str | None]:
    """(number text, basis suffix or None) of a value of ``name`` from the command line;
    ``ParameterError`` for a suffix on a parameter that takes none.
    """
    text = text.strip()
    for suffix in BASES:
        if text.lower().endswith(suffix):
            if name not in RELATIVE_NAMES:
                raise ParameterError(
                    f'parameter {name!r}: the suffix {suffix!r} applies to '
                    f'{" and ".join(RELATIVE_NAMES)} only')
            return text[:-len(suffix)].strip(), suffix
    return text, None


def resolve(point: Mapping[str, Any]) -> dict[str, Any]:
    """``point`` with every ``Relative`` value in metres, from the point's own values."""
    if not any(isinstance(v, Relative) for v in point.values()):
        return dict(point)
    return {k: v.resolve(point) if isinstance(v, Relative) else v for k, v in point.items()}


def axis_value(row: Mapping[str, Any], name: str, basis: str | None) -> float:
    """The value of ``name`` in ``row`` as its axis shows it: in ``basis`` lengths of the
    row's gears (a relative edge), else as stored.
    """
    value = row[name]
    if basis is None or value is None:
        return value
    return float(value) / basis_length(basis, row)


def gear_scale_warning(varied: Mapping[str, Any], fixed: Mapping[str, Any]) -> str | None:
    """A warning if the study varies the gear's size (``SCALE_NAMES``) while a groove edge
    stays in metres (``varied``: name -> basis or None; ``fixed``: name -> value).
    """
    scaling = [n for n in SCALE_NAMES if n in varied]
    if not scaling:
        return None
    absolute = [n for n in RELATIVE_NAMES
                if varied.get(n) is None and not isinstance(fixed.get(n), Relative)]
    if not absolute:
        return None
    shown = ', '.join(f'{n} = {fixed.get(n, _DEFAULTS[n]) * 1e3:.4g} mm' if n not in varied
                      else f'{n} in metres' for n in absolute)
    return (f'warning: the study varies {" and ".join(scaling)} (the size of the gears and '
            f'cells) but keeps {shown}: a groove that does not scale with the gears. Give the '
            f'edges relative to the gear, e.g. --set {absolute[0]}=0.532pb (base pitches) '
            f'or =1.5708module (modules); the default is 0.5 pi m for m = 3 mm')
