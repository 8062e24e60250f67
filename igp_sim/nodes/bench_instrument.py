"""The bench instrument on a pump node: transducer, faults, ``pressure_true`` and ``~/reset``.

A thin ROS adapter over ``igp_sim.instrument`` that plugs into ``PumpRuntime`` as its message
processor (``MessageProcessor``). Its parameters are rows of the node's one table, checked by
the node's ``ParameterGate`` (a bad ``faults`` list is refused whole, with the entry and field
named); accepted changes are scheduled from the first sample after the clock time they arrive
at, like every input. On each message it publishes the ideal p1/p2 on ``pressure_true`` (if
``publish_true_pressure``), turns p1/p2 into transducer readings with the faults in force, and
drops (``dropout``) or holds back (``delay``) whole ``pressure``/``volume`` messages.
``~/reset`` (``std_srvs/Trigger``) restarts the stream at t = 0 with fresh cells and a sensor
at rest. Diagnostics gain ``active_faults`` (WARN while one is in force), message and reset
counters.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from igp_sim.core.stream import PRESSURE_CHANNELS
from igp_sim.instrument import Instrument, TransducerSettings, parse_faults
from igp_sim.instrument.delay import DelayLine
from igp_sim.instrument.instrument import warm_up
from igp_sim.nodes.array_publisher import ArrayPublisher
from igp_sim.nodes.gate import samples_per_message
from igp_sim.nodes.processor import LoopSensor, MessageProcessor
from igp_sim.nodes.stream_status import OK, WARN
from igp_sim.parameters import INSTRUMENT_PARAMETERS

#: Instrument parameters fixed at start.
READ_ONLY = frozenset(row.name for row in INSTRUMENT_PARAMETERS if not row.live)
_NAMES = frozenset(row.name for row in INSTRUMENT_PARAMETERS)


class BenchInstrument(MessageProcessor):
    """``PumpRuntime``'s message processor for a bench (see the module docstring); ``values``
    are the node's start-up parameter values (checked by its gate).
    """

    def __init__(self, node: Node, values: Mapping[str, Any]) -> None:
        self.node = node
        self._log = node.get_logger()
        self.sample_rate = float(values['sample_rate'])
        n = samples_per_message(self.sample_rate, values['publish_rate'])
        settings = TransducerSettings.from_parameters(values)
        warm_up()  # (compiled once per version of the source; then loaded in milliseconds)
        self._settings = settings  # the latest accepted (may not have reached the stream yet)
        self._faults_text: str = values['faults']
        self.instrument = Instrument(settings, self.sample_rate,
                                     parse_faults(self._faults_text, 0.0),
                                     teeth=int(values['teeth_pinion']))
        self._lock = threading.Lock()
        self._delay = DelayLine()
        self.dropped = self.delayed = self.resets = self.lost_at_restart = 0
        self._reset_window = 0
        self._true = None
        if values['publish_true_pressure']:
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
            self._true = ArrayPublisher(node, 'pressure_true', PRESSURE_CHANNELS, n, qos)
        self._reset_service = node.create_service(Trigger, '~/reset', self._on_reset)
        if self.instrument.faults:
            self._log.info('faults: ' + ', '.join(
                f'{f.label} from t={f.start:g} s' for f in self.instrument.faults))

    def release(self) -> None:
        """Remove everything this created on the node (a managed node's cleanup)."""
        self.node.destroy_service(self._reset_service)
        if self._true is not None:
            self.node.destroy_publisher(self._true.publisher)

    # --- parameters and reset (executor thread) ----------------------------------------

    def apply(self, changes: Mapping[str, Any]) -> None:
        """Schedule new transducer settings and fault list from the first sample after now
        (the start of entries without one).
        """
        if not _NAMES & changes.keys():
            return
        due = self.timing.due_now()
        settings = TransducerSettings.from_parameters(changes, self._settings)
        faults = None
        if 'faults' in changes:
            faults = parse_faults(changes['faults'], due / self.sample_rate)
            with self._lock:
                self._faults_text = changes['faults']
        self._settings = settings
        self.instrument.schedule(due, settings, faults)
        if faults is not None:
            labels = ', '.join(f.label for f in faults) or 'none'
            self._log.info(f'faults from t={due / self.sample_rate:.6f} s: {labels}')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self.resets += 1
        self._reset_window += 1
        self._log.info('~/reset: restarting the stream at t = 0 with fresh cells '
                       '(a power cycle of the sensor)')
        self.timing.restart('~/reset')
        response.success = True
        response.message = 'the stream restarts at t = 0 with fresh cells'
        return response

    # --- the message processor (production thread) -------------------------------------

    def restart(self, first_index: int) -> None:
        """A (re)start of the stream: the sensor at rest, faults relative to the new t."""
        with self._lock:
            text = self._faults_text
        self.instrument.reset()
        self.instrument.faults = parse_faults(text, first_index / self.sample_rate)
        self.lost_at_restart += self._delay.clear()  # held back by a delay: never published

    def passes_through(self, first_index: int, n: int) -> bool:
        """The message goes out as produced: ideal sensor, no fault or change due in it, none
        held back, and no ``pressure_true`` to publish beside it.
        """
        return (self._true is None and not len(self._delay) and
                self.instrument.passes_through(first_index + n))

    def loop_sensor(self, first_index: int, n: int) -> LoopSensor | None:
        """The transducer's arrays for the compiled loop when the samples ``first_index ..
        first_index + n - 1`` need nothing but the transducer: no fault acts on them, no
        change is due among them, none is held back and no ``pressure_true`` goes out.
        """
        if self._true is not None or len(self._delay):
            return None
        return self.instrument.loop_sensor(first_index, first_index + n)

    def process(self, rows: np.ndarray, first_index: int, volume: np.ndarray
                ) -> list[tuple[np.ndarray, np.ndarray]]:
        if self._true is not None:
            self._true.publish(rows)
        # (t, angle feed the angle triggers and change in place where a freeze fault acts)
        rows[:, 2:4] = self.instrument.process(first_index, rows[:, 2:4], rows[:, 0:2])
        dropped, delay = self.instrument.message_fate(first_index, len(rows))
        t_last = (first_index + len(rows) - 1) / self.sample_rate  # (t itself may be frozen)
        out: list[tuple[np.ndarray, np.ndarray]] = []
        if dropped:
            self.dropped += 1
        elif delay > 0 or len(self._delay):
            if delay > 0:
                self.delayed += 1
            self._delay.push(t_last + delay, (rows.copy(), volume.copy()))
        else:
            out.append((rows, volume))
        return self._delay.pop_due(t_last) + out

    def diagnostics(self) -> tuple[int, list[str], dict[str, Any]]:
        """``(level, problems, values)`` for the node's diagnostic status."""
        active = self.instrument.active(self.timing.last_t)
        seen = self.instrument.take_seen()
        level, problems = OK, []
        if active:
            level = WARN
            problems.append('faults active: ' + ', '.join(active))
        over = [label for label in seen if label not in active]
        if over:
            level = WARN
            problems.append('faults since the last status: ' + ', '.join(over))
        if self._reset_window:
            problems.append('reset: the stream restarted at t = 0')
            self._reset_window = 0
        values = {
            'active_faults': ', '.join(active) if active else 'none',
            'faults_seen': ', '.join(seen) if seen else 'none',
            'messages_lost_at_restart': self.lost_at_restart,
            'faults_listed': len(self.instrument.faults),
            'messages_dropped': self.dropped,
            'messages_delayed': self.delayed,
            'messages_held': len(self._delay),
            'resets': self.resets,
        }
        return level, problems, values
