"""Figures of the gear pair, the cell volumes and the trapped pressures (matplotlib, Agg)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from igp_sim.core.cell_polygons import CellGeometry  # noqa: E402
from igp_sim.core.cycle import CycleResult  # noqa: E402
from igp_sim.core.pressure import PressureModel  # noqa: E402

_MM = 1e3


def gear_pair(model: PressureModel, path: str | Path, phi: float = 0.0) -> None:
    """The generated pinion and ring at drive angle phi, with lines of action and grooves."""
    g, prof = model.geometry, model.profiles
    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(12, 6))
    for a in (ax, zoom):
        ring = prof.ring_polygon(phi) * _MM
        pin = prof.pinion_polygon(phi) * _MM
        a.fill(pin[:, 0], pin[:, 1], color='#4a7ab5', alpha=0.55, lw=0.6, ec='#1f3b66',
               label=f'pinion z1={g.params.teeth_pinion}')
        a.plot(*np.vstack([ring, ring[:1]]).T, color='#9b3b2f', lw=1.0,
               label=f'ring z2={g.params.teeth_ring}')
        for cells, colour in (('V1', '#f2b134'), ('V2', '#5bb36b')):
            cell = model.cells[cells]
            if cell.birth <= phi <= cell.death:
                poly = CellGeometry(prof).polygon(cell.inlet_end, cell.outlet_end, phi) * _MM
                a.fill(poly[:, 0], poly[:, 1], color=colour, alpha=0.8, label=cells)
        p = np.array(g.pitch_point) * _MM
        for d in (g.drive_line_point(30e-3), g.coast_line_point(30e-3)):
            e = np.array(d) * _MM
            a.plot([2 * p[0] - e[0], e[0]], [2 * p[1] - e[1], e[1]], 'k--', lw=0.6)
        prm = g.params
        if prm.groove_outlet_edge >= 0:
            a.axvline(prm.groove_outlet_edge * _MM, color='grey', lw=0.8, ls=':')
        if prm.groove_inlet_edge >= 0:
            a.axvline(-prm.groove_inlet_edge * _MM, color='grey', lw=0.8, ls=':')
        a.set_aspect('equal')
        a.set_xlabel('x [mm] (outlet side > 0)')
        a.set_ylabel('y [mm]')
    lim = (g.approach_length + g.base_pitch) * _MM
    zoom.set_xlim(-lim, lim)
    zoom.set_ylim(p[1] - 0.8 * lim, p[1] + 0.6 * lim)
    zoom.set_title(f'mesh zone at phi = {phi:.3f} rad (grooves dotted)')
    ax.set_title('gear pair by the generating method')
    ax.legend(loc='lower left', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def volumes(results: Sequence[tuple[str, CycleResult]], path: str | Path) -> None:
    """V1, V2 and V over drive angle for each labelled result (mm^3)."""
    fig, ax = plt.subplots(figsize=(8, 5))
    styles = ('-', '--', ':')
    for (label, r), ls in zip(results, styles):
        for name, colour in (('V1', '#d08b00'), ('V2', '#2e8b57'), ('V', '#444444')):
            ax.plot(r.phi, getattr(r, name) * 1e9, ls=ls, color=colour, label=f'{name} {label}')
    ax.set_xlabel('drive angle phi [rad] (phi = 0: drive contact at P)')
    ax.set_ylabel('trapped volume [mm^3]')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def pressures(results: Sequence[tuple[str, CycleResult]], path: str | Path, title: str = ''
              ) -> None:
    """p1 and p2 over drive angle (MPa), one panel per labelled result (own scales)."""
    fig, axes = plt.subplots(1, len(results), figsize=(6 * len(results), 4.6), squeeze=False)
    for ax, (label, r) in zip(axes[0], results):
        ax.plot(r.phi, r.p1 * 1e-6, color='#c0392b', label='p1 (V1)')
        ax.plot(r.phi, r.p2 * 1e-6, color='#2471a3', ls='--', label='p2 (V2)')
        ax.axhline(r.outlet_pressure * 1e-6, color='grey', lw=0.7, ls=':', label='outlet')
        ax.set_xlabel('drive angle phi [rad] (phi = 0: drive contact at P)')
        ax.set_ylabel('trapped pressure [MPa gauge]')
        ax.set_title(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
