"""A trapped cell's outline cut from the generated profiles, at one drive angle or many.

A cell's outline is the pinion outline between its two ends, the ring outline back again, and
the straight cuts at the ends (a drive contact closes it; the backlash gap is cut along the
coast line): ``CellGeometry.polygon`` at one angle; ``OutlineWindow`` and ``window_outlines``
at many angles at once, placing only the part of each gear outline near the mesh. The tip
references (``tip_reference``) name the point of the tip land each cell is named after.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial import cKDTree

from igp_sim.core.cells import CellEnd, CellSet, LineEnd, build_cells
from igp_sim.core.geometry import GearPair
from igp_sim.core.polygon import Cut, line_cut, outline_chain, shoelace
from igp_sim.core.profiles import GearProfile, MeshProfiles

__all__ = ['CellGeometry', 'OutlineWindow', 'WindowCuts', 'anchored_cells', 'tip_reference',
           'tip_references', 'window_outlines']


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

    def _end_cut(self, poly: np.ndarray, end: LineEnd, phi: float) -> Cut:
        return line_cut(poly, self._origin, self._dirs[end.line], end.offset - self._rb * phi)

    def polygon(self, inlet: CellEnd, outlet: CellEnd, phi: float) -> np.ndarray:
        """Counter-clockwise outline of the cell between two ends at drive angle phi."""
        pin = self.profiles.pinion_polygon(phi)
        ring = self.profiles.ring_polygon(phi)
        pin_chain = outline_chain(pin, self._end_cut(pin, outlet.pinion, phi),
                           self._end_cut(pin, inlet.pinion, phi))
        ring_chain = outline_chain(ring, self._end_cut(ring, outlet.ring, phi),
                            self._end_cut(ring, inlet.ring, phi))
        return np.vstack([pin_chain, ring_chain[::-1]])

    def area(self, inlet: CellEnd, outlet: CellEnd, phi: float) -> float:
        """Cell area at phi, m^2."""
        return abs(shoelace(self.polygon(inlet, outlet, phi)))


def anchored_cells(profiles: MeshProfiles) -> tuple[CellSet, CellGeometry]:
    """Kinematic cells anchored to the polygon area at each parabola's vertex."""
    geo = CellGeometry(profiles)
    return build_cells(profiles.geometry, geo.area), geo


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


#: Radius of the cut search around its target point, in the outline's longest segments, and
#: the most outline vertices it looks at.
_CUT_REACH = 3.0


_CUT_NEIGHBOURS = 24


#: Half-width of the outline window of ``groove_table``, in pitches of the gear.
_MESH_PITCHES = 2.0


class OutlineWindow:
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
             b_end: LineEnd, phi: np.ndarray) -> WindowCuts:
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
        return WindowCuts(self, (ka >= 0) & (kb >= ka), first + ka, first + kb, pa, pb, c, s)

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
class WindowCuts:
    """A chain of a gear outline at many angles: at angle i from the cut point ``head[i]``
    on base segment ``a[i]`` (mod n: from vertex a to a + 1) to ``tail[i]`` on segment
    ``b[i]``; ``ok[i]`` whether it was cut; ``c``, ``s``: cosine and sine of the rotation.
    """

    window: OutlineWindow
    ok: np.ndarray
    a: np.ndarray
    b: np.ndarray
    head: np.ndarray
    tail: np.ndarray
    c: np.ndarray
    s: np.ndarray


def _window_cuts(pts: np.ndarray, origin: np.ndarray, direction: np.ndarray,
                 position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``line_cut`` on each row of window vertices ``pts`` (angles, window, 2): the crossing of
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


def window_outlines(pin: WindowCuts, ring: WindowCuts
                    ) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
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
