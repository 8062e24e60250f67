"""Speed profiles for the bench: steps and linear ramps of the drive-shaft speed over time.

Inline form (``igp-sim bench --profile``), segments separated by commas::

    0:1500rpm, 5:3000rpm                      a step to 3000 rpm at 5 s
    0:1500rpm, 5:ramp 3000rpm over 2s         a ramp from 1500 rpm at 5 s to 3000 rpm at 7 s

Each segment is ``TIME:TARGET``; TIME is seconds from the start of the profile (``5``,
``5s``, ``500ms``); TARGET is a speed (a step) or ``ramp [to] SPEED over DURATION``. A speed
needs a unit: ``rpm`` or ``rad/s``. Before the first segment, and at the start of a ramp in the
first segment, the speed is 0. A ramp must end by the next segment's time.

YAML form (a file ending in ``.yaml``/``.yml``): a list of segments, or a mapping with a
``profile:`` list (and optionally ``duration:`` in s)::

    duration: 10
    profile:
      - {t: 0, speed: 1500 rpm}
      - {t: 5, ramp_to: 3000 rpm, over: 2}

Speeds are returned in rad/s (REP 103); positive is the pumping direction.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import re
from pathlib import Path
from typing import Any

from igp_sim.parameters import ParameterError, validate_value

__all__ = ['RPM', 'Segment', 'SpeedProfile', 'parse_duration', 'parse_speed']

#: 1 rpm in rad/s.
RPM = 2.0 * math.pi / 60.0

_NUMBER = r'[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?'
_SPEED_RE = re.compile(rf'^\s*({_NUMBER})\s*(rpm|rad/s)\s*$', re.IGNORECASE)
_DURATION_RE = re.compile(rf'^\s*({_NUMBER})\s*(s|ms)?\s*$', re.IGNORECASE)
_RAMP_RE = re.compile(r'^\s*ramp\s+(?:to\s+)?(.+?)\s+over\s+(.+?)\s*$', re.IGNORECASE)


def parse_speed(text: Any) -> float:
    """Parse ``"1500rpm"``, ``"157.1 rad/s"`` into rad/s; the value must be in the speed range."""
    match = _SPEED_RE.match(str(text))
    if not match:
        raise ValueError(f'bad speed {text!r}: expected a number with a unit, '
                         'e.g. 1500rpm or 157.08rad/s')
    value = float(match.group(1))
    if match.group(2).lower() == 'rpm':
        value *= RPM
    try:
        return float(validate_value('speed', value))
    except ParameterError as exc:
        raise ValueError(f'bad speed {text!r} (= {value:g} rad/s): {exc}') from None


def parse_duration(text: Any) -> float:
    """Parse ``"2"``, ``"2s"``, ``"500ms"`` into seconds (finite, >= 0)."""
    match = _DURATION_RE.match(str(text))
    if not match:
        raise ValueError(f'bad time {text!r}: expected seconds, e.g. 5, 5s or 500ms')
    value = float(match.group(1))
    if (match.group(2) or 's').lower() == 'ms':
        value /= 1000.0
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f'bad time {text!r}: must be a finite number of seconds >= 0')
    return value


@dataclasses.dataclass(frozen=True)
class Segment:
    """From ``start`` (s), go to ``target`` (rad/s): at once, or linearly over ``ramp`` s."""

    start: float
    target: float
    ramp: float = 0.0

    def describe(self) -> str:
        """Inline text of this segment (speeds in rpm)."""
        speed = f'{self.target / RPM:g}rpm'
        if self.ramp > 0.0:
            return f'{self.start:g}:ramp {speed} over {self.ramp:g}s'
        return f'{self.start:g}:{speed}'


class SpeedProfile:
    """A piecewise-linear speed(t) built from segments sorted by start time."""

    def __init__(self, segments: list[Segment] | tuple[Segment, ...],
                 duration: float | None = None) -> None:
        if not segments:
            raise ValueError('a speed profile needs at least one segment')
        self.segments = tuple(segments)
        #: total duration (s) stated in a YAML file, else None
        self.duration = duration
        for prev, seg in zip(self.segments, self.segments[1:]):
            if seg.start <= prev.start:
                raise ValueError(f'segment {seg.describe()!r} must start after '
                                 f'{prev.describe()!r} (times must increase)')
            if prev.start + prev.ramp > seg.start + 1e-12:
                raise ValueError(f'segment {prev.describe()!r} ramps until '
                                 f'{prev.start + prev.ramp:g} s, after the next segment '
                                 f'{seg.describe()!r} starts')
        self._starts = [s.start for s in self.segments]
        before = [0.0]
        for seg in self.segments[:-1]:
            before.append(seg.target)
        self._before = before

    def speed_at(self, t: float) -> float:
        """Speed in force at ``t`` s after the profile start, rad/s."""
        i = bisect.bisect_right(self._starts, t) - 1
        if i < 0:
            return 0.0
        seg = self.segments[i]
        if seg.ramp > 0.0 and t < seg.start + seg.ramp:
            v0 = self._before[i]
            return v0 + (seg.target - v0) * (t - seg.start) / seg.ramp
        return seg.target

    @property
    def end_time(self) -> float:
        """Time (s) after which the speed stays constant."""
        last = self.segments[-1]
        return last.start + last.ramp

    def describe(self) -> str:
        """The profile in inline form (speeds in rpm); ``parse`` reads it back."""
        return ', '.join(seg.describe() for seg in self.segments)

    @classmethod
    def parse(cls, text: str) -> SpeedProfile:
        """Parse the inline form, e.g. ``"0:1500rpm, 5:ramp 3000rpm over 2s"``."""
        segments = []
        for part in re.split(r'[,;]', text):
            if not part.strip():
                continue
            time_text, sep, target = part.partition(':')
            if not sep:
                raise ValueError(f'bad profile segment {part.strip()!r}: expected TIME:TARGET, '
                                 'e.g. 0:1500rpm or 5:ramp 3000rpm over 2s')
            start = parse_duration(time_text)
            ramp = _RAMP_RE.match(target)
            if ramp:
                segments.append(Segment(start, parse_speed(ramp.group(1)),
                                        _positive_duration(ramp.group(2))))
            else:
                segments.append(Segment(start, parse_speed(target)))
        return cls(segments)

    @classmethod
    def from_yaml(cls, path: str | Path) -> SpeedProfile:
        """Read the YAML form (see the module docstring)."""
        import yaml

        try:
            data = yaml.safe_load(Path(path).read_text())
        except yaml.YAMLError as exc:
            mark = getattr(exc, 'problem_mark', None)
            where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
            problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
            raise ValueError(f'{path}: not a valid YAML speed profile: {problem}{where}'
                             ) from None
        except UnicodeDecodeError:
            raise ValueError(f'{path}: not a text file (expected a YAML speed profile)'
                             ) from None
        try:
            return cls._from_data(data, path)
        except ValueError as exc:
            text = str(exc)
            raise ValueError(text if text.startswith(f'{path}:') else f'{path}: {text}'
                             ) from None

    @classmethod
    def _from_data(cls, data: Any, path: str | Path) -> SpeedProfile:
        duration = None
        if isinstance(data, dict):
            if 'duration' in data:
                duration = parse_duration(data['duration'])
            data = data.get('profile')
        if not isinstance(data, list):
            raise ValueError(f'{path}: expected a list of segments or a mapping '  # noqa: TRY004
                             'with a "profile:" list')
        segments = []
        for item in data:
            if not isinstance(item, dict) or 't' not in item or \
                    ('speed' in item) == ('ramp_to' in item):
                raise ValueError(f'{path}: bad segment {item!r}: expected {{t: TIME, speed: '
                                 'SPEED}} or {t: TIME, ramp_to: SPEED, over: DURATION}')
            start = parse_duration(item['t'])
            if 'speed' in item:
                segments.append(Segment(start, parse_speed(item['speed'])))
            else:
                if 'over' not in item:
                    raise ValueError(f'{path}: segment {item!r}: a ramp needs "over: DURATION"')
                segments.append(Segment(start, parse_speed(item['ramp_to']),
                                        _positive_duration(item['over'])))
        return cls(segments, duration=duration)

    @classmethod
    def load(cls, text: str) -> SpeedProfile:
        """A YAML file if ``text`` names one (``.yaml``/``.yml``), else the inline form."""
        if text.strip().lower().endswith(('.yaml', '.yml')):
            return cls.from_yaml(text.strip())
        return cls.parse(text)


def _positive_duration(text: Any) -> float:
    value = parse_duration(text)
    if value <= 0.0:
        raise ValueError(f'bad ramp duration {text!r}: must be > 0 s (use a step instead)')
    return value
