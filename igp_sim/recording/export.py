"""CSV export of the pump's sample streams: one row per sample, SI units."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from igp_sim.recording.dataset import PumpRecording, SampleBlock
from igp_sim.recording.paths import open_regular_for_writing

__all__ = ['export_csv']

_ROWS_PER_BLOCK = 20_000


def _segment_spans(block: SampleBlock) -> tuple[list[slice], np.ndarray]:
    """The block's stream segments and the receive-time span [first, last] (ns) of each,
    widened by one message spacing so a segment of a single message still has extent.
    """
    segments = block.stream_segments()
    log = np.repeat(block.message_log_time, block.message_samples)
    spacing = (float(np.median(np.diff(block.message_log_time)))
               if len(block.message_log_time) > 1 else 0.0)
    spans = np.array([(log[s.start] - spacing, log[s.stop - 1] + spacing) for s in segments],
                     dtype=np.float64).reshape(-1, 2)
    return segments, spans


def _pair_volumes(pressure: SampleBlock, volume: SampleBlock, labels: list[str]
                  ) -> list[np.ndarray]:
    """``labels`` of ``volume`` on the pressure samples: matched on ``t`` within the volume
    segment recorded at the same time as each pressure segment (NaN where none matches).

    ``t`` alone is ambiguous once a stream restarts inside one recording (``t`` from 0
    again); a segment's partner is the volume segment whose receive times overlap it most.
    """
    out = [np.full(len(pressure), np.nan) for _ in labels]
    p_segments, p_spans = _segment_spans(pressure)
    v_segments, v_spans = _segment_spans(volume)
    t, vt = pressure.column('t'), volume.column('t')
    for segment, (a, b) in zip(p_segments, p_spans):
        overlap = np.minimum(b, v_spans[:, 1]) - np.maximum(a, v_spans[:, 0])
        if not len(overlap) or overlap.max() < 0:
            continue
        partner = v_segments[int(np.argmax(overlap))]
        times = vt[partner]
        pos = np.clip(np.searchsorted(times, t[segment]), 0, len(times) - 1)
        hit = times[pos] == t[segment]
        for column, label in zip(out, labels):
            values = volume.column(label)[partner][pos]
            column[segment] = np.where(hit, values, np.nan)
    return out


def _format(rows: np.ndarray) -> str:
    """CSV lines of ``rows``: each number as the shortest text that reads back to the same
    double (``557.39``, not ``557.38999999999999``); NaN as an empty cell.
    """
    lines = [','.join(map(repr, row)) for row in rows.tolist()]
    return ('\n'.join(lines) + '\n').replace('nan', '') if lines else ''


def export_csv(recording: PumpRecording, output: str | Path) -> int:
    """Write the pressure topic's channels (``t, angle, p1, p2``) and the volume channels to
    ``output``, one row per pressure sample. An existing ``output`` that is not a regular file
    (a symlink, FIFO, device, folder) is refused (``ValueError``), never written through.

    Columns carry their unit in the header (``t_s``, ``angle_rad``, ``p1_Pa``, ``V1_m3``, ...).
    A volume value is the one with the same ``t`` in the same stream segment (see
    ``_pair_volumes``); a missing one is an empty cell. Returns the number of rows.
    """
    block = recording.pressure
    if block is None:
        raise ValueError('no pressure topic in the recording')
    block.require(('t',), 'export')
    units = {'t': 's', 'angle': 'rad', 'p1': 'Pa', 'p2': 'Pa', 'V1': 'm3', 'V2': 'm3', 'V': 'm3'}
    names = list(block.labels)
    columns = [block.columns[n] for n in names]
    volume = recording.volume
    if volume is not None and len(volume) and 't' in volume.labels:
        extra = [label for label in volume.labels
                 if label not in ('t', 'angle') and label not in names]
        columns.extend(_pair_volumes(block, volume, extra))
        names.extend(extra)
    header = ','.join(f'{n}_{units[n]}' if n in units else n for n in names)
    with open(open_regular_for_writing(output), 'w', encoding='utf-8', newline='') as f:
        f.write(header + '\n')
        for start in range(0, len(block), _ROWS_PER_BLOCK):
            stop = start + _ROWS_PER_BLOCK
            f.write(_format(np.column_stack([c[start:stop] for c in columns])))
    return len(block)
