"""Message classes from type names found in files, without importing anything a file names.

A recording's schema names a type (``std_msgs/msg/Float64``). Importing ``<pkg>.msg`` for any
name a file holds would run arbitrary modules (``this/msg/Foo`` prints the Zen of Python).
``message_class`` first checks that the name is ``pkg/msg/Type`` in ROS naming and that
``pkg`` is an installed interface package declaring that message (the ament index's
``rosidl_interfaces`` resource, which rosidl writes for every interface package); only then is
its generated module imported.
"""

from __future__ import annotations

import os
import re
import sys
from importlib import import_module
from pathlib import Path
from typing import Any

__all__ = ['InterfaceError', 'checked_type_name', 'message_class']

_NAME_RE = re.compile(r'^([a-z][a-z0-9_]*)/(?:msg/)?([A-Z][A-Za-z0-9]*)$')
_RESOURCE = Path('share') / 'ament_index' / 'resource_index' / 'rosidl_interfaces'


class InterfaceError(ValueError):
    """A type name that is not an installed ROS 2 message; the message says why."""


def _prefixes() -> list[Path]:
    found = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return found + [Path(sys.prefix)]


def _declared(package: str) -> set[str] | None:
    """The ``msg/<Type>`` entries of an installed interface package, or None if not installed."""
    for prefix in _prefixes():
        try:
            text = (prefix / _RESOURCE / package).read_text(encoding='utf-8')
        except OSError:
            continue
        return {Path(line.strip()).with_suffix('').as_posix()
                for line in text.splitlines() if line.strip()}
    return None


def checked_type_name(name: str) -> tuple[str, str]:
    """``(package, Type)`` of a ``pkg/msg/Type`` (or ``pkg/Type``) name of an installed
    message; ``InterfaceError`` otherwise (nothing is imported).
    """
    match = _NAME_RE.match(name.strip())
    if not match:
        raise InterfaceError(f'{name!r} is not a ROS 2 message type name (pkg/msg/Type)')
    package, type_name = match.groups()
    declared = _declared(package)
    if declared is None:
        raise InterfaceError(f'{package!r} is not an installed interface package')
    if f'msg/{type_name}' not in declared:
        raise InterfaceError(f'{package} declares no message {type_name!r}')
    return package, type_name


def message_class(name: str) -> Any:
    """The Python class of message ``name`` (``InterfaceError`` if it is not installed)."""
    package, type_name = checked_type_name(name)
    try:
        return getattr(import_module(f'{package}.msg'), type_name)
    except (ImportError, AttributeError) as exc:
        raise InterfaceError(f'{package}/msg/{type_name} is declared but its Python code does '
                             f'not load ({exc})') from None
