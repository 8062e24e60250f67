"""``igp-sim analyze | plot | export | recover``: offline work on recorded MCAP files.

Each command takes one or more files, split files or rosbag2 bag folders (``ros2 bag record
-s mcap`` output included). A file that is truncated or corrupt is reported on stderr with the
byte where it breaks; what precedes the break is still used, and the exit code is 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

__all__ = ['register']

_MPA = 1e-6


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``analyze``, ``plot``, ``export`` and ``recover`` sub-commands."""
    def recording_args(p: argparse.ArgumentParser) -> None:
        p.add_argument('files', nargs='+', metavar='FILE',
                       help='.mcap file(s), split parts or a rosbag2 bag folder')
        p.add_argument('--topic', default=None,
                       help='pressure topic (default: the Float64MultiArray topic named '
                            '"pressure")')

    def teeth_arg(p: argparse.ArgumentParser) -> None:
        p.add_argument('--teeth-pinion', type=_positive_int, default=None, metavar='Z1',
                       help='pinion teeth, sets the mesh cycle 2 pi / Z1 (default: from the '
                            "recording's pump parameters, else 13)")

    p = sub.add_parser('analyze', help='per-mesh-cycle pressure peaks and minima of a recording',
                       description='For every mesh cycle: peak and minimum of p1 and p2, the '
                                   'drive angle of each peak and the speed; then a summary '
                                   'over the complete cycles.')
    recording_args(p)
    teeth_arg(p)
    p.add_argument('--json', action='store_true', help='print JSON (SI units) instead of text')
    p.add_argument('--summary-only', action='store_true', help='leave out the per-cycle table')
    p.set_defaults(func=_analyze)

    p = sub.add_parser('plot', help='report figure of a recording (PNG, PDF or SVG)',
                       description='p1/p2 over the drive angle of a mesh cycle (cycles '
                                   'overlaid), over time, and the speed.')
    recording_args(p)
    teeth_arg(p)
    p.add_argument('-o', '--output', required=True, metavar='FIG',
                   help='figure file; the suffix picks the format (.png, .pdf, .svg)')
    p.add_argument('--title', default=None, help='figure title')
    p.set_defaults(func=_plot)

    p = sub.add_parser('export', help='write the samples of a recording as CSV',
                       description='One row per sample: t, angle, p1, p2 and the volume '
                                   'channels, SI units.')
    recording_args(p)
    p.add_argument('--csv', required=True, metavar='OUT.csv', help='CSV file to write')
    p.set_defaults(func=_export)

    p = sub.add_parser('recover', help='complete an unfinished or damaged MCAP file',
                       description='Rewrite FILE as a complete, indexed MCAP file with every '
                                   'record up to the first broken one (after SIGKILL, power '
                                   'loss or a full disk). Replaces FILE unless -o is given.')
    p.add_argument('file', metavar='FILE')
    p.add_argument('-o', '--output', default=None, help='write here instead of replacing FILE')
    p.add_argument('--force', action='store_true', help='rewrite even a complete file')
    p.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd',
                   help='chunk compression of the rewritten file (default: %(default)s)')
    p.set_defaults(func=_recover)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def _load(args: argparse.Namespace):
    from igp_sim.recording.dataset import load_recording

    recording = load_recording(args.files, pressure_topic=args.topic)
    if recording.pressure is None or len(recording.pressure) == 0:
        topics = ', '.join(sorted(recording.topic_counts)) or 'none'
        _report_problems(recording)
        raise ValueError(f'no pressure samples in {", ".join(map(str, recording.files))} '
                         f'(topics: {topics}); name the topic with --topic')
    return recording


def _report_problems(recording: Any) -> int:
    for problem in recording.problems:
        print(f'igp-sim: warning: {problem}; used the messages before it', file=sys.stderr)
    return 1 if recording.problems else 0


def _table(recording: Any, teeth: int | None):
    from igp_sim.recording.analysis import mesh_cycles
    from igp_sim.recording.dataset import teeth_pinion_of

    z = teeth_pinion_of(recording, teeth)
    block = recording.pressure
    return mesh_cycles(block.column('t'), block.column('angle'), block.column('p1'),
                       block.column('p2'), teeth_pinion=z)


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def _analyze(args: argparse.Namespace) -> int:
    from igp_sim.recording.analysis import summarize

    recording = _load(args)
    table = _table(recording, args.teeth_pinion)
    summary = summarize(table)
    source = ('--teeth-pinion' if args.teeth_pinion is not None else
              'recording' if recording.parameter('teeth_pinion') is not None else 'default')
    block = recording.pressure
    if args.json:
        doc = {
            'files': [str(p) for p in recording.files],
            'pressure_topic': block.topic,
            'teeth_pinion_source': source,
            'samples': len(block),
            'messages': recording.topic_counts,
            'lost_messages': recording.lost_messages,
            'problems': [str(p) for p in recording.problems],
            'units': {'t': 's', 'angle': 'rad', 'pressure': 'Pa (gauge)', 'speed': 'rad/s'},
            'summary': summary,
        }
        if not args.summary_only:
            doc['cycles'] = table.rows()
        json.dump(_clean(doc), sys.stdout, indent=1, allow_nan=False)
        sys.stdout.write('\n')
    else:
        _print_text(recording, table, summary, source, args.summary_only)
    return _report_problems(recording)


def _deg(value: float | None) -> str:
    return '      -' if value is None or not math.isfinite(value) else \
        f'{math.degrees(value):7.2f}'


def _mpa(value: float | None) -> str:
    return '       -' if value is None or not math.isfinite(value) else f'{value * _MPA:8.4f}'


def _print_text(recording: Any, table: Any, summary: dict, source: str, summary_only: bool
                ) -> None:
    block = recording.pressure
    out = sys.stdout
    out.write(f'recording: {", ".join(str(p) for p in recording.files)}\n')
    out.write(f'pressure topic: {block.topic} ({len(block.message_samples)} messages, '
              f'{len(block)} samples); teeth_pinion {table.teeth_pinion} ({source}), mesh cycle '
              f'{math.degrees(table.cycle_angle):.3f} deg\n')
    if not summary_only:
        out.write('\n  cycle   t_start[s] speed[rad/s] p1_max[MPa] at[deg] p1_min[MPa] '
                  'p2_max[MPa] at[deg] p2_min[MPa]\n')
        for i in range(len(table)):
            mark = ' ' if table.complete[i] else '*'
            speed = table.speed[i]
            speed_text = f'{speed:12.3f}' if math.isfinite(speed) else '           -'
            out.write(f'{table.cycle[i]:7d}{mark} {table.t_start[i]:11.6f} {speed_text} '
                      f'   {_mpa(table.p1_max[i])} {_deg(table.p1_max_angle[i])}    '
                      f'{_mpa(table.p1_min[i])}    {_mpa(table.p2_max[i])} '
                      f'{_deg(table.p2_max_angle[i])}    {_mpa(table.p2_min[i])}\n')
        out.write('  (* partial cycle at the start or end of a gap-free stretch, not in the '
                  'summary; angles are drive angles)\n')

    def stats(name: str, scale: float = _MPA, unit: str = 'MPa') -> str:
        s = summary[name]
        if s['mean'] is None:
            return 'n/a'
        return (f'mean {s["mean"] * scale:.4f} {unit}, min {s["min"] * scale:.4f}, '
                f'max {s["max"] * scale:.4f}, std {s["std"] * scale:.4f}')

    out.write(f'\nsummary over {summary["complete_cycles"]} complete of {summary["cycles"]} '
              f'cycles, t {summary["t_start"]:.6f} .. {summary["t_end"]:.6f} s, '
              f'{summary["gaps"]} gaps, {recording.lost_messages} lost messages\n')
    out.write(f'  speed         {stats("speed", 1.0, "rad/s")}\n')
    for name in ('p1', 'p2'):
        phase = summary[f'{name}_max_phase_mean']
        phase_text = 'n/a' if phase is None else f'{math.degrees(phase):.3f} deg'
        out.write(f'  {name} peak       {stats(f"{name}_max")}\n')
        out.write(f'  {name} peak phase mean {phase_text} into the mesh cycle\n')
        out.write(f'  {name} minimum    {stats(f"{name}_min")}\n')


def _plot(args: argparse.Namespace) -> int:
    from igp_sim.recording.plotting import plot_recording

    recording = _load(args)
    table = _table(recording, args.teeth_pinion)
    path = plot_recording(recording, table, args.output, title=args.title)
    print(path)
    return _report_problems(recording)


def _export(args: argparse.Namespace) -> int:
    from igp_sim.recording.export import export_csv

    recording = _load(args)
    rows = export_csv(recording, args.csv)
    print(f'{args.csv}: {rows} rows')
    return _report_problems(recording)


def _recover(args: argparse.Namespace) -> int:
    from igp_sim.recording.recover import recover

    report = recover(args.file, args.output, compression=args.compression, force=args.force)
    print(report)
    return 0
