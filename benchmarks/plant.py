"""What the pump as a plant costs: the real-time factor of the stream with delivery (flow and
torque at every sample) and with the orifice outlet circuit.

    python benchmarks/plant.py          # a readable table
    python benchmarks/plant.py --json   # one JSON object, by case and rpm

For 1500, 3000 and 6000 rpm at 20 kHz, samples produced as pump_node asks for them
(``PressureStream.advance_rows`` of 20 samples, 1 kHz messages, with delivery rows), after
0.3 s to steady state, the real-time factor (simulated seconds per CPU second of this
thread, ``time.thread_time``, the best of three 1 s runs: the machine is shared) of:

- ``frozen``: ``delivery=False``, the stream before it had delivery (the pairs nobody reports
  frozen; flow and torque NaN);
- ``fixed``: the default (``circuit: fixed``, every live pair integrated for flow and torque);
- ``orifice``: ``circuit: orifice`` at the defaults in steady state;
- ``orifice_steps``: the same with the load area stepped between 4.14e-6 and 3.3e-6 m^2 every
  0.1 s (ten load steps a second: transients, where the cells' outlet pressure follows the
  circuit's and the record of a pair's life is discarded).

Default parameters (the paper's pair, backlash 0.06 mm, grooves at 0.5 pi m); at 3000 and
6000 rpm the load area is scaled with the speed so that the orifice circuit settles near
10 MPa as at 1500 rpm.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from igp_sim.core.pressure import PressureModel  # noqa: E402
from igp_sim.core.stream import PressureStream  # noqa: E402
from igp_sim.parameters import ModelParameters  # noqa: E402

RATE = 20_000.0
N = 20  # samples per message at 1 kHz
RPMS = (1500, 3000, 6000)
CASES = ('frozen', 'fixed', 'orifice', 'orifice_steps')


def _run(stream: PressureStream, speed: float, seconds: float, areas: tuple[float, ...],
         step_every: float) -> float:
    """CPU seconds of ``seconds`` of samples in messages of N, the load area cycling through
    ``areas`` every ``step_every`` s."""
    rows = (np.zeros((N, 4)), np.zeros((N, 5)), np.zeros((N, 5)))
    messages = int(round(seconds * RATE / N))
    per_step = max(1, int(round(step_every * RATE / N)))
    start = time.thread_time()
    for m in range(messages):
        area = areas[(m // per_step) % len(areas)]
        stream.advance_rows(N, speed, 0.0, 1e7, rows[0], rows[1], delivery_rows=rows[2],
                            load_area=area)
    return time.thread_time() - start


def measure(rpm: float, case: str) -> float:
    """The best real-time factor of three 1 s runs of ``case`` at ``rpm``."""
    speed = rpm * math.pi / 30.0
    area = 4.14e-6 * rpm / 1500.0
    params = ModelParameters(speed=speed, load_area=area,
                             circuit='orifice' if case.startswith('orifice') else 'fixed')
    stream = PressureStream(PressureModel.build(params), RATE, delivery=case != 'frozen')
    areas = (area, area * 3.3 / 4.14) if case == 'orifice_steps' else (area,)
    _run(stream, speed, 0.3, (area,), 1.0)
    return max(1.0 / _run(stream, speed, 1.0, areas, 0.1) for _ in range(3))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args(argv)
    out = {case: {str(rpm): measure(rpm, case) for rpm in RPMS} for case in CASES}
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write('\n')
        return 0
    print('real-time factor at 20 kHz, 1 kHz messages (best of three 1 s runs)')
    print(f'{"case":<15}' + ''.join(f'{rpm:>10} rpm' for rpm in RPMS))
    for case in CASES:
        print(f'{case:<15}' + ''.join(f'{out[case][str(rpm)]:>14.0f}' for rpm in RPMS))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
