"""Message definitions and type hashes of installed ROS 2 interfaces, as rosbag2 stores them.

``message_definition`` builds the self-contained ``ros2msg`` text that rosbag2 (jazzy,
``rosbag2_cpp``'s ``LocalMessageDefinitionSource``) writes into an MCAP Schema record,
byte for byte: the type's own ``.msg`` file first, then every (transitive) dependency, each
after a line of 80 ``=`` and a line ``MSG: <name as the field writes it>`` (``std_msgs/Header``;
``pkg/Type`` for a relative ``Type``), which is what Foxglove's parser looks up. Types whose
``.msg`` files cannot be resolved fall back to ``ros2idl``.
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
# rosbag2's regexes and primitive types (rosbag2_cpp, jazzy, local_message_definition_source.cpp).
# ``wstring`` is not among rosbag2's primitives: a .msg with a wstring field falls back to IDL.
_PACKAGE_TYPENAME_RE = re.compile(r'^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$')
_MSG_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_IDL_INCLUDE_RE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string'})
_MAX_DEPTH = 50
#: rosbag2's three definition formats: delimiter tag and file suffix.
_TAGS = {'msg': 'MSG', 'idl': 'IDL', 'srv': 'SRV'}


class DefinitionNotFoundError(LookupError):
    """No installed ``.msg`` or ``.idl`` file for a type."""


class _NameNotUnderstoodError(ValueError):
    """A type name rosbag2's ``PACKAGE_TYPENAME_REGEX`` does not match."""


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


def _dependencies(text: str, package: str, fmt: str) -> list[str]:
    """Referenced types as rosbag2 collects them.

    A ``std::set`` of the names as the fields write them (``std_msgs/Header``), relative ones
    prefixed with ``package/``.
    """
    if fmt == 'srv':
        return _dependencies(text, package, 'msg') or _dependencies(text, package, 'idl')
    if fmt == 'idl':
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


@functools.cache
def _spec(name: str, fmt: str) -> tuple[str, tuple[str, ...]]:
    """rosbag2's ``load_message_spec``: the file's text and its dependencies.

    ``name`` is as written (``pkg/Type``, ``pkg/msg/Type`` or ``pkg/srv/Type``); ``.msg`` and
    ``.idl`` files are looked for in ``share/pkg/msg/``, ``.srv`` files in ``share/pkg/srv/``.
    """
    match = _PACKAGE_TYPENAME_RE.match(name)
    if not match:
        raise _NameNotUnderstoodError(name)
    package, type_ = match.groups()
    directory = 'srv' if fmt == 'srv' else 'msg'
    path = share_directory(package) / directory / f'{type_}.{fmt}'
    try:
        text = path.read_text(encoding='utf-8')
    except (FileNotFoundError, NotADirectoryError):
        raise DefinitionNotFoundError(f'{name}: no {path}') from None
    return text, tuple(_dependencies(text, package, fmt))


def _delimiter(name: str, fmt: str) -> str:
    return f'{SEPARATOR}\n{_TAGS[fmt]}: {name}\n'


def _full_text(root: str) -> tuple[str, str]:
    """(encoding, text) exactly as rosbag2's ``LocalMessageDefinitionSource::get_full_text``.

    Each dependency is delimited by the name as its field writes it (``MSG: std_msgs/Header``,
    ``MSG: diagnostic_msgs/KeyValue`` for a relative ``KeyValue``), once per distinct written
    name, depth first in sorted order. A ``.msg`` that cannot be resolved completely makes the
    whole definition ``ros2idl``; a name rosbag2 does not understand leaves it empty.
    """
    seen: set[tuple[str, str]] = set()

    def append(name: str, fmt: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionNotFoundError(f'{root}: dependencies nested deeper than {_MAX_DEPTH}')
        text, dependencies = _spec(name, fmt)
        for dep in dependencies:
            if (dep, fmt) not in seen:
                seen.add((dep, fmt))
                text += '\n' + _delimiter(dep, fmt) + append(dep, fmt, depth - 1)
        return text

    try:
        if '/srv/' not in root:
            try:
                return 'ros2msg', append(root, 'msg', _MAX_DEPTH)
            except DefinitionNotFoundError:
                return 'ros2idl', _delimiter(root, 'idl') + append(root, 'idl', _MAX_DEPTH)
        # A service type: its .srv, then each dependency from .msg files, else from .idl files.
        seen.add((root, 'srv'))
        text, dependencies = _spec(root, 'srv')
        result, encoding = _delimiter(root, 'srv') + text, 'unknown'
        for dep in dependencies:
            if (dep, 'msg') in seen:
                continue
            seen.add((dep, 'msg'))
            # rosbag2 appends the MSG delimiter before resolving it, and keeps it on failure.
            result += '\n' + _delimiter(dep, 'msg')
            try:
                result += append(dep, 'msg', _MAX_DEPTH)
                encoding = 'ros2msg'
            except DefinitionNotFoundError:
                if (dep, 'idl') not in seen:
                    seen.add((dep, 'idl'))
                    result += '\n' + _delimiter(dep, 'idl') + append(dep, 'idl', _MAX_DEPTH)
                    encoding = 'ros2idl'
        return encoding, result
    except _NameNotUnderstoodError:
        return 'unknown', ''


@functools.cache
def message_definition(type_name: str) -> MessageDefinition:
    """The complete definition of ``type_name`` as rosbag2 (jazzy) writes it into an MCAP Schema.

    Falls back from ``.msg`` to ``.idl`` files; if neither is installed the encoding is
    ``unknown`` and the text empty (rosbag2 does the same, so the file still opens).
    """
    name = normalize_type_name(type_name)
    try:
        encoding, text = _full_text(name)
    except DefinitionNotFoundError:
        return MessageDefinition(name, 'unknown', '')
    return MessageDefinition(name, encoding, text)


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
