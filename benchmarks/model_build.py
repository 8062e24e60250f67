"""Time to build the pressure model of a new geometry, and to re-pack it for new grooves.

    python benchmarks/model_build.py          # a readable table
    python benchmarks/model_build.py --json   # one JSON object

For each gear set (the paper's, which interferes, and a second one that does not), wall and
CPU time (this process, best of ``--repeats``; the machine may be shared) of:

- ``build_s``: ``PressureModel.build`` for a geometry not seen before (profiles, cells, the
  connected cross-sections on the 401-angle life grids, groove tables, checks); its stages
  ``profiles_s``, ``cells_s``, ``sections_s``;
- ``with_grooves_ms``: ``PressureModel.with_grooves`` for new groove edges (no generation);
- ``edges_per_s``: groove-area tables per second from ``CellSections.groove_areas`` for 1000
  outlet edges at once (V1 and V2, one side each), the design-study sweep's path.

Goals: ``build_s`` under 1 s; 5 design points per core-second when the geometry changes at
every point needs about 0.2 s.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from igp_sim.core.cell_polygons import anchored_cells, cell_sections
from igp_sim.core.geometry import GearPair
from igp_sim.core.pressure import PressureModel
from igp_sim.core.profiles import MeshProfiles, generated_envelope
from igp_sim.parameters import ModelParameters

SETS = {
    'paper': {},
    'z17/23': dict(module=0.002, teeth_pinion=17, teeth_ring=23, shift_pinion=0.3,
                   shift_ring=0.4, pressure_angle=math.radians(25),
                   groove_outlet_edge=0.5 * math.pi * 0.002,
                   groove_inlet_edge=0.5 * math.pi * 0.002),
}


def _best(fn: Callable[[], Any], repeats: int) -> tuple[float, float, Any]:
    """(best wall s, best CPU s, last result) of ``fn``."""
    wall, cpu, out = math.inf, math.inf, None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall = min(wall, time.perf_counter() - w0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu, out


def measure(changes: dict, repeats: int) -> dict[str, float]:
    """The figures above for one gear set."""
    params = ModelParameters(**changes)

    def fresh(fn: Callable[[], Any]) -> Callable[[], Any]:
        """``fn`` with nothing cached from before (the memoised rack envelopes cleared)."""
        return lambda: (generated_envelope.cache_clear(), fn())[1]

    # nothing is cached between builds: every call generates the gears from scratch
    build_wall, build_cpu, model = _best(fresh(lambda: PressureModel.build(params)), repeats)
    g = GearPair.from_parameters(params)
    prof_wall, _, profiles = _best(fresh(lambda: MeshProfiles.generate(g)), repeats)
    cells_wall, _, (cells, geo) = _best(lambda: anchored_cells(profiles), repeats)
    sec_wall, _, _ = _best(lambda: cell_sections(g, cells, geo), repeats)
    edges = np.linspace(0.0, 0.5 * math.pi * params.module * 2, 1000)
    grooves_wall, _, _ = _best(lambda: model.with_grooves(1.1e-3, 2.2e-3, 2), repeats)
    model.sections.groove_areas('V1', edges, +1)  # first call arranges the runs
    model.sections.groove_areas('V2', edges, +1)
    edges_wall, _, _ = _best(lambda: (model.sections.groove_areas('V1', edges, +1),
                                      model.sections.groove_areas('V2', edges, +1)), repeats)
    return {'build_s': build_wall, 'build_cpu_s': build_cpu, 'profiles_s': prof_wall,
            'cells_s': cells_wall, 'sections_s': sec_wall,
            'with_grooves_ms': grooves_wall * 1e3, 'edges_per_s': len(edges) / edges_wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--repeats', type=int, default=3, help='best of this many [3]')
    args = parser.parse_args()
    results = {name: measure(changes, args.repeats) for name, changes in SETS.items()}
    if args.json:
        print(json.dumps(results, indent=2))
        return
    print(f"{'set':8} {'build s':>8} {'cpu s':>7} {'profiles':>9} {'cells':>7} {'sections':>9} "
          f"{'regroove ms':>12} {'edges/s':>9}")
    for name, r in results.items():
        print(f"{name:8} {r['build_s']:8.3f} {r['build_cpu_s']:7.3f} {r['profiles_s']:9.3f} "
              f"{r['cells_s']:7.3f} {r['sections_s']:9.3f} {r['with_grooves_ms']:12.1f} "
              f"{r['edges_per_s']:9.0f}")


if __name__ == '__main__':
    main()
