"""Real-time factor and accuracy of the stream integrator against a scipy Radau reference.

    python benchmarks/integrator.py          # a readable table
    python benchmarks/integrator.py --json   # one JSON object: "3000", "6000" (rpm), "ramp",
                                             # "rest" (speeds near 0, rad/s), "alternating",
                                             # "messages"
    python benchmarks/integrator.py --messages-only   # only "messages" (about 30 s)
    python benchmarks/integrator.py --peak-table      # only the per-cycle peak errors of
                                                      # seven cases at 1000-6000 rpm

For each speed (paper case iii, the default parameters: backlash 0.06 mm, grooves at 0.5 pi m;
20 kHz, every sample produced, chunks of 200 samples as pump_node asks for them):

- ``rtf``: simulated seconds per CPU second of ``PressureStream.advance`` (one core, CPU time
  of this process, best of several repeats: the machine is shared);
- ``baseline_rtf``: the same for the reference below, over a shorter run;
- ``ratio``: rtf / baseline_rtf;
- ``peak_error``: the largest relative difference between the stream's and the reference's
  per-cycle peaks of p1 and p2 over that run (same samples, same speed profile).

The reference (``reference_run`` of ``test/radau_reference.py``, the tests' own oracle, computed
afresh here) solves the same equations (``kernel.pressure_rates``) with
scipy's ``solve_ivp`` Radau, rtol 1e-10, analytic Jacobian, for every tooth pair over its
life, restarted at every speed change and every birth or death, and read at the sample times
(dense output); it follows the stream's conventions (cells born at the outlet pressure, each
channel from the most recently born cell, warm start at the first speed). ``ramp`` is the
same comparison over a speed ramp 500 -> 6000 rpm (speed stepped every 20 samples).
``alternating`` is a fault case: the speed alternating 100/200 rad/s every 2
samples and the outlet pressure stepping 10/20 MPa every 40, against Radau (rtol 1e-8), with
``max_error``, the largest difference at any sample relative to the peak.

``rest``: the real-time factor at speed 0 and near it (1e-12, 1e-9, -1e-9 rad/s), beside
1500 rpm: a standing pump must be the cheapest case. The table also gives the start-up time
of a fresh process (compiled code already cached).

``messages``: the CPU time of one message's samples as pump_node produces them,
``PressureStream.advance_rows(n, w, 0, 10 MPa, ...)`` at 1 kHz publishing (20 samples at
20 kHz for w = 157, 314 and 628 rad/s; 100 samples at 100 kHz for 628 rad/s; and 20 at rest),
in microseconds (``time.thread_time``, the median of the calls, the least of three such runs:
the machine is shared): ``warm``, called back to back,
and ``cold``, called once per ms with a ``time.sleep`` between (as pump_node does: caches and
predictors have gone cold), each for the default stream (a tooth pair's life replayed at
constant inputs) and for ``replay=False`` (every pair integrated), default parameters.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO), str(REPO / 'test')]  # the reference lives beside the tests

from radau_reference import RPM, SAMPLE_RATE, Segment, alternating, constant, ramp  # noqa: E402
from radau_reference import reference_run as cached_reference_run  # noqa: E402
from stream_check import cycle_peak_errors, peak_error, stream_run  # noqa: E402

from igp_sim.core.pressure import PressureModel  # noqa: E402
from igp_sim.core.stream import PressureStream  # noqa: E402
from igp_sim.paper_reference import PAPER_CASES  # noqa: E402
from igp_sim.parameters import ModelParameters  # noqa: E402


def reference_run(model: PressureModel, segments: Sequence[Segment], rtol: float = 1e-10
                  ) -> tuple[dict[str, np.ndarray], float]:
    """The Radau reference computed here (its CPU time is a figure of this benchmark)."""
    return cached_reference_run(model, segments, rtol=rtol, cache=False)

#: The accuracy table's cases (ModelParameters fields over the defaults) and speeds, rpm.
PEAK_TABLE_CASES = {
    'i: backlash 0, no grooves (sealed, 1.1 GPa)':
        dict(backlash=0.0, groove_outlet_edge=-1.0, groove_inlet_edge=-1.0),
    'ii: backlash 0.06 mm, no grooves (0.39 GPa)':
        dict(backlash=6e-5, groove_outlet_edge=-1.0, groove_inlet_edge=-1.0),
    'iii: defaults (grooves at 0.5 pi m)': dict(),
    'z 17/23, x 0.3/0.4, m 2 mm, grooves 0.5 pi m':
        dict(teeth_pinion=17, teeth_ring=23, shift_pinion=0.3, shift_ring=0.4, module=0.002,
             groove_outlet_edge=0.5 * math.pi * 0.002, groove_inlet_edge=0.5 * math.pi * 0.002),
    'iii at 2 MPa outlet': dict(outlet_pressure=2e6),
    'iii at 0.2 MPa inlet': dict(inlet_pressure=2e5),
    'iii, grooves at 0.4 pi m':
        dict(groove_outlet_edge=0.4 * math.pi * 0.003, groove_inlet_edge=0.4 * math.pi * 0.003),
}
PEAK_TABLE_RPM = (1000, 2000, 3000, 4500, 6000)


def print_peak_table(periods: float) -> None:
    """The markdown table of ``cycle_peak_errors`` over PEAK_TABLE_CASES x PEAK_TABLE_RPM."""
    print('| case | ' + ' | '.join(f'{rpm} rpm' for rpm in PEAK_TABLE_RPM) + ' |')
    print('|---|' + '---|' * len(PEAK_TABLE_RPM))
    for label, fields in PEAK_TABLE_CASES.items():
        model = PressureModel.build(ModelParameters().replace(**fields))
        errors = [cycle_peak_errors(model, rpm, periods)[0] for rpm in PEAK_TABLE_RPM]
        print(f'| {label} | ' + ' | '.join(f'{e * 100:.2f} %' for e in errors) + ' |',
              flush=True)


def best_rtf(model: PressureModel, segments: Sequence[Segment], repeats: int) -> float:
    """Simulated seconds per CPU second of the stream, best of ``repeats``."""
    seconds = (sum(n for n, *_ in segments) - 1) / SAMPLE_RATE
    stream_run(model, segments[:2])  # compile / load the compiled code
    return max(seconds / stream_run(model, segments)[1] for _ in range(repeats))


#: Speeds of the rest case, rad/s (1500 rpm for comparison).
REST_SPEEDS = (0.0, 1e-12, 1e-9, -1e-9, 1500 * RPM)


def rest_rtf(model: PressureModel, seconds: float, repeats: int) -> dict[str, float]:
    """Real-time factor at each of REST_SPEEDS (keys: the speed in rad/s, as %g)."""
    out = {}
    for w in REST_SPEEDS:
        segments = [(n, w, p_in, p_out) for n, _, p_in, p_out in constant(0.0, seconds)]
        out[f'{w:g}'] = best_rtf(model, segments, repeats)
    return out


def alternating_errors(model: PressureModel, samples: int) -> dict[str, float]:
    """peak_error and max_error (largest error at any sample / peak) of ``alternating``
    against Radau (rtol 1e-8)."""
    segments = alternating(samples)
    fast, _ = stream_run(model, segments)
    ref, _ = reference_run(model, segments, rtol=1e-8)
    worst = 0.0
    for name in ('p1', 'p2'):
        ok = np.isfinite(ref[name]) & np.isfinite(fast[name])
        peak = np.nanmax(np.abs(ref[name]))
        worst = max(worst, float(np.max(np.abs(fast[name][ok] - ref[name][ok])) / peak))
    return {'peak_error': peak_error(model, fast, ref), 'max_error': worst}


def measure(model: PressureModel, rtf_segments: Sequence[Segment],
            ref_segments: Sequence[Segment], repeats: int) -> dict[str, float]:
    """rtf, baseline_rtf, ratio and peak_error of one speed profile."""
    rtf = best_rtf(model, rtf_segments, repeats)
    fast, _ = stream_run(model, ref_segments)
    ref, cpu = reference_run(model, ref_segments)
    baseline = (len(ref['t']) - 1) / SAMPLE_RATE / cpu
    return {'rtf': rtf, 'baseline_rtf': baseline, 'ratio': rtf / baseline,
            'peak_error': peak_error(model, fast, ref)}


STARTUP = '''
import time
t0 = time.perf_counter()
from igp_sim.core.stream import PressureStream
from igp_sim.parameters import ModelParameters
stream = PressureStream(ModelParameters(), 20000.0)
stream.advance(1, 314.159, 0.0, 1e7)
print(time.perf_counter() - t0)
'''


def startup_seconds(repeats: int = 3) -> float:
    """Wall time of a fresh process from import to the first sample (model build, loading the
    compiled code from its cache, warm start), best of ``repeats``, s."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get('PYTHONPATH', '')) if p))
    times = []
    for _ in range(repeats):
        done = subprocess.run([sys.executable, '-c', STARTUP], env=env, capture_output=True,
                              text=True, check=True)
        times.append(float(done.stdout.strip().splitlines()[-1]))
    return min(times)


#: (label, sample rate Hz, samples per message, speed rad/s) of the message-cost cases.
MESSAGE_CASES = (('20kHz_157', 20_000.0, 20, 157.0), ('20kHz_314', 20_000.0, 20, 314.16),
                 ('20kHz_628', 20_000.0, 20, 628.32), ('100kHz_628', 100_000.0, 100, 628.32),
                 ('20kHz_rest', 20_000.0, 20, 0.0))


def message_us(model: PressureModel, rate: float, n: int, speed: float, replay: bool,
               cold: bool, calls: int) -> float:
    """Median CPU time of one ``advance_rows`` call of n samples, us (``message_costs``)."""
    stream = PressureStream(model, rate, replay=replay)
    p_rows, v_rows = np.empty((n, 4)), np.empty((n, 5))
    for _ in range(200):  # past the warm start and the first recorded life
        stream.advance_rows(n, speed, 0.0, 1e7, p_rows, v_rows)
    times = []
    for _ in range(calls):
        if cold:
            time.sleep(1e-3)
        t0 = time.thread_time()
        stream.advance_rows(n, speed, 0.0, 1e7, p_rows, v_rows)
        times.append(time.thread_time() - t0)
    return float(np.median(times)) * 1e6


def message_costs(calls: int = 1000, runs: int = 3) -> dict[str, dict[str, float]]:
    """For each of MESSAGE_CASES: warm and cold us per message, replayed and integrated."""
    model = PressureModel.build(ModelParameters())
    out = {}
    for label, rate, n, speed in MESSAGE_CASES:
        out[label] = {
            f'{kind}{suffix}': min(
                message_us(model, rate, n, speed, replay, kind == 'cold',
                           calls if kind == 'warm' else calls // 2) for _ in range(runs))
            for suffix, replay in (('', True), ('_integrated', False))
            for kind in ('warm', 'cold')}
    return out


def print_messages(costs: dict[str, dict[str, float]]) -> None:
    print('CPU per 1 ms message (advance_rows, median us; warm: back to back, cold: one call '
          'per ms after a sleep; default parameters)')
    print(f'{"case":>12} {"warm":>7} {"cold":>7} {"warm, integrated":>17} '
          f'{"cold, integrated":>17}')
    for label, r in costs.items():
        print(f'{label:>12} {r["warm"]:7.1f} {r["cold"]:7.1f} {r["warm_integrated"]:17.1f} '
              f'{r["cold_integrated"]:17.1f}')


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--seconds', type=float, default=1.0,
                        help='simulated seconds per real-time-factor repeat (default 1)')
    parser.add_argument('--repeats', type=int, default=5, help='repeats, best taken')
    parser.add_argument('--reference-seconds', type=float, default=0.01,
                        help='simulated seconds of the reference comparison (default 0.01)')
    parser.add_argument('--ramp-seconds', type=float, default=0.04,
                        help='duration of the 500 -> 6000 rpm ramp (default 0.04 s)')
    parser.add_argument('--alternating-samples', type=int, default=400,
                        help='samples of the alternating-input case (default 400; 0: skip)')
    parser.add_argument('--messages-only', action='store_true',
                        help='only the per-message CPU of advance_rows ("messages")')
    parser.add_argument('--peak-table', action='store_true',
                        help='only the per-cycle peak errors against simulate_cycle over '
                             'seven cases and five speeds, as a markdown table (about 1 min)')
    args = parser.parse_args(argv)
    if args.peak_table:
        print_peak_table(periods=6.0)
        return 0
    if args.messages_only:
        costs = message_costs()
        if args.json:
            print(json.dumps({'messages': costs}))
        else:
            print_messages(costs)
        return 0
    model = PressureModel.build(ModelParameters(**PAPER_CASES['iii']))  # constant beta
    results: dict[str, dict[str, float]] = {}
    for rpm in (3000, 6000):
        results[str(rpm)] = measure(model, constant(rpm, args.seconds),
                                    constant(rpm, args.reference_seconds), args.repeats)
    if args.ramp_seconds > 0:
        profile = ramp(500, 6000, args.ramp_seconds)
        results['ramp'] = measure(model, profile, profile, args.repeats)
    rest = rest_rtf(model, args.seconds, args.repeats)
    alternating_case = alternating_errors(model, args.alternating_samples) \
        if args.alternating_samples > 0 else None
    costs = message_costs()
    if args.json:
        print(json.dumps({**results, 'rest': rest, 'alternating': alternating_case,
                          'messages': costs}))
        return 0
    print(f'igp_sim stream integrator vs scipy Radau (rtol 1e-10), paper case iii, '
          f'{SAMPLE_RATE / 1e3:g} kHz, CPU time, best of {args.repeats}')
    print(f'{"profile":>16} {"rtf":>10} {"baseline_rtf":>13} {"ratio":>10} {"peak_error":>11}')
    for key, r in results.items():
        label = f'{key} rpm' if key != 'ramp' else '500->6000 rpm'
        print(f'{label:>16} {r["rtf"]:10.1f} {r["baseline_rtf"]:13.2e} {r["ratio"]:10.3g} '
              f'{r["peak_error"] * 100:10.3f}%')
    print('at rest and near it (rtf, same conditions): ' + ', '.join(
        f'{key} rad/s {value:.0f}' for key, value in rest.items()))
    if alternating_case:
        print(f'speed 100/200 rad/s every 2 samples, outlet 10/20 MPa every 40 '
              f'({args.alternating_samples} samples) vs Radau rtol 1e-8: peak error '
              f'{alternating_case["peak_error"] * 100:.3f}%, largest error at a sample '
              f'{alternating_case["max_error"] * 100:.2f}% of the peak')
    print_messages(costs)
    print(f'start-up (new process: import, model build, cached compiled code, first sample): '
          f'{startup_seconds():.2f} s wall')
    return 0


if __name__ == '__main__':
    sys.exit(main())
