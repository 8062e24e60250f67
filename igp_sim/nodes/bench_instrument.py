"""The bench instrument on a pump node: transducer, faults, ``pressure_true`` and ``~/reset``.

A thin ROS adapter over ``igp_sim.instrument`` that plugs into ``PumpRuntime`` as its message
processor (``MessageProcessor``). Its parameters are rows of the node's one table, checked by
the node's ``ParameterGate`` (a bad ``faults`` list is refused whole, with the entry and field
named); accepted changes are scheduled from the first sample after the clock time they arrive
at, like every input. On each message it publishes the ideal p1/p2 on ``pressure_true`` (if
``publish_true_pressure``), turns p1/p2 into transducer readings with the faults in force, and
drops (``dropout``) or holds back (``delay``) whole ``pressure``/``volume`` messages.
``~/reset`` (``std_srvs/Trigger``) restarts the stream at t = 0 with fresh cells and a sensor
at rest; the faults without ``start`` begin again at the new t = 0, and with
``reseed_on_reset`` every restart of the stream (a reset, a re-activation, a clock that jumps
back) adds 1 to ``sensor_seed`` (set on the node, so the parameter says the seed in force), so
that no run repeats another's noise. Each fault's start and end go out on ``faults/events``
(``fault_topic``); ``~/add_fault``, ``~/clear_fault``, ``~/list_faults`` and the trigger
topics are ``fault_services``'. Diagnostics gain ``active_faults`` (WARN while one is in
force), the faults seen since the last status, message, event and reset counters.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Mapping
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from igp_sim.core.stream import PRESSURE_CHANNELS
from igp_sim.instrument import Instrument, TransducerSettings, parse_faults
from igp_sim.instrument.delay import DelayLine
from igp_sim.instrument.instrument import warm_up
from igp_sim.nodes.array_publisher import ArrayPublisher
from igp_sim.nodes.fault_services import FaultServices
from igp_sim.nodes.fault_topic import FaultEventTopic
from igp_sim.nodes.gate import samples_per_message
from igp_sim.nodes.processor import LoopSensor, MessageProcessor
from igp_sim.nodes.stream_status import OK, WARN
from igp_sim.parameters import INSTRUMENT_PARAMETERS, ParameterError, spec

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
        self._reseed: bool = values['reseed_on_reset']
        self._starts = 0  # stream starts so far (the first is not reseeded)
        self._list_due = -1  # the sample the fault list set last takes effect at
        self._seed_to_show: int | None = None  # a reseed not yet set on the parameter
        #: a change this node makes to its own parameters: {name: value}, and for ``faults``
        #: the entry added or cleared (applied to the instrument as such, not as a new list)
        self._own: tuple[dict[str, Any], str | None, str | None] | None = None
        self.events = FaultEventTopic(node, values['hardware_id'])
        self.services = FaultServices(node, self)
        if self.instrument.faults:
            self._log.info('faults: ' + ', '.join(
                f'{f.label} from t={f.start:g} s' for f in self.instrument.faults))

    def release(self) -> None:
        """Remove everything this created on the node (a managed node's cleanup)."""
        self.node.destroy_service(self._reset_service)
        self.services.release()
        self.events.release()
        if self._true is not None:
            self.node.destroy_publisher(self._true.publisher)

    # --- parameters and reset (executor thread) ----------------------------------------

    def apply(self, changes: Mapping[str, Any]) -> None:
        """Schedule new transducer settings and fault list from the first sample after now
        (the start of entries without one); a change the node made itself (``edit_faults``, a
        reseed) is in force already, or takes the one entry added or cleared.
        """
        if 'hardware_id' in changes:
            self.events.hardware_id = changes['hardware_id']
        if 'reseed_on_reset' in changes:
            self._reseed = changes['reseed_on_reset']
        if self._own is not None:
            own, added, cleared = self._own
            if own.items() <= dict(changes).items():
                changes = {k: v for k, v in changes.items() if k not in own}
                self._apply_own(own, added, cleared)
        if not _NAMES & changes.keys():
            return
        due = self.timing.due_now()
        settings = TransducerSettings.from_parameters(changes, self._settings)
        faults = None
        if 'faults' in changes:
            faults = parse_faults(changes['faults'], due / self.sample_rate)
            self._list_due = due
            with self._lock:
                self._faults_text = changes['faults']
        self._settings = settings
        self.instrument.schedule(due, settings, faults)
        if faults is not None:
            labels = ', '.join(f.label for f in faults) or 'none'
            self._log.info(f'faults from t={due / self.sample_rate:.6f} s: {labels}')
            self.services.sync(changes['faults'])

    @property
    def faults_text(self) -> str:
        """The ``faults`` parameter in force."""
        with self._lock:
            return self._faults_text

    def edit_faults(self, text: str, added: str | None = None, cleared: str | None = None
                    ) -> None:
        """Set the ``faults`` parameter to ``text``, the list with the fault ``added`` or
        without the fault ``cleared`` (``fault_list``), every check of a parameter set
        included; the instrument then takes that one entry. ``ParameterError`` if refused.
        """
        self._set_own({'faults': text}, added, cleared)
        self.events.flush(self.instrument)  # (a cleared fault's end at once)

    def _set_own(self, values: dict[str, Any], added: str | None = None,
                 cleared: str | None = None) -> None:
        kinds = {str: Parameter.Type.STRING, int: Parameter.Type.INTEGER}
        self._own = (values, added, cleared)
        try:
            results = self.node.set_parameters(
                [Parameter(name, kinds[type(value)], value) for name, value in values.items()])
        finally:
            self._own = None
        refused = [r.reason for r in results if not r.successful]
        if refused:
            raise ParameterError('; '.join(refused))

    def _apply_own(self, own: dict[str, Any], added: str | None, cleared: str | None) -> None:
        if 'sensor_seed' in own:  # a reseed, in force since the restart
            self._settings = dataclasses.replace(self._settings, seed=own['sensor_seed'])
            if self.instrument.settings.seed != own['sensor_seed']:  # (a sensor change came
                # between the restart and now, with the seed before it: the shown one holds)
                self.instrument.schedule(self.timing.due_now(), self._settings)
        if 'faults' not in own:
            return
        text = own['faults']
        produced = round(self.timing.last_t * self.sample_rate)
        if produced < self._list_due:  # the list set last is not in force yet: edit it there
            self.instrument.schedule(self._list_due, faults=parse_faults(
                text, self._list_due / self.sample_rate))
            added = cleared = None
        if added is not None:
            now = self.timing.due_now() / self.sample_rate
            self.instrument.add_fault(next(f for f in parse_faults(text, now)
                                           if f.name == added))
            self._log.info(f'fault {added} armed (~/add_fault)')
        if cleared is not None:
            self.instrument.clear_fault(cleared)
            self._log.info(f'fault {cleared} cleared (~/clear_fault)')
        with self._lock:
            self._faults_text = text
        self.services.sync(text)

    def fault_states(self) -> dict[str, list[str]]:
        """The faults' names by state (``Instrument.fault_states``)."""
        return self.instrument.fault_states()

    def trigger(self, name: str) -> bool:
        """Fire the external trigger of the fault ``name`` (``Instrument.trigger``)."""
        return self.instrument.trigger(name)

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
        """A (re)start of the stream: the sensor at rest, faults relative to the new t (those
        acting end at the last sample they acted on), the next seed if ``reseed_on_reset``.
        """
        with self._lock:
            text = self._faults_text
        self.instrument.reset()
        if self._reseed and self._starts and first_index == 0:  # (not a skip ahead)
            settings = self.instrument.settings
            seed = (settings.seed + 1) % (int(spec('sensor_seed').high) + 1)
            self.instrument.settings = dataclasses.replace(settings, seed=seed)
            self._seed_to_show = seed
            self._log.info(f'stream restart: sensor_seed {seed} (reseed_on_reset)')
        self._starts += first_index == 0
        self._list_due = -1  # (pending lists apply now: the reset above)
        self.instrument.faults = parse_faults(text, first_index / self.sample_rate)
        self.lost_at_restart += self._delay.clear()  # held back by a delay: never published
        self.events.flush(self.instrument)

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
        self.events.flush(self.instrument)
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
        """``(level, problems, values)`` for the node's diagnostic status (and, on this
        executor thread, the events not yet sent and a reseed set on its parameter).
        """
        self.events.flush(self.instrument)
        seed, self._seed_to_show = self._seed_to_show, None
        if seed is not None:
            try:
                self._set_own({'sensor_seed': seed})
            except ParameterError as exc:  # (cannot be: the seed is within its range)
                self._log.warning(f'sensor_seed {seed} in force, not shown: {exc}')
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
            'fault_events': self.events.published,
            'fault_events_lost': self.instrument.events_lost,
            'sensor_seed': self.instrument.settings.seed,
        }
        return level, problems, values
