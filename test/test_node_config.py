"""The recorder's and the player's configuration without ROS: each parameter checked against
its one table row, the command line's unknown ``-p`` names, and what the recorder stores for
the node publishing the pump's topic (a pump, a replay of one, anything else)."""

from __future__ import annotations

import json
import math
import re

import pytest

from igp_sim.nodes.node_config import Setting, unknown_arguments
from igp_sim.nodes.recorder_node import PARAMETERS as RECORDER
from igp_sim.nodes.replay_node import PARAMETERS as REPLAY
from igp_sim.parameters import ParameterError
from igp_sim.recording.snapshots import RECORDED_PARAMETER, is_pump_topic, snapshot_of


@pytest.mark.parametrize(('row', 'value', 'message'), [
    (Setting('compression', 'zstd', 'c', choices=('zstd', 'lz4', 'none')), 'gzip',
     "parameter compression: 'gzip'; allowed: zstd, lz4, none"),
    (Setting('chunk_size', 4096, 'c', kind=int, low=4096, high=1 << 30), 10,
     'parameter chunk_size: 10 is outside [4096, 1073741824]'),
    (Setting('chunk_size', 4096, 'c', kind=int), 2.5, 'parameter chunk_size: 2.5 is not an '
                                                       'integer'),
    (Setting('chunk_size', 4096, 'c', kind=int), True, 'parameter chunk_size: True is not an '
                                                        'integer'),
    (Setting('rate', 1.0, 'r', kind=float), math.nan, 'parameter rate: nan is not a finite'),
    (Setting('rate', 1.0, 'r', kind=float), 'fast', "parameter rate: 'fast' is not a finite"),
    (Setting('topics', None, 't', kind=list), [1, 2],
     'parameter topics: [1, 2]; expected a list of strings'),
    (Setting('loop', False, 'l', kind=bool), 'yes', "parameter loop: 'yes' is not a bool"),
])
def test_a_value_outside_its_row_is_refused_with_what_is_allowed(row, value, message):
    with pytest.raises(ParameterError, match='^' + re.escape(message)):
        row.check(value)


def test_values_are_coerced_as_the_nodes_use_them():
    assert Setting('rate', 1.0, 'r', kind=float).check(2) == 2.0
    assert isinstance(Setting('rate', 1.0, 'r', kind=float).check(2), float)
    assert Setting('topics', None, 't', kind=list).check(None) == []  # rclpy's `topics:=[]`
    assert Setting('topics', None, 't', kind=list).check(('a',)) == ['a']
    for table in (RECORDER, REPLAY):  # every default passes its own row
        for row in table:
            row.check(row.default)


def test_unknown_p_names_of_the_command_line_are_found():
    argv = ['recorder_node', '--ros-args', '-p', 'outptu:=x.mcap', '--param', 'output:=y',
            '-r', '__ns:=/b', '--', '-p', 'not_ros:=1']
    assert unknown_arguments(argv, [row.name for row in RECORDER]) == ['outptu']
    assert unknown_arguments(['x', '-p', 'a:=1'], ['b']) == []  # outside --ros-args


def test_the_pump_is_stored_a_replay_gives_the_recorded_pump_others_nothing():
    assert is_pump_topic('/b1/pressure') and not is_pump_topic('/b1/pressure_true')
    assert snapshot_of('/pump_node', {'teeth_pinion': 13, 'speed': 157.08}) == {
        'node': '/pump_node', 'speed': '157.08', 'teeth_pinion': '13'}
    recorded = {'node': '/b1/pump_node', 'teeth_pinion': '17', 'speed': '100.0'}
    replay = {'rate': 1.0, RECORDED_PARAMETER: json.dumps(recorded)}
    assert snapshot_of('/replay_node', replay) == {**recorded, 'replayed_by': '/replay_node'}
    for other in ({'rate': 1.0}, {RECORDED_PARAMETER: '{}'}, {RECORDED_PARAMETER: 'not json'},
                  {RECORDED_PARAMETER: json.dumps({'teeth_pinion': 17})}):
        assert snapshot_of('/replay_node', other) is None, other
