"""Geometry of the internal pair: docs/model.md check values and the generated outlines."""

import math

import numpy as np
import pytest

from igp_sim.core.geometry import GearPair, GeometryError, inverse_involute, involute
from igp_sim.core.interference import outline_overlap
from igp_sim.core.profiles import MeshProfiles, _segments_cross, remove_loops
from igp_sim.parameters import ModelParameters

SECOND_SET = dict(module=0.002, teeth_pinion=17, teeth_ring=23, shift_pinion=0.3,
                  shift_ring=0.4)


@pytest.fixture(scope='module')
def paper_pair():
    g = GearPair.from_parameters(ModelParameters())
    return g, MeshProfiles.generate(g)


def test_model_check_values(paper_pair):
    g, _ = paper_pair
    assert g.base_pitch == pytest.approx(8.85639e-3, abs=5e-9)
    assert math.degrees(g.working_pressure_angle) == pytest.approx(23.1861, abs=5e-5)
    assert g.center_distance == pytest.approx(9.20034e-3, abs=5e-9)
    assert g.contact_ratio == pytest.approx(1.7364, abs=5e-5)
    assert g.tooth_heights[0] == pytest.approx(6.7343e-3, abs=5e-8)
    assert g.tooth_heights[1] == pytest.approx(6.7657e-3, abs=5e-8)


def test_involute_roundtrip():
    for a in (0.1, 0.35, 0.6):
        assert inverse_involute(involute(a)) == pytest.approx(a, rel=1e-13)


def test_contact_ratio_is_path_over_base_pitch(paper_pair):
    g, _ = paper_pair
    path = g.approach_length + g.recess_length
    assert path / g.base_pitch == pytest.approx(g.contact_ratio, rel=1e-12)


def test_tip_conventions_differ_by_dy_m():
    paper = GearPair.from_parameters(ModelParameters())
    iso = GearPair.from_parameters(ModelParameters(tip_convention='iso'))
    dy = paper.tip_shortening * 3e-3
    assert iso.tip_radius_pinion - paper.tip_radius_pinion == pytest.approx(dy, rel=1e-12)
    assert iso.tip_radius_ring - paper.tip_radius_ring == pytest.approx(dy, rel=1e-12)


def _line_hits(poly, origin, direction):
    normal = np.array([-direction[1], direction[0]])
    d = (poly - origin) @ normal
    dn = np.roll(d, -1)
    idx = np.flatnonzero(d * dn <= 0)
    f = d[idx] / (d[idx] - dn[idx])
    pts = poly[idx] + f[:, None] * (np.roll(poly, -1, axis=0)[idx] - poly[idx])
    return (pts - origin) @ direction


@pytest.mark.parametrize('params', [{}, SECOND_SET], ids=['paper', 'second'])
def test_outlines_touch_on_the_lines_of_action(params):
    """Drive contacts lie where the kinematics put them; the coast gap is the backlash."""
    g = GearPair.from_parameters(ModelParameters(**params))
    prof = MeshProfiles.generate(g)
    aw, rb = g.working_pressure_angle, g.base_radius_pinion
    origin = np.array(g.pitch_point)
    drive = np.array([math.cos(aw), -math.sin(aw)])
    coast = np.array([math.cos(aw), math.sin(aw)])
    for phi in (0.0, 0.07, 0.15):
        pin, ring = prof.pinion_polygon(phi), prof.ring_polygon(phi)
        s0 = -rb * phi
        for poly in (pin, ring):
            hits = _line_hits(poly, origin, drive)
            assert np.min(np.abs(hits - s0)) < 2e-8
        b_ring = g.back_flank_offset - rb * phi
        hits = _line_hits(ring, origin, coast)
        assert np.min(np.abs(hits - b_ring)) < 2e-8
        hits = _line_hits(pin, origin, coast)
        assert np.min(np.abs(hits - (b_ring - g.params.backlash))) < 2e-8


def test_outline_radii(paper_pair):
    g, prof = paper_pair
    r_pin = np.hypot(*prof.pinion_polygon(0.3).T)
    r_ring = np.hypot(*(prof.ring_polygon(0.3) - np.array(g.ring_center)).T)
    assert r_pin.max() == pytest.approx(g.tip_radius_pinion, rel=1e-12)
    assert r_pin.min() == pytest.approx(g.root_radius_pinion, rel=1e-12)
    assert r_ring.min() == pytest.approx(g.tip_radius_ring, rel=1e-12)
    assert r_ring.max() == pytest.approx(g.root_radius_ring, rel=1e-12)


def test_pinion_involute_matches_the_analytic_involute(paper_pair):
    """Between form and tip circles the generated flank is the involute of rb1."""
    g, prof = paper_pair
    half = prof.pinion.half
    r, th = half[:, 0], half[:, 1]
    sel = (r > g.pinion_form_radius() + 1e-4) & (r < g.tip_radius_pinion - 1e-5)
    alpha_r = np.arccos(g.base_radius_pinion / r[sel])
    inv_r = np.tan(alpha_r) - alpha_r
    # flank angle from the space centre: pi/z - (tooth half-thickness angle at r)
    p = g.params
    s_ref = p.module * (math.pi / 2 + 2 * p.shift_pinion * math.tan(p.pressure_angle)) \
        - p.backlash / math.cos(p.pressure_angle)
    half_thick = s_ref / (2 * g.pitch_radius_pinion) + involute(p.pressure_angle) - inv_r
    assert np.max(np.abs(th[sel] - (math.pi / p.teeth_pinion - half_thick))) < 1e-9


def test_paper_set_ring_tip_interferes_by_about_ten_micrometres(paper_pair):
    g, prof = paper_pair
    overlap = outline_overlap(prof)
    assert 8e-6 < overlap['ring_into_pinion'] < 14e-6
    assert overlap['pinion_into_ring'] < 1e-7
    assert g.involute_interference()['pinion_base'] > 0  # the ring tip reaches past N1
    assert not g.pinion_undercut()


def test_undercut_is_reported_and_cut_out():
    g = GearPair.from_parameters(ModelParameters(teeth_pinion=9, teeth_ring=15, shift_pinion=0.2,
                                                 shift_ring=0.8))
    assert g.pinion_undercut()
    prof = MeshProfiles.generate(g)
    r, th = prof.pinion.half.T
    xy = np.column_stack([r * np.sin(th), r * np.cos(th)])
    a0, a1 = xy[:-1], xy[1:]
    t, _ = _segments_cross(a0[:, None], a1[:, None], a0[None], a1[None])
    i, j = np.nonzero(~np.isnan(t))
    assert np.all(np.abs(i - j) <= 1)  # only neighbouring segments touch: the loop is gone


def test_remove_loops_cuts_a_figure_of_eight():
    curve = np.array([[0, 0], [2, 2], [2, 0], [0, 2], [0, 3]], dtype=float)
    out = remove_loops(curve)
    assert out.tolist() == [[0, 0], [1, 1], [0, 2], [0, 3]]


def test_impossible_pairs_are_rejected():
    with pytest.raises(GeometryError, match='working pressure angle'):
        GearPair.from_parameters(ModelParameters(shift_pinion=1.5, shift_ring=-0.5))
    with pytest.raises(GeometryError, match='base circle'):
        GearPair.from_parameters(ModelParameters(shift_ring=-0.8, shift_pinion=-0.9))
