"""The estimator's settings (:class:`EstimatorConfig`) and the constants its methods share. It
imports no method: the paper's estimator (:mod:`~rvas_gym.estimation.batch`, and its one-vehicle
face :mod:`~rvas_gym.estimation.pipeline`), the UKF (:mod:`~rvas_gym.estimation.ukf`) and the
factory (:mod:`~rvas_gym.estimation.factory`) import it, one way."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from rvas_gym.estimation import forces
from rvas_gym.sensors import SensorConfig


ENCODER_STALE = 10
"""Samples (0.1 s at 100 Hz) after which a wheel whose encoder has not read has no say in the
wheel odometry (its filter then only predicts)."""

ADAPTIVE_TAU = 0.3
"""The wheel filter's adaptation time constant with ``EstimatorConfig(adaptive_noise=True)``, s."""

GYRO_RANGE = 35.0
"""rad/s (2000 deg/s, the widest full scale of a MEMS gyro): a gyro axis reading beyond it is no
reading (missing, its last sample held). No chassis turns that fast, and the body-velocity
filter's prediction, which rotates the velocity by ``h r`` a sample, diverges to NaN on rates of
hundreds of rad/s (a gyro stuck at 1e3 rad/s did within two seconds)."""

def ground_speed_stale(sensors: SensorConfig) -> int:
    """IMU samples without an accepted ground speed after which the body-velocity filter turns to
    wheel odometry: 2.5 of the ground-speed sensor's periods, or 0 when the vehicle carries none."""
    if not sensors.has_ground_speed:
        return 0
    return int(math.ceil(2.5 * sensors.rate_hz / sensors.ground_speed_rate_hz))

@dataclass(frozen=True)
class EstimatorConfig:
    """Estimator settings.

    :param kalman_order: size of ``A_est`` (eq. 14; the paper tries 3, 4, 5 and 10), >= 2 (>= 3 to
        get an acceleration from angle measurements).
    :param measurement: ``"angle"`` (encoder counts, the default) or ``"speed"`` (speed from
        successive counts, the paper's section 3.1).
    :param process_noise: white-noise density ``q`` on the model's highest derivative; ``None``
        picks :meth:`default_process_noise`.
    :param steady_state: use the Riccati steady-state gain in the wheel filter.
    :param vertical_method: ``"arm"`` (eq. 19) or ``"averaged"`` (eq. 17-18).
    :param vertical_window: ``N`` of eq. (17).
    :param cornering_stiffness0: initial ``C_alpha`` for the RLS, N/rad (default: half the tire's
        nominal value, so the estimate has to be learnt).
    :param rls_forgetting: forgetting factor of the RLS.
    :param arm_process_noise: ``q`` of the arm filters (third order on the arm angle).
    :param rolling_resistance: nominal rolling-resistance coefficient added to eq. (16)'s torque
        balance (``T - f_rr R F_z - J_w omega_dot = R F_x``: the paper's eq. 1 has no such term; the
        simulator's tires do); 0 gives the paper's eq. (16) exactly.
    :param ground_speed_gate: the innovation gate on the ground speed (a chi-square quantile, 2
        degrees of freedom; ``inf`` turns gating off, the plausibility bound too) and
        ``ground_speed_relock`` the rejections in a row after which a sample is accepted (never one
        beyond three times the vehicle's top speed; :class:`~rvas_gym.estimation.kinematics.BodyVelocityParams`).
    :param adaptive_noise: the wheel and arm filters' process noise adapts per wheel to its innovations
        (covariance matching, :class:`~rvas_gym.estimation.kalman.TaylorKalmanFilter`'s
        ``adaptive_tau`` = 0.3 s, ``Q`` scaled within 0.1-100): on rough ground the bumps' wheel
        accelerations exceed the fixed ``q``. Not with ``steady_state``.
    :param method: ``"paper"`` (the six parts in turn, :class:`Estimator`) or ``"ukf"`` (an
        unscented Kalman filter on the body and wheel states, :class:`~rvas_gym.estimation.ukf.UKFEstimator`);
        :func:`make_estimator` builds the one this names.
    :param cornering_method: how part 6 learns the cornering stiffness: ``"lateral"`` (eq. 22-23's
        lateral balance ``m a_y = C_alpha sum alpha``, the paper's) or ``"yaw"`` (the skid-steer
        yaw-moment balance ``I_z psi_ddot + sum y_i F_x,i = C_alpha sum x_i alpha_i``, whose
        regressor does not carry the lateral velocity's noise; the slip angles then take the lateral
        velocity that balances the accelerometer's lateral reading,
        :func:`~rvas_gym.estimation.forces.balance_lateral_velocity`). Measured in
        ``rvas-benchmark --suite cornering``.
    :param dc_torque: a DC motor's torque from its measured current: ``"eq25"`` (the paper's
        ``k_t(i) i pwm/255``) or ``"eq24"`` (``k_t(i) i``; :func:`~rvas_gym.estimation.forces.dc_motor_torque`).
    :param odometry: correct the body velocity by wheel odometry while the ground speed is absent or
        stale (``False``: the accelerometer's integral alone, as before there was any).
    :param odometry_slip: the slip bound of the wheel odometry that corrects the body velocity while
        the ground speed is absent or stale (more than 2.5 of its periods without an accepted sample).
    :param force_balance: correct eq. (19)'s vertical forces by the whole vehicle's force balance on
        the accelerometer (:func:`~rvas_gym.estimation.forces.force_balance_loads`: what pushes the
        hubs back besides the tires, a soft soil's compaction resistance or a step's edge, shared
        among the wheels). Only with ``vertical_method="arm"``. ``False``: eq. (19) alone, as before.
    :param contact_load: a wheel whose estimated vertical force is below this fraction of its static
        load is taken to be off the ground (:attr:`EstimatedState.contact`): its slip ratio, slip
        angle and lateral force read 0, as the simulator's truth does for a wheel in the air, instead
        of the free wheel's spin read as slip. 0 turns the test off (every wheel in contact).
    """

    kalman_order: int = 4
    measurement: str = "angle"
    process_noise: float | None = None
    steady_state: bool = False
    vertical_method: str = "arm"
    vertical_window: int = 10
    cornering_stiffness0: float | None = None
    rls_forgetting: float = 0.995
    arm_process_noise: float = 1.0e3
    rolling_resistance: float = 0.015
    ground_speed_gate: float = 25.0
    ground_speed_relock: int = 5
    odometry: bool = True
    dc_torque: str = "eq25"
    cornering_method: str = "lateral"
    method: str = "paper"
    adaptive_noise: bool = False
    odometry_slip: float = 0.2
    force_balance: bool = True
    contact_load: float = 0.1

    def __post_init__(self) -> None:
        def number(v) -> bool:
            return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))

        # the numeric fields' types first, so that a string or None is refused by name, not by a
        # comparison's TypeError (or, for the fields used only once the estimator runs, not at all)
        for name in ("ground_speed_gate", "odometry_slip", "rls_forgetting", "arm_process_noise", "rolling_resistance",
                     "contact_load"):
            if not number(getattr(self, name)):
                raise ValueError(f"{name}={getattr(self, name)!r} must be a number")
        for name in ("process_noise", "cornering_stiffness0"):
            v = getattr(self, name)
            if v is not None and not (number(v) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r} must be None (the default) or a finite number > 0")
        if not (math.isfinite(self.arm_process_noise) and self.arm_process_noise >= 0):
            raise ValueError(f"arm_process_noise={self.arm_process_noise!r} must be a finite number >= 0")
        if not (math.isfinite(self.rolling_resistance) and 0 <= self.rolling_resistance <= 1):
            raise ValueError(f"rolling_resistance={self.rolling_resistance!r} must lie in [0, 1] (a rolling-resistance "
                             "coefficient; the terrains' lie within 0.015-0.08)")
        if not isinstance(self.steady_state, (bool, np.bool_)):
            raise ValueError(f"steady_state={self.steady_state!r} must be True or False")
        if not (isinstance(self.kalman_order, int) and 2 <= self.kalman_order <= 12):
            raise ValueError(f"kalman_order must be an integer in [2, 12], got {self.kalman_order!r}")
        if self.measurement not in ("angle", "speed"):
            raise ValueError(f"measurement must be 'angle' or 'speed', got {self.measurement!r}")
        if self.measurement == "angle" and self.kalman_order < 3:
            raise ValueError("kalman_order must be >= 3 with angle measurements (angle, rate, acceleration)")
        if self.adaptive_noise and self.steady_state:
            raise ValueError("adaptive_noise needs the time-varying gain (steady_state=False)")
        if self.method not in ("paper", "ukf"):
            raise ValueError(f"method must be 'paper' or 'ukf', got {self.method!r}")
        if self.cornering_method not in ("lateral", "yaw"):
            raise ValueError(f"cornering_method must be 'lateral' or 'yaw', got {self.cornering_method!r}")
        if self.dc_torque not in forces.DC_TORQUE_LAWS:
            raise ValueError(f"dc_torque must be one of {forces.DC_TORQUE_LAWS}, got {self.dc_torque!r}")
        if self.vertical_method not in ("arm", "averaged"):
            raise ValueError(f"vertical_method must be 'arm' or 'averaged', got {self.vertical_method!r}")
        if not (self.ground_speed_gate > 0):  # NaN fails too
            raise ValueError(f"ground_speed_gate must be positive (inf: no gate), got {self.ground_speed_gate!r}")
        if not isinstance(self.odometry, bool) or not isinstance(self.adaptive_noise, bool):
            raise ValueError("odometry and adaptive_noise must be True or False")
        if not (isinstance(self.ground_speed_relock, int) and not isinstance(self.ground_speed_relock, bool)
                and self.ground_speed_relock >= 0):
            raise ValueError(f"ground_speed_relock must be an integer >= 0, got {self.ground_speed_relock!r}")
        if not (isinstance(self.vertical_window, int) and not isinstance(self.vertical_window, bool)
                and 1 <= self.vertical_window <= 1000):
            raise ValueError(f"vertical_window={self.vertical_window!r} must be an integer in [1, 1000] (eq. 17's "
                             "N samples: at most 10 s at 100 Hz)")
        if self.ground_speed_relock > 1000:
            raise ValueError(f"ground_speed_relock={self.ground_speed_relock!r} must be at most 1000 (100 s of a "
                             "10 Hz sensor)")
        if not (math.isfinite(self.odometry_slip) and 0 <= self.odometry_slip <= 1):
            raise ValueError(f"odometry_slip={self.odometry_slip!r} must lie in [0, 1] (a bound on the wheels' "
                             "slip ratio)")
        if not isinstance(self.force_balance, (bool, np.bool_)):
            raise ValueError(f"force_balance={self.force_balance!r} must be True or False")
        if not (math.isfinite(self.contact_load) and 0 <= self.contact_load < 1):
            raise ValueError(f"contact_load={self.contact_load!r} must lie in [0, 1) (a fraction of the static load; "
                             "0: every wheel in contact)")
        if not (0 < self.rls_forgetting <= 1):
            raise ValueError(f"rls_forgetting must lie in (0, 1], got {self.rls_forgetting!r}")

    def default_process_noise(self) -> float:
        """``q`` for the wheel filter, fixed once for all orders: a white noise on the model's
        highest derivative whose effect on the wheel's acceleration over 0.1 s is about
        30 rad/s^2 (the scale on which a wheel breaks loose or grips); in the highest
        derivative's units that is ``(30 / 0.1^(m-1))^2 / 0.1`` with ``m`` its order above the
        acceleration. (Measured on the simulator with order 4 on encoder angles: ``q`` 100 times
        smaller or larger gives a worse ``F_x`` on flat and off-road drives.)"""
        m = self.kalman_order - (2 if self.measurement == "angle" else 1)  # derivatives above omega_dot
        return (30.0 / 0.1 ** max(m - 1, 0)) ** 2 / 0.1 if m >= 1 else 1e4

    def replace(self, **changes) -> "EstimatorConfig":
        return dataclasses.replace(self, **changes)
