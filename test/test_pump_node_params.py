"""pump_node in a namespace (/bench1) over real DDS: integers and numeric strings for double
parameters at start-up and through the SetParameters service, with the same range checks; the
diagnostics status is named by the fully qualified node name, with the hardware_id parameter."""

from __future__ import annotations

import pytest
from conftest import Listener
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters

ROS_DOMAIN_ID = 70
NODE = '/bench1/pump_node'


@pytest.fixture(scope='module')
def node(launch_node):
    return launch_node('igp_sim.nodes.pump_node', '--ros-args', '-r', '__ns:=/bench1',
                       '-p', 'sample_rate:=2000', '-p', 'publish_rate:=20',  # integers
                       '-p', 'speed:=300', '-p', 'outlet_pressure:=5e6',  # int, numeric string
                       '-p', 'hardware_id:=rig7')


@pytest.fixture(scope='module')
def listener(rclpy_context, node):
    lis = Listener(rclpy_context, 'param_client', topics=('/bench1/pressure',),
                   diag_prefix=NODE)
    assert lis.spin_until(lambda: lis.diagnostics, 20), node.output()
    yield lis
    lis.close()


def call(listener, srv_type, name, request):
    return listener.call(srv_type, f'{NODE}/{name}', request)


def value_of(python_value):
    if isinstance(python_value, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=python_value)
    if isinstance(python_value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=python_value)
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=python_value)


def set_param(listener, name, python_value):
    req = SetParameters.Request(parameters=[Parameter(name=name, value=value_of(python_value))])
    return call(listener, SetParameters, 'set_parameters', req).results[0]


def get_param(listener, name):
    return call(listener, GetParameters, 'get_parameters',
                GetParameters.Request(names=[name])).values[0]


def test_start_up_values_given_as_integers_and_strings(listener, node):
    assert 'ready: 2000 samples/s, 100 samples per message' in node.output()
    for name, expected in (('speed', 300.0), ('outlet_pressure', 5e6), ('sample_rate', 2000.0)):
        value = get_param(listener, name)
        assert value.type == ParameterType.PARAMETER_DOUBLE and value.double_value == expected


@pytest.mark.parametrize('typed', ['5e6', 5000000, '5.0e+6', 5.0e6])
def test_set_outlet_pressure_as_people_type_it(listener, typed):
    assert set_param(listener, 'outlet_pressure', 1e6).successful
    result = set_param(listener, 'outlet_pressure', typed)
    assert result.successful, result.reason
    value = get_param(listener, 'outlet_pressure')
    assert value.type == ParameterType.PARAMETER_DOUBLE and value.double_value == 5e6


def test_converted_values_get_the_same_range_checks(listener):
    for typed in ('2e9', 2000000000):
        result = set_param(listener, 'outlet_pressure', typed)
        assert not result.successful and 'range' in result.reason, result.reason
    result = set_param(listener, 'speed', '5000')
    assert not result.successful and '1100' in result.reason
    result = set_param(listener, 'speed', 'fast')  # not a number: refused by its type
    assert not result.successful and 'type' in result.reason.lower()
    assert set_param(listener, 'speed', 250).successful
    assert get_param(listener, 'speed').double_value == 250.0


def test_diagnostics_named_by_the_fully_qualified_node_name(listener):
    count = len(listener.diagnostics)
    assert listener.spin_until(lambda: len(listener.diagnostics) > count, 5)
    status = listener.diagnostics[-1]
    assert status.name == NODE and status.hardware_id == 'rig7'
    assert set_param(listener, 'hardware_id', 'rig8').successful
    count = len(listener.diagnostics)
    assert listener.spin_until(lambda: len(listener.diagnostics) > count + 1, 5)
    assert listener.diagnostics[-1].hardware_id == 'rig8'
