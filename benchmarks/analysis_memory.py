"""Benchmark the offline analysis: peak memory (RSS) and time of ``igp-sim analyze`` on a large
generated recording.

A recording of ``--minutes`` of pump_node's default stream (20 kHz, 100 messages/s of 200
samples on ``/pressure`` and ``/volume``, as ``SyntheticPump`` makes it, zstd chunks) is
written to a temporary folder (or ``--file``, kept), then ``python -m igp_sim analyze FILE
--json`` runs in a child process whose peak RSS (``ru_maxrss``) and wall time are reported,
with the file size and the RSS per MB of file, and the RSS above that of ``igp-sim --help``
(what the command line's imports take before any analysis). ``--source DIR`` runs the
analysis of another checkout (e.g. the commit before a change) on the same file, for a
before/after figure.

    python benchmarks/analysis_memory.py [--minutes 10] [--source DIR] [--json]
    python benchmarks/analysis_memory.py --one-message 80 [--source DIR]

``--one-message MB`` writes instead a recording whose pressure topic is a single message of MB
megabytes: the memory of a file whose size is in one record.

Goal: memory bounded by the size of the result, not of the recording (the trial
measured 2.43 GB for a 716 MB recording).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from igp_sim.recording import schemas  # noqa: E402
from igp_sim.recording.bag import BagWriter, OutputLayout  # noqa: E402
from igp_sim.recording.metadata import TopicMetadata  # noqa: E402
from igp_sim.recording.synthetic import VOLUME_LABELS, SyntheticPump  # noqa: E402

T0 = 1_700_000_000_000_000_000
ARRAY = 'std_msgs/msg/Float64MultiArray'


def generate(path: Path, minutes: float) -> int:
    """Write the recording; returns its number of pressure messages."""
    pump = SyntheticPump()
    bag = BagWriter(OutputLayout.resolve(str(path)))
    bag.set_metadata('pump_parameters', {'node': '/pump_node', 'teeth_pinion': '13'})
    pressure = bag.add_topic(TopicMetadata('/pressure', ARRAY,
                                           type_description_hash=schemas.type_hash(ARRAY)))
    volume = bag.add_topic(TopicMetadata('/volume', ARRAY))
    messages = round(minutes * 60 * 100)
    for i in range(messages):
        log = T0 + i * pump.message_period_ns()
        bag.write(pressure, pump.message_bytes(i), log, log, sequence=i + 1)
        bag.write(volume, pump.message_bytes(i, VOLUME_LABELS), log, log, sequence=i + 1)
    bag.close()
    return messages


def generate_one_message(path: Path, megabytes: float) -> int:
    """Write a recording whose pressure topic is one message of ``megabytes`` MB (samples of
    ``t, angle, p1, p2``), as a hostile or unusual writer might; returns 1.
    """
    samples = round(megabytes * 1e6 / (4 * 8))
    pump = SyntheticPump(samples_per_message=samples)
    bag = BagWriter(OutputLayout.resolve(str(path)))
    pressure = bag.add_topic(TopicMetadata('/pressure', ARRAY,
                                           type_description_hash=schemas.type_hash(ARRAY)))
    bag.write(pressure, pump.message_bytes(0), T0, T0, sequence=1)
    bag.close()
    return 1


def measure(path: Path | None, source: Path) -> dict:
    """Peak RSS (MB) and wall time (s) of ``igp-sim analyze path --json`` from ``source``
    (of ``igp-sim --help`` if ``path`` is None: the command line's own import footprint).
    """
    code = ('import json, resource, subprocess, sys, time; t = time.perf_counter(); '
            'p = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, '
            'stderr=subprocess.PIPE, text=True); '
            'print(json.dumps({"exit_code": p.returncode, '
            '"seconds": round(time.perf_counter() - t, 2), "peak_rss_mb": round('
            'resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1), '
            '"stderr": p.stderr[-300:]}))')
    env = dict(os.environ, PYTHONPATH=str(source), MPLBACKEND='Agg')
    command = ['--help'] if path is None else ['analyze', str(path), '--json']
    out = subprocess.run([sys.executable, '-c', code, sys.executable, '-m', 'igp_sim',
                          *command], capture_output=True, text=True,
                         env=env, check=True, cwd=str(source)).stdout
    return json.loads(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0,
                        help='length of the generated recording (default: %(default)s)')
    parser.add_argument('--file', type=Path, default=None,
                        help='write (or reuse, if it exists) the recording here')
    parser.add_argument('--source', type=Path, action='append', default=None,
                        help='checkout whose igp_sim analyzes (repeatable; default: this one)')
    parser.add_argument('--one-message', type=float, default=None, metavar='MB',
                        help='instead: a recording of one pressure message of MB megabytes')
    parser.add_argument('--json', action='store_true', help='print JSON')
    args = parser.parse_args()
    sources = args.source or [REPO]
    with tempfile.TemporaryDirectory(prefix='igp_analysis_memory_') as tmp:
        path = args.file or Path(tmp) / 'large.mcap'
        start = time.perf_counter()
        messages = None
        if not path.exists():
            messages = (generate(path, args.minutes) if args.one_message is None else
                        generate_one_message(path, args.one_message))
        generated = time.perf_counter() - start
        size_mb = path.stat().st_size / 1e6
        results = []
        for source in sources:
            figures = measure(path, source.resolve())
            figures['source'] = str(source)
            figures['rss_per_file_mb'] = round(figures['peak_rss_mb'] / size_mb, 2)
            figures['help_rss_mb'] = measure(None, source.resolve())['peak_rss_mb']
            figures['analysis_rss_mb'] = round(figures['peak_rss_mb'] - figures['help_rss_mb'],
                                               1)
            results.append(figures)
    doc = {'file_mb': round(size_mb, 1),
           'minutes': args.minutes if messages and args.one_message is None else None,
           'one_message_mb': args.one_message,
           'messages': messages,
           'generate_s': round(generated, 1), 'runs': results,
           'ru_maxrss_self_mb': round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                                      1)}
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        length = (f'{args.minutes:g} min' if args.one_message is None else
                  f'one message of {args.one_message:g} MB')
        made = (f'{length}, generated in {doc["generate_s"]} s' if messages
                else f'reused {path}')
        print(f'recording: {doc["file_mb"]} MB ({made})')
        for run in results:
            print(f'  {run["source"]}: analyze peak RSS {run["peak_rss_mb"]} MB '
                  f'({run["rss_per_file_mb"]} x the file; {run["analysis_rss_mb"]} MB above '
                  f'`igp-sim --help`, {run["help_rss_mb"]} MB), {run["seconds"]} s, exit '
                  f'{run["exit_code"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
