"""The ring of pair slots: admitting a tooth pair to a free slot, stepping it up to the current
sample and stamping the births of its cells (compiled; layout in ``stream_layout``).
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core import kernel as K
from igp_sim.core import stepping as S
from igp_sim.core import stream_layout as L
from igp_sim.core.bundles import Inputs, PairModel, Tolerance
from igp_sim.core.jit import jit
from igp_sim.core.stream_layout import ModelTable, Slots

_jit.register(__name__)


@jit(inline=True)
def span(c: np.ndarray) -> tuple[float, float]:
    """First birth and last death of a model's cells, rad.

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``kernel.C_*``).
    """
    return (min(c[K.C_BIRTH1], c[K.C_BIRTH2]), max(c[K.C_DEATH1], c[K.C_DEATH2]))


@jit
def admit(k: int, entry: float, slots: Slots) -> int:
    """Put pair k (model ``counters[N_MODEL]``, no cells yet) in a free slot, its state at
    relative time ``entry``; the slot, or -1 if no slot is free (then ``counters[N_FULL]``
    is set).

    Parameters
    ----------
    k : int
        The pair's index.
    entry : float
        Time at which the pair entered its span, relative to the current sample, s (<= 0).
    slots : Slots
        The stream's slots and counters, updated.
    """
    ints = slots.ints
    counters = slots.counters
    for s in range(ints.shape[0]):
        if ints[s, L.I_ACTIVE] == 0:
            ints[s, L.I_ACTIVE] = 1
            ints[s, L.I_PAIR] = k
            ints[s, L.I_MODEL] = counters[L.N_MODEL]
            ints[s, L.I_ORDER] = counters[L.N_STAMP]
            ints[s, L.I_STAMP1] = L.UNBORN
            ints[s, L.I_STAMP2] = L.UNBORN
            ints[s, L.I_FROZEN] = 0
            ints[s, L.I_REPLAY] = L.REPLAY_NONE
            counters[L.N_STAMP] += 1
            st = slots.state[s]
            st[:] = 0.0
            st[S.S_P1] = st[S.S_P2] = st[S.S_Q1] = st[S.S_Q2] = math.nan
            st[S.S_START] = st[S.S_END] = entry
            return s
    counters[L.N_FULL] = 1
    return -1


@jit
def advance_slot(s: int, phi: float, inputs: Inputs, model: ModelTable,
                 tolerance: Tolerance, slots: Slots) -> None:
    """Step the pair in slot s up to the current sample; stamp its births.

    Parameters
    ----------
    s : int
        The slot.
    phi : float
        Drive angle of the current sample, rad.
    inputs : Inputs
        Speed and port pressures to step with.
    model : ModelTable
        The stream's model table.
    tolerance : Tolerance
        Error tolerance and longest step.
    slots : Slots
        The stream's slots and counters, updated.
    """
    ints = slots.ints
    never = s < 0  # False, as a run-time bool (see stepping.advance_pair)
    births, failures = S.advance_pair(
        pair_model_of(s, model, slots), slots.state[s], phi - ints[s, L.I_PAIR] * model.period,
        inputs, tolerance, never, never)
    stamp(s, births, slots)
    slots.counters[L.N_FAILURES] += failures


@jit(inline=True)
def pair_model_of(s: int, model: ModelTable, slots: Slots) -> PairModel:
    """The model of the pair in slot s.

    Parameters
    ----------
    s : int
        The slot.
    model : ModelTable
        The stream's model table.
    slots : Slots
        The stream's slots.
    """
    return L.pair_model(model, slots.ints[s, L.I_MODEL])


@jit(inline=True)
def stamp(s: int, births: int, slots: Slots) -> None:
    """Stamp the births (``advance_pair``'s bits) of the pair in slot s, V1 before V2.

    Parameters
    ----------
    s : int
        The slot.
    births : int
        ``stepping.advance_pair``'s births bits.
    slots : Slots
        The stream's slots and counters, updated.
    """
    ints = slots.ints
    counters = slots.counters
    if births & 1:
        ints[s, L.I_STAMP1] = counters[L.N_STAMP]
        counters[L.N_STAMP] += 1
    if births & 2:
        ints[s, L.I_STAMP2] = counters[L.N_STAMP]
        counters[L.N_STAMP] += 1
