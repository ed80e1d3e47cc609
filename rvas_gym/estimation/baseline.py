"""The moving-average baseline of the paper's section 5.1.

From encoder angles: the raw speed is the backward difference of the angle, smoothed by a moving
average of ``window_v`` samples (40 in the paper); the raw acceleration is the backward difference
of that speed, smoothed by a moving average of ``window_a`` samples (50). A centred moving average
of ``N`` samples delays its input by ``(N - 1) / 2`` samples, so the speed lags by about
``(window_v - 1) / 2 + 1/2`` samples and the acceleration by about ``(window_v + window_a) / 2``.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class MovingAverageDifferentiator:
    """Speed and acceleration from angle samples by differences and moving averages, batched.

    A NaN sample is skipped: the last finite angle is held and the next difference spans the gap.

    :param h: sample period, s.
    :param window_v: samples in the speed's moving average.
    :param window_a: samples in the acceleration's moving average.
    :param channels: number of channels (6 wheels).
    """

    def __init__(self, h: float, window_v: int = 40, window_a: int = 50, channels: int = 6):
        if not (h > 0 and window_v >= 1 and window_a >= 1):
            raise ValueError("MovingAverageDifferentiator needs h > 0 and windows >= 1")
        self.h, self.m = float(h), int(channels)
        self._v = deque(maxlen=int(window_v))
        self._a = deque(maxlen=int(window_a))
        self._last_angle = None
        self._last_time = None
        self._last_v = None
        self.t = 0.0
        self.angle = np.zeros(self.m)
        self.velocity = np.zeros(self.m)
        self.acceleration = np.zeros(self.m)

    def update(self, angle) -> tuple[np.ndarray, np.ndarray]:
        y = np.asarray(angle, float).reshape(self.m)
        self.t += self.h
        if self._last_angle is None:
            self._last_angle = np.where(np.isfinite(y), y, 0.0)
            self._last_time = np.full(self.m, self.t)
            return self.velocity, self.acceleration
        ok = np.isfinite(y)
        span = self.t - self._last_time
        v_raw = np.where(ok, (np.where(ok, y, 0.0) - self._last_angle) / span, self.velocity)
        self._last_angle = np.where(ok, y, self._last_angle)
        self._last_time = np.where(ok, self.t, self._last_time)
        self.angle = self._last_angle.copy()
        self._v.append(v_raw)
        v = np.mean(self._v, axis=0)
        a_raw = np.zeros(self.m) if self._last_v is None else (v - self._last_v) / self.h
        self._last_v = v
        self._a.append(a_raw)
        self.velocity = v
        self.acceleration = np.mean(self._a, axis=0)
        return self.velocity, self.acceleration
