"""``igp-sim simulate``: one mesh cycle (each cell over its whole life) at constant inputs."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from igp_sim.cli.options import add_model_options, check_writable, float_in, model_parameters
from igp_sim.core.cycle import CycleResult, simulate_cycle
from igp_sim.core.cycle_delivery import cycle_delivery, period_angles
from igp_sim.core.pressure import VARIANTS, PressureModel
from igp_sim.core.summary import cell_summary, model_geometry_summary, pressure_summary
from igp_sim.paper_reference import CONSTANT_BETA

#: Radau's relative tolerance: below ~1e-13 it is under scipy's floor (100 x machine epsilon),
#: above 0.1 the pressures are meaningless.
RTOL_RANGE = (1e-13, 0.1)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``simulate`` sub-command."""
    p = sub.add_parser(
        'simulate', help='simulate one mesh cycle and report cells and pressure peaks',
        description='Simulate every trapped cell of one tooth pair over its whole life at '
                    'constant speed and port pressures. Angles in rad with phi = 0 when a '
                    'drive contact is at the pitch point; SI units throughout.')
    add_model_options(p)
    p.add_argument('--variant', choices=VARIANTS, default='consistent',
                   help="'consistent' (docs/model.md) or 'paper' (the paper's literal eqs. 15-17, "
                        "fixed topology and constant bulk modulus: air_fraction 0 unless "
                        "given) [%(default)s]")
    p.add_argument('--json', action='store_true', help='print one JSON object (SI units)')
    p.add_argument('--csv', metavar='FILE', help='write phi,p1,p2,V1,V2,V samples as CSV')
    p.add_argument('--plot', metavar='FILE.png', help='write a pressure and volume plot')
    p.add_argument('--rtol', type=float_in(*RTOL_RANGE), default=1e-8,
                   help=f'Radau relative tolerance [1e-8], valid: [{RTOL_RANGE[0]:g}, '
                        f'{RTOL_RANGE[1]:g}]')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the cycle and print its summary."""
    # the paper variant is the paper's model: constant bulk modulus unless asked otherwise
    params = model_parameters(args, CONSTANT_BETA if args.variant == 'paper' else None)
    for flag, path in (('--csv', args.csv), ('--plot', args.plot)):
        if path:
            check_writable(path, flag)
    if args.plot:
        _check_plot_format(args.plot)
    model = PressureModel.build(params, args.variant)
    result = simulate_cycle(model, rtol=args.rtol)
    # the delivery needs the life on whole steps per mesh period (every live pair from it)
    on_periods = simulate_cycle(model, rtol=args.rtol, angles=period_angles(model))
    delivery = cycle_delivery(model, on_periods.phi, on_periods.p1, on_periods.p2,
                              on_periods.speed, on_periods.inlet_pressure,
                              on_periods.outlet_pressure)
    report = {
        'variant': args.variant,
        'geometry': model_geometry_summary(model),
        'cells': cell_summary(model),
        'pressure': pressure_summary(result),
        'delivery': delivery.summary(),
        'parameters': params.as_dict(),
    }
    if args.csv:
        write_csv(result, args.csv)
    if args.plot:
        _plot(result, args.plot)
    if args.json:
        json.dump(report, sys.stdout, indent=2, default=_json_default)
        sys.stdout.write('\n')
    else:
        _print_text(report)
    return 0


def write_csv(result: CycleResult, path: str) -> None:
    """Samples of the cycle: phi rad, p1/p2 Pa, V1/V2/V m^3 (empty where no cell)."""
    rows = np.column_stack([result.phi, result.p1, result.p2, result.V1, result.V2, result.V])
    with open(path, 'w') as f:
        f.write('phi,p1,p2,V1,V2,V\n')
        for row in rows:
            f.write(','.join('' if math.isnan(v) else repr(float(v)) for v in row) + '\n')


def _check_plot_format(path: str) -> None:
    """Refuse a ``--plot`` file type matplotlib cannot write, before the run."""
    from matplotlib.backend_bases import FigureCanvasBase

    suffix = Path(path).suffix.lstrip('.').lower()
    formats = FigureCanvasBase.get_supported_filetypes()
    if suffix and suffix not in formats:
        raise ValueError(f'--plot {path}: unknown image type {suffix!r}; valid: '
                         f'{", ".join(sorted(formats))}')


def _plot(result: CycleResult, path: str) -> None:
    import matplotlib.pyplot as plt

    from igp_sim import plots  # noqa: F401  (selects the Agg backend)

    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 7))
    top.plot(result.phi, result.p1 * 1e-6, color='#c0392b', label='p1 (V1)')
    top.plot(result.phi, result.p2 * 1e-6, color='#2471a3', label='p2 (V2)')
    top.set_ylabel('pressure [MPa gauge]')
    top.grid(alpha=0.3)
    top.legend()
    for name, colour in (('V1', '#d08b00'), ('V2', '#2e8b57'), ('V', '#444444')):
        bottom.plot(result.phi, getattr(result, name) * 1e9, color=colour, label=name)
    bottom.set_ylabel('volume [mm^3]')
    bottom.set_xlabel('drive angle phi [rad]')
    bottom.grid(alpha=0.3)
    bottom.legend()
    top.set_title(f'{result.model.variant} model, {result.speed * 30 / math.pi:.0f} rpm')
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _print_text(report: dict) -> None:
    g = report['geometry']
    print(f"{report['variant']} model")
    print(f"centre distance {g['center_distance'] * 1e3:.5f} mm, working pressure angle "
          f"{math.degrees(g['working_pressure_angle']):.4f} deg, contact ratio "
          f"{g['contact_ratio']:.4f}, base pitch {g['base_pitch'] * 1e3:.5f} mm")
    i = g['interference']
    print(f"interference: ring tip into pinion {i.get('ring_into_pinion', 0) * 1e6:.1f} um, "
          f"pinion tip into ring {i.get('pinion_into_ring', 0) * 1e6:.1f} um, undercut "
          f"{'yes' if i['pinion_undercut'] else 'no'}")
    for name, c in i.get('cells', {}).items():
        print(f"  {name}: connected region differs from the kinematic cell by up to "
              f"{c['area_difference'] * 1e6:.4g} mm^2 ({c['share_of_minimum']:.2%} of its "
              f"minimum); sealed off up to {c['sealed_area'] * 1e6:.4g} mm^2")
    for name, c in report['cells'].items():
        print(f"{name:>2}: min {c['min'] * 1e9:8.3f} mm^3 at {c['min_angle']:.4f} rad, "
              f"life {c['birth_angle']:.4f} .. {c['death_angle']:.4f} rad")
    for name, p in report['pressure'].items():
        print(f"{name}: peak {p['peak'] * 1e-6:9.3f} MPa at {p['peak_angle']:.4f} rad, "
              f"min {p['min'] * 1e-6:9.3f} MPa")
    d = report['delivery']
    print(f"delivery: {d['flow_mean'] * 6e4:.3f} L/min ({d['volumetric_efficiency']:.2%} of "
          f"{d['displacement'] * 1e6:.4f} cm^3/rev), ripple {d['flow_ripple']:.2%}; torque "
          f"{d['torque_mean']:.3f} N m, ripple {d['torque_ripple']:.2%}; outlet to inlet "
          f"through the cells {d['cross_port_flow'] * 6e4:.4f} L/min")


def _json_default(value: object) -> object:
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.bool_):
        return bool(value)
    raise TypeError(f'not JSON serialisable: {type(value).__name__}')
