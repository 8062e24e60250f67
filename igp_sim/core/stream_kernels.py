"""The stream's compiled chunk driver: admit the pairs that enter, move every slot on to each
sample (integrated, recorded, replayed, frozen or thawed), drop the pairs that leave, and
read the samples; also the warm start and the cut-back at a change of the inputs.

Layout and bundles in ``stream_layout``; the slots in ``pair_slots``; record and replay in
``pair_replay``. ``PressureStream`` (``stream``) calls ``advance_chunk``, ``advance_rows``,
``warm_start`` and ``truncate``; a loop compiled elsewhere calls ``rows_kernel``.
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core import kernel as K
from igp_sim.core import stepping as S
from igp_sim.core import stream_layout as L
from igp_sim.core.bundles import Inputs, Tolerance
from igp_sim.core.delivery import outlet_chamber_rate, pair_exchange
from igp_sim.core.jit import jit
from igp_sim.core.pair_replay import begin, record_slot, rejoin, replay_slot
from igp_sim.core.pair_slots import admit, advance_slot, pair_model_of, span
from igp_sim.core.stream_layout import ModelTable, Slots, StreamState

__all__ = ['advance_chunk', 'advance_rows', 'circuit_pressure', 'rows_kernel', 'truncate',
           'warm_start']

_jit.register(__name__)


@jit
def _layer_sample(s: int, local: float, inputs: Inputs, model: ModelTable,
                  tolerance: Tolerance, slots: Slots) -> tuple[float, float]:
    """(p1, p2) of the pair in slot s at the current sample, which lies inside its last step,
    a layer step: ``stepping.layer_sample`` (the cubic or linear interpolant, ``sample_pair``,
    if its solve does not converge).

    Parameters
    ----------
    s : int
        The slot.
    local : float
        The pair's local drive angle at the current sample, rad.
    inputs : Inputs
        Speed and port pressures in force.
    model : ModelTable
        The stream's model table.
    tolerance : Tolerance
        Error tolerance.
    slots : Slots
        The stream's slots, read.
    """
    q1, q2, ok = S.layer_sample(pair_model_of(s, model, slots), slots.state[s], local, inputs,
                                tolerance)
    if ok:
        return q1, q2
    return S.sample_pair(slots.state[s])


@jit(inline=True)
def _sample(phi: float, inputs: Inputs, model: ModelTable, tolerance: Tolerance,
            slots: Slots, out: np.ndarray, j: int) -> float:
    """Write p1, p2, V1, V2, V of sample j (rows 2..6 of out) from the active pairs, and,
    with ``counters[N_DELIVERY]``, the flow (row ``OUT_FLOW``) and the cells' share of the
    torque (row ``OUT_FLOW + 1``, the outlet chamber's share is added by the caller, who
    knows the outlet pressure at the sample); returns B (-dA_out/dphi) (m^3/rad), the outlet
    chamber's rate (``delivery``), or NaN without delivery.

    Each channel comes from the most recently born existing cell of its kind, V from the most
    recently admitted pair where both cells exist. A pair's pressures come from its last step
    (``stepping.sample_pair``), or, inside a layer step (a birth or a switch of flow paths,
    taken free of the sample grid), from a backward Euler step to the sample
    (``_layer_sample``). The flow and torque take every live cell of every pair (none is
    frozen with ``N_DELIVERY``).

    Parameters
    ----------
    phi : float
        Drive angle of the sample, rad.
    inputs : Inputs
        Speed and port pressures in force.
    model : ModelTable
        The stream's model table.
    tolerance : Tolerance
        Error tolerance.
    slots : Slots
        The stream's slots, read.
    out : numpy.ndarray
        The samples (``OUT_ROWS`` x at least j + 1), column j written.
    j : int
        The column.
    """
    ints = slots.ints
    omega = inputs.omega
    delivery = slots.counters[L.N_DELIVERY] != 0
    best1 = -1
    best2 = -1
    best = -1
    p1 = p2 = v1 = v2 = v = math.nan
    flow = 0.0
    torque = 0.0
    for s in range(ints.shape[0]):
        if ints[s, L.I_ACTIVE] == 0:
            continue
        c = model.consts[ints[s, L.I_MODEL]]
        local = phi - ints[s, L.I_PAIR] * model.period
        width = c[K.C_FACE_WIDTH]
        a1 = math.nan
        a2 = math.nan
        q1 = q2 = math.nan  # a frozen pair has a newer cell of each kind: never reported
        if ints[s, L.I_FROZEN] == 0:
            st = slots.state[s]
            if st[S.S_KIND] == S.KIND_LINEAR and st[S.S_START] < 0.0 < st[S.S_END] and \
                    omega != 0.0:
                q1, q2 = _layer_sample(s, local, inputs, model, tolerance, slots)
            else:
                q1, q2 = S.sample_pair(st)
        if c[K.C_BIRTH1] <= local <= c[K.C_DEATH1]:
            a1 = (c[K.C_A1] + local * (c[K.C_A1 + 1] + local * c[K.C_A1 + 2])) * width
            if ints[s, L.I_STAMP1] > best1 and not math.isnan(q1):
                best1 = ints[s, L.I_STAMP1]
                p1 = q1
                v1 = a1
        if c[K.C_BIRTH2] <= local <= c[K.C_DEATH2]:
            a2 = (c[K.C_A2] + local * (c[K.C_A2 + 1] + local * c[K.C_A2 + 2])) * width
            if ints[s, L.I_STAMP2] > best2 and not math.isnan(q2):
                best2 = ints[s, L.I_STAMP2]
                p2 = q2
                v2 = a2
        if not (math.isnan(a1) or math.isnan(a2)) and ints[s, L.I_ORDER] > best:
            best = ints[s, L.I_ORDER]
            v = a1 + a2
        if delivery and not (math.isnan(a1) and math.isnan(a2)):
            to_outlet, _, share, _, _ = pair_exchange(pair_model_of(s, model, slots), local,
                                                      q1, q2, inputs.p_in, inputs.p_out)
            flow += to_outlet
            torque += share
    out[2, j] = p1
    out[3, j] = p2
    out[4, j] = v1
    out[5, j] = v2
    out[6, j] = v
    if not delivery:
        out[L.OUT_FLOW, j] = math.nan
        out[L.OUT_FLOW + 1, j] = math.nan
        return math.nan
    c = model.consts[slots.counters[L.N_MODEL]]
    chamber = c[K.C_FACE_WIDTH] * outlet_chamber_rate(c, phi)
    out[L.OUT_FLOW, j] = flow + omega * chamber
    out[L.OUT_FLOW + 1, j] = torque
    return chamber


@jit(inline=True)
def circuit_pressure(circuit: np.ndarray, c: np.ndarray, flow: float, dt: float) -> float:
    """The outlet pressure at the end of a sample interval of the orifice circuit, Pa gauge.

    Backward Euler in the load and relief flows,

        (V_o / beta_eff(p_0)) (p - p_0) = V_delivered - dt [q_load(p) + q_relief(p)],

    with V_delivered = dt (flow_0 + flow) / 2 (the trapezoid of the delivered flow at the
    interval's two samples), q_load the orifice law of ``kernel.orifice_flow`` through
    ``CIR_LOAD_AREA`` to tank (0 Pa gauge) and q_relief = ``CIR_RELIEF_GRADIENT`` (p -
    ``CIR_RELIEF_PRESSURE``) above the cracking pressure; solved by Newton's method inside a
    bracket (the left side grows with p: the root is unique), held at the cavitation floor
    with free air.

    Parameters
    ----------
    circuit : numpy.ndarray
        The outlet circuit (``CIR_*``): p_0 = ``CIR_PRESSURE``, flow_0 = ``CIR_FLOW``; read.
    c : numpy.ndarray
        The constant vector of the model in force (``kernel.C_*``: the oil).
    flow : float
        Delivered flow at the interval's end, m^3/s.
    dt : float
        The interval, s.
    """
    p0 = circuit[L.CIR_PRESSURE]
    beta, _ = K.bulk_modulus(p0, c)
    cap = circuit[L.CIR_VOLUME] / beta
    volume = 0.5 * (circuit[L.CIR_FLOW] + flow) * dt
    area = circuit[L.CIR_LOAD_AREA]
    k = c[K.C_FLOW_COEFF]
    dpt = c[K.C_TRANSITION]
    crack = circuit[L.CIR_RELIEF_PRESSURE]
    gradient = circuit[L.CIR_RELIEF_GRADIENT]
    q0, _ = K.orifice_flow(area, p0, k, dpt)
    if p0 > crack:
        q0 += gradient * (p0 - crack)
    f0 = dt * q0 - volume
    # the drains grow with p, so f(p) >= cap (p - p0) + f0 above p0 and <= it below
    lo = p0 - f0 / cap if f0 > 0.0 else p0
    hi = p0 if f0 > 0.0 else p0 - f0 / cap
    p = 0.5 * (lo + hi)
    for _ in range(60):
        q, dq = K.orifice_flow(area, p, k, dpt)
        if p > crack:
            q += gradient * (p - crack)
            dq += gradient
        f = cap * (p - p0) - volume + dt * q
        if f > 0.0:
            hi = p
        else:
            lo = p
        step = f / (cap + dt * dq)
        nxt = p - step
        if not lo <= nxt <= hi:
            nxt = 0.5 * (lo + hi)
        if abs(nxt - p) <= 1e-12 * (abs(p) + 1e5) or hi - lo <= 1e-12 * (abs(p) + 1e5):
            p = nxt
            break
        p = nxt
    if c[K.C_AIR_FRACTION] > 0.0 and p < c[K.C_P_FLOOR] - c[K.C_P_ATM]:
        p = c[K.C_P_FLOOR] - c[K.C_P_ATM]
    return p


@jit(inline=True)
def _superseded(s: int, local: float, omega: float, slots: Slots, c: np.ndarray) -> bool:
    """Whether no channel can report slot s until a newer cell dies: each of its cells either
    has a newer existing cell of its kind in another slot, or is gone for good in the
    direction omega (not merely unborn).

    Parameters
    ----------
    s : int
        The slot.
    local : float
        The pair's local drive angle at the current sample, rad.
    omega : float
        Speed in force, rad/s.
    slots : Slots
        The stream's slots, read.
    c : numpy.ndarray
        The pair's model constants (``kernel.C_*``).
    """
    ints = slots.ints
    state = slots.state
    own1 = not math.isnan(state[s, S.S_P1])
    own2 = not math.isnan(state[s, S.S_P2])
    if not (own1 or own2):
        return False
    done1 = own1 or (local > c[K.C_DEATH1] if omega > 0.0 else local < c[K.C_BIRTH1])
    done2 = own2 or (local > c[K.C_DEATH2] if omega > 0.0 else local < c[K.C_BIRTH2])
    if not (done1 and done2):
        return False
    newer1 = not own1
    newer2 = not own2
    for o in range(ints.shape[0]):
        if o == s or ints[o, L.I_ACTIVE] == 0:
            continue
        if own1 and ints[o, L.I_STAMP1] > ints[s, L.I_STAMP1] and \
                not math.isnan(state[o, S.S_P1]):
            newer1 = True
        if own2 and ints[o, L.I_STAMP2] > ints[s, L.I_STAMP2] and \
                not math.isnan(state[o, S.S_P2]):
            newer2 = True
    return newer1 and newer2


@jit
def _thaw(s: int, phi: float, inputs: Inputs, model: ModelTable, tolerance: Tolerance,
          slots: Slots) -> None:
    """Bring a frozen pair up to the current sample: from where it was frozen at the mean
    speed since then (exact if the speed did not change).

    Parameters
    ----------
    s : int
        The slot.
    phi : float
        Drive angle of the current sample, rad.
    inputs : Inputs
        The port pressures in force (its speed is not used: the mean speed is).
    model : ModelTable
        The stream's model table.
    tolerance : Tolerance
        Error tolerance and longest step.
    slots : Slots
        The stream's slots and counters, updated.
    """
    ints = slots.ints
    counters = slots.counters
    st = slots.state[s]
    local = phi - ints[s, L.I_PAIR] * model.period
    mean = (local - st[L.F_FROZEN_AT]) / -st[S.S_END] if st[S.S_END] < 0.0 else 0.0
    moved = Inputs(mean, inputs.p_in, inputs.p_out)
    advance_slot(s, phi, moved, model, tolerance, slots)
    counters[L.N_FAILURES] += S.truncate_pair(pair_model_of(s, model, slots), st, local, moved,
                                              tolerance)
    ints[s, L.I_FROZEN] = 0
    if ints[s, L.I_REPLAY] == L.REPLAY_RECORDING:  # its state is cut back: not a record's
        counters[L.N_RECORD] = L.REC_NONE
    ints[s, L.I_REPLAY] = L.REPLAY_NONE


@jit(inline=True)
def _held_pressure(circuit: np.ndarray, p_out: float, block: float, dt: float,
                   tolerance: Tolerance) -> float:
    """The outlet pressure the cells see from this sample on (``stream_layout.HOLD_FAST``):
    the circuit's ``p_out`` if it is more than HOLD_FAST tolerances from the held one; at the
    end of a block of samples its mean if that is more than one tolerance from it; else the
    held one. So in steady state the cells see the mesh-period mean (the ripple of the
    outlet pressure does not cut their steps back at every sample, and the record of a
    pair's life is replayed), and in a transient they follow within HOLD_FAST tolerances.

    Parameters
    ----------
    circuit : numpy.ndarray
        The outlet circuit (``CIR_*``): the held pressure read, the block updated.
    p_out : float
        The circuit's outlet pressure at this sample, Pa gauge.
    block : float
        The mesh period this sample lies in, floor(drive angle / period).
    dt : float
        The sample interval, s.
    tolerance : Tolerance
        The stream's tolerance (``rtol``, ``p_ref``).
    """
    held = circuit[L.CIR_HELD]
    tol = tolerance.rtol * (abs(held) + tolerance.p_ref)
    out = held
    if block != circuit[L.CIR_BLOCK] or circuit[L.CIR_COUNT] * dt >= L.HOLD_BLOCK_TIME:
        if circuit[L.CIR_COUNT] > 0.0:
            mean = circuit[L.CIR_SUM] / circuit[L.CIR_COUNT]
            if abs(mean - held) > tol:
                out = mean
        circuit[L.CIR_SUM] = 0.0
        circuit[L.CIR_COUNT] = 0.0
        circuit[L.CIR_BLOCK] = block
    circuit[L.CIR_SUM] += p_out
    circuit[L.CIR_COUNT] += 1.0
    if abs(p_out - held) > L.HOLD_FAST * tol:
        out = p_out
    return out


@jit
def truncate(phi: float, inputs: Inputs, model: ModelTable, tolerance: Tolerance,
             slots: Slots) -> None:
    """Cut every pair's last step back to the current sample, with the inputs it was taken
    with: the inputs change here. The record (of the old inputs) is discarded; the pairs
    replaying it are integrated from their states.

    Parameters
    ----------
    phi : float
        Drive angle of the current sample, rad.
    inputs : Inputs
        The inputs the pairs' last steps were taken with (the old ones).
    model : ModelTable
        The stream's model table.
    tolerance : Tolerance
        Error tolerance and longest step.
    slots : Slots
        The stream's slots and counters, updated.
    """
    ints = slots.ints
    counters = slots.counters
    if counters[L.N_RECORD] != L.REC_OFF:
        counters[L.N_RECORD] = L.REC_NONE
    for s in range(ints.shape[0]):
        ints[s, L.I_REPLAY] = L.REPLAY_NONE
        if ints[s, L.I_ACTIVE] == 0:
            continue
        counters[L.N_FAILURES] += S.truncate_pair(
            pair_model_of(s, model, slots), slots.state[s],
            phi - ints[s, L.I_PAIR] * model.period, inputs, tolerance)


@jit
def advance_chunk(n: int, first: int, stream: StreamState, out: np.ndarray) -> int:
    """Produce samples first .. first + n - 1 into out; ``slots.angle[0]`` is the drive
    angle of the last sample, updated. Returns the number of samples produced (less than n
    only if a pair found no free slot: ``counters[N_FULL]`` is then set).

    Parameters
    ----------
    n : int
        Samples to produce.
    first : int
        Index of the first of them (the stream's sample count).
    stream : StreamState
        The stream (its slots updated).
    out : numpy.ndarray
        The samples (``OUT_ROWS`` x at least n: t, angle in [0, 2 pi), p1, p2, V1, V2, V,
        flow, torque, outlet_pressure), written.
    """
    timing = stream.timing
    inputs = stream.inputs
    model = stream.model
    tolerance = stream.tolerance
    slots = stream.slots
    ints = slots.ints
    state = slots.state
    counters = slots.counters
    omega = inputs.omega
    if slots.circuit[L.CIR_ORIFICE] != 0.0:  # the cells see the circuit's held pressure
        inputs = Inputs(omega, inputs.p_in, slots.circuit[L.CIR_HELD])
    period = model.period
    dt = timing.dt
    phi = slots.angle[0]
    lo, hi = span(model.consts[counters[L.N_MODEL]])  # of the pairs admitted in this chunk
    for j in range(n):
        k = first + j
        if k > 0:
            phi_end = phi + omega * dt
            # admit the pairs that enter during this interval (their entry time relative to
            # the last sample: all relative times move on together below); if a slot is
            # missing, return before any state has moved, so the caller can redo this sample
            if omega > 0.0:
                while counters[L.N_UP] * period + lo <= phi_end:
                    entry = (lo - (phi_end - counters[L.N_UP] * period)) / omega
                    s = admit(counters[L.N_UP], min(entry, 0.0) + dt, slots)
                    if s < 0:
                        return j
                    begin(s, omega, slots)
                    counters[L.N_UP] += 1
            elif omega < 0.0:
                while counters[L.N_DOWN] * period + hi >= phi_end:
                    entry = (hi - (phi_end - counters[L.N_DOWN] * period)) / omega
                    s = admit(counters[L.N_DOWN], min(entry, 0.0) + dt, slots)
                    if s < 0:
                        return j
                    begin(s, omega, slots)
                    counters[L.N_DOWN] -= 1
            for s in range(ints.shape[0]):  # move the relative times of all pairs first
                if ints[s, L.I_ACTIVE] == 1:
                    S.shift_pair(state[s], dt)
            for s in range(ints.shape[0]):
                if ints[s, L.I_ACTIVE] == 0:
                    continue
                local_end = phi_end - ints[s, L.I_PAIR] * period
                c_s = model.consts[ints[s, L.I_MODEL]]
                if ints[s, L.I_FROZEN] == 1:
                    if omega != 0.0 and not _superseded(s, local_end, omega, slots, c_s):
                        _thaw(s, phi_end, inputs, model, tolerance, slots)
                elif state[s, S.S_END] < 0.0:  # its last step ends before this sample
                    delivery = counters[L.N_DELIVERY] != 0
                    recording = ints[s, L.I_REPLAY] == L.REPLAY_RECORDING
                    if omega != 0.0 and (not delivery or (
                            recording and counters[L.N_RECORD] == L.REC_RECORDING)) and \
                            _superseded(s, local_end, omega, slots, c_s):
                        # nobody sees it from here on (at these inputs): the record is whole
                        # for what is reported, and the pairs after it replay it; without
                        # delivery the pair is frozen (so is a pair that replays it to here),
                        # with delivery (its cells count in the flow and torque) it goes on
                        # and its record with it, for the pairs replaying it
                        if counters[L.N_RECORD] == L.REC_RECORDING and recording:
                            counters[L.N_RECORD] = L.REC_DONE
                            counters[L.N_RECORD_SEEN] = counters[L.N_RECORD_ROWS]
                        if delivery:
                            record_slot(s, phi_end, inputs, model, tolerance, slots)
                        else:
                            ints[s, L.I_FROZEN] = 1
                            state[s, L.F_FROZEN_AT] = local_end + omega * state[s, S.S_END]
                            if recording:
                                ints[s, L.I_REPLAY] = L.REPLAY_NONE
                    elif ints[s, L.I_REPLAY] >= 0:
                        replay_slot(s, phi_end, inputs, model, tolerance, slots)
                    elif ints[s, L.I_REPLAY] == L.REPLAY_RECORDING:
                        record_slot(s, phi_end, inputs, model, tolerance, slots)
                    elif ints[s, L.I_REPLAY] == L.REPLAY_TAIL and omega != 0.0 and \
                            _superseded(s, local_end, omega, slots, c_s) and \
                            rejoin(s, phi_end, omega, model, slots):
                        pass  # (back on the record: its state spans this sample)
                    else:
                        advance_slot(s, phi_end, inputs, model, tolerance, slots)
                pair = ints[s, L.I_PAIR]
                lo_s, hi_s = span(c_s)
                if (omega > 0.0 and local_end > hi_s) or (omega < 0.0 and local_end < lo_s):
                    ints[s, L.I_ACTIVE] = 0
                    if ints[s, L.I_REPLAY] == L.REPLAY_RECORDING:  # gone before its end
                        counters[L.N_RECORD] = L.REC_NONE
                    if omega > 0.0:
                        counters[L.N_DOWN] = max(counters[L.N_DOWN], pair)
                    else:
                        counters[L.N_UP] = min(counters[L.N_UP], pair)
            phi = phi_end
            slots.angle[0] = phi
        out[0, j] = timing.start_time + k * dt
        out[1, j] = phi % L.TWO_PI  # as np.mod: in [0, 2 pi)
        chamber = _sample(phi, inputs, model, tolerance, slots, out, j)
        circuit = slots.circuit
        if circuit[L.CIR_ORIFICE] == 0.0:
            p_out = inputs.p_out
        else:
            flow = out[L.OUT_FLOW, j]
            p_out = circuit[L.CIR_PRESSURE]
            if k > 0:
                p_out = circuit_pressure(circuit, model.consts[counters[L.N_MODEL]], flow,
                                         dt)
            circuit[L.CIR_PRESSURE] = p_out
            circuit[L.CIR_FLOW] = flow
            held = _held_pressure(circuit, p_out, math.floor(phi / period), dt, tolerance)
            if held != circuit[L.CIR_HELD]:
                # the cells' outlet boundary moves: from this sample on, as a new input
                truncate(phi, inputs, model, tolerance, slots)
                circuit[L.CIR_HELD] = held
                inputs = Inputs(omega, inputs.p_in, held)
        out[L.OUT_FLOW + 1, j] += (p_out - inputs.p_in) * chamber
        out[L.OUT_FLOW + 2, j] = p_out
    return n


@jit
def warm_start(inputs: Inputs, model: ModelTable, tolerance: Tolerance, slots: Slots) -> bool:
    """Admit the pairs alive at the current drive angle and put their cells on the solution
    they have after entering their span at the speed ``inputs.omega`` (> 0: from the first
    birth, < 0: from the last death; 0: cells at the outlet pressure). Births are stamped in
    the order they happened. Returns False if the slots are too few.

    Parameters
    ----------
    inputs : Inputs
        The first inputs (their speed, or the model's when they are at rest).
    model : ModelTable
        The stream's model table.
    tolerance : Tolerance
        Error tolerance and longest step.
    slots : Slots
        The stream's slots and counters (empty), filled.
    """
    ints = slots.ints
    state = slots.state
    counters = slots.counters
    omega = inputs.omega
    period = model.period
    phi = slots.angle[0]
    lo, hi = span(model.consts[counters[L.N_MODEL]])
    k_lo = math.floor((phi - hi) / period) + 1
    k_hi = math.floor((phi - lo) / period)
    counters[L.N_UP] = k_hi + 1
    counters[L.N_DOWN] = k_lo - 1
    count = k_hi - k_lo + 1
    for i in range(count):
        # in the order the pairs entered: ascending k forward, descending backward
        k = k_lo + i if omega >= 0.0 else k_hi - i
        local = phi - k * period
        entry = 0.0
        if omega != 0.0:
            entry = min(((lo if omega > 0.0 else hi) - local) / omega, 0.0)
        s = admit(k, entry, slots)
        if s < 0:
            return False
        if omega != 0.0:
            advance_slot(s, phi, inputs, model, tolerance, slots)
            continue
        c = model.consts[counters[L.N_MODEL]]
        if c[K.C_BIRTH1] <= local <= c[K.C_DEATH1]:
            state[s, S.S_P1] = inputs.p_out
            ints[s, L.I_STAMP1] = counters[L.N_STAMP]
            counters[L.N_STAMP] += 1
        if c[K.C_BIRTH2] <= local <= c[K.C_DEATH2]:
            state[s, S.S_P2] = inputs.p_out
            ints[s, L.I_STAMP2] = counters[L.N_STAMP]
            counters[L.N_STAMP] += 1
    return True


@jit
def advance_rows(n: int, first: int, stream: StreamState, index: int, p_rows: np.ndarray,
                 v_rows: np.ndarray, d_rows: np.ndarray, row: int) -> int:
    """``advance_chunk`` written straight into message rows: samples first .. first + n - 1
    into rows ``row ..`` of ``p_rows``, ``v_rows`` and ``d_rows``, with t = (index + j) /
    rate for the j-th (one correctly rounded division, as ``np.arange(index, index + n) /
    rate``). The number of samples produced.

    Parameters
    ----------
    n : int
        Samples to produce.
    first : int
        Index of the first of them (the stream's sample count).
    stream : StreamState
        The stream (its slots updated, its scratch overwritten).
    index : int
        Sample index that gives the first sample's t.
    p_rows : numpy.ndarray
        Pressure rows (N x 4, ``PRESSURE_CHANNELS``), rows ``row .. row + n - 1`` written.
    v_rows : numpy.ndarray
        Volume rows (N x 5, ``VOLUME_CHANNELS``), the same rows written.
    d_rows : numpy.ndarray
        Delivery rows (N x 5, ``DELIVERY_CHANNELS``: t, angle, flow, torque,
        outlet_pressure), the same rows written.
    row : int
        The first row written.
    """
    out = stream.scratch
    rate = stream.timing.rate
    count = advance_chunk(n, first, stream, out)
    for j in range(count):
        i = row + j
        t = (index + j) / rate
        p_rows[i, 0] = t
        v_rows[i, 0] = t
        d_rows[i, 0] = t
        p_rows[i, 1] = out[1, j]
        v_rows[i, 1] = out[1, j]
        d_rows[i, 1] = out[1, j]
        p_rows[i, 2] = out[2, j]
        p_rows[i, 3] = out[3, j]
        v_rows[i, 2] = out[4, j]
        v_rows[i, 3] = out[5, j]
        v_rows[i, 4] = out[6, j]
        d_rows[i, 2] = out[L.OUT_FLOW, j]
        d_rows[i, 3] = out[L.OUT_FLOW + 1, j]
        d_rows[i, 4] = out[L.OUT_FLOW + 2, j]
    return count


#: The compiled kernel of ``PressureStream.advance_rows``, for loops compiled elsewhere
#: (their stream argument from ``PressureStream.hand_over``).
rows_kernel = advance_rows
