"""The ``faults`` parameter edited one entry at a time (the ``~/add_fault`` and ``~/clear_fault``
services of pump_node), without ROS.

The parameter stays the one statement of the fault list: a service does not change the
instrument behind it, it writes the list with one entry more or less (``with_entry``,
``without``), which the node then sets as the parameter (so every check of a parameter set
applies, and ``ros2 param get`` shows what is armed). Every entry of the new text carries its
name explicitly: a default name (``<kind>-<index>``) would change with the entry's position
once an earlier entry is cleared. The entries are otherwise written as they were given (an
entry without ``start`` stays without: it began when it was added, and begins again at t = 0
after a reset, like every such entry).
"""

from __future__ import annotations

from typing import Any

import yaml

from igp_sim.instrument.faults import _load, _short, parse_faults
from igp_sim.parameters import ParameterError

__all__ = ['entries', 'with_entry', 'without', 'list_text']


def entries(text: str) -> list[dict[str, Any]]:
    """The entries of a valid ``faults`` text as mappings, each with its ``name``."""
    faults = parse_faults(text)
    if not faults:
        return []
    data = _load(text)
    items = [data] if isinstance(data, dict) else list(data)
    return [{'name': fault.name, **item} for item, fault in zip(items, faults, strict=True)]


def list_text(items: list[dict[str, Any]]) -> str:
    """A ``faults`` text of ``items``: one flow mapping per line, keys in the given order."""
    if not items:
        return '[]'
    lines = [yaml.safe_dump(item, default_flow_style=True, sort_keys=False, width=1 << 16)
             .strip() for item in items]
    return '[' + ',\n '.join(lines) + ']'


def with_entry(text: str, entry: str) -> tuple[str, str]:
    """``(new text, name)``: the list ``text`` with the one entry ``entry`` (a YAML mapping,
    e.g. ``{name: s1, channel: p1, kind: stuck, duration: 0.5}``) appended;
    ``ParameterError`` naming what is wrong with it (not YAML, not one mapping, a field, a
    name taken, or a list that would be too long or too many entries).
    """
    if not isinstance(entry, str):
        raise ParameterError(f'fault entry must be a string holding a YAML mapping, not '
                             f'{type(entry).__name__}')
    item = _load(entry)
    if not isinstance(item, dict):
        raise ParameterError(f'fault entry: expected one YAML mapping such as "{{name: s1, '
                             f'channel: p1, kind: stuck, duration: 0.5}}", got {_short(item)}')
    nested = [key for key, value in item.items() if isinstance(value, dict | list)]
    if nested:  # (refused before it is written out: YAML aliases can make it huge)
        raise ParameterError(f'fault entry: field {_short(nested[0])}: invalid value '
                             f'{_short(item[nested[0]])}; valid: a scalar')
    items = entries(text)
    new = list_text(items + [item])
    faults = parse_faults(new)  # the entry checked in its place (index, name unique)
    items.append({'name': faults[-1].name, **item})
    return list_text(items), faults[-1].name


def without(text: str, name: str) -> str:
    """The list ``text`` without the fault ``name``; ``ParameterError`` (naming the faults
    listed) if there is none of that name.
    """
    items = entries(text)
    kept = [item for item in items if item['name'] != name]
    if len(kept) == len(items):
        listed = ', '.join(item['name'] for item in items) or 'none'
        raise ParameterError(f'no fault named {_short(name)}; faults listed: {listed}')
    return list_text(kept)
