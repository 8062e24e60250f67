"""The pressure equations of a tooth pair's cells as scalar functions (docs/model.md sections 4-5).

    dP_i/dt = beta_eff(P_i) / V_i * (-dV_i/dt - sum_j q_ij)
    q = k A dP / (dP^2 + dp_t^2)^(1/4),   k = Cd sqrt(2 / rho)

Everything a step needs is packed in one float64 vector ``c`` (layout ``C_*`` below) and four
groove tables on uniform angle grids, so the same code runs under numba (``igp_sim.core.jit``)
or as plain Python. State: gauge pressures p1 (V1) and p2 (V2), Pa; phi is the drive angle of
the tooth pair (rad), omega the drive speed (rad/s).

``pressure_rates`` is ``geometry_rates`` after ``cell_geometry``: the part that depends on phi
only (flow areas, volumes) and the part that depends on the pressures (orifice flows,
compressibility), so that a solver iterating at a fixed angle evaluates the first once.
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core.jit import jit

_jit.register(__name__)

# --- layout of the constant vector c -----------------------------------------------------------
C_FACE_WIDTH = 0
C_BULK_MODULUS = 1
C_AIR_FRACTION = 2
C_POLYTROPIC = 3
C_FLOW_COEFF = 4  # Cd sqrt(2/rho)
C_TRANSITION = 5
C_BACKLASH_AREA = 6
C_LEAK_OUTLET = 7
C_LEAK_INLET = 8
C_P_ATM = 9
C_P_FLOOR = 10  # absolute cavitation floor, Pa (used only with free air)
C_VARIANT = 11  # 0 consistent, 1 paper
C_BIRTH1 = 12
C_DEATH1 = 13
C_BIRTH2 = 14
C_DEATH2 = 15
C_A1 = 16  # 16, 17, 18: V1 area = a0 + a1 phi + a2 phi^2, m^2
C_A2 = 19  # 19, 20, 21: V2 area
C_GROOVE1 = 22  # 22, 23: first angle and step of V1's groove tables, rad
C_GROOVE2 = 24  # 24, 25: the same for V2
# the outlet chamber (docs/model.md section 10; ``delivery``)
C_CONTACT_FIRST = 26  # s_start: drive line offset (m) at which a drive contact forms
C_BASE_RADIUS = 27  # rb1, m: a contact moves rb1 per rad of phi
C_BASE_PITCH = 28  # pb, m
C_FLOW0 = 29  # [ra1^2 - rw1^2 + (z1/z2)(rw2^2 - ra2^2)] / 2, m^2
C_FLOW2 = 30  # (1 - z1/z2) / 2
C_SIZE = 31

VARIANT_CONSISTENT = 0.0
VARIANT_PAPER = 1.0


@jit(inline=True)
def orifice_flow(area: float, dp: float, k: float, dpt: float) -> tuple[float, float]:
    """Flow (m^3/s) through ``area`` (m^2) at pressure difference dp (Pa), and d(flow)/d(dp).

    Parameters
    ----------
    area : float
        Flow area, m^2 (<= 0: closed).
    dp : float
        Pressure difference across it, Pa.
    k : float
        Flow coefficient Cd sqrt(2 / rho) (``C_FLOW_COEFF``).
    dpt : float
        Transition pressure of the orifice law, Pa (``C_TRANSITION``).
    """
    if area <= 0.0:
        return 0.0, 0.0
    s = dp * dp + dpt * dpt
    # q = k A dp / s^(1/4), dq = k A (dp^2/2 + dpt^2) / s^(5/4); sqrt and one division are
    # several times cheaper than s ** 0.25 and two divisions
    ka = k * area / (s * math.sqrt(math.sqrt(s)))
    return ka * dp * s, ka * (0.5 * dp * dp + dpt * dpt)


@jit(inline=True)
def bulk_modulus(p: float, c: np.ndarray) -> tuple[float, float]:
    """Effective bulk modulus (Pa) at gauge pressure p, and its derivative d(beta)/dp.

    Parameters
    ----------
    p : float
        Gauge pressure, Pa.
    c : numpy.ndarray
        The model's constant vector (``C_*``).
    """
    beta = c[C_BULK_MODULUS]
    air = c[C_AIR_FRACTION]
    if air <= 0.0:
        return beta, 0.0
    n = c[C_POLYTROPIC]
    u = p + c[C_P_ATM]
    if u < c[C_P_FLOOR]:
        u = c[C_P_FLOOR]
    x = air * (c[C_P_ATM] / u) ** (1.0 / n)
    num = 1.0 + x
    den = 1.0 + x * beta / (n * u)
    dx = -x / (n * u)
    dden = -(beta * x / (n * u * u)) * (1.0 + 1.0 / n)
    return beta * num / den, beta * (dx * den - num * dden) / (den * den)


@jit(inline=True)
def table_value(table: np.ndarray, first: float, step: float, phi: float) -> float:
    """Linear interpolation in a uniform table, 0 outside it.

    Parameters
    ----------
    table : numpy.ndarray
        Values at the grid nodes.
    first : float
        Angle of the first node, rad.
    step : float
        Node spacing, rad (<= 0: no table).
    phi : float
        Angle to read at, rad.
    """
    if step <= 0.0 or table.shape[0] < 2:
        return 0.0
    x = (phi - first) / step
    if x < 0.0 or x > table.shape[0] - 1:
        return 0.0
    i = int(x)
    if i >= table.shape[0] - 1:
        return table[table.shape[0] - 1]
    f = x - i
    return table[i] * (1.0 - f) + table[i + 1] * f


@jit(inline=True)
def cell_area(c: np.ndarray, base: int, phi: float) -> tuple[float, float]:
    """Area (m^2) and d(area)/dphi (m^2/rad) of the parabola stored at c[base:base + 3].

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``C_*``).
    base : int
        Index of the parabola in c (``C_A1`` or ``C_A2``).
    phi : float
        Local drive angle, rad.
    """
    return (c[base] + phi * (c[base + 1] + phi * c[base + 2]),
            c[base + 1] + 2.0 * phi * c[base + 2])


@jit(inline=True)
def table_pair(table_a: np.ndarray, table_b: np.ndarray, first: float, step: float,
               phi: float) -> tuple[float, float]:
    """``table_value`` of two tables on the same grid (the index is found once).

    Parameters
    ----------
    table_a : numpy.ndarray
        Values of the first table at the grid nodes.
    table_b : numpy.ndarray
        Values of the second, on the same grid.
    first : float
        Angle of the first node, rad.
    step : float
        Node spacing, rad (<= 0: no tables).
    phi : float
        Angle to read at, rad.
    """
    n = table_a.shape[0]
    if step <= 0.0 or n < 2:
        return 0.0, 0.0
    x = (phi - first) / step
    if x < 0.0 or x > n - 1:
        return 0.0, 0.0
    i = int(x)
    if i >= n - 1:
        return table_a[n - 1], table_b[n - 1]
    f = x - i
    return (table_a[i] * (1.0 - f) + table_a[i + 1] * f,
            table_b[i] * (1.0 - f) + table_b[i + 1] * f)


@jit(inline=True)
def path_areas(c: np.ndarray, phi: float, go1: float, gi1: float, go2: float, gi2: float
               ) -> tuple[float, float, float, float, float]:
    """``flow_areas`` from the groove areas (m^2) of V1 and V2 at phi (outlet, inlet).

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``C_*``).
    phi : float
        Local drive angle, rad.
    go1 : float
        V1's outlet groove area, m^2.
    gi1 : float
        V1's inlet groove area, m^2.
    go2 : float
        V2's outlet groove area, m^2.
    gi2 : float
        V2's inlet groove area, m^2.
    """
    ah = c[C_BACKLASH_AREA]
    leak_o = c[C_LEAK_OUTLET]
    leak_i = c[C_LEAK_INLET]
    if c[C_VARIANT] == VARIANT_PAPER:
        return go1 + leak_o, leak_i, ah, leak_o, gi2 + leak_i
    b2 = c[C_BIRTH2]
    d1 = c[C_DEATH1]
    a1o = go1 + leak_o + (ah if phi < b2 else 0.0)
    a12 = ah if (phi >= b2 and phi <= d1) else 0.0
    a2i = gi2 + leak_i + (ah if phi > d1 else 0.0)
    return a1o, gi1 + leak_i, a12, go2 + leak_o, a2i


@jit(inline=True)
def flow_areas(c: np.ndarray, phi: float, g_out1: np.ndarray, g_in1: np.ndarray,
               g_out2: np.ndarray, g_in2: np.ndarray
               ) -> tuple[float, float, float, float, float]:
    """Flow areas (m^2) at phi: V1-outlet, V1-inlet, V1-V2, V2-outlet, V2-inlet.

    Consistent topology: while only V1 exists its backlash gap opens to the outlet; while V1
    and V2 coexist they share the gap; after V1 dies V2's gap opens to the inlet. The paper
    variant fixes V1 -> outlet (groove), V2 -> inlet (groove) and V1 - V2 (gap) for all time.

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``C_*``).
    phi : float
        Local drive angle, rad.
    g_out1 : numpy.ndarray
        V1's outlet groove table, m^2.
    g_in1 : numpy.ndarray
        V1's inlet groove table, m^2.
    g_out2 : numpy.ndarray
        V2's outlet groove table, m^2.
    g_in2 : numpy.ndarray
        V2's inlet groove table, m^2.
    """
    go1 = table_value(g_out1, c[C_GROOVE1], c[C_GROOVE1 + 1], phi)
    gi1 = table_value(g_in1, c[C_GROOVE1], c[C_GROOVE1 + 1], phi)
    go2 = table_value(g_out2, c[C_GROOVE2], c[C_GROOVE2 + 1], phi)
    gi2 = table_value(g_in2, c[C_GROOVE2], c[C_GROOVE2 + 1], phi)
    return path_areas(c, phi, go1, gi1, go2, gi2)


@jit(inline=True)
def cell_geometry(c: np.ndarray, phi: float, omega: float, alive1: bool, alive2: bool,
                  g_out1: np.ndarray, g_in1: np.ndarray, g_out2: np.ndarray, g_in2: np.ndarray
                  ) -> tuple[float, float, float, float, float, float, float, float, float]:
    """Everything of the rates that depends on phi and omega only (not on the pressures).

    Returns (a1o, a1i, a12, a2o, a2i, 1/V1, dV1/dt, 1/V2, dV2/dt) in m^2, 1/m^3 and m^3/s:
    the flow areas of ``flow_areas`` with the V1 - V2 gap closed unless both cells are alive,
    and zeros for a cell that is not alive. The Newton iterations of a stage (fixed phi)
    reuse it and only evaluate the orifice flows.

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``C_*``).
    phi : float
        Local drive angle, rad.
    omega : float
        Drive speed, rad/s.
    alive1 : bool
        Whether V1 exists.
    alive2 : bool
        Whether V2 exists.
    g_out1 : numpy.ndarray
        V1's outlet groove table, m^2.
    g_in1 : numpy.ndarray
        V1's inlet groove table, m^2.
    g_out2 : numpy.ndarray
        V2's outlet groove table, m^2.
    g_in2 : numpy.ndarray
        V2's inlet groove table, m^2.
    """
    width = c[C_FACE_WIDTH]
    # the grooves of a cell that is not alive are not needed (its areas are never used)
    go1 = gi1 = go2 = gi2 = 0.0
    if alive1:
        go1, gi1 = table_pair(g_out1, g_in1, c[C_GROOVE1], c[C_GROOVE1 + 1], phi)
    if alive2:
        go2, gi2 = table_pair(g_out2, g_in2, c[C_GROOVE2], c[C_GROOVE2 + 1], phi)
    a1o, a1i, a12, a2o, a2i = path_areas(c, phi, go1, gi1, go2, gi2)
    if not (alive1 and alive2):
        a12 = 0.0
    inv1 = 0.0
    dvdt1 = 0.0
    inv2 = 0.0
    dvdt2 = 0.0
    if alive1:
        area, rate = cell_area(c, C_A1, phi)
        inv1 = 1.0 / (width * area)
        dvdt1 = width * rate * omega
    if alive2:
        area, rate = cell_area(c, C_A2, phi)
        inv2 = 1.0 / (width * area)
        dvdt2 = width * rate * omega
    return a1o, a1i, a12, a2o, a2i, inv1, dvdt1, inv2, dvdt2


@jit(inline=True)
def geometry_rates(c: np.ndarray, geo: tuple[float, float, float, float, float, float, float,
                                             float, float],
                   p1: float, p2: float, p_in: float, p_out: float, alive1: bool, alive2: bool
                   ) -> tuple[float, float, float, float, float, float]:
    """``pressure_rates`` from a precomputed ``cell_geometry`` tuple ``geo``.

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``C_*``).
    geo : tuple of float
        ``cell_geometry`` at the angle.
    p1 : float
        V1's gauge pressure, Pa.
    p2 : float
        V2's gauge pressure, Pa.
    p_in : float
        Inlet port pressure, Pa.
    p_out : float
        Outlet port pressure, Pa.
    alive1 : bool
        Whether V1 exists.
    alive2 : bool
        Whether V2 exists.
    """
    a1o, a1i, a12, a2o, a2i, inv1, dvdt1, inv2, dvdt2 = geo
    k = c[C_FLOW_COEFF]
    dpt = c[C_TRANSITION]
    q12, dq12 = orifice_flow(a12, p1 - p2, k, dpt)
    f1 = 0.0
    f2 = 0.0
    j11 = 0.0
    j12 = 0.0
    j21 = 0.0
    j22 = 0.0
    if alive1:
        qo, dqo = orifice_flow(a1o, p1 - p_out, k, dpt)
        qi, dqi = orifice_flow(a1i, p1 - p_in, k, dpt)
        beta, dbeta = bulk_modulus(p1, c)
        net = -dvdt1 - qo - qi - q12
        b = beta * inv1
        f1 = b * net
        j11 = dbeta * inv1 * net - b * (dqo + dqi + dq12)
        j12 = b * dq12
    if alive2:
        qo, dqo = orifice_flow(a2o, p2 - p_out, k, dpt)
        qi, dqi = orifice_flow(a2i, p2 - p_in, k, dpt)
        beta, dbeta = bulk_modulus(p2, c)
        net = -dvdt2 - qo - qi + q12
        b = beta * inv2
        f2 = b * net
        j22 = dbeta * inv2 * net - b * (dqo + dqi + dq12)
        j21 = b * dq12
    return f1, f2, j11, j12, j21, j22


@jit
def pressure_rates(c: np.ndarray, phi: float, p1: float, p2: float, omega: float,
                   p_in: float, p_out: float, alive1: bool, alive2: bool,
                   g_out1: np.ndarray, g_in1: np.ndarray, g_out2: np.ndarray,
                   g_in2: np.ndarray
                   ) -> tuple[float, float, float, float, float, float]:
    """dp1/dt, dp2/dt (Pa/s) and the Jacobian d(dp_i/dt)/dp_j (1/s): f1, f2, j11, j12, j21, j22.

    A cell that is not ``alive`` has zero rate and no coupling.

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``C_*``).
    phi : float
        Local drive angle, rad.
    p1 : float
        V1's gauge pressure, Pa.
    p2 : float
        V2's gauge pressure, Pa.
    omega : float
        Drive speed, rad/s.
    p_in : float
        Inlet port pressure, Pa.
    p_out : float
        Outlet port pressure, Pa.
    alive1 : bool
        Whether V1 exists.
    alive2 : bool
        Whether V2 exists.
    g_out1 : numpy.ndarray
        V1's outlet groove table, m^2.
    g_in1 : numpy.ndarray
        V1's inlet groove table, m^2.
    g_out2 : numpy.ndarray
        V2's outlet groove table, m^2.
    g_in2 : numpy.ndarray
        V2's inlet groove table, m^2.
    """
    geo = cell_geometry(c, phi, omega, alive1, alive2, g_out1, g_in1, g_out2, g_in2)
    return geometry_rates(c, geo, p1, p2, p_in, p_out, alive1, alive2)


def sealed_cell_pressure(p_birth: float, v_birth: float, v: np.ndarray | float,
                         beta: float) -> np.ndarray | float:
    """Closed form of a sealed cell at constant beta: P = P_birth + beta ln(V_birth / V), Pa."""
    return p_birth + beta * np.log(v_birth / np.asarray(v))

