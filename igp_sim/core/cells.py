"""Trapped cells V1, V2 and V: exact kinematic parabolas and their lives (docs/model.md section 3).

The area of a cell bounded by the pinion and the ring between two ends changes at

    dA/dphi = 1/2 [r1(in)^2 - r1(out)^2] - (z1/z2)/2 [r2(in)^2 - r2(out)^2],

where r1(.) and r2(.) are the distances from O1 and O2 of the points where the cell's boundary
leaves the pinion and the ring at its inlet-side ("in") and outlet-side ("out") ends. Each end
is a point on a line of action moving at rb1 per radian (a contact, or the two sides of the
backlash gap cut along the coast line, which is normal to both flanks), so every cell area is
an exact parabola in phi. For V between two drive contacts this gives
d^2A/dphi^2 = (1 - z1/z2) pb rb1 with its minimum at phi = pi/z1; with hj = 0 the V1 and V2
minima lie at u0/(2 rb1) and (u0 + pb)/(2 rb1) (u0 = ``GearPair.back_flank_offset``).

Cell names follow the paper: V1 around the tip of pinion tooth 0 (drive contact C0 to the back
flank gap), V2 around the tip of the next ring tooth (the gap to drive contact C1), V = V1 + V2.
Angles: phi = 0 when C0 is at P. Cells of later teeth repeat every 2 pi/z1.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from numpy.polynomial import Polynomial

from igp_sim.core.geometry import GEAR_PARAMETERS, GearPair, GeometryError


@dataclasses.dataclass(frozen=True)
class LineEnd:
    """One body's boundary point at a cell end: on the ``drive`` or ``coast`` line of action,
    at ``offset`` - rb1 phi from P (m, positive toward the outlet).
    """

    line: str
    offset: float


@dataclasses.dataclass(frozen=True)
class CellEnd:
    """A cell end: where its boundary leaves the pinion and where it leaves the ring."""

    pinion: LineEnd
    ring: LineEnd


@dataclasses.dataclass(frozen=True)
class Cell:
    """A trapped cell's kinematics: area(phi) parabola (m^2), life [birth, death] (rad)."""

    name: str
    inlet_end: CellEnd
    outlet_end: CellEnd
    birth: float
    death: float
    area_rate: Polynomial  # dA/dphi, m^2/rad (linear in phi)
    area: Polynomial  # A(phi), m^2 (quadratic in phi)

    @property
    def curvature(self) -> float:
        """d^2A/dphi^2, m^2/rad^2."""
        return float(self.area_rate.deriv()(0.0))

    @property
    def min_angle(self) -> float:
        """Drive angle of the parabola's vertex, rad (may lie outside the life)."""
        return _vertex(self.area_rate, self.birth, self.death)

    def min_in_life(self) -> tuple[float, float]:
        """(angle, area) of the smallest area over the life, rad and m^2."""
        angle = min(max(self.min_angle, self.birth), self.death)
        return angle, float(self.area(angle))

    def alive(self, phi: np.ndarray | float) -> np.ndarray | bool:
        """True where the cell exists."""
        return (phi >= self.birth) & (phi <= self.death)


def _vertex(rate: Polynomial, birth: float, death: float) -> float:
    """Root of the linear dA/dphi (the parabola's vertex), or mid-life if the area is linear."""
    c0, c1 = (list(rate.coef) + [0.0, 0.0])[:2]
    return -c0 / c1 if c1 else 0.5 * (birth + death)


def _radius_squared(g: GearPair, end: LineEnd, body: str) -> Polynomial:
    """r^2 from O1 (body 'pinion') or O2 ('ring') of a line-of-action point, in phi."""
    rw = g.working_radius_pinion if body == 'pinion' else g.working_radius_ring
    pos = Polynomial([end.offset, -g.base_radius_pinion])
    sign = -1.0 if end.line == 'drive' else 1.0
    return rw**2 + 2 * sign * rw * math.sin(g.working_pressure_angle) * pos + pos**2


def area_rate(g: GearPair, inlet: CellEnd, outlet: CellEnd) -> Polynomial:
    """dA/dphi of the cell between two ends (kinematic rule above), m^2/rad."""
    k = g.speed_ratio
    rate = 0.5 * (_radius_squared(g, inlet.pinion, 'pinion')
                  - _radius_squared(g, outlet.pinion, 'pinion')) \
        - 0.5 * k * (_radius_squared(g, inlet.ring, 'ring')
                     - _radius_squared(g, outlet.ring, 'ring'))
    return rate.trim(tol=1e-30)


@dataclasses.dataclass(frozen=True)
class CellSet:
    """The three cells of one tooth pair, with the angles where their bounding contacts and
    the backlash gap exist.
    """

    geometry: GearPair
    cells: dict[str, Cell]

    def __getitem__(self, name: str) -> Cell:
        return self.cells[name]

    @property
    def span(self) -> tuple[float, float]:
        """(first birth, last death) over V1 and V2, rad."""
        return (min(self['V1'].birth, self['V2'].birth), max(self['V1'].death, self['V2'].death))


def drive_contact_life(g: GearPair, offset: float) -> tuple[float, float]:
    """Angles (rad) between which a drive contact at ``offset`` - rb1 phi exists."""
    s_start, s_end = g.contact_limits_drive()
    rb = g.base_radius_pinion
    return ((offset - s_start) / rb, (offset - s_end) / rb)


def backlash_gap_life(g: GearPair) -> tuple[float, float]:
    """Angles (rad) between which the back flank of pinion tooth 0 faces the ring flank across
    the coast line: from the pinion tip reaching the line to the ring tip leaving it.
    """
    b_start, b_end = g.contact_limits_coast()
    rb = g.base_radius_pinion
    u0, hj = g.back_flank_offset, g.params.backlash
    return ((u0 - hj - b_start) / rb, (u0 - b_end) / rb)


def build_cells(g: GearPair, anchor_area: Callable[[CellEnd, CellEnd, float], float]
                ) -> CellSet:
    """Kinematic cells of ``g``; ``anchor_area(inlet_end, outlet_end, phi)`` gives one exact
    area (m^2) per cell, at the parabola vertex clamped to the life (normally the polygon area).
    """
    u0, hj, pb = g.back_flank_offset, g.params.backlash, g.base_pitch
    c0 = CellEnd(LineEnd('drive', 0.0), LineEnd('drive', 0.0))
    c1 = CellEnd(LineEnd('drive', pb), LineEnd('drive', pb))
    gap = CellEnd(LineEnd('coast', u0 - hj), LineEnd('coast', u0))
    life_c0, life_c1, life_gap = drive_contact_life(g, 0.0), drive_contact_life(g, pb), \
        backlash_gap_life(g)
    spec = {
        'V1': (c0, gap, max(life_c0[0], life_gap[0]), min(life_c0[1], life_gap[1])),
        'V2': (gap, c1, max(life_c1[0], life_gap[0]), min(life_c1[1], life_gap[1])),
        'V': (c0, c1, life_c1[0], life_c0[1]),
    }
    cells = {}
    for name, (inlet, outlet, birth, death) in spec.items():
        if not birth < death:
            raise GeometryError(
                g.params, GEAR_PARAMETERS,
                f'cell {name} never forms (birth {birth:.4f} rad >= death {death:.4f} rad): '
                'the backlash gap and the contacts never close it')
        rate = area_rate(g, inlet, outlet)
        integral = rate.integ()
        ref = min(max(_vertex(rate, birth, death), birth), death)
        area = integral - integral(ref) + anchor_area(inlet, outlet, ref)
        cells[name] = Cell(name, inlet, outlet, birth, death, rate, area)
    return CellSet(g, cells)
