"""Trapped cells as polygons cut from the generated profiles, and relief-groove overlaps.

A cell's outline is the pinion outline between its two ends, the ring outline back again, and
the straight cuts at the ends (a drive contact closes it; the backlash gap is cut along the
coast line). Its area checks the kinematic parabolas of ``cells.py``; its part inside a relief
groove is the groove's flow area (MODEL.md section 4, paper section 2.4).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from igp_sim.core.cells import CellEnd, CellSet, LineEnd, build_cells
from igp_sim.core.geometry import GearPair
from igp_sim.core.profiles import GearProfile, MeshProfiles


@dataclasses.dataclass(frozen=True)
class _Cut:
    index: int  # segment index in the polygon (from vertex index to index + 1)
    point: np.ndarray


def _cut(poly: np.ndarray, origin: np.ndarray, direction: np.ndarray, position: float) -> _Cut:
    """Crossing of the line origin + t direction with the polygon, nearest t = position."""
    normal = np.array([-direction[1], direction[0]])
    d = (poly - origin) @ normal
    d_next = np.roll(d, -1)
    idx = np.flatnonzero((d * d_next <= 0) & (d != d_next))
    if not len(idx):
        raise ValueError('line of action misses the gear outline')
    f = d[idx] / (d[idx] - d_next[idx])
    nxt = (idx + 1) % len(poly)
    pts = poly[idx] + f[:, None] * (poly[nxt] - poly[idx])
    t = (pts - origin) @ direction
    k = int(np.argmin(np.abs(t - position)))
    return _Cut(int(idx[k]), pts[k])


def _chain(poly: np.ndarray, a: _Cut, b: _Cut) -> np.ndarray:
    """Outline points from cut a forward (polygon order) to cut b, both cut points included."""
    n = len(poly)
    count = (b.index - a.index) % n
    inner = poly[(a.index + 1 + np.arange(count)) % n]
    return np.vstack([a.point, inner, b.point])


def shoelace(poly: np.ndarray) -> float:
    """Signed area of a closed polygon (counter-clockwise positive), m^2."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def half_plane_area(poly: np.ndarray, edge: float, side: int) -> float:
    """Area of the counter-clockwise polygon where x >= edge (side +1) or x <= edge (side -1).

    Exact for the polygon: the integral of max(x - edge, 0) dy (or min) around the outline.
    """
    g0 = side * (poly[:, 0] - edge)
    g1 = np.roll(g0, -1)
    dy = side * (np.roll(poly[:, 1], -1) - poly[:, 1])
    both = (g0 >= 0) & (g1 >= 0)
    mixed = (g0 > 0) != (g1 > 0)
    gpos = np.where(g0 > 0, g0, g1)
    with np.errstate(divide='ignore', invalid='ignore'):
        part = np.where(both, 0.5 * (g0 + g1) * dy,
                        np.where(mixed, 0.5 * gpos**2 / (np.abs(g0) + np.abs(g1)) * dy, 0.0))
    return float(np.sum(part))


class CellGeometry:
    """Cell polygons of a generated gear pair at any drive angle."""

    def __init__(self, profiles: MeshProfiles) -> None:
        self.profiles = profiles
        g = profiles.geometry
        aw = g.working_pressure_angle
        self._origin = np.array(g.pitch_point)
        self._dirs = {'drive': np.array([math.cos(aw), -math.sin(aw)]),
                      'coast': np.array([math.cos(aw), math.sin(aw)])}
        self._rb = g.base_radius_pinion

    def _end_cut(self, poly: np.ndarray, end: LineEnd, phi: float) -> _Cut:
        return _cut(poly, self._origin, self._dirs[end.line], end.offset - self._rb * phi)

    def polygon(self, inlet: CellEnd, outlet: CellEnd, phi: float) -> np.ndarray:
        """Counter-clockwise outline of the cell between two ends at drive angle phi."""
        pin = self.profiles.pinion_polygon(phi)
        ring = self.profiles.ring_polygon(phi)
        pin_chain = _chain(pin, self._end_cut(pin, outlet.pinion, phi),
                           self._end_cut(pin, inlet.pinion, phi))
        ring_chain = _chain(ring, self._end_cut(ring, outlet.ring, phi),
                            self._end_cut(ring, inlet.ring, phi))
        return np.vstack([pin_chain, ring_chain[::-1]])

    def area(self, inlet: CellEnd, outlet: CellEnd, phi: float) -> float:
        """Cell area at phi, m^2."""
        return abs(shoelace(self.polygon(inlet, outlet, phi)))


def anchored_cells(profiles: MeshProfiles) -> tuple[CellSet, CellGeometry]:
    """Kinematic cells anchored to the polygon area at each parabola's vertex."""
    geo = CellGeometry(profiles)
    return build_cells(profiles.geometry, geo.area), geo


@dataclasses.dataclass(frozen=True)
class GrooveTable:
    """Relief-groove flow areas of V1 and V2 on a grid of drive angle.

    ``outlet[name]`` and ``inlet[name]`` are m^2 (cell cross-section inside the groove times
    the number of grooved sides) at ``phi[name]`` (rad); linear interpolation in between and
    zero outside the life.
    """

    phi: dict[str, np.ndarray]
    outlet: dict[str, np.ndarray]
    inlet: dict[str, np.ndarray]

    def areas(self, name: str, phi: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(outlet groove area, inlet groove area) of cell ``name`` at phi, m^2."""
        grid = self.phi[name]
        return (np.interp(phi, grid, self.outlet[name], left=0.0, right=0.0),
                np.interp(phi, grid, self.inlet[name], left=0.0, right=0.0))


def groove_table(g: GearPair, cells: CellSet, geo: CellGeometry, points: int = 401
                 ) -> GrooveTable:
    """Tabulate the groove overlap areas of V1 and V2 over their lives.

    Each cell polygon is cut from the outlines the way ``CellGeometry.polygon`` cuts it, but
    only the part of each gear outline near the mesh (``_MESH_PITCHES`` pitches either side
    of the pitch point, where the cells and their cut points lie) is placed at each angle,
    by rotating the outline instead of regenerating it: the same polygons to rounding
    (areas equal to ~1e-14 relative) at a fraction of the cost. A cut at the edge of the
    window falls back to the whole outline.
    """
    p = g.params
    profiles = geo.profiles
    pinion = _Window(profiles.pinion)
    ring = _Window(profiles.ring, np.array(g.ring_center))
    phis, outs, ins = {}, {}, {}
    for name in ('V1', 'V2'):
        cell = cells[name]
        grid = np.linspace(cell.birth, cell.death, points)
        out = np.zeros(points)
        inl = np.zeros(points)
        if p.groove_outlet_edge >= 0 or p.groove_inlet_edge >= 0:
            for i, phi in enumerate(grid):
                phi = float(phi)
                pin = pinion.place(profiles.pinion.flank_theta_at_working_radius + phi)
                rng = ring.place(-profiles.ring.flank_theta_at_working_radius
                                 + phi * g.speed_ratio)
                try:
                    pin_chain = pin.chain(geo, cell.outlet_end.pinion, cell.inlet_end.pinion,
                                          phi)
                    ring_chain = rng.chain(geo, cell.outlet_end.ring, cell.inlet_end.ring, phi)
                    poly = np.vstack([pin_chain, ring_chain[::-1]])
                except _OutsideWindow:
                    poly = geo.polygon(cell.inlet_end, cell.outlet_end, phi)
                if shoelace(poly) < 0:
                    poly = poly[::-1]
                if p.groove_outlet_edge >= 0:
                    out[i] = half_plane_area(poly, p.groove_outlet_edge, +1)
                if p.groove_inlet_edge >= 0:
                    inl[i] = half_plane_area(poly, -p.groove_inlet_edge, -1)
        phis[name] = grid
        outs[name] = out * p.groove_sides
        ins[name] = inl * p.groove_sides
    return GrooveTable(phis, outs, ins)


#: Half-width of the outline window of ``groove_table``, in pitches of the gear.
_MESH_PITCHES = 2.0


class _Window:
    """A gear outline in ``GearProfile.polygon`` order, placed cheaply: only the vertices
    within ``_MESH_PITCHES`` pitches of the mesh (the +y direction from the gear centre), by
    rotating the outline at rotation 0 (the same points as ``polygon`` to rounding).
    """

    def __init__(self, profile: GearProfile, centre: np.ndarray | None = None) -> None:
        one = profile.pitch_polar()
        pitch = 2 * math.pi / profile.teeth
        th = (one[None, :, 1] + pitch * np.arange(profile.teeth)[:, None]).ravel()
        r = np.tile(one[:, 0], profile.teeth)
        ang = math.pi / 2 - th
        # polygon order (counter-clockwise): outline index n - 1 - j
        self.base = np.column_stack([r * np.cos(ang), r * np.sin(ang)])[::-1].copy()
        self.per_pitch = len(one)
        self.n = len(r)
        self.pitch = pitch
        self.centre = np.zeros(2) if centre is None else centre
        self.half = int(math.ceil(_MESH_PITCHES * self.per_pitch))

    def place(self, rotation_ccw: float) -> _Placed:
        """The window's vertices at ``rotation_ccw`` (counter-clockwise polygon order)."""
        # the vertex at the mesh has th = rotation (mod 2 pi): outline index about
        # rotation / pitch * per_pitch, polygon index n - 1 - that
        mesh = self.n - 1 - int(round(np.mod(rotation_ccw, 2 * math.pi) / self.pitch
                                      * self.per_pitch))
        index = (mesh + np.arange(-self.half, self.half + 1)) % self.n
        c, s = math.cos(rotation_ccw), math.sin(rotation_ccw)
        x, y = self.base[index, 0], self.base[index, 1]
        pts = np.column_stack([c * x - s * y, s * x + c * y]) + self.centre
        return _Placed(pts, self.n)


@dataclasses.dataclass(frozen=True)
class _Placed:
    """Window vertices ``pts``: consecutive vertices of a closed outline of n vertices."""

    pts: np.ndarray
    n: int

    def _cut(self, origin: np.ndarray, direction: np.ndarray, position: float) -> _Cut:
        """``_cut`` on the window (segments between consecutive window vertices; index =
        window position of the segment start).
        """
        normal = np.array([-direction[1], direction[0]])
        d = (self.pts - origin) @ normal
        d0, d1 = d[:-1], d[1:]
        idx = np.flatnonzero((d0 * d1 <= 0) & (d0 != d1))
        if not len(idx):
            raise _OutsideWindow
        f = d0[idx] / (d0[idx] - d1[idx])
        pts = self.pts[idx] + f[:, None] * (self.pts[idx + 1] - self.pts[idx])
        t = (pts - origin) @ direction
        k = int(np.argmin(np.abs(t - position)))
        if idx[k] == 0 or idx[k] == len(d) - 2:
            raise _OutsideWindow  # the nearest crossing might lie beyond the window
        return _Cut(int(idx[k]), pts[k])

    def chain(self, geo: CellGeometry, a_end: LineEnd, b_end: LineEnd, phi: float
              ) -> np.ndarray:
        """``_chain`` between the cuts of the two line ends at drive angle phi."""
        a = self._cut(geo._origin, geo._dirs[a_end.line], a_end.offset - geo._rb * phi)
        b = self._cut(geo._origin, geo._dirs[b_end.line], b_end.offset - geo._rb * phi)
        if b.index < a.index:
            raise _OutsideWindow
        return np.vstack([a.point, self.pts[a.index + 1:b.index + 1], b.point])


class _OutsideWindow(Exception):
    """A cut of ``groove_table`` may lie outside the outline window: use the whole outline."""
