"""Benchmark the bench instrument's Python path per message: the transducer alone and with the
five faults of benchmarks/instrument.py in force, in CPU time (``time.process_time``, steadier
than the wall clock on a shared machine).

``--source DIR`` (repeatable) runs the same measurement on other checkouts of the project (one
process each, alternating ``--rounds`` times), e.g. ``git archive main | tar -x -C /tmp/main``
then ``--source /tmp/main --source .``. Prints the best of 5 repeats of 1000 messages of 200
samples (20 kHz) per run, microseconds per message.

    python benchmarks/fault_path.py [--source DIR ...] [--rounds 3]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def measure() -> dict[str, float]:
    """us per message of ``process`` + ``message_fate``, best of 5, without and with faults."""
    import numpy as np
    from instrument import FAULTS, RATE, TRANSDUCER, N

    from igp_sim.instrument import Instrument, TransducerSettings, parse_faults

    ideal = np.random.default_rng(1).normal(1e7, 1e6, (1001 * N, 2))
    best = {}
    for name, faults in (('transducer', '[]'), ('transducer+5 faults', FAULTS)):
        times = []
        for _ in range(5):
            instrument = Instrument(TransducerSettings.from_parameters(TRANSDUCER), RATE,
                                    parse_faults(faults))
            instrument.process(0, ideal[:N])  # (compiled kernels loaded)
            begin = time.process_time()
            for k in range(N, len(ideal), N):
                instrument.process(k, ideal[k:k + N])
                instrument.message_fate(k, N)
            times.append((time.process_time() - begin) / 1000 * 1e6)
        best[name] = min(times)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--source', action='append', default=[],
                        help='a checkout to measure (default: this one)')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--root', help=argparse.SUPPRESS)  # (one run, on that checkout)
    args = parser.parse_args()
    if args.root or not args.source:
        root = Path(args.root or ROOT)
        sys.path[:0] = [str(root), str(root / 'benchmarks')]
        result = measure()
        import igp_sim  # (the checkout measured)

        where = Path(igp_sim.__file__).parent.parent
        print(f'{where}: ' + ', '.join(f'{k} {v:.1f} us/message' for k, v in result.items()))
        return
    for _ in range(args.rounds):
        for source in args.source:
            subprocess.run([sys.executable, __file__, '--root', str(Path(source).resolve())],
                           check=True)


if __name__ == '__main__':
    main()
