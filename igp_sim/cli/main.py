"""Entry point of ``igp-sim``: collects the sub-commands of the modules in ``COMMAND_MODULES``."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: Each module defines ``register(subparsers)`` adding its sub-commands; a sub-command's
#: parser gets ``func`` set to a callable ``func(args) -> int``.
COMMAND_MODULES = (
    'igp_sim.cli.simulate_command',
    'igp_sim.cli.paper_command',
    'igp_sim.cli.bench_command',
    'igp_sim.cli.recording_commands',
    'igp_sim.cli.ros_install_command',
    'igp_sim.cli.study_commands',
    'igp_sim.cli.precompile_command',
)


def build_parser() -> argparse.ArgumentParser:
    """The full ``igp-sim`` argument parser."""
    parser = argparse.ArgumentParser(
        prog='igp-sim',
        description='Trapped-oil pressure of an involute internal gear pump: simulation, '
                    'paper reproduction, a ROS 2 bench, and analysis of recorded MCAP files.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a command module not written yet
            if exc.name != name:
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``igp-sim`` with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (ValueError, OSError) as exc:
        print(f'igp-sim {args.command}: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
