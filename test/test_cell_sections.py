"""Cells' connected cross-sections: exact groove areas for any edges, and re-packing a model for
new grooves without generating the gears again (the interface of the design-study sweep)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from igp_sim.core.cell_polygons import GrooveTable, half_plane_area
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
                assert np.abs(few[j] - exact).max() <= 1e-10 * scale, (name, side, edge)
                assert np.abs(many[j] - exact).max() <= 1e-10 * scale, (name, side, edge)
            assert (few[1] > 0).any()
            # the groove never holds more than the cross-section (clipped: rounding of the
            # coordinate sums is about 1e-11 of the area)
            assert (many <= sections.area[name][None]).all()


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


def test_runs_method_equals_the_batched_path_bit_for_bit(paper_model: PressureModel) -> None:
    """``method='runs'`` for one edge gives the numbers the design study got by asking for
    five copies of the edge (to reach the vectorised path), and those of the segment sums to
    1e-12 of the largest area."""
    sections = paper_model.sections
    for edge in (0.0, 1.3e-3, 0.5 * math.pi * 0.003, 6.1e-3):
        for name in ('V1', 'V2'):
            for side in (+1, -1):
                runs = sections.groove_areas(name, edge, side, method='runs')
                copies = sections.groove_areas(name, np.full(5, edge), side)
                segments = sections.groove_areas(name, edge, side, method='segments')
                np.testing.assert_array_equal(runs[0], copies[0])
                scale = sections.area[name].max()
                assert np.abs(runs - segments).max() <= 1e-12 * scale
    with pytest.raises(ValueError, match='method'):
        sections.groove_areas('V1', 1e-3, +1, method='fast')


def test_with_groove_table_repacks_like_a_fresh_build(paper_model: PressureModel) -> None:
    params = paper_model.params.replace(groove_outlet_edge=2.0e-3, groove_inlet_edge=6.0e-3,
                                        groove_sides=2, outlet_pressure=5e6)
    table = paper_model.sections.groove_table(2.0e-3, 6.0e-3, 2)
    repacked = paper_model.with_groove_table(params, table)
    fresh = PressureModel.build(params, groove_points=101)
    assert repacked.geometry is paper_model.geometry
    np.testing.assert_array_equal(repacked.constants, fresh.constants)
    for mine, theirs in zip(repacked.tables, fresh.tables):
        np.testing.assert_array_equal(mine, theirs)


def test_with_groove_table_refuses_another_geometry_or_grid(paper_model: PressureModel
                                                            ) -> None:
    table = paper_model.sections.groove_table(2.0e-3, 6.0e-3, 1)
    with pytest.raises(ValueError, match='backlash'):
        paper_model.with_groove_table(paper_model.params.replace(backlash=8e-5), table)
    short = GrooveTable({n: v[:-1] for n, v in table.phi.items()},
                        {n: v[:-1] for n, v in table.outlet.items()},
                        {n: v[:-1] for n, v in table.inlet.items()})
    with pytest.raises(ValueError, match='life grid'):
        paper_model.with_groove_table(paper_model.params, short)


def test_the_study_uses_no_private_names_of_other_modules() -> None:
    """igp_sim/study reaches the core only through public names (no ``obj._name`` on
    anything it imported)."""
    import ast
    from pathlib import Path

    import igp_sim.study
    offenders = []
    for path in Path(igp_sim.study.__file__).parent.glob('*.py'):
        tree = ast.parse(path.read_text())
        imported = {alias.asname or alias.name.split('.')[0]
                    for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))
                    for alias in node.names}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith(
                    'igp_sim') and any(a.name.startswith('_') for a in node.names):
                offenders.append(f'{path.name}: from {node.module} import _...')
            if (isinstance(node, ast.Attribute) and node.attr.startswith('_')
                    and not node.attr.startswith('__')):
                base = node.value
                while isinstance(base, ast.Attribute):
                    base = base.value
                if isinstance(base, ast.Name) and base.id in imported:
                    offenders.append(f'{path.name}:{node.lineno}: {base.id}...{node.attr}')
                elif isinstance(node.value, ast.Attribute):  # e.g. base.sections._runs
                    offenders.append(f'{path.name}:{node.lineno}: .{node.attr}')
    assert not offenders, offenders
