"""Tooth profiles by the generating method (paper eqs. 1-5, docs/model.md section 2).

A rack cutter (tip line, tip fillet of radius rho_f, straight flank at the pressure angle) rolls
on the reference circle of each gear; the gear profile is the envelope of the cutter positions,
found point by point from the equation of meshing (the cutter normal passes through the
rolling point). Where the envelope folds (pinion undercut, or the ring root, where the straight
flank's envelope runs past the root circle), the loop is cut off, which leaves the boundary of
the material the cutter does not remove locally.

Profiles are closed polygons (counter-clockwise, m) in the frame of ``geometry.py``, placed at
drive angle phi: at phi = 0 the drive flank of pinion tooth 0 and the facing ring flank both
pass through the pitch point P.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from igp_sim.core.geometry import GearPair, GeometryError

#: points on each piece of the cutter half-profile
_FLANK_POINTS = 700
_FILLET_POINTS = 160
_TIP_POINTS = 40
_ARC_STEP = 2e-3  # rad between points of tip and root arcs


def _cutter_half(alpha: float, clearance_depth: float, fillet: float, half_width_ref: float,
                 flank_height: float) -> tuple[np.ndarray, np.ndarray]:
    """Right half of a rack cutter tooth in (w, h): w across, h depth below its reference line.

    Returns points ordered from the tooth centre on the tip line, over the fillet, up the
    flank to depth -flank_height, and their unit outward normals.
    """
    tan_a, sin_a, cos_a = math.tan(alpha), math.sin(alpha), math.cos(alpha)
    h_tip = clearance_depth
    h_c = h_tip - fillet
    w_c = half_width_ref - h_c * tan_a - fillet / cos_a
    if w_c < 0:
        raise ValueError(
            f'tool fillet radius {fillet * 1e3:.4g} mm does not fit on the rack tooth tip; '
            'reduce tool_fillet_coeff')
    w_tip = np.linspace(0.0, w_c, _TIP_POINTS, endpoint=False)
    tip = np.column_stack([w_tip, np.full_like(w_tip, h_tip)])
    tip_n = np.tile([0.0, 1.0], (len(w_tip), 1))
    t = np.linspace(math.pi / 2, alpha, _FILLET_POINTS, endpoint=False)
    fil = np.column_stack([w_c + fillet * np.cos(t), h_c + fillet * np.sin(t)])
    fil_n = np.column_stack([np.cos(t), np.sin(t)])
    h_t = h_c + fillet * sin_a
    h = np.linspace(h_t, -flank_height, _FLANK_POINTS)
    fl = np.column_stack([half_width_ref - h * tan_a, h])
    fl_n = np.tile([cos_a, sin_a], (len(h), 1))
    return np.vstack([tip, fil, fl]), np.vstack([tip_n, fil_n, fl_n])


def _envelope(points: np.ndarray, normals: np.ndarray, radius: float, shift: float,
              internal: bool) -> np.ndarray:
    """Envelope of the cutter half (w, h) on a gear of reference ``radius``, in polar (r, theta).

    theta is measured clockwise from the gear's +y axis, on which the cutter tooth (a tooth
    space of the gear) is centred. The cutter reference line lies ``shift`` (x m) from the
    rolling line, away from the gear centre for the pinion and into the ring for the ring.
    """
    w, h = points[:, 0], points[:, 1]
    nw, nh = normals[:, 0], normals[:, 1]
    sign = -1.0 if internal else 1.0  # depth direction: toward the centre (pinion) or away
    x, y = w, shift - sign * h  # fixed frame: rolling line y = 0, gear centre (0, -radius)
    nx, ny = nw, -sign * nh
    roll = -x + y * nx / ny  # rack travel at which this point is in contact
    theta = roll / radius
    px, py = x + roll, y + radius
    gx = np.cos(theta) * px - np.sin(theta) * py
    gy = np.sin(theta) * px + np.cos(theta) * py
    return np.column_stack([np.hypot(gx, gy), np.arctan2(gx, gy)])


def _segments_cross(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Intersection parameters (t on a, u on b) of segment pairs, NaN where they don't cross."""
    da, db = a1 - a0, b1 - b0
    den = da[..., 0] * db[..., 1] - da[..., 1] * db[..., 0]
    off = b0 - a0
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (off[..., 0] * db[..., 1] - off[..., 1] * db[..., 0]) / den
        u = (off[..., 0] * da[..., 1] - off[..., 1] * da[..., 0]) / den
    ok = (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1) & (den != 0)
    return np.where(ok, t, np.nan), np.where(ok, u, np.nan)


def _crossings(curve: np.ndarray, block: int = 32) -> dict[int, tuple[int, float]]:
    """Per segment i of the open polyline, the last later segment j >= i + 2 that it crosses
    and the parameter t of the crossing on segment i (``_segments_cross`` of the pair).

    Only pairs of segments in blocks of ``block`` consecutive segments whose bounding boxes
    overlap are tested (segments in blocks apart cannot cross); the numbers are those of
    testing every pair.
    """
    a0, a1 = curve[:-1], curve[1:]
    segments = len(a0)
    lo, hi = np.minimum(a0, a1), np.maximum(a0, a1)
    blocks = range(0, segments, block)
    box_lo = np.array([lo[b:b + block].min(axis=0) for b in blocks])
    box_hi = np.array([hi[b:b + block].max(axis=0) for b in blocks])
    overlap = np.all((box_lo[:, None] <= box_hi[None]) & (box_lo[None] <= box_hi[:, None]),
                     axis=2)
    last: dict[int, tuple[int, float]] = {}
    for bi, bj in zip(*np.nonzero(np.triu(overlap))):
        i = np.arange(bi * block, min((bi + 1) * block, segments))
        j = np.arange(bj * block, min((bj + 1) * block, segments))
        t, _ = _segments_cross(a0[i][:, None], a1[i][:, None], a0[j][None], a1[j][None])
        hit_i, hit_j = np.nonzero(~np.isnan(t) & (j[None] >= i[:, None] + 2))
        for row, col in zip(hit_i, hit_j):
            seg, other = int(i[row]), int(j[col])
            if seg not in last or other > last[seg][0]:
                last[seg] = (other, float(t[row, col]))
    return last


def remove_loops(curve: np.ndarray) -> np.ndarray:
    """Cut the self-intersection loops out of an open polyline (N x 2), keeping its ends."""
    n = len(curve)
    out = [curve[0]]
    i = 0
    crossings = _crossings(curve)
    while i < n - 1:
        hit = crossings.get(i)
        if hit is None:
            out.append(curve[i + 1])
            i += 1
        else:
            j_hit, t = hit
            out.append(curve[i] + t * (curve[i + 1] - curve[i]))
            i = j_hit
            out.append(curve[i + 1])
            i += 1
    return np.asarray(out)


def _clip_radius(polar: np.ndarray, limit: float, keep_below: bool) -> np.ndarray:
    """Cut the (r, theta) curve where it first leaves r <= limit (or r >= limit)."""
    r = polar[:, 0]
    bad = r > limit if keep_below else r < limit
    idx = np.flatnonzero(bad)
    if not len(idx):
        return polar
    k = idx[0]
    if k == 0:
        raise ValueError('profile starts outside its radial limit')
    f = (limit - r[k - 1]) / (r[k] - r[k - 1])
    cut = polar[k - 1] + f * (polar[k] - polar[k - 1])
    cut[0] = limit
    return np.vstack([polar[:k], cut])


def _clip_theta(polar: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    """Cut the curve where theta first exceeds ``limit``; True if it was cut there."""
    th = polar[:, 1]
    idx = np.flatnonzero(th > limit)
    if not len(idx):
        return polar, False
    k = idx[0]
    f = (limit - th[k - 1]) / (th[k] - th[k - 1])
    cut = polar[k - 1] + f * (polar[k] - polar[k - 1])
    cut[1] = limit
    return np.vstack([polar[:k], cut]), True


def _arc(radius: float, th0: float, th1: float) -> np.ndarray:
    n = max(2, int(abs(th1 - th0) / _ARC_STEP) + 2)
    th = np.linspace(th0, th1, n)
    return np.column_stack([np.full(n, radius), th])


@dataclasses.dataclass(frozen=True)
class GearProfile:
    """One generated gear: half a pitch in polar form and the flank crossing of ``rw``.

    ``half`` runs (r, theta) from the tooth-space centre (theta = 0) to the tooth centre
    (theta = pi/z), theta clockwise from the gear's +y axis. ``pointed`` reports, for the
    ring, a tooth space that closes before the root circle (pointed teeth are refused with a
    ``GeometryError``, so it is always False for the pinion).
    """

    teeth: int
    half: np.ndarray
    flank_theta_at_working_radius: float
    pointed: bool
    internal: bool

    def pitch_polar(self) -> np.ndarray:
        """One full pitch, theta in [0, 2 pi/z]: the half and its mirror image."""
        pitch = 2 * math.pi / self.teeth
        mirror = self.half[::-1].copy()
        mirror[:, 1] = pitch - mirror[:, 1]
        return np.vstack([self.half, mirror[1:-1]])

    def polygon(self, rotation_ccw: float) -> np.ndarray:
        """Whole gear outline in gear-centred Cartesian coordinates, counter-clockwise, m.

        The gear's +y axis (tooth-space centre 0) is turned by ``rotation_ccw`` rad.
        """
        one = self.pitch_polar()
        pitch = 2 * math.pi / self.teeth
        th = (one[None, :, 1] + pitch * np.arange(self.teeth)[:, None]).ravel()
        r = np.tile(one[:, 0], self.teeth)
        ang = math.pi / 2 - th + rotation_ccw  # math angle, counter-clockwise from +x
        pts = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
        return pts[::-1].copy()  # theta clockwise -> reverse for counter-clockwise order


def generate_pinion(g: GearPair) -> GearProfile:
    """Pinion generated by the rack, thinned by backlash/cos(alpha) at the reference circle."""
    p = g.params
    m, alpha = p.module, p.pressure_angle
    half_w = math.pi * m / 4 + p.backlash / (2 * math.cos(alpha))  # cutter = tooth space
    polar = generated_envelope(alpha, (p.addendum_coeff + p.clearance_coeff) * m,
                               p.tool_fillet_coeff * m, half_w, 2.5 * m, g.pitch_radius_pinion,
                               p.shift_pinion * m, internal=False)
    polar = _clip_radius(polar, g.tip_radius_pinion, keep_below=True)
    tooth_centre = math.pi / p.teeth_pinion
    polar, pointed = _clip_theta(polar, tooth_centre)
    if pointed:
        raise GeometryError(
            p, ('backlash', 'module', 'shift_pinion', 'addendum_coeff', 'pressure_angle',
                'tip_convention'),
            f'the pinion teeth come to a point at radius {polar[-1, 0] * 1e3:.4f} mm, below '
            f'their tip circle {g.tip_radius_pinion * 1e3:.4f} mm (the backlash thins them, '
            'a large shift sharpens them): no tip land to seal the cells; reduce backlash or '
            'shift_pinion')
    polar = np.vstack([polar, _arc(g.tip_radius_pinion, polar[-1, 1], tooth_centre)[1:]])
    theta_w = _theta_at_radius(polar, g.working_radius_pinion)
    return GearProfile(p.teeth_pinion, polar, theta_w, pointed, internal=False)


def generate_ring(g: GearPair) -> GearProfile:
    """Ring gear generated by the imaginary rack rolling inside its reference circle."""
    p = g.params
    m, alpha = p.module, p.pressure_angle
    polar = generated_envelope(alpha, (p.addendum_coeff + p.clearance_coeff) * m,
                               p.tool_fillet_coeff * m, math.pi * m / 4, 2.5 * m,
                               g.pitch_radius_ring, p.shift_ring * m, internal=True)
    # The space may close before the root circle: cut where theta goes negative.
    neg = np.flatnonzero(polar[:, 1] < 0)
    pointed = False
    if len(neg) and neg[-1] > 0:
        k = neg[-1]
        f = polar[k, 1] / (polar[k, 1] - polar[k + 1, 1])
        cut = polar[k] + f * (polar[k + 1] - polar[k])
        cut[1] = 0.0
        polar = np.vstack([cut, polar[k + 1:]])
        pointed = True
    polar = _clip_radius(polar, g.tip_radius_ring, keep_below=False)
    tooth_centre = math.pi / p.teeth_ring
    polar, tooth_pointed = _clip_theta(polar, tooth_centre)
    if tooth_pointed:
        raise GeometryError(
            p, ('module', 'shift_ring', 'addendum_coeff', 'pressure_angle', 'teeth_ring',
                'tip_convention'),
            f'the ring teeth come to a point at radius {polar[-1, 0] * 1e3:.4f} mm, short of '
            f'their tip circle {g.tip_radius_ring * 1e3:.4f} mm: no tip land to seal the '
            'cells; reduce shift_ring')
    polar = np.vstack([polar, _arc(g.tip_radius_ring, polar[-1, 1], tooth_centre)[1:]])
    theta_w = _theta_at_radius(polar, g.working_radius_ring)
    return GearProfile(p.teeth_ring, polar, theta_w, pointed, internal=True)


@functools.lru_cache(maxsize=16)
def generated_envelope(alpha: float, clearance_depth: float, fillet: float,
                       half_width_ref: float, flank_height: float, radius: float, shift: float,
                       internal: bool) -> np.ndarray:
    """The loop-free envelope (r, theta) of the rack cutter half (``_cutter_half``) on a
    gear of reference ``radius`` (``_envelope``), before it is clipped to the gear's tip.

    A pure function of its numbers, kept for the last 16 of them (read-only): a design study
    that changes only the pinion (backlash, its shift) generates the ring's envelope once.
    """
    pts, nrm = _cutter_half(alpha, clearance_depth, fillet, half_width_ref, flank_height)
    polar = _loop_free(_envelope(pts, nrm, radius, shift, internal))
    polar.setflags(write=False)
    return polar


def _loop_free(polar: np.ndarray) -> np.ndarray:
    """Remove envelope loops, working on Cartesian points of the (r, theta) curve."""
    xy = np.column_stack([polar[:, 0] * np.sin(polar[:, 1]), polar[:, 0] * np.cos(polar[:, 1])])
    xy = remove_loops(xy)
    return np.column_stack([np.hypot(xy[:, 0], xy[:, 1]), np.arctan2(xy[:, 0], xy[:, 1])])


def _theta_at_radius(polar: np.ndarray, radius: float) -> float:
    r = polar[:, 0]
    idx = np.flatnonzero((r[:-1] - radius) * (r[1:] - radius) <= 0)
    if not len(idx):
        raise ValueError(f'flank does not reach radius {radius * 1e3:.4f} mm')
    k = idx[-1]
    f = (radius - r[k]) / (r[k + 1] - r[k])
    return float(polar[k, 1] + f * (polar[k + 1, 1] - polar[k, 1]))


@dataclasses.dataclass(frozen=True)
class MeshProfiles:
    """Both generated gears, placed in the pump frame by drive angle."""

    geometry: GearPair
    pinion: GearProfile
    ring: GearProfile

    @classmethod
    def generate(cls, g: GearPair) -> MeshProfiles:
        """Generate both profiles for ``g``."""
        return cls(g, generate_pinion(g), generate_ring(g))

    def pinion_polygon(self, phi: float) -> np.ndarray:
        """Pinion outline at drive angle phi (rad), counter-clockwise, pump frame, m.

        At phi = 0 the drive (left) flank of tooth 0 passes through P; that tooth has its
        back flank on the outlet side (x > 0).
        """
        # the half-profile flank is the left flank of the tooth at theta = pi/z1
        return self.pinion.polygon(self.pinion.flank_theta_at_working_radius + phi)

    def ring_polygon(self, phi: float) -> np.ndarray:
        """Ring bore outline at drive angle phi (rad), counter-clockwise, pump frame, m.

        At phi = 0 the inlet-side wall of tooth space 0 (the ring flank in contact with the
        pinion drive flank) passes through P; the space holds pinion tooth 0.
        """
        g = self.geometry
        poly = self.ring.polygon(-self.ring.flank_theta_at_working_radius
                                 + phi * g.speed_ratio)
        return poly + np.array(g.ring_center)
