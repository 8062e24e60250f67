"""pump_node's Fast DDS writer profile: what it sets, and that a user's configuration wins."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from igp_sim.nodes import dds_profile

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_the_profile_sets_only_the_nack_suppression_of_the_default_writer() -> None:
    root = ET.parse(dds_profile.PROFILE).getroot()
    publishers = root.findall('p:publisher', NS)
    assert len(publishers) == 1 and publishers[0].get('is_default_profile') == 'true'
    settings = [e for e in publishers[0].iter() if len(e) == 0]
    assert [e.tag.split('}')[1] for e in settings] == ['sec', 'nanosec']
    duration = publishers[0].find('p:times/p:nackSupressionDuration', NS)
    assert duration.find('p:sec', NS).text == '0'
    assert duration.find('p:nanosec', NS).text == '5000000'


def test_applied_when_nothing_else_configures_fast_dds(tmp_path: Path) -> None:
    env: dict[str, str] = {}
    note = dds_profile.use_writer_profile(env, str(tmp_path))
    assert env == {'FASTRTPS_DEFAULT_PROFILES_FILE': str(dds_profile.PROFILE)}
    assert 'NACK suppression 5 ms' in note
    env = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
    dds_profile.use_writer_profile(env, str(tmp_path))
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(dds_profile.PROFILE)


def test_a_users_configuration_wins(tmp_path: Path) -> None:
    for given in ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'},
                  {'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'},
                  {'IGP_SIM_FASTDDS_PROFILE': '0'},
                  {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}):
        env = dict(given)
        note = dds_profile.use_writer_profile(env, str(tmp_path))
        assert env == given, note
        assert 'NACK' not in note
    (tmp_path / 'DEFAULT_FASTRTPS_PROFILES.xml').write_text('<profiles/>')
    env = {}
    assert 'DEFAULT_FASTRTPS_PROFILES.xml' in dds_profile.use_writer_profile(env, str(tmp_path))
    assert env == {}


def test_with_localhost_discovery_the_transports_are_loopback_only(tmp_path: Path) -> None:
    for local in ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, {'ROS_LOCALHOST_ONLY': '1'}):
        env = dict(local)
        note = dds_profile.use_writer_profile(env, str(tmp_path))
        assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(dds_profile.LOOPBACK_PROFILE)
        assert '127.0.0.1 only' in note
    root = ET.parse(dds_profile.LOOPBACK_PROFILE).getroot()
    udp, = [d for d in root.iter(f'{{{NS["p"]}}}transport_descriptor')
            if d.findtext('p:type', namespaces=NS) == 'UDPv4']
    assert [a.text for a in udp.iter(f'{{{NS["p"]}}}address')] == ['127.0.0.1']
    participant = root.find('p:participant', NS)
    assert participant.findtext('p:rtps/p:useBuiltinTransports', namespaces=NS) == 'false'
    # the writer profile is the same as without LOCALHOST
    writer = ET.parse(dds_profile.PROFILE).getroot().find('p:publisher', NS)
    assert ET.tostring(root.find('p:publisher', NS)) == ET.tostring(writer)
