"""``igp-sim precompile``: compile the integrator once, into the cache every install of the
same source shares (see ``igp_sim.core.jit``).
"""

from __future__ import annotations

import argparse
import json
import time

from igp_sim.core import jit


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``precompile`` sub-command."""
    p = sub.add_parser(
        'precompile',
        help='compile the integrator now (else the first stream does, about a minute)',
        description='Compile the numba integrator into its cache, keyed by the content of '
                    'the source (not its path), so that the first pump_node start of any '
                    'install of this source (pip, colcon build, --symlink-install) loads it '
                    'in about a second. Prints how long it took and where the cache is. '
                    'Exit 1 if numba cannot be imported.')
    p.add_argument('--json', action='store_true',
                   help='print one JSON object: compiled, needed, seconds, cache_dir, '
                        'reason (and without numba realtime_speed_limit, rad/s)')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Compile (or load) every compiled entry point of the stream; report."""
    began = time.perf_counter()
    from igp_sim.core import startup  # imports numba and builds the dispatchers
    from igp_sim.core.pressure import PressureModel
    from igp_sim.nodes import publishing_loop  # pump_node's loop (no ROS in it)
    from igp_sim.parameters import ModelParameters

    model = PressureModel.build(ModelParameters())
    from igp_sim.instrument import sensor_kernel
    needed = startup.needs_compiling() or not jit.is_cached(
        [publishing_loop.publish_loop, sensor_kernel.respond, sensor_kernel.add_noise,
         sensor_kernel.digitise])
    if not jit.ENABLED:
        limit = startup.realtime_speed_limit(model, 20_000.0)
        report = {'compiled': False, 'needed': False, 'seconds': 0.0, 'cache_dir': '',
                  'reason': jit.DISABLED_REASON,
                  'realtime_speed_limit': limit if limit < float('inf') else None}
        text = (f'not compiled: {jit.DISABLED_REASON}; the pure-Python integrator keeps '
                f'real time up to about {startup.speed_text(limit)} at 20 kHz on this machine')
    else:
        seconds = startup.precompile(model) + publishing_loop.exercise(model)
        report = {'compiled': True, 'needed': needed, 'seconds': seconds,
                  'cache_dir': jit.CACHE_DIR, 'reason': ''}
        verb = 'compiled the integrator in' if needed else 'already compiled: loaded in'
        text = (f'{verb} {seconds:.1f} s ({time.perf_counter() - began:.1f} s in all); '
                f'cache: {jit.CACHE_DIR}')
    print(json.dumps(report) if args.json else text)
    return 0 if jit.ENABLED or jit.DISABLED_REASON.startswith('IGP_SIM_NO_JIT') else 1

