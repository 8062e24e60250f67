"""pump_node's compiled publishing loop without ROS: a Python C callback stands in for
rcl_publish_serialized_message. The loop's samples equal advance_rows', messages go out once
due and in order, and it returns to Python for every reason it documents."""

from __future__ import annotations

import ctypes
import math
import threading
import time
from fractions import Fraction

import numpy as np
import pytest

from igp_sim.core import jit
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream import PressureStream
from igp_sim.instrument import Instrument, TransducerSettings, parse_faults
from igp_sim.nodes import publishing_loop as L
from igp_sim.nodes.schedule import SampleGrid
from igp_sim.parameters import ModelParameters

pytestmark = pytest.mark.skipif(not jit.ENABLED, reason='the loop is compiled code')

RATE = 20_000.0
N = 20
SPEED, P_IN, P_OUT = 314.0, 2e5, 1e7
PUBLISH = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64)


class Recorder:
    """The publish callback: each call's publisher id, CLOCK_REALTIME and message bytes."""

    def __init__(self, fail_after: int | None = None) -> None:
        self.calls: list[tuple[int, int, bytes]] = []
        self.fail_after = fail_after
        self.callback = PUBLISH(self._publish)
        self.address = ctypes.cast(self.callback, ctypes.c_void_p).value

    def _publish(self, publisher: int, message: int, _allocation: int) -> int:
        words = np.ctypeslib.as_array((ctypes.c_uint64 * 2).from_address(message))
        data = ctypes.string_at(int(words[0]), int(words[1]))
        self.calls.append((publisher, time.clock_gettime_ns(time.CLOCK_REALTIME), data))
        return 7 if self.fail_after is not None and len(self.calls) > self.fail_after else 0


@pytest.fixture(scope='module')
def model() -> PressureModel:
    return PressureModel.build(ModelParameters())


class Setup:
    """A warm stream, message buffers over bytearrays and the loop's state, the grid started
    ``start_in`` s from now; message 0 already produced by advance_rows (as the runtime
    does before the loop takes over)."""

    def __init__(self, model: PressureModel, recorder: Recorder, start_in: float = 0.0,
                 max_messages: int = 10, tolerance_s: float = 0.5) -> None:
        self.stream = PressureStream(model, RATE)
        self.buffers = [bytearray(8 * N * k) for k in (4, 5)]
        self.rows = [np.frombuffer(b).reshape(N, k) for b, k in zip(self.buffers, (4, 5))]
        self.stream.advance_rows(N, SPEED, P_IN, P_OUT, *self.rows, 0, 0)
        self.start_ns = time.clock_gettime_ns(time.CLOCK_REALTIME) + round(start_in * 1e9)
        self.state = L.LoopState(self.start_ns, *L.exact_grid(RATE), N, round(tolerance_s * 1e9),
                                 max_messages, 100_000_000, recorder.address)
        self.state.io[L.NEXT] = N
        self.state.io[L.FIRST] = self.stream.samples_produced
        self.words = [L.serialized_message(b) for b in self.buffers]
        self.last_good = np.full(2, math.nan)
        self.sensor: tuple | None = None

    def use_sensor(self, instrument: Instrument, first: int) -> None:
        """Run ``instrument``'s transducer in the loop (``grid[SENSE]``), on its state."""
        end = first + N * int(self.state.grid[L.MAX_MESSAGES])
        self.sensor = instrument.loop_sensor(first, end)
        assert self.sensor is not None

    def run(self) -> int:
        return self.state.run(self.stream.hand_over(N, SPEED, P_IN, P_OUT),
                              L.Messages.of((0, 1), [w.ctypes.data for w in self.words],
                                            *self.rows),
                              self.last_good, P_IN, self.sensor)


def reference(model: PressureModel, messages: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Messages 1 .. ``messages`` as advance_rows writes them."""
    stream = PressureStream(model, RATE)
    rows = [np.zeros((N, 4)), np.zeros((N, 5))]
    out = []
    for m in range(messages + 1):
        stream.advance_rows(N, SPEED, P_IN, P_OUT, *rows, 0, m * N)
        if m:
            out.append((rows[0].copy(), rows[1].copy()))
    return out


@pytest.mark.parametrize('rate', [20_000.0, 100_000.0, 44_100.0, 12_345.5, 1e6 / 3])
def test_due_times_are_the_sample_grid(rate: float) -> None:
    exact = L.exact_grid(rate)
    if exact is None:  # the fraction of 1e6/3 as a double is too long: Python publishes
        assert Fraction(rate).denominator > 2 ** 20
        return
    start = 1_797_000_000_123_456_789
    grid = SampleGrid(rate, start)
    state = L.LoopState(start, *exact, N, 0, 1, 1, 0)
    for k in (0, 1, 2, 19, 399, 10 ** 6 + 7, 10 ** 9 + 3, 3 * 10 ** 11 + 11):
        assert L.due_ns(state.grid, k) == grid.time_ns(k)


def test_messages_are_advance_rows_bytes_published_once_due(model: PressureModel) -> None:
    recorder = Recorder()
    setup = Setup(model, recorder)
    assert setup.run() == L.LIMIT
    io = setup.state.io
    assert io[L.MESSAGES] == 10 and io[L.NEXT] == 11 * N and io[L.HELD] == 0
    assert io[L.FIRST] == 11 * N and io[L.COMPUTE_NS] > 0
    assert [c[0] for c in recorder.calls] == [0, 1] * 10  # pressure, then volume
    grid = SampleGrid(RATE, setup.start_ns)
    for m, (p_rows, v_rows) in enumerate(reference(model, 10)):
        (_, sent, p_bytes), (_, _, v_bytes) = recorder.calls[2 * m:2 * m + 2]
        assert p_bytes == p_rows.tobytes() and v_bytes == v_rows.tobytes()
        due = grid.time_ns((m + 2) * N - 1)  # its last sample
        assert due <= sent < due + 50_000_000
    done = setup.stream.take_back(int(io[L.FIRST]) - setup.stream.samples_produced, 0, 0)
    assert done and setup.stream.samples_produced == 11 * N


SENSOR = TransducerSettings(bandwidth=1500.0, damping=0.6, noise=2e4, seed=11, resolution=500.0,
                            range_min=-1e5, range_max=2.5e7, offset=3e3, gain=1.02)


def test_with_a_transducer_the_messages_are_the_instruments_readings(model) -> None:
    """The loop runs the transducer on p1, p2 after the hold, on the instrument's own filter
    state: the bytes the Python path publishes (advance_rows, then Instrument.process), and
    the instrument's state goes on from where the loop left it."""
    live = Instrument(SENSOR, RATE)
    python = Instrument(SENSOR, RATE)
    messages = reference(model, 12)
    # message 0 went out from Python before the loop (as in the node); message 11 after it
    first = np.zeros((N, 4))
    PressureStream(model, RATE).advance_rows(N, SPEED, P_IN, P_OUT, first, np.zeros((N, 5)),
                                             0, 0)
    live.process(0, first[:, 2:4])
    python.process(0, first[:, 2:4])
    recorder = Recorder()
    setup = Setup(model, recorder)
    setup.use_sensor(live, N)
    assert setup.run() == L.LIMIT
    for m, (p_rows, v_rows) in enumerate(messages[:10]):
        p_rows[:, 2:4] = python.process((m + 1) * N, p_rows[:, 2:4])
        (_, _, p_bytes), (_, _, v_bytes) = recorder.calls[2 * m:2 * m + 2]
        assert p_bytes == p_rows.tobytes() and v_bytes == v_rows.tobytes()
    # (readings, not the ideal pressures: whole counts of 500 Pa, and not the ideal values)
    readings = np.frombuffer(recorder.calls[-2][2]).reshape(N, 4)[:, 2:4]
    ideal = reference(model, 10)[9][0][:, 2:4]
    assert np.all(np.isfinite(readings)) and np.all(np.fmod(readings, 500.0) == 0.0)
    assert np.max(np.abs(readings - ideal)) > 1e4
    p_rows = messages[10][0]
    np.testing.assert_array_equal(live.process(11 * N, p_rows[:, 2:4].copy()),
                                  python.process(11 * N, p_rows[:, 2:4].copy()))


def test_a_fault_or_a_change_ahead_keeps_the_transducer_out_of_the_loop() -> None:
    """loop_sensor says no while a fault's window or a scheduled change falls in the run."""
    fault = '[{kind: offset, channel: p1, value: 100000, start: 0.5, duration: 0.1}]'
    instrument = Instrument(SENSOR, RATE, parse_faults(fault, 0.0))
    k0, k1 = round(0.5 * RATE), round(0.6 * RATE)
    assert instrument.loop_sensor(0, k0) is not None  # before the fault
    assert instrument.loop_sensor(k0 - 1, k0 + 1) is None
    assert instrument.loop_sensor(k1, k1 + 100) is not None  # after it
    instrument.schedule(k1 + 50, TransducerSettings())
    assert instrument.loop_sensor(k1, k1 + 50) is not None
    assert instrument.loop_sensor(k1, k1 + 51) is None


def test_a_call_from_another_thread_returns_before_the_next_message(model) -> None:
    recorder = Recorder()
    setup = Setup(model, recorder, max_messages=10_000)
    called = []

    def call() -> None:
        time.sleep(0.05)
        called.append(time.clock_gettime_ns(time.CLOCK_REALTIME))
        setup.state.call()

    thread = threading.Thread(target=call)
    thread.start()
    assert setup.run() == L.CALLED
    returned = time.clock_gettime_ns(time.CLOCK_REALTIME)
    thread.join()
    # back within 20 ms of the call (a message period is 1 ms), measured from the call itself:
    # the calling thread's 50 ms sleep may end late on a loaded machine, and then so does the
    # run, with more messages, all of them due before the call
    assert returned - called[0] < 20_000_000
    io = setup.state.io
    assert 30 <= io[L.MESSAGES]
    # every message published was due before the call
    last_due = SampleGrid(RATE, setup.start_ns).time_ns(int(io[L.NEXT]) - 1)
    assert last_due <= called[0] + 1_000_000


def test_returns_at_once_when_called_back_late_or_the_clock_went_back(model) -> None:
    recorder = Recorder()
    setup = Setup(model, recorder)
    setup.state.call()
    assert setup.run() == L.CALLED and setup.state.io[L.NEXT] == N
    setup = Setup(model, recorder, start_in=-2.0)  # message 1 is 2 s overdue
    assert setup.run() == L.LATE
    setup = Setup(model, recorder, start_in=-0.2)  # within the tolerance: caught up at once
    assert setup.run() == L.LIMIT
    setup = Setup(model, recorder)
    setup.state.io[L.LAST_NOW] = time.clock_gettime_ns(time.CLOCK_REALTIME) + 10 ** 9
    assert setup.run() == L.CLOCK_BACK
    assert recorder.calls and len(recorder.calls) == 20  # only the caught-up messages
    assert setup.state.io[L.MESSAGES] == 0


def test_sleeps_until_due_in_steps_it_can_be_called_back_from(model) -> None:
    recorder = Recorder()
    setup = Setup(model, recorder, start_in=5.0)  # nothing due for 5 s
    threading.Timer(0.25, setup.state.call).start()
    began = time.monotonic()
    assert setup.run() == L.CALLED
    assert time.monotonic() - began < 0.25 + 0.1 + 0.05  # sleeps at most MAX_SLEEP_NS
    assert not recorder.calls


def test_a_failed_publish_stops_the_loop_with_its_code(model) -> None:
    recorder = Recorder(fail_after=2)
    setup = Setup(model, recorder)
    assert setup.run() == L.PUBLISH_FAILED
    io = setup.state.io
    assert io[L.PUBLISH_RC] == 7 and io[L.MESSAGES] == 2 and io[L.NEXT] == 3 * N


def test_exercise_compiles_with_the_node_types_and_publishes_nothing(model) -> None:
    assert L.exercise(model) < 60.0
    assert jit.is_cached([L.publish_loop])
