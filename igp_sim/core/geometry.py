"""Analytic geometry of the involute internal gear pair (docs/model.md sections 1-2).

Frame (docs/model.md section 1): pinion centre O1 at the origin, ring centre O2 at (0, -a'), pitch
point P at (0, rw1). x is measured from the centre line; the outlet side is x > 0, where teeth
enter mesh. The pinion turns counter-clockwise (drive angle phi > 0), the ring with it at
z1/z2 of its speed.

Lines of action through P (unit vectors):
- drive line (LOA1), driving-flank contacts: point P + s (cos a', -sin a'), s > 0 outlet side;
- coast line (LOA2), back-flank contacts: point P + b (cos a', sin a'), b > 0 outlet side.
Contacts on both lines move toward the inlet at rb1 per radian of phi: s = s(0) - rb1 phi.
"""

from __future__ import annotations

import dataclasses
import math

from scipy.optimize import brentq

from igp_sim.parameters import ModelParameters, ParameterError


def involute(angle: float) -> float:
    """inv(a) = tan(a) - a."""
    return math.tan(angle) - angle


def inverse_involute(value: float) -> float:
    """The angle a in (0, pi/2) with inv(a) = value (value > 0)."""
    if value <= 0:
        raise ValueError(f'inverse involute needs a positive value, got {value!r}')
    return brentq(lambda a: involute(a) - value, 1e-9, math.pi / 2 - 1e-9, xtol=1e-16,
                  rtol=1e-15, maxiter=200)


#: The parameters that shape the gears (all of them enter the generated outlines).
GEAR_PARAMETERS = ('module', 'pressure_angle', 'teeth_pinion', 'teeth_ring', 'shift_pinion',
                   'shift_ring', 'addendum_coeff', 'clearance_coeff', 'tool_fillet_coeff',
                   'tip_convention', 'backlash')


class GeometryError(ParameterError):
    """Parameters, each within its range, that together make no working internal gear pair.

    The message names the parameters involved with their values, then the problem and what to
    change; ``names`` holds those parameter names.
    """

    def __init__(self, params: ModelParameters, names: tuple[str, ...], problem: str) -> None:
        self.names = tuple(names)
        values = ', '.join(f'{n}={getattr(params, n)!r}' for n in self.names)
        super().__init__(f'parameters {values}: {problem}')


@dataclasses.dataclass(frozen=True)
class GearPair:
    """Derived geometry of the pair, all lengths in m and angles in rad.

    ``approach_length`` is P to the start of contact on the drive line (ring tip circle,
    outlet side); ``recess_length`` is P to the end of contact (pinion tip circle, inlet side).
    ``back_flank_offset`` (u0) is the coast-line position at phi = 0 of the ring flank facing
    the back flank of the pinion tooth whose drive flank is at P; the pinion back flank itself
    lies ``backlash`` closer to the inlet.
    """

    params: ModelParameters
    center_distance_ref: float
    center_distance: float
    working_pressure_angle: float
    center_distance_modification: float
    tip_shortening: float
    pitch_radius_pinion: float
    pitch_radius_ring: float
    base_radius_pinion: float
    base_radius_ring: float
    working_radius_pinion: float
    working_radius_ring: float
    base_pitch: float
    tip_radius_pinion: float
    tip_radius_ring: float
    root_radius_pinion: float
    root_radius_ring: float
    contact_ratio: float
    approach_length: float
    recess_length: float
    back_flank_offset: float

    @classmethod
    def from_parameters(cls, p: ModelParameters) -> GearPair:
        """Compute the pair's geometry; ``GeometryError`` if it cannot mesh."""
        m, alpha = p.module, p.pressure_angle
        z1, z2, x1, x2 = p.teeth_pinion, p.teeth_ring, p.shift_pinion, p.shift_ring
        ha, c = p.addendum_coeff, p.clearance_coeff
        inv_w = involute(alpha) + 2 * (x2 - x1) * math.tan(alpha) / (z2 - z1)
        if inv_w <= 0:
            raise GeometryError(
                p, ('shift_pinion', 'shift_ring', 'pressure_angle', 'teeth_pinion', 'teeth_ring'),
                f'shift_ring - shift_pinion = {x2 - x1:g} gives no working pressure angle '
                f'(inv a\' = {inv_w:g} <= 0); increase shift_ring or decrease shift_pinion')
        alpha_w = inverse_involute(inv_w)
        a_ref = m * (z2 - z1) / 2
        a_w = a_ref * math.cos(alpha) / math.cos(alpha_w)
        y = (a_w - a_ref) / m
        dy = (x2 - x1) - y
        r1, r2 = m * z1 / 2, m * z2 / 2
        rb1, rb2 = r1 * math.cos(alpha), r2 * math.cos(alpha)
        rw1, rw2 = rb1 / math.cos(alpha_w), rb2 / math.cos(alpha_w)
        pb = math.pi * m * math.cos(alpha)
        short = dy if p.tip_convention == 'paper' else 0.0
        ra1 = r1 + (ha + x1 - short) * m
        ra2 = r2 - (ha - x2 + short) * m
        rf1 = r1 - (ha + c - x1) * m
        rf2 = r2 + (ha + c + x2) * m
        _check_cutter(p)
        if ra2 <= rb2:
            raise GeometryError(
                p, ('teeth_ring', 'shift_ring', 'addendum_coeff', 'pressure_angle',
                    'tip_convention'),
                f'ring tip radius {ra2 * 1e3:.4f} mm is inside the ring base circle '
                f'{rb2 * 1e3:.4f} mm: the ring flank has no involute; increase shift_ring or '
                'teeth_ring')
        if ra1 <= rb1:
            raise GeometryError(
                p, ('teeth_pinion', 'shift_pinion', 'addendum_coeff', 'pressure_angle',
                    'tip_convention'),
                f'pinion tip radius {ra1 * 1e3:.4f} mm is inside the pinion base circle '
                f'{rb1 * 1e3:.4f} mm: the pinion flank has no involute; increase shift_pinion')
        if ra1 >= ra2 or rf1 <= 0:
            raise GeometryError(
                p, ('teeth_pinion', 'teeth_ring', 'shift_pinion', 'shift_ring',
                    'addendum_coeff', 'clearance_coeff'),
                f'radii do not nest: pinion tip {ra1 * 1e3:.4f} mm, ring tip {ra2 * 1e3:.4f} '
                f'mm, pinion root {rf1 * 1e3:.4f} mm')
        approach = rw2 * math.sin(alpha_w) - math.sqrt(ra2**2 - rb2**2)
        recess = math.sqrt(ra1**2 - rb1**2) - rw1 * math.sin(alpha_w)
        eps = (z1 * (math.tan(math.acos(rb1 / ra1)) - math.tan(alpha_w))
               - z2 * (math.tan(math.acos(rb2 / ra2)) - math.tan(alpha_w))) / (2 * math.pi)
        if eps <= 1.0 or approach <= 0 or recess <= 0:
            raise GeometryError(
                p, ('teeth_pinion', 'teeth_ring', 'shift_pinion', 'shift_ring',
                    'addendum_coeff', 'pressure_angle', 'tip_convention'),
                f'contact ratio {eps:.4f} (approach {approach * 1e3:.4f} mm, recess '
                f'{recess * 1e3:.4f} mm): a contact ratio <= 1, or a path of contact that does '
                'not pass the pitch point, cannot seal a trapped cell; raise addendum_coeff or '
                'change the shifts')
        thickness = m * (math.pi / 2 + 2 * x1 * math.tan(alpha)) - p.backlash / math.cos(alpha)
        if thickness <= 0:
            raise GeometryError(
                p, ('backlash', 'module', 'shift_pinion', 'pressure_angle'),
                f'the backlash thins the pinion tooth to nothing at its reference circle '
                f'(thickness {thickness * 1e3:.4f} mm); reduce backlash')
        s1 = m * (math.pi / 2 + 2 * x1 * math.tan(alpha))
        u0 = rb1 * (s1 / r1 + 2 * involute(alpha) - 2 * involute(alpha_w))
        return cls(p, a_ref, a_w, alpha_w, y, dy, r1, r2, rb1, rb2, rw1, rw2, pb, ra1, ra2,
                   rf1, rf2, eps, approach, recess, u0)

    # --- convenience -------------------------------------------------------------------------
    @property
    def mesh_period(self) -> float:
        """Drive angle of one mesh period, 2 pi / z1, rad."""
        return 2 * math.pi / self.params.teeth_pinion

    @property
    def speed_ratio(self) -> float:
        """Ring speed / pinion speed = z1 / z2."""
        return self.params.teeth_pinion / self.params.teeth_ring

    @property
    def pitch_point(self) -> tuple[float, float]:
        """P = (0, rw1), m."""
        return (0.0, self.working_radius_pinion)

    @property
    def ring_center(self) -> tuple[float, float]:
        """O2 = (0, -a'), m."""
        return (0.0, -self.center_distance)

    def drive_line_point(self, s: float) -> tuple[float, float]:
        """Point at distance s from P on the drive line (s > 0 outlet side), m."""
        aw = self.working_pressure_angle
        return (s * math.cos(aw), self.working_radius_pinion - s * math.sin(aw))

    def coast_line_point(self, b: float) -> tuple[float, float]:
        """Point at distance b from P on the coast line (b > 0 outlet side), m."""
        aw = self.working_pressure_angle
        return (b * math.cos(aw), self.working_radius_pinion + b * math.sin(aw))

    @property
    def tooth_heights(self) -> tuple[float, float]:
        """Tooth heights of pinion and ring, m."""
        return (self.tip_radius_pinion - self.root_radius_pinion,
                self.root_radius_ring - self.tip_radius_ring)

    def pinion_form_radius(self) -> float:
        """Radius where the generated pinion involute starts (top of the rack fillet), m."""
        p = self.params
        m, alpha = p.module, p.pressure_angle
        depth = (p.addendum_coeff + p.clearance_coeff - p.shift_pinion) * m \
            - p.tool_fillet_coeff * m * (1 - math.sin(alpha))
        along = self.pitch_radius_pinion * math.sin(alpha) - depth / math.sin(alpha)
        if along < 0:  # straight flank reaches below the line-of-action tangent point
            return self.base_radius_pinion
        return math.hypot(self.base_radius_pinion, along)

    def pinion_undercut(self) -> bool:
        """True if the rack's straight flank generates below the pinion base circle tangent."""
        p = self.params
        m, alpha = p.module, p.pressure_angle
        depth = (p.addendum_coeff + p.clearance_coeff - p.shift_pinion) * m \
            - p.tool_fillet_coeff * m * (1 - math.sin(alpha))
        return depth > self.pitch_radius_pinion * math.sin(alpha) ** 2

    def contact_limits_drive(self) -> tuple[float, float]:
        """(s_start, s_end) on the drive line: contact from s_start > 0 to s_end < 0, m."""
        return (self.approach_length, -self.recess_length)

    def contact_limits_coast(self) -> tuple[float, float]:
        """(b_start, b_end) on the coast line: back-flank positions from b_start to b_end, m."""
        return (self.recess_length, -self.approach_length)

    def involute_interference(self) -> dict[str, float]:
        """Where the path of contact runs past the involutes (m, > 0 means interference).

        ``pinion_form``: how far the ring-tip contact start lies beyond the start of the
        pinion involute (the form circle) along the line of action. ``pinion_base``: the same
        beyond the base circle tangent point N1 (contact there is impossible for any flank).
        """
        aw = self.working_pressure_angle
        n1 = self.working_radius_pinion * math.sin(aw)
        rform = self.pinion_form_radius()
        s_form = n1 - math.sqrt(max(rform**2 - self.base_radius_pinion**2, 0.0))
        return {'pinion_form': self.approach_length - s_form,
                'pinion_base': self.approach_length - n1}


def _check_cutter(p: ModelParameters) -> None:
    """``GeometryError`` if the rack cutter's tip fillet does not fit on its tooth tip."""
    m, alpha = p.module, p.pressure_angle
    fillet = p.tool_fillet_coeff * m
    h_c = (p.addendum_coeff + p.clearance_coeff) * m - fillet
    room = math.pi * m / 4 - h_c * math.tan(alpha) - fillet / math.cos(alpha)
    if room < 0:
        raise GeometryError(
            p, ('tool_fillet_coeff', 'pressure_angle', 'addendum_coeff', 'clearance_coeff'),
            f'the rack cutter\'s tip fillet (radius {fillet * 1e3:.4g} mm) does not fit on its '
            'tooth tip at this pressure angle and tooth depth; reduce tool_fillet_coeff')
