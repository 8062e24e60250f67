"""pump_node's time bookkeeping without ROS: the exact sample grid, clock-jump decisions
(restart, clock-source switch, skip ahead on the same grid) and input events."""

from __future__ import annotations

from igp_sim.nodes.schedule import NS, InputSchedule, SampleGrid, StreamClock

RATE = 20_000.0
N = 200


def test_grid_is_exact_in_integer_ns():
    grid = SampleGrid(RATE, start_ns=5 * NS)
    assert grid.due(5 * NS - 1) == 0
    assert grid.due(5 * NS) == 1  # sample 0 at the start
    assert grid.due(5 * NS + 49_999) == 1
    assert grid.due(5 * NS + 50_000) == 2  # sample 1 at start + 50 us
    for k in (0, 1, 199, 200, 10**9 + 7):
        t = grid.time_ns(k)
        assert grid.due(t) == k + 1 and grid.due(t - 1) == k
    odd = SampleGrid(3.0, 0)  # 1/3 s is not a whole number of ns: rounded up to the due time
    assert odd.time_ns(1) == 333_333_334 and odd.due(333_333_333) == 1


def clock():
    return StreamClock(RATE, N, tolerance_ns=N * NS // 20_000, max_backlog_s=1.0)


def test_start_run_and_jump_back():
    c = clock()
    assert c.observe(0, True, 0).action == 'wait'  # sim time, no /clock yet
    d = c.observe(100 * NS, True, 0)
    assert d.action == 'start' and c.grid.start_ns == 100 * NS
    d = c.observe(100 * NS + 10**7, True, 200)
    assert d.action == 'run' and d.due == 201
    # back by less than a message period: ignored (never produced twice)
    assert c.observe(100 * NS + 10**7 - 9 * 10**6, True, 201).action == 'run'
    d = c.observe(50 * NS, True, 400)
    assert d.action == 'restart' and 'jumped back by 50.010000 s' in d.reason
    assert c.jumps_back == 1 and c.grid.start_ns == 50 * NS


def test_forward_leap_skips_ahead_on_the_same_grid():
    c = clock()
    c.observe(100 * NS, False, 0)
    # half a second behind: caught up (run), nothing skipped
    assert c.observe(100 * NS + NS // 2, False, 0).action == 'run'
    d = c.observe(3700 * NS + 1234, False, 400)  # one hour ahead
    due = c.grid.due(3700 * NS + 1234)
    assert d.action == 'skip' and d.skip_to % N == 0 and d.skip_to <= due < d.skip_to + N
    assert d.skipped == d.skip_to - 400 and c.samples_skipped == d.skipped and c.skips == 1
    assert c.grid.start_ns == 100 * NS  # same grid: t goes on, with a gap
    assert c.observe(3700 * NS + 10**7, False, d.skip_to + N).action == 'run'


def test_switching_clock_source_restarts():
    c = clock()
    c.observe(1_700_000_000 * NS, False, 0)
    d = c.observe(5 * NS, True, 400)  # use_sim_time set true, /clock at 5 s
    assert d.action == 'restart' and 'sim time' in d.reason and c.source_changes == 1
    d = c.observe(1_700_000_010 * NS, False, 400)  # and back: no 56-year catch-up
    assert d.action == 'restart' and 'system time' in d.reason and c.source_changes == 2
    c.restart_requested = 'reset'
    assert c.observe(1_700_000_011 * NS, False, 10).reason == 'reset'


def test_inputs_apply_from_their_index_never_inside_committed_samples():
    s = InputSchedule({'speed': 1.0, 'inlet_pressure': 0.0, 'outlet_pressure': 1e7})
    assert s.add(5, 'input', 'speed', 2.0) == 5
    s.commit(200)  # the producer is making samples 0..199
    assert s.add(150, 'input', 'speed', 3.0) == 200  # lands after them
    assert s.add(120, 'input', 'outlet_pressure', 5e6) == 200  # order kept
    assert s.latest('speed') == 3.0 and s.inputs['speed'] == 1.0
    assert s.next_index(200) == 5
    assert s.take(4) == [] and s.inputs['speed'] == 1.0
    s.take(5)
    assert s.inputs['speed'] == 2.0 and s.next_index(200) == 200
    s.add(0, 'model', '', 'M')
    assert s.reset(0) == [(200, 'model', '', 'M')]
    assert s.inputs == {'speed': 3.0, 'inlet_pressure': 0.0, 'outlet_pressure': 5e6}


def test_a_producer_falling_behind_is_not_reported_as_a_clock_leap():
    """A backlog that grew while each reading moved on by a little (the producer was slow)
    skips ahead like a leap, but says that the stream fell behind; a real leap says so."""
    c = clock()
    c.observe(100 * NS, False, 0)
    now, decision = 100 * NS, None
    for _ in range(30):  # readings 50 ms apart, nothing produced meanwhile
        now += NS // 20
        decision = c.observe(now, False, 0)
        if decision.action == 'skip':
            break
    assert decision.action == 'skip' and 'fell' in decision.reason
    assert 'behind the clock (producing slower than real time)' in decision.reason
    assert 'leapt' not in decision.reason and c.falls_behind == 1 and c.skips == 1
    d = c.observe(now + 3600 * NS, False, decision.skip_to)
    assert d.action == 'skip' and d.reason.startswith('the clock leapt ahead by')
    assert c.falls_behind == 1 and c.skips == 2
