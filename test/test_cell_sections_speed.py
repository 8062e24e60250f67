"""The geometry pipeline is cheap enough for design studies: the vectorised
``cell_sections`` gives the connected cross-sections the per-angle computation gives, the
shortcuts that skip polygonising decide as polygonising would, profiles are unchanged by the
pruned loop removal and the memoised envelopes, and a new geometry builds in well under the
0.2 s a point that 5 points per core-second allow (with room for a shared machine)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import shapely

from igp_sim.core import cell_polygons as cp
from igp_sim.core import connected_region
from igp_sim.core.geometry import GearPair
from igp_sim.core.pressure import PressureModel
from igp_sim.core.profiles import (
    MeshProfiles,
    _segments_cross,
    generate_pinion,
    generate_ring,
    generated_envelope,
    remove_loops,
)
from igp_sim.parameters import ModelParameters

SETS = {
    'paper': {},
    'tight': dict(backlash=2e-5, shift_pinion=0.40),
    'wide': dict(backlash=1e-4, shift_pinion=0.46),
    'z17/23': dict(module=0.002, teeth_pinion=17, teeth_ring=23, shift_pinion=0.3,
                   shift_ring=0.4, pressure_angle=math.radians(25)),
}


def _per_angle(g, cells, geo, name, points):
    """The direct computation: the whole outline at each angle, one
    ``connected_section`` (node and polygonise) at a time."""
    cell = cells[name]
    sliver = cp.SLIVER_AREA * g.params.module**2
    out = []
    for phi in np.linspace(cell.birth, cell.death, points):
        poly = geo.polygon(cell.inlet_end, cell.outlet_end, float(phi))
        joined = cp.shoelace(poly)
        if joined < 0:
            poly, joined = poly[::-1], -joined
        rings, dropped = cp.connected_section(
            poly, cp.tip_reference(g, geo.profiles, name, float(phi)), sliver)
        out.append((joined, rings, dropped))
    return out


@pytest.mark.parametrize('changes', SETS.values(), ids=SETS.keys())
def test_sections_equal_the_per_angle_computation(changes):
    g = GearPair.from_parameters(ModelParameters(**changes))
    cells, geo = cp.anchored_cells(MeshProfiles.generate(g))
    sections = cp.cell_sections(g, cells, geo, 101)
    pockets = 0
    for name in ('V1', 'V2'):
        reference = _per_angle(g, cells, geo, name, 101)
        scale = sections.joined_area[name].max()
        for i, (joined, rings, dropped) in enumerate(reference):
            assert sections.joined_area[name][i] == pytest.approx(joined, rel=1e-10)
            # the same decision: unchanged outline, or the same face with the same pockets
            assert len(sections.rings[name][i]) == len(rings)
            assert (sections.dropped[name][i] > 0) == (dropped > 0)
            assert abs(sections.dropped[name][i] - dropped) <= 1e-10 * scale
            area = sum(cp.shoelace(r) for r in rings)
            assert abs(sections.area[name][i] - area) <= 1e-10 * scale
        pockets += int((sections.dropped[name] > 0).sum())
    if changes == {}:
        assert pockets > 20  # the paper set's V2 pocket: the real polygonising path ran


@pytest.mark.parametrize('changes', SETS.values(), ids=SETS.keys())
def test_figure_eight_shortcut_decides_as_polygonising(changes):
    """Every outline the shortcut returns unchanged, ``connected_section`` returns unchanged
    too (and the shortcut is taken for most figure eights: it is what saves the time)."""
    g = GearPair.from_parameters(ModelParameters(**changes))
    cells, geo = cp.anchored_cells(MeshProfiles.generate(g))
    sliver = cp.SLIVER_AREA * g.params.module**2
    taken = tried = 0
    for name in ('V1', 'V2'):
        cell = cells[name]
        grid = np.linspace(cell.birth, cell.death, 61)
        outlines = []
        for phi in grid:
            poly = geo.polygon(cell.inlet_end, cell.outlet_end, float(phi))
            outlines.append(poly if cp.shoelace(poly) > 0 else poly[::-1])
        refs = cp.tip_references(g, geo.profiles, name, grid)
        noded = shapely.node(shapely.linearrings(np.concatenate(outlines), indices=np.repeat(
            np.arange(len(outlines)), [len(o) for o in outlines])))
        three = np.flatnonzero(shapely.get_num_geometries(noded) == 3)
        if not len(three):
            continue
        pieces = np.array([shapely.get_parts(noded[i]) for i in three])
        lengths = np.array([len(outlines[i]) for i in three])
        flat = np.concatenate([outlines[i] for i in three])
        signed = np.array([cp.shoelace(outlines[i]) for i in three])
        certain = connected_region._sliver_twists(
            pieces, signed, flat, np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths,
            refs[three], sliver)
        for i, sure in zip(three, certain):
            if sure:
                rings, dropped = cp.connected_section(outlines[i], refs[i], sliver)
                assert dropped == 0.0 and rings[0] is outlines[i]
        taken += int(certain.sum())
        tried += len(three)
    assert tried == 0 or taken >= 0.5 * tried


def test_remove_loops_equals_testing_every_pair():
    """The block-pruned loop removal gives the polyline the old all-pairs loop gave."""
    def every_pair(curve):
        n, out, i = len(curve), [curve[0]], 0
        while i < n - 1:
            later = np.arange(i + 2, n - 1)
            j_hit = None
            if len(later):
                t, _ = _segments_cross(curve[i][None], curve[i + 1][None], curve[later],
                                       curve[later + 1])
                hits = np.flatnonzero(~np.isnan(t))
                if len(hits):
                    j_hit = int(later[hits[-1]])
                    point = curve[i] + t[hits[-1]] * (curve[i + 1] - curve[i])
            if j_hit is None:
                out.append(curve[i + 1])
                i += 1
            else:
                out += [point, curve[j_hit + 1]]
                i = j_hit + 1
        return np.asarray(out)

    rng = np.random.default_rng(7)
    loops = 0
    for trial in range(60):
        n = int(rng.integers(5, 300))
        if trial % 2:
            s = np.linspace(0, 6 * np.pi, n)
            curve = np.column_stack([s + 2.5 * np.sin(s), 2.5 * np.cos(s)])  # trochoid loops
        else:
            curve = np.cumsum(rng.normal(size=(n, 2)), axis=0)  # random walk
        ours, theirs = remove_loops(curve), every_pair(curve)
        np.testing.assert_array_equal(ours, theirs)
        loops += len(ours) < len(curve)
    assert loops > 20


def test_memoised_envelopes_change_nothing():
    g = GearPair.from_parameters(ModelParameters(backlash=3e-5))
    generated_envelope.cache_clear()
    first = (generate_pinion(g).half.copy(), generate_ring(g).half.copy())
    again = (generate_pinion(g).half, generate_ring(g).half)
    assert generated_envelope.cache_info().hits >= 2
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match='read-only'):  # a caller cannot spoil the cache
        generated_envelope(0.35, 0.00375, 0.00075, 0.0023562, 0.0075, 0.0195, 0.0013,
                           False)[0, 0] = 1.0


def test_a_new_geometry_builds_in_a_fraction_of_a_second():
    """5 design points per core-second with a new geometry at every point needs a build of
    about 0.2 s CPU. Best of three on a shared machine, with twice the room."""
    PressureModel.build(ModelParameters())  # imports and first calls
    best = math.inf
    for backlash in (3e-5, 5e-5, 7e-5):
        generated_envelope.cache_clear()
        start = time.process_time()
        PressureModel.build(ModelParameters(backlash=backlash, shift_pinion=0.44))
        best = min(best, time.process_time() - start)
    assert best < 0.4
