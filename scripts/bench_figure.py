"""Draw docs/bench_faults.png: a stuck, a drift and a dropout fault over the ideal signal.

Runs the real modules offline, as pump_node does: ``PressureStream`` at the default parameters
(1500 rpm, 20 kHz, 200 samples per message), the bench ``Instrument`` with the transducer and
the fault list of a params file (default ``config/fault_campaign.yaml``), and each message's
fate (dropped or not). Three panels: p1 around the start of its stuck fault, p2 around the end
of its drift, and both around the dropout, each reading over the ideal signal.

    python scripts/bench_figure.py [--params config/fault_campaign.yaml] [-o docs/bench_faults.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from igp_sim import plots  # noqa: E402,F401  (selects the Agg backend)
from igp_sim.core.stream import PressureStream  # noqa: E402
from igp_sim.instrument import Instrument, TransducerSettings, parse_faults  # noqa: E402
from igp_sim.parameters import ModelParameters, load_yaml  # noqa: E402

RATE = 20_000.0
N = 200


def campaign(path: Path, seconds: float, calls: dict[int, str] | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple, np.ndarray, list]:
    """t, ideal (M x 2), readings (M x 2; NaN where a message was dropped), the faults, the
    t/angle columns as published (M x 2) and the fault events; ``calls``: external triggers
    fired before the message that starts at that sample index.
    """
    values = load_yaml(path)
    params = ModelParameters()
    faults = parse_faults(values.get('faults', '[]'))
    instrument = Instrument(TransducerSettings.from_parameters(values), RATE, faults,
                            teeth=params.teeth_pinion)
    stream = PressureStream(params, RATE)
    chunk = stream.advance(int(seconds * RATE), 157.08, 0.0, 1e7)
    ideal = np.column_stack([chunk.p1, chunk.p2])
    clock = np.column_stack([chunk.t, chunk.angle])
    read = np.empty_like(ideal)
    for k in range(0, len(ideal), N):
        if calls and k in calls:
            instrument.trigger(calls[k])
        read[k:k + N] = instrument.process(k, ideal[k:k + N], clock[k:k + N])
        if instrument.message_fate(k, N)[0]:
            read[k:k + N] = np.nan  # not published
    return np.arange(len(ideal)) / RATE, ideal, read, faults, clock, instrument.take_events()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--params', default=str(REPO / 'config' / 'fault_campaign.yaml'))
    parser.add_argument('-o', '--out', default=str(REPO / 'docs' / 'bench_faults.png'))
    args = parser.parse_args()
    import matplotlib.pyplot as plt

    t, ideal, read, faults, _, _ = campaign(Path(args.params), 7.0)
    by_kind = {f.kind: f for f in faults}
    stuck, drift, dropout = by_kind['stuck'], by_kind['drift'], by_kind['dropout']
    panels = [
        (f'p1 stuck from t = {stuck.start:g} s', 0, stuck.start - 0.02, stuck.start + 0.04),
        (f'p2 drift ({drift.value * 1e-6:g} MPa/s from t = {drift.start:g} s) until '
         f't = {drift.end:g} s', 1, drift.end - 0.03, drift.end + 0.03),
        (f'dropout t = {dropout.start:g} .. {dropout.end:g} s: no messages (p1 shown)', 0,
         dropout.start - 0.1, dropout.end + 0.1),
    ]
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 9))
    for ax, (title, c, t0, t1) in zip(axes, panels, strict=True):
        w = (t >= t0) & (t < t1)
        ax.plot(t[w], ideal[w, c] * 1e-6, color='#999999', lw=2.5, label='ideal (pressure_true)')
        ax.plot(t[w], read[w, c] * 1e-6, color='#c0392b', lw=0.9, label='reading (pressure)')
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(f'p{c + 1} [MPa gauge]')
        ax.grid(alpha=0.3)
    axes[0].legend(loc='upper right', fontsize=8)
    return save(fig, axes, args.params, args.out)


def save(fig: object, axes: object, params: str, out: str) -> int:
    """Label the time axis and the figure (by its params file) and write it to ``out``."""
    axes[-1].set_xlabel('t [s since the stream start]')
    name = Path(params).relative_to(REPO) if Path(params).is_relative_to(REPO) else params
    fig.suptitle(f'pump_node bench instrument: {name}, 1500 rpm, 20 kHz', fontsize=11)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
