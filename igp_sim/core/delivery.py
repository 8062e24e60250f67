"""Delivered flow and shaft torque of the pump from the geometry (docs/model.md section 10).

The space between the gears is cut into the outlet chamber, the live trapped cells (of every
live tooth pair) and the inlet chamber; the gears are rigid, so their volumes sum to a
constant. The outlet chamber ends on the mesh side at the outlet-most end of the trapped
region: the newest drive contact, or the backlash cut of that contact's V1 while V1 is open
to the outlet (before its V2 is born). By the kinematic rule of section 3 its area changes at

    -dA_out/dphi = C_FLOW0 - C_FLOW2 s^2   [+ dA1/dphi of that V1 while it is open to the outlet]

with s the newest contact's offset from P, and

    flow   = B w (-dA_out/dphi) + sum over live cells of their flow into the outlet port
    torque = (p_out - p_in) B (-dA_out/dphi) + sum over live cells (p_i - p_in)(-dV_i/dphi)

(virtual work on rigid frictionless gears: T = sum over chambers of p_k (-dV_k/dphi), and
the volumes sum to a constant). The compiled functions here are the stream's (``_sample``)
and the whole-cycle summary's (``cycle_delivery``).
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core import kernel as K
from igp_sim.core.bundles import PairModel
from igp_sim.core.jit import jit

__all__ = ['PairExchange', 'outlet_chamber_rate', 'pair_exchange']

_jit.register(__name__)


@jit(inline=True)
def outlet_chamber_rate(c: np.ndarray, phi: float) -> float:
    """-dA_out/dphi, m^2/rad: the rate at which the outlet chamber's cross-section shrinks
    at drive angle phi (times B w: the geometric part of the delivered flow).

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``kernel.C_*``).
    phi : float
        Drive angle, rad (any pair's local angle: the chamber is periodic in the mesh period).
    """
    rb = c[K.C_BASE_RADIUS]
    pb = c[K.C_BASE_PITCH]
    first = c[K.C_CONTACT_FIRST]
    # the newest contact lies in (first - pb, first]; the contact of pair n is at -rb local_n
    u = (first + rb * phi) % pb
    s = first - u
    rate = c[K.C_FLOW0] - c[K.C_FLOW2] * s * s
    local = -s / rb
    if c[K.C_BIRTH1] <= local <= c[K.C_DEATH1] and not c[K.C_BIRTH2] <= local <= c[K.C_DEATH2]:
        # its V1 is open to the outlet through the backlash cut: the chamber ends there
        rate += c[K.C_A1 + 1] + 2.0 * local * c[K.C_A1 + 2]
    return rate


@jit(inline=True)
def _cell_exchange(c: np.ndarray, base: int, alive: bool, local: float, p: float,
                   area_out: float, area_in: float, p_in: float, p_out: float
                   ) -> tuple[float, float, float, float]:
    """One cell's flows into the outlet and the inlet port (m^3/s), its share of the torque
    (p - p_in)(-dV/dphi) (N m) and the dissipation in its two port paths (W); zeros for a cell
    that is not ``alive``.

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``kernel.C_*``).
    base : int
        Index of the cell's area parabola in c (``kernel.C_A1`` or ``kernel.C_A2``).
    alive : bool
        Whether the cell exists (and has a pressure).
    local : float
        The pair's local drive angle, rad.
    p : float
        The cell's gauge pressure, Pa.
    area_out : float
        Its flow area to the outlet port, m^2.
    area_in : float
        Its flow area to the inlet port, m^2.
    p_in : float
        Inlet port pressure, Pa gauge.
    p_out : float
        Outlet port pressure the cells see, Pa gauge.
    """
    if not alive:
        return 0.0, 0.0, 0.0, 0.0
    k = c[K.C_FLOW_COEFF]
    dpt = c[K.C_TRANSITION]
    qo, _ = K.orifice_flow(area_out, p - p_out, k, dpt)
    qi, _ = K.orifice_flow(area_in, p - p_in, k, dpt)
    _, rate = K.cell_area(c, base, local)
    return qo, qi, -(p - p_in) * c[K.C_FACE_WIDTH] * rate, qo * (p - p_out) + qi * (p - p_in)


#: What one tooth pair's live cells exchange at an instant (``pair_exchange``), as a tuple:
#: to_outlet (m^3/s, into the outlet port), to_inlet (m^3/s, into the inlet port), torque
#: (N m, the cells' share (p_i - p_in)(-dV_i/dphi)), through (m^3/s, from the outlet port
#: to the inlet port through the pair: the least of what enters its cells from the outlet
#: and what leaves them to the inlet), loss (W, the orifices' dissipation sum q dp).
PairExchange = tuple[float, float, float, float, float]


@jit(inline=True)
def pair_exchange(model: PairModel, local: float, p1: float, p2: float, p_in: float,
                  p_out: float) -> PairExchange:
    """One tooth pair's share of the delivery at its local drive angle (``PairExchange``).

    A cell whose pressure is NaN, or that does not exist at ``local``, takes no part.

    Parameters
    ----------
    model : PairModel
        The pair's model.
    local : float
        The pair's local drive angle, rad.
    p1 : float
        V1's gauge pressure, Pa (NaN: no cell).
    p2 : float
        V2's gauge pressure, Pa (NaN: no cell).
    p_in : float
        Inlet port pressure, Pa gauge.
    p_out : float
        Outlet port pressure the cells see, Pa gauge.
    """
    c = model.c
    alive1 = c[K.C_BIRTH1] <= local <= c[K.C_DEATH1] and not math.isnan(p1)
    alive2 = c[K.C_BIRTH2] <= local <= c[K.C_DEATH2] and not math.isnan(p2)
    if not (alive1 or alive2):
        return 0.0, 0.0, 0.0, 0.0, 0.0
    a1o, a1i, a12, a2o, a2i, _, _, _, _ = K.cell_geometry(
        c, local, 0.0, alive1, alive2, model.g_out1, model.g_in1, model.g_out2, model.g_in2)
    qo1, qi1, t1, loss1 = _cell_exchange(c, K.C_A1, alive1, local, p1, a1o, a1i, p_in, p_out)
    qo2, qi2, t2, loss2 = _cell_exchange(c, K.C_A2, alive2, local, p2, a2o, a2i, p_in, p_out)
    loss = loss1 + loss2
    through = min(max(-qo1, 0.0) + max(-qo2, 0.0), max(qi1, 0.0) + max(qi2, 0.0))
    if alive1 and alive2:
        q12, _ = K.orifice_flow(a12, p1 - p2, c[K.C_FLOW_COEFF], c[K.C_TRANSITION])
        loss += q12 * (p1 - p2)
    return qo1 + qo2, qi1 + qi2, t1 + t2, through, loss


@jit
def exchange_series(model: PairModel, local: np.ndarray, p1: np.ndarray, p2: np.ndarray,
                    p_in: float, p_out: float, out: np.ndarray) -> None:
    """``pair_exchange`` of one pair at many local angles, into ``out`` (5 x len(local), in
    ``PairExchange`` order).

    Parameters
    ----------
    model : PairModel
        The pair's model.
    local : numpy.ndarray
        Local drive angles, rad.
    p1 : numpy.ndarray
        V1's gauge pressure at each, Pa (NaN: no cell).
    p2 : numpy.ndarray
        V2's gauge pressure at each, Pa (NaN: no cell).
    p_in : float
        Inlet port pressure, Pa gauge.
    p_out : float
        Outlet port pressure, Pa gauge.
    out : numpy.ndarray
        The exchanges (5 x len(local)), written.
    """
    for i in range(local.shape[0]):
        share = pair_exchange(model, local[i], p1[i], p2[i], p_in, p_out)
        for r in range(5):
            out[r, i] = share[r]


@jit
def chamber_series(c: np.ndarray, phi: np.ndarray, out: np.ndarray) -> None:
    """``outlet_chamber_rate`` at many drive angles into ``out`` (m^2/rad).

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``kernel.C_*``).
    phi : numpy.ndarray
        Drive angles, rad.
    out : numpy.ndarray
        -dA_out/dphi at each (len(phi)), written.
    """
    for i in range(phi.shape[0]):
        out[i] = outlet_chamber_rate(c, phi[i])
