"""``igp-sim ros-install``: register a pip install with ament and ``ros2 run``."""

from __future__ import annotations

import argparse
import sys

from igp_sim.ament_install import install


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``ros-install`` sub-command."""
    p = sub.add_parser(
        'ros-install', help='make a pip install visible to ros2 run and ament_index',
        description='Write <prefix>/share/ament_index/.../igp_sim, <prefix>/share/igp_sim/'
                    '{package.xml,launch/*.launch.py,config/*.yaml} and the node executables '
                    'in <prefix>/lib/igp_sim/, as colcon does. Then export '
                    'AMENT_PREFIX_PATH=<prefix> for ros2 run and ros2 launch.')
    p.add_argument('--prefix', default=sys.prefix, help='install prefix (default: %(default)s)')
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    for path in install(args.prefix):
        print(path)
    print(f'export AMENT_PREFIX_PATH={args.prefix}${{AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}}')
    return 0
