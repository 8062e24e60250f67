"""Scenarios of the pure-Python twins: the same code run without numba (``IGP_SIM_NO_JIT=1``).

Every compiled kernel of igp_sim has a plain-Python twin (``jit.jit`` returns the undecorated
function when numba is unavailable or ``IGP_SIM_NO_JIT=1`` is set). Each scenario below is a
function of no arguments returning plain data (numbers, strings, arrays); a test runs it in
its own process (compiled) and compares with the same scenario in the twin run: one process
with ``IGP_SIM_NO_JIT=1`` that runs every scenario once per test session (the ``pure_python``
fixture of conftest.py: the scenario's name -> its result). Scenarios that only make sense
without numba (a solver starved of Newton iterations by changing module constants) run only
there.

    python test/twins.py OUT.pickle    # what the fixture runs (with IGP_SIM_NO_JIT=1)
"""

from __future__ import annotations

import json
import math
import pickle
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

#: name -> scenario, in definition order
SCENARIOS: dict[str, Callable[[], Any]] = {}


def scenario(function: Callable[[], Any]) -> Callable[[], Any]:
    """Register ``function`` as a scenario of the twin run (under its own name)."""
    SCENARIOS[function.__name__] = function
    return function


@scenario
def stream_steps() -> dict[str, Any]:
    """A stream through forward, speed and pressure steps, a new model, a stop, reverse and
    forward again: its pressure and volume rows and its final status, angle and count."""
    from igp_sim.core.stream import PressureStream
    from igp_sim.parameters import ModelParameters

    params = ModelParameters()
    s = PressureStream(params, 20000.0, start_time=3.0, start_angle=0.1)
    chunks = [s.advance(37, 250.0, 0.0, 1e7), s.advance(40, 250.0, 0.0, 1e7),
              s.advance(30, 400.0, 0.0, 1e7), s.advance(25, 400.0, 2e5, 1.2e7)]
    s.set_parameters(params.replace(backlash=4e-5))
    chunks += [s.advance(60, 400.0, 2e5, 1.2e7), s.advance(5, 0.0, 2e5, 1.2e7),
               s.advance(60, -300.0, 2e5, 1.2e7), s.advance(40, 300.0, 0.0, 1e7)]
    rows = np.vstack([np.vstack([c.pressure_rows().T, c.volume_rows().T[2:]]).T
                      for c in chunks])
    return {'rows': rows, 'status': s.status, 'angle': s.angle, 'n': s.samples_produced}


def _newton_run(mode: str) -> dict[str, Any]:
    """Six 20-sample chunks at alternating speeds with the stepper's constants changed by
    ``mode`` ('normal', 'starved': Newton gets 2 iterations; 'broken': no retry shorter is
    possible and Newton has 1 iteration), counting TR-BDF2 calls and unconverged ones; then,
    the constants restored, one more chunk: status and failures after."""
    from igp_sim.core import stepping, trbdf2
    from igp_sim.core.stream import PressureStream
    from igp_sim.parameters import ModelParameters

    # (module, name): the TR-BDF2 stage machinery and its constants, the stepper's shortest step
    places = ((trbdf2, 'trbdf2_step'), (stepping, 'MIN_STEP_TIME'),
              (trbdf2, 'NEWTON_ITERATIONS'), (trbdf2, 'LAYER_ITERATIONS'))
    saved = {name: (module, getattr(module, name)) for module, name in places}
    calls = [0, 0]
    step = saved['trbdf2_step'][1]

    def counted(*args: Any) -> Any:
        out = step(*args)
        calls[0] += 1
        calls[1] += not out[5]
        return out

    def restore(names: Any) -> None:
        for name in names:
            module, value = saved[name]
            setattr(module, name, value)

    try:
        trbdf2.trbdf2_step = counted
        if mode == 'starved':
            trbdf2.NEWTON_ITERATIONS = 2
        elif mode == 'broken':
            stepping.MIN_STEP_TIME = 1.0
            trbdf2.NEWTON_ITERATIONS = trbdf2.LAYER_ITERATIONS = 1
        s = PressureStream(ModelParameters(), 20000.0)
        rows = [s.advance(20, 200.0 if i % 2 else 150.0, 0.0, 1e7).pressure_rows()
                for i in range(6)]
        out = {'failures': s.failures, 'status': s.status, 'calls': list(calls),
               'rows': np.vstack(rows)}
        restore(('MIN_STEP_TIME', 'NEWTON_ITERATIONS', 'LAYER_ITERATIONS'))
        s.advance(20, 150.0, 0.0, 1e7)
        out['status_after'] = s.status
        out['failures_after'] = s.failures
        return out
    finally:
        restore(saved)


@scenario
def newton_normal() -> dict[str, Any]:
    """``_newton_run('normal')`` (pure Python only: the constants are read at call time)."""
    return _newton_run('normal')


@scenario
def newton_starved() -> dict[str, Any]:
    """``_newton_run('starved')``."""
    return _newton_run('starved')


@scenario
def newton_broken() -> dict[str, Any]:
    """``_newton_run('broken')``."""
    return _newton_run('broken')


def instrument_input() -> np.ndarray:
    """2000 samples of two channels with a gap of missing values in the second."""
    x = np.random.default_rng(4).normal(1e7, 3e6, (2000, 2))
    x[50:60, 1] = np.nan
    return x


@scenario
def instrument_two_messages() -> np.ndarray:
    """The bench instrument's readings (test_instrument's sensing transducer) of
    ``instrument_input()`` given in two messages (777 samples, then the rest)."""
    from test_instrument import FS, SENSE_SETTINGS

    from igp_sim.instrument import Instrument

    x = instrument_input()
    i = Instrument(SENSE_SETTINGS, FS)
    return np.concatenate([i.process(0, x[:777]), i.process(777, x[777:])])


@scenario
def instrument_per_channel() -> np.ndarray:
    """The readings of ``instrument_input()`` through p1 and p2 with settings of their own
    (test_instrument_channels' ``VALUES``)."""
    from test_instrument_channels import FS, VALUES

    from igp_sim.instrument import Instrument, TransducerSettings

    return Instrument(TransducerSettings.from_parameters(VALUES), FS).process(
        0, instrument_input())


@scenario
def held_rows() -> tuple[Any, ...]:
    """Rows of ``advance_rows`` with non-finite pressures put in and held by
    ``hold_nonfinite``: (hold.ENABLED, p, v, the hold's result, the last finite values)."""
    from igp_sim.core import hold
    from igp_sim.core.pressure import PressureModel
    from igp_sim.core.stream import PressureStream
    from igp_sim.parameters import ModelParameters

    p, v = np.zeros((60, 4)), np.zeros((60, 5))
    s = PressureStream(PressureModel.build(ModelParameters()), 2e4)
    s.advance_rows(30, 157.0, 0.0, 1e7, p, v, 10, 99)
    s.advance_rows(20, 300.0, 0.0, 1e7, p, v, 40, 129)
    p[[13, 19], 2] = np.nan
    p[17, 3] = np.inf
    last = np.array([math.nan, 5.0])
    held = hold.hold_nonfinite(p, v, last, -1.0)
    return hold.ENABLED, p, v, held, last


@scenario
def warm_up_messages() -> list[str]:
    """What ``startup.warm_up`` logs (info and warning alike) for a 20 kHz stream."""
    from igp_sim.core import startup
    from igp_sim.parameters import ModelParameters

    out: list[str] = []
    startup.warm_up(ModelParameters(), 20000.0, 20, [150.0, 0.0, 1e7], out.append, out.append)
    return out


def run_all() -> dict[str, Any]:
    """Every scenario's result, by name."""
    return {name: function() for name, function in SCENARIOS.items()}


if __name__ == '__main__':
    results = run_all()
    Path(sys.argv[1]).write_bytes(pickle.dumps(results))
    print(json.dumps(sorted(results)))
