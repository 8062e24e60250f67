"""QoS profiles in rosbag2's YAML and the subscription/publisher choices (no DDS)."""

from __future__ import annotations

import pytest
import yaml

from igp_sim.recording import qos
from igp_sim.recording.qos import INFINITE_NS, QosProfile


def test_yaml_is_rosbag2_version_9_and_round_trips():
    offered = [QosProfile(history='unknown', depth=0, reliability='reliable',
                          durability='transient_local', deadline_ns=INFINITE_NS,
                          lifespan_ns=1_500_000_000, liveliness='automatic',
                          liveliness_lease_duration_ns=INFINITE_NS)]
    text = qos.to_yaml(offered)
    data = yaml.safe_load(text)
    assert data == [{
        'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
        'durability': 'transient_local', 'deadline': {'sec': 9223372036, 'nsec': 854775807},
        'lifespan': {'sec': 1, 'nsec': 500000000}, 'liveliness': 'automatic',
        'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
        'avoid_ros_namespace_conventions': False}]
    assert list(data[0]) == ['history', 'depth', 'reliability', 'durability', 'deadline',
                             'lifespan', 'liveliness', 'liveliness_lease_duration',
                             'avoid_ros_namespace_conventions']
    assert qos.from_yaml(text) == offered
    assert qos.to_yaml([]) == '[]' and qos.from_yaml('[]') == [] and qos.from_yaml('') == []


def test_old_integer_policies_and_foxy_infinity_are_read():
    text = ('- history: 3\n  depth: 0\n  reliability: 2\n  durability: 1\n'
            '  deadline: {sec: 2147483647, nsec: 4294967295}\n  lifespan: {sec: 0, nsec: 0}\n'
            '  liveliness: 1\n  liveliness_lease_duration: {sec: 0, nsec: 0}\n'
            '  avoid_ros_namespace_conventions: false\n')
    (profile,) = qos.from_yaml(text)
    assert profile.reliability == 'best_effort' and profile.durability == 'transient_local'
    assert profile.history == 'unknown' and profile.deadline_ns == INFINITE_NS


def test_bad_yaml_names_the_problem():
    with pytest.raises(ValueError, match='reliability'):
        qos.from_yaml('- {reliability: sometimes}')
    with pytest.raises(ValueError, match='sequence of mappings'):
        qos.from_yaml('reliable')


def test_request_matches_offers_like_rosbag2():
    reliable, best = QosProfile(reliability='reliable'), QosProfile(reliability='best_effort')
    latched = QosProfile(durability='transient_local')
    assert qos.request_for_offers([reliable, reliable]).reliability == 'reliable'
    assert qos.request_for_offers([reliable, best]).reliability == 'best_effort'
    assert qos.request_for_offers([latched]).durability == 'transient_local'
    assert qos.request_for_offers([latched, reliable]).durability == 'volatile'
    assert qos.request_for_offers([], depth=7).depth == 7


def test_replay_offer_repeats_a_consistent_recorded_offer():
    latched = QosProfile(history='unknown', depth=0, durability='transient_local')
    offer = qos.offer_for_recording([latched, latched], depth=50)
    assert (offer.durability, offer.history, offer.depth) == ('transient_local', 'keep_last', 50)
    mixed = qos.offer_for_recording([latched, QosProfile(reliability='best_effort')])
    assert mixed == QosProfile()


def test_rclpy_conversion_round_trips():
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    ros = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    profile = qos.from_rclpy(ros)
    assert profile.reliability == 'best_effort' and profile.depth == 5
    back = qos.to_rclpy(profile)
    assert back.reliability == ReliabilityPolicy.BEST_EFFORT and back.depth == 5
