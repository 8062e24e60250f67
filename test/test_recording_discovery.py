"""TopicPlan: which topics the recorder subscribes, when, with which type and QoS (no ROS)."""

from __future__ import annotations

import pytest

from igp_sim.recording.discovery import Action, TopicEntry, TopicPlan, parse_topic_entry
from igp_sim.recording.qos import QosProfile

FLOAT = 'std_msgs/msg/Float64'
RELIABLE = QosProfile(reliability='reliable', durability='volatile')
BEST_EFFORT = QosProfile(reliability='best_effort', durability='volatile')
LATCHED = QosProfile(reliability='reliable', durability='transient_local')


def test_entries_with_and_without_a_type():
    assert parse_topic_entry(' speed ') == TopicEntry('speed')
    assert parse_topic_entry('/a/speed:std_msgs/Float64') == TopicEntry('/a/speed', FLOAT)
    assert parse_topic_entry('speed : std_msgs/msg/Float64') == TopicEntry('speed', FLOAT)
    for bad, what in ((':std_msgs/msg/Float64', 'has no topic name'),
                      ('speed:Float64', "'Float64' is not a message type"),
                      ('speed:', "'' is not a message type"),
                      ('speed:a/b/c/d', 'expected NAME:pkg/msg/Type')):
        with pytest.raises(ValueError, match=what):
            parse_topic_entry(bad)


def test_nothing_known_means_nothing_to_do():
    plan = TopicPlan([TopicEntry('/speed')], depth=100)
    assert plan.decide('/speed', [], [], received=False) is None
    assert plan.pending() == ['/speed'] and not plan.subscribed('/speed')


def test_publishers_known_first_settle_at_once_with_rosbag2s_request():
    plan = TopicPlan([TopicEntry('/speed')], depth=100)
    decision = plan.decide('/speed', [FLOAT], [(FLOAT, BEST_EFFORT), (FLOAT, RELIABLE)],
                           received=False)
    assert decision.action is Action.SUBSCRIBE and not decision.provisional
    assert (decision.request.reliability, decision.request.depth) == ('best_effort', 100)
    assert plan.pending() == []  # not polled again
    assert plan.decide('/speed', [FLOAT], [(FLOAT, RELIABLE)], received=True) is None


@pytest.mark.parametrize('how', ['given', 'learned from a subscriber'])
def test_known_type_subscribes_before_any_publisher(how):
    entry = TopicEntry('/speed', FLOAT if how == 'given' else None)
    types = [] if how == 'given' else [FLOAT]
    plan = TopicPlan([entry], depth=50)
    decision = plan.decide('/speed', types, [], received=False)
    assert decision.action is Action.SUBSCRIBE and decision.provisional
    assert decision.type_name == FLOAT
    assert (decision.request.reliability, decision.request.durability) == ('reliable',
                                                                           'volatile')
    assert plan.subscribed('/speed') and plan.pending() == ['/speed']
    # publishers offering what the provisional subscription already is: settle, keep it
    decision = plan.decide('/speed', [FLOAT], [(FLOAT, RELIABLE)], received=False)
    assert decision.action is Action.SETTLE and not decision.incompatible
    assert plan.pending() == []


@pytest.mark.parametrize(('offer', 'durability', 'reliability'), [
    (LATCHED, 'transient_local', 'reliable'), (BEST_EFFORT, 'volatile', 'best_effort')])
def test_provisional_subscription_is_replaced_while_nothing_was_received(offer, durability,
                                                                         reliability):
    plan = TopicPlan([TopicEntry('/speed', FLOAT)], depth=10)
    plan.decide('/speed', [], [], received=False)
    decision = plan.decide('/speed', [FLOAT], [(FLOAT, offer)], received=False)
    assert decision.action is Action.RESUBSCRIBE
    assert (decision.request.durability, decision.request.reliability) == (durability,
                                                                           reliability)
    assert plan.pending() == []


def test_provisional_subscription_that_received_is_kept_and_a_best_effort_offer_flagged():
    plan = TopicPlan([TopicEntry('/speed', FLOAT)], depth=10)
    plan.decide('/speed', [], [], received=False)
    decision = plan.decide('/speed', [FLOAT], [(FLOAT, RELIABLE), (FLOAT, BEST_EFFORT)],
                           received=True)
    assert decision.action is Action.SETTLE and decision.incompatible
    assert decision.request.reliability == 'reliable'


def test_given_type_wins_over_other_publisher_types_which_are_reported():
    plan = TopicPlan([TopicEntry('/x', FLOAT)], depth=10)
    decision = plan.decide('/x', [], [('std_msgs/msg/String', RELIABLE), (FLOAT, RELIABLE)],
                           received=False)
    assert decision.type_name == FLOAT and decision.ignored_types == ('std_msgs/msg/String',)
    # a provisional subscription is not settled by publishers of another type only
    plan = TopicPlan([TopicEntry('/y', FLOAT)], depth=10)
    plan.decide('/y', [], [], received=False)
    assert plan.decide('/y', [], [('std_msgs/msg/String', RELIABLE)], received=False) is None
    assert plan.pending() == ['/y']
