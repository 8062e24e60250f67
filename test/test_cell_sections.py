"""Cells' connected cross-sections: exact groove areas for any edges, and re-packing a model for
new grooves without generating the gears again (the interface of the design-study sweep)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from igp_sim.core.cell_polygons import half_plane_area
from igp_sim.core.pressure import PressureModel
from igp_sim.parameters import ModelParameters, ParameterError


@pytest.fixture(scope='module')
def paper_model() -> PressureModel:
    return PressureModel.build(ModelParameters(), groove_points=101)


def test_many_edges_at_once_equal_one_polygon_at_a_time(paper_model: PressureModel) -> None:
    sections = paper_model.sections
    edges = np.array([-1e-3, 0.0, 1.3e-3, 0.5 * math.pi * 0.003, 6.1e-3, 0.02])
    many_edges = np.linspace(0.0, 0.01, 9)
    for name in ('V1', 'V2'):
        for side in (+1, -1):
            few = sections.groove_areas(name, edges, side)
            many = sections.groove_areas(name, np.concatenate([edges, many_edges]), side)
            scale = sections.area[name].max()
            for j, edge in enumerate(edges):
                exact = np.array([max(sum(half_plane_area(r, side * edge, side) for r in rings),
                                      0.0) if edge >= 0 else 0.0
                                  for rings in sections.rings[name]])
                assert np.abs(few[j] - exact).max() <= 1e-12 * scale, (name, side, edge)
                assert np.abs(many[j] - exact).max() <= 1e-12 * scale, (name, side, edge)
            assert (few[1] > 0).any()
            # the groove never holds more than the cell's cross-section
            assert (many <= sections.area[name][None] + 1e-10 * scale).all()


def test_with_grooves_equals_a_fresh_build(paper_model: PressureModel) -> None:
    repacked = paper_model.with_grooves(2.0e-3, 6.0e-3, 2)
    fresh = PressureModel.build(paper_model.params.replace(
        groove_outlet_edge=2.0e-3, groove_inlet_edge=6.0e-3, groove_sides=2), groove_points=101)
    assert repacked.geometry is paper_model.geometry  # nothing generated again
    assert repacked.params == fresh.params
    np.testing.assert_array_equal(repacked.constants, fresh.constants)
    for mine, theirs in zip(repacked.tables, fresh.tables):
        assert np.abs(mine - theirs).max() <= 1e-12 * max(theirs.max(), 1e-30)
        assert theirs.max() > 0


def test_with_grooves_checks_the_parameter_table(paper_model: PressureModel) -> None:
    with pytest.raises(ParameterError, match='groove_sides'):
        paper_model.with_grooves(1e-3, 1e-3, 3)


def test_no_groove_means_zero_area(paper_model: PressureModel) -> None:
    model = paper_model.with_grooves(-1.0, -1.0, 1)
    assert all(not t.any() for t in model.tables)
