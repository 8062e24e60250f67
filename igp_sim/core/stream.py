"""Incremental, real-time integration of the trapped-oil pressures on a fixed sample grid.

The pump's cells come in tooth pairs ("generations"): pair k is pair 0 turned by k mesh periods
(2 pi/z1), so its local drive angle is phi - 2 pi k/z1. Each pair's V1 and V2 live longer than a
mesh period, so two pairs can be alive at once. The stream reports, for each channel, the most
recently born cell of that kind (the one a transducer would see entering the mesh zone).

Sample k lies at ``start_time + k / sample_rate`` exactly (never accumulated). Sample 0 is the
initial state; ``advance(n, ...)`` integrates the n intervals that end at the next n samples
with the inputs given, so a new speed acts from the interval after the last sample already
produced.

Turning forward (speed > 0), pairs enter at the bottom of their span (first birth) and cells
are born at the outlet pressure; turning backward, pairs enter from the top of their span (last
death) and cells are born at the inlet pressure. A model set with ``set_model`` applies to the
pairs that enter after the call (from the next cell birth on). Cells already alive at the start
are put on the solution they would have at the first speed (warm start).

"Most recently born" is the order in which cells came into existence (birth stamps): turning
forward the highest pair, backward the lowest, and across a reversal the older cells again once
the newer ones are gone. V is V1 + V2 of the most recently admitted pair in which both exist.

The whole chunk (all samples x active pairs x steps, births, deaths and the output) runs in one
compiled function, ``_advance_chunk``, over small arrays: the active pairs sit in a ring of
slots, the models they were admitted with in a table of model rows. The stepping scheme itself
is ``stepping.advance_pair``; its steps are free of the sample grid and a pair's last step may
reach past the last sample (cut back if the inputs change), so at constant inputs the samples
do not depend on how they are grouped into ``advance`` calls.

A pair none of whose cells can be reported (each has a newer cell of its kind) is frozen: it is
not integrated until one of its cells is the newest again (after a reversal), when it is
brought up to date at the mean speed since it was frozen (exact at constant speed). Turning
forward this happens at the end of every pair's life (once the next pair's V2 is born), so it
saves the work on cells nobody sees.

Replay. Every pair enters its span at the same local drive angle in the same state, and its
steps are free of the sample grid, so at constant inputs every pair admitted with the same
model takes the same steps in its local angle. The first pair admitted after the inputs (or
the model) last changed is recorded (``_record_slot``: each state change, its end as a local
angle, with the births and failures in it) until it is frozen or ends; the pairs admitted
after that with its model replay the record (``_replay_slot``: the next recorded states,
their ends turned back into relative times) instead of solving. Their states are ordinary
integrator states, so a change of the inputs (``_truncate``) simply cuts them back and
integrates them on, and discards the record; so does thawing a frozen pair. A new model
(``set_model``) discards it for the pairs that enter later. A replayed sample equals the
integrated one to rounding (``PressureStream(replay=False)`` integrates every pair).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from igp_sim.core import kernel as K
from igp_sim.core import stepping as S
from igp_sim.core.jit import jit
from igp_sim.core.pressure import PressureModel
from igp_sim.parameters import ModelParameters

PRESSURE_CHANNELS = ('t', 'angle', 'p1', 'p2')
VOLUME_CHANNELS = ('t', 'angle', 'V1', 'V2', 'V')

#: Local error tolerance of a step, relative to |p| + ``P_SCALE`` of the cell.
RTOL = 4e-3
#: Largest drive-angle step of the integrator, rad.
MAX_STEP_ANGLE = 0.05
TWO_PI = 2.0 * math.pi
#: Pressure scale of the error tolerance, Pa: a cell's local error per step is at most
#: RTOL (|p| + P_SCALE), 4 kPa near 0 and 0.4 % of a high pressure. It is the cell's own, not
#: the ports': scaled by the outlet pressure, a cell on the inlet at 0.2 MPa was allowed 40 kPa
#: (20 % of its pressure) and wandered 7 kPa at rest.
P_SCALE = 1e6
#: Speeds below this (rad/s) are taken as 0: the pump would turn less than 1e-80 rad in
#: the age of the universe, and the integrator divides by the speed.
REST_SPEED = 1e-100

# --- layout of a slot's integer row ------------------------------------------------------------
I_ACTIVE = 0  # 1 while the slot holds a pair
I_PAIR = 1  # the pair's index k
I_MODEL = 2  # its model row
I_ORDER = 3  # admission order (larger = admitted later)
I_STAMP1 = 4  # birth order of its V1 (-1: not born)
I_STAMP2 = 5  # birth order of its V2
I_FROZEN = 6  # 1 while the pair is not integrated (every cell of it has a newer one)
I_REPLAY = 7  # how the pair moves on: REPLAY_NONE, REPLAY_RECORDING or the next record row
I_SIZE = 8

#: I_REPLAY of a pair that is integrated (not replaying the record).
REPLAY_NONE = -1
#: I_REPLAY of the pair whose steps are being recorded (it is integrated too).
REPLAY_RECORDING = -2

#: Column of a slot's float row (after the stepping state) with the local drive angle at
#: which the pair was frozen, rad.
F_FROZEN_AT = S.S_SIZE
F_SIZE = S.S_SIZE + 1

# --- layout of a row of the record (one state change of the recorded pair) --------------------
# columns 0 .. S_SIZE - 1: the state after it, but S_END is a local drive angle (rad) and
# S_START is not used (a state change starts where the one before it ended)
R_BIRTHS = S.S_SIZE  # births bits of the change (``advance_pair``)
R_FAILURES = S.S_SIZE + 1  # steps accepted without Newton convergence in it
R_SIZE = S.S_SIZE + 2
#: Rows of the record at first (it grows when a pair's life takes more).
RECORD_ROWS = 1024

# --- layout of the stream's counters -----------------------------------------------------------
N_UP = 0  # next pair to admit turning forward
N_DOWN = 1  # next pair to admit turning backward
N_STAMP = 2  # next birth / admission stamp
N_FAILURES = 3  # steps accepted without Newton convergence
N_MODEL = 4  # model row of pairs admitted from now on
N_FULL = 5  # set if a pair found no free slot (the slots are resized and the chunk redone)
N_RECORD = 6  # the record: REC_NONE, REC_RECORDING or REC_DONE
N_RECORD_ROWS = 7  # rows of the record written
N_RECORD_MODEL = 8  # model row of the recorded pair
N_RECORD_GROW = 9  # set if the record ran out of rows (it is made longer, and redone)
N_SIZE = 10

#: N_RECORD: no record (the next pair admitted at a nonzero speed is recorded)
REC_NONE = 0
#: N_RECORD: a pair's life is being recorded
REC_RECORDING = 1
#: N_RECORD: a whole life is recorded: pairs admitted with its model replay it
REC_DONE = 2
#: N_RECORD: every pair is integrated (``PressureStream(replay=False)``)
REC_OFF = 3


@dataclasses.dataclass
class StreamChunk:
    """N consecutive samples. Units: t s, angle rad (drive angle wrapped to [0, 2 pi)),
    p1/p2 Pa gauge, V1/V2/V m^3. NaN where the cell does not exist at that sample.
    """

    t: np.ndarray
    angle: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    V1: np.ndarray
    V2: np.ndarray
    V: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    def pressure_rows(self) -> np.ndarray:
        """N x 4 array in ``PRESSURE_CHANNELS`` order."""
        return np.column_stack([self.t, self.angle, self.p1, self.p2])

    def volume_rows(self) -> np.ndarray:
        """N x 5 array in ``VOLUME_CHANNELS`` order."""
        return np.column_stack([self.t, self.angle, self.V1, self.V2, self.V])


# --- compiled orchestration ----------------------------------------------------------------------
@jit(inline=True)
def _span(c: np.ndarray) -> tuple[float, float]:
    """First birth and last death of a model's cells, rad."""
    return (min(c[K.C_BIRTH1], c[K.C_BIRTH2]), max(c[K.C_DEATH1], c[K.C_DEATH2]))


@jit
def _admit(k: int, entry: float, ints: np.ndarray, state: np.ndarray,
           counters: np.ndarray) -> int:
    """Put pair k (model ``counters[N_MODEL]``, no cells yet) in a free slot, its state at
    relative time ``entry`` (s, <= 0: when it entered its span); -1 if no slot is free.
    """
    for s in range(ints.shape[0]):
        if ints[s, I_ACTIVE] == 0:
            ints[s, I_ACTIVE] = 1
            ints[s, I_PAIR] = k
            ints[s, I_MODEL] = counters[N_MODEL]
            ints[s, I_ORDER] = counters[N_STAMP]
            ints[s, I_STAMP1] = -1
            ints[s, I_STAMP2] = -1
            ints[s, I_FROZEN] = 0
            ints[s, I_REPLAY] = REPLAY_NONE
            counters[N_STAMP] += 1
            st = state[s]
            st[:] = 0.0
            st[S.S_P1] = st[S.S_P2] = st[S.S_Q1] = st[S.S_Q2] = math.nan
            st[S.S_START] = st[S.S_END] = entry
            return s
    counters[N_FULL] = 1
    return -1


@jit
def _advance_slot(s: int, phi: float, omega: float, p_in: float, p_out: float, period: float,
                  ints: np.ndarray, state: np.ndarray, counters: np.ndarray,
                  consts: np.ndarray, tables: np.ndarray, lengths: np.ndarray,
                  kinks: np.ndarray, rtol: float, p_ref: float, max_step_angle: float) -> None:
    """Step the pair in slot s up to the current sample (drive angle phi); stamp its births."""
    m = ints[s, I_MODEL]
    n1 = lengths[m, 0]
    n2 = lengths[m, 1]
    never = s < 0  # False, as a run-time bool (see stepping.advance_pair)
    births, failures = S.advance_pair(
        consts[m], tables[m, 0, :n1], tables[m, 1, :n1], tables[m, 2, :n2],
        tables[m, 3, :n2], kinks[m, :lengths[m, 2]], state[s],
        phi - ints[s, I_PAIR] * period, omega, p_in, p_out, rtol, p_ref, max_step_angle,
        never, never)
    _stamp(s, births, ints, counters)
    counters[N_FAILURES] += failures


@jit(inline=True)
def _stamp(s: int, births: int, ints: np.ndarray, counters: np.ndarray) -> None:
    """Stamp the births (``advance_pair``'s bits) of the pair in slot s, V1 before V2."""
    if births & 1:
        ints[s, I_STAMP1] = counters[N_STAMP]
        counters[N_STAMP] += 1
    if births & 2:
        ints[s, I_STAMP2] = counters[N_STAMP]
        counters[N_STAMP] += 1


@jit(inline=True)
def _begin(s: int, omega: float, ints: np.ndarray, counters: np.ndarray) -> None:
    """How the pair just admitted to slot s (at speed omega != 0) moves on: it replays the
    record if a whole life is recorded with its model (at these inputs: any change of them
    discards the record), else it is recorded if no pair is, else it is integrated.
    """
    record = counters[N_RECORD]
    if record == REC_DONE and counters[N_RECORD_MODEL] == ints[s, I_MODEL]:
        ints[s, I_REPLAY] = 0
    elif (record == REC_NONE or record == REC_DONE) and omega != 0.0:
        # a new record overwrites the old one: its replaying pairs are integrated from here
        for o in range(ints.shape[0]):
            ints[o, I_REPLAY] = REPLAY_NONE
        ints[s, I_REPLAY] = REPLAY_RECORDING
        counters[N_RECORD] = REC_RECORDING
        counters[N_RECORD_ROWS] = 0
        counters[N_RECORD_MODEL] = ints[s, I_MODEL]


@jit
def _record_slot(s: int, phi: float, omega: float, p_in: float, p_out: float, period: float,
                 ints: np.ndarray, state: np.ndarray, counters: np.ndarray,
                 consts: np.ndarray, tables: np.ndarray, lengths: np.ndarray,
                 kinks: np.ndarray, rtol: float, p_ref: float, max_step_angle: float,
                 record: np.ndarray) -> None:
    """``_advance_slot`` for the recorded pair: one state change at a time (``advance_pair``
    with ``single``), each written to the record with its end as a local drive angle, until
    its end (``stepping.FINAL``) or its freezing (``_advance_chunk``) completes the record.
    """
    m = ints[s, I_MODEL]
    n1 = lengths[m, 0]
    n2 = lengths[m, 1]
    st = state[s]
    local = phi - ints[s, I_PAIR] * period
    births = 0
    never = s < 0  # run-time bools (see stepping.advance_pair)
    always = s >= 0
    while st[S.S_END] < 0.0:
        b, failures = S.advance_pair(
            consts[m], tables[m, 0, :n1], tables[m, 1, :n1], tables[m, 2, :n2],
            tables[m, 3, :n2], kinks[m, :lengths[m, 2]], st, local, omega, p_in, p_out,
            rtol, p_ref, max_step_angle, never, always)
        births |= b
        counters[N_FAILURES] += failures
        if ints[s, I_REPLAY] != REPLAY_RECORDING:
            continue
        if counters[N_RECORD] != REC_RECORDING:  # discarded (a new model): integrate on
            ints[s, I_REPLAY] = REPLAY_NONE
            continue
        if b & S.FINAL:
            counters[N_RECORD] = REC_DONE
            ints[s, I_REPLAY] = REPLAY_NONE
            continue
        row = counters[N_RECORD_ROWS]
        if row >= record.shape[0]:  # too short: the caller makes it longer, a pair redoes it
            counters[N_RECORD_GROW] = 1
            counters[N_RECORD] = REC_NONE
            ints[s, I_REPLAY] = REPLAY_NONE
            continue
        r = record[row]
        for i in range(S.S_SIZE):
            r[i] = st[i]
        r[S.S_END] = local + omega * st[S.S_END]
        r[R_BIRTHS] = b & 3
        r[R_FAILURES] = failures
        counters[N_RECORD_ROWS] = row + 1
    _stamp(s, births, ints, counters)


@jit
def _replay_slot(s: int, phi: float, omega: float, p_in: float, p_out: float, period: float,
                 ints: np.ndarray, state: np.ndarray, counters: np.ndarray,
                 consts: np.ndarray, tables: np.ndarray, lengths: np.ndarray,
                 kinks: np.ndarray, rtol: float, p_ref: float, max_step_angle: float,
                 record: np.ndarray) -> None:
    """``_advance_slot`` for a pair that replays the record: the next recorded state changes
    until its last step ends at or after the current sample (their ends turned from local
    drive angles back into relative times, each starting where the last one ended); at the
    end of the record (the pair's end) it is integrated.
    """
    st = state[s]
    local = phi - ints[s, I_PAIR] * period
    row = ints[s, I_REPLAY]
    rows = counters[N_RECORD_ROWS]
    births = 0
    while st[S.S_END] < 0.0 and row < rows:
        r = record[row]
        start = st[S.S_END]
        for i in range(S.S_SIZE):
            st[i] = r[i]
        st[S.S_START] = start
        st[S.S_END] = (r[S.S_END] - local) / omega
        births |= int(r[R_BIRTHS])
        counters[N_FAILURES] += int(r[R_FAILURES])
        row += 1
    ints[s, I_REPLAY] = row
    _stamp(s, births, ints, counters)
    if st[S.S_END] < 0.0:
        ints[s, I_REPLAY] = REPLAY_NONE
        _advance_slot(s, phi, omega, p_in, p_out, period, ints, state, counters, consts,
                      tables, lengths, kinks, rtol, p_ref, max_step_angle)


@jit
def _layer_sample(s: int, local: float, omega: float, p_in: float, p_out: float,
                  ints: np.ndarray, state: np.ndarray, consts: np.ndarray,
                  tables: np.ndarray, lengths: np.ndarray, rtol: float, p_ref: float
                  ) -> tuple[float, float]:
    """(p1, p2) of the pair in slot s (local drive angle ``local``) at the current sample,
    which lies inside its last step, a layer step: ``stepping.layer_sample`` (the cubic or
    linear interpolant, ``sample_pair``, if its solve does not converge).
    """
    m = ints[s, I_MODEL]
    n1 = lengths[m, 0]
    n2 = lengths[m, 1]
    q1, q2, ok = S.layer_sample(consts[m], tables[m, 0, :n1], tables[m, 1, :n1],
                                tables[m, 2, :n2], tables[m, 3, :n2], state[s], local, omega,
                                p_in, p_out, rtol, p_ref)
    if ok:
        return q1, q2
    return S.sample_pair(state[s])


@jit(inline=True)
def _sample(phi: float, omega: float, p_in: float, p_out: float, period: float,
            ints: np.ndarray, state: np.ndarray, consts: np.ndarray, tables: np.ndarray,
            lengths: np.ndarray, rtol: float, p_ref: float, out: np.ndarray, j: int) -> None:
    """Write p1, p2, V1, V2, V of sample j (rows 2..6 of out) from the active pairs.

    Each channel comes from the most recently born existing cell of its kind, V from the most
    recently admitted pair where both cells exist. A pair's pressures come from its last step
    (``stepping.sample_pair``), or, inside a layer step (a birth or a switch of flow paths,
    taken free of the sample grid), from a backward Euler step to the sample
    (``_layer_sample``).
    """
    best1 = -1
    best2 = -1
    best = -1
    p1 = p2 = v1 = v2 = v = math.nan
    for s in range(ints.shape[0]):
        if ints[s, I_ACTIVE] == 0:
            continue
        c = consts[ints[s, I_MODEL]]
        local = phi - ints[s, I_PAIR] * period
        width = c[K.C_FACE_WIDTH]
        a1 = math.nan
        a2 = math.nan
        q1 = q2 = math.nan  # a frozen pair has a newer cell of each kind: never reported
        if ints[s, I_FROZEN] == 0:
            st = state[s]
            if st[S.S_KIND] == S.KIND_LINEAR and st[S.S_START] < 0.0 < st[S.S_END] and \
                    omega != 0.0:
                q1, q2 = _layer_sample(s, local, omega, p_in, p_out, ints, state, consts,
                                       tables, lengths, rtol, p_ref)
            else:
                q1, q2 = S.sample_pair(st)
        if c[K.C_BIRTH1] <= local <= c[K.C_DEATH1]:
            a1 = (c[K.C_A1] + local * (c[K.C_A1 + 1] + local * c[K.C_A1 + 2])) * width
            if ints[s, I_STAMP1] > best1 and not math.isnan(q1):
                best1 = ints[s, I_STAMP1]
                p1 = q1
                v1 = a1
        if c[K.C_BIRTH2] <= local <= c[K.C_DEATH2]:
            a2 = (c[K.C_A2] + local * (c[K.C_A2 + 1] + local * c[K.C_A2 + 2])) * width
            if ints[s, I_STAMP2] > best2 and not math.isnan(q2):
                best2 = ints[s, I_STAMP2]
                p2 = q2
                v2 = a2
        if not (math.isnan(a1) or math.isnan(a2)) and ints[s, I_ORDER] > best:
            best = ints[s, I_ORDER]
            v = a1 + a2
    out[2, j] = p1
    out[3, j] = p2
    out[4, j] = v1
    out[5, j] = v2
    out[6, j] = v


@jit(inline=True)
def _superseded(s: int, local: float, omega: float, ints: np.ndarray, state: np.ndarray,
                c: np.ndarray) -> bool:
    """Whether no channel can report slot s (local drive angle ``local``, model constants c)
    until a newer cell dies: each of its cells either has a newer existing cell of its kind
    in another slot, or is gone for good in the direction omega (not merely unborn).
    """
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
        if o == s or ints[o, I_ACTIVE] == 0:
            continue
        if own1 and ints[o, I_STAMP1] > ints[s, I_STAMP1] and not math.isnan(state[o, S.S_P1]):
            newer1 = True
        if own2 and ints[o, I_STAMP2] > ints[s, I_STAMP2] and not math.isnan(state[o, S.S_P2]):
            newer2 = True
    return newer1 and newer2


@jit
def _thaw(s: int, phi: float, p_in: float, p_out: float, period: float, ints: np.ndarray,
          state: np.ndarray, counters: np.ndarray, consts: np.ndarray, tables: np.ndarray,
          lengths: np.ndarray, kinks: np.ndarray, rtol: float, p_ref: float,
          max_step_angle: float) -> None:
    """Bring a frozen pair up to the current sample (drive angle phi): from where it was
    frozen at the mean speed since then (exact if the speed did not change).
    """
    st = state[s]
    local = phi - ints[s, I_PAIR] * period
    mean = (local - st[F_FROZEN_AT]) / -st[S.S_END] if st[S.S_END] < 0.0 else 0.0
    _advance_slot(s, phi, mean, p_in, p_out, period, ints, state, counters, consts, tables,
                  lengths, kinks, rtol, p_ref, max_step_angle)
    m = ints[s, I_MODEL]
    n1 = lengths[m, 0]
    n2 = lengths[m, 1]
    counters[N_FAILURES] += S.truncate_pair(
        consts[m], tables[m, 0, :n1], tables[m, 1, :n1], tables[m, 2, :n2],
        tables[m, 3, :n2], kinks[m, :lengths[m, 2]], st, local, mean, p_in, p_out, rtol,
        p_ref, max_step_angle)
    ints[s, I_FROZEN] = 0
    if ints[s, I_REPLAY] == REPLAY_RECORDING:  # its state is cut back: not a record's
        counters[N_RECORD] = REC_NONE
    ints[s, I_REPLAY] = REPLAY_NONE


@jit
def _truncate(phi: float, omega: float, p_in: float, p_out: float, period: float,
              ints: np.ndarray, state: np.ndarray, counters: np.ndarray, consts: np.ndarray,
              tables: np.ndarray, lengths: np.ndarray, kinks: np.ndarray, rtol: float,
              p_ref: float, max_step_angle: float) -> None:
    """Cut every pair's last step back to the current sample (drive angle phi), with the
    inputs it was taken with: the inputs change here. The record (of the old inputs) is
    discarded; the pairs replaying it are integrated from their states.
    """
    if counters[N_RECORD] != REC_OFF:
        counters[N_RECORD] = REC_NONE
    for s in range(ints.shape[0]):
        ints[s, I_REPLAY] = REPLAY_NONE
        if ints[s, I_ACTIVE] == 0:
            continue
        m = ints[s, I_MODEL]
        n1 = lengths[m, 0]
        n2 = lengths[m, 1]
        counters[N_FAILURES] += S.truncate_pair(
            consts[m], tables[m, 0, :n1], tables[m, 1, :n1], tables[m, 2, :n2],
            tables[m, 3, :n2], kinks[m, :lengths[m, 2]], state[s],
            phi - ints[s, I_PAIR] * period, omega, p_in, p_out, rtol, p_ref, max_step_angle)


@jit
def _advance_chunk(n: int, first: int, start_time: float, dt: float, omega: float,
                   p_in: float, p_out: float, period: float, angle: np.ndarray,
                   ints: np.ndarray, state: np.ndarray, counters: np.ndarray,
                   consts: np.ndarray, tables: np.ndarray, lengths: np.ndarray,
                   kinks: np.ndarray, rtol: float, p_ref: float, max_step_angle: float,
                   record: np.ndarray, out: np.ndarray) -> int:
    """Produce samples first .. first + n - 1 into out (7 x n: t, angle in [0, 2 pi), p1,
    p2, V1, V2, V). angle[0] is the drive angle of the last sample (rad), updated.

    Returns the number of samples produced (less than n only if a pair found no free slot).
    """
    phi = angle[0]
    lo, hi = _span(consts[counters[N_MODEL]])  # of the pairs admitted in this chunk
    for j in range(n):
        k = first + j
        if k > 0:
            phi_end = phi + omega * dt
            # admit the pairs that enter during this interval (their entry time relative to
            # the last sample: all relative times move on together below); if a slot is
            # missing, return before any state has moved, so the caller can redo this sample
            if omega > 0.0:
                while counters[N_UP] * period + lo <= phi_end:
                    entry = (lo - (phi_end - counters[N_UP] * period)) / omega
                    s = _admit(counters[N_UP], min(entry, 0.0) + dt, ints, state, counters)
                    if s < 0:
                        return j
                    _begin(s, omega, ints, counters)
                    counters[N_UP] += 1
            elif omega < 0.0:
                while counters[N_DOWN] * period + hi >= phi_end:
                    entry = (hi - (phi_end - counters[N_DOWN] * period)) / omega
                    s = _admit(counters[N_DOWN], min(entry, 0.0) + dt, ints, state,
                               counters)
                    if s < 0:
                        return j
                    _begin(s, omega, ints, counters)
                    counters[N_DOWN] -= 1
            for s in range(ints.shape[0]):  # move the relative times of all pairs first
                if ints[s, I_ACTIVE] == 1:
                    S.shift_pair(state[s], dt)
            for s in range(ints.shape[0]):
                if ints[s, I_ACTIVE] == 0:
                    continue
                local_end = phi_end - ints[s, I_PAIR] * period
                c_s = consts[ints[s, I_MODEL]]
                if ints[s, I_FROZEN] == 1:
                    if omega != 0.0 and not _superseded(s, local_end, omega, ints, state, c_s):
                        _thaw(s, phi_end, p_in, p_out, period, ints, state, counters, consts,
                              tables, lengths, kinks, rtol, p_ref, max_step_angle)
                elif state[s, S.S_END] < 0.0:  # its last step ends before this sample
                    if omega != 0.0 and _superseded(s, local_end, omega, ints, state, c_s):
                        ints[s, I_FROZEN] = 1
                        state[s, F_FROZEN_AT] = local_end + omega * state[s, S.S_END]
                        if ints[s, I_REPLAY] == REPLAY_RECORDING:
                            # nobody sees it from here on (at these inputs): the record is
                            # whole (a pair that replays it to here is frozen here too)
                            ints[s, I_REPLAY] = REPLAY_NONE
                            if counters[N_RECORD] == REC_RECORDING:
                                counters[N_RECORD] = REC_DONE
                    elif ints[s, I_REPLAY] >= 0:
                        _replay_slot(s, phi_end, omega, p_in, p_out, period, ints, state,
                                     counters, consts, tables, lengths, kinks, rtol, p_ref,
                                     max_step_angle, record)
                    elif ints[s, I_REPLAY] == REPLAY_RECORDING:
                        _record_slot(s, phi_end, omega, p_in, p_out, period, ints, state,
                                     counters, consts, tables, lengths, kinks, rtol, p_ref,
                                     max_step_angle, record)
                    else:
                        _advance_slot(s, phi_end, omega, p_in, p_out, period, ints, state,
                                      counters, consts, tables, lengths, kinks, rtol, p_ref,
                                      max_step_angle)
                pair = ints[s, I_PAIR]
                lo_s, hi_s = _span(c_s)
                if (omega > 0.0 and local_end > hi_s) or (omega < 0.0 and local_end < lo_s):
                    ints[s, I_ACTIVE] = 0
                    if ints[s, I_REPLAY] == REPLAY_RECORDING:  # gone before its end (frozen)
                        counters[N_RECORD] = REC_NONE
                    if omega > 0.0:
                        counters[N_DOWN] = max(counters[N_DOWN], pair)
                    else:
                        counters[N_UP] = min(counters[N_UP], pair)
            phi = phi_end
            angle[0] = phi
        out[0, j] = start_time + k * dt
        out[1, j] = phi % TWO_PI  # as np.mod: in [0, 2 pi)
        _sample(phi, omega, p_in, p_out, period, ints, state, consts, tables, lengths, rtol,
                p_ref, out, j)
    return n


@jit
def _warm_start(phi: float, omega: float, p_in: float, p_out: float, period: float,
                ints: np.ndarray, state: np.ndarray, counters: np.ndarray,
                consts: np.ndarray, tables: np.ndarray, lengths: np.ndarray,
                kinks: np.ndarray, rtol: float, p_ref: float, max_step_angle: float) -> bool:
    """Admit the pairs alive at drive angle phi and put their cells on the solution they have
    after entering their span at speed omega (> 0: from the first birth, < 0: from the last
    death; 0: cells at the outlet pressure). Births are stamped in the order they happened.

    Returns False if the slots are too few.
    """
    lo, hi = _span(consts[counters[N_MODEL]])
    k_lo = math.floor((phi - hi) / period) + 1
    k_hi = math.floor((phi - lo) / period)
    counters[N_UP] = k_hi + 1
    counters[N_DOWN] = k_lo - 1
    count = k_hi - k_lo + 1
    for i in range(count):
        # in the order the pairs entered: ascending k forward, descending backward
        k = k_lo + i if omega >= 0.0 else k_hi - i
        local = phi - k * period
        entry = 0.0
        if omega != 0.0:
            entry = min(((lo if omega > 0.0 else hi) - local) / omega, 0.0)
        s = _admit(k, entry, ints, state, counters)
        if s < 0:
            return False
        if omega != 0.0:
            _advance_slot(s, phi, omega, p_in, p_out, period, ints, state, counters, consts,
                          tables, lengths, kinks, rtol, p_ref, max_step_angle)
            continue
        c = consts[counters[N_MODEL]]
        if c[K.C_BIRTH1] <= local <= c[K.C_DEATH1]:
            state[s, S.S_P1] = p_out
            ints[s, I_STAMP1] = counters[N_STAMP]
            counters[N_STAMP] += 1
        if c[K.C_BIRTH2] <= local <= c[K.C_DEATH2]:
            state[s, S.S_P2] = p_out
            ints[s, I_STAMP2] = counters[N_STAMP]
            counters[N_STAMP] += 1
    return True


@jit
def _advance_rows(n: int, first: int, start_time: float, dt: float, omega: float,
                  p_in: float, p_out: float, period: float, angle: np.ndarray,
                  ints: np.ndarray, state: np.ndarray, counters: np.ndarray,
                  consts: np.ndarray, tables: np.ndarray, lengths: np.ndarray,
                  kinks: np.ndarray, rtol: float, p_ref: float, max_step_angle: float,
                  record: np.ndarray, out: np.ndarray, index: int, rate: float,
                  p_rows: np.ndarray,
                  v_rows: np.ndarray, row: int) -> int:
    """``_advance_chunk`` written straight into message rows: samples first .. first + n - 1
    into rows ``row ..`` of ``p_rows`` (N x 4, PRESSURE_CHANNELS) and ``v_rows`` (N x 5,
    VOLUME_CHANNELS), with t = (index + j) / rate for the j-th (one correctly rounded
    division, as ``np.arange(index, index + n) / rate``); ``out`` (7 x at least n) is scratch.
    The number of samples produced.
    """
    count = _advance_chunk(n, first, start_time, dt, omega, p_in, p_out, period, angle, ints,
                           state, counters, consts, tables, lengths, kinks, rtol, p_ref,
                           max_step_angle, record, out)
    for j in range(count):
        i = row + j
        t = (index + j) / rate
        p_rows[i, 0] = t
        v_rows[i, 0] = t
        p_rows[i, 1] = out[1, j]
        v_rows[i, 1] = out[1, j]
        p_rows[i, 2] = out[2, j]
        p_rows[i, 3] = out[3, j]
        v_rows[i, 2] = out[4, j]
        v_rows[i, 3] = out[5, j]
        v_rows[i, 4] = out[6, j]
    return count


#: The compiled kernel of ``advance_rows``, for loops compiled elsewhere (see
#: ``PressureStream.rows_kernel_arguments``).
rows_kernel = _advance_rows


class PressureStream:
    """Advance the pump from sample to sample at piecewise-constant speed and port pressures.

    ``replay=False`` integrates every tooth pair (no record, see the module docstring): the
    same samples to rounding, at several times the cost at constant inputs.
    """

    def __init__(self, params: ModelParameters | PressureModel, sample_rate: float,
                 start_time: float = 0.0, start_angle: float = 0.0,
                 variant: str = 'consistent', replay: bool = True) -> None:
        if not (math.isfinite(sample_rate) and sample_rate > 0):
            raise ValueError(f'sample_rate must be a positive finite number, got {sample_rate!r}')
        model = params if isinstance(params, PressureModel) else \
            PressureModel.build(params, variant)
        self._model = model
        self.sample_rate = float(sample_rate)
        self.start_time = float(start_time)
        self.samples_produced = 0
        self._failures_reported = 0
        self._period = model.geometry.mesh_period
        self._angle = np.array([float(start_angle)])  # unwrapped drive angle, rad
        self._counters = np.zeros(N_SIZE, dtype=np.int64)
        self._rows: list[PressureModel | None] = []
        self._consts = np.zeros((0, K.C_SIZE))
        self._tables = np.zeros((0, 4, 0))
        self._lengths = np.zeros((0, 3), dtype=np.int64)  # table, table, kink counts
        self._kinks = np.zeros((0, 0))
        self._ints = np.zeros((0, I_SIZE), dtype=np.int64)
        self._state = np.zeros((0, F_SIZE))
        self._counters[N_MODEL] = self._store(model)
        self._fit_slots()
        self._warm = False
        self._inputs: tuple[float, float, float] | None = None
        self._given: tuple | None = None  # arguments of the inputs in force (_inputs_for)
        self._in_force = (0.0, 0.0, 0.0, P_SCALE)
        self._scratch = np.empty((7, 0))  # advance_rows' samples before they go into rows
        self._record = np.zeros((RECORD_ROWS, R_SIZE))  # a pair's life (see _record_slot)
        if not replay:
            self._counters[N_RECORD] = REC_OFF

    # --- state ---------------------------------------------------------------------------------
    @property
    def params(self) -> ModelParameters:
        """Parameters of the model that new tooth pairs are born with."""
        return self._model.params

    @property
    def model(self) -> PressureModel:
        """The model that new tooth pairs are born with."""
        return self._model

    @property
    def failures(self) -> int:
        """Steps accepted without Newton convergence since the start (normally 0: such a step
        is retried shorter; only one that fails at the shortest step, MIN_STEP_TIME, is kept).
        """
        return int(self._counters[N_FAILURES])

    @property
    def status(self) -> str:
        """'ok', or how many steps were accepted without Newton convergence since the last
        read of ``status`` (so a status polled once a second reflects that second and
        recovers); the lifetime count is ``failures``.
        """
        total = self.failures
        recent = total - self._failures_reported
        self._failures_reported = total
        if recent == 0:
            return 'ok'
        return (f'Newton did not converge in {recent} steps since the last status read '
                f'({total} since the start)')

    @property
    def next_time(self) -> float:
        """Simulation time of the next sample to be produced, s."""
        return self.start_time + self.samples_produced / self.sample_rate

    @property
    def angle(self) -> float:
        """Drive angle of the last sample, rad (unwrapped)."""
        return float(self._angle[0])

    def set_parameters(self, params: ModelParameters) -> None:
        """Build a model for ``params``; new tooth pairs (next cell birth on) use it."""
        self.set_model(self._model.with_parameters(params))

    def set_model(self, model: PressureModel) -> None:
        """Use a pre-built model from the next cell birth on (teeth_pinion must not change)."""
        if not math.isclose(model.geometry.mesh_period, self._period, rel_tol=1e-12):
            raise ValueError('teeth_pinion cannot change while the stream runs')
        self._counters[N_MODEL] = self._store(model)
        if self._counters[N_RECORD] != REC_OFF:
            self._counters[N_RECORD] = REC_NONE  # the next pair admitted is recorded anew
        self._model = model
        self._fit_slots()

    # --- model rows and slots ------------------------------------------------------------------
    def _store(self, model: PressureModel) -> int:
        """The model row holding ``model``: an existing one, a free one, or a new one."""
        used = {int(m) for a, m in zip(self._ints[:, I_ACTIVE], self._ints[:, I_MODEL]) if a}
        if self._rows:
            used.add(int(self._counters[N_MODEL]))
        for row, held in enumerate(self._rows):
            if held is model:
                return row
        free = [row for row in range(len(self._rows)) if row not in used]
        if free:
            row = free[0]
        else:
            row = len(self._rows)
            self._rows.append(None)
            self._consts = np.vstack([self._consts, np.zeros((1, K.C_SIZE))])
            self._lengths = np.vstack([self._lengths, np.zeros((1, 3), dtype=np.int64)])
            self._kinks = np.vstack([self._kinks, np.zeros((1, self._kinks.shape[1]))])
            self._tables = np.concatenate(
                [self._tables, np.zeros((1,) + self._tables.shape[1:])], axis=0)
        length = max(len(t) for t in model.tables)
        if length > self._tables.shape[2]:
            grown = np.zeros(self._tables.shape[:2] + (length,))
            grown[:, :, :self._tables.shape[2]] = self._tables
            self._tables = grown
        self._rows[row] = model
        self._consts[row] = model.constants
        self._tables[row] = 0.0
        for j, table in enumerate(model.tables):
            self._tables[row, j, :len(table)] = table
        kinks = S.area_kinks(model.constants, *model.tables)
        if len(kinks) > self._kinks.shape[1]:
            grown = np.zeros((self._kinks.shape[0], len(kinks)))
            grown[:, :self._kinks.shape[1]] = self._kinks
            self._kinks = grown
        self._kinks[row] = 0.0
        self._kinks[row, :len(kinks)] = kinks
        self._lengths[row] = (len(model.tables[0]), len(model.tables[2]), len(kinks))
        if len(model.tables[1]) != len(model.tables[0]) or \
                len(model.tables[3]) != len(model.tables[2]):
            raise ValueError('the outlet and inlet groove tables of a cell must share a grid')
        return row

    def _fit_slots(self, extra: int = 0) -> None:
        """Enough pair slots for the longest span of the models in use (plus ``extra``)."""
        spans = [m.span[1] - m.span[0] for m in self._rows if m is not None]
        need = int(max(spans) / self._period) + 2 + extra
        have = self._ints.shape[0]
        if need > have:
            self._ints = np.vstack([self._ints, np.zeros((need - have, I_SIZE), np.int64)])
            self._state = np.vstack([self._state, np.zeros((need - have, F_SIZE))])

    # --- integration ---------------------------------------------------------------------------
    def advance(self, n: int, speed: float, inlet_pressure: float, outlet_pressure: float
                ) -> StreamChunk:
        """Produce the next ``n`` samples with ``speed`` (rad/s) and port pressures (Pa gauge)."""
        omega, p_in, p_out, p_ref = self._inputs_for(n, speed, inlet_pressure,
                                                     outlet_pressure)
        out = np.empty((7, n))
        done = 0
        while True:
            part = out if done == 0 else np.empty((7, n - done))
            count = _advance_chunk(n - done, self.samples_produced, self.start_time,
                                   1.0 / self.sample_rate, omega, p_in, p_out, self._period,
                                   self._angle, self._ints, self._state, self._counters,
                                   self._consts, self._tables, self._lengths, self._kinks,
                                   RTOL, p_ref, MAX_STEP_ANGLE, self._record,
                                   part)
            if done:
                out[:, done:] = part
            if self._produced(count, n - done):
                break
            done += count
        return StreamChunk(*out)

    def advance_rows(self, n: int, speed: float, inlet_pressure: float,
                     outlet_pressure: float, pressure_rows: np.ndarray,
                     volume_rows: np.ndarray, row: int = 0, index: int | None = None) -> None:
        """``advance`` written into caller-owned rows, with no arrays made per call: the next
        ``n`` samples into rows ``row .. row + n - 1`` of ``pressure_rows`` (N x 4,
        ``PRESSURE_CHANNELS``) and ``volume_rows`` (N x 5, ``VOLUME_CHANNELS``), both float64
        and C-contiguous. Their ``t`` is ``(index + j) / sample_rate`` (``index`` defaults to
        the stream's own sample count, the same t as ``advance`` with ``start_time`` 0); every
        other channel is bit-identical to ``advance``.
        """
        if not (pressure_rows.shape[0] >= row + n and volume_rows.shape[0] >= row + n):
            raise ValueError(f'rows {row} .. {row + n - 1} do not fit arrays of '
                             f'{pressure_rows.shape[0]} and {volume_rows.shape[0]} rows')
        omega, p_in, p_out, p_ref = self._inputs_for(n, speed, inlet_pressure,
                                                     outlet_pressure)
        index = self.samples_produced if index is None else index
        if self._scratch.shape[1] < n:
            self._scratch = np.empty((7, n))
        done = 0
        while True:
            count = _advance_rows(n - done, self.samples_produced, self.start_time,
                                  1.0 / self.sample_rate, omega, p_in, p_out, self._period,
                                  self._angle, self._ints, self._state, self._counters,
                                  self._consts, self._tables, self._lengths, self._kinks,
                                  RTOL, p_ref, MAX_STEP_ANGLE, self._record,
                                  self._scratch,
                                  index + done, self.sample_rate, pressure_rows, volume_rows,
                                  row + done)
            if self._produced(count, n - done):
                break
            done += count

    def rows_kernel_arguments(self, n: int, speed: float, inlet_pressure: float,
                              outlet_pressure: float) -> tuple | None:
        """For a loop compiled elsewhere that calls ``rows_kernel`` itself (pump_node's
        publishing loop): the arguments of ``rows_kernel`` after its first two (``n`` and the
        stream's sample count) and before its last five (``index, rate, p_rows, v_rows,
        row``), for messages of ``n`` samples at these inputs. None unless these very inputs
        are in force (the last ``advance_rows`` had them): the caller then goes on with
        ``advance_rows``. After the loop, ``rows_kernel_done`` accounts for what it produced.
        """
        if not (self._warm and n > 0 and (speed, inlet_pressure, outlet_pressure) == self._given):
            return None
        if self._scratch.shape[1] < n:
            self._scratch = np.empty((7, n))
        omega, p_in, p_out, p_ref = self._in_force
        return (self.start_time, 1.0 / self.sample_rate, omega, p_in, p_out, self._period,
                self._angle, self._ints, self._state, self._counters, self._consts,
                self._tables, self._lengths, self._kinks, RTOL, p_ref, MAX_STEP_ANGLE,
                self._record, self._scratch)

    def rows_kernel_done(self, produced: int, last_count: int, last_wanted: int) -> bool:
        """Account for ``produced`` samples that a compiled loop wrote with ``rows_kernel``
        (see ``rows_kernel_arguments``), the last call of which gave ``last_count`` of
        ``last_wanted``; True when that call produced all it was asked for. Otherwise (a pair
        found no free slot) there are more slots now and the caller goes on from there; the
        arguments are stale either way when the record grew or the slots were resized.
        """
        self.samples_produced += produced - last_count
        return self._produced(last_count, last_wanted)

    def _inputs_for(self, n: int, speed: float, inlet_pressure: float,
                    outlet_pressure: float) -> tuple[float, float, float, float]:
        """Check the inputs of the next ``n`` samples and make them the inputs in force (a
        change cuts the pairs' last steps back to the last sample); ``(omega, p_in, p_out,
        p_ref)``. The same arguments as the last call that put inputs in force skip the
        checks (the common case: one call per message at constant inputs).
        """
        given = (speed, inlet_pressure, outlet_pressure)
        if n > 0 and self._warm and given == self._given:  # (NaN is never equal)
            return self._in_force
        if not (math.isfinite(speed) and math.isfinite(inlet_pressure) and
                math.isfinite(outlet_pressure)):
            for name, value in (('speed', speed), ('inlet_pressure', inlet_pressure),
                                ('outlet_pressure', outlet_pressure)):
                if not math.isfinite(value):
                    raise ValueError(f'{name} must be finite, got {value!r}')
        if n < 0:
            raise ValueError(f'sample count must be >= 0, got {n}')
        omega, p_in, p_out = float(speed), float(inlet_pressure), float(outlet_pressure)
        if abs(omega) < REST_SPEED:
            omega = 0.0  # (1 / omega would overflow; the angle it would turn is nil)
        if not self._warm:
            self._warm_start(omega, p_in, p_out)
        inputs = (omega, p_in, p_out)
        if inputs != self._inputs and n > 0:
            # the pairs' last steps may reach past the last sample: cut them back there
            old_omega, old_p_in, old_p_out = self._inputs
            _truncate(self.angle, old_omega, old_p_in, old_p_out, self._period, self._ints,
                      self._state, self._counters, self._consts, self._tables,
                      self._lengths, self._kinks, RTOL, P_SCALE,
                      MAX_STEP_ANGLE)
            self._inputs = inputs
        if n > 0:
            self._given = given
            self._in_force = inputs + (P_SCALE,)
        return inputs + (P_SCALE,)

    def _produced(self, count: int, wanted: int) -> bool:
        """Account for ``count`` samples of a compiled call asked for ``wanted``; True when
        all came. Otherwise a pair found no free slot: more slots, and the caller goes on.
        """
        self.samples_produced += count
        if self._counters[N_RECORD_GROW]:
            # (a pair admitted since may be being recorded: keep its rows)
            self._counters[N_RECORD_GROW] = 0
            grown = np.zeros((2 * self._record.shape[0], R_SIZE))
            grown[:self._record.shape[0]] = self._record
            self._record = grown
        if count >= wanted:
            return True
        self._counters[N_FULL] = 0
        self._fit_slots(extra=self._ints.shape[0])
        return False

    def _warm_start(self, speed: float, p_in: float, p_out: float) -> None:
        """Put the cells that already exist at the start on their solution."""
        self._warm = True
        omega = speed if speed != 0.0 else self._model.params.speed
        if abs(omega) < REST_SPEED:
            omega = 0.0
        self._inputs = (omega, p_in, p_out)
        while not _warm_start(self.angle, omega, p_in, p_out, self._period, self._ints,
                              self._state, self._counters, self._consts, self._tables,
                              self._lengths, self._kinks, RTOL, P_SCALE,
                              MAX_STEP_ANGLE):
            self._ints[:] = 0
            self._counters[N_FULL] = 0
            self._fit_slots(extra=self._ints.shape[0])
