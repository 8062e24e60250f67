"""Tip and transition interference of the generated pair, measured on the outlines.

The analytic check (``GearPair.involute_interference``) says whether the path of contact runs
past the pinion involute; this module measures by how much the outlines actually overlap while
they turn through a mesh period: the deepest point of either gear inside the other, in m.
"""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path

from igp_sim.core.profiles import MeshProfiles


def _inside(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test for each point (matplotlib's compiled crossing test)."""
    return Path(poly, closed=False).contains_points(points)


def _distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance from each point to the closed polyline."""
    a = poly[None]
    ab = np.roll(poly, -1, axis=0)[None] - a
    ap = points[:, None] - a
    t = np.clip(np.sum(ap * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), 1e-300), 0, 1)
    d = ap - t[..., None] * ab
    return np.sqrt(np.min(np.sum(d * d, axis=2), axis=1))


def _crop(poly: np.ndarray, half_width: float, y_min: float) -> np.ndarray:
    """The contiguous run of outline points with |x| < half_width and y > y_min."""
    keep = (np.abs(poly[:, 0]) < half_width) & (poly[:, 1] > y_min)
    start = int(np.flatnonzero(~keep)[0]) if not keep.all() else 0
    rolled = np.roll(poly, -start, axis=0)
    return rolled[np.roll(keep, -start)]


def outline_overlap(profiles: MeshProfiles, steps: int = 240) -> dict[str, float]:
    """Deepest penetration (m) over one mesh period: ``ring_into_pinion`` (a ring tip land
    into the pinion) and ``pinion_into_ring`` (a pinion tip land into the ring).

    The tip lands (with their sharp corners) are the parts that reach into the other gear;
    their points are tested against the other outline, cropped to the mesh zone around P.
    """
    g = profiles.geometry
    depth = {'ring_into_pinion': 0.0, 'pinion_into_ring': 0.0}
    m = g.params.module
    reach = max(g.approach_length, g.recess_length) + 3 * m  # crop window half-width
    y_min = g.root_radius_pinion * 0.5
    o2 = np.array(g.ring_center)
    for phi in np.linspace(0.0, g.mesh_period, steps, endpoint=False):
        pin = _crop(profiles.pinion_polygon(float(phi)), reach, y_min)
        ring = _crop(profiles.ring_polygon(float(phi)), reach, y_min)
        ring_tips = ring[np.abs(np.hypot(*(ring - o2).T) - g.tip_radius_ring) < 1e-9]
        pin_tips = pin[np.abs(np.hypot(*pin.T) - g.tip_radius_pinion) < 1e-9]
        for key, points, other, outside in (('ring_into_pinion', ring_tips, pin, False),
                                            ('pinion_into_ring', pin_tips, ring, True)):
            points = points[np.abs(points[:, 0]) < reach - 2 * m]  # well inside the crop
            if not len(points):
                continue
            hit = _inside(points, other) != outside
            if hit.any():
                depth[key] = max(depth[key], float(_distance(points[hit], other).max()))
    return depth
