"""Property tests over generated gear sets (hypothesis): every set inside the parameter table's
ranges either builds a model whose cells and groove areas are consistent, or is refused with a
``GeometryError`` (a ``ParameterError``) that names the parameters involved.

Kept small (``max_examples``) so the file runs in well under a minute.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from igp_sim.core.cell_polygons import MAX_INTERFERENCE_SHARE, interference_figures
from igp_sim.core.cycle import simulate_cycle
from igp_sim.core.geometry import GeometryError
from igp_sim.core.pressure import PressureModel
from igp_sim.core.summary import cell_summary
from igp_sim.parameters import ModelParameters, ParameterError

SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@st.composite
def practical_sets(draw) -> ModelParameters:
    """Gear sets a designer might try: most of them mesh, some interfere or are refused."""
    module = draw(st.floats(1e-3, 8e-3))
    z1 = draw(st.integers(9, 30))
    x1 = draw(st.floats(0.0, 0.6))
    return ModelParameters(
        module=module, teeth_pinion=z1, teeth_ring=z1 + draw(st.integers(4, 10)),
        shift_pinion=x1, shift_ring=x1 + draw(st.floats(0.05, 0.4)),
        pressure_angle=math.radians(draw(st.floats(18.0, 25.0))),
        addendum_coeff=draw(st.floats(0.8, 1.1)), clearance_coeff=draw(st.floats(0.15, 0.4)),
        tool_fillet_coeff=draw(st.floats(0.0, 0.3)),
        tip_convention=draw(st.sampled_from(['paper', 'iso'])),
        backlash=min(draw(st.floats(0.0, 0.15)) * module, 1e-3),
        groove_outlet_edge=draw(st.floats(-0.3, 2.0)) * module * math.pi / 2,
        groove_inlet_edge=draw(st.floats(-0.3, 2.0)) * module * math.pi / 2,
        groove_sides=draw(st.sampled_from([1, 2])))


@st.composite
def any_sets(draw) -> ModelParameters:
    """Anything inside the table's ranges (mostly sets that cannot mesh)."""
    z1 = draw(st.integers(6, 200))
    return ModelParameters(
        module=draw(st.floats(1e-4, 0.05)), teeth_pinion=z1,
        teeth_ring=draw(st.integers(max(8, z1 + 2), 400)),
        shift_pinion=draw(st.floats(-1.0, 2.0)), shift_ring=draw(st.floats(-1.0, 2.0)),
        pressure_angle=draw(st.floats(math.radians(10), math.radians(35))),
        addendum_coeff=draw(st.floats(0.5, 1.5)), clearance_coeff=draw(st.floats(0.0, 0.6)),
        tool_fillet_coeff=draw(st.floats(0.0, 0.5)),
        tip_convention=draw(st.sampled_from(['paper', 'iso'])),
        backlash=draw(st.floats(0.0, 1e-3)),
        groove_outlet_edge=draw(st.floats(-1.0, 0.2)),
        groove_inlet_edge=draw(st.floats(-1.0, 0.2)))


def build_or_refusal(params: ModelParameters) -> PressureModel | None:
    """The model, or None after checking that the refusal names its parameters."""
    try:
        return PressureModel.build(params, groove_points=41)
    except GeometryError as exc:
        assert isinstance(exc, ParameterError)
        message = str(exc)
        assert message.startswith('parameters ') and exc.names
        for name in exc.names:
            assert f'{name}={getattr(params, name)!r}' in message
        return None


def assert_consistent(model: PressureModel) -> None:
    """The cells' invariants: V1 + V2 = V, areas >= 0, groove areas <= cross-sections."""
    sections, sides = model.sections, model.params.groove_sides
    for name, (outlet, inlet) in zip(('V1', 'V2'), (model.tables[:2], model.tables[2:])):
        area = sections.area[name]
        assert np.isfinite(area).all() and (area > 0).all()
        for table in (outlet, inlet):
            assert np.isfinite(table).all() and (table >= 0).all()
            assert (table <= sides * area).all()
        kinematic = model.cells[name].area(sections.phi[name])
        assert (kinematic > 0).all()
    figures = interference_figures(model.cells, sections)
    assert all(f['share_of_minimum'] <= MAX_INTERFERENCE_SHARE for f in figures.values())
    v1, v2, v = model.volumes(np.linspace(*model.span, 41))
    both = ~np.isnan(v)
    assert both.any()
    np.testing.assert_array_equal(v[both], v1[both] + v2[both])
    for name, cell in cell_summary(model).items():
        assert all(math.isfinite(x) for x in cell.values()), name
        assert cell['min'] > 0
        assert cell['birth_angle'] <= cell['min_angle'] <= cell['death_angle']


@settings(max_examples=20, **SETTINGS)
@given(practical_sets())
def test_practical_sets_build_consistently_or_are_refused(params: ModelParameters) -> None:
    model = build_or_refusal(params)
    if model is not None:
        assert_consistent(model)


@settings(max_examples=14, **SETTINGS)
@given(any_sets())
def test_any_set_in_range_builds_consistently_or_is_refused(params: ModelParameters) -> None:
    model = build_or_refusal(params)
    if model is not None:
        assert_consistent(model)


@settings(max_examples=3, **SETTINGS)
@given(practical_sets())
def test_pressures_are_finite(params: ModelParameters) -> None:
    model = build_or_refusal(params)
    if model is None:
        return
    result = simulate_cycle(model, rtol=1e-6)
    for name in ('p1', 'p2'):
        peak, angle, low = result.peak(name)
        assert math.isfinite(peak) and math.isfinite(angle) and math.isfinite(low)
