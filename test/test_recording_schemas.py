"""Schema texts and type hashes against the installed interface files (no DDS)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from igp_sim.recording import schemas

TYPES = ['std_msgs/msg/Float64MultiArray', 'std_msgs/msg/Float64',
         'diagnostic_msgs/msg/DiagnosticArray', 'rosgraph_msgs/msg/Clock']


def installed(type_name: str, suffix: str = '.msg') -> Path:
    package, namespace, name = type_name.split('/')
    return schemas.share_directory(package) / namespace / f'{name}{suffix}'


@pytest.mark.parametrize('type_name', TYPES)
def test_definition_is_the_installed_msg_files_with_every_dependency(type_name):
    definition = schemas.message_definition(type_name)
    assert definition.encoding == 'ros2msg'
    parts = schemas.split_definition(definition.text)
    assert parts.pop('') == installed(type_name).read_text()
    for name, text in parts.items():
        assert name.count('/') == 2 and '/msg/' in name  # MSG: pkg/msg/Type
        assert text == installed(name).read_text()
    # every non-primitive field type of every part is itself a part
    expected = {schemas.normalize_type_name(d) for d in _deps(type_name)}
    assert expected == set(parts)


def _deps(type_name: str) -> set[str]:
    todo, seen = [type_name], set()
    while todo:
        name = todo.pop()
        package = name.split('/')[0]
        for dep in schemas._dependencies(installed(name).read_text(), package, 'ros2msg'):
            full = schemas.normalize_type_name(dep)
            if full not in seen:
                seen.add(full)
                todo.append(full)
    return seen


def test_separator_lines_are_80_equals_signs_and_headers_follow():
    text = schemas.message_definition('diagnostic_msgs/msg/DiagnosticArray').text
    lines = text.split('\n')
    separators = [i for i, line in enumerate(lines) if set(line) == {'='}]
    assert len(separators) == 4  # DiagnosticStatus, KeyValue, Header, Time
    for i in separators:
        assert len(lines[i]) == 80
        assert lines[i + 1].startswith('MSG: ')


def test_float64multiarray_text_exactly():
    text = schemas.message_definition('std_msgs/msg/Float64MultiArray').text
    sep = '=' * 80
    expected = (installed('std_msgs/msg/Float64MultiArray').read_text() +
                f'\n{sep}\nMSG: std_msgs/msg/MultiArrayLayout\n' +
                installed('std_msgs/msg/MultiArrayLayout').read_text() +
                f'\n{sep}\nMSG: std_msgs/msg/MultiArrayDimension\n' +
                installed('std_msgs/msg/MultiArrayDimension').read_text())
    assert text == expected


@pytest.mark.parametrize('type_name', TYPES)
def test_type_hash_is_the_installed_rihs01(type_name):
    data = json.loads(installed(type_name, '.json').read_text())
    expected = next(h['hash_string'] for h in data['type_hashes'] if h['type_name'] == type_name)
    assert schemas.type_hash(type_name) == expected
    assert expected.startswith('RIHS01_') and len(expected) == 7 + 64


def test_names_normalize_and_bad_names_are_rejected():
    assert schemas.normalize_type_name('std_msgs/Float64') == 'std_msgs/msg/Float64'
    assert schemas.normalize_type_name('std_msgs/msg/Float64') == 'std_msgs/msg/Float64'
    for bad in ('Float64', 'std_msgs//Float64', 'a/b/c/d', ''):
        with pytest.raises(ValueError, match='not a ROS 2 interface type name'):
            schemas.normalize_type_name(bad)


def test_unknown_type_gives_an_empty_definition_like_rosbag2():
    definition = schemas.message_definition('no_such_pkg/msg/Nothing')
    assert (definition.encoding, definition.text) == ('unknown', '')
    assert schemas.type_hash('no_such_pkg/msg/Nothing') == ''


def test_definitions_parse_in_independent_readers():
    from mcap_ros2._dynamic import generate_dynamic
    from rosbags.typesys import get_types_from_msg
    for type_name in TYPES:
        text = schemas.message_definition(type_name).text
        assert type_name in get_types_from_msg(text, type_name)
        assert generate_dynamic(type_name, text)
