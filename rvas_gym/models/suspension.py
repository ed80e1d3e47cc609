"""The arm suspension's law (eq. 10), shared by the simulator and the estimator.

Each arm carries a rotational spring ``k_s`` and damper ``c_d`` at its pivot, written about the
static angle, plus the constant preload that holds the static stance
(:meth:`rvas_gym.vehicle.VehicleParams.arm_preload_torques`)::

    T_s&d = T_preload - k_s (theta - theta_static) - c_d theta_dot

The physics substep evaluates the same law per joint in its kernel
(:func:`rvas_gym.sim.kernel.suspension_torques`, and its C mirror), on the joint angle
``theta - theta_static``; a test holds the two equal.
"""

from __future__ import annotations

import functools

import numpy as np

from rvas_gym.vehicle import VehicleParams


@functools.lru_cache(maxsize=16)
def _preload(params: VehicleParams) -> np.ndarray:
    p = params.arm_preload_torques()
    p.flags.writeable = False
    return p


def suspension_torque(params: VehicleParams, theta, theta_dot):
    """Eq. (10) about the static angle: the torque of spring, damper and preload on each arm, N m,
    for arm angles ``theta`` (rad, the package's convention) and rates ``theta_dot`` (rad/s)."""
    return (_preload(params) - params.k_s * (np.asarray(theta, float) - params.theta_static)
            - params.c_d * np.asarray(theta_dot, float))
