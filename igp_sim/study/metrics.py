"""One design point's steady-state metrics, and the row a study stores for it.

Metrics (SI; pressures gauge), from one tooth pair's life at constant inputs (``life``):

- ``p1_peak``, ``p2_peak`` (Pa) and ``p1_peak_angle``, ``p2_peak_angle`` (rad, drive angle of
  the pair as in ``igp-sim simulate``);
- ``p_min`` (Pa): the lowest pressure of either cell;
- ``cavitation_span`` (rad): how much of a mesh cycle (2 pi/z1) has a cell cavitating, i.e.
  at an absolute pressure at or below ``CAVITATING_PRESSURE`` (10 % of atmospheric, where the
  free air has expanded more than ten-fold; with free air the pressure only approaches the
  floor ``pressure.CAVITATION_FLOOR`` asymptotically, so "at the floor" would never count;
  with constant beta the pressure falls through it, which counts too): the pair's cavitating
  angles folded onto one cycle, so overlapping pairs count once;
- ``loss_power`` (W): hydraulic power dissipated in the passages (groove, backlash and
  leakage orifices: sum of q dp over the five flow paths of ``kernel.flow_areas``), averaged
  over time; at constant speed the pairs in a cycle add up to one pair's life, so it is
  (1/T) * integral over the life of sum(q dp) d(phi), T the mesh period in rad.
- ``flow_ripple``, ``torque_ripple`` (-): peak to peak over the mean of the delivered flow and
  of the shaft torque over a mesh period, every live pair summed (``core.cycle_delivery``,
  docs/model.md section 10);
- ``volumetric_efficiency`` (-): the mean delivered flow over the displacement in closed form
  times the speed;
- ``cross_port_flow`` (m^3/s): the mean flow from the outlet port to the inlet port through
  the trapped cells (a cell fed from the outlet while it drains to the inlet: grooves that
  join the ports through the cell);
- ``status``: ``ok``; ``invalid: <reason>`` for a parameter set the table or the geometry
  rejects; ``failed: <reason>`` if the integration did not converge.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from igp_sim.core import kernel as K
from igp_sim.core.cycle_delivery import cycle_delivery, period_angles
from igp_sim.core.pressure import PressureModel
from igp_sim.parameters import ATMOSPHERIC_PRESSURE, MODEL_PARAMETERS, ModelParameters
from igp_sim.study.grooves import ModelCache
from igp_sim.study.life import LIFE_POINTS, pair_life
from igp_sim.study.space import full_values, point_id

__all__ = ['METRICS', 'evaluate', 'evaluate_many', 'passage_flows', 'steady_metrics',
           'row_columns']

#: Metric columns of a row, with units.
METRICS = {
    'p1_peak': 'Pa', 'p1_peak_angle': 'rad', 'p2_peak': 'Pa', 'p2_peak_angle': 'rad',
    'p_min': 'Pa', 'cavitation_span': 'rad', 'loss_power': 'W',
    'flow_ripple': '-', 'torque_ripple': '-', 'volumetric_efficiency': '-',
    'cross_port_flow': 'm^3/s',
}
#: Bins of the mesh cycle on which the cavitating angles are folded.
#: Absolute pressure at or below which a cell counts as cavitating, Pa (module docstring).
CAVITATING_PRESSURE = 0.1 * ATMOSPHERIC_PRESSURE

_FOLD_BINS = 2000


def row_columns() -> list[str]:
    """Column order of a row: id, every model parameter, the metrics, status."""
    return ['point_id'] + [row.name for row in MODEL_PARAMETERS] + list(METRICS) + ['status']


def passage_flows(model: PressureModel, phi: np.ndarray, p1: np.ndarray, p2: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Flow (m^3/s, 5 x n) and pressure drop (Pa, 5 x n) of the passages V1-outlet,
    V1-inlet, V1-V2, V2-outlet, V2-inlet at the pair's drive angles ``phi`` (rad) for the
    cell pressures p1, p2 (Pa; NaN where a cell does not exist): ``kernel.flow_areas`` and
    ``kernel.orifice_flow`` vectorised (a passage of a cell that does not exist carries no
    flow, the V1-V2 gap only while both exist, as in ``kernel.cell_geometry``).
    """
    c = model.constants
    prm = model.params
    alive1, alive2 = ~np.isnan(p1), ~np.isnan(p2)
    g_o1, g_i1, g_o2, g_i2 = model.tables
    grid1 = c[K.C_GROOVE1] + c[K.C_GROOVE1 + 1] * np.arange(len(g_o1))
    grid2 = c[K.C_GROOVE2] + c[K.C_GROOVE2 + 1] * np.arange(len(g_o2))
    go1 = np.interp(phi, grid1, g_o1, left=0.0, right=0.0)
    gi1 = np.interp(phi, grid1, g_i1, left=0.0, right=0.0)
    go2 = np.interp(phi, grid2, g_o2, left=0.0, right=0.0)
    gi2 = np.interp(phi, grid2, g_i2, left=0.0, right=0.0)
    ah, leak_o, leak_i = c[K.C_BACKLASH_AREA], c[K.C_LEAK_OUTLET], c[K.C_LEAK_INLET]
    if c[K.C_VARIANT] == K.VARIANT_PAPER:
        areas = [go1 + leak_o, np.full_like(phi, leak_i), np.full_like(phi, ah),
                 np.full_like(phi, leak_o), gi2 + leak_i]
    else:
        b2, d1 = c[K.C_BIRTH2], c[K.C_DEATH1]
        areas = [go1 + leak_o + np.where(phi < b2, ah, 0.0), gi1 + leak_i,
                 np.where((phi >= b2) & (phi <= d1), ah, 0.0), go2 + leak_o,
                 gi2 + leak_i + np.where(phi > d1, ah, 0.0)]
    a = np.vstack(areas)
    live = np.vstack([alive1, alive1, alive1 & alive2, alive2, alive2])
    q1, q2 = np.where(alive1, p1, 0.0), np.where(alive2, p2, 0.0)
    p_in, p_out = prm.inlet_pressure, prm.outlet_pressure
    dp = np.vstack([q1 - p_out, q1 - p_in, q1 - q2, q2 - p_out, q2 - p_in])
    k, dpt = c[K.C_FLOW_COEFF], c[K.C_TRANSITION]
    flow = np.where(live & (a > 0), k * a * dp / (dp * dp + dpt * dpt) ** 0.25, 0.0)
    return flow, np.where(live, dp, 0.0)


def steady_metrics(model: PressureModel, points: int = LIFE_POINTS) -> dict[str, Any]:
    """The metrics of one design point (module docstring), status included: one pair's life
    on about ``points`` angles, a whole number of them per mesh period (``period_angles``, so
    that the live pairs of the delivery metrics are samples of the same life).
    """
    lo, hi = model.span
    per_period = max(64, round((points - 1) * model.geometry.mesh_period / (hi - lo)))
    phi, p1, p2, failures = pair_life(model, angles=period_angles(model, per_period))
    out: dict[str, Any] = {}
    for name, p in (('p1', p1), ('p2', p2)):
        i = int(np.nanargmax(p))
        out[f'{name}_peak'] = float(p[i])
        out[f'{name}_peak_angle'] = float(phi[i])
    out['p_min'] = float(min(np.nanmin(p1), np.nanmin(p2)))
    period = model.geometry.mesh_period
    floor = CAVITATING_PRESSURE - ATMOSPHERIC_PRESSURE
    with np.errstate(invalid='ignore'):
        cavitating = (p1 <= floor) | (p2 <= floor)
    out['cavitation_span'] = _folded_span(phi, cavitating, period)
    flow, dp = passage_flows(model, phi, p1, p2)
    power = (flow * dp).sum(axis=0)
    out['loss_power'] = float(np.trapezoid(power, phi) / period)
    prm = model.params
    delivery = cycle_delivery(model, phi, p1, p2, prm.speed, prm.inlet_pressure,
                              prm.outlet_pressure).summary(outlines=False)
    out.update((name, delivery[name]) for name in
               ('flow_ripple', 'torque_ripple', 'volumetric_efficiency', 'cross_port_flow'))
    out['status'] = 'ok' if failures == 0 else \
        f'failed: Newton did not converge in {failures} steps'
    return out


def _folded_span(phi: np.ndarray, mask: np.ndarray, period: float) -> float:
    """Measure (rad) of the angles where ``mask`` holds (each sample standing for the half
    steps either side of it, on the uniform grid ``phi``), folded onto one period.
    """
    if not mask.any():
        return 0.0
    half = 0.5 * (phi[1] - phi[0])
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    centres = (np.arange(_FOLD_BINS) + 0.5) * (period / _FOLD_BINS)
    covered = np.zeros(_FOLD_BINS, dtype=bool)
    for i, j in zip(starts, ends):
        lo, hi = max(phi[i] - half, phi[0]), min(phi[j] + half, phi[-1])
        if hi - lo >= period:
            return period
        covered |= np.mod(centres - lo, period) < hi - lo
    return float(covered.sum() * period / _FOLD_BINS)


def _base_row(point: Mapping[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {'point_id': point_id(point)}
    row.update((k, v.item() if isinstance(v, np.generic) else v)
               for k, v in full_values(point).items())
    row.update({name: math.nan for name in METRICS})
    return row


def evaluate(point: Mapping[str, Any], cache: ModelCache | None = None) -> dict[str, Any]:
    """The row of one design point (``row_columns`` order). Never raises for a bad design:
    a ``ValueError`` of the table or the geometry becomes status ``invalid: <reason>``, any
    other error ``failed: <reason>``.
    """
    row = _base_row(point)
    cache = cache or ModelCache()
    try:
        params = ModelParameters.from_mapping(dict(point))
        if not params.speed > 0:
            raise ValueError(f'speed {params.speed!r} rad/s: a steady-state cycle needs '
                             'speed > 0')
        model = cache.model(params)
    except ValueError as exc:  # ParameterError, or a geometry the generator rejects
        row['status'] = f'invalid: {exc}'
        return row
    except Exception as exc:  # noqa: BLE001 - one design must not end the study
        row['status'] = f'failed: building the model: {type(exc).__name__}: {exc}'
        return row
    try:
        row.update(steady_metrics(model))
    except Exception as exc:  # noqa: BLE001
        row['status'] = f'failed: {type(exc).__name__}: {exc}'
    return row


_WORKER_CACHES: dict[bool, ModelCache] = {}


def evaluate_many(points: list[Mapping[str, Any]], clip: bool = False
                  ) -> tuple[list[dict[str, Any]], float]:
    """Rows of several design points in this process and the CPU seconds they took. The
    process keeps one ``ModelCache`` per mode across calls (a worker reuses geometry between
    batches); ``clip`` as in ``ModelCache``.
    """
    cache = _WORKER_CACHES.get(clip)
    if cache is None:
        cache = _WORKER_CACHES[clip] = ModelCache(clip=clip)
    start = time.process_time()
    rows = [evaluate(p, cache) for p in points]
    return rows, time.process_time() - start
