"""State records shared by the simulator (ground truth) and, later, the estimator.

Field names are the package's vocabulary: an estimate and the truth of the same quantity carry the
same name and unit, so ``estimate.slip_ratio - truth.slip_ratio`` is the estimation error.
Per-wheel arrays have shape ``(6,)`` in the order ``FL, FR, ML, MR, RL, RR``
(:data:`rvas_gym.vehicle.WHEEL_NAMES`). No PyBullet here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


@dataclass
class TruthState:
    """Ground truth of the simulated vehicle after a physics step, SI units throughout.

    Per wheel (shape ``(6,)``):

    :ivar slip_ratio: eq. (2), ``(R omega - v_tx) / max(|R omega|, |v_tx|, v_eps)``.
    :ivar slip_angle: eq. (2), ``-atan(v_ty / max(|v_tx|, v_eps))``, rad.
    :ivar longitudinal_force: tire force along the wheel heading ``F_tx``, N.
    :ivar lateral_force: tire force along the wheel axis (left) ``F_ty``, N.
    :ivar vertical_force: tire force along the ground normal ``F_tz``, N (>= 0).
    :ivar aligning_torque: self-aligning torque ``T_self`` about the ground normal, N m.
    :ivar rolling_resistance_torque: rolling-resistance moment about the spin axis, N m.
    :ivar omega: wheel spin rate about its axis in the inertial frame, rad/s (the rate in eq. 1).
    :ivar omega_dot: its time derivative over the last physics step, rad/s^2.
    :ivar wheel_angle: wheel joint angle relative to its arm (what an encoder measures), rad.
    :ivar wheel_rate: wheel joint rate relative to its arm, rad/s (``omega`` minus the body's
        pitch rate and the arm's rate).
    :ivar wheel_velocity_x: wheel-centre velocity along the heading ``v_tx`` (eq. 3), m/s.
    :ivar wheel_velocity_y: wheel-centre velocity along the axis ``v_ty`` (eq. 3), m/s.
    :ivar mu: friction coefficient of the terrain under the wheel.
    :ivar contact: whether the tire touches the ground.
    :ivar arm_angle: ``theta_arm``, rad (vehicle module docstring for the convention).
    :ivar arm_rate: ``theta_arm_dot``, rad/s.
    :ivar motor_torque: torque the motor applied to the wheel, N m.
    :ivar motor_current: current the motor's current sensor reads, A.

    Body (sprung mass):

    :ivar time: simulated time, s.
    :ivar position: c.g. position in the world, m, shape (3,).
    :ivar orientation: quaternion ``(x, y, z, w)``, world from body.
    :ivar rpy: roll, pitch, yaw, rad.
    :ivar velocity: c.g. velocity in the body frame ``(v_x, v_y, v_z)``, m/s.
    :ivar acceleration: c.g. acceleration in the body frame over the last physics step, m/s^2.
    :ivar angular_velocity: body rates ``(phi_dot, theta_dot, psi_dot)`` about the body axes, rad/s.
    """

    slip_ratio: np.ndarray
    slip_angle: np.ndarray
    longitudinal_force: np.ndarray
    lateral_force: np.ndarray
    vertical_force: np.ndarray
    aligning_torque: np.ndarray
    rolling_resistance_torque: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray
    wheel_angle: np.ndarray
    wheel_rate: np.ndarray
    wheel_velocity_x: np.ndarray
    wheel_velocity_y: np.ndarray
    mu: np.ndarray
    contact: np.ndarray
    arm_angle: np.ndarray
    arm_rate: np.ndarray
    motor_torque: np.ndarray
    motor_current: np.ndarray
    time: float
    position: np.ndarray
    orientation: np.ndarray
    rpy: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    angular_velocity: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray | float]:
        """The fields as a plain dict (copies)."""
        return {f.name: np.copy(getattr(self, f.name)) for f in dataclasses.fields(self)}


@dataclass
class EstimatedState:
    """What the estimator (:class:`rvas_gym.estimation.Estimator`) makes of the sensors.

    Every field that :class:`TruthState` also has carries the same name, unit and sign, so
    ``estimate.x - truth.x`` is the estimation error. Per-wheel arrays have shape ``(6,)``.

    :ivar time: time stamp of the sensor sample, s.
    :ivar slip_ratio: eq. (2) from the estimated wheel speed and wheel-centre velocity.
    :ivar slip_angle: eq. (2), rad.
    :ivar longitudinal_force: eq. (16) / (26), N.
    :ivar lateral_force: eq. (20) with the online cornering stiffness, N.
    :ivar vertical_force: eq. (19) or (17)-(18), N.
    :ivar omega: wheel spin rate (inertial: joint rate plus pitch and arm rates), rad/s.
    :ivar omega_dot: its derivative, rad/s^2.
    :ivar wheel_angle: wheel joint angle (Kalman-filtered encoder), rad.
    :ivar wheel_rate: wheel joint rate, rad/s.
    :ivar wheel_velocity_x: wheel-centre velocity along the heading (eq. 3), m/s.
    :ivar wheel_velocity_y: wheel-centre velocity along the axis (eq. 3), m/s.
    :ivar arm_angle: arm angle, rad.
    :ivar arm_rate: arm rate, rad/s.
    :ivar motor_torque: the drive torque the estimator assumes (eq. 24-25 for the DC motor), N m.
    :ivar rpy: roll, pitch, yaw, rad.
    :ivar velocity: body velocity ``(v_x, v_y, 0)`` in the body frame, m/s.
    :ivar acceleration: body acceleration in the body frame (IMU specific force plus gravity), m/s^2.
    :ivar angular_velocity: body rates (gyro), rad/s.
    :ivar cornering_stiffness: online ``C_alpha``, N/rad.
    :ivar low_slip: whether the vehicle is in eq. (20)'s low-slip regime ``|a_y| < 3 m/s^2``.
    :ivar skipped: missing samples so far, per channel group (``wheel``, ``arm``, ``imu``).
    """

    time: float
    slip_ratio: np.ndarray
    slip_angle: np.ndarray
    longitudinal_force: np.ndarray
    lateral_force: np.ndarray
    vertical_force: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray
    wheel_angle: np.ndarray
    wheel_rate: np.ndarray
    wheel_velocity_x: np.ndarray
    wheel_velocity_y: np.ndarray
    arm_angle: np.ndarray
    arm_rate: np.ndarray
    motor_torque: np.ndarray
    rpy: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    angular_velocity: np.ndarray
    cornering_stiffness: float
    low_slip: bool
    skipped: dict

    def as_dict(self) -> dict:
        """The fields as a plain dict (copies)."""
        return {f.name: (dict(self.skipped) if f.name == "skipped" else np.copy(getattr(self, f.name)))
                for f in dataclasses.fields(self)}
