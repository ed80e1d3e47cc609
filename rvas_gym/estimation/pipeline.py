"""The paper's six-part estimator for one vehicle, live or on recorded data: :class:`Estimator`.

It is :class:`~rvas_gym.estimation.batch.BatchEstimator` at ``N = 1``, the one implementation
(the environments run it for one vehicle as for N; its common sample in C): an estimator for one
vehicle is a batch of one, not a second copy of the arithmetic.

Per sensor sample (:meth:`Estimator.update`; the parts use the laws of
:mod:`~rvas_gym.estimation.forces` and :mod:`~rvas_gym.estimation.kinematics`, and part 3 runs
before part 2, whose spin rate needs the body's pitch rate):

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

import numpy as np

from rvas_gym.estimation.batch import BatchEstimator
from rvas_gym.estimation.config import EstimatorConfig
from rvas_gym.sensors import SensorConfig, SensorReading
from rvas_gym.state import EstimatedState
from rvas_gym.vehicle import VehicleParams


class Estimator:
    """The six-part estimator of one vehicle (the module docstring's steps), batched over its six
    wheels: a :class:`~rvas_gym.estimation.batch.BatchEstimator` of one vehicle (:attr:`batch`).

    :param vehicle: the vehicle model the estimator assumes (preset name or parameters).
    :param sensors: the sensors' configuration (rates, encoder resolution, noise levels; default
        the vehicle's kit).
    :param config: :class:`~rvas_gym.estimation.config.EstimatorConfig` of the paper's method
        (``method="paper"``; :func:`~rvas_gym.estimation.factory.make_estimator` builds the others).
    :param compiled: the common sample in C (``None``: where the configuration allows, see
        :meth:`BatchEstimator.compiled_unsupported`), or the NumPy steps alone (``False``).

    Its counters are the vehicle's row of the batch's (:attr:`ground_speed_rejected` and the
    others below).
    """

    def __init__(self, vehicle: str | VehicleParams = "rvas", sensors: SensorConfig | None = None,
                 config: EstimatorConfig | None = None, compiled: bool | None = None):
        self.batch = BatchEstimator(1, vehicle, sensors, config, compiled=compiled)

    @property
    def params(self) -> VehicleParams:
        return self.batch.params

    @property
    def sensors(self) -> SensorConfig:
        return self.batch.sensors

    @property
    def config(self) -> EstimatorConfig:
        return self.batch.config

    @property
    def h(self) -> float:
        """The sensors' sample period, s (the filters' step)."""
        return self.batch.h

    @property
    def motor(self):
        return self.batch.motor

    @property
    def wheel_kf(self):
        """The wheel filters (eq. 14-15), one channel per wheel."""
        return self.batch.wheel_kf

    @property
    def arm_kf(self):
        """The arm-angle filters, one channel per arm."""
        return self.batch.arm_kf

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        self.batch.reset()

    def update(self, reading: SensorReading, at_rest: bool = False) -> EstimatedState:
        """Process one sensor sample; returns the estimate after it (never NaN from finite input).

        ``at_rest=True`` says the vehicle is known to stand still (before a drive): the attitude
        filter then trusts the accelerometer's tilt with a 0.1 s time constant instead of 5 s.

        The steps run in this order: wheel and arm states, IMU, attitude, body velocity, wheel spin
        and wheel-centre velocities, longitudinal force, motor torque, slip, vertical force, lateral
        force, contact. The longitudinal force uses the *previous* sample's torque and vertical
        force (eq. 16's ``T(k-1)``), so it runs before those are replaced.
        """
        return self.batch.update_one(reading, at_rest)

    # ---------------------------------------------------------------- the vehicle's counters
    @property
    def ground_speed_rejected(self) -> int:
        """Ground-speed samples the innovation gate rejected since the reset."""
        return int(self.batch.ground_speed_rejected[0])

    @property
    def ground_speed_relocks(self) -> int:
        """Relocks: a run of rejections the wheels and the IMU confirmed, after which the filter
        took the ground speed again."""
        return int(self.batch.ground_speed_relocks[0])

    @property
    def ground_speed_relocks_refused(self) -> int:
        """Relocks due that the wheels or the IMU did not confirm."""
        return int(self.batch.ground_speed_relocks_refused[0])

    @property
    def odometry_updates(self) -> int:
        """Samples whose body velocity the wheel odometry corrected (the ground speed stale)."""
        return int(self.batch.odometry_updates[0])

    @property
    def body_velocity_skipped(self) -> int:
        """Samples the body-velocity filter predicted on a held IMU sample."""
        return int(self.batch.body_velocity_skipped[0])

    @property
    def imu_skipped(self) -> int:
        """Samples with a missing IMU axis."""
        return int(self.batch.imu_skipped[0])

    @property
    def rls_updates(self) -> int:
        """Samples that updated the cornering-stiffness RLS."""
        return int(self.batch.rls_updates[0])

    @property
    def cornering_stiffness(self) -> float:
        """The RLS's cornering stiffness now, N/rad (eq. 20)."""
        return float(self.batch.cornering_stiffness[0])

    @property
    def body_velocity(self) -> np.ndarray:
        """The body-velocity filter's state ``[v_x, v_y, b_x, b_y]`` (a copy)."""
        return self.batch.body_velocity_state[0]

    @property
    def static_loads(self) -> np.ndarray:
        """The wheels' static loads of eq. (18), N (the contact test's reference)."""
        return self.batch.static_loads

    @property
    def ground_speed_accepted(self) -> np.ndarray:
        """The last sample's ground speed as the gate let it through (NaN: none, or rejected)."""
        return self.batch.ground_speed_accepted[0]

    @property
    def odometry_applied(self) -> tuple[float, float] | None:
        """``(v_x, its deviation)`` of the wheel odometry that corrected the last sample, or ``None``."""
        v, sd = self.batch.odometry_applied[0].tolist()
        return None if v != v else (v, sd)
