"""The contract between pump_node's stream and a processing step before its topics.

The runtime produces the ideal pressures and volumes of each message; a ``MessageProcessor``
(the bench instrument, or ``PassThrough``) turns them into what goes out. The processor is
given a ``StreamTiming`` at construction, the narrow view of the stream it may use from the
executor thread (the sample index a change takes effect at, a restart, the time of the last
sample), never the runtime itself. Every method has a default here, so a processor overrides
only what it does (as ``scipy.integrate.OdeSolver``'s methods do).

Threads: ``process``, ``restart``, ``passes_through`` and ``loop_sensor`` run on the production
thread; ``check``, ``apply``, ``diagnostics`` and ``release`` on the executor thread.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

__all__ = ['MessageProcessor', 'PassThrough', 'StreamTiming']

#: ``(coefficients, state, key)`` of a transducer the compiled loop can run itself.
LoopSensor = tuple[np.ndarray, np.ndarray, np.ndarray]


class StreamTiming(Protocol):
    """What a processor may ask of the stream it sits on."""

    #: samples per second, and samples per message
    sample_rate: float
    n: int

    def due_now(self) -> int:
        """Stream index of the first sample after the current clock time: a change read now
        applies from there (0 before the stream starts).
        """
        ...

    def restart(self, reason: str) -> None:
        """Restart the stream at t = 0 at the next clock reading."""
        ...

    @property
    def last_t(self) -> float:
        """Stream time of the last sample produced, s."""
        ...


class MessageProcessor:
    """A processing step between the simulated pressures and the ``pressure`` topic.

    The default publishes every message as produced, through ``process`` (override
    ``passes_through`` to let the runtime skip the call). The runtime calls ``attach`` with
    its ``StreamTiming`` before the stream starts.
    """

    timing: StreamTiming | None = None

    def attach(self, timing: StreamTiming) -> None:
        """The stream this processor sits on (called once, by the runtime)."""
        self.timing = timing

    def process(self, rows: np.ndarray, first_index: int, volume: np.ndarray
                ) -> Sequence[tuple[np.ndarray, np.ndarray]]:
        """The ``(pressure, volume)`` row pairs to publish now for one message.

        ``rows`` are its N x 4 pressure rows (t, angle, p1, p2) and ``volume`` its N x 5
        volume rows, both views into reused buffers (copy what you keep); ``first_index`` is
        the stream index of its first sample. Return ``[(rows, volume)]`` (possibly changed in
        place), ``[]`` to drop the message, or several pairs to release held ones.
        """
        return ((rows, volume),)

    def restart(self, first_index: int) -> None:
        """The stream (re)starts, or skips ahead, at stream index ``first_index``."""

    def passes_through(self, first_index: int, n: int) -> bool:
        """True when the message of samples ``first_index ..`` would go out unchanged and at
        once: the samples are then written straight into the message buffers and ``process``
        is not called.
        """
        return False

    def loop_sensor(self, first_index: int, n: int) -> LoopSensor | None:
        """When the samples ``first_index .. first_index + n - 1`` only pass through a
        transducer and go out at once: that transducer's ``(coefficients, state, key)``
        (``Transducer``'s arrays), which the compiled loop then runs itself; else None.
        """
        return None

    def check(self, changes: Mapping[str, Any]) -> None:
        """Refuse (``ParameterError``) parameter changes this processor cannot take, beyond
        the table's and the gate's checks.
        """

    def apply(self, changes: Mapping[str, Any]) -> None:
        """Parameter changes accepted by the node (every name, the processor's or not)."""

    def diagnostics(self) -> tuple[int, list[str], dict[str, Any]]:
        """``(level, problems, values)`` added to the node's diagnostic status (level 0 OK,
        1 WARN, 2 ERROR, as ``diagnostic_msgs/DiagnosticStatus``).
        """
        return 0, [], {}

    def release(self) -> None:
        """Remove what the processor created on the node (a managed node's cleanup)."""


class PassThrough(MessageProcessor):
    """The default processing step: publish the simulated pressures as they are."""

    def passes_through(self, first_index: int, n: int) -> bool:
        return True
