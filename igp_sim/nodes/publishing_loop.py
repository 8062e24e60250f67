"""pump_node's steady state as one compiled loop: sleep until a message is due, write its
samples straight into the serialized messages, publish them, again, with no Python in between.

In steady state (system time, constant inputs, a processor that passes the messages through
or applies only its transducer) pump_node's production thread hands the stream to
``publish_loop``, a numba function that releases the GIL and runs up to ``max_messages``
messages (about 0.1 s) on its own. For each message it reads ``CLOCK_REALTIME`` (the clock of
ROS system time), sleeps with ``clock_nanosleep`` until the last sample is due on the node's
sample grid, calls the stream's compiled kernel (``PressureStream.rows_kernel``) into the
message buffers, holds non-finite pressures (``hold_nonfinite``), runs the bench's transducer
on p1, p2 if it has one (``grid[SENSE]``: ``sensor_kernel.sense``, the arithmetic
``Transducer`` runs in Python, on the same state) and publishes the messages (pressure,
volume and, when the node publishes it, delivery) through a C function pointer
(``rcl_publish_serialized_message``). Per message that is the work and the
middleware's call, nothing else: no interpreter, no GIL, no executor. Faults, ``pressure_true``
and held-back messages stay with Python.

Python runs it through ``LoopState.run(stream, messages, last_good, fallback, sensor)``, with
the stream's compiled state from ``PressureStream.hand_over`` and the messages as
``Messages``; the loop itself, ``publish_loop``, takes five named bundles (``LoopArrays``,
``stream_layout.StreamState``, ``Messages``, ``Hold``, ``Sensor``).

It returns to Python, which does everything else exactly as before, whenever anything is not
steady: ``LIMIT`` (max_messages done: Python's bookkeeping runs), ``ATTENTION`` (another thread
raised ``ctrl[ATTENTION]``: an input, a parameter, a restart or stop; the flag is raised before
the due index of a change is read from the clock, and the loop reads the clock before the flag,
so a change at clock time T never misses a sample after T), ``CLOCK_BACK`` (the clock went
back), ``LATE`` (a message is overdue by more than ``TOLERANCE_NS``: Python's catch-up and skip
rules decide), ``SLOTS`` (the stream needs more slots or a longer record: the last message may
be incomplete, ``io[LAST_COUNT]`` of its samples written), ``HELD`` (non-finite pressures were
held: Python logs it) and ``PUBLISH_FAILED`` (``io[PUBLISH_RC]`` is the rcl return code).

Sample k is due at ``START_NS + ceil(k * DEN / NUM)`` ns (``SampleGrid.time_ns`` with the
grid's exact rational rate NUM / DEN samples per ns, computed as ``(k // NUM) * DEN +
ceil((k % NUM) * DEN / NUM)`` so that it cannot overflow while NUM * DEN < 2**62:
``exact_grid`` gives the pair, or None for a rate whose fraction is too long).

No rclpy here: C functions are called by address (``core.ccall``), so the loop runs and is
tested with any C function of the same signature, and it is cached like the rest of the
compiled code (an address is an argument, never a constant).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import time
from collections.abc import Sequence
from fractions import Fraction
from typing import NamedTuple

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core import stream_layout
from igp_sim.core.hold import hold_nonfinite
from igp_sim.core.jit import ENABLED, jit, specialise
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream import PressureStream, rows_kernel
from igp_sim.core.stream_layout import StreamState
from igp_sim.instrument import sensor_kernel
from igp_sim.instrument.instrument import warm_up
from igp_sim.instrument.sensor_kernel import sense
from igp_sim.instrument.transducer import ndtri_address

# ctrl: written by any thread
ATTENTION = 0
CTRL_SIZE = 1
# io: the loop's state, in and out
NEXT = 0  # stream index of the next message's first sample
FIRST = 1  # the stream's own sample count (the kernel's ``first``)
MESSAGES = 2  # messages published
HELD = 3  # non-finite pressures held
COMPUTE_NS = 4  # monotonic ns spent in the kernel and the hold
LAST_NOW = 5  # the last CLOCK_REALTIME reading, ns
LAST_COUNT = 6  # samples of the last kernel call (n unless SLOTS cut a message short)
PUBLISH_RC = 7  # return code of a failed publish
IO_SIZE = 8
# grid: fixed for a run
START_NS = 0
NUM = 1
DEN = 2
TOLERANCE_NS = 3
N = 4
MAX_MESSAGES = 5
MAX_SLEEP_NS = 6
SENSE = 7  # 1: run the transducer (``sensor_kernel.sense``) on p1, p2 of each message
GRID_SIZE = 8
# functions: C addresses
PUBLISH = 0  # int publish(void *publisher, void *serialized_message, void *allocation)
GET_TIME = 1  # int clock_gettime(clockid_t, struct timespec *)
SLEEP = 2  # int clock_nanosleep(clockid_t, int flags, const struct timespec *, ...)
NDTRI = 3  # double ndtri(double, int): the transducer's noise
# return codes
LIMIT, CALLED, CLOCK_BACK, LATE, SLOTS, HOLD, PUBLISH_FAILED = range(7)

_CLOCK_REALTIME = 0
_CLOCK_MONOTONIC = 1
_TIMER_ABSTIME = 1
_NS = 1_000_000_000

if ENABLED:
    from igp_sim.core.ccall import c_call2, c_call3, c_call4

_jit.register(__name__)


class LoopArrays(NamedTuple):
    """The arrays the loop shares with Python (``LoopState`` makes them)."""

    #: Written by any thread (``CTRL_SIZE``, int64): ``ATTENTION``.
    ctrl: np.ndarray
    #: The loop's state, in and out (``IO_SIZE``, int64): ``NEXT`` .. ``PUBLISH_RC``.
    io: np.ndarray
    #: Fixed for a run (``GRID_SIZE``, int64): ``START_NS`` .. ``SENSE``.
    grid: np.ndarray
    #: C function addresses (int64): ``PUBLISH``, ``GET_TIME``, ``SLEEP``, ``NDTRI``.
    functions: np.ndarray
    #: A ``struct timespec`` (2, int64), the clock calls' scratch.
    ts: np.ndarray


class Messages(NamedTuple):
    """The serialized messages the loop writes and publishes, in this order: pressure,
    volume and, when it is published, delivery (its rows are written either way: the stream's
    kernel writes them).
    """

    #: ``rcl_publisher_t *`` of the publishers (2 or 3, int64): pressure, volume[, delivery].
    publishers: np.ndarray
    #: ``rcl_serialized_message_t *`` of their messages (as many, int64;
    #: ``serialized_message``).
    serialized: np.ndarray
    #: The pressure message's data section (n x 4, ``PRESSURE_CHANNELS``).
    p_rows: np.ndarray
    #: The volume message's data section (n x 5, ``VOLUME_CHANNELS``).
    v_rows: np.ndarray
    #: The delivery rows (n x 5, ``DELIVERY_CHANNELS``): the delivery message's data section
    #: when it is published, else scratch.
    d_rows: np.ndarray

    @classmethod
    def of(cls, publishers: Sequence[int], serialized: Sequence[int], p_rows: np.ndarray,
           v_rows: np.ndarray, d_rows: np.ndarray | None = None) -> Messages:
        """The bundle from the publishers' and messages' addresses and the rows (the
        delivery rows, when not given, are scratch of the volume rows' shape).
        """
        if len(publishers) not in (2, 3) or len(serialized) != len(publishers):
            raise ValueError(f'2 or 3 publishers, each with its message: got '
                             f'{len(publishers)} publishers, {len(serialized)} messages')
        return cls(np.array(publishers, dtype=np.int64), np.array(serialized, dtype=np.int64),
                   p_rows, v_rows, np.empty_like(v_rows) if d_rows is None else d_rows)


class Hold(NamedTuple):
    """The guard on non-finite pressures (``hold.hold_nonfinite``)."""

    #: The last finite p1, p2 (2, float64; NaN: none yet), updated.
    last_good: np.ndarray
    #: The pressure held when there is no finite one yet, Pa.
    fallback: float


class Sensor(NamedTuple):
    """The bench's transducer (``sensor_kernel.sense``), run when ``grid[SENSE]`` is 1."""

    #: Its settings (``sensor_kernel.SIZE``; ``sensor_kernel.coefficients``).
    coefficients: np.ndarray
    #: Its filter state (2 x 2), updated.
    state: np.ndarray
    #: Its noise key (2, uint64).
    key: np.ndarray


@jit(inline=True)
def _read(functions: np.ndarray, clock: int, ts: np.ndarray) -> int:
    """The clock's time, ns.

    Parameters
    ----------
    functions : numpy.ndarray
        C function addresses (``GET_TIME``).
    clock : int
        The clock id (CLOCK_REALTIME or CLOCK_MONOTONIC).
    ts : numpy.ndarray
        A ``struct timespec`` (2, int64), overwritten.
    """
    c_call2(functions[GET_TIME], np.int32(clock), ts.ctypes.data)
    return ts[0] * _NS + ts[1]


@jit(inline=True)
def due_ns(grid: np.ndarray, k: int) -> int:
    """Clock time (ns) at which sample ``k`` is due: ``SampleGrid.time_ns``.

    Parameters
    ----------
    grid : numpy.ndarray
        The loop's grid (``START_NS``, ``NUM``, ``DEN``).
    k : int
        Stream index of the sample.
    """
    num, den = grid[NUM], grid[DEN]
    return grid[START_NS] + (k // num) * den + -(-((k % num) * den) // num)


@jit(nogil=True)
def publish_loop(loop: LoopArrays, stream: StreamState, messages: Messages, hold: Hold,
                 sensor: Sensor) -> int:
    """Publish messages at their due times until something needs Python (the module
    docstring); the return code says what. With ``grid[SENSE]`` the transducer turns p1, p2
    into readings after the hold, as the bench instrument does in Python.

    Parameters
    ----------
    loop : LoopArrays
        The loop's control, state, grid, C functions and scratch (``io`` updated).
    stream : StreamState
        The stream (``PressureStream.hand_over``), moved on by what the loop produces.
    messages : Messages
        The messages: the stream's samples go into their rows, then each is published.
    hold : Hold
        The guard on non-finite pressures (its ``last_good`` updated).
    sensor : Sensor
        The transducer (its filter state updated), read only with ``grid[SENSE]``.
    """
    ctrl = loop.ctrl
    io = loop.io
    grid = loop.grid
    functions = loop.functions
    ts = loop.ts
    p_rows = messages.p_rows
    v_rows = messages.v_rows
    counters = stream.slots.counters
    n = grid[N]
    done = 0
    while done < grid[MAX_MESSAGES]:
        k = io[NEXT]
        due = due_ns(grid, k + n - 1)
        now = _read(functions, _CLOCK_REALTIME, ts)
        if now < io[LAST_NOW]:
            return CLOCK_BACK
        io[LAST_NOW] = now
        if ctrl[ATTENTION]:  # (read after the clock: see the module docstring)
            return CALLED
        if now < due:
            wake = min(due, now + grid[MAX_SLEEP_NS])
            ts[0] = wake // _NS
            ts[1] = wake % _NS
            c_call4(functions[SLEEP], np.int32(_CLOCK_REALTIME), np.int32(_TIMER_ABSTIME),
                    ts.ctypes.data, 0)
            continue
        if now - due > grid[TOLERANCE_NS]:
            return LATE
        began = _read(functions, _CLOCK_MONOTONIC, ts)
        count = rows_kernel(n, io[FIRST], stream, k, p_rows, v_rows, messages.d_rows, 0)
        io[FIRST] += count
        io[LAST_COUNT] = count
        if count < n:
            io[COMPUTE_NS] += _read(functions, _CLOCK_MONOTONIC, ts) - began
            return SLOTS
        held = hold_nonfinite(p_rows, v_rows, hold.last_good, hold.fallback)
        if grid[SENSE]:
            sense(p_rows[:, 2:4], k, sensor.coefficients, sensor.state, sensor.key,
                  functions[NDTRI])
        io[COMPUTE_NS] += _read(functions, _CLOCK_MONOTONIC, ts) - began
        io[NEXT] = k + n
        io[HELD] += held
        done += 1
        for m in range(messages.publishers.shape[0]):
            rc = c_call3(functions[PUBLISH], messages.publishers[m], messages.serialized[m], 0)
            if rc != 0:
                io[PUBLISH_RC] = rc
                io[MESSAGES] += 1
                return PUBLISH_FAILED
        io[MESSAGES] += 1
        if counters[stream_layout.N_RECORD_GROW]:
            return SLOTS
        if held:
            return HOLD
    return LIMIT


#: ``publish_loop``'s sensor when ``grid[SENSE]`` is 0 (not read)
NO_SENSOR = Sensor(np.zeros(sensor_kernel.SIZE), np.full((2, 2), math.nan),
                   np.zeros(2, np.uint64))


def exact_grid(sample_rate: float) -> tuple[int, int] | None:
    """``(NUM, DEN)``: ``sample_rate`` in samples per ns as a reduced fraction, or None when
    ``NUM * DEN`` reaches 2**62 (the loop's integer arithmetic could overflow).
    """
    fraction = Fraction(sample_rate) / _NS
    num, den = fraction.numerator, fraction.denominator
    return (num, den) if num * den < 2 ** 62 else None


def libc_functions() -> tuple[int, int]:
    """Addresses of ``clock_gettime`` and ``clock_nanosleep`` in the C library."""
    libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6')
    return (ctypes.cast(libc.clock_gettime, ctypes.c_void_p).value,
            ctypes.cast(libc.clock_nanosleep, ctypes.c_void_p).value)


def serialized_message(buffer: bytearray) -> np.ndarray:
    """An ``rcl_serialized_message_t`` (``rcutils_uint8_array_t``: buffer, length, capacity
    and an allocator the publisher never uses) over ``buffer``, as 8 uint64 words; the
    caller keeps both alive and ``buffer`` its size.
    """
    address = ctypes.addressof((ctypes.c_char * len(buffer)).from_buffer(buffer))
    words = np.zeros(8, dtype=np.uint64)
    words[0], words[1], words[2] = address, len(buffer), len(buffer)
    return words


class LoopState:
    """The arrays ``publish_loop`` shares with Python, for one stream's grid, and its call.

    ``ctrl`` may be raised from any thread (``call()``); ``io`` is the loop's state; ``grid``
    and ``functions`` are fixed. ``run`` runs the loop.
    """

    def __init__(self, start_ns: int, num: int, den: int, n: int, tolerance_ns: int,
                 max_messages: int, max_sleep_ns: int, publish: int) -> None:
        self.ctrl = np.zeros(CTRL_SIZE, dtype=np.int64)
        self.io = np.zeros(IO_SIZE, dtype=np.int64)
        self.grid = np.zeros(GRID_SIZE, dtype=np.int64)
        self.grid[[START_NS, NUM, DEN, TOLERANCE_NS, N, MAX_MESSAGES, MAX_SLEEP_NS]] = (
            start_ns, num, den, tolerance_ns, n, max_messages, max_sleep_ns)
        self.functions = np.array((publish, *libc_functions(), ndtri_address()),
                                  dtype=np.int64)
        self.ts = np.zeros(2, dtype=np.int64)
        self.io[LAST_NOW] = -2 ** 62
        self.arrays = LoopArrays(self.ctrl, self.io, self.grid, self.functions, self.ts)
        self._entries: dict[tuple, tuple] = {}  # publish_loop compiled for the arguments (run)

    def call(self) -> None:
        """Make the loop return to Python before its next message (any thread)."""
        self.ctrl[ATTENTION] = 1

    def run(self, stream: StreamState, messages: Messages, last_good: np.ndarray,
            fallback: float, sensor: Sequence[np.ndarray] | None = None) -> int:
        """Run ``publish_loop`` from ``io[NEXT]`` (the caller sets ``io``) until it returns;
        its return code (``LIMIT`` .. ``PUBLISH_FAILED``).

        ``stream`` is ``PressureStream.hand_over``'s state (afterwards the caller accounts
        with ``PressureStream.take_back``); ``messages`` the messages; ``last_good`` and
        ``fallback`` the hold's (``hold.hold_nonfinite``); ``sensor`` the transducer's
        ``(coefficients, state, key)`` to run on each message's p1, p2, or None.
        """
        self.grid[SENSE] = sensor is not None
        sensing = NO_SENSOR if sensor is None else Sensor(*sensor)
        hold = Hold(last_good, float(fallback))
        # numba types a NamedTuple argument in Python, field by field (about 0.2 ms for these,
        # a few % of pump_node's CPU at 10 runs a second): the compiled code for these types
        # is called directly, found by the arrays the caller passes (a stream's state has
        # the same types whatever its stream)
        key = (id(messages), id(last_good), *map(id, sensing))
        held = self._entries.get(key)
        if held is None:
            if len(self._entries) >= 8:
                self._entries.clear()
            entry = specialise(publish_loop, self.arrays, stream, messages, hold, sensing)
            held = self._entries[key] = (messages, last_good, sensing, entry)
        return held[3](self.arrays, stream, messages, hold, sensing)



def exercise(model: PressureModel, sample_rate: float = 20_000.0, n: int = 20) -> float:
    """Compile ``publish_loop`` and the transducer's kernels (or load them from the cache)
    with the argument types of pump_node (rows over a bytearray, as its message buffers are),
    publishing nothing: the wall time it took, s.
    """
    began = time.perf_counter()
    warm_up()  # the bench instrument's transducer in Python
    stream = PressureStream(model, sample_rate)
    rows = [np.frombuffer(bytearray(8 * n * k)).reshape(n, k) for k in (4, 5, 5)]
    stream.advance_rows(n, 50.0 * math.pi, 0.0, 1e7, *rows[:2], delivery_rows=rows[2])
    num, den = exact_grid(sample_rate)
    state = LoopState(0, num, den, n, 1, 1, 1, 0)
    state.call()  # back at once
    words = [serialized_message(bytearray(8)) for _ in range(3)]
    state.run(stream.hand_over(n, 50.0 * math.pi, 0.0, 1e7),
              Messages.of((0, 0, 0), [w.ctypes.data for w in words], *rows),
              np.full(2, math.nan), 0.0)
    return time.perf_counter() - began
