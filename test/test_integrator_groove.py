"""``groove_table`` (outline windows near the mesh) equals the groove areas of the connected
fluid region cut from the full cell polygons of ``CellGeometry.polygon`` to rounding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from igp_sim.core.cell_polygons import (
    SLIVER_AREA,
    anchored_cells,
    connected_section,
    groove_table,
    half_plane_area,
    shoelace,
    tip_reference,
)
from igp_sim.core.geometry import GearPair
from igp_sim.core.profiles import MeshProfiles
from igp_sim.parameters import ModelParameters


def full_outline_table(g: GearPair, cells, geo, points: int) -> dict:
    p = g.params
    out = {}
    for name in ('V1', 'V2'):
        cell = cells[name]
        values = np.zeros((2, points))
        for i, phi in enumerate(np.linspace(cell.birth, cell.death, points)):
            poly = geo.polygon(cell.inlet_end, cell.outlet_end, float(phi))
            if shoelace(poly) < 0:
                poly = poly[::-1]
            rings, _ = connected_section(poly, tip_reference(g, geo.profiles, name, float(phi)),
                                         SLIVER_AREA * p.module**2)
            values[0, i] = sum(half_plane_area(r, p.groove_outlet_edge, +1) for r in rings)
            values[1, i] = sum(half_plane_area(r, -p.groove_inlet_edge, -1) for r in rings)
        out[name] = values * p.groove_sides
    return out


@pytest.mark.parametrize('changes', [
    {},
    dict(teeth_pinion=17, teeth_ring=23, shift_pinion=0.3, shift_ring=0.4, module=0.002,
         groove_outlet_edge=0.5 * math.pi * 0.002, groove_inlet_edge=0.5 * math.pi * 0.002),
    dict(backlash=2e-4, groove_outlet_edge=0.003, groove_inlet_edge=0.006, groove_sides=2),
], ids=['default', 'z17/23', 'wide-backlash'])
def test_groove_table_equals_the_full_outline_computation(changes: dict) -> None:
    g = GearPair.from_parameters(ModelParameters().replace(**changes))
    cells, geo = anchored_cells(MeshProfiles.generate(g))
    fast = groove_table(g, cells, geo, 101)
    full = full_outline_table(g, cells, geo, 101)
    for name in ('V1', 'V2'):
        np.testing.assert_array_equal(fast.phi[name],
                                      np.linspace(cells[name].birth, cells[name].death, 101))
        for row, table in enumerate((fast.outlet[name], fast.inlet[name])):
            scale = max(np.abs(full[name]).max(), 1e-30)
            assert np.abs(table - full[name][row]).max() <= 1e-12 * scale
            assert (table > 0).any()
