"""The pump's delivered flow and shaft torque over a mesh period at steady state, from one tooth
pair's life (docs/model.md section 10): what ``igp-sim simulate --json`` reports under
``delivery`` and what the design studies take as metrics.

At constant inputs every tooth pair repeats pair 0 turned by whole mesh periods, so sampling
pair 0's life on a grid of whole steps per period (``period_angles``) gives, at each angle of
one period, every live pair (pair 0 at phi + m period): their exchanges (``delivery``'s
compiled ``pair_exchange``) are summed and the outlet chamber's rate added.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from igp_sim.core import stepping as S
from igp_sim.core.bundles import PairModel
from igp_sim.core.delivery import chamber_series, exchange_series
from igp_sim.core.displacement import displacement_per_period, displacement_per_revolution
from igp_sim.core.pressure import PressureModel

__all__ = ['PERIOD_POINTS', 'CycleDelivery', 'cycle_delivery', 'period_angles']


# --- whole cycles at constant inputs -------------------------------------------------------------
#: Samples per mesh period of the whole-cycle delivery (``period_angles``).
PERIOD_POINTS = 960



def period_angles(model: PressureModel, per_period: int = PERIOD_POINTS) -> np.ndarray:
    """Local drive angles over a pair's span (first birth on) on a grid of ``per_period``
    steps per mesh period: pair k's angles are then pair 0's shifted by k x ``per_period``
    samples, so one pair's life gives every live pair at each angle of a period.
    """
    lo, hi = model.span
    step = model.geometry.mesh_period / per_period
    return lo + step * np.arange(int(math.floor((hi - lo) / step + 1e-9)) + 1)


@dataclasses.dataclass(frozen=True)
class CycleDelivery:
    """The pump's delivery over one mesh period at steady state, every live pair summed.

    ``phi`` the drive angle (rad, ``per_period`` points from the first birth); ``flow``
    m^3/s into the outlet port, ``torque`` N m on the pinion shaft, ``cross_port`` m^3/s from
    outlet to inlet port through the cells (``PairExchange``'s through), ``loss`` W in the
    orifices of the cells, ``chamber`` m^3/rad the outlet chamber's B (-dA_out/dphi).
    """

    model: PressureModel
    speed: float
    inlet_pressure: float
    outlet_pressure: float
    phi: np.ndarray
    flow: np.ndarray
    torque: np.ndarray
    cross_port: np.ndarray
    loss: np.ndarray
    chamber: np.ndarray

    def summary(self, outlines: bool = True) -> dict[str, float]:
        """The delivery in SI units: ``flow_mean`` (m^3/s), ``flow_ripple`` (peak to peak
        over the mean), ``torque_mean`` (N m), ``torque_ripple``, ``volumetric_efficiency``
        (the mean flow over ``displacement`` times the speed), ``cross_port_flow`` (m^3/s),
        the displacement per revolution (m^3) in closed form (``displacement``) and from the
        outlines (``displacement_outlines``), and the orifices' dissipation (``loss_power``,
        W). The ripples and the efficiency are also sweep metrics (``study.metrics``).
        ``outlines=False`` leaves ``displacement_outlines`` out (its polygons take tens of ms).
        """
        flow_mean = float(np.mean(self.flow))
        torque_mean = float(np.mean(self.torque))
        closed = displacement_per_revolution(self.model.geometry)
        ideal = closed * self.speed / (2.0 * math.pi)
        out = {
            'flow_mean': flow_mean,
            'flow_ripple': float(np.ptp(self.flow) / flow_mean),
            'torque_mean': torque_mean,
            'torque_ripple': float(np.ptp(self.torque) / torque_mean) if torque_mean else math.nan,
            'volumetric_efficiency': flow_mean / ideal,
            'cross_port_flow': float(np.mean(self.cross_port)),
            'displacement': closed,
            'loss_power': float(np.mean(self.loss)),
        }
        if outlines:
            out['displacement_outlines'] = self.model.params.teeth_pinion * \
                displacement_per_period(self.model.profiles, self.model.cells)
        return out


def cycle_delivery(model: PressureModel, phi: np.ndarray, p1: np.ndarray, p2: np.ndarray,
                   speed: float, inlet_pressure: float, outlet_pressure: float
                   ) -> CycleDelivery:
    """The delivery over one mesh period from one pair's life at constant inputs: ``phi`` on
    ``period_angles``' grid (or containing it: the other angles are left out), p1, p2 there
    (Pa, NaN where a cell does not exist). At constant inputs every pair repeats pair 0
    shifted by whole periods, so the pairs live at angle phi_j are pair 0 at phi_j + m x
    period.
    """
    period = model.geometry.mesh_period
    lo = model.span[0]
    step0 = phi[1] - phi[0]
    per_period = int(round(period / step0))
    grid = period_angles(model, per_period)
    pick = np.searchsorted(phi, grid)
    pick = np.minimum(pick, len(phi) - 1)
    if not np.allclose(phi[pick], grid, rtol=0.0, atol=1e-12):
        raise ValueError('cycle_delivery needs the pair life sampled on period_angles')
    local, q1, q2 = grid, np.ascontiguousarray(p1[pick]), np.ascontiguousarray(p2[pick])
    ex = np.zeros((5, len(local)))
    kinks = S.area_kinks(model.constants, *model.tables)
    exchange_series(PairModel(model.constants, *model.tables, kinks), local, q1, q2,
                    float(inlet_pressure), float(outlet_pressure), ex)
    total = np.zeros((5, per_period))
    for m in range(0, len(local), per_period):
        part = ex[:, m:m + per_period]
        total[:, :part.shape[1]] += part
    angles = lo + period / per_period * np.arange(per_period)
    rate = np.zeros(per_period)
    chamber_series(model.constants, angles, rate)
    chamber = model.params.face_width * rate
    return CycleDelivery(model, float(speed), float(inlet_pressure), float(outlet_pressure),
                         angles, speed * chamber + total[0],
                         (outlet_pressure - inlet_pressure) * chamber + total[2], total[3],
                         total[4], chamber)
