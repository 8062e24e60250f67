"""Draw docs/bench_campaign.png: a campaign with a trigger, on/off faults and two sensors.

Runs the real modules offline, as pump_node does (``bench_figure.campaign``: the stream at
1500 rpm, 20 kHz, 200 samples per message, the bench ``Instrument`` with the params file's
transducers and faults, each message's fate), on ``config/trigger_campaign.yaml`` with its
external trigger fired at t = 7.3 s. Four panels: p1 stuck from the first sample above
30 MPa, p2's loose connector (NaN 20 ms of every 100 ms), p1 and p2 through sensors of their
own over a pressure peak, and p1's zero creeping in over its 2 s ramp. The dashed lines are
the fault events (first and last sample). Prints the events.

    python scripts/campaign_figure.py [--params FILE] [-o docs/bench_campaign.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from bench_figure import RATE, REPO, campaign, save

#: The sample the external trigger ``inject`` is fired before (t = 7.3 s).
INJECT_AT = int(7.3 * RATE)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--params', default=str(REPO / 'config' / 'trigger_campaign.yaml'))
    parser.add_argument('-o', '--out', default=str(REPO / 'docs' / 'bench_campaign.png'))
    args = parser.parse_args()
    import matplotlib.pyplot as plt

    t, ideal, read, _, _, events = campaign(Path(args.params), 8.0, {INJECT_AT: 'inject'})
    for e in events:
        if e.name != 'loose-connector' or e.index < 2.2 * RATE:  # (the first two on-times)
            print(f'{e.name:>16} {e.channel:>5} {e.edge:>5} sample {e.index:>7} t={e.t:.5f} s')
    edges = {}
    for e in events:
        edges.setdefault(e.name, []).append(e.t)
    stuck = edges['stuck-high']
    peak = int(np.argmax(ideal[int(0.1 * RATE):int(0.15 * RATE), 0])) + int(0.1 * RATE)
    panels = [
        ('p1 stuck from its first sample above 30 MPa (trigger: p1, above: 3.0e+7)', [0],
         stuck[0] - 0.015, stuck[0] + 0.03, 'stuck-high'),
        ('p2: loose connector, NaN 20 ms of every 100 ms (period: 0.1, duty: 0.2)', [1],
         1.97, 2.25, 'loose-connector'),
        ('p1 (5 kHz, zeta 0.7) and p2 (1.5 kHz, zeta 0.5): sensors of their own', [0, 1],
         peak / RATE - 0.002, peak / RATE + 0.004, None),
        ('p1 reading - ideal: zero creep to +2 MPa over 2 s (ramp: 2.0), 50 ms means', [0],
         3.5, 7.25, 'zero-creep'),
    ]
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 11))
    colours = ('#c0392b', '#2471a3')
    for ax, (title, channels, t0, t1, name) in zip(axes, panels, strict=True):
        w = (t >= t0) & (t < t1)
        for c in channels:
            if name == 'zero-creep':
                error = (read[w, c] - ideal[w, c]).reshape(-1, 1000).mean(axis=1)
                ax.plot(t[w].reshape(-1, 1000).mean(axis=1), error * 1e-6, color=colours[c],
                        marker='.', lw=0.9, label='reading - ideal')
                continue
            ax.plot(t[w], ideal[w, c] * 1e-6, color='#999999', lw=2.5,
                    label='ideal (pressure_true)' if c == channels[0] else None)
            ax.plot(t[w], read[w, c] * 1e-6, color=colours[c], lw=0.9,
                    label=f'p{c + 1} reading (pressure)')
        if name == 'stuck-high':
            ax.axhline(30.0, color='k', lw=0.6, ls=':', label='30 MPa')
        for edge in edges.get(name, []):
            if t0 <= edge < t1:
                ax.axvline(edge, color='k', lw=0.6, ls='--')
        ax.set_title(title, fontsize=10)
        ax.set_ylabel('MPa gauge' if name != 'zero-creep' else 'MPa')
        ax.grid(alpha=0.3)
        ax.legend(loc='upper right', fontsize=8)
    return save(fig, axes, args.params, args.out)


if __name__ == '__main__':
    sys.exit(main())
