"""An alternative estimator: an unscented Kalman filter on the body and wheel states.

The paper estimates each quantity in turn (wheel speed, then ``F_x`` by eq. 16, then slip from a
separately fused body speed). The related work it cites estimates them *jointly* with a nonlinear
filter on the vehicle's dynamics; :class:`UKFEstimator` is that alternative, behind the same
interface as :class:`~rvas_gym.estimation.Estimator` (``update(reading, at_rest) ->
EstimatedState``), selected with ``EstimatorConfig(method="ukf")`` (``gym.make(id,
estimator={"method": "ukf"})``) through :func:`make_estimator`.

State (14): the body velocity ``v_x, v_y`` (body frame), the six wheels' inertial spin rates
``omega_i`` and their longitudinal tire forces ``F_x,i``. Per sensor sample ``h``:

* predict, with the previous sample's wheel torques ``T_i`` (the motor map of the command, or eq.
  24-25 on the measured current), the gyro's yaw rate ``r`` and the attitude's gravity ``g_b``::

      v_x' = v_x + h (sum F_x,i / m + g_b,x + r v_y)
      v_y' = v_y + h (sum F_y,i / m + g_b,y - r v_x)
      omega_i' = omega_i + h (T_i - R F_x,i - M_rr,i) / J_w            (eq. 1)
      F_x,i' = F_x,i + w_i                                                (a random walk)

  with ``F_y,i = mu F_z,i tanh(C_alpha alpha_i / (mu F_z,i))`` (eq. 20, saturating at the nominal
  friction ``mu`` = 0.8), ``alpha_i`` from eq. 2-3 with the state's velocity;
* update with the encoders' speed (successive counts over ``h``, less the body's pitch rate and
  the arm's rate: the joint rate), the accelerometer's horizontal specific force
  (``sum F_x,i / m``, ``sum F_y,i / m``) and, when a sample is due, the ground speed; while the
  ground speed is stale or absent, with the paper estimator's wheel odometry on ``v_x`` (its
  median wheel speed, with its slip-bounded deviation; ``v_y`` stays the lateral forces' to say).

The sigma points are the spherical cubature set (``2n`` points at ``+-sqrt(n)`` columns of the
covariance's Cholesky factor, equal weights: the unscented transform with ``alpha = 1, beta = 0,
kappa = 0``), propagated through the model as one array operation. Arm angles and rates, attitude,
the vertical force (eq. 19) and the motor torque come from the paper's parts
(a :class:`~rvas_gym.estimation.batch.BatchEstimator` over the same rows runs alongside; its outputs
fill the rest of the state).
Slip ratio and slip angle follow from the filter's ``omega_i`` and velocity by eq. 2-3, ``F_x`` is
the filter's, ``F_y`` the model's. Measured against the paper's estimator in ``rvas-benchmark
--suite estimator`` (rows ``ukf``).

Its model assumes rigid ground and the nominal radius ``R``: on a soft soil
(:mod:`rvas_gym.models.soil`) the accelerometer row misses the compaction resistance, and a tire
whose effective rolling radius is below ``R`` (the prototype's) reads as slip, as it does to the
paper's estimator (which is the point of the paper's section 5.2).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rvas_gym.estimation import forces
from rvas_gym.estimation.config import EstimatorConfig
from rvas_gym.estimation.batch import BatchEstimate, BatchEstimator
from rvas_gym.estimation.kinematics import gravity_in_body, slip_angle, slip_ratio, wheel_centre_velocity
from rvas_gym.sensors import BatchReading, SensorReading
from rvas_gym.state import EstimatedState
from rvas_gym.vehicle import N_WHEELS

MU_NOMINAL = 0.8
"""The friction coefficient the model's lateral forces saturate at (the tasks' nominal ground)."""


class BatchUKF:
    """Joint body- and wheel-state estimation by an unscented Kalman filter (module docstring),
    over ``n`` vehicles' rows behind :class:`~rvas_gym.estimation.batch.BatchEstimator`'s interface
    (``update(BatchReading) -> BatchEstimate``, :meth:`update_one`, ``reset(mask)``,
    :meth:`copy_row`): what an env runs, one vehicle or N. The paper's parts run over the same rows
    in one :class:`~rvas_gym.estimation.batch.BatchEstimator` (:attr:`paper`); the unscented filter
    itself runs per vehicle, whose set of measurements differs from vehicle to vehicle and from
    sample to sample.

    :param n: number of vehicles, >= 1.
    :param vehicle: the vehicle model the estimator assumes (preset name or parameters).
    :param sensors: the sensors' configuration.
    :param config: :class:`~rvas_gym.estimation.EstimatorConfig` (``method="ukf"``); its other
        fields configure the paper's parts that run alongside.
    """

    N = 2 + 2 * N_WHEELS
    OMEGA_DOT = 100.0     # model error of the wheels' acceleration, rad/s^2 (1 sigma per sample)
    FORCE_WALK = 0.42     # random walk of each F_x, in static wheel loads per sqrt(s) (RVAS: 1,000 N)
    ACCEL_MODEL = 0.3     # the accelerometer's model error (bumps, tilt), m/s^2
    """Noise settings, chosen on 20 s flat and rough drives (``rvas-benchmark --suite estimator``'s)
    from OMEGA_DOT in {10, 30, 100, 300}, FORCE_WALK in {200, 500, 1000, 2000, 8000} N (of the RVAS's
    2,403 N mean static wheel load) and
    ACCEL_MODEL in {0.3, 1}: the body speed's and F_x's errors were lowest here."""

    def __init__(self, n: int, vehicle="rvas", sensors=None, config=None):
        config = config if config is not None else EstimatorConfig(method="ukf")
        if not isinstance(config, EstimatorConfig):
            raise ValueError(f"config must be an EstimatorConfig, got {type(config).__name__}")
        if config.method != "ukf":
            raise ValueError(f"BatchUKF is the UKF; method={config.method!r} is built by make_estimator")
        self.paper = BatchEstimator(n, vehicle, sensors, dataclasses.replace(config, method="paper"))
        """The paper's parts over the same rows (attitude, arms, vertical force, gate, odometry)."""
        paper = self.paper
        self.n = paper.n
        self.params, self.sensors, self.h, self.motor = paper.params, paper.sensors, paper.h, paper.motor
        self.config = config
        p, sc = self.params, self.sensors
        self._lsb = 2 * math.pi / sc.counts_per_rev
        self._r_speed = 2 * self._lsb**2 / 12.0 / self.h**2 + 0.05**2   # successive counts over h, plus vibration
        ns = sc.noise_scale
        self._r_accel = (sc.accel_noise * ns) ** 2 + self.ACCEL_MODEL**2  # plus the rough ground's bumps
        self._r_gs = max(sc.ground_speed_noise * ns, 1e-3) ** 2
        h = self.h
        self._load = float(p.static_wheel_loads().mean())
        self._Q = np.diag([(0.5 * h) ** 2] * 2 + [(self.OMEGA_DOT * h) ** 2] * N_WHEELS
                          + [(self.FORCE_WALK * self._load) ** 2 * h] * N_WHEELS)
        self._C = p.tire.cornering_stiffness_n_rad
        self._static_loads = paper.static_loads
        self._allocate()

    def _allocate(self) -> None:
        n = self.n
        self.x = np.zeros((n, self.N))
        self._P0 = np.diag([1.0, 1.0] + [1.0] * N_WHEELS + [(0.2 * self._load) ** 2] * N_WHEELS)
        self.P = np.broadcast_to(self._P0, (n, self.N, self.N)).copy()
        self._counts_prev = np.full((n, N_WHEELS), np.nan)
        self._have_counts = np.zeros(n, bool)
        self._torque_prev = np.zeros((n, N_WHEELS))
        self._fz_prev = np.tile(self.params.static_wheel_loads(), (n, 1))
        self.updates = np.zeros(n, int)

    _ROW_STATE = ("x", "P", "_counts_prev", "_have_counts", "_torque_prev", "_fz_prev", "updates")

    def reset(self, mask=None) -> None:
        """Forget everything (a new episode) for every vehicle, or for those of ``mask`` (as
        :meth:`BatchEstimator.reset <rvas_gym.estimation.batch.BatchEstimator.reset>`)."""
        self.paper.reset(mask)
        if mask is None:
            sel = np.ones(self.n, bool)
        else:
            a = np.asarray(mask)
            if a.dtype == bool:
                sel = a.copy()
            else:  # indices as BatchEstimator.reset reads them (negative ones from the end)
                sel = np.zeros(self.n, bool)
                sel[a.astype(int).reshape(-1)] = True
        self.x[sel] = 0.0
        self.P[sel] = self._P0
        self._counts_prev[sel] = np.nan
        self._have_counts[sel] = False
        self._torque_prev[sel] = 0.0
        self._fz_prev[sel] = self.params.static_wheel_loads()
        self.updates[sel] = 0

    def copy_row(self, i: int, src: "BatchUKF", j: int = 0) -> None:
        """Vehicle ``i``'s state becomes ``src``'s vehicle ``j``'s (as :meth:`BatchEstimator.copy_row
        <rvas_gym.estimation.batch.BatchEstimator.copy_row>`)."""
        if not isinstance(src, BatchUKF):
            raise ValueError(f"copy_row needs another BatchUKF, got {type(src).__name__}")
        self.paper.copy_row(i, src.paper, j)
        for name in self._ROW_STATE:
            getattr(self, name)[i] = getattr(src, name)[j]

    # ------------------------------------------------------------------ the model, over sigma points
    def _lateral(self, X, r, wheel_x, wheel_y, fz):
        """Per sigma point (rows of ``X``): the wheels' slip angles and lateral forces."""
        veps = self.params.tire.v_eps_m_s
        v_tx = X[:, 0:1] - r * wheel_y[None, :]
        v_ty = X[:, 1:2] + r * wheel_x[None, :]
        alpha = slip_angle(v_tx, v_ty, veps)
        return alpha, self._lateral_force(alpha, fz)

    def _lateral_force(self, alpha, fz):
        """Eq. (20) saturating at the nominal friction: ``mu F_z tanh(C_alpha alpha / (mu F_z))``."""
        cap = MU_NOMINAL * np.maximum(fz, 1.0)
        return cap * np.tanh(self._C * alpha / cap)

    def _predict(self, X, torque, r, g_b, wheel_x, wheel_y, fz, m_rr):
        p, h, m = self.params, self.h, self.params.m_total
        _, f_y = self._lateral(X, r, wheel_x, wheel_y, fz)
        F = X[:, 2 + N_WHEELS:]
        out = X.copy()
        out[:, 0] = X[:, 0] + h * (F.sum(axis=1) / m + g_b[0] + r * X[:, 1])
        out[:, 1] = X[:, 1] + h * (f_y.sum(axis=1) / m + g_b[1] - r * X[:, 0])
        # eq. 1 with the rolling-resistance moment (negative: it opposes the spin), as eq. 16 has it
        out[:, 2:2 + N_WHEELS] = X[:, 2:2 + N_WHEELS] + h * (torque[None, :] + m_rr[None, :] - p.R * F) / p.J_w
        return out

    def _sigma(self, x, P):
        n = len(x)
        try:
            L = np.linalg.cholesky(P)
        except np.linalg.LinAlgError:  # lost definiteness to rounding: the nearest PSD matrix, floored
            w, V = np.linalg.eigh(0.5 * (P + P.T))
            L = V * np.sqrt(np.maximum(w, 1e-9 * max(float(w.max()), 1e-12)))
        d = math.sqrt(n) * L.T
        return np.concatenate([x + d, x - d])

    # ------------------------------------------------------------------ one sample
    def update(self, readings: BatchReading, at_rest=False) -> BatchEstimate:
        """One sample of every vehicle (:meth:`BatchEstimator.update
        <rvas_gym.estimation.batch.BatchEstimator.update>`'s contract); returns the estimates."""
        e = self.paper.update(readings, at_rest)
        gs, odo = self.paper.ground_speed_accepted, self.paper.odometry_applied
        return BatchEstimate.stack([self._update_row(i, row, readings.encoder_counts[i], readings.accel[i], gs[i],
                                                     odo[i]) for i, row in enumerate(e.rows())])

    def update_one(self, reading: SensorReading, at_rest: bool = False) -> EstimatedState:
        """:meth:`update` for a batch of one vehicle on one :class:`SensorReading`."""
        if self.n != 1:
            raise ValueError(f"update_one is for an estimator of one vehicle, this one has {self.n}")
        e = self.paper.update_one(reading, at_rest)
        return self._update_row(0, e, reading.encoder_counts, reading.accel, self.paper.ground_speed_accepted[0],
                                self.paper.odometry_applied[0])

    def _update_row(self, i: int, e: EstimatedState, counts, accel, gs, odo) -> EstimatedState:
        """Vehicle ``i``'s unscented filter on one sample, after the paper's parts gave ``e``:
        ``counts`` and ``accel`` its encoder counts and specific force, ``gs`` its ground speed as
        the paper's gate let it through, ``odo`` the paper's wheel odometry ``(v_x, deviation)``
        where it corrected the sample (NaN otherwise). Returns the estimate."""
        p = self.params
        gyro = e.angular_velocity
        r = float(gyro[2])
        x_w = p.pivot_positions[:, 0] + p.l_arm * np.cos(e.arm_angle)
        y_w = p.pivot_positions[:, 1]
        g_b = gravity_in_body(e.rpy[0], e.rpy[1])
        fz = self._fz_prev[i]
        m_rr = forces.rolling_resistance_nominal(fz, self.x[i, 2:2 + N_WHEELS], p, self.config.rolling_resistance)
        # predict
        X = self._predict(self._sigma(self.x[i], self.P[i]), self._torque_prev[i], r, g_b, x_w, y_w, fz, m_rr)
        x = X.mean(axis=0)
        D = X - x
        P = D.T @ D / len(X) + self._Q
        # measurements: encoder speeds (joint rates), accelerometer (x, y), ground speed
        counts = np.asarray(counts, float)
        z, R, rows = [], [], []
        if self._have_counts[i]:
            speed = (counts - self._counts_prev[i]) * self._lsb / self.h
            ok = np.isfinite(speed)
            z.append(speed[ok])
            R.extend([self._r_speed] * int(ok.sum()))
            rows.append(("omega", ok))
        self._counts_prev[i] = np.where(np.isfinite(counts), counts, np.nan)
        self._have_counts[i] = True
        accel = np.asarray(accel, float)
        if np.all(np.isfinite(accel[:2])):
            z.append(accel[:2])
            R.extend([self._r_accel] * 2)
            rows.append(("accel", None))
        if np.all(np.isfinite(gs)):  # through the paper estimator's innovation gate
            z.append(gs)
            R.extend([self._r_gs] * 2)
            rows.append(("gs", None))
        elif np.isfinite(odo[0]):  # the ground speed stale or absent: the paper's wheel odometry, on v_x alone
            z.append(np.array([odo[0]]))
            R.append(odo[1] ** 2)
            rows.append(("odo", None))
        if z:
            X = self._sigma(x, P)
            joint_offset = gyro[1] + e.arm_rate  # inertial spin = joint rate + pitch rate + arm rate
            parts = []
            for kind, ok in rows:
                if kind == "omega":
                    parts.append((X[:, 2:2 + N_WHEELS] - joint_offset[None, :])[:, ok])
                elif kind == "accel":
                    _, f_y = self._lateral(X, r, x_w, y_w, fz)
                    parts.append(np.stack([X[:, 2 + N_WHEELS:].sum(axis=1), f_y.sum(axis=1)], 1) / p.m_total)
                elif kind == "gs":
                    parts.append(X[:, 0:2])
                else:
                    parts.append(X[:, 0:1])
            Z = np.concatenate(parts, axis=1)
            zbar = Z.mean(axis=0)
            dz = Z - zbar
            dx = X - X.mean(axis=0)
            S = dz.T @ dz / len(X) + np.diag(R)
            Pxz = dx.T @ dz / len(X)
            K = np.linalg.solve(S, Pxz.T).T
            x = x + K @ (np.concatenate(z) - zbar)
            P = P - K @ S @ K.T
        self.x[i], self.P[i] = x, 0.5 * (P + P.T)
        self.updates[i] += 1
        # outputs
        v = np.array([x[0], x[1], 0.0])
        omega = x[2:2 + N_WHEELS].copy()
        f_x = x[2 + N_WHEELS:].copy()
        v_tx, v_ty = wheel_centre_velocity(p, v, gyro, e.arm_angle, e.arm_rate)
        veps = p.tire.v_eps_m_s
        lam, alpha = slip_ratio(omega, p.R, v_tx, veps), slip_angle(v_tx, v_ty, veps)
        f_y = self._lateral_force(alpha, e.vertical_force)
        # a wheel off the ground has no slip: the paper estimator's contact test on its loads
        _, lam, alpha, f_y = forces.wheel_contact(e.vertical_force, self._static_loads,
                                                  self.config.contact_load, lam, alpha, f_y)
        self._torque_prev[i] = e.motor_torque
        self._fz_prev[i] = e.vertical_force
        m_rr = forces.rolling_resistance_nominal(e.vertical_force, omega, p, self.config.rolling_resistance)
        omega_dot = (e.motor_torque + m_rr - p.R * f_x) / p.J_w
        return dataclasses.replace(
            e, slip_ratio=lam, slip_angle=alpha, longitudinal_force=f_x, lateral_force=f_y, omega=omega,
            omega_dot=omega_dot, wheel_rate=omega - gyro[1] - e.arm_rate, wheel_velocity_x=v_tx,
            wheel_velocity_y=v_ty, velocity=v, cornering_stiffness=float(self._C))


class UKFEstimator:
    """The UKF of one vehicle: :class:`BatchUKF` at ``N = 1`` (:attr:`batch`), behind
    :class:`~rvas_gym.estimation.pipeline.Estimator`'s interface (``update(reading, at_rest) ->
    EstimatedState``).

    :param vehicle: the vehicle model the estimator assumes (preset name or parameters).
    :param sensors: the sensors' configuration.
    :param config: :class:`~rvas_gym.estimation.EstimatorConfig` (``method="ukf"``).
    """

    def __init__(self, vehicle="rvas", sensors=None, config=None):
        self.batch = BatchUKF(1, vehicle, sensors, config)
        b = self.batch
        self.params, self.sensors, self.config, self.h, self.motor = b.params, b.sensors, b.config, b.h, b.motor

    @property
    def updates(self) -> int:
        """Samples the unscented filter processed since the reset."""
        return int(self.batch.updates[0])

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        self.batch.reset()

    def update(self, reading: SensorReading, at_rest: bool = False) -> EstimatedState:
        """Process one sensor sample (:meth:`Estimator.update
        <rvas_gym.estimation.pipeline.Estimator.update>`'s contract); returns the estimate."""
        return self.batch.update_one(reading, at_rest)
