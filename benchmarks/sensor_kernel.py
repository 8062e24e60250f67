"""Benchmark the compiled transducer kernel (``sensor_kernel.sense``), the one pump_node's
publishing loop runs on each message when no fault is in force.

Times ``sense`` on messages of 200 x 2 samples (20 kHz, 100 messages/s) with the transducer of
benchmarks/instrument.py (5 kHz second-order response, noise, resolution, range, gain,
offset): both channels sharing one settings block, and each with its own (p2 at another
bandwidth and noise). ``--against FILE`` times another version of sensor_kernel.py (e.g.
``git show main:igp_sim/instrument/sensor_kernel.py > /tmp/k.py``) side by side, in
alternating rounds, on the shared settings. Prints the median ns per sample and % of one core
at 20 kHz.

    python benchmarks/sensor_kernel.py [--rounds 30] [--against FILE] [--json]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from igp_sim.instrument import Instrument, TransducerSettings, sensor_kernel  # noqa: E402
from igp_sim.instrument.transducer import ndtri_address  # noqa: E402

RATE = 20_000.0
N = 200
MESSAGES = 500
SHARED = {'sensor_bandwidth': 5000.0, 'sensor_noise': 2e4, 'sensor_resolution': 1e4,
          'sensor_range_min': -1e5, 'sensor_range_max': 1e8, 'sensor_gain': 1.01,
          'sensor_offset': 5e3, 'sensor_damping': 0.7}
OWN = {**SHARED, 'sensor_p2_bandwidth': 1500.0, 'sensor_p2_noise': 5e4}


def load(path: str) -> ModuleType:
    """Another version of sensor_kernel.py, as a module of its own."""
    spec = importlib.util.spec_from_file_location('sensor_kernel_against', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def one_round(kernel: ModuleType, values: dict[str, float], x: np.ndarray) -> float:
    """ns per sample of ``kernel.sense`` over MESSAGES messages of N samples."""
    coefficients, state, key = Instrument(TransducerSettings.from_parameters(values),
                                          RATE).loop_sensor(0, 1)
    coefficients = coefficients[:kernel.SIZE] if kernel is not sensor_kernel else coefficients
    state, address = state.copy(), ndtri_address()
    chunk = np.empty((N, 2))
    begin = time.perf_counter_ns()
    for m in range(MESSAGES):
        chunk[:] = x[m % 10]
        kernel.sense(chunk, m * N, coefficients, state, key, address)
    return (time.perf_counter_ns() - begin) / (MESSAGES * N)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rounds', type=int, default=30)
    parser.add_argument('--against', help='another sensor_kernel.py to time side by side')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    x = np.random.default_rng(1).normal(2e7, 5e6, (10, N, 2))
    cases = {'shared': (sensor_kernel, SHARED), 'per-channel': (sensor_kernel, OWN)}
    if args.against:
        cases['against (shared)'] = (load(args.against), SHARED)
    for kernel, values in cases.values():  # compile (or load) first
        one_round(kernel, values, x)
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.rounds):
        for name, (kernel, values) in cases.items():
            times[name].append(one_round(kernel, values, x))
    result = {name: {'ns_per_sample': float(np.median(t)),
                     'core_percent_20k': float(np.median(t)) * RATE * 1e-7}
              for name, t in times.items()}
    if args.json:
        print(json.dumps(result, indent=2))
        return
    for name, r in result.items():
        print(f'{name:>18}: {r["ns_per_sample"]:7.2f} ns/sample, '
              f'{r["core_percent_20k"]:.3f} % of a core at 20 kHz')


if __name__ == '__main__':
    main()
