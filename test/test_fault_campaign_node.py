"""A fault campaign scripted on a running pump_node over real DDS: ``faults/events`` against
the samples themselves (ideal transducer: ``pressure`` equals ``pressure_true`` bit for bit
outside the announced windows and differs inside them as each fault says), latched for a late
subscriber; ``~/add_fault``, ``~/clear_fault`` and ``~/list_faults`` kept in step with the
``faults`` parameter and refusing hostile requests; an external trigger topic; the noise of a
run after ``~/reset`` repeated, or not with ``reseed_on_reset``. One node process at 2 kHz."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from conftest import Listener
from diagnostic_msgs.msg import DiagnosticStatus
from diagnostic_msgs.srv import AddDiagnostics
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Empty
from std_srvs.srv import Trigger

ROS_DOMAIN_ID = 66
RATE, N = 2000.0, 20  # samples/s, samples per message
EARLY = '[{name: early, channel: p1, kind: stuck, start: 0.5, duration: 0.3}]'


@pytest.fixture(scope='module')
def node(launch_node):
    return launch_node('igp_sim.nodes.pump_node', '--ros-args', '-p', f'sample_rate:={RATE}',
                       '-p', 'publish_rate:=100.0', '-p', 'publish_true_pressure:=true',
                       '-p', 'hardware_id:=rig-7', '-p', f"faults:='{EARLY}'")


@pytest.fixture(scope='module')
def listener(rclpy_context, node):
    lis = Listener(rclpy_context, 'campaign_listener', topics=('pressure', 'pressure_true'),
                   diag_prefix='/pump_node')
    assert lis.spin_until(lambda: min(len(s) for s in lis.streams.values()) >= 3, 20), \
        node.output()
    lis.events = []
    # a late subscriber: the node has run for a while (the early fault may be over)
    lis.spin_until(lambda: lis.rows('pressure_true')[-1, 0] > 1.0, 20)
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    lis.subs.append(lis.node.create_subscription(DiagnosticStatus, '/faults/events',
                                                 lis.events.append, qos))
    yield lis
    lis.close()


def event(status):
    values = {kv.key: kv.value for kv in status.values}
    return (status.name, values['kind'], values['channel'], values['edge'],
            int(values['index']), float(values['t']))


def events_of(listener, name):
    return [event(s) for s in listener.events if s.name == name]


def add(listener, entry):
    return listener.call(AddDiagnostics, '/pump_node/add_fault',
                         AddDiagnostics.Request(load_namespace=entry))


def clear(listener, name):
    return listener.call(AddDiagnostics, '/pump_node/clear_fault',
                         AddDiagnostics.Request(load_namespace=name))


def states(listener):
    response = listener.call(Trigger, '/pump_node/list_faults', Trigger.Request())
    assert response.success, response.message
    return yaml.safe_load(response.message)


def parameter(listener, name):
    res = listener.call(GetParameters, '/pump_node/get_parameters',
                        GetParameters.Request(names=[name]))
    value = res.values[0]
    return value.string_value if value.type == ParameterType.PARAMETER_STRING else \
        value.integer_value


def set_parameter(listener, name, value):
    kind, field = {bool: (ParameterType.PARAMETER_BOOL, 'bool_value'),
                   float: (ParameterType.PARAMETER_DOUBLE, 'double_value')}[type(value)]
    pv = ParameterValue(type=kind, **{field: value})
    req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
    result = listener.call(SetParameters, '/pump_node/set_parameters', req).results[0]
    assert result.successful, result.reason


def newest_t(listener):
    return listener.streams['pressure_true'][-1][2][-1, 0]


def wait_t(listener, t, timeout=20.0):
    assert listener.spin_until(lambda: newest_t(listener) >= t and
                               listener.streams['pressure'][-1][2][-1, 0] >= t - 0.2, timeout)
    listener.spin_for(0.1)


def by_index(listener, topic):
    """{stream index: (p1, p2)} of the samples received on ``topic`` (the latest run)."""
    rows = listener.rows(topic)
    k = np.rint(rows[:, 0] * RATE).astype(np.int64)
    return k, rows[:, 2:4]


def test_a_late_subscriber_gets_the_events_of_a_fault_over_before_it_came(listener):
    assert listener.spin_until(lambda: len(events_of(listener, 'early')) >= 2, 5)
    start, end = events_of(listener, 'early')[:2]
    assert start == ('early', 'stuck', 'p1', 'start', 1000, 0.5)
    assert end == ('early', 'stuck', 'p1', 'end', 1599, 1599 / RATE)
    status = next(s for s in listener.events if s.name == 'early')
    assert status.hardware_id == 'rig-7' and status.level == b'\x01'


def test_events_announce_exactly_the_samples_each_fault_changed(listener):
    s = math.ceil(newest_t(listener)) + 1.0
    k0 = round(s * RATE)
    entries = {
        'g': f'{{name: g, channel: p2, kind: gain, value: 2.0, start: {s}, duration: 0.2}}',
        'shift': f'{{name: shift, channel: p1, kind: offset, value: 1.0e5, start: {s + 0.1}, '
               'duration: 0.15}',
        'gap': f'{{name: gap, kind: dropout, start: {s + 0.4}, duration: 0.1}}',
        'hold': f'{{name: hold, channel: p2, kind: stuck, start: {s + 0.6}, duration: 0.05}}',
    }
    for name, entry in entries.items():
        response = add(listener, entry)
        assert response.success and name in response.message, response.message
    assert set(states(listener)['armed']) == set(entries)
    wait_t(listener, s + 0.9)
    assert listener.spin_until(lambda: all(len(events_of(listener, n)) == 2 for n in entries), 5)
    window = {}
    for name, (first, last) in {'g': (k0, k0 + 399), 'shift': (k0 + 200, k0 + 499),
                                'gap': (k0 + 800, k0 + 999), 'hold': (k0 + 1200, k0 + 1299)
                                }.items():
        (a, b) = events_of(listener, name)
        assert (a[3:5], b[3:5]) == (('start', first), ('end', last)), name
        assert a[5] == first / RATE and b[5] == last / RATE  # t, exactly
        window[name] = (first, last)
    assert events_of(listener, 'gap')[0][1:3] == ('dropout', 'both')
    # the samples: an ideal transducer reads the true pressure except where a fault acts
    k, read = by_index(listener, 'pressure')
    kt, true = by_index(listener, 'pressure_true')
    span = (kt >= k0 - 400) & (kt < k0 + 1700)
    kt, true = kt[span], true[span]
    expected = true.copy()

    def inside(name):
        first, last = window[name]
        return (kt >= first) & (kt <= last)

    expected[inside('g'), 1] *= 2.0
    expected[inside('shift'), 0] += 1.0e5
    hold = inside('hold')
    expected[hold, 1] = expected[np.argmax(hold), 1]  # the reading of its first sample
    published = ~inside('gap')  # the dropout's messages never went out, nothing else missing
    got = dict(zip(k.tolist(), read))
    assert sorted(set(kt[published]) - set(got)) == []
    assert not set(kt[~published]) & set(got)
    assert len(set(kt[~published].tolist())) == 200  # 10 messages of 20 samples
    readings = np.array([got[i] for i in kt[published]])
    np.testing.assert_array_equal(readings, expected[published])
    # /diagnostics names the short faults after they are over (seen since the last status)
    assert listener.spin_until(lambda: any(
        'dropout' in {kv.key: kv.value for kv in st.values}.get('faults_seen', '')
        for st in listener.diagnostics), 3)


def test_services_keep_the_faults_parameter_in_step_and_refuse_hostile_requests(listener):
    listed = yaml.safe_load(parameter(listener, 'faults'))
    assert [e['name'] for e in listed] == ['early', 'g', 'shift', 'gap', 'hold']
    assert set(states(listener)['finished']) >= {'early', 'g', 'shift', 'gap', 'hold'}
    far = math.ceil(newest_t(listener)) + 100.0
    assert add(listener, f'{{name: later, channel: p1, kind: nan, start: {far}}}').success
    assert 'later' in states(listener)['armed']
    assert [e['name'] for e in yaml.safe_load(parameter(listener, 'faults'))][-1] == 'later'
    for entry, says in [
        ('{name: x, channel: p1, kind: stuck', 'not valid YAML'),
        ('[{kind: nan}]', 'one YAML mapping'),
        ('{name: later, channel: p1, kind: nan}', 'a name no other fault has'),
        ('{name: y, channel: p4, kind: nan}', "'channel'"),
        ('{name: z, channel: p1, kind: melt}', "'kind'"),
        ('{name: w, channel: p1, kind: offset, value: 1.0, rate: ' + '9' * 9000 + '}',
         'characters'),
        ('a: &a [1, 2]\nb: *a', 'a scalar'),
    ]:
        response = add(listener, entry)
        assert not response.success and says in response.message, (entry[:40], response)
    flicker = ('{{name: {}, channel: p1, kind: offset, value: 1.0, period: 0.001, duty: 0.5, '
               f'start: {far}}}}}')  # armed, not acting: the cost counts all in force at once
    answers = [add(listener, flicker.format(f'f{i}')) for i in range(4)]
    refused = [a for a in answers if not a.success]
    assert refused and '% of a core' in refused[0].message, [a.message for a in answers]
    for a, i in zip(answers, range(4)):
        if a.success:
            assert clear(listener, f'f{i}').success
    response = clear(listener, 'nobody')
    assert not response.success and 'no fault named' in response.message
    assert 'later' in response.message  # it names the faults listed
    assert clear(listener, 'later').success
    names = [e['name'] for e in yaml.safe_load(parameter(listener, 'faults'))]
    assert names == ['early', 'g', 'shift', 'gap', 'hold']
    assert 'later' not in sum(states(listener).values(), [])


def test_an_external_trigger_topic_starts_its_fault(listener):
    assert add(listener, '{name: kick, channel: p1, kind: offset, value: 5.0e4, '
                         'trigger: external, duration: 0.1}').success
    pub = listener.node.create_publisher(Empty, '/faults/trigger/kick', 10)
    assert listener.spin_until(lambda: pub.get_subscription_count() >= 1, 10)
    pub.publish(Empty())
    assert listener.spin_until(lambda: len(events_of(listener, 'kick')) == 2, 10)
    (a, b) = events_of(listener, 'kick')
    assert b[4] - a[4] == 199  # 0.1 s from the sample it fired on
    wait_t(listener, b[5] + 0.1)
    k, read = by_index(listener, 'pressure')
    kt, true = by_index(listener, 'pressure_true')
    got = dict(zip(k.tolist(), read[:, 0]))
    for i, p in zip(kt, true[:, 0]):
        if a[4] - 50 <= i <= b[4] + 50 and i in got:
            want = p + 5.0e4 if a[4] <= i <= b[4] else p
            assert got[i] == want or (np.isnan(want) and np.isnan(got[i])), i
    listener.node.destroy_publisher(pub)
    assert clear(listener, 'kick').success


def test_the_recorder_keeps_the_events_and_analyze_counts_the_dropped_messages(
        listener, rclpy_context, tmp_path, capsys):
    from mcap.reader import make_reader
    from rclpy.parameter import Parameter as RclpyParameter

    from igp_sim.cli.main import main as igp_sim
    from igp_sim.nodes.recorder_node import RecorderNode

    output = tmp_path / 'campaign.mcap'
    recorder = RecorderNode(context=rclpy_context, parameter_overrides=[
        RclpyParameter('output', value=str(output))])  # the default topics
    listener.executor.add_node(recorder)
    try:
        s = math.ceil(newest_t(listener)) + 1.0
        assert add(listener, f'{{name: gap2, kind: dropout, start: {s}, duration: 0.25}}').success
        wait_t(listener, s + 0.6)
        listener.spin_for(0.3)
    finally:
        listener.executor.remove_node(recorder)
        recorder.finish()
        recorder.destroy_node()
    with open(output, 'rb') as f:  # an independent reader
        counts: dict[str, int] = {}
        for _, channel, _ in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts['/pressure_true'] > 50 and counts['/pressure'] > 50
    assert counts['/faults/events'] >= 12  # the late recorder got the earlier ones too
    assert igp_sim(['analyze', str(output), '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['faults_topic'] == '/faults/events'
    missing = doc['missing_messages']
    assert (missing['messages'], missing['dropped_by_faults'], missing['other']) == (25, 25, 0)
    windows = {w['name']: w for w in doc['faults']}
    assert windows['gap2']['messages_dropped'] == 25 and windows['gap2']['first'] == s * RATE
    assert windows['early']['last'] == 1599


def this_run(listener, topic, count):
    """The samples of ``topic`` received after message ``count`` from its first t = 0 on."""
    msgs = [rows for _, _, rows in listener.streams[topic][count:]]
    first = [rows[0, 0] for rows in msgs].index(0.0)
    rows = np.concatenate(msgs[first:])
    return np.rint(rows[:, 0] * RATE).astype(np.int64), rows[:, 2:4]


def run_noise(listener, node):
    """``~/reset``, then the readings minus the true pressure at t in [0.2, 0.4) s."""
    counts = {topic: len(listener.streams[topic]) for topic in ('pressure', 'pressure_true')}
    restarts = node.output().count('stream started')
    assert listener.call(Trigger, '/pump_node/reset', Trigger.Request()).success
    assert listener.spin_until(lambda: node.output().count('stream started') > restarts, 10)

    def ran(topic):  # the new run's messages, up to t > 0.5 s
        msgs = [rows[0, 0] for _, _, rows in listener.streams[topic][counts[topic]:]]
        return 0.0 in msgs and msgs[-1] > 0.5 and msgs.index(0.0) < len(msgs) - 1

    assert listener.spin_until(lambda: ran('pressure') and ran('pressure_true'), 10)
    k, read = this_run(listener, 'pressure', counts['pressure'])
    kt, true = this_run(listener, 'pressure_true', counts['pressure_true'])
    got = dict(zip(k.tolist(), read))
    truth = dict(zip(kt.tolist(), true))
    return np.array([got[i] - truth[i] for i in range(400, 800)])


def test_noise_repeats_after_reset_unless_reseed_on_reset(listener, node):
    assert add(listener, '{name: again, channel: p1, kind: offset, value: 1.0, '
                         'duration: 0.05}').success  # no start: it begins now
    set_parameter(listener, 'sensor_noise', 1.0e4)
    seed = parameter(listener, 'sensor_seed')
    first = run_noise(listener, node)
    assert ('again', 'offset', 'p1', 'start', 0, 0.0) in events_of(listener, 'again')
    again = run_noise(listener, node)
    assert np.sum(np.isfinite(first)) > 300
    np.testing.assert_array_equal(first, again)  # bit for bit: the same seed
    set_parameter(listener, 'reseed_on_reset', True)
    other = run_noise(listener, node)
    assert not np.array_equal(first[np.isfinite(first)], other[np.isfinite(other)])
    assert listener.spin_until(lambda: parameter(listener, 'sensor_seed') == seed + 1, 5)
    assert f'stream restart: sensor_seed {seed + 1} (reseed_on_reset)' in node.output()
