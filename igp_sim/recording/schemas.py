"""Message definitions and type hashes of installed ROS 2 interfaces, as rosbag2 stores them.

``message_definition`` builds the self-contained ``ros2msg`` text that rosbag2's MCAP storage
writes into a Schema record: the type's own ``.msg`` file first, then every (transitive)
dependency, each after a line of 80 ``=`` and a ``MSG: pkg/msg/Type`` line (rosbag2's
``docs/message_definition_encoding.md``). Types without a ``.msg`` file fall back to ``ros2idl``.
``type_hash`` reads the RIHS01 hash from the installed ``share/<pkg>/msg/<Type>.json``.

No ROS import is needed: the ``share/`` directories are found through ``AMENT_PREFIX_PATH``, the
interpreter prefix and the location of the generated Python package.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import json
import os
import re
import sys
from pathlib import Path

__all__ = ['MessageDefinition', 'DefinitionNotFoundError', 'SEPARATOR', 'normalize_type_name',
           'share_directory', 'message_definition', 'type_hash', 'split_definition']

#: The line that separates the definitions of a ``ros2msg``/``ros2idl`` schema.
SEPARATOR = '=' * 80

_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_RE = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')
# rosbag2's MSG_FIELD_TYPE_REGEX and IDL_FIELD_TYPE_REGEX (local_message_definition_source.cpp).
_MSG_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_IDL_INCLUDE_RE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'})
_MAX_DEPTH = 50


class DefinitionNotFoundError(LookupError):
    """No installed ``.msg`` or ``.idl`` file for a type."""


@dataclasses.dataclass(frozen=True)
class MessageDefinition:
    """A complete message definition: ``encoding`` is ``ros2msg``, ``ros2idl`` or ``unknown``."""

    type_name: str
    encoding: str
    text: str


def normalize_type_name(name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``; ``ValueError`` for anything else."""
    match = _TYPE_RE.match(name.strip())
    if not match:
        raise ValueError(f'not a ROS 2 interface type name: {name!r} (expected pkg/msg/Type)')
    package, namespace, type_ = match.groups()
    return f'{package}/{namespace or "msg"}/{type_}'


def _prefixes() -> list[Path]:
    """Install prefixes to search for ``share/<pkg>``, in order of precedence."""
    found: list[Path] = []
    for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if entry:
            found.append(Path(entry))
    found.append(Path(sys.prefix))
    return found


@functools.cache
def share_directory(package: str) -> Path:
    """The installed ``share/<package>`` directory; ``DefinitionNotFoundError`` if none exists."""
    candidates = [prefix / 'share' / package for prefix in _prefixes()]
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py -> <prefix>/share/<package>
        module_dir = Path(spec.origin).resolve().parent
        candidates.extend(parent / 'share' / package for parent in module_dir.parents[:5])
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    raise DefinitionNotFoundError(
        f'no share/{package} directory found (looked in AMENT_PREFIX_PATH, {sys.prefix} and '
        'beside the Python package); is the interface package installed?')


def _interface_file(type_name: str, suffix: str) -> Path:
    package, namespace, type_ = normalize_type_name(type_name).split('/')
    return share_directory(package) / namespace / f'{type_}{suffix}'


def _dependencies(text: str, package: str, encoding: str) -> list[str]:
    """Referenced types, sorted as rosbag2 does (a ``std::set`` of the names as written)."""
    if encoding == 'ros2idl':
        return sorted(set(_IDL_INCLUDE_RE.findall(text)))
    names = set()
    for name in _MSG_FIELD_TYPE_RE.findall(text):
        if name in _PRIMITIVES:
            continue
        names.add(name if '/' in name else f'{package}/{name}')
    return sorted(names)


@functools.cache
def _read(type_name: str, suffix: str) -> str:
    path = _interface_file(type_name, suffix)
    try:
        return path.read_text(encoding='utf-8')
    except FileNotFoundError:
        raise DefinitionNotFoundError(f'{type_name}: no {path}') from None


def _full_text(root: str, encoding: str) -> str:
    suffix, tag = ('.msg', 'MSG') if encoding == 'ros2msg' else ('.idl', 'IDL')
    seen = {normalize_type_name(root)}

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionNotFoundError(f'{root}: dependencies nested deeper than {_MAX_DEPTH}')
        text = _read(type_name, suffix)
        package = normalize_type_name(type_name).split('/')[0]
        for dep in _dependencies(text, package, encoding):
            full = normalize_type_name(dep)
            if full in seen:
                continue
            seen.add(full)
            text += f'\n{SEPARATOR}\n{tag}: {full}\n' + append(full, depth - 1)
        return text

    body = append(root, _MAX_DEPTH)
    if encoding == 'ros2idl':
        body = f'{SEPARATOR}\n{tag}: {normalize_type_name(root)}\n' + body
    return body


@functools.cache
def message_definition(type_name: str) -> MessageDefinition:
    """The complete definition of ``type_name`` as rosbag2 writes it into an MCAP Schema.

    Falls back from ``.msg`` to ``.idl`` files; if neither is installed the encoding is
    ``unknown`` and the text empty (rosbag2 does the same, so the file still opens).
    """
    name = normalize_type_name(type_name)
    for encoding in ('ros2msg', 'ros2idl'):
        try:
            return MessageDefinition(name, encoding, _full_text(name, encoding))
        except DefinitionNotFoundError:
            continue
    return MessageDefinition(name, 'unknown', '')


@functools.cache
def type_hash(type_name: str) -> str:
    """The ``RIHS01_<sha256>`` hash of ``type_name`` from its installed ``.json``, or ``''``."""
    name = normalize_type_name(type_name)
    try:
        data = json.loads(_read(name, '.json'))
    except (DefinitionNotFoundError, ValueError):
        return ''
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == name:
            return str(entry.get('hash_string', ''))
    return ''


def split_definition(text: str) -> dict[str, str]:
    """Split a ``ros2msg`` schema into ``{type name or '': text}`` ('' is the top-level type)."""
    parts: dict[str, str] = {}
    name = ''
    lines: list[str] = []
    all_lines = text.split('\n')
    i = 0
    while i < len(all_lines):
        line = all_lines[i]
        if line == SEPARATOR and i + 1 < len(all_lines) and all_lines[i + 1].startswith('MSG: '):
            parts[name] = '\n'.join(lines)
            name = all_lines[i + 1][5:].strip()
            lines = []
            i += 2
            continue
        lines.append(line)
        i += 1
    parts[name] = '\n'.join(lines)
    return parts
