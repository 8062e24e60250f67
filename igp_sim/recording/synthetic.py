"""A synthetic pump stream with known peaks, messages in pump_node's layout, and a recording.

For tests, benchmarks and demonstrations of the recording tools without the physics: within
each mesh cycle (``2 pi / teeth_pinion`` of drive angle, phase ``u`` in [0, 1)) the pressures
are a Gaussian pressure peak at ``u = 0.5`` and a dip at ``u = 0.75`` on top of the outlet
pressure; the cell does not exist (NaN) for ``u < 0.08``. Peak heights grow slowly with the
cycle number so every cycle has its own values.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from igp_sim.recording import schemas
from igp_sim.recording.bag import BagWriter, OutputLayout
from igp_sim.recording.cdr import Dimension, encode_float64, encode_float64_multi_array
from igp_sim.recording.metadata import TopicMetadata
from igp_sim.recording.writer import DEFAULT_CHUNK_SIZE

__all__ = ['SyntheticPump', 'PRESSURE_LABELS', 'VOLUME_LABELS', 'write_recording',
           'RECORDING_START_NS', 'RECORDING_PERIOD_NS']

PRESSURE_LABELS = ('t', 'angle', 'p1', 'p2')
VOLUME_LABELS = ('t', 'angle', 'V1', 'V2', 'V')


@dataclasses.dataclass
class SyntheticPump:
    """Samples at ``sample_rate`` Hz, ``samples_per_message`` per message; SI units."""

    sample_rate: float = 20_000.0
    samples_per_message: int = 200
    speed: float = 157.08
    teeth_pinion: int = 13
    outlet_pressure: float = 1e7
    t0: float = 0.0

    def samples(self, start: int, n: int) -> dict[str, np.ndarray]:
        """Samples ``start .. start + n - 1``: t, angle, p1, p2, V1, V2, V."""
        k = np.arange(start, start + n, dtype=np.float64)
        t = self.t0 + k / self.sample_rate
        theta = self.speed * (k / self.sample_rate)
        cycle_angle = 2 * math.pi / self.teeth_pinion
        cycle = np.floor(theta / cycle_angle)
        u = theta / cycle_angle - cycle
        growth = 1.0 + 1e-3 * cycle
        p1 = self.outlet_pressure + 2e7 * growth * np.exp(-((u - 0.5) / 0.05) ** 2) \
            - 1.5e7 * np.exp(-((u - 0.75) / 0.03) ** 2)
        p2 = self.outlet_pressure + 1e7 * growth * np.exp(-((u - 0.55) / 0.05) ** 2)
        missing = u < 0.08
        p1[missing] = np.nan
        p2[missing] = np.nan
        v1 = 1e-7 * (1.2 + np.cos(2 * math.pi * u))
        v2 = 1e-7 * (1.2 - np.cos(2 * math.pi * u))
        return {'t': t, 'angle': np.mod(theta, 2 * math.pi), 'p1': p1, 'p2': p2,
                'V1': v1, 'V2': v2, 'V': v1 + v2}

    def message_bytes(self, index: int, labels: tuple[str, ...] = PRESSURE_LABELS) -> bytes:
        """CDR bytes of message ``index`` of the ``pressure`` (or ``volume``) topic."""
        n = self.samples_per_message
        columns = self.samples(index * n, n)
        rows = np.column_stack([columns[label] for label in labels])
        k = len(labels)
        return encode_float64_multi_array(
            [Dimension('sample', n, n * k), Dimension(','.join(labels), k, k)], rows)

    def speed_bytes(self) -> bytes:
        """CDR bytes of a ``speed`` message."""
        return encode_float64(self.speed)

    def message_period_ns(self) -> int:
        """Time covered by one message, ns."""
        return round(self.samples_per_message / self.sample_rate * 1e9)


#: Log time of ``write_recording``'s first message, ns (2023-11-14), and its pressure period.
RECORDING_START_NS = 1_700_000_000_000_000_000
RECORDING_PERIOD_NS = 10_000_000


def write_recording(path: str | Path, seconds: float = 2.0,
                    chunk_size: int = DEFAULT_CHUNK_SIZE) -> Path:
    """Write an MCAP file of ``seconds``: ``/pressure`` (pump_node's layout) at 100 messages/s,
    message k logged at ``RECORDING_START_NS + k RECORDING_PERIOD_NS``, and ``/speed`` 1 ns
    after every tenth; the file written.
    """
    pump = SyntheticPump()
    bag = BagWriter(OutputLayout.resolve(str(path)), chunk_size=chunk_size)
    pressure = bag.add_topic(TopicMetadata(
        '/pressure', 'std_msgs/msg/Float64MultiArray',
        type_description_hash=schemas.type_hash('std_msgs/msg/Float64MultiArray')))
    speed = bag.add_topic(TopicMetadata('/speed', 'std_msgs/msg/Float64'))
    for i in range(round(seconds * 1e9 / RECORDING_PERIOD_NS)):
        log = RECORDING_START_NS + i * RECORDING_PERIOD_NS
        bag.write(pressure, pump.message_bytes(i), log, log)
        if i % 10 == 0:
            bag.write(speed, pump.speed_bytes(), log + 1, log + 1)
    (out,) = bag.close()
    return out
