"""Record and replay of one tooth pair's life (compiled; see ``stream`` for why it is exact).

Every pair enters its span at the same local drive angle in the same state, and its steps are
free of the sample grid, so at constant inputs every pair admitted with the same model takes
the same steps in its local angle. The first pair admitted after the inputs (or the model)
last changed is recorded (``record_slot``: each state change, its end as a local angle, with
the births and failures in it) until it is frozen or ends; the pairs admitted after that with
its model replay the record (``replay_slot``: the next recorded states, their ends turned
back into relative times) instead of solving. ``begin`` decides which of the three a newly
admitted pair does.
"""

from __future__ import annotations

from igp_sim.core import jit as _jit
from igp_sim.core import stepping as S
from igp_sim.core import stream_layout as L
from igp_sim.core.bundles import Inputs, Tolerance
from igp_sim.core.jit import jit
from igp_sim.core.pair_slots import advance_slot, pair_model_of, stamp
from igp_sim.core.stream_layout import ModelTable, Slots

_jit.register(__name__)


@jit(inline=True)
def begin(s: int, omega: float, slots: Slots) -> None:
    """How the pair just admitted to slot s (at speed omega != 0) moves on: it replays the
    record if a whole life is recorded with its model (at these inputs: any change of them
    discards the record), else it is recorded if no pair is, else it is integrated.

    Parameters
    ----------
    s : int
        The slot.
    omega : float
        The speed it was admitted at, rad/s.
    slots : Slots
        The stream's slots and counters, updated.
    """
    ints = slots.ints
    counters = slots.counters
    record = counters[L.N_RECORD]
    if record == L.REC_DONE and counters[L.N_RECORD_MODEL] == ints[s, L.I_MODEL]:
        ints[s, L.I_REPLAY] = 0
    elif (record == L.REC_NONE or record == L.REC_DONE) and omega != 0.0:
        # a new record overwrites the old one: its replaying pairs are integrated from here
        for o in range(ints.shape[0]):
            ints[o, L.I_REPLAY] = L.REPLAY_NONE
        ints[s, L.I_REPLAY] = L.REPLAY_RECORDING
        counters[L.N_RECORD] = L.REC_RECORDING
        counters[L.N_RECORD_ROWS] = 0
        counters[L.N_RECORD_SEEN] = -1
        counters[L.N_RECORD_MODEL] = ints[s, L.I_MODEL]


@jit
def record_slot(s: int, phi: float, inputs: Inputs, model: ModelTable, tolerance: Tolerance,
                slots: Slots) -> None:
    """``advance_slot`` for the recorded pair: one state change at a time (``advance_pair``
    with ``single``), each written to the record with its end as a local drive angle, until
    its end (``stepping.FINAL``) or its freezing (``advance_chunk``) completes the record
    (with delivery nothing is frozen: the record is complete for the reported part of the
    life when the pair is superseded, and grows to the pair's end).

    Parameters
    ----------
    s : int
        The slot.
    phi : float
        Drive angle of the current sample, rad.
    inputs : Inputs
        Speed and port pressures in force.
    model : ModelTable
        The stream's model table.
    tolerance : Tolerance
        Error tolerance and longest step.
    slots : Slots
        The stream's slots, counters and record, updated.
    """
    ints = slots.ints
    counters = slots.counters
    record = slots.record
    omega = inputs.omega
    pair = pair_model_of(s, model, slots)
    st = slots.state[s]
    local = phi - ints[s, L.I_PAIR] * model.period
    births = 0
    never = s < 0  # run-time bools (see stepping.advance_pair)
    always = s >= 0
    while st[S.S_END] < 0.0:
        b, failures = S.advance_pair(pair, st, local, inputs, tolerance, never, always)
        births |= b
        counters[L.N_FAILURES] += failures
        if ints[s, L.I_REPLAY] != L.REPLAY_RECORDING:
            continue
        if counters[L.N_RECORD] != L.REC_RECORDING and counters[L.N_RECORD] != L.REC_DONE:
            # discarded (a new model): integrate on. (REC_DONE while it records: the reported
            # part of its life is whole, the pairs after it replay it, and it records the
            # unseen rest of its life, which they replay too: with delivery, ``advance_chunk``)
            ints[s, L.I_REPLAY] = L.REPLAY_NONE
            continue
        if b & S.FINAL:
            counters[L.N_RECORD] = L.REC_DONE
            if counters[L.N_RECORD_SEEN] < 0:
                counters[L.N_RECORD_SEEN] = counters[L.N_RECORD_ROWS]
            ints[s, L.I_REPLAY] = L.REPLAY_NONE
            continue
        row = counters[L.N_RECORD_ROWS]
        if row >= record.shape[0]:  # too short: the caller makes it longer, a pair redoes it
            counters[L.N_RECORD_GROW] = 1
            counters[L.N_RECORD] = L.REC_NONE
            ints[s, L.I_REPLAY] = L.REPLAY_NONE
            continue
        r = record[row]
        for i in range(S.S_SIZE):
            r[i] = st[i]
        r[S.S_END] = local + omega * st[S.S_END]
        r[L.R_BIRTHS] = b & 3
        r[L.R_FAILURES] = failures
        counters[L.N_RECORD_ROWS] = row + 1
    stamp(s, births, slots)


@jit
def replay_slot(s: int, phi: float, inputs: Inputs, model: ModelTable, tolerance: Tolerance,
                slots: Slots) -> None:
    """``advance_slot`` for a pair that replays the record: the next recorded state changes
    until its last step ends at or after the current sample (their ends turned from local
    drive angles back into relative times, each starting where the last one ended); at the
    end of the record (the pair's end) it is integrated.

    Parameters
    ----------
    s : int
        The slot.
    phi : float
        Drive angle of the current sample, rad.
    inputs : Inputs
        Speed and port pressures in force (those the record was taken with).
    model : ModelTable
        The stream's model table.
    tolerance : Tolerance
        Error tolerance and longest step (for the integration after the record).
    slots : Slots
        The stream's slots and counters, updated; the record, read.
    """
    ints = slots.ints
    counters = slots.counters
    record = slots.record
    omega = inputs.omega
    st = slots.state[s]
    local = phi - ints[s, L.I_PAIR] * model.period
    row = ints[s, L.I_REPLAY]
    rows = counters[L.N_RECORD_ROWS]
    seen = counters[L.N_RECORD_SEEN]
    if 0 <= row <= seen < rows:
        rows = seen  # the reported part first, as without delivery (``REPLAY_TAIL``)
    births = 0
    while st[S.S_END] < 0.0 and row < rows:
        r = record[row]
        start = st[S.S_END]
        for i in range(S.S_SIZE):
            st[i] = r[i]
        st[S.S_START] = start
        st[S.S_END] = (r[S.S_END] - local) / omega
        births |= int(r[L.R_BIRTHS])
        counters[L.N_FAILURES] += int(r[L.R_FAILURES])
        row += 1
    ints[s, L.I_REPLAY] = row
    stamp(s, births, slots)
    if st[S.S_END] < 0.0:
        ints[s, L.I_REPLAY] = L.REPLAY_TAIL if row == seen < counters[L.N_RECORD_ROWS] \
            else L.REPLAY_NONE
        advance_slot(s, phi, inputs, model, tolerance, slots)


@jit
def rejoin(s: int, phi: float, omega: float, model: ModelTable, slots: Slots) -> bool:
    """Put a ``REPLAY_TAIL`` pair that nobody can report any longer back on the record: its
    state becomes the recorded step that spans the current sample (what replaying would have
    given it, to rounding), and it replays on from there. False (and nothing changed) if the
    record holds no such step (discarded, of another model, or not that far yet).

    Parameters
    ----------
    s : int
        The slot.
    phi : float
        Drive angle of the current sample, rad.
    omega : float
        Speed in force (the record's), rad/s, nonzero.
    model : ModelTable
        The stream's model table.
    slots : Slots
        The stream's slots and counters, updated; the record, read.
    """
    ints = slots.ints
    counters = slots.counters
    if counters[L.N_RECORD] != L.REC_DONE or counters[L.N_RECORD_MODEL] != ints[s, L.I_MODEL]:
        return False
    record = slots.record
    st = slots.state[s]
    local = phi - ints[s, L.I_PAIR] * model.period
    for r in range(max(counters[L.N_RECORD_SEEN], 1), counters[L.N_RECORD_ROWS]):
        begins = record[r - 1, S.S_END]
        ends = record[r, S.S_END]
        if (omega > 0.0 and begins < local <= ends) or (omega < 0.0 and ends <= local < begins):
            for i in range(S.S_SIZE):
                st[i] = record[r, i]
            st[S.S_START] = (begins - local) / omega
            st[S.S_END] = (ends - local) / omega
            ints[s, L.I_REPLAY] = r + 1
            return True
    return False
