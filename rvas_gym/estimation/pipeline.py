"""The paper's six-part estimator as one pipeline, running live or on recorded data.

Per sensor sample (:meth:`Estimator.update`, one private method per step; the parts keep the
numbers :mod:`~rvas_gym.estimation.forces` and :mod:`~rvas_gym.estimation.kinematics` use, and
part 3 runs before part 2, whose spin rate needs the body's pitch rate):

1. **Wheel state** (eq. 14-15): a :class:`~rvas_gym.estimation.kalman.TaylorKalmanFilter` of order
   ``kalman_order`` on the encoder angle (or on the speed from successive counts), giving the wheel
   joint's angle, rate and acceleration; a third-order one on each arm angle gives the arm's rate
   and acceleration. The wheel's inertial spin rate is the joint rate plus the body's pitch rate and
   the arm's rate.
2. **Longitudinal force** (eq. 16): ``F_x = (T(k-1) + M_rr - J_w omega_dot) / R`` (``M_rr`` a
   nominal rolling-resistance moment, :attr:`EstimatorConfig.rolling_resistance`) with ``T`` from the
   command and the motor map (RVAS), or from the measured current and the PWM duty by
   eq. (24)-(25) (the prototype, eq. 26).
3. **Velocities** (eq. 3): roll and pitch from a complementary filter, the body velocity from the
   IMU fused with the ground-speed sensor, then the wheel-centre velocities.
4. **Slip** (eq. 2): slip ratio and angle with the simulator's regularisation: denominators are
   floored at the tire's ``v_eps`` so both stay finite and tend to 0 at standstill.
5. **Vertical force**: eq. (19) (``vertical_method="arm"``, the default) or eq. (17)-(18)
   (``"averaged"``). Measured (``rvas-benchmark --suite estimator``, 20 s drives): RMSE
   388 N (eq. 19) against 638 N (eq. 17-18) on ``rough`` and 378 against 630 on ``offroad``, where
   the arm's own dynamics matter; on ``flat`` the averaged form wins, 26 N against 156 N (there
   the arm hardly moves and eq. 19's arm-acceleration term is mostly noise). The default follows
   the rough terrain the tasks drive on. With ``force_balance`` (the default) eq. (19) is
   corrected by the whole vehicle's force balance on the accelerometer
   (:func:`~rvas_gym.estimation.forces.force_balance_loads`): on the soft-soil task's held-out
   episodes it errs by 10% of the static load instead of 25% (``docs/estimator.md``).
6. **Lateral force** (eq. 20-23): cornering stiffness by recursive least squares, then
   ``F_y = C_alpha alpha``; :attr:`EstimatedState.low_slip` flags eq. (20)'s regime.
7. **Contact**: a wheel whose vertical force reads below ``contact_load`` (0.1) of its static load
   is off the ground (:attr:`EstimatedState.contact`); its slip ratio, slip angle and lateral force
   read 0, as the truth's do, instead of its free spin read as slip.

No PyBullet here: :func:`~rvas_gym.estimation.offline.estimate_offline` runs the same pipeline on
arrays or on a CSV file of timestamped sensor samples. Its settings are
:class:`~rvas_gym.estimation.config.EstimatorConfig`'s.
"""

from __future__ import annotations

import math

import numpy as np

from rvas_gym.estimation import forces
from rvas_gym.estimation.config import ADAPTIVE_TAU, ENCODER_STALE, GYRO_RANGE, EstimatorConfig, ground_speed_stale
from rvas_gym.estimation.kalman import TaylorKalmanFilter
from rvas_gym.estimation.kinematics import (AttitudeFilter, BodyVelocityFilter, gravity_in_body, slip_angle,
                                            slip_ratio, wheel_centre_velocity)
from rvas_gym.sensors import SensorConfig, SensorReading, default_config
from rvas_gym.models.motor import make_motor
from rvas_gym.state import EstimatedState
from rvas_gym.vehicle import GRAVITY, DCMotorParams, N_WHEELS, VehicleParams, get_vehicle


_ZERO3 = np.zeros(3)


class Estimator:
    """The six-part estimator, batched over the six wheels.

    :param vehicle: the vehicle model the estimator assumes (preset name or parameters).
    :param sensors: the sensors' configuration (rates, encoder resolution, noise levels).
    :param config: :class:`EstimatorConfig`.
    """

    def __init__(self, vehicle: str | VehicleParams = "rvas", sensors: SensorConfig | None = None,
                 config: EstimatorConfig | None = None):
        self.params = get_vehicle(vehicle)
        self.sensors = sensors if sensors is not None else default_config(self.params)
        self.config = config if config is not None else EstimatorConfig()
        if not isinstance(self.config, EstimatorConfig):
            raise ValueError(f"config must be an EstimatorConfig, got {type(self.config).__name__}")
        if self.config.method != "paper":
            raise ValueError(f"Estimator is the paper's estimator; method={self.config.method!r} is built by "
                             "make_estimator(vehicle, sensors, config)")
        self.h = self.sensors.period
        self.motor = make_motor(self.params.motor)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        cfg, p, sc = self.config, self.params, self.sensors
        lsb = 2 * math.pi / sc.counts_per_rev
        q = cfg.process_noise if cfg.process_noise is not None else cfg.default_process_noise()
        if cfg.measurement == "angle":
            r = lsb**2 / 12.0
        else:
            r = 2 * lsb**2 / 12.0 / self.h**2  # a difference of two quantised angles over h
        self.wheel_kf = TaylorKalmanFilter(cfg.kalman_order, self.h, q, r, channels=N_WHEELS,
                                           steady_state=cfg.steady_state, p0=1e2,
                                           adaptive_tau=ADAPTIVE_TAU if cfg.adaptive_noise else None)
        arm_lsb = 2 * math.pi / 2**sc.arm_bits
        self.arm_kf = TaylorKalmanFilter(3, self.h, cfg.arm_process_noise,
                                         max(sc.arm_noise_rad * sc.noise_scale, 1e-6) ** 2 + arm_lsb**2 / 12.0,
                                         channels=N_WHEELS, x0=np.stack([p.theta_static, np.zeros(6), np.zeros(6)], 1),
                                         p0=1e-2, adaptive_tau=ADAPTIVE_TAU if cfg.adaptive_noise else None)
        self.attitude = AttitudeFilter(self.h)
        self.body_velocity = BodyVelocityFilter(self.h, sc.accel_noise * sc.noise_scale,
                                                sc.accel_bias_walk * sc.noise_scale,
                                                max(sc.ground_speed_noise * sc.noise_scale, 1e-3),
                                                gate=cfg.ground_speed_gate, relock=cfg.ground_speed_relock,
                                                # the plausibility bound belongs to the gate: inf turns both off
                                                max_speed=(3.0 * p.top_ground_speed
                                                           if math.isfinite(cfg.ground_speed_gate) else math.inf),
                                                stale=ground_speed_stale(sc), odometry_slip=cfg.odometry_slip)
        c0 = cfg.cornering_stiffness0 if cfg.cornering_stiffness0 is not None else 0.5 * p.tire.cornering_stiffness_n_rad
        self.rls = forces.CorneringStiffnessRLS(c0, p.m_total, cfg.rls_forgetting, length_scale=p.terrain_scale)
        self.averaged_fz = forces.AveragedVerticalForce(p, cfg.vertical_window)
        self._yaw_rate_prev = math.nan
        self._yaw_acc = 0.0
        self._k_yaw = self.h / (0.1 + self.h)  # the yaw acceleration's low-pass, 0.1 s
        self._torque_prev = np.zeros(N_WHEELS)
        self._fz_prev = p.static_wheel_loads()
        self._gs_last = None
        self._a_motion = np.zeros(3)
        self._last_counts = None
        self._started = False
        self._enc_age = np.zeros(N_WHEELS, dtype=np.int64)  # samples since each encoder last read
        self.imu_skipped = 0
        self._accel_last = np.array([0.0, 0.0, GRAVITY])  # what a missing axis holds (level, at rest) ...
        self._gyro_last = np.zeros(3)                     # ... until a first sample of it arrives

    def update(self, reading: SensorReading, at_rest: bool = False) -> EstimatedState:
        """Process one sensor sample; returns the estimate after it (never NaN from finite input).

        ``at_rest=True`` says the vehicle is known to stand still (before a drive): the attitude
        filter then trusts the accelerometer's tilt with a 0.1 s time constant instead of 5 s.

        The steps run in this order (each a method below): wheel and arm states, IMU, attitude,
        body velocity, wheel spin and wheel-centre velocities, longitudinal force, motor torque,
        slip, vertical force, lateral force, contact. The longitudinal force uses the *previous* sample's
        torque and vertical force (eq. 16's ``T(k-1)``), so it runs before those are replaced.
        """
        wheel_angle, wheel_rate, wheel_acc = self._wheel_state(reading)
        arm, arm_rate, arm_acc = self._arm_state(reading)
        gyro, gyro_f, accel = self._imu(reading)
        relocks = self.body_velocity.relocks
        gs = self.body_velocity.gate(reading.ground_speed,
                                     lambda: self._wheel_odometry(wheel_rate, gyro_f, arm, arm_rate))
        if self.body_velocity.relocks != relocks:
            self._gs_last = None  # a relock's jump is not an acceleration: the motion term starts over
        self.ground_speed_accepted = gs  # the sample the gate let through (NaN otherwise), for UKFEstimator
        odo = self._odometry(gs, wheel_rate, gyro_f, arm, arm_rate)
        rpy = self._attitude(reading, gs, odo, gyro_f, accel, at_rest)
        accel_f, a_body, v = self._body_velocity(gs, odo, gyro_f, accel, rpy)
        omega, omega_dot, v_tx, v_ty = self._wheel_kinematics(wheel_rate, wheel_acc, gyro_f, arm, arm_rate, arm_acc, v)
        f_x = self._longitudinal_force(omega, omega_dot)
        torque = self._motor_torque(reading, wheel_rate)
        lam, alpha = self._slip(omega, v_tx, v_ty)
        f_z = self._vertical_force(arm, arm_rate, arm_acc, f_x, accel_f, torque)
        c_alpha, f_y, alpha = self._lateral_force(a_body, alpha, accel_f, f_x, gyro, gyro_f, arm, v, v_tx, v_ty)
        # part 7: a wheel off the ground has no slip
        contact, lam, alpha, f_y = forces.wheel_contact(f_z, self.averaged_fz.static, self.config.contact_load, lam, alpha,
                                                        f_y)
        return EstimatedState(
            time=float(reading.time),
            slip_ratio=lam,
            slip_angle=alpha,
            longitudinal_force=f_x,
            lateral_force=f_y,
            vertical_force=f_z,
            omega=omega,
            omega_dot=omega_dot,
            wheel_angle=wheel_angle,
            wheel_rate=wheel_rate,
            wheel_velocity_x=v_tx,
            wheel_velocity_y=v_ty,
            arm_angle=arm,
            arm_rate=arm_rate,
            motor_torque=torque,
            rpy=rpy,
            velocity=v,
            acceleration=a_body,
            angular_velocity=gyro_f,
            cornering_stiffness=float(c_alpha),
            low_slip=bool(self.rls.low_slip),
            skipped={"wheel": int(self.wheel_kf.skipped.sum()), "arm": int(self.arm_kf.skipped.sum()),
                     "imu": int(self.imu_skipped)},
            contact=contact,
        )

    def _wheel_state(self, reading: SensorReading):
        """Part 1, eq. (14)-(15): the wheel filter on the encoder angle (or on the speed from
        successive counts); returns the wheel joint's angle, rate and acceleration (rad, rad/s,
        rad/s^2; with speed measurements the angle is the encoder's own, NaN where it dropped out).
        The first sample starts the filter at the measured angle."""
        cfg = self.config
        angle = reading.encoder_counts * (2 * math.pi / self.sensors.counts_per_rev)
        self._enc_age = np.where(np.isfinite(angle), 0, self._enc_age + 1)
        if not self._started:
            x0 = np.zeros((N_WHEELS, cfg.kalman_order))
            x0[:, 0] = np.where(np.isfinite(angle), angle, 0.0) if cfg.measurement == "angle" else 0.0
            self.wheel_kf.reset(x0, p0=1e2)
            self._started = True
        if cfg.measurement == "angle":
            x = self.wheel_kf.update(angle)
            return x[:, 0], x[:, 1], x[:, 2]
        y = np.full(N_WHEELS, np.nan) if self._last_counts is None else (angle - self._last_counts) / self.h
        self._last_counts = np.where(np.isfinite(angle), angle, np.nan if self._last_counts is None else self._last_counts)
        x = self.wheel_kf.update(y)
        return np.where(np.isfinite(angle), angle, np.nan), x[:, 0], x[:, 1]

    def _arm_state(self, reading: SensorReading):
        """Arm angle, rate and acceleration from a third-order filter of eq. (14)-(15) on the arm
        angle (the ``theta_arm``, its rate and acceleration of eq. 3, 18 and 19)."""
        a = self.arm_kf.update(reading.arm_angle)
        return a[:, 0], a[:, 1], a[:, 2]

    def _imu(self, reading: SensorReading):
        """The raw gyro sample, the gyro rates with each missing axis holding its last sample (the
        body rates of eq. 3) and the raw accelerometer sample; the accelerometer with its missing
        axes held the same way is kept for :meth:`_body_velocity`. A missing sample is missing, not
        zero: the filters predict with the held value (:class:`BodyVelocityFilter`). A gyro axis beyond
        :data:`GYRO_RANGE` is missing too (NaN in the raw sample returned). Counts a sample with any
        missing axis in :attr:`imu_skipped`."""
        gyro = np.asarray(reading.gyro, float)
        accel = np.asarray(reading.accel, float)
        gfin, afin = np.abs(gyro) <= GYRO_RANGE, np.isfinite(accel)
        if not gfin.all():
            gyro = np.where(gfin, gyro, np.nan)  # beyond the range (GYRO_RANGE): no reading
        self._imu_held = not (gfin.all() and afin.all())
        if self._imu_held:
            self.imu_skipped += 1
            self._gyro_last = np.where(gfin, gyro, self._gyro_last)
            self._accel_last = np.where(afin, accel, self._accel_last)
            return gyro, self._gyro_last.copy(), accel
        self._gyro_last, self._accel_last = gyro.copy(), accel.copy()
        return gyro, self._gyro_last, accel

    def _wheel_odometry(self, wheel_rate, gyro_f, arm, arm_rate):
        """The wheels' say on the body speed, ``(v_x, |R omega|)`` (``None`` if no wheel reads: each
        encoder silent for more than :data:`ENCODER_STALE` samples): the median over the wheels that
        read of each one's rolling speed ``R omega`` less the body rotation's part of its centre
        velocity (eq. 3), and the median rolling speed (the scale of the odometry's slip-bound
        deviation; :class:`BodyVelocityFilter`)."""
        fresh = self._enc_age <= ENCODER_STALE
        if not fresh.any():
            return None
        rolling = self.params.R * (wheel_rate + gyro_f[1] + arm_rate)
        rot_x, _ = wheel_centre_velocity(self.params, _ZERO3, gyro_f, arm, arm_rate)
        if fresh.all():
            v, roll = float(np.median(rolling - rot_x)), float(np.median(np.abs(rolling)))
        else:
            v, roll = float(np.median((rolling - rot_x)[fresh])), float(np.median(np.abs(rolling[fresh])))
        return (v, roll) if math.isfinite(v) else None

    def _odometry(self, gs, wheel_rate, gyro_f, arm, arm_rate):
        """The wheel odometry (:meth:`_wheel_odometry`) as the body-velocity filter's measurement
        while the ground speed is absent or stale, else ``None``."""
        if not self.config.odometry or not self.body_velocity.stale_now:
            return None
        if math.isfinite(gs[0]) and math.isfinite(gs[1]):
            return None
        return self._wheel_odometry(wheel_rate, gyro_f, arm, arm_rate)

    def _motion_acceleration(self, reading: SensorReading, gs, odo, gyro_f) -> np.ndarray:
        """The body's own acceleration in the body frame: low-passed differences of the ground-speed
        samples the gate accepted (``gs``; of the odometry's ``(v_x, 0)`` while the ground speed is
        stale) plus the rotating-frame terms of the previous body velocity (not an equation of the
        paper, which takes roll and pitch as measured), so the attitude filter does not read
        acceleration as tilt."""
        if odo is not None:
            gs = np.array([odo[0], 0.0])
        if np.all(np.isfinite(gs)):
            if self._gs_last is not None:
                span = reading.time - self._gs_last[0]
                if span > 0:
                    d = (gs - self._gs_last[1]) / span
                    k = min(span / 0.3, 1.0)
                    self._a_motion[:2] += k * (d - self._a_motion[:2])
            self._gs_last = (reading.time, gs.copy())
        v_prev = self.body_velocity.x[:2]
        return self._a_motion + np.array([-gyro_f[2] * v_prev[1], gyro_f[2] * v_prev[0], 0.0])

    def _attitude(self, reading: SensorReading, gs, odo, gyro_f, accel, at_rest: bool) -> np.ndarray:
        """Roll, pitch and yaw by the complementary filter (the body angles whose rates enter eq. 3;
        the paper measures them) on the gyro (a missing axis held), with the body's own acceleration
        taken out of the accelerometer's tilt (:meth:`_motion_acceleration`; a missing accelerometer
        sample corrects nothing)."""
        a_motion = self._motion_acceleration(reading, gs, odo, gyro_f)
        return self.attitude.update(gyro_f, accel, a_motion, tau=0.1 if at_rest else None).copy()

    def _body_velocity(self, gs, odo, gyro_f, accel, rpy):
        """The body's acceleration (specific force plus gravity, a missing accelerometer axis
        holding its last sample, :meth:`_imu`) and its velocity ``(v_x, v_y, 0)`` from the IMU fused
        with the gated ground-speed sample ``gs``, or with the wheel odometry ``odo`` while that is
        stale: the ``v_x, v_y`` of eq. (3) and (22). Returns the filled specific force, the
        acceleration and the velocity."""
        accel_f = self._accel_last.copy() if self._imu_held else accel
        a_body = accel_f + gravity_in_body(rpy[0], rpy[1])
        v_xy = self.body_velocity.update(a_body, gyro_f[2], gs, odo, held=self._imu_held)
        return accel_f, a_body, np.array([v_xy[0], v_xy[1], 0.0])

    def _wheel_kinematics(self, wheel_rate, wheel_acc, gyro_f, arm, arm_rate, arm_acc, v):
        """The wheel's inertial spin rate and acceleration (joint rate plus the body's pitch rate and
        the arm's rate, eq. 6) and the wheel-centre velocities ``v_tx, v_ty`` (eq. 3)."""
        omega = wheel_rate + gyro_f[1] + arm_rate
        omega_dot = wheel_acc + arm_acc
        v_tx, v_ty = wheel_centre_velocity(self.params, v, gyro_f, arm, arm_rate)
        return omega, omega_dot, v_tx, v_ty

    def _longitudinal_force(self, omega, omega_dot):
        """Part 2, eq. (16) (eq. 26 for the prototype): ``F_x = (T(k-1) + M_rr - J_w omega_dot) / R``
        with the previous sample's torque and, for the nominal rolling-resistance moment ``M_rr``,
        the previous sample's vertical force."""
        p = self.params
        m_rr = forces.rolling_resistance_nominal(self._fz_prev, omega, p, self.config.rolling_resistance)
        return forces.longitudinal_force(self._torque_prev + m_rr, omega_dot, p.R, p.J_w)

    def _motor_torque(self, reading: SensorReading, wheel_rate):
        """This sample's wheel torque, kept as the next sample's ``T(k-1)``: from the measured current
        and the PWM duty by eq. (24)-(25) for a DC motor, else from the command and the motor map."""
        p = self.params
        cmd = np.where(np.isfinite(reading.command), reading.command, 0.0)
        if isinstance(p.motor, DCMotorParams):
            cur = np.where(np.isfinite(reading.motor_current), reading.motor_current, 0.0)
            torque = forces.dc_motor_torque(cur, cmd, p.motor, self.config.dc_torque)
        else:
            torque = np.asarray(self.motor.torque(cmd, wheel_rate), float)
        self._torque_prev = torque
        return torque

    def _slip(self, omega, v_tx, v_ty):
        """Part 4, eq. (2): slip ratio and slip angle, denominators floored at the tire's ``v_eps``."""
        veps = self.params.tire.v_eps_m_s
        return slip_ratio(omega, self.params.R, v_tx, veps), slip_angle(v_tx, v_ty, veps)

    def _vertical_force(self, arm, arm_rate, arm_acc, f_x, accel_f, torque):
        """Part 5: eq. (19) (``vertical_method="arm"``; with ``force_balance`` corrected by the
        vehicle's force balance, :func:`~rvas_gym.estimation.forces.force_balance_loads`) or
        eq. (17)-(18) (``"averaged"``), floored at 0 and kept for the next sample's rolling
        resistance."""
        if self.config.vertical_method == "arm":
            if self.config.force_balance:
                f_z = forces.balanced_vertical_force(self.params, arm, arm_rate, arm_acc, f_x, accel_f, accel_f[0],
                                                     accel_f[2], torque)
            else:
                f_z = forces.vertical_force_arm(self.params, arm, arm_rate, arm_acc, f_x, accel_f, torque)
        else:
            f_z = self.averaged_fz.update(arm, arm_rate, f_x, accel_f, torque)
        f_z = np.maximum(f_z, 0.0)
        self._fz_prev = f_z
        return f_z

    def _lateral_force(self, a_body, alpha, accel_f, f_x, gyro, gyro_f, arm, v, v_tx, v_ty):
        """Part 6, eq. (20)-(23): the cornering stiffness by recursive least squares, then
        ``F_y = C_alpha alpha``; returns ``C_alpha``, ``F_y`` and the slip angles.

        ``cornering_method="lateral"``: the RLS on the lateral acceleration and the slip angles of
        part 4 (eq. 22). ``"yaw"``: the slip angles from the wheel-centre velocities with the body's
        lateral velocity replaced by the one that balances the accelerometer's lateral reading
        (previous ``C_alpha``), and the RLS on the yaw-moment balance, the yaw acceleration a
        low-passed (0.1 s) difference of the gyro's yaw rate; a sample without the gyro's yaw rate
        holds the yaw acceleration and skips the RLS step."""
        if self.config.cornering_method == "lateral":
            c_alpha = self.rls.update(a_body[1], alpha)
            return c_alpha, forces.lateral_force(c_alpha, alpha), alpha
        p, r = self.params, gyro_f[2]
        have = math.isfinite(gyro[2])
        if have:
            if math.isfinite(self._yaw_rate_prev):
                self._yaw_acc += self._k_yaw * ((r - self._yaw_rate_prev) / self.h - self._yaw_acc)
            self._yaw_rate_prev = r
        x = p.pivot_positions[:, 0] + p.l_arm * np.cos(arm)
        v_y = forces.balance_lateral_velocity(self.rls.c, p.m_total, accel_f[1], v[0], r, float(np.sum(x)))
        alpha = slip_angle(v_tx, v_ty - v[1] + v_y, p.tire.v_eps_m_s)
        moment = forces.yaw_moment_of_lateral_forces(p, f_x, self._yaw_acc, p.pivot_positions[:, 1])
        # without the yaw rate the balance is unknown: a NaN moment skips the step (low_slip kept)
        c_alpha = self.rls.update_yaw(a_body[1], float(moment) if have else math.nan, alpha, x, v[0])
        return c_alpha, forces.lateral_force(c_alpha, alpha), alpha




