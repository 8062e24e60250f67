"""pump_node's fault services and trigger topics: a campaign scripted one fault at a time.

- ``~/add_fault`` (``diagnostic_msgs/srv/AddDiagnostics``): ``load_namespace`` holds one fault
  entry, a YAML mapping (``{name: s1, channel: p1, kind: stuck, duration: 0.5}``); it is armed
  from the first sample after the call (an entry without ``start`` starts there);
- ``~/clear_fault`` (``diagnostic_msgs/srv/AddDiagnostics``): ``load_namespace`` holds a
  fault's name; the fault ends at the last sample it acted on;
- ``~/list_faults`` (``std_srvs/srv/Trigger``): ``message`` is a YAML mapping of the names by
  state, ``{armed: [...], in_force: [...], finished: [...]}``;
- ``faults/trigger/<name>`` (``std_msgs/msg/Empty``), one per fault with ``trigger:
  external`` in the list: a message fires it (from the next chunk processed; once).

Why these types (no custom interfaces in an ament_python package): ``AddDiagnostics`` is the
one installed service whose request is a single string and whose response is ``success`` and
``message`` (``std_srvs`` has no string request; ``rcl_interfaces/SetParameters`` would wrap
the string in a typed parameter); its field name speaks of analyzers, the docs say what it
carries here. ``Trigger`` has no request and answers with a text, here YAML.

Add and clear edit the ``faults`` parameter (``fault_list``) and set it on the node, so the
parameter always lists what is armed and every check of a parameter set applies; the
instrument takes the one entry added or cleared, the others run on undisturbed (a set of the
whole parameter by a client restarts the list, as before). A refusal (``success: false``)
names what was wrong and what is allowed; the node goes on as it was.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import yaml
from diagnostic_msgs.srv import AddDiagnostics
from rclpy.node import Node
from std_msgs.msg import Empty
from std_srvs.srv import Trigger

from igp_sim.instrument.faults import parse_faults
from igp_sim.nodes.fault_list import with_entry, without
from igp_sim.nodes.input_qos import INPUT_QOS
from igp_sim.parameters import ParameterError

__all__ = ['FaultServices', 'TRIGGER_PREFIX', 'trigger_topic']

#: The trigger topics' prefix, relative to the node's namespace.
TRIGGER_PREFIX = 'faults/trigger/'


def trigger_topic(name: str) -> str:
    """The trigger topic of the fault ``name`` (``.`` and ``-`` become ``_``, a leading digit
    gets a ``_`` before it: a ROS name token is letters, digits and ``_``, not led by a digit).
    """
    token = re.sub(r'[^A-Za-z0-9_]', '_', name)
    return TRIGGER_PREFIX + ('_' + token if token[:1].isdigit() else token)


class FaultServices:
    """The services and trigger topics of a bench instrument (see the module docstring).

    ``bench`` gives ``faults_text`` (the list in force), ``edit_faults(text, added, cleared)``
    (sets the parameter; ``ParameterError`` if refused), ``fault_states()`` and
    ``trigger(name)``.
    """

    def __init__(self, node: Node, bench: Any) -> None:
        self.node, self.bench = node, bench
        self._log = node.get_logger()
        self._services = [
            node.create_service(AddDiagnostics, '~/add_fault', self._guard(self._add)),
            node.create_service(AddDiagnostics, '~/clear_fault', self._guard(self._clear)),
            node.create_service(Trigger, '~/list_faults', self._guard(self._list)),
        ]
        self._triggers: dict[str, Any] = {}  # fault name -> its subscription
        self.sync(bench.faults_text)

    def _guard(self, handle: Callable[[Any], str]) -> Callable[[Any, Any], Any]:
        """A service callback that answers ``handle``'s text, or refuses (never raises)."""
        def callback(request: Any, response: Any) -> Any:
            try:
                response.message = handle(request)
                response.success = True
            except ParameterError as exc:
                response.success, response.message = False, str(exc)
            except Exception as exc:  # noqa: BLE001 - a client's call never ends the node
                self._log.error(f'fault service failed: {type(exc).__name__}: {exc}')
                response.success = False
                response.message = f'not done: {type(exc).__name__}: {exc}'
            return response
        return callback

    def _add(self, request: AddDiagnostics.Request) -> str:
        text, name = with_entry(self.bench.faults_text, request.load_namespace)
        self.bench.edit_faults(text, added=name)
        return f'fault {name} armed'

    def _clear(self, request: AddDiagnostics.Request) -> str:
        name = request.load_namespace.strip()
        self.bench.edit_faults(without(self.bench.faults_text, name), cleared=name)
        return f'fault {name} cleared'

    def _list(self, request: Trigger.Request) -> str:
        return yaml.safe_dump(self.bench.fault_states(), default_flow_style=True,
                              sort_keys=False).strip()

    def sync(self, text: str) -> None:
        """One trigger topic per fault of ``text`` with an external trigger, no other."""
        wanted = {f.name: trigger_topic(f.name) for f in parse_faults(text)
                  if f.trigger == 'external'}
        for name in [n for n in self._triggers if n not in wanted]:
            self.node.destroy_subscription(self._triggers.pop(name))
        topics = {trigger_topic(n) for n in self._triggers}
        for name, topic in wanted.items():
            if name in self._triggers:
                continue
            if topic in topics:
                self._log.warning(f'fault {name}: its trigger topic {topic} is another '
                                  f"fault's already; rename one of them")
                continue
            self._triggers[name] = self.node.create_subscription(
                Empty, topic, lambda _msg, name=name: self._fire(name), INPUT_QOS)
            topics.add(topic)

    def _fire(self, name: str) -> None:
        if not self.bench.trigger(name):
            self._log.warning(f'{trigger_topic(name)}: fault {name} not triggered (it has '
                              'fired already, or is no longer listed)',
                              throttle_duration_sec=1.0)

    def release(self) -> None:
        for service in self._services:
            self.node.destroy_service(service)
        for subscription in self._triggers.values():
            self.node.destroy_subscription(subscription)
        self._triggers = {}
