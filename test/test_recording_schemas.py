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
        # MSG: the name as the field writes it: pkg/Type (rosbag2, jazzy)
        assert name.count('/') == 1 and '/msg/' not in name
        assert text == installed(schemas.normalize_type_name(name)).read_text()
    # every non-primitive field type of every part is itself a part, named as written
    assert _deps(type_name) == set(parts)


def _deps(type_name: str) -> set[str]:
    todo, seen = [type_name], set()
    while todo:
        name = todo.pop()
        package = name.split('/')[0]
        text = installed(schemas.normalize_type_name(name)).read_text()
        for dep in schemas._dependencies(text, package, 'msg'):
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return seen


def test_separator_lines_are_80_equals_signs_and_headers_follow():
    text = schemas.message_definition('diagnostic_msgs/msg/DiagnosticArray').text
    lines = text.split('\n')
    separators = [i for i, line in enumerate(lines) if set(line) == {'='}]
    assert len(separators) == 4  # DiagnosticStatus, KeyValue, Header, Time
    for i in separators:
        assert len(lines[i]) == 80
        assert lines[i + 1].startswith('MSG: ')


def test_diagnostic_array_text_exactly_as_rosbag2_writes_it():
    """rosbag2 (jazzy) LocalMessageDefinitionSource: dependencies in std::set order of the
    names as written (``std_msgs/Header``; relative ``DiagnosticStatus`` and ``KeyValue`` as
    ``diagnostic_msgs/...``), depth first; what Foxglove's parser resolves."""
    text = schemas.message_definition('diagnostic_msgs/msg/DiagnosticArray').text
    sep = '=' * 80
    expected = (installed('diagnostic_msgs/msg/DiagnosticArray').read_text() +
                f'\n{sep}\nMSG: diagnostic_msgs/DiagnosticStatus\n' +
                installed('diagnostic_msgs/msg/DiagnosticStatus').read_text() +
                f'\n{sep}\nMSG: diagnostic_msgs/KeyValue\n' +
                installed('diagnostic_msgs/msg/KeyValue').read_text() +
                f'\n{sep}\nMSG: std_msgs/Header\n' +
                installed('std_msgs/msg/Header').read_text() +
                f'\n{sep}\nMSG: builtin_interfaces/Time\n' +
                installed('builtin_interfaces/msg/Time').read_text())
    assert text == expected


def test_float64multiarray_text_exactly():
    text = schemas.message_definition('std_msgs/msg/Float64MultiArray').text
    sep = '=' * 80
    expected = (installed('std_msgs/msg/Float64MultiArray').read_text() +
                f'\n{sep}\nMSG: std_msgs/MultiArrayLayout\n' +
                installed('std_msgs/msg/MultiArrayLayout').read_text() +
                f'\n{sep}\nMSG: std_msgs/MultiArrayDimension\n' +
                installed('std_msgs/msg/MultiArrayDimension').read_text())
    assert text == expected


def _fake_share(tmp_path, monkeypatch, files: dict[str, str]) -> None:
    """Install interface files under tmp_path/share (found first through AMENT_PREFIX_PATH)."""
    for name, text in files.items():
        path = tmp_path / 'share' / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    for cached in (schemas.share_directory, schemas._read, schemas._spec,
                   schemas.message_definition):
        cached.cache_clear()


@pytest.fixture()
def fresh_caches():
    yield
    for cached in (schemas.share_directory, schemas._read, schemas._spec,
                   schemas.message_definition):
        cached.cache_clear()


def test_each_written_name_is_its_own_dependency_like_rosbag2(tmp_path, monkeypatch,
                                                             fresh_caches):
    """``Inner`` and ``fake_msgs/Inner`` are one type written two ways: rosbag2 keys its
    ``seen`` set by the name as written, so the definition appears under both names; the
    same name twice appears once."""
    _fake_share(tmp_path, monkeypatch, {
        'fake_msgs/msg/Outer.msg': 'Inner a\nfake_msgs/Inner b\nInner[] c\nfloat64 x\n',
        'fake_msgs/msg/Inner.msg': 'int32 k\n'})
    text = schemas.message_definition('fake_msgs/msg/Outer').text
    sep = '=' * 80
    assert text == ('Inner a\nfake_msgs/Inner b\nInner[] c\nfloat64 x\n' +
                    f'\n{sep}\nMSG: fake_msgs/Inner\nint32 k\n')


def test_wstring_field_falls_back_to_idl_like_rosbag2(tmp_path, monkeypatch, fresh_caches):
    """``wstring`` is not in rosbag2's PRIMITIVE_TYPES: the .msg lookup of ``pkg/wstring``
    fails and the whole definition is written from the .idl files."""
    idl = ('module fake_msgs {\n  module msg {\n    struct Wide {\n      wstring w;\n    };\n'
           '  };\n};\n')
    _fake_share(tmp_path, monkeypatch, {
        'fake_msgs/msg/Wide.msg': 'wstring w\n', 'fake_msgs/msg/Wide.idl': idl})
    definition = schemas.message_definition('fake_msgs/msg/Wide')
    assert definition.encoding == 'ros2idl'
    assert definition.text == f'{"=" * 80}\nIDL: fake_msgs/msg/Wide\n{idl}'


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
