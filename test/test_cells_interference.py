"""Cells under tip interference: the connected fluid region, sealed pockets, unchanged results
without interference, and clear refusals of gear sets the model cannot represent."""

from __future__ import annotations

import math

import numpy as np
import pytest

from igp_sim.cli.main import main
from igp_sim.core.cell_polygons import (
    CellGeometry,
    GrooveTable,
    anchored_cells,
    cell_sections,
    half_plane_area,
    shoelace,
)
from igp_sim.core.cycle import simulate_cycle
from igp_sim.core.geometry import GearPair, GeometryError
from igp_sim.core.pressure import PressureModel
from igp_sim.core.profiles import MeshProfiles
from igp_sim.core.summary import (
    INTERFERENCE_WARN_SHARE,
    interference_log_level,
    interference_note,
    model_geometry_summary,
)
from igp_sim.parameters import ModelParameters, ParameterError

#: A set whose outlines never overlap inside the cells (no sealed pocket anywhere).
CLEAN = dict(module=0.002, teeth_pinion=17, teeth_ring=23, shift_pinion=0.3, shift_ring=0.4,
             pressure_angle=math.radians(25), groove_outlet_edge=0.5 * math.pi * 0.002,
             groove_inlet_edge=0.5 * math.pi * 0.002)


def _pair(**changes):
    g = GearPair.from_parameters(ModelParameters(**changes))
    cells, geo = anchored_cells(MeshProfiles.generate(g))
    return g, cells, geo


def _joined_outline(geo: CellGeometry, cells, name: str, phi: float) -> np.ndarray:
    """The cell outline joined naively from the two flanks (self-crossing where the solids
    overlap), the outline the connected-region cut replaces."""
    cell = cells[name]
    poly = geo.polygon(cell.inlet_end, cell.outlet_end, phi)
    return poly if shoelace(poly) > 0 else poly[::-1]


@pytest.fixture(scope='module')
def paper_model(model) -> PressureModel:
    return model


@pytest.fixture(scope='module')
def paper():
    g, cells, geo = _pair()
    return g, cells, geo, cell_sections(g, cells, geo, 101)


def test_paper_set_v2_has_a_sealed_pocket_beside_the_drive_contact(paper):
    _, cells, _, sections = paper
    assert not sections.dropped['V1'].any()
    pockets = sections.dropped['V2']
    assert np.count_nonzero(pockets) > 20
    # about 0.5 % of V2's minimum cross-section (1.87 mm^2)
    assert 1e-9 < pockets.max() < 2e-8
    share = np.abs(cells['V2'].area(sections.phi['V2']) - sections.area['V2']).max() \
        / cells['V2'].min_in_life()[1]
    assert 1e-3 < share < 1e-2


def test_groove_beyond_the_fluid_region_carries_nothing(paper):
    """An outlet groove edge just past the connected region, with the sealed pocket (and the
    overlap lens) inside the groove: zero flow area, where the joined outline gave some.
    """
    _, cells, geo, sections = paper
    joined_area = []
    for i in np.flatnonzero(sections.dropped['V2'] > 0):
        phi = float(sections.phi['V2'][i])
        edge = max(r[:, 0].max() for r in sections.rings['V2'][i]) + 1e-9
        assert sections.groove_areas('V2', edge, +1)[0, i] == 0.0
        joined_area.append(half_plane_area(_joined_outline(geo, cells, 'V2', phi), edge, +1))
    assert max(joined_area) > 1e-10  # the wedge the old outline let conduct


def test_pocket_at_the_outlet_groove_edge_no_longer_vents_v2():
    """Outlet groove edge at 4.0 mm, where the paper set's V2 leaves the groove while its
    sealed pocket is still inside: the joined outline keeps V2 vented too long, so that its
    area towards the groove is the wedge of the pocket and the peak comes out about 4 % low.
    """
    params = ModelParameters(groove_outlet_edge=4.0e-3)
    model = PressureModel.build(params, groove_points=201)
    cells, geo = model.cells, CellGeometry(model.profiles)
    joined = {}
    for name, edge, side in (('V1', 4.0e-3, +1), ('V2', 4.0e-3, +1)):
        joined[name] = np.array([max(half_plane_area(_joined_outline(geo, cells, name, float(p)),
                                                     edge, side), 0.0)
                                 for p in model.grooves.phi[name]])
    inlet = model.grooves.inlet
    old = model.with_groove_table(params, GrooveTable(model.grooves.phi, joined, inlet))
    # the joined outline counted the pocket (and subtracted the lens): it vented V2 longer
    last = {n: t.grooves.phi['V2'][np.flatnonzero(t.grooves.outlet['V2'] > 0)[-1]]
            for n, t in (('ours', model), ('theirs', old))}
    assert last['theirs'] > last['ours'] + 0.005
    ours, theirs = simulate_cycle(model, rtol=1e-7), simulate_cycle(old, rtol=1e-7)
    assert ours.peak('p2')[0] > 1.03 * theirs.peak('p2')[0]


def test_groove_areas_never_exceed_the_cross_section(paper):
    _, _, _, sections = paper
    edges = np.linspace(-0.001, 0.012, 40)
    for name in ('V1', 'V2'):
        for side in (+1, -1):
            areas = sections.groove_areas(name, edges, side)
            assert (areas >= 0).all()
            assert (areas <= sections.area[name][None]).all()


def test_volumes_keep_the_kinematic_law(paper):
    """V1/V2 are the kinematic parabolas (docs/cells_under_interference.md): V1 + V2 = V."""
    _, cells, _, _ = paper
    phi = np.linspace(cells['V'].birth, cells['V'].death, 9)
    # each parabola is anchored to its own polygon area: they agree to the discretisation
    np.testing.assert_allclose(cells['V1'].area(phi) + cells['V2'].area(phi),
                               cells['V'].area(phi), rtol=1e-5)


def test_results_without_interference_are_unchanged():
    """No pocket: each cross-section is the joined outline itself (equal to the full-outline
    polygon to 1e-12), and the groove tables are its half-plane areas bit for bit, so the
    pressures equal those of the joined outline (to the last bit; the solver turns even 1e-14
    changes of the tables into 1e-8 of the peak).
    """
    g, cells, geo = _pair(**CLEAN)
    sections = cell_sections(g, cells, geo, 101)
    assert not sections.dropped['V1'].any() and not sections.dropped['V2'].any()
    p = g.params
    old_out, old_in = {}, {}
    for name in ('V1', 'V2'):
        outlines = [rings[0] for rings in sections.rings[name]]
        assert all(len(rings) == 1 for rings in sections.rings[name])
        for phi, outline in zip(sections.phi[name][::20], outlines[::20]):
            full = _joined_outline(geo, cells, name, float(phi))
            assert shoelace(outline) == pytest.approx(shoelace(full), rel=1e-12)
        old_out[name] = np.array([half_plane_area(q, p.groove_outlet_edge, +1)
                                  for q in outlines])
        old_in[name] = np.array([half_plane_area(q, -p.groove_inlet_edge, -1) for q in outlines])
    new = sections.groove_table(p.groove_outlet_edge, p.groove_inlet_edge, 1)
    for name in ('V1', 'V2'):
        np.testing.assert_array_equal(new.outlet[name], np.maximum(old_out[name], 0.0))
        np.testing.assert_array_equal(new.inlet[name], np.maximum(old_in[name], 0.0))
        assert new.outlet[name].max() > 0 and new.inlet[name].max() > 0
    model = PressureModel.build(p, groove_points=101)
    old_model = model.with_groove_table(
        p, GrooveTable(new.phi, {n: np.maximum(v, 0.0) for n, v in old_out.items()},
                       {n: np.maximum(v, 0.0) for n, v in old_in.items()}))
    ours, theirs = simulate_cycle(model, rtol=1e-8), simulate_cycle(old_model, rtol=1e-8)
    for name in ('p1', 'p2'):
        assert ours.peak(name)[0] == pytest.approx(theirs.peak(name)[0], rel=1e-9)
    assert interference_note(model) is None


def test_the_paper_sets_overlap_is_information_a_deeper_one_a_warning(paper_model):
    """0.49 % of V2's minimum (the defaults) is below INTERFERENCE_WARN_SHARE (1 %): logged as
    information; addenda 5 % longer overlap by 1.3 %: a warning."""
    assert INTERFERENCE_WARN_SHARE == 0.01
    assert '(0.49% of its minimum)' in interference_note(paper_model)
    assert interference_log_level(paper_model) == 'info'
    deeper = PressureModel.build(ModelParameters(addendum_coeff=1.05))
    assert '(1.31% of its minimum)' in interference_note(deeper)
    assert interference_log_level(deeper) == 'warning'


def test_paper_case_iii_peak_moves_to_the_independent_figure(paper_model):
    """An independent implementation gives 58.0 MPa for the default case (iii); the joined
    outline, which counts the sealed pocket as part of the cell, gives 57.6/57.7 MPa."""
    result = simulate_cycle(paper_model, rtol=1e-8)
    assert result.peak('p2')[0] == pytest.approx(58.0e6, rel=3e-3)
    assert result.peak('p1')[0] == pytest.approx(58.0e6, rel=3e-3)


def test_interference_is_reported_and_noted(paper_model):
    model = paper_model
    cells = model_geometry_summary(model)['interference']['cells']
    assert set(cells) == {'V1', 'V2'}
    assert cells['V1']['sealed_area'] == 0.0
    assert 1e-3 < cells['V2']['share_of_minimum'] < 1e-2
    assert cells['V2']['area_difference'] == pytest.approx(
        cells['V2']['share_of_minimum'] * model.cells['V2'].min_in_life()[1], rel=1e-12)
    note = interference_note(model)
    assert note is not None and 'V2' in note and 'V1' not in note and '\n' not in note


REFUSED = [
    (dict(teeth_ring=15), ('teeth_ring', 'shift_ring'), 'ring base circle'),
    (dict(shift_pinion=2.0, shift_ring=-1.0), ('shift_pinion', 'shift_ring'), 'working pressure'),
    (dict(shift_pinion=2.0, shift_ring=2.0), ('shift_pinion', 'shift_ring'), 'contact ratio'),
    (dict(shift_pinion=-1.0, shift_ring=-1.0), ('shift_ring',), 'ring base circle'),
    (dict(shift_pinion=-1.0, shift_ring=2.0), ('shift_pinion',), 'pinion base circle'),
    (dict(module=1e-4, backlash=1e-3), ('backlash', 'module'), 'thins the pinion tooth'),
    (dict(backlash=9e-4), ('backlash',), 'come to a point'),
    (dict(module=0.001, backlash=3e-4), ('backlash', 'module'), 'come to a point'),
    (dict(pressure_angle=math.radians(35)), ('tool_fillet_coeff', 'pressure_angle'), 'fillet'),
    (dict(clearance_coeff=0.0), ('clearance_coeff',), 'kinematic law'),
]


@pytest.mark.parametrize('changes,names,problem', REFUSED,
                         ids=[str(c) for c, _, _ in REFUSED])
def test_unbuildable_sets_are_refused_naming_the_parameters(changes, names, problem):
    params = ModelParameters(**changes)  # each value is inside its range
    with pytest.raises(GeometryError, match=problem) as info:
        PressureModel.build(params, groove_points=41)
    assert isinstance(info.value, ParameterError)
    for name in names:
        assert f'{name}={getattr(params, name)!r}' in str(info.value)
    assert set(names) <= set(info.value.names)


def test_backlash_just_below_the_pointed_tooth_still_builds():
    model = PressureModel.build(ModelParameters(backlash=8.7e-4), groove_points=41)
    v1 = model.cells['V1'].min_in_life()[1] * model.params.face_width
    assert v1 == pytest.approx(39.7e-9, rel=2e-3)  # m^3 (39.7 mm^3)
    assert v1 < model.cells['V'].min_in_life()[1] * model.params.face_width


def test_cli_refuses_with_a_message_and_exit_2(capsys):
    assert main(['simulate', '--shift-pinion', '-1', '--shift-ring', '2']) == 2
    err = capsys.readouterr().err
    assert 'shift_pinion=-1.0' in err and 'Traceback' not in err
