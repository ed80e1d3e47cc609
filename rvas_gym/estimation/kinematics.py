"""Parts 3 and 4 of the estimator: body and wheel-centre velocities (eq. 3), slip (eq. 2).

Conventions are the package's (:mod:`rvas_gym.vehicle`): body ``x`` forward, ``y`` left, ``z`` up;
the wheel centre sits at ``pivot + l_arm (cos theta, 0, -sin theta)``. In that convention eq. (3)
reads::

    v_w = v + omega_body x (r_pivot + r_w) + (0, theta_dot, 0) x r_w,   r_w = l_arm (cos theta, 0, -sin theta)

The paper's vehicle speed came from an IMU; here the body velocity is fused from the IMU and a
low-rate ground-speed sensor (:class:`BodyVelocityFilter`), with the attitude from a complementary
filter (:class:`AttitudeFilter`).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from rvas_gym.models.tire import slip_angle, slip_ratio
from rvas_gym.vehicle import GRAVITY, VehicleParams

__all__ = ["wheel_centre_velocity", "slip_ratio", "slip_angle", "gravity_in_body", "AttitudeFilter",
           "BodyVelocityFilter"]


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


class AttitudeFilter:
    """Roll and pitch by a complementary filter of gyro and accelerometer; yaw by gyro integration.

    Starts level (a single accelerometer sample taken while the vehicle already accelerates would
    read as tilt) and converges to the accelerometer's tilt with time constant ``tau``.

    :param h: sample period, s.
    :param tau: crossover time constant, s: below ``1/tau`` the accelerometer's tilt wins.
    """

    def __init__(self, h: float, tau: float = 5.0):
        if not (h > 0 and tau > 0):
            raise ValueError("AttitudeFilter needs h > 0 and tau > 0")
        self.h, self.tau = h, tau
        self.rpy = np.zeros(3)

    def update(self, gyro, accel, accel_motion=None, tau: float | None = None) -> np.ndarray:
        """One step with the gyro rates and the accelerometer's specific force; ``accel_motion`` is an
        estimate of the body's own acceleration (body frame), taken out of the specific force before
        it is read as the direction of gravity (otherwise accelerating reads as pitching). ``tau``
        overrides the time constant for this step (short while the vehicle is known to stand)."""
        gx, gy, gz = (float(v) for v in gyro)
        ax, ay, az = (float(v) for v in accel)
        if accel_motion is not None:
            ax, ay, az = ax - float(accel_motion[0]), ay - float(accel_motion[1]), az - float(accel_motion[2])
        r, p, y = (float(v) for v in self.rpy)
        if math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz):
            sr, cr = math.sin(r), math.cos(r)
            cp = math.cos(p)
            cp = cp if abs(cp) > 1e-6 else 1e-6
            tp = math.sin(p) / cp
            # Euler-angle rates from body rates (ZYX)
            r += self.h * (gx + sr * tp * gy + cr * tp * gz)
            p += self.h * (cr * gy - sr * gz)
            y += self.h * (sr * gy + cr * gz) / cp
        if math.isfinite(ax) and math.isfinite(ay) and math.isfinite(az) and ax * ax + ay * ay + az * az > (0.5 * GRAVITY) ** 2:
            k = self.h / ((self.tau if tau is None else tau) + self.h)
            r += k * (math.atan2(ay, az) - r)
            p += k * (math.atan2(-ax, math.hypot(ay, az)) - p)
        self.rpy = np.array([r, p, y])
        return self.rpy


class BodyVelocityFilter:
    """Body velocity ``(v_x, v_y)`` from the IMU, corrected by the ground-speed sensor, or by wheel
    odometry while that sensor is silent.

    State ``[v_x, v_y, b_x, b_y]`` (velocity in the body frame and accelerometer biases). Predict with
    the acceleration ``a = f + g_body`` and the rotating-frame terms
    ``v_x' = a_x + psi_dot v_y``, ``v_y' = a_y - psi_dot v_x``; update with the ground-speed sample
    whenever it is finite and passes the innovation gate (:meth:`gate`).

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
    estimator holds the axis's last sample and predicts with it (``held=True``), with ten times the
    process noise for the hold's error.
    """

    def __init__(self, h: float, accel_noise: float = 0.05, bias_walk: float = 0.002, speed_noise: float = 0.05,
                 model_accel: float = 0.5, gate: float = 25.0, relock: int = 5, stale: int = 25,
                 odometry_slip: float = 0.2, odometry_floor: float = 0.02, max_speed: float = math.inf,
                 relock_slip: float = 0.5):
        self.h = h
        self.relock_slip = float(relock_slip)
        self.model_accel = float(model_accel)
        self.relock_noise = 3.0 * math.sqrt(2.0) * max(speed_noise, 1e-4)
        # per-step velocity variance: white acceleration error over h
        self.q_v = (max(accel_noise, 1e-4) ** 2 + model_accel**2) * h * h
        self.q_b = max(bias_walk, 1e-6) ** 2 * h
        self.r = max(speed_noise, 1e-4) ** 2
        self.gate_nis, self.relock, self.stale = float(gate), int(relock), int(stale)
        self.max_speed = float(max_speed)
        self.odometry_slip, self.odometry_floor = float(odometry_slip), float(odometry_floor)
        self.x = np.zeros(4)
        self.P = np.diag([1.0, 1.0, 0.1, 0.1])
        self.skipped = 0
        self.rejected = 0          # ground-speed samples the gate rejected
        self.relocks = 0           # times it accepted a sample after ``relock`` rejections
        self.relocks_refused = 0   # relocks the wheels or the IMU did not confirm
        self._imu_v = np.zeros(2)  # the accelerometer's integral (the velocity change it says), m/s
        self._run_start = None     # (sample, IMU integral) at the rejection run's first sample
        self._run_time = 0         # IMU samples since then
        self.odometry_updates = 0  # samples corrected by odometry instead
        self.odometry_applied = None  # (v_x, its deviation) of the last sample, when odometry corrected it
        self._reject_run = 0
        self._since = 0            # IMU samples since the last accepted ground speed
        self._F = np.array([[1.0, 0.0, -h, 0.0], [0.0, 1.0, 0.0, -h], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])

    @property
    def stale_now(self) -> bool:
        """Whether the ground speed is stale (no accepted sample for more than ``stale`` samples):
        odometry's turn."""
        return self._since > self.stale

    def confirms_relock(self, z, wheels) -> bool:
        """Whether the IMU and the wheels (``wheels = (v_x, |R omega|)``, the odometry's median wheel,
        or a function that returns it; ``None`` or NaN: no wheel reads, and the IMU decides alone)
        agree with the sample ``z`` (class docstring)."""
        if self._run_start is None:
            return False
        z0, imu0 = self._run_start
        drift = (z - z0) - (self._imu_v - imu0)
        if math.hypot(drift[0], drift[1]) > self.relock_noise + self.model_accel * self._run_time * self.h:
            return False
        if callable(wheels):
            wheels = wheels()
        if wheels is None or not math.isfinite(wheels[0]):
            return True  # no wheel reads (encoders lost): the IMU's agreement decides
        v_odo, rolling = wheels
        return bool(abs(z[0] - v_odo) <= self.odometry_floor + self.relock_slip * max(abs(rolling), abs(z[0])))

    def gate(self, ground_speed, wheels=None) -> np.ndarray:
        """The ground-speed sample if it passes the innovation gate (or is accepted to relock, which
        needs ``wheels``, the wheel odometry's ``(v_x, |R omega|)``, and the IMU to agree), else NaN
        (counted in :attr:`rejected`); NaN in, NaN out. Call once per sample, before :meth:`update`:
        the estimator's other parts then see only accepted samples."""
        z = np.asarray(ground_speed, float)
        if not (math.isfinite(z[0]) and math.isfinite(z[1])):
            self._since += 1
            return z
        if abs(z[0]) > self.max_speed or abs(z[1]) > self.max_speed:  # impossible: never relocked on
            self.rejected += 1
            self._since += 1
            return np.full(2, np.nan)
        P, r = self.P, self.r + self.q_v
        s00, s01, s11 = P[0, 0] + r, P[0, 1], P[1, 1] + r
        n0, n1 = z[0] - self.x[0], z[1] - self.x[1]
        nis = (s11 * n0 * n0 - 2 * s01 * n0 * n1 + s00 * n1 * n1) / (s00 * s11 - s01 * s01)
        if nis > self.gate_nis:
            if self._reject_run == 0:
                self._run_start, self._run_time = (z.copy(), self._imu_v.copy()), 0
            if self._reject_run < self.relock or not self.confirms_relock(z, wheels):
                if self._reject_run >= self.relock:
                    self.relocks_refused += 1
                self._reject_run += 1
                self.rejected += 1
                self._since += 1
                return np.full(2, np.nan)
            # relock: forget the velocity (its initial covariance, uncorrelated with the biases)
            self.P[:2, :] = 0.0
            self.P[:, :2] = 0.0
            self.P[0, 0] = self.P[1, 1] = 1.0
            self.relocks += 1
        self._reject_run = 0
        self._run_start = None
        self._since = 0
        return z

    def _correct(self, z, r0: float, r1: float) -> None:
        # H = [I 0], R = diag(r0, r1): S = P[:2, :2] + R, K = P[:, :2] S^-1 (2 x 2 inverse written out), Joseph form
        P = self.P
        s00, s01, s11 = P[0, 0] + r0, P[0, 1], P[1, 1] + r1
        det = s00 * s11 - s01 * s01
        S_inv = np.array([[s11, -s01], [-s01, s00]]) / det
        K = P[:, :2] @ S_inv
        self.x = self.x + K @ (z - self.x[:2])
        I_KH = np.eye(4)
        I_KH[:, :2] -= K
        self.P = I_KH @ P @ I_KH.T + (r0 * (K @ K.T) if r0 == r1 else (K * np.array([r0, r1])) @ K.T)

    def update(self, accel_body, yaw_rate, ground_speed, odometry=None, held: bool = False) -> np.ndarray:
        """One IMU sample: predict, then correct with the (gated) ground speed, or with the wheel
        odometry ``odometry = (v_x, |R omega|)`` (the median wheel's body speed and rolling speed)
        while the ground speed is stale; returns ``(v_x, v_y)``. ``held``: the IMU sample is the
        last one held for a missing one (prediction with it, ten times the process noise)."""
        h = self.h
        a = np.asarray(accel_body, float)
        qv, qb = self.q_v, self.q_b
        self._run_time += 1
        if np.isfinite(a[0]) and np.isfinite(a[1]) and math.isfinite(yaw_rate):
            vx, vy, bx, by = self.x
            F = self._F
            F[0, 1], F[1, 0] = h * yaw_rate, -h * yaw_rate
            dvx, dvy = h * (a[0] - bx + yaw_rate * vy), h * (a[1] - by - yaw_rate * vx)
            self._imu_v = self._imu_v + (dvx, dvy)
            self.x = np.array([vx + dvx, vy + dvy, bx, by])
            self.P = F @ self.P @ F.T
            if held:
                qv, qb = 10 * qv, 10 * qb
                self.skipped += 1
        else:
            qv, qb = 10 * qv, 10 * qb
            self.skipped += 1
        self.P[0, 0] += qv
        self.P[1, 1] += qv
        self.P[2, 2] += qb
        self.P[3, 3] += qb
        z = np.asarray(ground_speed, float)
        self.odometry_applied = None
        if np.isfinite(z[0]) and np.isfinite(z[1]):
            self._correct(z, self.r, self.r)
        elif odometry is not None and self._since > self.stale:
            sd = self.odometry_floor + self.odometry_slip * max(abs(odometry[1]), abs(self.x[0]))
            self._correct(np.array([odometry[0], 0.0]), sd * sd, sd * sd)
            self.odometry_updates += 1
            self.odometry_applied = (float(odometry[0]), sd)  # for UKFEstimator
        return self.x[:2]
