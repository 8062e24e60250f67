"""The parameter table: validation, YAML loading, errors that name value and range."""

import dataclasses

import pytest

from igp_sim.parameters import (
    MODEL_PARAMETERS,
    ModelParameters,
    ParameterError,
    load_yaml,
    spec,
    validate_value,
)


def test_defaults_match_the_table():
    params = ModelParameters()
    for row in MODEL_PARAMETERS:
        assert getattr(params, row.name) == row.default
    assert {f.name for f in dataclasses.fields(ModelParameters)} == \
        {row.name for row in MODEL_PARAMETERS}


@pytest.mark.parametrize('name, value, words', [
    ('face_width', -0.01, ["'face_width'", '-0.01', '(0, 1]']),
    ('teeth_pinion', 12.5, ["'teeth_pinion'", 'not an integer']),
    ('bulk_modulus', float('nan'), ["'bulk_modulus'", 'not finite']),
    ('tip_convention', 'din', ["'tip_convention'", "'paper'", "'iso'"]),
    ('groove_sides', 3, ["'groove_sides'", 'one of 1, 2']),
    ('speed', 'fast', ["'speed'", 'not a number']),
])
def test_invalid_values_name_parameter_value_and_range(name, value, words):
    with pytest.raises(ParameterError) as err:
        ModelParameters(**{name: value})
    for word in words:
        assert word in str(err.value)


def test_unknown_names_are_rejected_with_the_known_ones():
    with pytest.raises(ParameterError, match="unknown parameter 'modul'.*module"):
        ModelParameters.from_mapping({'modul': 0.003})


def test_replace_validates_the_whole_set_and_leaves_the_original():
    base = ModelParameters()
    with pytest.raises(ParameterError, match='teeth_ring'):
        base.replace(teeth_ring=14)
    assert base.teeth_ring == 19
    assert base.replace(backlash=0.0).backlash == 0.0


def test_integer_parameters_accept_integral_floats():
    assert validate_value('teeth_pinion', 15.0) == 15
    assert isinstance(validate_value('teeth_pinion', 15.0), int)
    assert spec('module').cli_flag == '--module'


def test_yaml_flat_and_ros_layout(tmp_path):
    flat = tmp_path / 'flat.yaml'
    flat.write_text('backlash: 0.0\nspeed: 300.0\n')
    assert load_yaml(flat) == {'backlash': 0.0, 'speed': 300.0}
    ros = tmp_path / 'ros.yaml'
    ros.write_text('pump_node:\n  ros__parameters:\n    backlash: 1.0e-5\n')
    assert load_yaml(ros) == {'backlash': 1e-5}


@pytest.mark.parametrize('name, value, expected', [
    ('discharge_coeff', 0.0, "parameter 'discharge_coeff': invalid value 0.0; valid range (0, 1]"),
    ('teeth_pinion', 3.0, "parameter 'teeth_pinion': invalid value 3; valid range [6, 200]"),
    ('face_width', 2.0, "parameter 'face_width': invalid value 2.0; valid range (0, 1] m"),
    ('speed', float('inf'),
     "parameter 'speed': invalid value inf (not finite); valid: [-1100, 1100] rad/s"),
])
def test_refusals_read_cleanly(name, value, expected):
    """No stray unit dash for unitless parameters; an integral float shown as the integer."""
    with pytest.raises(ParameterError) as err:
        validate_value(name, value)
    assert str(err.value) == expected
