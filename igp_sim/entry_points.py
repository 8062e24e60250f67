"""The executables of igp_sim (setup.py's ``console_scripts`` and ``igp-sim ros-install``'s
wrappers): each runs its module's ``main()``, and a missing dependency becomes one message
naming what to install for which Python (``igp_sim.dependencies``), exit code 2, instead of a
``ModuleNotFoundError`` traceback. Nothing but the standard library is imported before it.
"""

from __future__ import annotations

import importlib
import sys

__all__ = ['EXECUTABLES', 'run', 'pump_node', 'managed_pump_node', 'recorder_node',
           'replay_node', 'pressure_controller', 'igp_sim']

#: executable name -> module whose ``main()`` it runs
EXECUTABLES = {
    'pump_node': 'igp_sim.nodes.pump_node',
    'managed_pump_node': 'igp_sim.nodes.managed_pump_node',
    'recorder_node': 'igp_sim.nodes.recorder_node',
    'replay_node': 'igp_sim.nodes.replay_node',
    'pressure_controller': 'igp_sim.nodes.pressure_controller',
    'igp-sim': 'igp_sim.cli.main',
}


def run(name: str) -> int:
    """Import and run executable ``name``; its exit code."""
    try:
        return int(importlib.import_module(EXECUTABLES[name]).main() or 0)
    except ModuleNotFoundError as exc:
        from igp_sim.dependencies import missing_text

        text = missing_text(name, exc)
        if text is None:
            raise
        print(text, file=sys.stderr)
        return 2


def pump_node() -> int:
    """``pump_node``."""
    return run('pump_node')


def managed_pump_node() -> int:
    """``managed_pump_node``."""
    return run('managed_pump_node')


def recorder_node() -> int:
    """``recorder_node``."""
    return run('recorder_node')


def replay_node() -> int:
    """``replay_node``."""
    return run('replay_node')


def pressure_controller() -> int:
    """``pressure_controller``."""
    return run('pressure_controller')


def igp_sim() -> int:
    """``igp-sim``."""
    return run('igp-sim')
