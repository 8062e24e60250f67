"""Polygon primitives of the cell outlines: a line's cut through an outline, the chain between
two cuts, signed areas and exact half-plane areas (numpy, no geometry library).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ['Cut', 'outline_chain', 'half_plane_area', 'line_cut', 'segment_parts', 'shoelace']


@dataclasses.dataclass(frozen=True)
class Cut:
    index: int  # segment index in the polygon (from vertex index to index + 1)
    point: np.ndarray


def line_cut(poly: np.ndarray, origin: np.ndarray, direction: np.ndarray, position: float) -> Cut:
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
    return Cut(int(idx[k]), pts[k])


def outline_chain(poly: np.ndarray, a: Cut, b: Cut) -> np.ndarray:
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


def segment_parts(x0: np.ndarray, x1: np.ndarray, dy: np.ndarray, edge: np.ndarray
                   ) -> np.ndarray:
    """Each segment's share of the integral of max(x - edge, 0) dy (exact; broadcasts)."""
    g0, g1 = x0 - edge, x1 - edge
    both = (g0 >= 0) & (g1 >= 0)
    mixed = (g0 > 0) != (g1 > 0)
    gpos = np.where(g0 > 0, g0, g1)
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(both, 0.5 * (g0 + g1) * dy,
                        np.where(mixed, 0.5 * gpos**2 / (np.abs(g0) + np.abs(g1)) * dy, 0.0))
