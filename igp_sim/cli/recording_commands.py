"""``igp-sim analyze | plot | export | recover``: offline work on recorded MCAP files.

Each command takes one or more files, split files or rosbag2 bag folders (``ros2 bag record
-s mcap`` output included). A file that is truncated or corrupt is reported on stderr with the
byte where it breaks; what can be read is still used (what precedes a cut; around a damaged
chunk, every intact one), and the exit code is 1.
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
        p.add_argument('--teeth-pinion', type=_teeth, default=None, metavar='Z1',
                       help='pinion teeth, sets the mesh cycle 2 pi / Z1 (default: from the '
                            "recording's pump parameters, else 13)")

    p = sub.add_parser('analyze', help='per-mesh-cycle pressure peaks and minima of a recording',
                       description='A summary over the complete mesh cycles: peak and minimum '
                                   'of p1 and p2, the drive angle of each peak and the speed, '
                                   'and, with a delivery topic, the mean flow and torque and '
                                   'their ripple per cycle; with --cycles also every cycle.')
    recording_args(p)
    teeth_arg(p)
    p.add_argument('--json', action='store_true', help='print JSON (SI units) instead of text')
    p.add_argument('--cycles', action='store_true',
                   help='also print the per-mesh-cycle table (default: the summary only)')
    p.add_argument('--summary-only', action='store_true', help=argparse.SUPPRESS)  # the default
    p.set_defaults(func=_analyze)

    p = sub.add_parser('plot', help='report figure of a recording (PNG, PDF or SVG)',
                       description='p1/p2 over the drive angle of a mesh cycle (cycles '
                                   'overlaid), over time, and the speed; with --delivery the '
                                   'drive: outlet pressure, speed, torque and flow over time.')
    recording_args(p)
    teeth_arg(p)
    p.add_argument('--delivery', action='store_true',
                   help="the drive's figure from the delivery topic (outlet pressure, speed, "
                        'torque and flow, per mesh cycle) instead of the pressure report')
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
                                   'intact record (after SIGKILL, power loss, a full disk or '
                                   'damage: a damaged chunk is left out, the chunks after it '
                                   'kept). Replaces FILE (in place) unless -o is given.')
    p.add_argument('file', metavar='FILE')
    p.add_argument('-o', '--output', default=None, help='write here instead of replacing FILE')
    p.add_argument('--force', action='store_true', help='rewrite even a complete file')
    p.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd',
                   help='chunk compression of the rewritten file (default: %(default)s)')
    p.set_defaults(func=_recover)


def _teeth(text: str) -> int:
    """``--teeth-pinion``: checked against the parameter table's range for teeth_pinion."""
    from igp_sim.parameters import ParameterError, validate_value
    try:
        return int(validate_value('teeth_pinion', text))
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _load(args: argparse.Namespace, channels: tuple[str, ...], what: str,
          volume: bool = False, index_only: bool = False):
    from igp_sim.recording.dataset import load_recording

    recording = load_recording(args.files, pressure_topic=args.topic, volume=volume,
                               index_only=index_only)
    for note in recording.notes:
        print(f'igp-sim: note: {note}', file=sys.stderr)
    if recording.pressure is None or len(recording.pressure) == 0:
        _report_problems(recording)
        files = ', '.join(map(str, recording.files))
        if not recording.topic_counts and recording.problems:
            raise ValueError(f'no readable MCAP data in {files}')
        topics = ', '.join(sorted(recording.topic_counts)) or 'none'
        named = f'topic {args.topic} has' if args.topic else 'there are'
        raise ValueError(f'no pressure samples in {files}: {named} no Float64MultiArray '
                         f'samples (topics: {topics}); name the topic with --topic')
    recording.pressure.require(channels, what)
    return recording


def _report_problems(recording: Any) -> int:
    for problem in recording.problems:
        if problem.effect:  # reading went on after it; the problem says what was skipped
            print(f'igp-sim: warning: {problem}', file=sys.stderr)
            continue
        used = ('skipped it' if problem.offset <= 8 else 'used the messages before it')
        print(f'igp-sim: warning: {problem}; {used}', file=sys.stderr)
    return 1 if recording.problems else 0


def _tables(recording: Any, teeth: int | None) -> list[tuple[Any, Any]]:
    """``(TeethPart, CycleTable)`` for each part of the recording with its own teeth_pinion;
    ``first`` indexes the whole pressure block. A recording loaded ``index_only`` is read
    again, streamed (bounded memory).
    """
    from igp_sim.recording.analysis import mesh_cycles
    from igp_sim.recording.dataset import PRESSURE_CHANNELS, stream_cycles, teeth_parts

    block = recording.pressure
    if block.message_t is not None:
        out = stream_cycles(recording, teeth)
    else:
        t, angle, p1, p2 = (block.column(name) for name in PRESSURE_CHANNELS)
        out = []
        for part in teeth_parts(recording, teeth):
            cut = slice(part.start, part.stop)
            table = mesh_cycles(t[cut], angle[cut], p1[cut], p2[cut],
                                teeth_pinion=part.teeth_pinion)
            if table.first is not None:
                table.first += part.start
            out.append((part, table))
    for part, _ in out:
        if part.note:
            print(f'igp-sim: warning: {part.note}', file=sys.stderr)
    return out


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
    from igp_sim.recording.dataset import PRESSURE_CHANNELS, delivery_cycles
    from igp_sim.recording.delivery import summarize_delivery

    recording = _load(args, PRESSURE_CHANNELS, 'analyze', index_only=True)
    tables = _tables(recording, args.teeth_pinion)
    delivery_table = delivery_cycles(recording, args.teeth_pinion)
    delivery = None
    if delivery_table is not None:
        delivery = {'topic': recording.delivery.topic,
                    'summary': summarize_delivery(delivery_table)}
        if args.cycles and not args.summary_only:
            delivery['cycles'] = delivery_table.rows()
    missing, windows = _missing(recording)
    cycles = args.cycles and not args.summary_only
    block = recording.pressure
    parts = []
    for part, table in tables:
        doc = {'samples': [part.start, part.stop], 'teeth_pinion': part.teeth_pinion,
               'teeth_pinion_source': part.source, 'note': part.note,
               'summary': summarize(table)}
        if cycles:
            doc['cycles'] = table.rows()
        parts.append(doc)
    if args.json:
        doc = {
            'files': [str(p) for p in recording.files],
            'pressure_topic': block.topic,
            'samples': len(block),
            'messages': recording.topic_counts,
            'lost_messages': recording.lost_messages,
            'missing_messages': missing,
            'faults_topic': recording.events_topic,
            'faults': windows,
            'problems': [str(p) for p in recording.problems],
            'notes': recording.notes,
            'units': {'t': 's', 'angle': 'rad', 'pressure': 'Pa (gauge)', 'speed': 'rad/s',
                      'flow': 'm^3/s', 'torque': 'N m', 'ripple': 'peak to peak / mean'},
            'parts': parts,
        }
        if delivery is not None:
            doc['delivery'] = delivery
        if len(parts) == 1:  # one teeth_pinion for the whole recording
            doc['teeth_pinion_source'] = parts[0]['teeth_pinion_source']
            doc['summary'] = parts[0]['summary']
            if cycles:
                doc['cycles'] = parts[0]['cycles']
        json.dump(_clean(doc), sys.stdout, indent=1, allow_nan=False)
        sys.stdout.write('\n')
    else:
        _print_text(recording, tables, [p['summary'] for p in parts], cycles)
        _print_missing(recording, missing, windows)
        if delivery is not None:
            _print_delivery(delivery)
    return _report_problems(recording)


def _print_delivery(delivery: dict) -> None:
    out = sys.stdout
    s = delivery['summary']

    def ripple(name: str) -> str:
        r = s[name]
        return 'n/a' if r['mean'] is None else \
            f'mean {r["mean"]:.4f}, min {r["min"]:.4f}, max {r["max"]:.4f}'

    def number(value: float | None, scale: float, form: str) -> str:
        return 'n/a' if value is None else format(value * scale, form)

    out.write(f'\ndelivery topic: {delivery["topic"]}, over {s["complete_cycles"]} complete of '
              f'{s["cycles"]} mesh cycles, {s["gaps"]} gaps\n')
    out.write(f'  mean flow     {number(s["mean_flow"], 6e4, ".4f")} L/min '
              f'({number(s["mean_flow"], 1.0, ".6e")} m^3/s)\n')
    out.write(f'  mean torque   {number(s["mean_torque"], 1.0, ".4f")} N m\n')
    out.write(f'  mean outlet pressure {number(s["mean_outlet_pressure"], _MPA, ".4f")} MPa\n')
    out.write(f'  flow ripple   {ripple("flow_ripple")} (peak to peak / mean, per cycle)\n')
    out.write(f'  torque ripple {ripple("torque_ripple")}\n')
    if 'cycles' in delivery:
        out.write('\n  cycle   t_start[s] flow[L/min] ripple torque[N m] ripple p_out[MPa]\n')
        for row in delivery['cycles']:
            mark = ' ' if row['complete'] else '*'

            def cell(value: float | None, scale: float, width: int, digits: int) -> str:
                return '-'.rjust(width) if value is None else \
                    f'{value * scale:{width}.{digits}f}'

            out.write(f'{row["cycle"]:7d}{mark} {row["t_start"]:11.6f} '
                      f'{cell(row["flow_mean"], 6e4, 11, 4)} '
                      f'{cell(row["flow_ripple"], 1.0, 6, 3)} '
                      f'{cell(row["torque_mean"], 1.0, 11, 4)} '
                      f'{cell(row["torque_ripple"], 1.0, 6, 3)} '
                      f'{cell(row["outlet_pressure_mean"], _MPA, 9, 4)}\n')


def _missing(recording: Any) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The messages missing from the pressure stream, with those that ``dropout`` faults
    removed (from the recording's fault events; None without them), and every fault window
    the events describe (a dropout's with its messages dropped).
    """
    import numpy as np

    from igp_sim.recording.analysis import account_missing, missing_runs
    from igp_sim.recording.fault_events import dropout_windows, fault_windows

    block = recording.pressure
    counts = block.message_samples
    n = int(np.median(counts)) if len(counts) else 1
    stored = recording.parameter('sample_rate')
    try:
        rate = float(stored) if stored is not None else math.nan
    except ValueError:
        rate = math.nan
    if not math.isfinite(rate) or rate <= 0:  # estimated from the messages' own t
        spans = block.message_t[:, 1] - block.message_t[:, 0]
        ok = (counts > 1) & (spans > 0)
        rate = float(np.median((counts[ok] - 1) / spans[ok])) if ok.any() else math.nan
    runs = missing_runs(block.message_t, counts, rate) if math.isfinite(rate) else []
    windows = fault_windows(recording.fault_events)
    starts = [segment.start for segment in block.stream_segments()] or [0]
    missing = account_missing(runs, dropout_windows(windows)
                              if recording.events_topic is not None else None, starts, n)
    missing['samples_per_message'] = n
    rows = [{'name': w.name, 'kind': w.kind, 'channel': w.channel, 'first': w.first,
             'last': w.last, 't_first': w.t_first, 't_last': w.t_last,
             'messages_dropped': w.messages(n) if w.kind == 'dropout' else None}
            for w in windows]
    return missing, rows


def _print_missing(recording: Any, missing: dict[str, Any], windows: list[dict]) -> None:
    out = sys.stdout
    gaps = missing['gaps']
    text = (f'\nmessages missing from {recording.pressure.topic}: {missing["messages"]} in '
            f'{gaps} gap{"" if gaps == 1 else "s"}')
    if missing['dropped_by_faults'] is not None:
        text += (f', {missing["dropped_by_faults"]} of them dropped by dropout faults and '
                 f'{missing["other"]} for other reasons (lost on the way or before the '
                 f'recorder; {recording.lost_messages} lost messages by sequence numbers)')
    else:
        text += (f' ({recording.lost_messages} lost messages by sequence numbers; no '
                 'faults/events in the recording, so a dropout fault cannot be told from a '
                 'loss)')
    out.write(text + '\n')
    if recording.events_topic is None:
        return
    out.write(f'fault windows on {recording.events_topic}: {len(windows) or "none"}\n')
    for w in windows:
        end = ('.. (no end recorded)' if w['last'] is None else
               f'.. {w["last"]} (t {w["t_first"]:.6f} .. {w["t_last"]:.6f} s)')
        dropped = '' if w['messages_dropped'] is None else \
            f', {w["messages_dropped"]} messages dropped'
        out.write(f'  {w["name"]}: {w["kind"]} on {w["channel"]}, samples {w["first"]} '
                  f'{end}{dropped}\n')


def _deg(value: float | None) -> str:
    return '      -' if value is None or not math.isfinite(value) else \
        f'{math.degrees(value):7.2f}'


def _mpa(value: float | None) -> str:
    return '       -' if value is None or not math.isfinite(value) else f'{value * _MPA:8.4f}'


def _print_text(recording: Any, tables: list[tuple[Any, Any]], summaries: list[dict],
                cycles: bool) -> None:
    block = recording.pressure
    out = sys.stdout
    out.write(f'recording: {", ".join(str(p) for p in recording.files)}\n')
    first = tables[0][1]
    if len(tables) == 1:
        part = tables[0][0]
        out.write(f'pressure topic: {block.topic} ({len(block.message_samples)} messages, '
                  f'{len(block)} samples); teeth_pinion {first.teeth_pinion} ({part.source}), '
                  f'mesh cycle {math.degrees(first.cycle_angle):.3f} deg\n')
    else:
        out.write(f'pressure topic: {block.topic} ({len(block.message_samples)} messages, '
                  f'{len(block)} samples) in {len(tables)} parts of different teeth_pinion '
                  '(the pump restarted with other parameters)\n')
    for (part, table), summary in zip(tables, summaries):
        if len(tables) > 1:
            out.write(f'\npart: samples {part.start} .. {part.stop - 1}, teeth_pinion '
                      f'{table.teeth_pinion} ({part.source}), mesh cycle '
                      f'{math.degrees(table.cycle_angle):.3f} deg\n')
        if cycles:
            _print_cycles(table)
        _print_summary(recording, summary)
    if not cycles:
        out.write('  (the per-cycle table: --cycles)\n')


def _print_cycles(table: Any) -> None:
    out = sys.stdout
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


def _print_summary(recording: Any, summary: dict) -> None:
    out = sys.stdout

    def stats(name: str, scale: float = _MPA, unit: str = 'MPa') -> str:
        s = summary[name]
        if s['mean'] is None:
            return 'n/a'
        return (f'mean {s["mean"] * scale:.4f} {unit}, min {s["min"] * scale:.4f}, '
                f'max {s["max"] * scale:.4f}, std {s["std"] * scale:.4f}')

    span = ('' if summary['t_start'] is None else
            f', t {summary["t_start"]:.6f} .. {summary["t_end"]:.6f} s')
    out.write(f'\nsummary over {summary["complete_cycles"]} complete of {summary["cycles"]} '
              f'cycles{span}, {summary["gaps"]} gaps, {recording.lost_messages} lost '
              'messages\n')
    out.write(f'  speed         {stats("speed", 1.0, "rad/s")}\n')
    for name in ('p1', 'p2'):
        phase = summary[f'{name}_max_phase_mean']
        phase_text = 'n/a' if phase is None else f'{math.degrees(phase):.3f} deg'
        out.write(f'  {name} peak       {stats(f"{name}_max")}\n')
        out.write(f'  {name} peak phase mean {phase_text} into the mesh cycle\n')
        out.write(f'  {name} minimum    {stats(f"{name}_min")}\n')


def _plot(args: argparse.Namespace) -> int:
    from igp_sim.recording.dataset import PRESSURE_CHANNELS
    from igp_sim.recording.plotting import plot_recording

    recording = _load(args, PRESSURE_CHANNELS, 'plot')
    if args.delivery:
        from igp_sim.recording.dataset import delivery_cycles
        from igp_sim.recording.plotting import plot_delivery

        table = delivery_cycles(recording, args.teeth_pinion)
        if table is None:
            topics = ', '.join(sorted(recording.topic_counts)) or 'none'
            raise ValueError(f'--delivery: no delivery samples in the recording (topics: '
                             f'{topics}); pump_node publishes them on delivery')
        print(plot_delivery(recording, table, args.output, title=args.title))
        return _report_problems(recording)
    tables = _tables(recording, args.teeth_pinion)
    part, table = max(tables, key=lambda pt: pt[0].stop - pt[0].start)
    if len(tables) > 1:
        print(f'igp-sim: note: {len(tables)} parts of different teeth_pinion; the figure shows '
              f'the longest (samples {part.start} .. {part.stop - 1}, teeth_pinion '
              f'{part.teeth_pinion})', file=sys.stderr)
    path = plot_recording(recording, table, args.output, title=args.title,
                          samples=slice(part.start, part.stop))
    print(path)
    return _report_problems(recording)


def _export(args: argparse.Namespace) -> int:
    from igp_sim.recording.export import export_csv

    recording = _load(args, ('t',), 'export', volume=True)
    rows = export_csv(recording, args.csv)
    print(f'{args.csv}: {rows} rows')
    return _report_problems(recording)


def _recover(args: argparse.Namespace) -> int:
    from igp_sim.recording.recover import recover

    report = recover(args.file, args.output, compression=args.compression, force=args.force)
    print(report)
    return 0
