"""Pressure model and the Radau cycle (docs/model.md sections 4-5)."""

import numpy as np
import pytest

from igp_sim.core import kernel as K
from igp_sim.core.cycle import simulate_cycle
from igp_sim.core.pressure import PressureModel
from igp_sim.parameters import ModelParameters

NO_GROOVES = dict(groove_outlet_edge=-1.0, groove_inlet_edge=-1.0)


@pytest.fixture(scope='module')
def case_ii(build_model):
    return simulate_cycle(build_model(ModelParameters(**NO_GROOVES)))


def test_sealed_cells_follow_the_closed_form(build_model):
    """hj = 0, no groove, no leak, constant beta (the closed form's model): each cell keeps
    its oil, P = P_birth + beta ln(V_b/V)."""
    params = ModelParameters(backlash=0.0, air_fraction=0.0, **NO_GROOVES)
    r = simulate_cycle(build_model(params), rtol=1e-10)
    for p, v in ((r.p1, r.V1), (r.p2, r.V2)):
        ok = ~np.isnan(v)
        closed = K.sealed_cell_pressure(params.outlet_pressure, v[ok][0], v[ok],
                                        params.bulk_modulus)
        assert np.max(np.abs(p[ok] - closed)) < 1e-6 * np.max(np.abs(closed))


def test_results_do_not_depend_on_face_width(case_ii, build_model):
    wide = simulate_cycle(build_model(ModelParameters(face_width=0.05, **NO_GROOVES)))
    for name in ('p1', 'p2'):
        a, b = getattr(case_ii, name), getattr(wide, name)
        assert np.nanmax(np.abs(a - b)) < 1e-5 * np.nanmax(np.abs(a))


def test_backlash_alone_equalises_p1_and_p2_at_the_v_minimum(case_ii):
    model = case_ii.model
    peak1, angle1, _ = case_ii.peak('p1')
    peak2, angle2, _ = case_ii.peak('p2')
    v_min_angle = model.cells['V'].min_angle
    assert peak1 == pytest.approx(peak2, rel=1e-3)
    assert angle1 == pytest.approx(v_min_angle, abs=2e-3)
    assert angle2 == pytest.approx(v_min_angle, abs=2e-3)


def test_grooves_relieve_the_peak(case_ii, model):
    grooved = simulate_cycle(model)
    assert grooved.peak('p1')[0] < 0.5 * case_ii.peak('p1')[0]


def test_halving_the_tolerance_changes_peaks_by_less_than_0p1_percent(model):
    coarse = simulate_cycle(model, rtol=1e-6)
    fine = simulate_cycle(model, rtol=5e-7)
    for name in ('p1', 'p2'):
        assert coarse.peak(name)[0] == pytest.approx(fine.peak(name)[0], rel=1e-3)


def test_cells_are_born_at_outlet_pressure(case_ii):
    for p in (case_ii.p1, case_ii.p2):
        first = p[~np.isnan(p)][0]
        assert first == pytest.approx(case_ii.outlet_pressure, rel=1e-9)


def test_jacobian_matches_finite_differences(build_model):
    model = build_model(ModelParameters(air_fraction=0.02))
    phi = 0.5 * (model.life2[0] + model.life1[1])
    y = np.array([3e6, 2.2e6])
    f, jac = model.rates(phi, *y, 300.0, 0.0, 1e7)
    for j in range(2):
        dy = np.zeros(2)
        dy[j] = 10.0
        fp, _ = model.rates(phi, *(y + dy), 300.0, 0.0, 1e7)
        fm, _ = model.rates(phi, *(y - dy), 300.0, 0.0, 1e7)
        assert np.allclose((fp - fm) / 20.0, jac[:, j], rtol=1e-5, atol=1e-6 * np.abs(jac).max())


def test_air_keeps_absolute_pressure_positive(build_model):
    params = ModelParameters(air_fraction=0.01)  # case iii, where the cells expand unfed
    r = simulate_cycle(build_model(params))
    assert np.nanmin(r.p2) > -101325.0
    constant = simulate_cycle(build_model(params.replace(air_fraction=0.0)))
    assert np.nanmin(constant.p2) < -101325.0  # the paper's constant-beta model goes negative


def test_default_oil_has_free_air_and_stays_above_vacuum(build_model):
    """The default (0.5 % free air) keeps case iii above vacuum; the peaks move < 0.1 %."""
    default = ModelParameters()
    assert default.air_fraction == 0.005
    r = simulate_cycle(build_model(default))
    constant = simulate_cycle(build_model(default.replace(air_fraction=0.0)))
    for name in ('p1', 'p2'):
        assert np.nanmin(getattr(r, name)) > -101325.0
        peak, angle, _ = r.peak(name)
        assert peak == pytest.approx(constant.peak(name)[0], rel=1e-3)
        assert peak < constant.peak(name)[0]  # the free air softens the oil
        assert angle == pytest.approx(constant.peak(name)[1], abs=1e-3)


def test_paper_variant_uses_the_papers_parabolas(build_model):
    model = build_model(ModelParameters(backlash=0.0, **NO_GROOVES), 'paper')
    z, g = 13, model.geometry
    v1, v2, _ = model.volumes(np.array([np.pi / (2 * z), 3 * np.pi / (2 * z)]))
    assert v1[0] == pytest.approx(model.cells['V1'].min_in_life()[1] * 0.02, rel=1e-12)
    assert v2[1] == pytest.approx(model.cells['V2'].min_in_life()[1] * 0.02, rel=1e-12)
    # eq. 17: V2 = V20 + (pi/z) B rb^2 (phi - 3 pi/2z)^2, stored per unit face width
    assert model.constants[K.C_A2 + 2] == pytest.approx(np.pi / z * g.base_radius_pinion**2)
    assert model.life1 == model.life2 == (0.0, pytest.approx(2 * np.pi / z))
    with pytest.raises(ValueError, match='variant'):
        PressureModel.build(ModelParameters(), 'nonsense')


def test_live_parameter_changes_reuse_the_geometry(model):
    changed = model.with_parameters(model.params.replace(bulk_modulus=1.2e9, outlet_pressure=5e6))
    assert changed.profiles is model.profiles
    assert changed.constants[K.C_BULK_MODULUS] == 1.2e9
    fresh = PressureModel.build(changed.params)
    assert np.array_equal(fresh.constants, changed.constants)
    regenerated = model.with_parameters(model.params.replace(backlash=3e-5))
    assert regenerated.profiles is not model.profiles
    assert regenerated.constants[K.C_BACKLASH_AREA] == pytest.approx(3e-5 * 0.02)


def test_the_papers_cases_use_its_constant_bulk_modulus():
    from igp_sim.paper_reference import PAPER_CASES

    for case in PAPER_CASES.values():
        assert ModelParameters(**case).air_fraction == 0.0
