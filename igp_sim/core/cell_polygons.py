"""Trapped cells as polygons cut from the generated profiles, and relief-groove overlaps.

A cell's outline is the pinion outline between its two ends, the ring outline back again, and
the straight cuts at the ends (a drive contact closes it; the backlash gap is cut along the
coast line). Its area checks the kinematic parabolas of ``cells.py``; its part inside a relief
groove is the groove's flow area (docs/model.md section 4, paper section 2.4).

Where the two outlines overlap (tip interference), that joined outline crosses itself: it bounds
the cell, plus pockets of fluid sealed off between the overlap and a contact, minus the lens
where the solids overlap. ``connected_section`` splits it into its faces (GEOS noding and
polygonising, through shapely) and keeps the one face that holds the tooth tip the cell is named
after: the connected fluid region. Its cross-section inside a groove is the groove's flow area;
sealed pockets conduct nothing (docs/cells_under_interference.md).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import shapely
from scipy.spatial import cKDTree

from igp_sim.core.cells import CellEnd, CellSet, LineEnd, build_cells
from igp_sim.core.geometry import GEAR_PARAMETERS, GearPair, GeometryError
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
    # (np.roll's values, without its overhead: this runs for every cell outline)
    x_next, y_next = np.concatenate((x[1:], x[:1])), np.concatenate((y[1:], y[:1]))
    return 0.5 * float(np.dot(x, y_next) - np.dot(x_next, y))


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


#: Ways ``CellSections.groove_areas`` clips the cross-sections.
GROOVE_METHODS = ('auto', 'segments', 'runs')

#: Faces of a joined cell outline smaller than this (in m^2 per module^2) are slivers of the
#: polyline discretisation where two outlines touch at a contact, not sealed pockets.
SLIVER_AREA = 1e-7


def _faces(ring: np.ndarray) -> list[shapely.Polygon]:
    """The faces of the plane that a closed, possibly self-crossing, outline bounds."""
    noded = shapely.node(shapely.linearrings(ring))
    return list(shapely.polygonize(shapely.get_parts(noded)).geoms)


def _rings(face: shapely.Polygon) -> list[np.ndarray]:
    """Exterior (counter-clockwise) and holes (clockwise) of a face, open vertex arrays."""
    face = shapely.geometry.polygon.orient(face, 1.0)
    return [np.asarray(face.exterior.coords)[:-1]] + \
        [np.asarray(hole.coords)[:-1] for hole in face.interiors]


def connected_section(outline: np.ndarray, reference: np.ndarray, sliver: float
                      ) -> tuple[list[np.ndarray], float]:
    """The connected fluid region of a joined cell ``outline`` (counter-clockwise, m).

    Returns (rings, dropped): the rings of the face nearest ``reference`` (a point on the tip
    land the cell is named after; exterior counter-clockwise, holes clockwise) and the area
    (m^2) of the other faces: sealed pockets and the lens where the solids overlap. If every
    other face is smaller than ``sliver`` (m^2), the outline itself is returned unchanged.
    """
    faces = _faces(outline)
    if len(faces) <= 1:
        return [outline], 0.0
    areas = np.array([f.area for f in faces])
    dist = shapely.distance(faces, shapely.points(reference))
    near = np.flatnonzero(dist <= dist.min() + 1e-9 * math.sqrt(areas.max()))
    keep = int(near[np.argmax(areas[near])])
    others = np.delete(areas, keep)
    if others.max() < sliver:
        return [outline], 0.0
    return _rings(faces[keep]), float(others.sum())


def connected_sections(outlines: list[np.ndarray], references: np.ndarray, sliver: float,
                       areas: np.ndarray | None = None,
                       closed: tuple[np.ndarray, np.ndarray] | None = None
                       ) -> tuple[list[list[np.ndarray]], np.ndarray]:
    """``connected_section`` of many outlines at once (one shapely call per step over all of
    them, the choice of face by array reductions over all faces): per outline its rings, and
    the areas dropped (m^2, array). ``closed``: the same outlines, either way round, each
    followed by its first vertex again, in one array, and where each starts (and the end);
    ``areas``: their ``shoelace`` areas (signed as they run there; else as ``outlines`` run).

    The same faces and choice as one at a time. Two kinds of outline are returned as they
    are without polygonising: one that noding leaves in one piece (it does not cross
    itself, so it bounds one face), and one that crosses itself once or twice only to cut
    off sliver loops away from the tip (``_sliver_twists``: the polylines of two flanks in
    contact crossing each other).
    """
    count = len(outlines)
    lengths = np.array([len(o) for o in outlines])
    if closed is None:
        flat = np.concatenate(outlines)
        # closed line strings (each outline with its first vertex again at the end) from one
        # coordinate array: noded as rings would be, at a third of the cost of building them
        ends = np.cumsum(lengths)
        coords = np.empty((len(flat) + count, 2))
        coords[np.arange(len(flat)) + np.repeat(np.arange(count), lengths)] = flat
        coords[ends + np.arange(count)] = flat[ends - lengths]
        offsets = np.concatenate([[0], ends + np.arange(1, count + 1)])
    else:
        coords, offsets = closed
    rings = shapely.from_ragged_array(shapely.GeometryType.LINESTRING, coords, (offsets,))
    noded = shapely.node(rings)
    parts = shapely.get_num_geometries(noded)
    out: list[list[np.ndarray]] = [[o] for o in outlines]
    dropped = np.zeros(count)
    crossing = np.flatnonzero(parts > 1)
    if not len(crossing):
        return out, dropped
    pieces, owner = shapely.get_parts(noded[crossing], return_index=True)
    first = np.concatenate([[0], np.cumsum(parts[crossing])[:-1]])
    left = np.ones(len(crossing), dtype=bool)
    starts = offsets[:-1]
    for count in _TWISTS:
        twists = np.flatnonzero(parts[crossing] == count)
        if not len(twists):
            continue
        which = crossing[twists]
        signed = areas[which] if areas is not None else np.array(
            [shoelace(outlines[i]) for i in which])
        certain = _sliver_twists(pieces[first[twists][:, None] + np.arange(count)], signed,
                                 coords, starts[which], lengths[which], references[which],
                                 sliver)
        left[twists[certain]] = False
    if not left.any():
        return out, dropped
    if not left.all():
        keep_pieces = left[owner]
        pieces = pieces[keep_pieces]
        owner = (np.cumsum(left) - 1)[owner[keep_pieces]]
        crossing = crossing[left]
        first = np.concatenate([[0], np.cumsum(parts[crossing])[:-1]])
    table = np.full((len(crossing), int(parts[crossing].max())), None, dtype=object)
    table[owner, np.arange(len(pieces)) - first[owner]] = pieces
    faces, face_owner = shapely.get_parts(shapely.polygonize(table, axis=-1),
                                          return_index=True)
    if not len(faces):
        return out, dropped
    area = shapely.area(faces)
    dist = shapely.distance(faces, shapely.points(references[crossing][face_owner]))
    # per outline with faces (groups of consecutive faces): as connected_section
    group, start, size = np.unique(face_owner, return_index=True, return_counts=True)
    of_face = np.repeat(np.arange(len(group)), size)
    tol = (np.minimum.reduceat(dist, start)
           + 1e-9 * np.sqrt(np.maximum.reduceat(area, start)))[of_face]
    near_area = np.where(dist <= tol, area, -np.inf)
    best = (near_area == np.maximum.reduceat(near_area, start)[of_face]) & (dist <= tol)
    hits = np.flatnonzero(best)
    keep = hits[np.searchsorted(of_face[hits], np.arange(len(group)))]  # first largest
    rest = area.copy()
    rest[keep] = -np.inf
    largest_other = np.maximum.reduceat(rest, start)
    rest[keep] = 0.0
    other_sum = np.add.reduceat(rest, start)
    for j in np.flatnonzero((size > 1) & (largest_other >= sliver)):
        i = crossing[group[j]]
        out[i], dropped[i] = _rings(faces[keep[j]]), float(other_sum[j])
    return out, dropped


#: How noding cuts an outline that crosses itself once or twice into loops: per number of
#: pieces, (the pairs of piece boundaries that are the same crossing, the loops as (pieces,
#: parent loop)); loop 0 runs through the outline's first vertex. Three pieces: x x (the
#: middle piece is a loop). Five: x x y y (two loops on the first) or x y y x (a loop on a
#: loop).
_TWISTS = {
    3: [(((0, 1),), [((0, 2), None), ((1,), 0)])],
    5: [(((0, 1), (2, 3)), [((0, 2, 4), None), ((1,), 0), ((3,), 0)]),
        (((0, 3), (1, 2)), [((0, 4), None), ((1, 3), 0), ((2,), 1)])],
}


#: Vertices an outline's vertex nearest the tip is sought among: every this many.
_NEAREST_STRIDE = 8


def _sliver_twists(pieces: np.ndarray, areas: np.ndarray, flat: np.ndarray,
                   starts: np.ndarray, lengths: np.ndarray, references: np.ndarray,
                   sliver: float) -> np.ndarray:
    """Which outlines that noding cut into 3 or 5 pieces (``pieces``: (outlines, 3 or 5) in
    order along each) ``connected_section`` provably returns unchanged; ``areas``: their
    signed areas, ``flat[starts[i]:starts[i] + lengths[i]]`` their vertices.

    One or two crossings split an outline into loops (``_TWISTS``: which pieces, found by
    which piece boundaries are the same crossing; interleaved crossings x y x y are left to
    polygonising). Each loop meets its parent at one crossing; if it turns the other way it
    lies outside it (a figure eight; turning the same way it would lie inside), so if every
    loop does, the loops are the faces. Their signed areas are sums of their pieces'
    shoelace terms (loop 0's: the outline's less the others'). If all but the largest are
    smaller than ``sliver`` and their bounding boxes lie farther from the reference than
    a vertex of the outline (of every ``_NEAREST_STRIDE``-th, the nearest the reference)
    that lies outside those boxes (so on the largest loop), the face kept is the largest
    and the rest are dropped as slivers: the outline is returned as it is.
    """
    rows, count = pieces.shape
    result = np.zeros(rows, dtype=bool)
    heads = shapely.get_coordinates(shapely.get_point(pieces.ravel(), 0)).reshape(rows, count, 2)
    tails = shapely.get_coordinates(shapely.get_point(pieces.ravel(), -1)).reshape(rows, count,
                                                                                   2)
    chained = np.all(tails[:, :-1] == heads[:, 1:], axis=(1, 2)) \
        & np.all(tails[:, -1] == heads[:, 0], axis=1)
    for same, loops in _TWISTS[count]:
        match = chained.copy()
        for i, j in same:
            match &= np.all(tails[:, i] == tails[:, j], axis=1)
        for (i, _), (k, _) in zip(same, same[1:]):
            match &= ~np.all(tails[:, i] == tails[:, k], axis=1)  # two different crossings
        r = np.flatnonzero(match)
        if not len(r):
            continue
        inner = sorted({k for members, parent in loops if parent is not None for k in members})
        coords, index = shapely.get_coordinates(pieces[r][:, inner].ravel(), return_index=True)
        same_piece = index[1:] == index[:-1]
        cross = coords[:-1, 0] * coords[1:, 1] - coords[1:, 0] * coords[:-1, 1]
        term = 0.5 * np.bincount(index[:-1][same_piece], cross[same_piece],
                                 minlength=len(r) * len(inner)).reshape(len(r), len(inner))
        area = [None] + [term[:, [inner.index(k) for k in members]].sum(axis=1)
                         for members, parent in loops[1:]]
        area[0] = areas[r] - sum(area[1:])
        area = np.column_stack(area)  # (rows, loops)
        ok = np.ones(len(r), dtype=bool)
        for k, (_, parent) in enumerate(loops):
            if parent is not None:
                ok &= area[:, k] * area[:, parent] < 0
        size = np.abs(area)
        main = np.argmax(size, axis=1)
        others = np.where(np.arange(len(loops))[None] == main[:, None], 0.0, size)
        ok &= others.max(axis=1) < sliver
        box = shapely.bounds(pieces[r])  # (rows, pieces, 4)
        lo = np.stack([box[:, list(m), :2].min(axis=1) for m, _ in loops], axis=1)
        hi = np.stack([box[:, list(m), 2:].max(axis=1) for m, _ in loops], axis=1)
        # every _NEAREST_STRIDE-th vertex: the nearest of those to the reference is a vertex
        # (any one outside the small loops' boxes will do), found at a fraction of the cost
        taken = (lengths[r] + _NEAREST_STRIDE - 1) // _NEAREST_STRIDE
        owner = np.repeat(np.arange(len(r)), taken)
        group = np.concatenate([[0], np.cumsum(taken)[:-1]])
        vertices = flat[(np.arange(len(owner)) - np.repeat(group, taken)) * _NEAREST_STRIDE
                        + np.repeat(starts[r], taken)]
        ref = references[r]
        dist = ((vertices - ref[owner]) ** 2).sum(axis=1)
        at_min = np.flatnonzero(dist == np.minimum.reduceat(dist, group)[owner])
        nearest = vertices[at_min[np.searchsorted(owner[at_min], np.arange(len(r)))]]
        reach = np.sqrt(((nearest - ref) ** 2).sum(axis=1)) \
            + 1e-9 * np.sqrt(size[np.arange(len(r)), main])
        for k in range(len(loops)):
            small = main != k
            outside = np.any((nearest < lo[:, k]) | (nearest > hi[:, k]), axis=1)
            gap = np.maximum(np.maximum(lo[:, k] - ref, ref - hi[:, k]), 0.0)
            far = np.sqrt((gap ** 2).sum(axis=1)) > reach
            ok &= ~small | (outside & far)
        result[r] = ok
    return result


def _tip_circle(g: GearPair, profiles: MeshProfiles, name: str, phi: float | np.ndarray
                ) -> tuple[np.ndarray, float, float | np.ndarray]:
    """``(centre, radius, angle)`` of the middle of the tip land a cell is named after, at
    drive angle(s) phi: the point is centre + radius (cos angle, sin angle).
    """
    if name == 'V1':
        angle = (math.pi / 2 - math.pi / g.params.teeth_pinion
                 + profiles.pinion.flank_theta_at_working_radius + phi)
        return np.zeros(2), g.tip_radius_pinion, angle
    angle = (math.pi / 2 - math.pi / g.params.teeth_ring
             - profiles.ring.flank_theta_at_working_radius + phi * g.speed_ratio)
    return np.array(g.ring_center), g.tip_radius_ring, angle


def tip_references(g: GearPair, profiles: MeshProfiles, name: str, phi: np.ndarray
                   ) -> np.ndarray:
    """``tip_reference`` at each drive angle of ``phi`` (angles, 2)."""
    centre, radius, angle = _tip_circle(g, profiles, name, phi)
    return centre + radius * np.column_stack([np.cos(angle), np.sin(angle)])


def tip_reference(g: GearPair, profiles: MeshProfiles, name: str, phi: float) -> np.ndarray:
    """Middle of the tip land a cell is named after, at drive angle phi (pump frame, m).

    V1: pinion tooth 0 (its centre line at the pinion tip circle); V2: the ring tooth between
    pinion teeth 0 and 1 (at the ring tip circle).
    """
    centre, radius, angle = _tip_circle(g, profiles, name, phi)
    return centre + radius * np.array([math.cos(angle), math.sin(angle)])


def _segment_parts(x0: np.ndarray, x1: np.ndarray, dy: np.ndarray, edge: np.ndarray
                   ) -> np.ndarray:
    """Each segment's share of the integral of max(x - edge, 0) dy (exact; broadcasts)."""
    g0, g1 = x0 - edge, x1 - edge
    both = (g0 >= 0) & (g1 >= 0)
    mixed = (g0 > 0) != (g1 > 0)
    gpos = np.where(g0 > 0, g0, g1)
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(both, 0.5 * (g0 + g1) * dy,
                        np.where(mixed, 0.5 * gpos**2 / (np.abs(g0) + np.abs(g1)) * dy, 0.0))


class _MonotoneRuns:
    """The ring edges of a cell on its whole grid, cut into runs monotone in x, for exact
    half-plane areas at many edges at once (the sweep's fast path).

    The area of a region at x >= e is the sum over its boundary segments of their share of
    the integral of max(x - e, 0) dy. Along a run whose x never decreases, the segments wholly
    right of e form a suffix (their shares, (xm - e) dy, come from suffix sums), at most one
    segment straddles e (its exact quadratic share), and the rest add nothing; a binary search
    finds the split in each run. The result equals ``_segment_parts`` summed over all segments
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
            part = _segment_parts(self.vx[s], self.vx[s + 1], self.dy[s], e)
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
                part = _segment_parts(side * x0[sel], side * x1[sel], side * dy[sel], edges[j])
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
    pinion = _Window(profiles.pinion)
    ring = _Window(profiles.ring, np.array(g.ring_center))
    sliver = SLIVER_AREA * g.params.module**2
    phis, rings, areas, joined, dropped = {}, {}, {}, {}, {}
    for name in ('V1', 'V2'):
        cell = cells[name]
        grid = np.linspace(cell.birth, cell.death, points)
        pin = pinion.cuts(profiles.pinion.flank_theta_at_working_radius + grid, geo,
                          cell.outlet_end.pinion, cell.inlet_end.pinion, grid)
        rng = ring.cuts(-profiles.ring.flank_theta_at_working_radius + grid * g.speed_ratio,
                        geo, cell.outlet_end.ring, cell.inlet_end.ring, grid)
        outlines, coords, offsets = _outlines(pin, rng)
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


def _outlines(pin: _Cuts, ring: _Cuts) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Per angle, the cell outline: the pinion chain from its head to its tail, then the ring
    chain backward from its tail to its head, built in one pass over all angles (empty where
    either chain was not cut). Returns the outlines (views), the array they are views of
    (each followed by its first vertex again: closed line strings for GEOS) and where each
    starts in it (and its end).
    """
    ok = pin.ok & ring.ok
    n_pin = np.where(ok, pin.b - pin.a, 0)  # vertices strictly between the cuts
    n_ring = np.where(ok, ring.b - ring.a, 0)
    length = np.where(ok, n_pin + n_ring + 4, 0)
    block = np.where(ok, length + 1, 0)  # each outline, then its first vertex again
    start = np.cumsum(block) - block
    total = int(block.sum())
    out_x, out_y = np.empty(total), np.empty(total)
    # pinion forward from vertex a + 1, ring backward from vertex b (mod n: the base is
    # doubled); at rows start + 1 ... and start + 3 + n_pin ...
    for chain, count, first_vertex, step, first_row in (
            (pin, n_pin, pin.a + 1, 1, start + 1),
            (ring, n_ring, ring.b, -1, start + 3 + n_pin)):
        w = chain.window
        before = np.cumsum(count) - count
        run = np.arange(int(count.sum()))
        vertex = np.repeat(first_vertex % w.n - step * before, count) + step * run
        if step < 0:
            vertex += w.n  # stays within the doubled base
        x, y = w.base_x2[vertex], w.base_y2[vertex]
        c, s = np.repeat(chain.c, count), np.repeat(chain.s, count)
        rows = np.repeat(first_row - before, count) + run
        out_x[rows] = c * x - s * y + w.centre[0]
        out_y[rows] = s * x + c * y + w.centre[1]
    for rows, points in ((start, pin.head), (start + 1 + n_pin, pin.tail),
                         (start + 2 + n_pin, ring.tail), (start + 3 + n_pin + n_ring, ring.head),
                         (start + length, pin.head)):
        out_x[rows[ok]], out_y[rows[ok]] = points[ok, 0], points[ok, 1]
    coords = np.column_stack([out_x, out_y])
    views = [coords[a:a + n] for a, n in zip(start.tolist(), length.tolist())]
    return views, coords, np.append(start, total)


def groove_table(g: GearPair, cells: CellSet, geo: CellGeometry, points: int = 401
                 ) -> GrooveTable:
    """Relief-groove flow areas of V1 and V2 over their lives (``cell_sections`` of the pair,
    clipped by the groove edges of ``g.params``).
    """
    p = g.params
    return cell_sections(g, cells, geo, points).groove_table(
        p.groove_outlet_edge, p.groove_inlet_edge, p.groove_sides)


#: Radius of the cut search around its target point, in the outline's longest segments, and
#: the most outline vertices it looks at.
_CUT_REACH = 3.0
_CUT_NEIGHBOURS = 24

#: Half-width of the outline window of ``groove_table``, in pitches of the gear.
_MESH_PITCHES = 2.0


class _Window:
    """A gear outline in ``GearProfile.polygon`` order, placed cheaply: only the vertices
    within ``_MESH_PITCHES`` pitches of the mesh (the +y direction from the gear centre), by
    rotating the outline at rotation 0 (the same points as ``polygon`` to rounding), at many
    angles at once.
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
        step = np.hypot(*(np.roll(self.base, -1, axis=0) - self.base).T)
        self._longest = float(step.max())
        self._reach = _CUT_REACH * self._longest
        self._tree = cKDTree(self.base, balanced_tree=False, compact_nodes=False)
        self.base_x2 = np.tile(self.base[:, 0], 2)  # twice round: index without mod
        self.base_y2 = np.tile(self.base[:, 1], 2)

    def cuts(self, rotations_ccw: np.ndarray, geo: CellGeometry, a_end: LineEnd,
             b_end: LineEnd, phi: np.ndarray) -> _Cuts:
        """The cuts of line ends ``a_end`` and ``b_end`` at each angle (the gear turned by
        ``rotations_ccw[i]`` at drive angle ``phi[i]``): ``CellGeometry``'s cuts on the
        window's vertices, for the chain from a forward (polygon order) to b. ``ok`` is False
        where a cut may lie outside the window (the caller cuts the whole outline there).
        """
        rot = np.asarray(rotations_ccw, dtype=float)
        c, s = np.cos(rot), np.sin(rot)
        mesh = self.n - 1 - np.rint(np.mod(rot, 2 * math.pi) / self.pitch
                                    * self.per_pitch).astype(np.intp)
        first = (mesh - self.half) % self.n  # base index of each window's first vertex
        (ka, pa), (kb, pb) = [self._cuts(rot, c, s, first, geo._origin, geo._dirs[end.line],
                                         end.offset - geo._rb * phi) for end in (a_end, b_end)]
        return _Cuts(self, (ka >= 0) & (kb >= ka), first + ka, first + kb, pa, pb, c, s)

    def _cuts(self, rot: np.ndarray, c: np.ndarray, s: np.ndarray, first: np.ndarray,
              origin: np.ndarray, direction: np.ndarray, position: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """``_window_cuts`` at each rotation, searched near the target point only.

        The crossing nearest t = position is the one nearest the point origin + position
        direction. Only the segments with a vertex among the ``_CUT_NEIGHBOURS`` nearest it
        (within ``_reach``; a k-d tree of the outline) are tested: every vertex nearer than
        the farthest of those (r) is among them, so a crossing on any other segment is at
        least r - L/2 away (L the longest segment), and a nearer one found is the nearest of
        all. Where none is (no crossing that near: a cut on a fillet near birth or death),
        the whole window is searched as before. Returns (window segment index, -1 where the
        cut may lie beyond the window; cut points).
        """
        m = len(rot)
        target = origin + position[:, None] * direction - self.centre
        local = np.column_stack([c * target[:, 0] + s * target[:, 1],
                                 -s * target[:, 0] + c * target[:, 1]])
        # the _CUT_NEIGHBOURS vertices nearest the target (within _reach): every vertex
        # nearer than ``reach`` (the last one's distance, or _reach if fewer were found)
        dist, near = self._tree.query(local, k=_CUT_NEIGHBOURS, distance_upper_bound=self._reach)
        reach = np.where(np.isinf(dist[:, -1]), self._reach, dist[:, -1])
        k = np.full(m, -1, dtype=np.intp)
        point = np.zeros((m, 2))
        found = np.zeros(m, dtype=bool)
        valid = near < self.n
        if valid.any():
            verts = near[valid]
            owner = np.nonzero(valid)[0]
            # each segment that ends or starts at a vertex near the target (a segment seen
            # twice is the same candidate twice: harmless)
            owner = np.concatenate([owner, owner])
            start = np.concatenate([verts, (verts - 1) % self.n])
            end = (start + 1) % self.n
            cc, ss = c[owner], s[owner]
            x0 = cc * self.base[start, 0] - ss * self.base[start, 1] + self.centre[0]
            y0 = ss * self.base[start, 0] + cc * self.base[start, 1] + self.centre[1]
            x1 = cc * self.base[end, 0] - ss * self.base[end, 1] + self.centre[0]
            y1 = ss * self.base[end, 0] + cc * self.base[end, 1] + self.centre[1]
            nx, ny = -direction[1], direction[0]
            d0 = (x0 - origin[0]) * nx + (y0 - origin[1]) * ny
            d1 = (x1 - origin[0]) * nx + (y1 - origin[1]) * ny
            hit = (d0 * d1 <= 0) & (d0 != d1)
            owner, start = owner[hit], start[hit]
            x0, y0, x1, y1, d0, d1 = x0[hit], y0[hit], x1[hit], y1[hit], d0[hit], d1[hit]
            f = d0 / (d0 - d1)
            px, py = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
            t = (px - origin[0]) * direction[0] + (py - origin[1]) * direction[1]
            score = np.abs(t - position[owner])
            window = (start - first[owner]) % self.n
            order = np.lexsort((window, score, owner))
            lead = order[np.flatnonzero(np.diff(np.concatenate([[-1], owner[order]])))]
            sure = score[lead] < reach[owner[lead]] - 0.5 * self._longest
            lead = lead[sure]
            rows = owner[lead]
            found[rows] = True
            inside = (window[lead] > 0) & (window[lead] < 2 * self.half - 1)
            k[rows] = np.where(inside, window[lead], -1)
            point[rows] = np.column_stack([px[lead], py[lead]])
        rest = np.flatnonzero(~found)
        if len(rest):
            kr, pr = _window_cuts(self._place(rot[rest]), origin, direction, position[rest])
            k[rest], point[rest] = kr, pr
        return k, point

    def _place(self, rotations_ccw: np.ndarray) -> np.ndarray:
        """The window's vertices at each rotation (counter-clockwise polygon order), shape
        (angles, window, 2).
        """
        # the vertex at the mesh has th = rotation (mod 2 pi): outline index about
        # rotation / pitch * per_pitch, polygon index n - 1 - that
        mesh = self.n - 1 - np.rint(np.mod(rotations_ccw, 2 * math.pi) / self.pitch
                                    * self.per_pitch).astype(np.intp)
        index = (mesh[:, None] + np.arange(-self.half, self.half + 1)[None]) % self.n
        c, s = np.cos(rotations_ccw)[:, None], np.sin(rotations_ccw)[:, None]
        x, y = self.base[index, 0], self.base[index, 1]
        return np.stack([c * x - s * y + self.centre[0], s * x + c * y + self.centre[1]],
                        axis=-1)


@dataclasses.dataclass(frozen=True)
class _Cuts:
    """A chain of a gear outline at many angles: at angle i from the cut point ``head[i]``
    on base segment ``a[i]`` (mod n: from vertex a to a + 1) to ``tail[i]`` on segment
    ``b[i]``; ``ok[i]`` whether it was cut; ``c``, ``s``: cosine and sine of the rotation.
    """

    window: _Window
    ok: np.ndarray
    a: np.ndarray
    b: np.ndarray
    head: np.ndarray
    tail: np.ndarray
    c: np.ndarray
    s: np.ndarray


def _window_cuts(pts: np.ndarray, origin: np.ndarray, direction: np.ndarray,
                 position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``_cut`` on each row of window vertices ``pts`` (angles, window, 2): the crossing of
    the line origin + t direction nearest t = ``position[i]`` (segments between consecutive
    vertices). Returns (segment index, -1 where the nearest crossing might lie beyond the
    window or there is none; cut points (angles, 2)).
    """
    normal = np.array([-direction[1], direction[0]])
    rel = pts - origin
    d = rel @ normal
    d0, d1 = d[:, :-1], d[:, 1:]
    hit = (d0 * d1 <= 0) & (d0 != d1)
    with np.errstate(divide='ignore', invalid='ignore'):
        f = np.where(hit, d0 / (d0 - d1), 0.0)
    along = rel @ direction
    t = along[:, :-1] + f * (along[:, 1:] - along[:, :-1])
    score = np.where(hit, np.abs(t - position[:, None]), np.inf)
    k = np.argmin(score, axis=1)
    rows = np.arange(len(pts))
    fk = f[rows, k][:, None]
    point = pts[rows, k] + fk * (pts[rows, k + 1] - pts[rows, k])
    bad = ~np.isfinite(score[rows, k]) | (k == 0) | (k == d.shape[1] - 2)
    return np.where(bad, -1, k), point


#: Largest share of a cell's minimum by which its connected fluid region may differ from the
#: kinematic cell (sealed pockets and overlap lens) before the pair is refused.
MAX_INTERFERENCE_SHARE = 0.1

#: Largest difference between the joined outline's area and the kinematic parabola, as a share
#: of the cell's largest area. Polyline discretisation gives about 1e-5, ends cut on the fillets
#: near birth or death a few 1e-3; a cut that missed its tooth gives order 1.
MAX_OUTLINE_MISMATCH = 0.02


def interference_figures(cells: CellSet, sections: CellSections) -> dict[str, dict[str, float]]:
    """Per cell (V1, V2), over its life grid: the largest difference between the kinematic area
    and the connected fluid region (``area_difference``, m^2 per m of face width, and
    ``share_of_minimum``), and the largest sealed-off area (``sealed_area``, pockets plus the
    overlap lens, m^2 per m).
    """
    out = {}
    for name in ('V1', 'V2'):
        cell = cells[name]
        diff = float(np.abs(cell.area(sections.phi[name]) - sections.area[name]).max())
        out[name] = {'area_difference': diff,
                     'share_of_minimum': diff / cell.min_in_life()[1],
                     'sealed_area': float(sections.dropped[name].max())}
    return out


def check_cells(g: GearPair, cells: CellSet, sections: CellSections) -> None:
    """``GeometryError`` for cells the model cannot represent: no volume, an outline that does
    not follow the kinematic law (a cut that missed its tooth), or overlapping outlines that
    seal off more than ``MAX_INTERFERENCE_SHARE`` of the cell.
    """
    for name in ('V1', 'V2', 'V'):
        angle, area = cells[name].min_in_life()
        if not area > 0:
            raise GeometryError(
                g.params, GEAR_PARAMETERS,
                f'cell {name} has no volume (smallest area {area * 1e6:.4g} mm^2 per m of '
                f'face width at {angle:.4f} rad): the teeth leave no trapped space')
    figures = interference_figures(cells, sections)
    for name in ('V1', 'V2'):
        kinematic = cells[name].area(sections.phi[name])
        mismatch = np.abs(kinematic - sections.joined_area[name]).max() / kinematic.max()
        if not mismatch <= MAX_OUTLINE_MISMATCH:
            raise GeometryError(
                g.params, GEAR_PARAMETERS,
                f'the outline of cell {name} does not follow its kinematic law (differs by '
                f'{mismatch:.3g} of its largest area): its end cuts miss the teeth that bound '
                'it, or the outlines overlap so far that the cell splits (a tip running on the '
                'root: raise clearance_coeff)')
        share = figures[name]['share_of_minimum']
        if share > MAX_INTERFERENCE_SHARE:
            raise GeometryError(
                g.params, tuple(n for n in GEAR_PARAMETERS if n != 'backlash'),
                f'interference too deep: where the tooth outlines overlap, the fluid region '
                f'of cell {name} differs from the kinematic cell by {share:.1%} of its minimum '
                f'(limit {MAX_INTERFERENCE_SHARE:.0%}); the pair cannot turn as modelled. '
                'Reduce the addenda or change the shifts (or raise clearance_coeff if a tip '
                'runs on the root)')
