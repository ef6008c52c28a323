"""
The sensor model of the rig (reference sec. 4): what the controller gets to see.

Three channels: shaft angle, shaft speed and hydraulic torque ``D_m p_L``. Each recorded
sample gets seeded white noise (one independent stream per channel, reproducible from
``sensors.seed``); the angle is then quantised to ``angle_counts_per_rev``; every channel
is delayed by ``delay_steps`` plant steps (a pure transport delay). Noise is drawn when a
sample is recorded, once per plant step, so a reading does not depend on how often it is
read.
"""

from collections import deque
import math
from typing import Any, Optional, Tuple

import numpy as np

from .paramspec import ParameterError

__all__ = ['SensorModel', 'quantize_angle']


def quantize_angle(angle: Any, counts_per_rev: int) -> Any:
    """Return ``angle`` [rad] rounded to the encoder grid (``counts_per_rev`` 0: as is)."""
    if not counts_per_rev:
        return angle
    q = 2.0 * math.pi / counts_per_rev
    if isinstance(angle, np.ndarray):
        return np.round(angle / q) * q
    return round(angle / q) * q


class SensorModel:
    """
    Noise, quantisation and delay on the angle, speed and torque channels.

    Parameters
    ----------
    sensors : SensorParams or list of SensorParams
        One set (scalar) or one per plant of a batch; a batch shares the delay and seed of
        its first plant (noise levels and resolution are per plant).
    batch : int, optional
        Number of plants; ``None`` for scalar readings.

    """

    def __init__(self, sensors: Any, batch: Optional[int] = None):
        if not isinstance(sensors, (list, tuple)):
            sensors = [sensors]
        first = sensors[0]
        for i, s in enumerate(sensors):
            if s.delay_steps != first.delay_steps:
                raise ParameterError(
                    f'plant {i}: parameter sensors.delay_steps = {s.delay_steps} differs '
                    f'from plant 0 ({first.delay_steps}); a batch shares one delay')
        self.batch = batch
        self.delay = first.delay_steps
        self.seed = first.seed
        if batch is None:
            self.counts = first.angle_counts_per_rev
            self.std: Tuple[Any, ...] = (first.angle_noise_std, first.speed_noise_std,
                                         first.torque_noise_std)
        else:
            self.counts = np.array([s.angle_counts_per_rev for s in sensors], dtype=float)
            self.std = tuple(np.array([getattr(s, n) for s in sensors]) for n in
                             ('angle_noise_std', 'speed_noise_std', 'torque_noise_std'))
        self._noisy = [bool(np.any(np.asarray(s) != 0.0)) for s in self.std]
        self.reset(None)

    def reset(self, channels: Optional[Tuple[Any, Any, Any]]) -> None:
        """Restart the noise streams and fill the delay line with ``channels`` (or nothing)."""
        streams = np.random.SeedSequence(self.seed).spawn(3)
        self._rng = [np.random.default_rng(s) for s in streams]
        self._line: deque = deque(maxlen=self.delay + 1)
        if channels is not None:
            sample = self._sample(channels)
            for _ in range(self.delay + 1):
                self._line.append(sample)

    def _sample(self, channels):
        out = []
        for i, value in enumerate(channels):
            if self._noisy[i]:
                size = None if self.batch is None else self.batch
                noise = self._rng[i].standard_normal(size) * self.std[i]
                value = value + (float(noise) if self.batch is None else noise)
            elif self.batch is None:
                value = float(value)
            else:
                value = np.array(value, dtype=float)
            out.append(value)
        if self.batch is None:
            out[0] = quantize_angle(out[0], self.counts)
        else:
            counts = self.counts
            q = np.where(counts > 0, 2.0 * math.pi / np.where(counts > 0, counts, 1.0), 0.0)
            out[0] = np.where(counts > 0, np.round(out[0] / np.where(q > 0, q, 1.0)) * q,
                              out[0])
        return tuple(out)

    def record(self, angle: Any, speed: Any, torque: Any) -> None:
        """Record the true channels of one plant step (noise drawn now)."""
        self._line.append(self._sample((angle, speed, torque)))

    def read(self) -> Tuple[Any, Any, Any]:
        """Return ``(angle, speed, torque)`` as seen ``delay_steps`` plant steps late."""
        return self._line[0]
