"""``igp-sim paper``: the paper's Figures 11-15 and a table of its numbers beside ours."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from igp_sim import plots
from igp_sim.core.cycle import CycleResult, simulate_cycle
from igp_sim.core.pressure import PressureModel
from igp_sim.core.summary import cell_summary, geometry_summary
from igp_sim.paper_reference import (
    PAPER_CASES,
    PAPER_CELLS,
    PAPER_GEOMETRY,
    PAPER_PEAK_ANGLES,
    PAPER_PEAKS,
)
from igp_sim.parameters import ModelParameters

FIGURES = {'i': 'fig13_pressure_case_i.png', 'ii': 'fig14_pressure_case_ii.png',
           'iii': 'fig15_pressure_case_iii.png'}


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``paper`` sub-command."""
    p = sub.add_parser(
        'paper', help="reproduce the paper's Figures 11-15 and compare its numbers",
        description="Write the paper's Figures 11-15 (gear pair, cell volumes, p1/p2 for its "
                    "three cases) as PNG files and paper_comparison.md: each number the "
                    "paper reports beside the consistent model and the paper variant.")
    p.add_argument('--out', required=True, metavar='DIR', help='output folder (created)')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Compute the cases, draw the figures and write the table."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs: dict[tuple[str, str], CycleResult] = {}
    for case, overrides in PAPER_CASES.items():
        params = ModelParameters(**overrides)
        for variant in ('consistent', 'paper'):
            runs[case, variant] = simulate_cycle(PressureModel.build(params, variant))
    base = runs['iii', 'consistent'].model
    plots.gear_pair(base, out / 'fig11_gear_pair.png', phi=0.2)
    plots.volumes([('consistent', runs['ii', 'consistent']), ('paper eqs. 15-17',
                                                              runs['ii', 'paper'])],
                  out / 'fig12_volumes.png')
    for case, name in FIGURES.items():
        plots.pressures([('consistent', runs[case, 'consistent']),
                         ('paper variant', runs[case, 'paper'])], out / name,
                        title=f'case ({case}): ' + _case_text(case))
    (out / 'paper_comparison.md').write_text(comparison_table(runs))
    for path in sorted(out.iterdir()):
        print(path)
    return 0


def _case_text(case: str) -> str:
    o = PAPER_CASES[case]
    grooves = 'no groove' if o.get('groove_outlet_edge', 0) < 0 else 'grooves at 0.5 pi m'
    return f"backlash {o['backlash'] * 1e3:.2f} mm, {grooves}"


def comparison_table(runs: dict[tuple[str, str], CycleResult]) -> str:
    """Markdown: each reported number, the consistent model, the paper variant, the reason."""
    cons, pap = runs['ii', 'consistent'].model, runs['ii', 'paper'].model
    g = geometry_summary(cons.geometry)
    width = cons.params.face_width
    lines = [
        '# The paper\'s numbers beside igp_sim',
        '',
        'Guo & Guan 2021, section 4. Inlet 0, outlet 10 MPa. Not given by the paper and taken '
        f'from the parameter table: face width {width * 1e3:g} mm, speed '
        f'{cons.params.speed * 30 / math.pi:.0f} rpm, bulk modulus '
        f'{cons.params.bulk_modulus / 1e9:g} GPa, density {cons.params.density:g} kg/m^3. '
        '"consistent" is the model of docs/model.md; "paper variant" keeps the paper\'s eqs. 15-17 '
        'and its fixed topology (V1 -> outlet, V2 -> inlet over [0, 2 pi/z1]).',
        '',
        '| quantity | paper | consistent | paper variant | why they differ |',
        '|---|---|---|---|---|',
        f"| base pitch [mm] | {PAPER_GEOMETRY['base_pitch']} | {g['base_pitch'] * 1e3:.5f} | "
        f"same | agrees |",
        f"| tooth heights [mm] | {PAPER_GEOMETRY['tooth_height_pinion']} / "
        f"{PAPER_GEOMETRY['tooth_height_ring']} | {g['tooth_height_pinion'] * 1e3:.4f} / "
        f"{g['tooth_height_ring'] * 1e3:.4f} | same | agrees (tips shortened by dy m) |",
    ]
    cells_c, cells_p = cell_summary(cons), cell_summary(pap)
    for name, (value, angle) in PAPER_CELLS.items():
        c, p = cells_c[name], cells_p[name]
        area = c['min'] / width * 1e6
        lines.append(
            f"| {name} min (hj 0.06 mm) | {value} \"mm^3\" at {angle} rad | "
            f"{c['min'] * 1e9:.2f} mm^3 ({area:.3f} mm^2) at {c['min_angle']:.4f} rad | "
            f"{p['min'] * 1e9:.2f} mm^3 at {p['min_angle']:.4f} rad | "
            + _cell_reason(name, cons) + ' |')
    for case, (p1_paper, p2_paper) in PAPER_PEAKS.items():
        rc, rp = runs[case, 'consistent'], runs[case, 'paper']
        for name, paper_value, paper_angle in (('p1', p1_paper, PAPER_PEAK_ANGLES[0]),
                                               ('p2', p2_paper, PAPER_PEAK_ANGLES[1])):
            pc, ac, _ = rc.peak(name)
            pp, ap, _ = rp.peak(name)
            lines.append(
                f'| {name} peak, case ({case}) | {paper_value} MPa at {paper_angle} rad | '
                f'{pc * 1e-6:.1f} MPa at {ac:.4f} rad | {pp * 1e-6:.1f} MPa at {ap:.4f} rad | '
                + _peak_reason(case, name) + ' |')
    lines += ['', 'Minimum pressures (constant bulk modulus allows negative absolute pressure, '
              'as in the paper: these cases set air_fraction 0; the default 0.005 has free air '
              'and a cavitation floor):', '']
    for case in PAPER_CASES:
        rc = runs[case, 'consistent']
        lines.append(f"- case ({case}): p1 min {rc.peak('p1')[2] * 1e-6:.1f} MPa, "
                     f"p2 min {rc.peak('p2')[2] * 1e-6:.1f} MPa (consistent)")
    return '\n'.join(lines) + '\n'


def _cell_reason(name: str, model: PressureModel) -> str:
    g = model.geometry
    return (
        'angle: the paper puts the minima at pi/(2 z1)(1 - 2 hj/pb) and 3 pi/(2 z1), which '
        'assumes equal tooth thickness on the operating pitch circle (u0 = pb/2 = '
        f'{g.base_pitch / 2 * 1e3:.3f} mm); with x1 = {g.params.shift_pinion}, x2 = '
        f'{g.params.shift_ring} the back flank sits at u0 = {g.back_flank_offset * 1e3:.3f} mm. '
        'Value: the paper gives no face width, and its figure cannot be a volume at a '
        'plausible one; both our variants use the polygon minimum (the "graphical method")'
        + ('' if name == 'V1' else '; V2 also differs by the curvature of eq. 17, which is '
           '2/(1 - z1/z2) times too large for an internal pair'))


def _peak_reason(case: str, name: str) -> str:
    if case == 'i':
        return ('each cell is sealed, so P = 10 MPa + beta ln(V_birth/V) exactly; at beta = '
                '1.5 GPa that reaches GPa. The paper\'s 35-40 MPa would need beta of a few '
                'tens of MPa (not an oil) or leakage it does not state')
    if case == 'ii':
        return ('with backlash alone V = V1 + V2 stays sealed (docs/model.md section 8): p1 and p2 '
                'equalise through the backlash and peak together at the V minimum, pi/z1. The '
                'paper\'s V1 -> outlet / V2 -> inlet paths do not exist while V is closed')
    return ('grooves at 0.5 pi m reach the cells only near birth and death (the cells lie '
            'between the edges around their minima), so the peak at the V minimum remains; '
            'the paper variant sees even less because its [0, 2 pi/z1] window misses those '
            'overlaps. The paper\'s unloading areas (its ref. [20]) are not reproducible from '
            'the text')
