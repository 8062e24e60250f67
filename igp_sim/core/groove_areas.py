"""Relief-groove flow areas: a cell's connected cross-section inside a groove, on its life grid.

``cell_sections`` cuts each cell's outline at every angle of its life (``cell_outline``) and
reduces it to its connected fluid region (``connected_region``), once per gear geometry;
``CellSections`` clips those exactly for any groove edges, and ``groove_table`` gives the
flow areas of the pair's own grooves (docs/model.md section 4, paper section 2.4).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from igp_sim.core.cell_outline import CellGeometry, OutlineWindow, tip_references, window_outlines
from igp_sim.core.cells import CellSet
from igp_sim.core.connected_region import SLIVER_AREA, connected_sections
from igp_sim.core.geometry import GearPair
from igp_sim.core.polygon import segment_parts, shoelace

__all__ = ['GROOVE_METHODS', 'CellSections', 'GrooveTable', 'cell_sections', 'groove_table']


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


#: Ways ``CellSections.groove_areas`` clips the cross-sections.
GROOVE_METHODS = ('auto', 'segments', 'runs')


class _MonotoneRuns:
    """The ring edges of a cell on its whole grid, cut into runs monotone in x, for exact
    half-plane areas at many edges at once (the sweep's fast path).

    The area of a region at x >= e is the sum over its boundary segments of their share of
    the integral of max(x - e, 0) dy. Along a run whose x never decreases, the segments wholly
    right of e form a suffix (their shares, (xm - e) dy, come from suffix sums), at most one
    segment straddles e (its exact quadratic share), and the rest add nothing; a binary search
    finds the split in each run. The result equals ``segment_parts`` summed over all segments
    (to rounding, about 1e-17 m^2).
    """

    def __init__(self, rings_per_point: list[list[np.ndarray]], side: int) -> None:
        vx, dy, run_point, run_first = [], [], [], []
        total = 0
        for point, rings in enumerate(rings_per_point):
            for ring in rings:
                x = side * ring[:, 0]
                x_next = np.roll(x, -1)
                d_y = side * (np.roll(ring[:, 1], -1) - ring[:, 1])
                sign = np.sign(x_next - x)
                nonzero = np.flatnonzero(sign)
                if not len(nonzero):
                    continue  # degenerate ring: no area
                # vertical segments join the run before them
                fill = np.maximum.accumulate(np.where(sign != 0, np.arange(len(x)), -1))
                sign = np.where(fill >= 0, sign[np.maximum(fill, 0)], sign[nonzero[0]])
                cuts = np.flatnonzero(np.diff(sign)) + 1
                for seg in np.split(np.arange(len(x)), cuts):
                    x0, x1, d = x[seg], x_next[seg], d_y[seg]
                    if sign[seg[0]] < 0:  # make x ascending; a segment's share is symmetric
                        x0, x1, d = x1[::-1], x0[::-1], d[::-1]
                    vx.append(np.append(x0, x1[-1]))
                    dy.append(np.append(d, 0.0))
                    run_point.append(point)
                    run_first.append(total)
                    total += len(seg) + 1
        self.vx = np.concatenate(vx)
        self.dy = np.concatenate(dy)
        self.first = np.array(run_first, dtype=np.intp)
        lengths = np.diff(np.append(self.first, total))
        self.last = self.first + lengths - 1
        run_id = np.repeat(np.arange(len(self.first)), lengths)
        xm_dy = np.zeros_like(self.vx)
        xm_dy[:-1] = 0.5 * (self.vx[:-1] + self.vx[1:]) * self.dy[:-1]
        xm_dy[self.last] = 0.0
        # suffix sums within each run: running total at the run's end minus the exclusive
        # running total at the vertex
        for name, term in (('s1', xm_dy), ('s0', self.dy)):
            running = np.cumsum(term)
            setattr(self, name, running[self.last][run_id] - (running - term))
        span = float(np.abs(self.vx).max()) * 4 + 1.0
        self.offset = np.arange(len(self.first)) * span
        self.key = self.vx + self.offset[run_id]
        self.point_starts = np.flatnonzero(np.diff(np.concatenate(
            [[-1], np.array(run_point)]))).astype(np.intp)
        self.points = len(rings_per_point)
        self.point_of_run = np.array(run_point, dtype=np.intp)

    def areas(self, edges: np.ndarray, chunk: int = 128) -> np.ndarray:
        """Area at x >= edge for each edge (already mirrored for the side), (edges, points)."""
        out = np.zeros((len(edges), self.points))
        for c0 in range(0, len(edges), chunk):
            e = edges[c0:c0 + chunk, None]
            j = np.searchsorted(self.key, self.offset[None] + e, side='left')
            j = np.minimum(j, self.last[None] + 1)
            jc = np.minimum(j, self.last[None])
            lin = self.s1[jc] - e * self.s0[jc]
            cross = (j > self.first[None]) & (j <= self.last[None])
            s = np.where(cross, j - 1, self.first[None])
            part = segment_parts(self.vx[s], self.vx[s + 1], self.dy[s], e)
            per_run = lin + np.where(cross, part, 0.0)
            sums = np.add.reduceat(per_run, self.point_starts, axis=1)
            out[c0:c0 + chunk, self.point_of_run[self.point_starts]] = sums
        return out


class CellSections:
    """Connected cross-sections of V1 and V2 on their life grids, built once per geometry.

    ``phi[name]`` is the grid (rad, from birth to death); ``rings[name][i]`` the rings of the
    connected fluid region at ``phi[name][i]`` (m, exterior counter-clockwise, holes
    clockwise); ``area[name]`` its area, ``joined_area[name]`` the area the joined outline
    encloses (what the kinematic parabola integrates), ``dropped[name]`` the sealed pockets and
    overlap lens left out (all m^2 per m of face width, arrays over the grid).
    ``groove_areas`` and ``groove_table`` clip these exactly for any groove edges, without
    rebuilding anything: one edge in a few ms, thousands in well under a second per cell.
    """

    def __init__(self, phi: dict[str, np.ndarray], rings: dict[str, list[list[np.ndarray]]],
                 area: dict[str, np.ndarray], joined_area: dict[str, np.ndarray],
                 dropped: dict[str, np.ndarray]) -> None:
        self.phi, self.rings, self.area = phi, rings, area
        self.joined_area, self.dropped = joined_area, dropped
        self._runs: dict[tuple[str, int], _MonotoneRuns] = {}
        self._flat: dict[str, tuple[np.ndarray, ...]] = {}

    def _flat_segments(self, name: str
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                  np.ndarray]:
        """(x0, x1, dy, start index per grid angle, largest and smallest x per grid angle) of
        every ring edge of cell ``name``.
        """
        if name not in self._flat:
            rings = [r for point in self.rings[name] for r in point]
            counts = np.array([sum(len(r) for r in point) for point in self.rings[name]])
            lengths = np.array([len(r) for r in rings])
            xy = np.concatenate(rings)
            # the next vertex of each ring's vertex (the first after the last)
            nxt = np.arange(1, len(xy) + 1)
            ends = np.cumsum(lengths)
            nxt[ends - 1] = ends - lengths
            x0, y0 = xy[:, 0].copy(), xy[:, 1].copy()
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
            self._flat[name] = (x0, x0[nxt], y0[nxt] - y0, starts,
                                np.maximum.reduceat(x0, starts), np.minimum.reduceat(x0, starts))
        return self._flat[name]

    def groove_areas(self, name: str, edges: np.ndarray | float, side: int,
                     method: str = 'auto') -> np.ndarray:
        """Cross-section (m^2 per side plate) of cell ``name`` inside a groove, on its grid,
        for each groove edge (m): x >= edge for side +1 (outlet), x <= -edge for side -1
        (inlet); a negative edge means no groove (zero). Shape (len(edges), grid points).

        ``method``: ``'segments'`` sums each edge's share over every ring segment, as
        ``half_plane_area`` adds up a polygon; ``'runs'`` finds the shares of many edges at
        once in the rings cut into runs monotone in x (``_MonotoneRuns``: about 1 ms per
        edge, equal to the other to ~1e-17 m^2); ``'auto'``: segments for up to 4 edges,
        else runs. Either way an edge's areas do not depend on the other edges asked for.
        """
        if method not in GROOVE_METHODS:
            raise ValueError(f'method {method!r} is not one of {", ".join(GROOVE_METHODS)}')
        edges = np.atleast_1d(np.asarray(edges, dtype=float))
        out = np.zeros((len(edges), len(self.phi[name])))
        grooved = np.flatnonzero(edges >= 0)
        if method == 'segments' or (method == 'auto' and len(grooved) <= 4):
            x0, x1, dy, starts, x_max, x_min = self._flat_segments(name)
            bounds = np.append(starts, len(x0))
            reach = x_max if side > 0 else -x_min
            for j in grooved:
                # only the angles where the cell reaches past the edge have any area
                hit = np.flatnonzero(reach > edges[j])
                count = bounds[hit + 1] - bounds[hit]
                ends = np.cumsum(count)
                sel = np.arange(int(ends[-1]) if len(hit) else 0) \
                    + np.repeat(bounds[hit] - (ends - count), count)
                # x <= -edge is (-x) >= edge: mirror x and the direction of travel
                part = segment_parts(side * x0[sel], side * x1[sel], side * dy[sel], edges[j])
                # a pairwise sum per angle, as half_plane_area adds up one polygon
                out[j, hit] = [np.sum(part[b - n:b]) for b, n in zip(ends, count)]
        else:
            key = (name, side)
            if key not in self._runs:
                self._runs[key] = _MonotoneRuns(self.rings[name], side)
            out[grooved] = self._runs[key].areas(edges[grooved])
        # rounding (about 1e-16 of the coordinates) must not leave [0, cross-section]
        return np.clip(out, 0.0, self.area[name][None])

    def groove_table(self, outlet_edge: float, inlet_edge: float, sides: int,
                     method: str = 'segments') -> GrooveTable:
        """Groove flow areas for the given edges (m, negative = no groove) and ``sides``;
        ``method`` as in ``groove_areas`` (``'runs'``: what a study clipping many designs
        from one geometry uses, the same numbers whichever designs came before).
        """
        outs, ins = {}, {}
        for name in ('V1', 'V2'):
            outs[name] = self.groove_areas(name, outlet_edge, +1, method)[0] * sides
            ins[name] = self.groove_areas(name, inlet_edge, -1, method)[0] * sides
        return GrooveTable(dict(self.phi), outs, ins)


def cell_sections(g: GearPair, cells: CellSet, geo: CellGeometry, points: int = 401
                  ) -> CellSections:
    """Connected cross-sections of V1 and V2 at ``points`` angles over each life.

    Each cell outline is cut from the outlines the way ``CellGeometry.polygon`` cuts it, but
    only the part of each gear outline near the mesh (``_MESH_PITCHES`` pitches either side
    of the pitch point, where the cells and their cut points lie) is placed at each angle,
    by rotating the outline instead of regenerating it: the same polygons to rounding
    (areas equal to ~1e-14 relative) at a fraction of the cost. A cut at the edge of the
    window falls back to the whole outline. The outline is then reduced to its connected
    fluid region (``connected_sections``). Every step works on all angles of a cell at once
    (numpy arrays over the grid, one shapely call per step), not angle by angle.
    """
    profiles = geo.profiles
    pinion = OutlineWindow(profiles.pinion)
    ring = OutlineWindow(profiles.ring, np.array(g.ring_center))
    sliver = SLIVER_AREA * g.params.module**2
    phis, rings, areas, joined, dropped = {}, {}, {}, {}, {}
    for name in ('V1', 'V2'):
        cell = cells[name]
        grid = np.linspace(cell.birth, cell.death, points)
        pin = pinion.cuts(profiles.pinion.flank_theta_at_working_radius + grid, geo,
                          cell.outlet_end.pinion, cell.inlet_end.pinion, grid)
        rng = ring.cuts(-profiles.ring.flank_theta_at_working_radius + grid * g.speed_ratio,
                        geo, cell.outlet_end.ring, cell.inlet_end.ring, grid)
        outlines, coords, offsets = window_outlines(pin, rng)
        cut = pin.ok & rng.ok
        for i in np.flatnonzero(~cut):
            outlines[i] = geo.polygon(cell.inlet_end, cell.outlet_end, float(grid[i]))
        signed = np.array([shoelace(poly) for poly in outlines])
        outlines = [poly[::-1] if w < 0 else poly for poly, w in zip(outlines, signed)]
        whole = np.abs(signed)
        refs = tip_references(g, profiles, name, grid)
        if cut.all():  # GEOS gets the outlines as they were cut, either way round
            sections, lost = connected_sections(outlines, refs, sliver, signed,
                                                (coords, offsets))
        else:
            sections, lost = connected_sections(outlines, refs, sliver, whole)
        area = whole.copy()
        for i in np.flatnonzero(lost):
            area[i] = sum(shoelace(r) for r in sections[i])
        phis[name], rings[name], areas[name] = grid, sections, area
        joined[name], dropped[name] = whole, lost
    return CellSections(phis, rings, areas, joined, dropped)


def groove_table(g: GearPair, cells: CellSet, geo: CellGeometry, points: int = 401
                 ) -> GrooveTable:
    """Relief-groove flow areas of V1 and V2 over their lives (``cell_sections`` of the pair,
    clipped by the groove edges of ``g.params``).
    """
    p = g.params
    return cell_sections(g, cells, geo, points).groove_table(
        p.groove_outlet_edge, p.groove_inlet_edge, p.groove_sides)
