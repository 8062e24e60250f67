"""Plain-dict summaries (SI units) of the geometry and of a whole-cycle run, for JSON output."""

from __future__ import annotations

import math
from typing import Any

from igp_sim.core import kernel as K
from igp_sim.core.cell_polygons import interference_figures
from igp_sim.core.cycle import CycleResult
from igp_sim.core.geometry import GearPair
from igp_sim.core.interference import outline_overlap
from igp_sim.core.pressure import PressureModel
from igp_sim.core.profiles import MeshProfiles


def geometry_summary(g: GearPair, profiles: MeshProfiles | None = None) -> dict[str, Any]:
    """Derived geometry (m, rad) and the interference findings."""
    analytic = g.involute_interference()
    interference: dict[str, Any] = {
        'pinion_undercut': g.pinion_undercut(),
        'contact_past_pinion_form': analytic['pinion_form'],
        'contact_past_pinion_base': analytic['pinion_base'],
        'pinion_form_radius': g.pinion_form_radius(),
    }
    if profiles is not None:
        overlap = outline_overlap(profiles)
        interference.update(overlap)
        interference['interferes'] = max(overlap.values()) > 1e-6
    return {
        'center_distance': g.center_distance,
        'working_pressure_angle': g.working_pressure_angle,
        'base_pitch': g.base_pitch,
        'contact_ratio': g.contact_ratio,
        'tip_radius_pinion': g.tip_radius_pinion,
        'tip_radius_ring': g.tip_radius_ring,
        'root_radius_pinion': g.root_radius_pinion,
        'root_radius_ring': g.root_radius_ring,
        'base_radius_pinion': g.base_radius_pinion,
        'base_radius_ring': g.base_radius_ring,
        'working_radius_pinion': g.working_radius_pinion,
        'working_radius_ring': g.working_radius_ring,
        'tooth_height_pinion': g.tooth_heights[0],
        'tooth_height_ring': g.tooth_heights[1],
        'approach_length': g.approach_length,
        'recess_length': g.recess_length,
        'back_flank_offset': g.back_flank_offset,
        'mesh_period': g.mesh_period,
        'interference': interference,
    }


def model_geometry_summary(model: PressureModel) -> dict[str, Any]:
    """``geometry_summary`` of the model's pair, its ``interference`` with the cells' figures:
    ``cells`` maps V1 and V2 to the largest difference between the kinematic area and the
    connected fluid region over the life (``area_difference``, m^2 per m of face width, and
    ``share_of_minimum``) and the largest sealed-off area (``sealed_area``, m^2 per m);
    ``cell_volumes`` names the definition used for V1/V2 ('kinematic').
    """
    out = geometry_summary(model.geometry, model.profiles)
    out['interference']['cells'] = interference_figures(model.cells, model.sections)
    out['interference']['cell_volumes'] = 'kinematic'
    return out


#: Share of a cell's minimum cross-section (``share_of_minimum``) from which a node logs the
#: interference note as a warning; below it the overlap is a property of the gear set (the
#: paper's pair at the defaults: 0.49 % of V2), logged as information.
INTERFERENCE_WARN_SHARE = 0.01


def interference_log_level(model: PressureModel) -> str:
    """``'warning'`` if the outlines overlap by ``INTERFERENCE_WARN_SHARE`` of a cell's minimum
    or more, else ``'info'`` (the logger method for ``interference_note``).
    """
    figures = interference_figures(model.cells, model.sections)
    worst = max(f['share_of_minimum'] for f in figures.values())
    return 'warning' if worst >= INTERFERENCE_WARN_SHARE else 'info'


def interference_note(model: PressureModel) -> str | None:
    """One line on how far the outlines overlap in the cells, or None if they do not."""
    figures = interference_figures(model.cells, model.sections)
    sealed = {n: f for n, f in figures.items() if f['sealed_area'] > 0}
    if not sealed:
        return None
    parts = ', '.join(
        f"{n} up to {f['sealed_area'] * 1e6:.4g} mm^2 of cross-section "
        f"({f['share_of_minimum']:.2%} of its minimum)" for n, f in sealed.items())
    return (f'the tooth outlines overlap in the trapped cells (tip interference): {parts} '
            'is sealed off and conducts nothing to the grooves; volumes follow the kinematic '
            'law (igp-sim simulate reports the depth)')


def cell_summary(model: PressureModel) -> dict[str, dict[str, float]]:
    """Minimum volume (m^3), its angle and the birth/death angles (rad) of V1, V2 and V."""
    c = model.constants
    width = model.params.face_width
    out = {}
    for name, base, (birth, death) in (('V1', K.C_A1, model.life1), ('V2', K.C_A2, model.life2)):
        a0, a1, a2 = c[base:base + 3]
        vertex = -a1 / (2 * a2) if a2 else 0.5 * (birth + death)
        angle = min(max(vertex, birth), death)
        out[name] = {'min': (a0 + a1 * angle + a2 * angle**2) * width, 'min_angle': angle,
                     'birth_angle': birth, 'death_angle': death}
    v = model.cells['V']
    if model.variant == 'paper':  # eq. 15: V0 + (2 pi/z) B rb^2 (phi - pi/z)^2 over the period
        z = model.params.teeth_pinion
        out['V'] = {'min': v.min_in_life()[1] * width, 'min_angle': math.pi / z,
                    'birth_angle': 0.0, 'death_angle': 2 * math.pi / z}
    else:
        angle, area = v.min_in_life()
        out['V'] = {'min': area * width, 'min_angle': angle, 'birth_angle': v.birth,
                    'death_angle': v.death}
    return out


def pressure_summary(result: CycleResult) -> dict[str, dict[str, float]]:
    """Peak (Pa), its angle (rad) and minimum (Pa) of p1 and p2 over their lives."""
    out = {}
    for name in ('p1', 'p2'):
        peak, angle, low = result.peak(name)
        out[name] = {'peak': peak, 'peak_angle': angle, 'min': low}
    return out
