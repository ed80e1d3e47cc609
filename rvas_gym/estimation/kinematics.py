"""Parts 3 and 4 of the estimator: body and wheel-centre velocities (eq. 3), slip (eq. 2).

Conventions are the package's (:mod:`rvas_gym.vehicle`): body ``x`` forward, ``y`` left, ``z`` up;
the wheel centre sits at ``pivot + l_arm (cos theta, 0, -sin theta)``. In that convention eq. (3)
reads::

    v_w = v + omega_body x (r_pivot + r_w) + (0, theta_dot, 0) x r_w,   r_w = l_arm (cos theta, 0, -sin theta)

The paper's vehicle speed came from an IMU; here the body velocity is fused from the IMU and a
low-rate ground-speed sensor (:class:`BodyVelocityParams`), with the attitude from a complementary
filter (:data:`ATTITUDE_TAU`); both run in :class:`~rvas_gym.estimation.batch.BatchEstimator`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from rvas_gym.models.tire import slip_angle, slip_ratio
from rvas_gym.vehicle import GRAVITY, VehicleParams

__all__ = ["wheel_centre_velocity", "slip_ratio", "slip_angle", "gravity_in_body", "ATTITUDE_TAU",
           "ATTITUDE_TAU_AT_REST", "BodyVelocityParams"]


def wheel_centre_velocity(params: VehicleParams, v_body, omega_body, theta, theta_dot):
    """Eq. (3): wheel-centre velocities in the body frame, ``(v_tx, v_ty)`` each of shape (6,).

    :param v_body: body velocity ``(v_x, v_y, v_z)``, m/s.
    :param omega_body: body rates ``(phi_dot, theta_dot, psi_dot)``, rad/s.
    :param theta: arm angles, rad, shape (6,).
    :param theta_dot: arm rates, rad/s, shape (6,).
    """
    v = np.asarray(v_body, float)
    wx, wy, wz = (float(c) for c in np.asarray(omega_body, float))
    th = np.asarray(theta, float)
    thd = np.asarray(theta_dot, float)
    piv = _pivots(params)
    ox = params.l_arm * np.cos(th)
    oz = -params.l_arm * np.sin(th)
    rx, ry, rz = piv[:, 0] + ox, piv[:, 1], piv[:, 2] + oz
    # v + omega x r + (0, theta_dot, 0) x r_w, written out
    v_tx = v[0] + (wy * rz - wz * ry) + thd * oz
    v_ty = v[1] + (wz * rx - wx * rz)
    return v_tx, v_ty


@functools.lru_cache(maxsize=16)
def _pivots(params: VehicleParams) -> np.ndarray:
    return params.pivot_positions


def gravity_in_body(roll: float, pitch: float) -> np.ndarray:
    """Gravity ``(0, 0, -g)`` expressed in the body frame for ZYX Euler angles."""
    return -GRAVITY * np.array([-math.sin(pitch), math.sin(roll) * math.cos(pitch), math.cos(roll) * math.cos(pitch)])


ATTITUDE_TAU = 5.0
"""The attitude filter's crossover time constant while driving, s: roll and pitch by a
complementary filter of the gyro (its Euler rates, ZYX, integrated) and the accelerometer's tilt
(below ``1 / tau`` the tilt wins), yaw by the gyro alone. It starts level (a single accelerometer
sample taken while the vehicle already accelerates would read as tilt); the body's own
acceleration is taken out of the specific force before it is read as the direction of gravity,
and a specific force shorter than g/2 corrects nothing. The filter runs in
:class:`~rvas_gym.estimation.batch.BatchEstimator` (``_attitude``)."""

ATTITUDE_TAU_AT_REST = 0.1
"""The same time constant while the vehicle is known to stand (``at_rest``), s."""


@dataclass(frozen=True)
class BodyVelocityParams:
    """The body-velocity filter's parameters. The filter (it runs in
    :class:`~rvas_gym.estimation.batch.BatchEstimator`: ``_gate_ground_speed``, ``_body_velocity``)
    gives the body velocity ``(v_x, v_y)`` from the IMU, corrected by the ground-speed sensor, or by
    wheel odometry while that sensor is silent.

    State ``[v_x, v_y, b_x, b_y]`` (velocity in the body frame and accelerometer biases). Predict with
    the acceleration ``a = f + g_body`` and the rotating-frame terms
    ``v_x' = a_x + psi_dot v_y``, ``v_y' = a_y - psi_dot v_x``; update with the ground-speed sample
    whenever it is finite and passes the innovation gate.

    **Outliers.** A ground-speed sample whose normalised innovation squared ``nu' S^-1 nu`` (``nu``
    the sample minus the predicted velocity, ``S`` its covariance: the filter's own velocity
    covariance plus the sensor's noise) exceeds ``gate`` (a chi-square quantile with 2 degrees of
    freedom; 25 is exceeded by a consistent filter's samples with probability 4e-6) is rejected. After
    ``relock`` rejections in a row the next sample is accepted whatever its innovation, and the
    velocity's covariance reset to its initial one (so the estimate jumps to it), **if the wheels
    and the IMU agree with it**: it is then the filter, not the sensor, that is off (a real change
    the model missed). Persistence alone is not enough: a burst of a few wrong samples, or a sensor
    stuck at one value, persists too. The sample agrees with the wheels when it lies within
    ``odometry_floor + relock_slip max(|R omega|, |v|)`` of the wheel odometry's speed (below; a
    wheel slipping by less than ``relock_slip``, 50%, still tells the speed), and with the IMU when
    its change since the run's first rejected sample matches the accelerometer's integral over the
    same time within ``3 sqrt(2) speed_noise + model_accel T`` (the sensor's noise on two samples,
    the model's acceleration error over the run's duration ``T``, so that a fault of the IMU's own,
    once over, is outgrown). Where no wheel's encoder reads (its samples lost for more than 0.1 s)
    the wheels have no say and the IMU decides alone. A relock refused is one more
    rejection; while the samples stay rejected the ground speed turns stale and the wheel odometry
    (of the wheels that read) corrects the velocity.

    **Without the ground speed** (the sensor absent, or no accepted sample for ``stale`` IMU
    samples) the update is wheel odometry: each wheel says ``v_x = R omega_i - (omega_body x r_i)_x``
    (its rolling speed, less what the body's rotation adds at the wheel), the median over the wheels
    is the measurement, ``v_y = 0`` the lateral one, both with standard deviation
    ``odometry_floor + odometry_slip max(|R omega|, |v_x|)`` (``odometry_slip`` bounds the slip ratio
    the wheels run at; ``v_x`` the filter's own, so that wheels locked in a slide do not pin the
    speed to zero). Standing still (every wheel at rest) this is a zero-velocity update with
    ``odometry_floor``'s deviation; driving, the velocity error stays within the slip bound instead of
    growing with the integrated accelerometer bias.

    :param h: IMU sample period, s.
    :param accel_noise: accelerometer white noise, m/s^2 (per sample).
    :param bias_walk: accelerometer bias random walk, m/s^2 per sqrt(s).
    :param speed_noise: ground-speed sensor noise, m/s.
    :param model_accel: acceleration error of the model beyond the sensor's noise (tilt errors while
        accelerating, vibration), m/s^2 (1 sigma): it sets how much the ground speed is trusted.
    :param gate: the innovation gate on the ground speed (``inf``: none).
    :param relock: rejections in a row after which a sample is accepted.
    :param stale: IMU samples without an accepted ground speed after which odometry takes over.
    :param odometry_slip: the slip bound of the odometry's deviation.
    :param odometry_floor: the odometry's deviation at standstill, m/s.
    :param max_speed: ground speeds beyond it (either axis, m/s) are rejected always, relock or not
        (the estimator passes three times the vehicle's top speed): a sensor stuck at garbage
        cannot be relocked onto.
    :param relock_slip: the slip within which the wheels confirm a relock (above).

    **A missing IMU sample** (an accelerometer or gyro axis lost) is not read as zero: the
    estimator holds the axis's last sample and predicts with it, with ten times the process noise
    for the hold's error.
    """

    h: float
    accel_noise: float = 0.05
    bias_walk: float = 0.002
    speed_noise: float = 0.05
    model_accel: float = 0.5
    gate: float = 25.0
    relock: int = 5
    stale: int = 25
    odometry_slip: float = 0.2
    odometry_floor: float = 0.02
    max_speed: float = math.inf
    relock_slip: float = 0.5

    def __post_init__(self):
        if not (self.h > 0):
            raise ValueError(f"the body-velocity filter needs a sample period h > 0, got {self.h!r}")

    @property
    def q_v(self) -> float:
        """Per-step velocity variance: the white acceleration error over ``h``, (m/s)^2."""
        return (max(self.accel_noise, 1e-4) ** 2 + self.model_accel**2) * self.h * self.h

    @property
    def q_b(self) -> float:
        """Per-step variance of the accelerometer bias's walk, (m/s^2)^2."""
        return max(self.bias_walk, 1e-6) ** 2 * self.h

    @property
    def r(self) -> float:
        """The ground-speed sample's variance, (m/s)^2."""
        return max(self.speed_noise, 1e-4) ** 2

    @property
    def relock_noise(self) -> float:
        """The IMU's agreement bound's noise part, ``3 sqrt(2) speed_noise``, m/s."""
        return 3.0 * math.sqrt(2.0) * max(self.speed_noise, 1e-4)

    @property
    def P0(self) -> np.ndarray:
        """The state's covariance at a reset: ``diag(1, 1, 0.1, 0.1)``."""
        return np.diag([1.0, 1.0, 0.1, 0.1])
