"""Drive schedules shared by the commands: open-loop motor commands as functions of time, for
drives that exercise the estimator or the physics the same way in every command that uses them
(``rvas-benchmark --suite cornering``, the estimator report)."""

from __future__ import annotations

import math

import numpy as np


def weave_command(t: float) -> np.ndarray:
    """The turning drive's command at ``t`` s: a torque between 15% and 35% of peak with a +-30%
    left-right difference (period 16 s), yaw rates to about 0.15 rad/s (``suite_cornering``, the
    estimator report)."""
    return np.clip(0.25 + 0.1 * math.sin(0.6 * t) + np.array([-1, 1] * 3) * 0.3 * math.sin(0.4 * t), -1, 1)
