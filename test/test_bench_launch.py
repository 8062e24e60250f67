"""What bench.launch.py starts for a set of arguments, without the launch package: the file is
run against a stand-in of the few launch classes it uses, which resolve arguments, equality
conditions and substitutions as launch does (the defaults, then ``name:=value``)."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import pytest
import yaml

from igp_sim.nodes.recorder_node import DEFAULT_TOPICS

ROOT = Path(__file__).resolve().parent.parent


class _Sub:
    """A substitution: ``resolve(arguments)`` gives its text; ``typed``: a ``ParameterValue``
    with a type (its text is taken as it is, not read as YAML)."""

    def __init__(self, resolve, typed: bool = False) -> None:
        self.resolve, self.typed = resolve, typed


def _text(value, arguments: dict[str, str]):
    return value.resolve(arguments) if isinstance(value, _Sub) else value


def _stand_in() -> dict[str, types.ModuleType]:
    def module(name: str, **members) -> types.ModuleType:
        m = types.ModuleType(name)
        m.__dict__.update(members)
        return m

    class DeclareLaunchArgument:
        def __init__(self, name, default_value='', description=''):
            self.name, self.default = name, default_value

    class Node:
        def __init__(self, **kwargs):
            self.kwargs = kwargs

    class IfCondition:
        def __init__(self, sub):
            self.sub = sub

    def configuration(name):
        return _Sub(lambda a: a[name])

    def equals(left, right):
        return _Sub(lambda a: _text(left, a) == _text(right, a))

    def not_equals(left, right):
        return _Sub(lambda a: _text(left, a) != _text(right, a))

    def path_join(parts):
        return _Sub(lambda a: '/'.join(str(_text(p, a)) for p in parts))

    def parameter_value(value, value_type=None):
        return _Sub(lambda a: _text(value, a), typed=value_type is not None)

    return {
        'launch': module('launch', LaunchDescription=list),
        'launch.actions': module('launch.actions', DeclareLaunchArgument=DeclareLaunchArgument),
        'launch.conditions': module('launch.conditions', IfCondition=IfCondition),
        'launch.substitutions': module(
            'launch.substitutions', EqualsSubstitution=equals, LaunchConfiguration=configuration,
            NotEqualsSubstitution=not_equals, PathJoinSubstitution=path_join),
        'launch_ros': module('launch_ros'),
        'launch_ros.actions': module('launch_ros.actions', Node=Node),
        'launch_ros.parameter_descriptions': module('launch_ros.parameter_descriptions',
                                                    ParameterValue=parameter_value),
        'launch_ros.substitutions': module('launch_ros.substitutions',
                                           FindPackageShare=lambda pkg: f'<share {pkg}>'),
    }


def started(monkeypatch, **given: str) -> dict[str, list]:
    """executable -> the parameters of each node bench.launch.py starts with ``given``; a
    string parameter value is read as YAML, as launch_ros reads a substitution's text."""
    for name, mod in _stand_in().items():
        monkeypatch.setitem(sys.modules, name, mod)
    code = compile((ROOT / 'launch/bench.launch.py').read_text(), 'bench.launch.py', 'exec')
    scope: dict = {}
    exec(code, scope)  # noqa: S102 - the project's own launch file
    actions = scope['generate_launch_description']()
    arguments = {a.name: _text(a.default, {}) for a in actions if hasattr(a, 'default')}
    unknown = set(given) - set(arguments)
    assert not unknown, f'bench.launch.py has no argument {unknown}'
    arguments.update(given)
    out: dict[str, list] = {}
    for node in (a for a in actions if hasattr(a, 'kwargs')):
        condition = node.kwargs.get('condition')
        if condition is not None and not condition.sub.resolve(arguments):
            continue
        parameters = []
        for entry in node.kwargs['parameters']:
            if isinstance(entry, dict):
                entry = {k: _text(v, arguments) if getattr(v, 'typed', False) else
                         yaml.safe_load(_text(v, arguments)) for k, v in entry.items()}
            else:
                entry = _text(entry, arguments)
            parameters.append(entry)
        out.setdefault(node.kwargs['executable'], []).append(parameters)
    return out


def test_the_fault_campaign_bench_records_the_ground_truth_and_the_events(monkeypatch):
    nodes = started(monkeypatch, params_file='config/fault_campaign.yaml', output='run.mcap')
    assert sorted(nodes) == ['pump_node', 'recorder_node']
    (pump,), (recorder,) = nodes['pump_node'], nodes['recorder_node']
    assert pump[0] == 'config/fault_campaign.yaml'
    campaign = yaml.safe_load((ROOT / 'config/fault_campaign.yaml').read_text())
    assert campaign['/**']['ros__parameters']['publish_true_pressure'] is True
    # no topics given: the recorder's default list, which holds what that pump publishes
    assert recorder == [{'output': 'run.mcap', 'use_sim_time': False}]
    assert {'pressure', 'volume', 'pressure_true', 'faults/events',
            '/diagnostics'} <= set(DEFAULT_TOPICS)


@pytest.mark.parametrize('text, topics', [
    ('[pressure, pressure_true]', ['pressure', 'pressure_true']),
    ("['faults/events', '/diagnostics']", ['faults/events', '/diagnostics']),
])
def test_the_topics_argument_is_the_recorders_list(monkeypatch, text, topics):
    nodes = started(monkeypatch, topics=text, replay='old.mcap')
    assert sorted(nodes) == ['recorder_node', 'replay_node']
    (recorder,) = nodes['recorder_node']
    assert recorder == [{'output': '', 'use_sim_time': False, 'topics': topics}]
