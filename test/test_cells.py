"""Trapped cells: kinematic laws, polygon areas, displacement (docs/model.md section 3)."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from igp_sim.core.cell_polygons import anchored_cells, half_plane_area
from igp_sim.core.displacement import displacement_per_period, theoretical_flow
from igp_sim.core.geometry import GearPair
from igp_sim.core.profiles import MeshProfiles
from igp_sim.parameters import ModelParameters

SETS = {
    'paper': {},
    'second': dict(module=0.002, teeth_pinion=17, teeth_ring=23, shift_pinion=0.3,
                   shift_ring=0.4, pressure_angle=math.radians(25)),
}


def _cells(**kw):
    g = GearPair.from_parameters(ModelParameters(**kw))
    prof = MeshProfiles.generate(g)
    cells, geo = anchored_cells(prof)
    return g, prof, cells, geo


@pytest.fixture(scope='module', params=list(SETS))
def pair_without_backlash(request):
    return _cells(backlash=0.0, **SETS[request.param])


@pytest.fixture(scope='module', params=list(SETS))
def pair_with_backlash(request):
    return _cells(**SETS[request.param])


def test_curvature_and_minimum_of_v(pair_with_backlash):
    g, _, cells, _ = pair_with_backlash
    z1, z2 = g.params.teeth_pinion, g.params.teeth_ring
    v = cells['V']
    assert v.curvature == pytest.approx((1 - z1 / z2) * g.base_pitch * g.base_radius_pinion,
                                        rel=1e-12)
    assert v.min_angle == pytest.approx(math.pi / z1, rel=1e-12)


def test_v1_v2_minima_without_backlash(pair_without_backlash):
    g, _, cells, _ = pair_without_backlash
    u0, pb, rb = g.back_flank_offset, g.base_pitch, g.base_radius_pinion
    k = 1 - g.speed_ratio
    assert cells['V1'].min_angle == pytest.approx(u0 / (2 * rb), rel=1e-12)
    assert cells['V2'].min_angle == pytest.approx((u0 + pb) / (2 * rb), rel=1e-12)
    assert cells['V1'].curvature == pytest.approx(k * u0 * rb, rel=1e-12)
    assert cells['V2'].curvature == pytest.approx(k * (pb - u0) * rb, rel=1e-12)


def test_paper_minimum_angles_assume_equal_thickness():
    """The paper's pi/(2 z1) and 3 pi/(2 z1) are u0 = pb/2; the shifted set has u0 > pb/2."""
    g = GearPair.from_parameters(ModelParameters(backlash=0.0))
    assert g.back_flank_offset > 0.55 * g.base_pitch


@pytest.mark.parametrize('set_name', list(SETS))
@pytest.mark.parametrize('backlash', [0.0, 6e-5])
def test_kinematic_and_polygon_areas_agree(set_name, backlash):
    g, _, cells, geo = _cells(backlash=backlash, **SETS[set_name])
    for name in ('V1', 'V2', 'V'):
        cell = cells[name]
        a_min = cell.min_in_life()[1]
        for phi in np.linspace(cell.birth, cell.death, 41)[1:-1]:
            exact = geo.area(cell.inlet_end, cell.outlet_end, phi)
            assert abs(exact - cell.area(phi)) < 5e-3 * a_min, (name, phi)


def test_v_is_v1_plus_v2(pair_with_backlash):
    _, _, cells, _ = pair_with_backlash
    lo, hi = cells['V'].birth, cells['V'].death
    for phi in np.linspace(lo, hi, 7):
        assert cells['V'].area(phi) == pytest.approx(cells['V1'].area(phi) + cells['V2'].area(phi),
                                                     rel=1e-5)


def test_lives_are_ordered(pair_with_backlash):
    g, _, cells, _ = pair_with_backlash
    v1, v2, v = cells['V1'], cells['V2'], cells['V']
    assert v1.birth < v2.birth < v1.death < v2.death
    assert (v.birth, v.death) == (v2.birth, v1.death)
    assert v.death - v.birth == pytest.approx((g.contact_ratio - 1) * g.mesh_period, rel=1e-12)


def test_flow_over_a_period_is_the_displacement(pair_with_backlash):
    g, prof, cells, _ = pair_with_backlash
    omega = 157.08
    period = g.mesh_period
    flow, _ = quad(lambda phi: float(theoretical_flow(g, phi, omega)), 0.0, period, limit=200,
                   points=[period / 2])
    delivered = flow / omega  # integral of Q dt over one period
    assert delivered == pytest.approx(displacement_per_period(prof, cells), rel=1e-6)


def test_half_plane_area_of_a_square():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], dtype=float)
    assert half_plane_area(square, 0.5, +1) == pytest.approx(3.0)
    assert half_plane_area(square, 0.5, -1) == pytest.approx(1.0)
    assert half_plane_area(square, 3.0, +1) == 0.0
