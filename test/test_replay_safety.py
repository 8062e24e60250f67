"""replay_node refuses crafted recordings (type names, bag folders) and says when it has
nothing to play, instead of importing what a file names or exiting 0 silently."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_replay_node import REPLAY, synthetic_file

from igp_sim.recording.writer import McapWriter

ROS_DOMAIN_ID = 73


def crafted(path: Path, type_names: list[str], messages: bool = True) -> Path:
    writer = McapWriter(path, profile='ros2')
    for i, name in enumerate(type_names):
        schema = writer.add_schema(name, 'ros2msg', b'float64 data\n')
        channel = writer.add_channel(f'/topic{i}', 'cdr', schema, {})
        if messages:
            writer.add_message(channel, 1_000 + i, 1_000 + i, b'\x00\x01\x00\x00' + bytes(8), 1)
    writer.close()
    return path


def play(launch_node, *params: str, timeout: float = 30.0) -> tuple[int, str]:
    args = ['--ros-args']
    for param in params:
        args += ['-p', param]
    node = launch_node(REPLAY, *args, ready=None)
    return node.proc.wait(timeout), node.output()


def test_type_names_from_a_file_are_never_imported(tmp_path, launch_node):
    path = crafted(tmp_path / 'crafted.mcap', ['this/msg/Foo', 'os/path/join',
                                               'std_msgs/msg/NoSuchType'])
    code, output = play(launch_node, f'file:={path}', 'delay:=0.0')
    assert code == 2, output
    assert 'Beautiful is better than ugly' not in output  # `import this` never ran
    assert "replay_node: error: nothing to play in" in output
    assert "/topic0 ('this' is not an installed interface package)" in output
    assert "/topic1 ('os/path/join' is not a ROS 2 message type name (pkg/msg/Type))" in output
    assert "/topic2 (std_msgs declares no message 'NoSuchType')" in output
    assert 'Traceback' not in output


def test_no_message_to_play_is_an_error_and_a_small_queue_is_warned(tmp_path, launch_node):
    path = crafted(tmp_path / 'empty.mcap', ['std_msgs/msg/Float64'], messages=False)
    code, output = play(launch_node, f'file:={path}', 'delay:=0.0', 'queue_depth:=1')
    assert code == 1, output
    assert 'no message to play on /topic0' in output
    assert 'queue_depth 1: a subscriber more than 1 message(s) behind loses messages' in output
    code, output = play(launch_node, f'file:={path}', 'delay:=0.0', 'topics:=[/other]')
    assert code == 2 and 'nothing to play' in output and '/other (not in the recording)' \
        in output, output


@pytest.mark.parametrize('text, expected', [
    ('rosbag2_bagfile_information: [', 'not valid YAML'),
    ('- a\n- b\n', 'expected a mapping with rosbag2_bagfile_information'),
    ('rosbag2_bagfile_information: {relative_file_paths: [/etc/passwd]}\n',
     "'/etc/passwd' points outside the bag folder"),
])
def test_bad_bag_folders_are_refused(tmp_path, launch_node, text, expected):
    bag = tmp_path / 'bag'
    bag.mkdir()
    synthetic_file(bag / 'bag_0.mcap', seconds=0.1)
    (bag / 'metadata.yaml').write_text(text)
    code, output = play(launch_node, f'file:={bag}')
    assert code == 2 and f'replay_node: error: parameter file: {bag}/metadata.yaml' in output
    assert expected in output and 'Traceback' not in output
