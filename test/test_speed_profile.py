"""Speed profiles of the bench: parsing and evaluation (pure Python)."""

from __future__ import annotations

import math

import pytest

from igp_sim.speed_profile import RPM, Segment, SpeedProfile, parse_duration, parse_speed


def test_units():
    assert parse_speed('1500rpm') == pytest.approx(1500 * 2 * math.pi / 60)
    assert parse_speed(' 157.08 rad/s ') == 157.08
    assert parse_speed('-100 RPM') == pytest.approx(-100 * RPM)
    assert parse_duration('5') == 5.0 and parse_duration('2s') == 2.0
    assert parse_duration('500ms') == 0.5


@pytest.mark.parametrize('text, match', [
    ('1500', 'needs|unit'), ('fast', 'number with a unit'), ('20000rpm', r'\[-1100, 1100\]'),
    ('nanrpm', 'number with a unit')])
def test_bad_speed(text, match):
    with pytest.raises(ValueError, match=match):
        parse_speed(text)


def test_steps_and_ramps():
    p = SpeedProfile.parse('0:1500rpm, 5:ramp 3000rpm over 2s, 8:0rpm')
    assert p.segments == (Segment(0.0, 1500 * RPM), Segment(5.0, 3000 * RPM, 2.0),
                          Segment(8.0, 0.0))
    assert p.speed_at(-1.0) == 0.0
    assert p.speed_at(0.0) == p.speed_at(4.99) == 1500 * RPM
    assert p.speed_at(6.0) == pytest.approx(2250 * RPM)
    assert p.speed_at(7.5) == 3000 * RPM
    assert p.speed_at(100.0) == 0.0
    assert p.end_time == 8.0
    assert SpeedProfile.parse(p.describe()).segments == p.segments


def test_ramp_from_rest():
    p = SpeedProfile.parse('0:ramp to 1000rpm over 1s')
    assert p.speed_at(0.5) == pytest.approx(500 * RPM)


@pytest.mark.parametrize('text, match', [
    ('', 'at least one'), ('1500rpm', 'TIME:TARGET'), ('5:1rpm, 2:2rpm', 'must start after'),
    ('0:ramp 1rpm over 5s, 2:3rpm', 'after the next segment'),
    ('0:ramp 1rpm over 0s', 'must be > 0'), ('-1:1rpm', 'bad time')])
def test_bad_profiles(text, match):
    with pytest.raises(ValueError, match=match):
        SpeedProfile.parse(text)


def test_yaml(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('duration: 9\nprofile:\n  - {t: 0, speed: 1500 rpm}\n'
                    '  - {t: 5, ramp_to: 3000 rpm, over: 2}\n')
    p = SpeedProfile.load(str(path))
    assert p.duration == 9.0
    assert p.segments == SpeedProfile.parse('0:1500rpm,5:ramp 3000rpm over 2s').segments
    path.write_text('- {t: 0, ramp_to: 100 rad/s}\n')
    with pytest.raises(ValueError, match='over'):
        SpeedProfile.load(str(path))
