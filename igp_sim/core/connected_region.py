"""The connected fluid region of a cell whose joined outline crosses itself.

Where the two gear outlines overlap (tip interference), the joined outline crosses itself: it
bounds the cell, plus pockets of fluid sealed off between the overlap and a contact, minus the
lens where the solids overlap. ``connected_section`` splits it into its faces (GEOS noding and
polygonising, through shapely) and keeps the one face that holds the tooth tip the cell is
named after: the connected fluid region (docs/cells_under_interference.md);
``connected_sections`` does it for many outlines at once.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from igp_sim.core.polygon import shoelace

__all__ = ['SLIVER_AREA', 'connected_section', 'connected_sections']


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
