"""The table -> ROS parameter adapter: descriptors, declaration, the params file, the docs."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from rclpy.parameter import Parameter

from igp_sim import ros_params
from igp_sim.nodes import pump_node
from igp_sim.parameters import (
    INSTRUMENT_PARAMETERS,
    MODEL_PARAMETERS,
    NODE_PARAMETERS,
    ParameterError,
    load_yaml,
    spec,
)

ROS_DOMAIN_ID = 60
REPO = Path(__file__).resolve().parent.parent
ROWS = MODEL_PARAMETERS + NODE_PARAMETERS + INSTRUMENT_PARAMETERS


def test_descriptors_follow_the_table():
    for row in ROWS:
        d = ros_params.descriptor(row, read_only=row.name == 'sample_rate')
        assert d.name == row.name and row.description in d.description
        assert d.read_only == (row.name == 'sample_rate')
        if row.unit not in ('', '-'):
            assert f'[{row.unit}]' in d.description
        assert row.range_text in d.additional_constraints
        if row.kind is float and row.inherits:  # NaN, "not set", is outside any ROS range
            assert not d.floating_point_range and 'or nan' in d.additional_constraints
        elif row.kind is float:
            r = d.floating_point_range[0]
            assert (r.from_value, r.to_value) == (row.low, row.high)
        if row.kind is int:
            r = d.integer_range[0]
            lo, hi = (min(row.choices), max(row.choices)) if row.choices else (row.low, row.high)
            assert (r.from_value, r.to_value, r.step) == (lo, hi, 1)


def test_committed_params_file_equals_the_table():
    path = REPO / 'config' / 'pump.yaml'
    assert path.read_text() == pump_node.params_file(), \
        'config/pump.yaml is stale: regenerate it (see its header)'
    values = load_yaml(path)
    assert list(values) == [row.name for row in ROWS]
    for row in ROWS:
        same = values[row.name] == row.default or (row.inherits and math.isnan(values[row.name]))
        assert same and type(values[row.name]) is row.kind, row.name


def test_yaml_scalars_keep_their_type():
    for value in (1e7, 6e-05, 1e-12, 0.003, 157.08, -9e4, 13, True, False, 'paper', math.inf):
        back = yaml.safe_load(ros_params.yaml_scalar(value))
        assert back == value and type(back) is type(value), (value, back)


def test_docs_parameter_table_is_current():
    doc = (REPO / 'docs' / 'pump_node.md').read_text()
    assert pump_node.parameters_markdown() in doc, \
        'docs/pump_node.md: paste pump_node.parameters_markdown() into the parameter table'


@pytest.fixture(scope='module')
def node(rclpy_context):
    import rclpy
    nodes = []

    def make(overrides=()):
        n = rclpy.create_node(f'params_test_{len(nodes)}', context=rclpy_context,
                              parameter_overrides=list(overrides))
        nodes.append(n)
        return n

    yield make
    for n in nodes:
        n.destroy_node()


def test_declare_uses_defaults_and_overrides(node):
    n = node([Parameter('speed', value=200.0), Parameter('teeth_pinion', value=11)])
    values = ros_params.declare_parameters(n, ROWS, read_only={'sample_rate'})
    assert values['speed'] == 200.0 and values['teeth_pinion'] == 11
    assert values['outlet_pressure'] == spec('outlet_pressure').default
    assert n.describe_parameter('sample_rate').read_only
    assert n.get_parameter('tip_convention').value == 'paper'


def test_declare_reports_every_bad_override(node):
    n = node([Parameter('speed', value='fast'), Parameter('face_width', value=0.0),
              Parameter('module', value=1.0)])
    with pytest.raises(ParameterError) as err:
        ros_params.declare_parameters(n, ROWS)
    text = str(err.value)
    assert "'speed' must be a number" in text
    assert "'face_width'" in text and '(0, 1]' in text  # open bound, beyond the ROS range
    assert "'module'" in text and '0.05' in text


def test_integers_and_numeric_strings_are_doubles_at_start_and_at_run_time(node):
    n = node([Parameter('speed', value=300), Parameter('outlet_pressure', value='5e6'),
              Parameter('teeth_pinion', value=12)])
    values = ros_params.declare_parameters(n, ROWS)
    assert values['speed'] == 300.0 and type(values['speed']) is float
    assert values['outlet_pressure'] == 5e6 and values['teeth_pinion'] == 12
    assert n.get_parameter('speed').type_ == Parameter.Type.DOUBLE
    for value, expected in ((5000000, 5e6), ('5.0e+6', 5e6), (' 2500000 ', 2.5e6)):
        assert n.set_parameters([Parameter('outlet_pressure', value=value)])[0].successful
        assert n.get_parameter('outlet_pressure').value == expected
    bad = n.set_parameters([Parameter('outlet_pressure', value='2e9')])[0]  # same range check
    assert not bad.successful and n.get_parameter('outlet_pressure').value == 2.5e6
    assert not n.set_parameters([Parameter('outlet_pressure', value='high')])[0].successful
    assert not n.set_parameters([Parameter('teeth_pinion', value='13')])[0].successful


def test_validate_changes():
    good = ros_params.validate_changes([Parameter('speed', value=10.0),
                                        Parameter('use_sim_time', value=True)], {'speed'})
    assert good == {'speed': 10.0}
    with pytest.raises(ParameterError, match=r'\(0, 1\]'):
        ros_params.validate_changes([Parameter('discharge_coeff', value=0.0)],
                                    {'discharge_coeff'})
