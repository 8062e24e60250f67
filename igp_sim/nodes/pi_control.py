"""The PI law of pressure_controller, without ROS: a discrete PI controller with output limits,
and the mean of the measurements between two control steps.

``PILaw`` turns an error (setpoint - measurement) into a command once per period ``dt``:

    u_k = clip(kp e_k + I_k, low, high),    I_{k+1} = clip(I_k + ki e_k dt, low, high)

The integral term holds the past errors (forward Euler), so ``ki = kp / tau`` cancels the pole
of a first-order plant of time constant ``tau`` and the loop answers a setpoint step as a first
order of time constant ``tau / (K kp)`` (``K`` the plant's gain). Anti-windup: the integral is
kept inside the output range, so a command held at a limit leaves it as soon as the error
changes sign (the integral never winds up beyond the limit). ``retune`` changes gains and
limits without a bump in the command (the integral is set so that the last command stays).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ['PILaw', 'SampleMean', 'message_dt']


class PILaw:
    """A discrete PI controller (see the module docstring); ``output`` is the command held
    before the first step (and the integral's start: a bumpless take-over of a running plant).
    """

    def __init__(self, kp: float, ki: float, low: float, high: float,
                 output: float = 0.0) -> None:
        self._check(kp, ki, low, high)
        self.kp, self.ki, self.low, self.high = float(kp), float(ki), float(low), float(high)
        self.integral = min(max(float(output), self.low), self.high)
        self.output = self.integral
        self._last_error = 0.0

    @staticmethod
    def _check(kp: float, ki: float, low: float, high: float) -> None:
        for name, value in (('kp', kp), ('ki', ki), ('low', low), ('high', high)):
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite, got {value!r}')
        if kp < 0 or ki < 0:
            raise ValueError(f'gains must be >= 0, got kp={kp!r}, ki={ki!r}')
        if not low < high:
            raise ValueError(f'the lower limit {low!r} must be below the upper limit {high!r}')

    def step(self, error: float, dt: float) -> float:
        """The command for ``error`` (finite) over the next ``dt`` s (> 0)."""
        if not (math.isfinite(error) and math.isfinite(dt) and dt > 0):
            raise ValueError(f'step needs a finite error and dt > 0, got {error!r}, {dt!r}')
        self._last_error = error
        self.output = min(max(self.kp * error + self.integral, self.low), self.high)
        self.integral = min(max(self.integral + self.ki * error * dt, self.low), self.high)
        return self.output

    def retune(self, kp: float, ki: float, low: float, high: float) -> None:
        """New gains and limits; the last command is kept (clipped to the new limits)."""
        self._check(kp, ki, low, high)
        self.kp, self.ki, self.low, self.high = float(kp), float(ki), float(low), float(high)
        self.output = min(max(self.output, self.low), self.high)
        self.integral = min(max(self.output - self.kp * self._last_error, self.low), self.high)

    def reset(self, output: float) -> None:
        """Start again from command ``output`` (the integral), with no error history."""
        self.integral = self.output = min(max(float(output), self.low), self.high)
        self._last_error = 0.0


class SampleMean:
    """The mean of the samples received since the last ``take`` (a message's mean over its
    samples filters the mesh-frequency ripple out of the measurement); non-finite samples are
    left out and counted.
    """

    def __init__(self) -> None:
        self._sum, self._count = 0.0, 0
        self.nonfinite = 0

    def add(self, values: Any) -> None:
        """Add samples (a numpy array or any sequence of numbers)."""
        values = np.asarray(values, dtype=np.float64)
        finite = np.isfinite(values)
        self.nonfinite += int(values.size - finite.sum())
        self._sum += float(values[finite].sum())
        self._count += int(finite.sum())

    def take(self) -> float | None:
        """The mean since the last take, or None if nothing came; starts again."""
        if not self._count:
            return None
        mean = self._sum / self._count
        self._sum, self._count = 0.0, 0
        return mean


def message_dt(t: np.ndarray, last_t: float | None) -> float:
    """The stream time a message of sample times ``t`` covers: since ``last_t``, the last
    sample of the message before (if given and earlier); else, for the first message of a
    stream, its own span and one sample more; 0 for a single-sample first message.
    """
    if last_t is not None and last_t < t[-1]:
        return float(t[-1]) - last_t
    if len(t) > 1:
        return float(t[-1] - t[0]) * len(t) / (len(t) - 1)
    return 0.0
