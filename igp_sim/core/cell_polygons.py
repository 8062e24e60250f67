"""Trapped cells as polygons cut from the generated profiles, and relief-groove overlaps.

The public face of five modules, in import order: ``polygon`` (cuts, chains, areas),
``cell_outline`` (a cell's outline at one drive angle or many), ``connected_region`` (the
connected fluid region of an outline that crosses itself under tip interference),
``groove_areas`` (cross-sections inside the relief grooves: the flow areas) and
``cell_checks`` (the cells the model refuses). A cell's area checks the kinematic parabolas
of ``cells.py``; its part inside a relief groove is the groove's flow area (docs/model.md
section 4, paper section 2.4; docs/cells_under_interference.md).
"""

from __future__ import annotations

from igp_sim.core.cell_checks import (
                                      MAX_INTERFERENCE_SHARE,
                                      MAX_OUTLINE_MISMATCH,
                                      check_cells,
                                      interference_figures,
)
from igp_sim.core.cell_outline import CellGeometry, anchored_cells, tip_reference, tip_references
from igp_sim.core.connected_region import SLIVER_AREA, connected_section, connected_sections
from igp_sim.core.groove_areas import (
                                      GROOVE_METHODS,
                                      CellSections,
                                      GrooveTable,
                                      cell_sections,
                                      groove_table,
)
from igp_sim.core.polygon import half_plane_area, shoelace

__all__ = ['GROOVE_METHODS', 'MAX_INTERFERENCE_SHARE', 'MAX_OUTLINE_MISMATCH', 'SLIVER_AREA',
           'CellGeometry', 'CellSections', 'GrooveTable', 'anchored_cells', 'cell_sections',
           'check_cells', 'connected_section', 'connected_sections', 'groove_table',
           'half_plane_area', 'interference_figures', 'shoelace', 'tip_reference',
           'tip_references']
