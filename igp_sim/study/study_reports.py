"""Figures and ``report.md`` of the sensitivity, tolerance and multi-objective studies.

- sensitivity: per metric a bar chart, parameters sorted by effect: Sobol ``S1`` and ``ST``
  with their 95 % intervals, or Morris ``mu*`` with its interval beside ``sigma``
  (``sensitivity_<metric>.png``);
- tolerance: per metric a histogram with the limits marked and their probability
  (``tolerance_<metric>.png``);
- several objectives: the feasible evaluations and the Pareto front in the first two
  objectives, the chosen design starred (``pareto_front.png``).

Engineering units (MPa, mm, rpm, W) as in ``plots``; the numbers in SI in the JSON output.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from igp_sim.study.plots import display, save, write_markdown

__all__ = ['sensitivity_report', 'tolerance_report', 'pareto_report']


def _start(out: str | Path) -> Path:
    from igp_sim import plots  # noqa: F401  (selects the Agg backend)

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def _range_line(name: str, bounds: Sequence[Any]) -> str:
    """``- `name`: LOW .. HIGH unit`` (a relative edge: in factors of its basis)."""
    scale, unit = display(name, bounds[2] if len(bounds) > 2 else None)
    return f'- `{name}`: {bounds[0] * scale:.4g} .. {bounds[1] * scale:.4g} {unit}'


def sensitivity_report(result: Mapping[str, Any], out: str | Path) -> Path:
    """Bar charts and ``report.md`` of ``sensitivity.run_sensitivity``'s result."""
    import matplotlib.pyplot as plt

    out = _start(out)
    sobol = result['method'] == 'sobol'
    first, second = ('S1', 'ST') if sobol else ('mu_star', 'sigma')
    lines = ['# Sensitivity study', '', f"- {result['how']}",
             f"- {result['runs']} runs, {result['distinct_points']} distinct design points",
             ''] + [_range_line(n, r) for n, r in result['ranges'].items()]
    files = []
    for metric, entry in result['metrics'].items():
        lines += ['', f'## {metric}', '']
        if entry['indices'] is None:
            lines.append(f"no indices: {entry['reason']}")
            continue
        indices = entry['indices']
        names = sorted(indices, key=lambda n: indices[n][second if sobol else first])
        scale = 1.0 if sobol else display(metric)[0]
        unit = '' if sobol else f' [{display(metric)[1]}]'
        head = '| parameter | S1 | 95 % | ST | 95 % |' if sobol else \
            f'| parameter | mu*{unit} | 95 % | sigma{unit} |'
        lines += [head, '|' + '---|' * (head.count('|') - 1)]
        for n in names[::-1]:
            i = indices[n]
            lines.append(f"| {n} | {i['S1']:.3f} | {i['S1_conf']:.3f} | {i['ST']:.3f} | "
                         f"{i['ST_conf']:.3f} |" if sobol else
                         f"| {n} | {i['mu_star'] * scale:.4g} | {i['mu_star_conf'] * scale:.2g} "
                         f"| {i['sigma'] * scale:.4g} |")
        fig, ax = plt.subplots(figsize=(6.4, 0.6 * len(names) + 1.6))
        y = np.arange(len(names))
        a = np.array([indices[n][first] for n in names]) * scale
        b = np.array([indices[n][second] for n in names]) * scale
        ea = np.array([indices[n][f'{first}_conf'] for n in names]) * scale
        eb = np.array([indices[n]['ST_conf'] for n in names]) if sobol else None
        ax.barh(y - 0.2, a, 0.4, xerr=ea, color='#2471a3', capsize=3,
                label=('S1 (alone)' if sobol else 'mu* (effect)'))
        ax.barh(y + 0.2, b, 0.4, xerr=eb, color='#e67e22', capsize=3,
                label=('ST (with interactions)' if sobol else 'sigma (non-linearity, '
                       'interaction)'))
        ax.set_yticks(y, names)
        ax.set_xlabel('Sobol index (share of the variance)' if sobol else
                       f'{metric} per whole range [{display(metric)[1]}]')
        ax.set_title(f'{metric}: {"Sobol indices" if sobol else "Morris screening"}')
        ax.grid(alpha=0.3, axis='x')
        ax.legend(fontsize=8, loc='lower right')
        files.append(save(fig, out / f'sensitivity_{metric}.png'))
    return write_markdown(out, lines, files)


def tolerance_report(result: Mapping[str, Any], out: str | Path) -> Path:
    """Histograms and ``report.md`` of ``tolerance.run_tolerance``'s result."""
    import matplotlib.pyplot as plt

    out = _start(out)
    lines = ['# Tolerance study', '',
             f"- {result['samples']} points, design {result['design']}, seed {result['seed']}; "
             f"{result['not_ok']} not ok (left out)"] + \
        [f'- {d}' for d in result['distributions']]
    files = []
    for metric, entry in result['metrics'].items():
        scale, unit = display(metric)
        lines += ['', f'## {metric}', '',
                  f"mean {entry['mean'] * scale:.4g} {unit} (95 %: "
                  f"{entry['mean_ci'][0] * scale:.4g} .. {entry['mean_ci'][1] * scale:.4g}), "
                  f"sd {entry['std'] * scale:.3g}, 5 / 50 / 95 %: {entry['q05'] * scale:.4g} "
                  f"/ {entry['median'] * scale:.4g} / {entry['q95'] * scale:.4g} {unit}"]
        values = np.asarray(result['values'][metric], dtype=float) * scale
        values = values[np.isfinite(values)]
        if not values.size:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        ax.hist(values, bins=min(50, max(10, values.size // 10)), color='#2471a3',
                alpha=0.85)
        for limit, p in entry['limits'].items():
            ax.axvline(p['value'] * scale, color='#c0392b', lw=2,
                       label=f"{limit}: P = {p['probability']:.3g} "
                             f"({p['ci95'][0]:.3g} .. {p['ci95'][1]:.3g})")
            lines.append(f"- P({limit}) = {p['probability']:.4g}, 95 % "
                         f"{p['ci95'][0]:.4g} .. {p['ci95'][1]:.4g} ({p['beyond']} of "
                         f"{p['of']})")
        ax.set_xlabel(f'{metric} [{unit}]')
        ax.set_ylabel('points')
        ax.set_title(f'{metric}: {values.size} points')
        if entry['limits']:
            ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        files.append(save(fig, out / f'tolerance_{metric}.png'))
    return write_markdown(out, lines, files)


def _around(values: np.ndarray) -> tuple[float, float]:
    """An axis range holding ``values`` with half their span (or 5 %) either side."""
    low, high = float(np.min(values)), float(np.max(values))
    pad = 0.5 * (high - low) or 0.05 * max(abs(low), 1e-12)
    return low - pad, high + pad


def pareto_report(report: Mapping[str, Any], rows: Sequence[Mapping[str, Any]],
                  names: Sequence[str], out: str | Path) -> Path:
    """The front of ``optimize.optimize_pareto``'s report over every evaluated row, and
    ``report.md``.
    """
    import matplotlib.pyplot as plt

    from igp_sim.study.optimize import metric_value

    out = _start(out)
    objectives = [(o.lstrip('-'), -1.0 if o.startswith('-') else 1.0)
                  for o in report['objectives']]
    front, chosen = report['pareto'], report['chosen']
    (m1, _), (m2, _) = objectives[:2]
    s1, u1 = display(m1 if m1 != 'peak' else 'p1_peak')
    s2, u2 = display(m2 if m2 != 'peak' else 'p1_peak')

    def xy(rs: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([metric_value(r, m1) for r in rs]) * s1,
                np.array([metric_value(r, m2) for r in rs]) * s2)

    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    ok = [r for r in rows if r['status'] == 'ok']
    ex, ey = xy(ok)
    label = f'{len(ok)} evaluations'
    if front:
        fx, fy = xy(front)
        # the view: the front and as much again around it (far dominated points left out)
        box = [_around(fx), _around(fy)]
        shown = (ex >= box[0][0]) & (ex <= box[0][1]) & (ey >= box[1][0]) & (ey <= box[1][1])
        if not shown.all():
            label += f' ({int((~shown).sum())} outside the view)'
        ax.set_xlim(*box[0])
        ax.set_ylim(*box[1])
    ax.scatter(ex, ey, s=12, color='#aab7b8', label=label)
    if front:
        ax.plot(fx, fy, 'o-', color='#2471a3', ms=5, label=f'Pareto set ({len(front)})')
        cx, cy = xy([chosen])
        ax.plot(cx, cy, marker='*', ms=18, color='#ff4136', mec='black', ls='none',
                label='chosen (knee)')
    ax.set_xlabel(f'{report["objectives"][0]} [{u1}]')
    ax.set_ylabel(f'{report["objectives"][1]} [{u2}]')
    ax.set_title('several objectives: NSGA-II')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    files = [save(fig, out / 'pareto_front.png')]
    lines = ['# Multi-objective optimisation', '', f"- {report['method']}",
             f"- objectives: {', '.join(report['objectives'])}; constraints: "
             f"{', '.join(report['constraints']) or 'none'}",
             f"- {report['evaluations']} evaluations, {len(front)} points in the Pareto set",
             '', '## Pareto set', '',
             '| ' + ' | '.join([*names, *report['objectives']]) + ' |',
             '|' + '---|' * (len(names) + len(objectives))]
    for r in front:
        cells = [f'{r[n] * display(n)[0]:.4g}' for n in names] + \
            [f'{metric_value(r, m) * display(m if m != "peak" else "p1_peak")[0]:.4g}'
             for m, _ in objectives]
        mark = ' (chosen)' if r is chosen else ''
        lines.append('| ' + ' | '.join(cells) + f' |{mark}')
    return write_markdown(out, lines, files)
