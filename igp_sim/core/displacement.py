"""Theoretical instantaneous flow and displacement of the internal pair (docs/model.md section 3).

    Q = (B w1 / 2) [ra1^2 - rw1^2 + (z1/z2)(rw2^2 - ra2^2) - (1 - z1/z2) s^2]

with s the distance from P of the drive contact that separates the outlet from the inlet (the
one within half a base pitch of P).
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core.cell_polygons import shoelace
from igp_sim.core.cells import CellSet
from igp_sim.core.geometry import GearPair
from igp_sim.core.profiles import MeshProfiles


def contact_offset(g: GearPair, phi: np.ndarray | float) -> np.ndarray:
    """Signed distance s (m) from P of the drive contact nearest P, in [-pb/2, pb/2)."""
    s = -g.base_radius_pinion * np.asarray(phi, dtype=float)
    pb = g.base_pitch
    return (s + pb / 2) % pb - pb / 2


def theoretical_flow(g: GearPair, phi: np.ndarray | float, omega: float) -> np.ndarray:
    """Instantaneous theoretical flow Q (m^3/s) at drive angle phi and speed omega (rad/s)."""
    k = g.speed_ratio
    s = contact_offset(g, phi)
    ra1, ra2 = g.tip_radius_pinion, g.tip_radius_ring
    rw1, rw2 = g.working_radius_pinion, g.working_radius_ring
    return 0.5 * g.params.face_width * omega * (
        ra1**2 - rw1**2 + k * (rw2**2 - ra2**2) - (1 - k) * s**2)


def displacement_per_period(profiles: MeshProfiles, cells: CellSet) -> float:
    """Volume (m^3) delivered per mesh period, from the generated outlines alone.

    The tooth spaces of both gears carry oil from the inlet to the outlet; what the trapped cell
    holds at its minimum goes back. Per pinion tooth: [(pi ra1^2 - A_pinion) +
    (z1/z2)(A_ring - pi ra2^2)] / z1 - V_min, with A the outline areas.
    """
    g = profiles.geometry
    a_pinion = shoelace(profiles.pinion_polygon(0.0))
    a_ring = shoelace(profiles.ring_polygon(0.0))
    carried = ((math.pi * g.tip_radius_pinion**2 - a_pinion)
               + g.speed_ratio * (a_ring - math.pi * g.tip_radius_ring**2)) / g.params.teeth_pinion
    return (carried - cells['V'].min_in_life()[1]) * g.params.face_width


def displacement_per_revolution(g: GearPair) -> float:
    """Volume (m^3) delivered per pinion revolution in closed form from the design numbers.

    It is z1 times the integral of ``theoretical_flow`` / w over a mesh period, the separating drive
    contact running over [-pb/2, pb/2) (the trapped cell handed from the outlet to the inlet at
    its minimum, docs/model.md section 10):

        D = 2 pi B [(ra1^2 - rw1^2 + (z1/z2)(rw2^2 - ra2^2)) / 2 - (1 - z1/z2) pb^2 / 24]
    """
    k = g.speed_ratio
    pb = g.base_pitch
    return 2.0 * math.pi * g.params.face_width * (
        0.5 * (g.tip_radius_pinion**2 - g.working_radius_pinion**2
               + k * (g.working_radius_ring**2 - g.tip_radius_ring**2))
        - (1.0 - k) * pb**2 / 24.0)
