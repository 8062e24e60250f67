"""Acceptance checks of a gear pair's cells: the model refuses cells it cannot represent.

A cell must have volume, its joined outline must follow the kinematic law of ``cells`` (a cut
that missed its tooth does not), and where the outlines overlap the connected fluid region
may differ from the kinematic cell by at most ``MAX_INTERFERENCE_SHARE`` of its minimum.
"""

from __future__ import annotations

import numpy as np

from igp_sim.core.cells import CellSet
from igp_sim.core.geometry import GEAR_PARAMETERS, GearPair, GeometryError
from igp_sim.core.groove_areas import CellSections

__all__ = ['MAX_INTERFERENCE_SHARE', 'MAX_OUTLINE_MISMATCH', 'check_cells',
           'interference_figures']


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
