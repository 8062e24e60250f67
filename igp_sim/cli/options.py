"""Command-line options generated from the parameter table (one flag per model parameter)."""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from igp_sim.parameters import (
    INSTRUMENT_PARAMETERS,
    MODEL_PARAMETERS,
    NODE_PARAMETERS,
    ModelParameters,
    load_yaml,
)

#: names a ROS 2 params file may carry beside the model parameters
_NOT_MODEL = ({row.name for row in NODE_PARAMETERS + INSTRUMENT_PARAMETERS}
              | {'use_sim_time'})


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--params FILE.yaml`` and one ``--<name>`` flag per model parameter."""
    parser.add_argument('--params', metavar='FILE.yaml',
                        help='parameter file: flat name: value mapping or a ROS 2 params file')
    group = parser.add_argument_group('model parameters (SI units; default in brackets)')
    for row in MODEL_PARAMETERS:
        kind = str if row.kind is str else float
        group.add_argument(row.cli_flag, dest=row.name, type=kind, default=None,
                           metavar='VALUE',
                           help=f'{row.description}, {row.unit} [{row.default}] '
                                f'valid: {row.range_text}')


def model_parameters(args: argparse.Namespace,
                     defaults: Mapping[str, Any] | None = None) -> ModelParameters:
    """ModelParameters from the table defaults, then ``defaults`` (e.g. the paper variant's
    constant bulk modulus), then the ``--params`` file, then explicit flags.
    """
    values: dict[str, Any] = dict(defaults or {})
    if getattr(args, 'params', None):
        values.update((k, v) for k, v in load_yaml(args.params).items() if k not in _NOT_MODEL)
    for row in MODEL_PARAMETERS:
        value = getattr(args, row.name, None)
        if value is not None:
            values[row.name] = value
    return ModelParameters.from_mapping(values)


def float_in(low: float, high: float) -> Callable[[str], float]:
    """An argparse ``type`` accepting a finite float in [low, high], refusing the rest clearly."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f'{text!r} is not a number; valid: [{low:g}, {high:g}]') from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f'{text} is outside [{low:g}, {high:g}]')
        return value
    return parse


def check_writable(path: str, flag: str) -> None:
    """Refuse, before any work is done, an output ``path`` that cannot be written.

    Raises ``ValueError`` naming ``flag`` and the reason (missing folder, a folder, not
    writable); creates nothing that stays behind.
    """
    target = Path(path)
    if target.is_dir():
        raise ValueError(f'{flag} {path}: is a folder; give a file name')
    parent = target.parent  # Path('.') for a bare file name
    if not parent.is_dir():
        raise ValueError(f'{flag} {path}: folder {str(parent)!r} does not exist')
    if target.exists():
        if not os.access(target, os.W_OK):
            raise ValueError(f'{flag} {path}: file is not writable')
        return
    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix='.igp-sim-probe-')
    except OSError as exc:
        raise ValueError(f'{flag} {path}: cannot write in {str(parent)!r}: '
                         f'{exc.strerror or exc}') from None
    os.close(fd)
    os.unlink(probe)
