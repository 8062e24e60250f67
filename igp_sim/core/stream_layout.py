"""The stream's compiled state: the layout of its arrays and the named bundles its kernels take.

``PressureStream`` keeps the tooth pairs alive at the current sample in a ring of slots
(``Slots``: one integer row ``I_*`` and one float row, the stepper's state ``stepping.S_*``
then ``F_*``, per slot), the models they were admitted with in a table of model rows
(``ModelTable``), the stream's counters (``N_*``) and the record of one pair's life that
later pairs replay (``R_*`` per row). Every kernel of ``stream_kernels``, ``pair_slots`` and
``pair_replay`` takes these as a few NamedTuples (see ``bundles``), and ``StreamState`` is all
of them at once: what ``PressureStream.hand_over`` gives a compiled loop elsewhere.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core import stepping as S
from igp_sim.core.bundles import Inputs, PairModel, Tolerance
from igp_sim.core.jit import jit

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
#: The stream's tolerance: every pair is stepped with it.
TOLERANCE = Tolerance(RTOL, P_SCALE, MAX_STEP_ANGLE)

# --- layout of a slot's integer row ------------------------------------------------------------
I_ACTIVE = 0  # 1 while the slot holds a pair
I_PAIR = 1  # the pair's index k
I_MODEL = 2  # its model row
I_ORDER = 3  # admission order (larger = admitted later)
I_STAMP1 = 4  # birth order of its V1 (UNBORN: not born)
I_STAMP2 = 5  # birth order of its V2
I_FROZEN = 6  # 1 while the pair is not integrated (every cell of it has a newer one)
I_REPLAY = 7  # how the pair moves on: REPLAY_NONE, REPLAY_RECORDING or the next record row
I_SIZE = 8

#: I_STAMP1 / I_STAMP2 of a cell not born yet (every birth stamp is larger).
UNBORN = -1
#: I_REPLAY of a pair that is integrated (not replaying the record).
REPLAY_NONE = -1
#: I_REPLAY of the pair whose steps are being recorded (it is integrated too).
REPLAY_RECORDING = -2
#: I_REPLAY of a pair (with delivery) that replayed the record to the end of its reported part
#: (``N_RECORD_SEEN``) and is integrated on from there, as without delivery, until nobody can
#: report it: then it rejoins the record (``pair_replay.rejoin``).
REPLAY_TAIL = -3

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
N_RECORD = 6  # the record: REC_NONE, REC_RECORDING, REC_DONE or REC_OFF
N_RECORD_ROWS = 7  # rows of the record written
N_RECORD_MODEL = 8  # model row of the recorded pair
N_RECORD_GROW = 9  # set if the record ran out of rows (it is made longer, and redone)
N_DELIVERY = 10  # 1: flow and torque are computed, so every live pair is integrated (none frozen)
N_RECORD_SEEN = 11  # rows of the record when the recorded pair could no longer be reported (-1)
N_SIZE = 12

#: N_RECORD: no record (the next pair admitted at a nonzero speed is recorded)
REC_NONE = 0
#: N_RECORD: a pair's life is being recorded
REC_RECORDING = 1
#: N_RECORD: a whole life is recorded: pairs admitted with its model replay it
REC_DONE = 2
#: N_RECORD: every pair is integrated (``PressureStream(replay=False)``)
REC_OFF = 3

# --- layout of the outlet circuit (``Slots.circuit``, float64) -----------------------------
CIR_ORIFICE = 0  # 1.0: the orifice circuit (the outlet pressure is a state); 0.0: fixed
CIR_PRESSURE = 1  # outlet pressure at the last sample, Pa gauge
CIR_HELD = 2  # the outlet pressure the cells see (their ``Inputs.p_out``), Pa gauge
CIR_FLOW = 3  # delivered flow at the last sample, m^3/s
CIR_VOLUME = 4  # outlet volume V_o, m^3
CIR_LOAD_AREA = 5  # load orifice area, m^2
CIR_RELIEF_PRESSURE = 6  # relief valve cracking pressure, Pa gauge
CIR_RELIEF_GRADIENT = 7  # relief valve flow per Pa above cracking, m^3/(s Pa)
CIR_SUM = 8  # sum of the outlet pressures of the current block of samples, Pa
CIR_COUNT = 9  # samples in it
CIR_BLOCK = 10  # its mesh period: floor(drive angle / mesh period)
CIR_SIZE = 11
#: The cells' outlet pressure follows the circuit's (``stream_kernels.advance_chunk``): at once
#: when they differ by more than HOLD_FAST x the tolerance RTOL (|p| + P_SCALE), else at the
#: end of a block (a mesh period, or HOLD_BLOCK_TIME s if that comes first) when the block's
#: mean differs from it by more than the tolerance.
HOLD_FAST = 4.0
HOLD_BLOCK_TIME = 1e-3

#: Rows of ``StreamState.scratch`` (and of ``advance``'s output): t, angle in [0, 2 pi), p1,
#: p2, V1, V2, V, flow, torque, outlet_pressure.
OUT_ROWS = 10
#: The first of the delivery rows (flow, torque, outlet_pressure) in ``OUT_ROWS``.
OUT_FLOW = 7

_jit.register(__name__)


class ModelTable(NamedTuple):
    """The models the stream's pairs were admitted with, one row each (``PressureStream``
    stores a model in a row; ``pair_model`` reads one row as a ``PairModel``).
    """

    #: Mesh period 2 pi / z1, rad: pair k's local drive angle is phi - k ``period``.
    period: float
    #: Constant vector of each row (rows x ``kernel.C_SIZE``).
    consts: np.ndarray
    #: Groove tables of each row (rows x 4 x longest): V1 outlet, V1 inlet, V2 outlet, V2
    #: inlet, zero after their length.
    tables: np.ndarray
    #: Lengths of each row (rows x 3, int64): V1's tables, V2's tables, the kinks.
    lengths: np.ndarray
    #: Kink angles of each row (rows x longest, rad; ``stepping.area_kinks``).
    kinks: np.ndarray


class Slots(NamedTuple):
    """What moves from sample to sample: the drive angle, the pairs in their slots, the
    counters and the record.
    """

    #: Drive angle of the last sample, rad, unwrapped (1 element, updated).
    angle: np.ndarray
    #: Integer row of each slot (slots x ``I_SIZE``, int64).
    ints: np.ndarray
    #: Float row of each slot (slots x ``F_SIZE``): ``stepping.S_*`` then ``F_FROZEN_AT``.
    state: np.ndarray
    #: The stream's counters (``N_SIZE``, int64).
    counters: np.ndarray
    #: The record of one pair's life (rows x ``R_SIZE``; ``pair_replay``).
    record: np.ndarray
    #: The outlet circuit (``CIR_SIZE``): its state and constants.
    circuit: np.ndarray


class Timing(NamedTuple):
    """Where the samples lie: sample k at ``start_time + k dt``."""

    #: Time of sample 0, s.
    start_time: float
    #: Sample interval 1 / ``rate``, s.
    dt: float
    #: Samples per second.
    rate: float


class StreamState(NamedTuple):
    """Everything the stream's kernels read and move, besides the sample counts and the rows
    they write: what a compiled loop elsewhere needs to produce a stream's samples itself
    (``PressureStream.hand_over``).
    """

    timing: Timing
    #: The inputs in force (``advance``'s, speeds below REST_SPEED taken as 0).
    inputs: Inputs
    model: ModelTable
    tolerance: Tolerance
    slots: Slots
    #: Samples before they go into rows (``OUT_ROWS`` x at least n).
    scratch: np.ndarray


@jit(inline=True)
def pair_model(model: ModelTable, m: int) -> PairModel:
    """Row m of the model table as one pair's model (views, no copies).

    Parameters
    ----------
    model : ModelTable
        The stream's model table.
    m : int
        The row.
    """
    n1 = model.lengths[m, 0]
    n2 = model.lengths[m, 1]
    return PairModel(model.consts[m], model.tables[m, 0, :n1], model.tables[m, 1, :n1],
                     model.tables[m, 2, :n2], model.tables[m, 3, :n2],
                     model.kinks[m, :model.lengths[m, 2]])
