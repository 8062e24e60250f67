"""Off-design relief grooves on the paper gear set: edges so short that a cell lies inside a
groove at its birth or its death. The groove window there is finite, not zero: a model that
reads it by interpolating through zeros outside the life changes the answer (2.8 % on the
peak, twice the minimum). Pinned against an independent statement of the window (shapely's
intersection of the cell's outline with the groove half-plane at the birth and death angles)
and against the numbers of ``igp-sim simulate``."""

import math

import numpy as np
import pytest
import shapely

from igp_sim.core import kernel
from igp_sim.core.cell_polygons import CellGeometry
from igp_sim.core.cycle import simulate_cycle
from igp_sim.core.pressure import PressureModel
from igp_sim.parameters import ModelParameters
from igp_sim.study.grooves import ModelCache
from igp_sim.study.metrics import evaluate

#: Paper gear set, backlash 0.06 mm, constant bulk modulus (no free air).
BASE = {'backlash': 6e-5, 'air_fraction': 0.0}
#: (outlet edge, inlet edge), m: all off-design (the design edge is 0.5 pi m = 4.71 mm).
EDGES = [(0.003, 0.003), (0.002, 0.0035), (0.0035, 0.002), (0.0025, 0.0025)]
_FAR = 1.0  # m: a half-plane as a box far larger than the gears


def _window(outline: np.ndarray, outlet_edge: float, inlet_edge: float) -> tuple[float, float]:
    """Areas (m^2) of the cell outline inside the outlet groove (x >= edge) and the inlet
    groove (x <= -edge), by shapely's polygon intersection."""
    cell = shapely.Polygon(outline).buffer(0)  # the outline touches itself where flanks meet
    outlet = cell.intersection(shapely.box(outlet_edge, -_FAR, _FAR, _FAR)).area
    inlet = cell.intersection(shapely.box(-_FAR, -_FAR, -inlet_edge, _FAR)).area
    return outlet, inlet


@pytest.fixture(scope='module')
def cache():
    """Study models (grooves clipped from one geometry's sections, as a sweep does)."""
    return ModelCache(clip=True)


@pytest.mark.parametrize('outlet_edge, inlet_edge', EDGES)
def test_windows_at_birth_and_death_equal_the_outline_in_the_groove(cache, outlet_edge,
                                                                    inlet_edge):
    params = ModelParameters(**BASE, groove_outlet_edge=outlet_edge,
                             groove_inlet_edge=inlet_edge)
    built = PressureModel.build(params)
    clipped = cache.model(params)
    geo = CellGeometry(built.profiles)
    c = built.constants
    opened = 0
    for name, tables, first in (('V1', built.tables[:2], kernel.C_GROOVE1),
                                ('V2', built.tables[2:], kernel.C_GROOVE2)):
        cell = built.cells[name]
        study = clipped.tables[:2] if name == 'V1' else clipped.tables[2:]
        for end, phi, inward in ((0, cell.birth, +1), (-1, cell.death, -1)):
            outline = geo.polygon(cell.inlet_end, cell.outlet_end, phi)
            expected = _window(outline, outlet_edge, inlet_edge)
            for table, clip_table, area in zip(tables, study, expected):
                scale = max(area, 1e-12)
                assert table[end] == pytest.approx(area, rel=1e-6, abs=1e-9 * scale)
                assert clip_table[end] == pytest.approx(area, rel=1e-6, abs=1e-9 * scale)
                # what the kernel reads just inside the life: the window, not a ramp to zero
                step = c[first + 1]
                inside = kernel.table_value(table, c[first], step, phi + inward * 1e-6 * step)
                assert inside == pytest.approx(area, rel=1e-5, abs=1e-9 * scale)
                opened += area > 0.1 * abs(shapely.Polygon(outline).buffer(0).area)
    assert opened >= 3  # these are the cases where the windows are open at birth or death


def test_both_edges_at_3_mm_give_the_pinned_peaks_and_minimum(cache):
    """``igp-sim simulate`` (scipy Radau) gives p1 10.116 MPa, p2 10.097 MPa, a minimum of
    -0.166 MPa; an independent model sampling each window over its own life agrees to 1e-4
    MPa. The study's row agrees to its usual half a percent."""
    params = ModelParameters(**BASE, groove_outlet_edge=0.003, groove_inlet_edge=0.003)
    ref = simulate_cycle(PressureModel.build(params))
    p1, p2 = ref.peak('p1'), ref.peak('p2')
    assert p1[0] == pytest.approx(10.116e6, abs=1e3)
    assert p2[0] == pytest.approx(10.097e6, abs=1e3)
    assert min(p1[2], p2[2]) == pytest.approx(-0.166e6, abs=1e3)
    row = evaluate({**BASE, 'groove_outlet_edge': 0.003, 'groove_inlet_edge': 0.003}, cache)
    assert row['status'] == 'ok'
    assert row['p1_peak'] == pytest.approx(p1[0], rel=5e-3)
    assert row['p2_peak'] == pytest.approx(p2[0], rel=5e-3)
    assert row['p_min'] == pytest.approx(min(p1[2], p2[2]), abs=0.01 * 0.166e6)


@pytest.mark.parametrize('outlet_edge, inlet_edge', EDGES[1:])
def test_other_off_design_edges_agree_with_simulate(cache, outlet_edge, inlet_edge):
    params = ModelParameters(**BASE, groove_outlet_edge=outlet_edge,
                             groove_inlet_edge=inlet_edge)
    ref = simulate_cycle(PressureModel.build(params), rtol=1e-6)
    row = evaluate({**BASE, 'groove_outlet_edge': outlet_edge,
                    'groove_inlet_edge': inlet_edge}, cache)
    assert row['status'] == 'ok'
    for name in ('p1', 'p2'):
        assert row[f'{name}_peak'] == pytest.approx(ref.peak(name)[0], rel=5e-3)
    low = min(ref.peak('p1')[2], ref.peak('p2')[2])
    assert math.isfinite(row['p_min'])
    assert row['p_min'] == pytest.approx(low, abs=0.02 * (abs(low) + 1e4))
