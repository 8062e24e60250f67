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
compiled function, ``stream_kernels.advance_chunk``, over small arrays: the active pairs sit
in a ring of slots, the models they were admitted with in a table of model rows (their layout
and named bundles in ``stream_layout``). The stepping scheme itself
is ``stepping.advance_pair``; its steps are free of the sample grid and a pair's last step may
reach past the last sample (cut back if the inputs change), so at constant inputs the samples
do not depend on how they are grouped into ``advance`` calls.

A pair none of whose cells can be reported (each has a newer cell of its kind) is frozen
(``delivery=False``): it is not integrated until one of its cells is the newest again (after a
reversal), when it is brought up to date at the mean speed since it was frozen (exact at
constant speed). Turning forward this happens at the end of every pair's life (once the next
pair's V2 is born), so it saves the work on cells nobody sees. With delivery (the default)
every live cell counts in the delivered flow and the shaft torque (docs/model.md section 10:
``delivery.pair_exchange`` and ``delivery.outlet_chamber_rate``, summed over the slots at each
sample), so nothing is frozen: such a pair goes on, replaying or recording the rest of its
life.

The outlet circuit (``circuit: orifice``, ``Slots.circuit``): the outlet pressure is a state,
advanced at each sample by ``stream_kernels.circuit_pressure`` from the delivered flow; the
cells see it held (``stream_kernels._held_pressure``), as an input that changes at a sample.

Replay. Every pair enters its span at the same local drive angle in the same state, and its
steps are free of the sample grid, so at constant inputs every pair admitted with the same
model takes the same steps in its local angle. The first pair admitted after the inputs (or
the model) last changed is recorded (``pair_replay.record_slot``: each state change, its end
as a local angle, with the births and failures in it) until it is frozen or ends; the pairs
admitted after that with its model replay the record (``pair_replay.replay_slot``: the next
recorded states, their ends turned back into relative times) instead of solving. Their states
are ordinary integrator states, so a change of the inputs (``stream_kernels.truncate``)
simply cuts them back and integrates them on, and discards the record; so does thawing a
frozen pair. A new model (``set_model``) discards it for the pairs that enter later. A
replayed sample equals the integrated one to rounding (``PressureStream(replay=False)``
integrates every pair).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from igp_sim.core import kernel as K
from igp_sim.core import stepping as S
from igp_sim.core import stream_kernels as _kernels
from igp_sim.core.bundles import Inputs
from igp_sim.core.jit import specialise
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream_kernels import rows_kernel
from igp_sim.core.stream_layout import (
    CIR_FLOW,
    CIR_HELD,
    CIR_LOAD_AREA,
    CIR_ORIFICE,
    CIR_PRESSURE,
    CIR_RELIEF_GRADIENT,
    CIR_RELIEF_PRESSURE,
    CIR_SIZE,
    CIR_VOLUME,
    F_SIZE,
    I_ACTIVE,
    I_MODEL,
    I_SIZE,
    MAX_STEP_ANGLE,
    N_DELIVERY,
    N_FAILURES,
    N_FULL,
    N_MODEL,
    N_RECORD,
    N_RECORD_GROW,
    N_SIZE,
    OUT_ROWS,
    P_SCALE,
    R_SIZE,
    REC_NONE,
    REC_OFF,
    RECORD_ROWS,
    REST_SPEED,
    RTOL,
    TOLERANCE,
    ModelTable,
    Slots,
    StreamState,
    Timing,
)
from igp_sim.parameters import ModelParameters, validate_value

__all__ = ['DELIVERY_CHANNELS', 'MAX_STEP_ANGLE', 'P_SCALE', 'PRESSURE_CHANNELS', 'RTOL',
           'VOLUME_CHANNELS', 'PressureStream', 'StreamChunk', 'StreamState', 'rows_kernel']

PRESSURE_CHANNELS = ('t', 'angle', 'p1', 'p2')
VOLUME_CHANNELS = ('t', 'angle', 'V1', 'V2', 'V')
#: The pump as a plant (docs/model.md section 10): flow delivered into the outlet port (m^3/s),
#: torque on the pinion shaft (N m, positive when the pump absorbs power), outlet pressure in
#: force (Pa gauge).
DELIVERY_CHANNELS = ('t', 'angle', 'flow', 'torque', 'outlet_pressure')
#: Row pairs whose compiled entry ``advance_rows`` keeps (a caller writes into a few).
_ROWS_ENTRIES = 8


@dataclasses.dataclass
class StreamChunk:
    """N consecutive samples. Units: t s, angle rad (drive angle wrapped to [0, 2 pi)),
    p1/p2 Pa gauge, V1/V2/V m^3, flow m^3/s, torque N m, outlet_pressure Pa gauge. NaN where
    the cell does not exist at that sample (flow and torque: NaN in a stream made with
    ``delivery=False``).
    """

    t: np.ndarray
    angle: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    V1: np.ndarray
    V2: np.ndarray
    V: np.ndarray
    flow: np.ndarray
    torque: np.ndarray
    outlet_pressure: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    def pressure_rows(self) -> np.ndarray:
        """N x 4 array in ``PRESSURE_CHANNELS`` order."""
        return np.column_stack([self.t, self.angle, self.p1, self.p2])

    def volume_rows(self) -> np.ndarray:
        """N x 5 array in ``VOLUME_CHANNELS`` order."""
        return np.column_stack([self.t, self.angle, self.V1, self.V2, self.V])

    def delivery_rows(self) -> np.ndarray:
        """N x 5 array in ``DELIVERY_CHANNELS`` order."""
        return np.column_stack([self.t, self.angle, self.flow, self.torque,
                                self.outlet_pressure])


class PressureStream:
    """Advance the pump from sample to sample at piecewise-constant speed and port pressures.

    ``replay=False`` integrates every tooth pair (no record, see the module docstring): the
    same samples to rounding, at several times the cost at constant inputs.

    ``delivery`` (the default) computes the delivered flow and the shaft torque at every
    sample (docs/model.md section 10); these need every live cell, so no pair is frozen.
    ``delivery=False`` freezes the pairs nobody reports, as the stream did before it had
    delivery (their flow and torque are NaN); the reported pressures are the same at constant
    speed. With the model's ``circuit: orifice`` the outlet pressure is a state (the
    ``outlet_pressure`` given to the first ``advance`` is its start), which needs delivery.
    """

    def __init__(self, params: ModelParameters | PressureModel, sample_rate: float,
                 start_time: float = 0.0, start_angle: float = 0.0,
                 variant: str = 'consistent', replay: bool = True,
                 delivery: bool = True) -> None:
        if not (math.isfinite(sample_rate) and sample_rate > 0):
            raise ValueError(f'sample_rate must be a positive finite number, got {sample_rate!r}')
        model = params if isinstance(params, PressureModel) else \
            PressureModel.build(params, variant)
        self._model = model
        self.sample_rate = float(sample_rate)
        self.start_time = float(start_time)
        self.samples_produced = 0
        self._failures_reported = 0
        self._timing = Timing(self.start_time, 1.0 / self.sample_rate, self.sample_rate)
        self._kernel_state: StreamState | None = None  # (built from the bundles when needed)
        self._rows: list[PressureModel | None] = []
        self._table = ModelTable(model.geometry.mesh_period, np.zeros((0, K.C_SIZE)),
                                 np.zeros((0, 4, 0)), np.zeros((0, 3), dtype=np.int64),
                                 np.zeros((0, 0)))
        self._orifice = model.params.circuit == 'orifice'
        if self._orifice and not delivery:
            raise ValueError('circuit: orifice fills the outlet with the delivered flow: it '
                             'needs delivery=True')
        self._slots = Slots(np.array([float(start_angle)]),
                            np.zeros((0, I_SIZE), dtype=np.int64), np.zeros((0, F_SIZE)),
                            np.zeros(N_SIZE, dtype=np.int64),
                            np.zeros((RECORD_ROWS, R_SIZE)), np.zeros(CIR_SIZE))
        self._slots.counters[N_DELIVERY] = 1 if delivery else 0
        self._slots.circuit[CIR_ORIFICE] = 1.0 if self._orifice else 0.0
        self._circuit_constants(model.params)
        self._slots.counters[N_MODEL] = self._store(model)
        self._fit_slots()
        self._warm = False
        self._inputs: Inputs | None = None  # the inputs the pairs' last steps were taken with
        self._given: tuple | None = None  # arguments of the inputs in force (_inputs_for)
        self._in_force = Inputs(0.0, 0.0, 0.0)
        self._scratch = np.empty((OUT_ROWS, 0))  # advance_rows' samples before the rows
        self._delivery_scratch = np.empty((0, len(DELIVERY_CHANNELS)))  # (delivery_rows None)
        self._chunk_entry = None  # advance_chunk compiled for these bundles (``specialise``)
        self._rows_entries: dict[tuple[int, int, int], tuple] = {}  # advance_rows', by rows
        self._last_rows: tuple = (None, None, None, None)  # the last of them
        if not replay:
            self._slots.counters[N_RECORD] = REC_OFF

    # --- the bundles the compiled kernels take -------------------------------------------------
    def _kernel(self, inputs: Inputs) -> StreamState:
        """The stream as its kernels take it, with ``inputs`` in force: the bundles
        ``_timing``, ``_table`` (``stream_layout.ModelTable``), ``_slots``
        (``stream_layout.Slots``) and the scratch, kept as one ``StreamState`` until one of
        them is replaced (``advance_rows`` checks the same inline).
        """
        state = self._kernel_state
        if state is None or state.inputs is not inputs or state.slots is not self._slots or \
                state.model is not self._table or state.scratch is not self._scratch:
            state = self._kernel_state = StreamState(self._timing, inputs, self._table,
                                                     TOLERANCE, self._slots, self._scratch)
        return state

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
        return int(self._slots.counters[N_FAILURES])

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
        return float(self._slots.angle[0])

    @property
    def slots(self) -> Slots:
        """The tooth-pair slots' state (``stream_layout.Slots``: which pairs are in flight,
        each pair's last step, the counters and the record of replayed steps), for reading:
        the stream replaces the bundle when it grows, so read it again after ``advance``.
        """
        return self._slots

    @property
    def delivery(self) -> bool:
        """Whether flow and torque are computed (every live pair integrated)."""
        return bool(self._slots.counters[N_DELIVERY])

    @property
    def outlet_pressure(self) -> float:
        """The outlet pressure at the last sample, Pa gauge: the orifice circuit's state, or
        the input in force with ``circuit: fixed`` (NaN before the first ``advance``).
        """
        if self._orifice:
            return float(self._slots.circuit[CIR_PRESSURE]) if self._warm else math.nan
        return self._in_force.p_out if self._warm else math.nan

    def _circuit_constants(self, params: ModelParameters) -> None:
        """The orifice circuit's constants from ``params`` (its state is left as it is)."""
        circuit = self._slots.circuit
        circuit[CIR_VOLUME] = params.outlet_volume
        circuit[CIR_RELIEF_PRESSURE] = params.relief_pressure
        circuit[CIR_RELIEF_GRADIENT] = params.relief_gradient

    def set_parameters(self, params: ModelParameters) -> None:
        """Build a model for ``params``; new tooth pairs (next cell birth on) use it."""
        self.set_model(self._model.with_parameters(params))

    def set_model(self, model: PressureModel) -> None:
        """Use a pre-built model from the next cell birth on (teeth_pinion must not change)."""
        if not math.isclose(model.geometry.mesh_period, self._table.period, rel_tol=1e-12):
            raise ValueError('teeth_pinion cannot change while the stream runs')
        if (model.params.circuit == 'orifice') != self._orifice:
            raise ValueError('circuit cannot change while the stream runs')
        self._circuit_constants(model.params)
        counters = self._slots.counters
        row = self._store(model)
        if counters[N_RECORD] != REC_OFF and row != counters[N_MODEL]:
            counters[N_RECORD] = REC_NONE  # the next pair admitted is recorded anew
        counters[N_MODEL] = row
        self._model = model
        self._given = None  # (the next call puts its load area in force: None is the model's)
        self._fit_slots()

    # --- model rows and slots ------------------------------------------------------------------
    def _store(self, model: PressureModel) -> int:
        """The model row holding ``model``: an existing one, a free one, or a new one."""
        ints = self._slots.ints
        used = {int(m) for a, m in zip(ints[:, I_ACTIVE], ints[:, I_MODEL]) if a}
        if self._rows:
            used.add(int(self._slots.counters[N_MODEL]))
        for row, held in enumerate(self._rows):
            if held is model or _same_pair_model(held, model):
                return row
        free = [row for row in range(len(self._rows)) if row not in used]
        table = self._table
        consts, tables, lengths, kinks = table.consts, table.tables, table.lengths, table.kinks
        if free:
            row = free[0]
        else:
            row = len(self._rows)
            self._rows.append(None)
            consts = np.vstack([consts, np.zeros((1, K.C_SIZE))])
            lengths = np.vstack([lengths, np.zeros((1, 3), dtype=np.int64)])
            kinks = np.vstack([kinks, np.zeros((1, kinks.shape[1]))])
            tables = np.concatenate([tables, np.zeros((1,) + tables.shape[1:])], axis=0)
        length = max(len(t) for t in model.tables)
        if length > tables.shape[2]:
            grown = np.zeros(tables.shape[:2] + (length,))
            grown[:, :, :tables.shape[2]] = tables
            tables = grown
        self._rows[row] = model
        consts[row] = model.constants
        tables[row] = 0.0
        for j, values in enumerate(model.tables):
            tables[row, j, :len(values)] = values
        angles = S.area_kinks(model.constants, *model.tables)
        if len(angles) > kinks.shape[1]:
            grown = np.zeros((kinks.shape[0], len(angles)))
            grown[:, :kinks.shape[1]] = kinks
            kinks = grown
        kinks[row] = 0.0
        kinks[row, :len(angles)] = angles
        lengths[row] = (len(model.tables[0]), len(model.tables[2]), len(angles))
        self._table = table._replace(consts=consts, tables=tables, lengths=lengths,
                                     kinks=kinks)
        if len(model.tables[1]) != len(model.tables[0]) or \
                len(model.tables[3]) != len(model.tables[2]):
            raise ValueError('the outlet and inlet groove tables of a cell must share a grid')
        return row

    def _fit_slots(self, extra: int = 0) -> None:
        """Enough pair slots for the longest span of the models in use (plus ``extra``)."""
        spans = [m.span[1] - m.span[0] for m in self._rows if m is not None]
        need = int(max(spans) / self._table.period) + 2 + extra
        slots = self._slots
        have = slots.ints.shape[0]
        if need > have:
            self._slots = slots._replace(
                ints=np.vstack([slots.ints, np.zeros((need - have, I_SIZE), np.int64)]),
                state=np.vstack([slots.state, np.zeros((need - have, F_SIZE))]))

    # --- integration ---------------------------------------------------------------------------
    def advance(self, n: int, speed: float, inlet_pressure: float, outlet_pressure: float,
                load_area: float | None = None) -> StreamChunk:
        """Produce the next ``n`` samples with ``speed`` (rad/s) and port pressures (Pa gauge).

        With ``circuit: orifice`` ``outlet_pressure`` is ignored (but the first call's is the
        circuit's start) and ``load_area`` (m^2; None: the model's ``load_area``) acts from
        the interval after the last sample already produced.
        """
        inputs = self._inputs_for(n, speed, inlet_pressure, outlet_pressure, load_area)
        out = np.empty((OUT_ROWS, n))
        done = 0
        while True:
            part = out if done == 0 else np.empty((OUT_ROWS, n - done))
            state = self._kernel(inputs)
            if self._chunk_entry is None:
                self._chunk_entry = specialise(_kernels.advance_chunk, n - done,
                                               self.samples_produced, state, part)
            count = self._chunk_entry(n - done, self.samples_produced, state, part)
            if done:
                out[:, done:] = part
            if self._produced(count, n - done):
                break
            done += count
        return StreamChunk(*out)

    def advance_rows(self, n: int, speed: float, inlet_pressure: float,
                     outlet_pressure: float, pressure_rows: np.ndarray,
                     volume_rows: np.ndarray, row: int = 0, index: int | None = None, *,
                     delivery_rows: np.ndarray | None = None,
                     load_area: float | None = None) -> None:
        """``advance`` written into caller-owned rows, with no arrays made per call: the next
        ``n`` samples into rows ``row .. row + n - 1`` of ``pressure_rows`` (N x 4,
        ``PRESSURE_CHANNELS``), ``volume_rows`` (N x 5, ``VOLUME_CHANNELS``) and, when given,
        ``delivery_rows`` (N x 5, ``DELIVERY_CHANNELS``), all float64 and C-contiguous. Their
        ``t`` is ``(index + j) / sample_rate`` (``index`` defaults to the stream's own sample
        count, the same t as ``advance`` with ``start_time`` 0); every other channel is
        bit-identical to ``advance``.
        """
        if not (pressure_rows.shape[0] >= row + n and volume_rows.shape[0] >= row + n):
            raise ValueError(f'rows {row} .. {row + n - 1} do not fit arrays of '
                             f'{pressure_rows.shape[0]} and {volume_rows.shape[0]} rows')
        d_rows = delivery_rows
        if d_rows is None:
            if self._delivery_scratch.shape[0] < row + n:
                self._delivery_scratch = np.empty((row + n, len(DELIVERY_CHANNELS)))
            d_rows = self._delivery_scratch
        elif d_rows.shape[0] < row + n:
            raise ValueError(f'rows {row} .. {row + n - 1} do not fit delivery rows of '
                             f'{d_rows.shape[0]} rows')
        inputs = self._inputs_for(n, speed, inlet_pressure, outlet_pressure, load_area)
        index = self.samples_produced if index is None else index
        if self._scratch.shape[1] < n:
            self._scratch = np.empty((OUT_ROWS, n))
        # (the common case inline: the same rows and bundles as the last call)
        last = self._last_rows
        entry = last[3] if last[0] is pressure_rows and last[1] is volume_rows and \
            last[2] is d_rows else self._rows_entry(pressure_rows, volume_rows, d_rows)
        state = self._kernel_state
        if state is None or state.inputs is not inputs or state.slots is not self._slots or \
                state.model is not self._table or state.scratch is not self._scratch:
            state = self._kernel(inputs)
        done = 0
        while True:
            count = entry(n - done, self.samples_produced, state, index + done, pressure_rows,
                          volume_rows, d_rows, row + done)
            if count == n - done and not state.slots.counters[N_RECORD_GROW]:
                self.samples_produced += count  # (``_produced``'s common case)
                break
            if self._produced(count, n - done):
                break
            done += count
            state = self._kernel(inputs)  # (the slots or the record grew)

    def _rows_entry(self, p_rows: np.ndarray, v_rows: np.ndarray,  # noqa: ANN202
                    d_rows: np.ndarray):
        """``advance_rows`` compiled for these rows' types (``jit.specialise``), kept for the
        last few sets of rows (holding them, so that their ids stay theirs).
        """
        key = (id(p_rows), id(v_rows), id(d_rows))
        held = self._rows_entries.get(key)
        if held is None:
            if len(self._rows_entries) >= _ROWS_ENTRIES:
                self._rows_entries.clear()
            entry = specialise(_kernels.advance_rows, 1, 0, self._kernel(self._in_force), 0,
                               p_rows, v_rows, d_rows, 0)
            held = self._rows_entries[key] = (p_rows, v_rows, d_rows, entry)
        self._last_rows = held
        return held[3]

    def hand_over(self, n: int, speed: float, inlet_pressure: float,
                  outlet_pressure: float, load_area: float | None = None
                  ) -> StreamState | None:
        """The stream as ``rows_kernel`` takes it, for a loop compiled elsewhere that produces
        messages of ``n`` samples at these inputs itself (pump_node's publishing loop), or
        None unless these very inputs are in force (the last ``advance_rows`` had them): the
        caller then goes on with ``advance_rows``. The loop calls ``rows_kernel(n, first,
        state, index, p_rows, v_rows, d_rows, row)`` with ``first`` the stream's sample count
        (``samples_produced``, then moved on by what each call produced); afterwards
        ``take_back`` accounts for what it produced. The state is stale (get a new one) once
        ``take_back`` returns, as the slots or the record may have grown.
        """
        if not (self._warm and n > 0 and
                self._key(speed, inlet_pressure, outlet_pressure, load_area) == self._given):
            return None
        if self._scratch.shape[1] < n:
            self._scratch = np.empty((OUT_ROWS, n))
        return self._kernel(self._in_force)

    def take_back(self, produced: int, last_count: int, last_wanted: int) -> bool:
        """Account for ``produced`` samples that a compiled loop wrote with ``rows_kernel``
        (see ``hand_over``), the last call of which gave ``last_count`` of ``last_wanted``;
        True when that call produced all it was asked for. Otherwise (a pair found no free
        slot) there are more slots now and the caller goes on from there.
        """
        self.samples_produced += produced - last_count
        return self._produced(last_count, last_wanted)

    def _key(self, speed: float, inlet_pressure: float, outlet_pressure: float,
             load_area: float | None) -> tuple:
        """The arguments that decide the inputs in force (the orifice circuit ignores the
        outlet pressure given once it runs).
        """
        if self._orifice and self._warm:
            return (speed, inlet_pressure, None, load_area)
        return (speed, inlet_pressure, outlet_pressure, load_area)

    def _inputs_for(self, n: int, speed: float, inlet_pressure: float,
                    outlet_pressure: float, load_area: float | None = None) -> Inputs:
        """Check the inputs of the next ``n`` samples and make them the inputs in force (a
        change cuts the pairs' last steps back to the last sample). The same arguments as the
        last call that put inputs in force skip the checks (the common case: one call per
        message at constant inputs). With the orifice circuit the cells' outlet pressure is
        the circuit's (``stream_kernels.advance_chunk`` moves it and cuts the steps back).
        """
        given = self._key(speed, inlet_pressure, outlet_pressure, load_area)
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
        area = self._model.params.load_area if load_area is None else \
            validate_value('load_area', load_area)
        omega, p_in, p_out = float(speed), float(inlet_pressure), float(outlet_pressure)
        if abs(omega) < REST_SPEED:
            omega = 0.0  # (1 / omega would overflow; the angle it would turn is nil)
        circuit = self._slots.circuit
        if not self._warm:
            circuit[CIR_PRESSURE] = circuit[CIR_HELD] = p_out
            circuit[CIR_FLOW] = 0.0
            self._warm_start(omega, p_in, p_out)
            given = self._key(speed, inlet_pressure, outlet_pressure, load_area)
        circuit[CIR_LOAD_AREA] = area
        if self._orifice:  # the pairs' last steps were taken with the held pressure
            p_out = float(circuit[CIR_HELD])
            self._inputs = self._inputs._replace(p_out=p_out)
        inputs = Inputs(omega, p_in, p_out)
        if inputs != self._inputs and n > 0:
            # the pairs' last steps may reach past the last sample: cut them back there
            _kernels.truncate(self.angle, self._inputs, self._table, TOLERANCE, self._slots)
            self._inputs = inputs
        if n > 0:
            self._given = given
            self._in_force = inputs
        return inputs

    def _produced(self, count: int, wanted: int) -> bool:
        """Account for ``count`` samples of a compiled call asked for ``wanted``; True when
        all came. Otherwise a pair found no free slot: more slots, and the caller goes on.
        """
        self.samples_produced += count
        slots = self._slots
        if slots.counters[N_RECORD_GROW]:
            # (a pair admitted since may be being recorded: keep its rows)
            slots.counters[N_RECORD_GROW] = 0
            grown = np.zeros((2 * slots.record.shape[0], R_SIZE))
            grown[:slots.record.shape[0]] = slots.record
            self._slots = slots._replace(record=grown)
        if count >= wanted:
            return True
        slots.counters[N_FULL] = 0
        self._fit_slots(extra=slots.ints.shape[0])
        return False

    def _warm_start(self, speed: float, p_in: float, p_out: float) -> None:
        """Put the cells that already exist at the start on their solution."""
        self._warm = True
        omega = speed if speed != 0.0 else self._model.params.speed
        if abs(omega) < REST_SPEED:
            omega = 0.0
        self._inputs = Inputs(omega, p_in, p_out)
        while not _kernels.warm_start(self._inputs, self._table, TOLERANCE, self._slots):
            self._slots.ints[:] = 0
            self._slots.counters[N_FULL] = 0
            self._fit_slots(extra=self._slots.ints.shape[0])


def _same_pair_model(a: PressureModel | None, b: PressureModel) -> bool:
    """Whether the pairs of ``a`` and ``b`` follow the same equations (the same constants and
    groove tables: a model that differs only in the outlet circuit or the port pressures).
    """
    return a is not None and np.array_equal(a.constants, b.constants) and \
        all(np.array_equal(x, y) for x, y in zip(a.tables, b.tables))
