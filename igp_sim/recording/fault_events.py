"""The ``faults/events`` topic: one ``diagnostic_msgs/msg/DiagnosticStatus`` per edge of a fault,
as pump_node publishes it and a recording keeps it; the windows it describes, and the messages
a ``dropout`` removed. No ROS import (the node converts ``event_status`` to its message).

Each event is the start or the end of a run of samples a fault acted on
(``igp_sim.instrument.fault_events.FaultEvent``)::

    level        WARN (1) at the start, OK (0) at the end
    name         the fault's name (unique in its list; default <kind>-<index>)
    message      "stuck on p1 starts at sample 20000 (t = 1.000000 s)"
    hardware_id  the node's hardware_id
    values       edge: start | end, kind, channel: p1 | p2 | both | t | angle,
                 index: the stream index of the run's first (start) or last (end) sample,
                 t: its stream time in s, written so that it reads back exactly (repr)

Why this type: the event is a few named strings (name, kind, channel, edge) and two exact
numbers, and ``DiagnosticStatus`` carries both as key/values that every ROS tool shows as
they are (``ros2 topic echo``, Foxglove, rosbag2), with a level saying whether the fault is in
force; a ``Float64MultiArray`` holds no names, and a ``String`` would be free text to parse.
Decimal text is exact: the index is an integer, and ``repr`` of a float64 reads back as the
same float64.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence

from igp_sim.instrument.fault_events import EDGES, FaultEvent
from igp_sim.recording.cdr import DiagnosticStatus

__all__ = ['EVENTS_TOPIC', 'EVENT_TYPE', 'EVENT_KEYS', 'EVENTS_DEPTH', 'FaultWindow',
           'event_status', 'event_of', 'fault_windows']

#: The topic, relative to the node's namespace, and its type.
EVENTS_TOPIC = 'faults/events'
EVENT_TYPE = 'diagnostic_msgs/msg/DiagnosticStatus'
#: The key/values of each event, in this order.
EVENT_KEYS = ('edge', 'kind', 'channel', 'index', 't')
#: Keep-last depth of the latched (transient-local) topic: the events a late subscriber gets.
#: 64 faults (the most a list holds) of one window each are 128 events; 4096 hold 2048 on-times
#: of intermittent faults. A subscriber from the start (the recorder) gets every event.
EVENTS_DEPTH = 4096
#: ``DiagnosticStatus`` levels of a start (WARN: a fault is in force) and an end (OK).
LEVELS = {'start': 1, 'end': 0}


def event_status(event: FaultEvent, hardware_id: str = '') -> DiagnosticStatus:
    """The ``DiagnosticStatus`` fields of ``event`` (see the module docstring)."""
    verb = 'starts' if event.edge == 'start' else 'ends'
    return DiagnosticStatus(
        level=LEVELS[event.edge], name=event.name,
        message=f'{event.kind} on {event.channel} {verb} at sample {event.index} '
                f'(t = {event.t:.6f} s)',
        hardware_id=hardware_id,
        values=(('edge', event.edge), ('kind', event.kind), ('channel', event.channel),
                ('index', str(event.index)), ('t', repr(float(event.t)))))


def event_of(status: DiagnosticStatus) -> FaultEvent:
    """The event a status describes; ``ValueError`` naming what is missing or wrong."""
    values = dict(status.values)
    missing = [key for key in EVENT_KEYS if key not in values]
    if missing:
        raise ValueError(f'fault event {status.name!r} lacks {", ".join(missing)}')
    if values['edge'] not in EDGES:
        raise ValueError(f'fault event {status.name!r}: edge {values["edge"][:16]!r} is not '
                         f'one of {", ".join(EDGES)}')
    try:
        index, t = int(values['index']), float(values['t'])
    except ValueError:
        raise ValueError(f'fault event {status.name!r}: index {values["index"][:24]!r} or t '
                         f'{values["t"][:24]!r} is not a number') from None
    return FaultEvent(status.name, values['kind'], values['channel'], values['edge'], index, t)


@dataclasses.dataclass(frozen=True)
class FaultWindow:
    """A run of samples a fault acted on: stream indices ``first .. last`` (``last`` None if no
    end was recorded: the recording stopped while it acted); ``at`` is where its start
    event stands in the recording (the pressure samples recorded before it).
    """

    name: str
    kind: str
    channel: str
    first: int
    last: int | None
    t_first: float
    t_last: float | None
    at: int = 0

    def messages(self, samples_per_message: int) -> int | None:
        """Messages of ``samples_per_message`` samples on the stream's grid (message j holds
        samples ``j N .. j N + N - 1``) that hold a sample of the window; None if open.
        """
        if self.last is None:
            return None
        n = samples_per_message
        return self.last // n - self.first // n + 1


def fault_windows(events: Iterable[tuple[int, FaultEvent]]) -> list[FaultWindow]:
    """The windows of ``(at, event)`` pairs in recording order: each start with the next end of
    the same name (an end without a start, e.g. of a recording begun while a fault acted, is
    left out; a start without an end is an open window).
    """
    open_: dict[str, tuple[int, FaultEvent]] = {}
    windows: list[FaultWindow] = []
    for at, event in events:
        if event.edge == 'start':
            if event.name in open_:
                windows.append(_window(*open_.pop(event.name), None))
            open_[event.name] = (at, event)
        elif event.name in open_:
            windows.append(_window(*open_.pop(event.name), event))
    windows += [_window(at, start, None) for at, start in open_.values()]
    return sorted(windows, key=lambda w: (w.at, w.first))


def _window(at: int, start: FaultEvent, end: FaultEvent | None) -> FaultWindow:
    return FaultWindow(start.name, start.kind, start.channel, start.index,
                       None if end is None else end.index, start.t,
                       None if end is None else end.t, at)


def dropout_windows(windows: Sequence[FaultWindow]) -> list[FaultWindow]:
    """The windows of ``dropout`` faults (their messages were never published)."""
    return [w for w in windows if w.kind == 'dropout']
