"""CSV export of the pump's sample streams: one row per sample, SI units."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from igp_sim.recording.dataset import PumpRecording

__all__ = ['export_csv']

_ROWS_PER_BLOCK = 20_000


def export_csv(recording: PumpRecording, output: str | Path) -> int:
    """Write ``t, angle, p1, p2`` (and the volume channels matched on ``t``) to ``output``.

    Columns carry their unit in the header (``t_s``, ``angle_rad``, ``p1_Pa``, ``V1_m3``, ...);
    a volume sample with no pressure sample at the same ``t`` is left out, a missing one is
    empty. Returns the number of rows.
    """
    block = recording.pressure
    if block is None:
        raise ValueError('no pressure topic in the recording')
    units = {'t': 's', 'angle': 'rad', 'p1': 'Pa', 'p2': 'Pa', 'V1': 'm3', 'V2': 'm3', 'V': 'm3'}
    names = list(block.labels)
    columns = [block.columns[n] for n in names]
    t = block.column('t')
    if recording.volume is not None and len(recording.volume):
        vt = recording.volume.column('t')
        order = np.argsort(vt, kind='stable')
        pos = np.clip(np.searchsorted(vt[order], t), 0, len(vt) - 1)
        hit = vt[order][pos] == t
        for label in recording.volume.labels:
            if label in ('t', 'angle') or label in names:
                continue
            values = recording.volume.columns[label][order][pos]
            columns.append(np.where(hit, values, np.nan))
            names.append(label)
    header = ','.join(f'{n}_{units[n]}' if n in units else n for n in names)
    table = np.column_stack(columns) if columns else np.zeros((0, 0))
    with open(output, 'w', encoding='utf-8', newline='') as f:
        f.write(header + '\n')
        for start in range(0, len(table), _ROWS_PER_BLOCK):
            buf = io.StringIO()
            np.savetxt(buf, table[start:start + _ROWS_PER_BLOCK], fmt='%.17g', delimiter=',')
            f.write(buf.getvalue().replace('nan', ''))  # a missing value is an empty cell
    return len(table)
