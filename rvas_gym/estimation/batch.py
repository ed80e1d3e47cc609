"""The paper's six-part estimator over ``N`` vehicles: the one implementation. One vehicle's
estimator (:class:`~rvas_gym.estimation.pipeline.Estimator`, what the single env, the paper's
reproduction and offline estimation run) is this at ``N = 1``.

:class:`BatchEstimator` holds the ``N`` vehicles' estimator states as arrays with a leading axis of
length ``N`` and runs every step of the paper's pipeline once for all of them, so one call for
``N = 16`` costs little more than one for ``N = 1``. All ``N`` vehicles share one vehicle model,
one sensor configuration and one :class:`~rvas_gym.estimation.EstimatorConfig`.

Usage::

    from rvas_gym.estimation.batch import BatchEstimator, BatchReading

    est = BatchEstimator(n, "rvas", sensors, config)
    out = est.update(BatchReading.stack(readings), at_rest=mask)   # readings: n SensorReadings
    out.slip_ratio                                                # (n, 6)
    out.row(2)                                                    # vehicle 2 as an EstimatedState
    est.reset(mask)                                               # a new episode for some vehicles

Semantics. The vehicles' rows are independent: each vehicle's estimate is the one a batch of its
own would give for the same readings (equal to rounding: only the order of a few BLAS sums over
the stacked matrices may differ; a test holds it), every branch of the pipeline a per-vehicle
mask:

1. **Wheel state** (eq. 14-15): one :class:`~rvas_gym.estimation.kalman.TaylorKalmanFilter` over
   ``6 N`` channels (channel ``6 i + w`` is vehicle ``i``'s wheel ``w``), Joseph form and NaN
   skipping as there; a vehicle's first sample after a reset restarts its rows at the measured
   angle (``measurement="angle"``) or at zero (``"speed"``, which differentiates successive counts
   and remembers the last finite count per wheel). The arm filters (third order) are a second
   filter over ``6 N`` channels.
2. **Longitudinal force** (eq. 16; eq. 26 for the prototype) with the nominal rolling-resistance
   moment from the previous sample's vertical force, and the motor torque kept as ``T(k-1)``:
   the motor map for an ideal motor, eq. (24)-(25) from current and PWM duty for a DC motor.
3. **Velocities** (eq. 3): the complementary attitude filter and the 4-state body-velocity Kalman
   filter (``[v_x, v_y, b_x, b_y]``, updated by the ground-speed sensor when its sample is finite)
   as arrays over ``N`` (the filter's 4 x 4 products as stacked matrix products), with the
   ground-speed low-pass of the motion acceleration per vehicle; then the wheel-centre velocities.
4. **Slip** (eq. 2), floored at the tire's ``v_eps``.
5. **Vertical force**: eq. (19) (``vertical_method="arm"``) or eq. (17)-(18) (``"averaged"``, with
   a window of the last ``vertical_window`` finite deviations per vehicle), floored at 0.
6. **Lateral force** (eq. 20-23): the cornering-stiffness RLS as ``N`` scalars, a mask choosing
   the vehicles whose sample updates it (finite, ``|a_y| < 3 m/s^2``, enough slip-angle
   excitation), then ``F_y = C_alpha alpha``.

No Python loop over the vehicles runs per sample; the parameters (noise variances, gains,
bounds) are derived once from the vehicle, the sensors and the configuration (:func:`_parts`: the
parameter records :class:`~rvas_gym.estimation.kinematics.BodyVelocityParams` and
:class:`~rvas_gym.estimation.forces.CorneringStiffnessRLS`, the filters' noises).

**The C path.** At these sizes NumPy's cost is its per-call overhead, not arithmetic: about 80
calls a sample, 0.44 ms for ``N = 1`` and 0.50 ms for ``N = 16``. So the common sample runs in C
(:mod:`rvas_gym.estimation._estimator`, built with the package; ``compiled=`` chooses), on the same
state arrays, updated in place. The common sample is every vehicle's sample complete (encoders,
arms, IMU and commands finite, the gyro in range) and every ground-speed sample missing, accepted
or rejected by the gate (a relock due is not common), with no wheel odometry due; the configuration must be encoder angles, the
time-varying wheel filter, eq. (19) with or without the force balance, the lateral RLS and an ideal
motor (:meth:`BatchEstimator.compiled_unsupported`). Any other sample runs in NumPy, the
reference, which also starts each vehicle's filters. The decision is all or nothing per call: one
vehicle's dropout sends the whole sample to NumPy. The C statements follow the NumPy ones
expression for expression; only the summation order of the filters' matrix products differs
(OpenBLAS's against plain loops), so the two agree to rounding: worst 7e-13 of a field's scale on
the tests' drives. Measured with the training paused (the median of 3 alternating rounds of 800
samples, RVAS-v0 readings): 38.7 us for ``N = 1`` and 72.1 us for ``N = 16``, against NumPy's 435
and 499 us, and the scalar estimator this replaced, 268 us. Most of the 38.7 us is the Python around
the call (assembling the arrays, the estimate's dataclass).

Why C and not numba (``scripts/compiled_choice.py``, ``docs/estimator/compiled-choice.json``):
both were timed on the Taylor filter's update, against NumPy's 40-86 us. For one vehicle, C took
1.35-1.8 us and numba 2.2-2.6 us (its dispatcher); for sixteen, C 9.5-14.8 us and numba 14-18.7 us.
Numba also compiles each function on first call, 5.1 s for that one. Every fresh process would pay
that: each test worker, each SB3 env worker, each Ray trial. And numba would be a 50 MB dependency.
The package already builds a C extension held equal to a Python reference, the physics kernel, so
C adds no new kind of build. Numba's one advantage, a single source, is lost anyway: the NumPy
reference stays, for the samples C does not take and as the model a reader follows.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from types import SimpleNamespace

from rvas_gym.estimation import forces
from rvas_gym.estimation.config import ADAPTIVE_TAU, ENCODER_STALE, GYRO_RANGE, EstimatorConfig, ground_speed_stale
from rvas_gym.estimation.kalman import TaylorKalmanFilter
from rvas_gym.estimation.kinematics import ATTITUDE_TAU, ATTITUDE_TAU_AT_REST, BodyVelocityParams
from rvas_gym.models.motor import make_motor
from rvas_gym.models.tire import slip_angle, slip_ratio
from rvas_gym.sensors import BatchReading, SensorConfig, SensorReading, default_config
from rvas_gym.state import EstimatedState
from rvas_gym.vehicle import GRAVITY, DCMotorParams, IdealMotorParams, N_WHEELS, VehicleParams, get_vehicle

try:
    from rvas_gym.estimation import _estimator as _compiled
except ImportError:  # built without a C compiler: every sample runs in NumPy
    _compiled = None
else:
    _GROUND_SPEED = _compiled.READING.index("ground_speed")

__all__ = ["BatchReading", "BatchEstimate", "BatchEstimator"]

_ROW_FIELDS = tuple(f.name for f in dataclasses.fields(EstimatedState)
                    if f.name not in ("time", "cornering_stiffness", "low_slip", "skipped"))

@dataclass
class BatchEstimate(EstimatedState):
    """The estimates of ``N`` vehicles after one sample: every
    :class:`~rvas_gym.state.EstimatedState` field stacked over the vehicles (same names, units and
    signs): per-wheel fields ``(N, 6)``, ``rpy``, ``velocity``, ``acceleration`` and
    ``angular_velocity`` ``(N, 3)``, ``time`` and ``cornering_stiffness`` ``(N,)``, ``low_slip``
    ``(N,)`` bool, and ``skipped`` a dict of three ``(N,)`` int arrays (``"wheel"``, ``"arm"``,
    ``"imu"``: missing samples so far per vehicle). :meth:`row` gives one vehicle's
    :class:`EstimatedState`.
    """

    def __len__(self) -> int:
        return self.time.shape[0]

    @classmethod
    def stack(cls, states) -> "BatchEstimate":
        """``N`` :class:`EstimatedState` (vehicle ``i`` the ``i``-th) as one batch (copies)."""
        states = list(states)
        if not states:
            raise ValueError("BatchEstimate.stack needs at least one EstimatedState")
        return cls(time=np.array([float(e.time) for e in states]),
                   cornering_stiffness=np.array([float(e.cornering_stiffness) for e in states]),
                   low_slip=np.array([bool(e.low_slip) for e in states]),
                   skipped={k: np.array([int(e.skipped[k]) for e in states]) for k in states[0].skipped},
                   **{f: np.stack([np.asarray(getattr(e, f)) for e in states]) for f in _ROW_FIELDS})

    def rows(self) -> list[EstimatedState]:
        """Every vehicle's :meth:`row` at once: each field copied once for the batch, the rows views
        into the copies (cheaper than ``N`` calls of :meth:`row`, the same values)."""
        n = len(self)
        arrays = {f: np.array(getattr(self, f)) for f in _ROW_FIELDS}
        t, c, lo = self.time.tolist(), self.cornering_stiffness.tolist(), self.low_slip.tolist()
        sk = {k: v.tolist() for k, v in self.skipped.items()}
        return [EstimatedState(time=float(t[i]), cornering_stiffness=float(c[i]), low_slip=bool(lo[i]),
                               skipped={k: int(v[i]) for k, v in sk.items()},
                               **{k: v[i] for k, v in arrays.items()}) for i in range(n)]

    def row(self, i: int) -> EstimatedState:
        """Vehicle ``i``'s estimate as an :class:`EstimatedState` (copies; scalars as Python
        ``float``, ``bool`` and ``int``)."""
        arrays = {f: np.array(getattr(self, f)[i]) for f in _ROW_FIELDS}
        return EstimatedState(time=float(self.time[i]), cornering_stiffness=float(self.cornering_stiffness[i]),
                              low_slip=bool(self.low_slip[i]),
                              skipped={k: int(v[i]) for k, v in self.skipped.items()}, **arrays)


def _parts(vehicle, sensors, config) -> SimpleNamespace:
    """The estimator's parameters as its parts derive them from the vehicle, the sensors and the
    configuration: the wheel filter's process noise (``EstimatorConfig.process_noise``, or the
    configuration's default for its order) and measurement noise (an encoder's quantisation,
    ``lsb^2 / 12``, or with speed measurements a difference of two such angles over ``h``), the
    arm filters', the body-velocity filter's (the accelerometer's noise and bias walk, the
    ground-speed sensor's noise, the gate, the plausibility bound of three times the top speed, the
    staleness of :func:`~rvas_gym.estimation.config.ground_speed_stale`), the cornering-stiffness
    RLS's and eq. (18)'s static loads. Raises ``ValueError`` on a configuration that is not an
    :class:`EstimatorConfig` of the paper's method."""
    params = get_vehicle(vehicle)
    sc = sensors if sensors is not None else default_config(params)
    cfg = config if config is not None else EstimatorConfig()
    if not isinstance(cfg, EstimatorConfig):
        raise ValueError(f"config must be an EstimatorConfig, got {type(cfg).__name__}")
    if cfg.method != "paper":
        raise ValueError(f"this is the paper's estimator; method={cfg.method!r} is built by "
                         "make_estimator(vehicle, sensors, config)")
    if not isinstance(sc, SensorConfig):
        raise ValueError(f"sensors must be a SensorConfig, got {type(sc).__name__}")
    p, h = params, sc.period
    lsb = 2 * math.pi / sc.counts_per_rev
    q = cfg.process_noise if cfg.process_noise is not None else cfg.default_process_noise()
    r = lsb**2 / 12.0 if cfg.measurement == "angle" else 2 * lsb**2 / 12.0 / h**2
    adaptive = ADAPTIVE_TAU if cfg.adaptive_noise else None
    wheel_kf = TaylorKalmanFilter(cfg.kalman_order, h, q, r, channels=N_WHEELS, steady_state=cfg.steady_state,
                                  p0=1e2, adaptive_tau=adaptive)
    arm_lsb = 2 * math.pi / 2**sc.arm_bits
    arm_kf = TaylorKalmanFilter(3, h, cfg.arm_process_noise,
                                max(sc.arm_noise_rad * sc.noise_scale, 1e-6) ** 2 + arm_lsb**2 / 12.0,
                                channels=N_WHEELS, x0=np.stack([p.theta_static, np.zeros(6), np.zeros(6)], 1),
                                p0=1e-2, adaptive_tau=adaptive)
    body_velocity = BodyVelocityParams(h, sc.accel_noise * sc.noise_scale, sc.accel_bias_walk * sc.noise_scale,
                                       max(sc.ground_speed_noise * sc.noise_scale, 1e-3),
                                       gate=cfg.ground_speed_gate, relock=cfg.ground_speed_relock,
                                       # the plausibility bound belongs to the gate: inf turns both off
                                       max_speed=(3.0 * p.top_ground_speed
                                                  if math.isfinite(cfg.ground_speed_gate) else math.inf),
                                       stale=ground_speed_stale(sc), odometry_slip=cfg.odometry_slip)
    c0 = cfg.cornering_stiffness0 if cfg.cornering_stiffness0 is not None else 0.5 * p.tire.cornering_stiffness_n_rad
    return SimpleNamespace(params=p, sensors=sc, config=cfg, h=h, motor=make_motor(p.motor), wheel_kf=wheel_kf,
                           arm_kf=arm_kf, body_velocity=body_velocity,
                           rls=forces.CorneringStiffnessRLS(c0, p.m_total, cfg.rls_forgetting, length_scale=p.terrain_scale))


class BatchEstimator:
    """The six-part estimator for ``n`` vehicles at once (module docstring).

    :param n: number of vehicles, >= 1.
    :param vehicle: the vehicle model the estimator assumes (preset name or parameters), shared.
    :param sensors: the sensors' configuration, shared (default: the vehicle's kit).
    :param config: :class:`~rvas_gym.estimation.EstimatorConfig`, shared.

    :attr:`params`, :attr:`sensors`, :attr:`config`, :attr:`h` (the sample period) and
    :attr:`motor` (the motor model of eq. 16's torque) are the resolved arguments.
    """

    def __init__(self, n: int, vehicle: str | VehicleParams = "rvas", sensors: SensorConfig | None = None,
                 config: EstimatorConfig | None = None, compiled: bool | None = None):
        if compiled not in (None, True, False):
            raise ValueError(f"compiled must be None (the C path where it applies), True or False, got {compiled!r}")
        if isinstance(n, bool) or not (isinstance(n, (int, np.integer)) and n >= 1):
            raise ValueError(f"n must be a positive integer, got {n!r}")
        self.n = int(n)
        t = _parts(vehicle, sensors, config)  # the parts' parameters, derived once
        self.params, self.sensors, self.config, self.h, self.motor = t.params, t.sensors, t.config, t.h, t.motor
        self._dc = isinstance(self.params.motor, DCMotorParams)
        cfg, p, m = self.config, self.params, self.n * N_WHEELS
        self._lsb = 2 * math.pi / self.sensors.counts_per_rev
        self.wheel_kf = TaylorKalmanFilter(cfg.kalman_order, self.h, t.wheel_kf.q, t.wheel_kf.r, channels=m,
                                           steady_state=cfg.steady_state, p0=1e2,
                                           adaptive_tau=t.wheel_kf.adaptive_tau)
        self._arm_x0 = t.arm_kf.x.copy()          # (6, 3): static angle, at rest
        self._arm_p0 = t.arm_kf.P[0].copy()       # 1e-2 I
        self.arm_kf = TaylorKalmanFilter(3, self.h, t.arm_kf.q, t.arm_kf.r, channels=m,
                                         x0=np.tile(self._arm_x0, (self.n, 1)), p0=self._arm_p0,
                                         adaptive_tau=t.arm_kf.adaptive_tau)
        # attitude filter (kinematics.ATTITUDE_TAU)
        self._tau = ATTITUDE_TAU
        self._k_rest = self.h / (ATTITUDE_TAU_AT_REST + self.h)  # the complementary filter's k = h / (tau + h) at rest ...
        self._k_move = self.h / (self._tau + self.h)             # ... and driving
        # body-velocity filter (kinematics.BodyVelocityParams)
        bv = t.body_velocity
        self._bv_qv, self._bv_qb, self._bv_r = bv.q_v, bv.q_b, bv.r
        self._bv_P0 = bv.P0
        h = self.h
        self._bv_F0 = np.array([[1.0, 0.0, -h, 0.0], [0.0, 1.0, 0.0, -h], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
        self._bv_Q = np.diag([bv.q_v, bv.q_v, bv.q_b, bv.q_b])  # the process noise added to P's diagonal
        self._bv_gate, self._bv_relock, self._bv_stale = bv.gate, bv.relock, bv.stale
        self._bv_relock_slip, self._bv_relock_noise, self._bv_model_accel = bv.relock_slip, bv.relock_noise, bv.model_accel
        self._bv_vmax = bv.max_speed
        self._bv_odo_slip, self._bv_odo_floor = bv.odometry_slip, bv.odometry_floor
        # cornering-stiffness RLS (forces.CorneringStiffnessRLS)
        rls = t.rls
        self._rls_c0, self._rls_P0, self._rls_Pmax = rls.c0, rls.P0, rls.P0
        self._rls_lo, self._rls_hi = rls.bounds
        self._rls_m, self._rls_lam, self._rls_min = rls.m_total, rls.forgetting, rls.min_excitation
        self._rls_aylim = rls.A_Y_LIMIT
        self._rls_alim, self._rls_vmin, self._rls_min_yaw = rls.ALPHA_LIMIT, rls.v_min, rls.min_excitation_yaw
        # averaged vertical force, eq. (17)-(18) (forces.vertical_force_deviation): the static loads
        # and the static term of the deviation, computed once
        self._window = cfg.vertical_window
        self._fz_static = p.static_wheel_loads()
        self._dev_static = forces.vertical_force_arm(p, p.theta_static, np.zeros(6), np.zeros(6), np.zeros(6),
                                                     np.array([0.0, 0.0, GRAVITY]), np.zeros(6))
        self._fz0 = p.static_wheel_loads()
        self._piv = p.pivot_positions
        why = self.compiled_unsupported()
        if compiled and why:
            raise ValueError(f"compiled=True: {why}")
        self.compiled = compiled is not False and why is None
        """Whether :meth:`update` runs its common-case samples in C (:mod:`rvas_gym.estimation._estimator`)."""
        self._consts = self._compiled_constants() if self.compiled else None
        self.compiled_samples = 0
        """Vehicle-samples :meth:`update` computed in C (the others ran in NumPy)."""
        self._c_state = None  # the C path's state arrays (_compiled_state)
        self._rest_one = {False: np.zeros(1, bool), True: np.ones(1, bool)}
        self._allocate()
        self.reset()

    def compiled_unsupported(self) -> str | None:
        """Why this estimator's samples cannot run in C, or ``None`` where they can: the C path
        covers encoder-angle measurements, the time-varying wheel filter, eq. (19) (with or without
        the force balance), the lateral-acceleration RLS and an ideal motor; every other
        configuration runs in NumPy."""
        cfg = self.config
        if _compiled is None:
            return "the C extension rvas_gym.estimation._estimator is not built (a C compiler at install)"
        for ok, what in ((cfg.measurement == "angle", f"measurement={cfg.measurement!r}"),
                         (not cfg.steady_state, "steady_state=True"),
                         (cfg.vertical_method == "arm", f"vertical_method={cfg.vertical_method!r}"),
                         (cfg.cornering_method == "lateral", f"cornering_method={cfg.cornering_method!r}"),
                         (isinstance(self.params.motor, IdealMotorParams), "a DC motor"),
                         (cfg.kalman_order <= _compiled.MAX_ORDER, f"kalman_order={cfg.kalman_order}")):
            if not ok:
                return f"the C path does not cover {what}"
        return None

    def _compiled_constants(self) -> np.ndarray:
        """The constants of the C path, packed as :data:`_estimator.CONSTS` names them, then the
        pivots, the suspension's preload, stiffness, damping and static angles, the contact
        thresholds and the two filters' ``A`` and ``Q``."""
        p, cfg, w, a = self.params, self.config, self.wheel_kf, self.arm_kf
        mp = self.params.motor
        preload, _, _, i_p = forces.static_terms(p)
        vals = {"h": self.h, "lsb": self._lsb, "k_rest": self._k_rest, "k_move": self._k_move,
                "wheel_order": w.n, "wheel_r": w.r, "wheel_adapt": float(w.adaptive_tau is not None),
                "wheel_k": self.h / w.adaptive_tau if w.adaptive_tau else 0.0, "wheel_lo": w.adaptive_bounds[0],
                "wheel_hi": w.adaptive_bounds[1], "arm_r": a.r, "arm_adapt": float(a.adaptive_tau is not None),
                "arm_k": self.h / a.adaptive_tau if a.adaptive_tau else 0.0, "arm_lo": a.adaptive_bounds[0],
                "arm_hi": a.adaptive_bounds[1], "gyro_range": GYRO_RANGE, "accel_ok2": (0.5 * GRAVITY) ** 2,
                "g": GRAVITY, "bv_qv": self._bv_qv, "bv_qb": self._bv_qb, "bv_r": self._bv_r, "bv_gate": self._bv_gate,
                "bv_vmax": self._bv_vmax, "bv_stale": self._bv_stale, "odometry": float(cfg.odometry), "R": p.R,
                "J_w": p.J_w, "l_arm": p.l_arm, "small_lever": 0.05 * p.l_arm, "m_e": p.m_w + 0.5 * p.m_arm, "I_p": i_p,
                "m_total": p.m_total, "v_eps": p.tire.v_eps_m_s, "omega_eps": p.tire.omega_eps_rad_s,
                "rolling_resistance": cfg.rolling_resistance, "max_torque": mp.max_torque_nm,
                "max_power": mp.max_power_w, "max_speed": mp.max_speed_rad_s, "fade_width": 0.05 * mp.max_speed_rad_s,
                "drive_reaction_arm": float(p.drive_reaction == "arm"), "force_balance": float(cfg.force_balance),
                "rls_lo": self._rls_lo, "rls_hi": self._rls_hi, "rls_lam": self._rls_lam, "rls_min": self._rls_min,
                "rls_P_max": self._rls_Pmax, "rls_ay_limit": self._rls_aylim, "rls_m": self._rls_m,
                "bv_relock": self._bv_relock}
        if set(vals) != set(_compiled.CONSTS):
            raise RuntimeError(f"the C extension's constants differ from the estimator's: "
                               f"{sorted(set(vals) ^ set(_compiled.CONSTS))} (rebuild it: pip install -e .)")
        per_wheel = [np.asarray(self._piv, float).reshape(-1), np.asarray(preload, float),
                     np.broadcast_to(np.asarray(p.k_s, float), (N_WHEELS,)), np.broadcast_to(np.asarray(p.c_d, float), (N_WHEELS,)),
                     np.asarray(p.theta_static, float), self.config.contact_load * np.asarray(self._fz_static, float)]
        mo = _compiled.MAX_ORDER
        mats = []
        for m_ in (w.A, w.Q):
            buf = np.zeros(mo * mo)
            buf[:m_.size] = m_.reshape(-1)
            mats.append(buf)
        mats += [a.A.reshape(-1), a.Q.reshape(-1)]
        c = np.concatenate([[float(vals[k]) for k in _compiled.CONSTS], *per_wheel, *mats])
        if c.shape != (_compiled.N_CONSTS,):
            raise RuntimeError(f"the C extension expects {_compiled.N_CONSTS} constants, the estimator packs "
                               f"{c.shape[0]} (rebuild it: pip install -e .)")
        return c

    # ------------------------------------------------------------------ state
    def _allocate(self) -> None:
        n = self.n
        self._started = np.zeros(n, bool)
        self._last_counts = np.full((n, N_WHEELS), np.nan)   # speed mode: NaN = no count yet
        self._enc_age = np.zeros((n, N_WHEELS), dtype=np.int64)  # samples since each encoder last read
        self._rpy = np.zeros((n, 3))
        self._bv_x = np.zeros((n, 4))
        self._bv_P = np.broadcast_to(self._bv_P0, (n, 4, 4)).copy()
        self._bv_F = np.broadcast_to(self._bv_F0, (n, 4, 4)).copy()  # the transition; its yaw terms set per sample
        self.body_velocity_skipped = np.zeros(n, int)
        self.ground_speed_rejected = np.zeros(n, int)   # samples the innovation gate rejected
        self.odometry_updates = np.zeros(n, int)        # samples corrected by wheel odometry instead
        self.ground_speed_relocks = np.zeros(n, int)
        self._bv_reject_run = np.zeros(n, int)
        self.ground_speed_relocks_refused = np.zeros(n, int)  # relocks the wheels or the IMU did not confirm
        self._bv_imu_v = np.zeros((n, 2))               # the accelerometer's integral over the rejection run
        self._bv_run_z0 = np.full((n, 2), np.nan)       # the rejection run's first sample ...
        self._bv_run_imu0 = np.zeros((n, 2))            # ... the IMU integral then ...
        self._bv_run_time = np.zeros(n, int)            # ... and the IMU samples since
        self._accel_last = np.tile([0.0, 0.0, GRAVITY], (n, 1))  # a missing IMU axis holds its last sample
        self._gyro_last = np.zeros((n, 3))
        self._bv_since = np.zeros(n, int)               # samples since the last accepted ground speed
        self._gs_t = np.full(n, np.nan)                      # time of the last finite ground speed (NaN: none)
        self._gs_v = np.full((n, 2), np.nan)
        self._a_motion = np.zeros((n, 2))
        self._rls_c = np.full(n, self._rls_c0)
        self._rls_P = np.full(n, self._rls_P0)
        self.low_slip = np.ones(n, bool)
        self.rls_updates = np.zeros(n, int)
        self._yaw_rate_prev = np.full(n, np.nan)
        self._yaw_acc = np.zeros(n)
        self._buf = np.zeros((n, self._window, N_WHEELS))    # right-aligned: newest at the end, zeros before the oldest
        self._buf_count = np.zeros(n, int)
        self._torque_prev = np.zeros((n, N_WHEELS))
        self._fz_prev = np.tile(self._fz0, (n, 1))
        self.imu_skipped = np.zeros(n, int)
        self._gs_accepted = np.full((n, 2), np.nan)
        self._gs_pending = None
        self._no_odometry = np.full((n, 2), np.nan)
        self._no_odometry.flags.writeable = False
        self.odometry_applied = self._no_odometry
        """Per vehicle, ``(v_x, its deviation)`` of the wheel odometry that corrected the body
        velocity at the last sample in place of a stale ground speed, NaN where none did, ``(N, 2)``
        (read-only)."""

    @property
    def cornering_stiffness(self) -> np.ndarray:
        """Per vehicle, the RLS's cornering stiffness now, N/rad (eq. 20), ``(N,)`` (a copy)."""
        return self._rls_c.copy()

    @property
    def body_velocity_state(self) -> np.ndarray:
        """Per vehicle, the body-velocity filter's state ``[v_x, v_y, b_x, b_y]`` (m/s, and the
        accelerometer's biases, m/s^2), ``(N, 4)`` (a copy)."""
        return self._bv_x.copy()

    @property
    def static_loads(self) -> np.ndarray:
        """The wheels' static loads of eq. (18), N, ``(6,)``: the contact test's reference (a wheel
        below ``contact_load`` of it is off the ground)."""
        return self._fz_static.copy()

    @property
    def ground_speed_accepted(self) -> np.ndarray:
        """Per vehicle, the ground-speed sample of the last update that the innovation gate let
        through, NaN where there was none or the gate rejected it, ``(N, 2)``: what a second
        filter fed by the same sensor (:class:`~rvas_gym.estimation.ukf.BatchUKF`) takes."""
        if self._gs_pending is not None:  # a C sample: rejected where its counter moved
            z, before = self._gs_pending
            ok = np.isfinite(z).all(axis=1) & (self.ground_speed_rejected == before)
            self._gs_accepted = np.where(ok[:, None], z, np.nan)
            self._gs_pending = None
        return self._gs_accepted

    def reset(self, mask=None) -> None:
        """Forget everything (a new episode) for every vehicle (``mask=None``) or only for those
        where the boolean ``mask`` (shape ``(N,)``) is true, or whose indices it lists; the others
        carry on untouched. A reset vehicle is then exactly a fresh estimator's: its wheel
        filter restarts at its next sample's measured angle."""
        if mask is None:
            sel = np.ones(self.n, bool)
        else:
            a = np.asarray(mask)
            if a.dtype == bool:
                if a.shape != (self.n,):
                    raise ValueError(f"reset mask must have shape ({self.n},), got {a.shape}")
                sel = a.copy()
            else:
                sel = np.zeros(self.n, bool)
                sel[a.astype(int).reshape(-1)] = True
        if not sel.any():
            return
        self._c_state = None
        rows = np.repeat(sel, N_WHEELS)
        self._reset_kf_rows(self.wheel_kf, rows, 0.0, 1e2 * np.eye(self.config.kalman_order))
        self._reset_kf_rows(self.arm_kf, rows, np.tile(self._arm_x0, (self.n, 1))[rows], self._arm_p0)
        self._started[sel] = False
        self._last_counts[sel] = np.nan
        self._enc_age[sel] = 0
        self._rpy[sel] = 0.0
        self._bv_x[sel] = 0.0
        self._bv_P[sel] = self._bv_P0
        self.body_velocity_skipped[sel] = 0
        self.ground_speed_rejected[sel] = 0
        self.odometry_updates[sel] = 0
        self.ground_speed_relocks[sel] = 0
        self._bv_reject_run[sel] = 0
        self.ground_speed_relocks_refused[sel] = 0
        self._bv_imu_v[sel] = 0.0
        self._bv_run_z0[sel] = np.nan
        self._bv_run_imu0[sel] = 0.0
        self._bv_run_time[sel] = 0
        self._accel_last[sel] = (0.0, 0.0, GRAVITY)
        self._gyro_last = np.where(sel[:, None], 0.0, self._gyro_last)  # fresh: an estimate's angular_velocity may be it
        self._bv_since[sel] = 0
        self._gs_t[sel] = np.nan
        self._gs_v[sel] = np.nan
        self._a_motion[sel] = 0.0
        self._rls_c[sel] = self._rls_c0
        self._rls_P[sel] = self._rls_P0
        self.low_slip[sel] = True
        self.rls_updates[sel] = 0
        self._yaw_rate_prev[sel] = np.nan
        self._yaw_acc[sel] = 0.0
        self._buf[sel] = 0.0
        self._buf_count[sel] = 0
        # fresh arrays: the previous estimate's motor_torque and vertical_force are these
        self._torque_prev = np.where(sel[:, None], 0.0, self._torque_prev)
        self._fz_prev = np.where(sel[:, None], self._fz0, self._fz_prev)
        self.imu_skipped[sel] = 0
        accepted = self.ground_speed_accepted.copy()
        accepted[sel] = np.nan
        self._gs_accepted = accepted
        self.odometry_applied = self._no_odometry if sel.all() else np.where(sel[:, None], np.nan, self.odometry_applied)

    _ROW_STATE = ("_started", "_last_counts", "_enc_age", "_rpy", "_bv_x", "_bv_P", "_bv_F", "body_velocity_skipped",
                  "ground_speed_rejected", "odometry_updates", "ground_speed_relocks", "_bv_reject_run", "_bv_since",
                  "ground_speed_relocks_refused", "_bv_imu_v", "_bv_run_z0", "_bv_run_imu0", "_bv_run_time",
                  "_accel_last", "_gyro_last",
                  "_gs_t", "_gs_v", "_a_motion", "_rls_c", "_rls_P", "low_slip", "rls_updates", "_yaw_rate_prev",
                  "_yaw_acc", "_buf", "_buf_count",
                  "_torque_prev", "_fz_prev", "imu_skipped")
    """The per-vehicle state arrays (leading axis N) besides the two filters' channels."""

    def copy_row(self, i: int, src: "BatchEstimator", j: int = 0) -> None:
        """Make vehicle ``i``'s estimator state that of ``src``'s vehicle ``j`` (same vehicle,
        sensors and configuration): how a vector environment hands over the state a sub-environment's
        reset warmed up in an estimator of its own, without touching the other vehicles."""
        if not (0 <= i < self.n and 0 <= j < src.n):
            raise ValueError(f"rows {i} (of {self.n}) and {j} (of {src.n}) must exist")
        if (src.params, src.sensors, src.config) != (self.params, self.sensors, self.config):
            raise ValueError("copy_row needs estimators of the same vehicle, sensors and configuration")
        accepted, src_accepted = self.ground_speed_accepted.copy(), src.ground_speed_accepted  # resolved first
        self._c_state = None
        for name in self._ROW_STATE:
            dst = getattr(self, name).copy()  # fresh arrays: estimates handed out keep their values
            dst[i] = getattr(src, name)[j]
            setattr(self, name, dst)
        accepted[i] = src_accepted[j]  # the last sample's, as src saw it
        self._gs_accepted = accepted
        odo = np.array(self.odometry_applied)
        odo[i] = src.odometry_applied[j]
        self.odometry_applied = odo
        rows, src_rows = slice(N_WHEELS * i, N_WHEELS * (i + 1)), slice(N_WHEELS * j, N_WHEELS * (j + 1))
        for kf, skf in ((self.wheel_kf, src.wheel_kf), (self.arm_kf, src.arm_kf)):
            x, P = kf.x.copy(), kf.P.copy()
            x[rows], P[rows] = skf.x[src_rows], skf.P[src_rows]
            kf.x, kf.P = x, P
            kf.skipped[rows] = skf.skipped[src_rows]
            kf.nis[rows] = skf.nis[src_rows]
            for name in ("noise_scale", "nis_mean"):
                a = getattr(kf, name).copy()
                a[rows] = getattr(skf, name)[src_rows]
                setattr(kf, name, a)

    @staticmethod
    def _reset_kf_rows(kf: TaylorKalmanFilter, rows: np.ndarray, x0, p0: np.ndarray) -> None:
        """:meth:`TaylorKalmanFilter.reset` for the channels ``rows`` only (fresh arrays, so views
        handed out in earlier estimates keep their values)."""
        x = kf.x.copy()
        x[rows] = x0
        P = kf.P.copy()
        P[rows] = kf.P_ss if kf.steady_state else p0
        kf.x, kf.P = x, P
        kf.skipped[rows] = 0
        kf.nis[rows] = np.nan
        kf.noise_scale = np.where(rows, 1.0, kf.noise_scale)
        kf.nis_mean = np.where(rows, 1.0, kf.nis_mean)

    # ------------------------------------------------------------------ one sample
    def update(self, readings: BatchReading, at_rest: np.ndarray | bool = False) -> BatchEstimate:
        """Process one sample of every vehicle; returns the estimates after it.

        :param readings: a :class:`BatchReading` of ``N`` vehicles (:meth:`BatchReading.stack`).
        :param at_rest: per vehicle (shape ``(N,)``) or for all: the vehicle is known to stand still,
            so its attitude filter trusts the accelerometer's tilt with a 0.1 s time constant
            instead of 5 s.

        The steps and their order: wheel and arm states, IMU,
        attitude, body velocity, wheel kinematics, longitudinal force (with the previous sample's
        torque and vertical force), motor torque, slip, vertical force, lateral force.
        """
        if not isinstance(readings, BatchReading):
            raise ValueError(f"readings must be a BatchReading, got {type(readings).__name__}")
        if len(readings) != self.n:
            raise ValueError(f"readings hold {len(readings)} vehicles, the estimator {self.n}")
        if isinstance(at_rest, (bool, np.bool_)):
            rest = bool(at_rest)
        else:
            rest = np.asarray(at_rest, bool)
            if rest.shape not in ((), (self.n,)):
                raise ValueError(f"at_rest must be a bool or have shape ({self.n},), got {rest.shape}")
            rest = bool(rest) if rest.ndim == 0 else rest
        if self.compiled and self._started.all():
            out = self._run_compiled(tuple(np.ascontiguousarray(getattr(readings, f)) for f in _compiled.READING),
                                     np.full(self.n, rest) if isinstance(rest, bool) else np.ascontiguousarray(rest),
                                     readings.ground_speed)
            if out is not None:
                return self._compiled_estimate(readings.time.copy(), out)
        return self._update_numpy(readings, rest)

    def _update_numpy(self, readings: BatchReading, rest) -> BatchEstimate:
        """:meth:`update`'s steps in NumPy (the reference; every sample the C path does not take)."""
        self._c_state = None  # the steps rebind the state arrays and hand out views of some
        wheel_angle, wheel_rate, wheel_acc = self._wheel_state(readings)
        arm, arm_rate, arm_acc = self._arm_state(readings)
        gyro, gyro_f, accel = self._imu(readings)
        gs = self._gate_ground_speed(readings.ground_speed, lambda: self._wheel_odometry(wheel_rate, gyro_f, arm, arm_rate))
        self._gs_accepted, self._gs_pending = np.array(gs), None
        odo = self._odometry(gs, wheel_rate, gyro_f, arm, arm_rate)
        rpy = self._attitude(readings, gs, odo, gyro_f, accel, rest)
        accel_f, a_body, v = self._body_velocity(gs, odo, gyro_f, accel, rpy)
        omega, omega_dot, v_tx, v_ty = self._wheel_kinematics(wheel_rate, wheel_acc, gyro_f, arm, arm_rate, arm_acc, v)
        f_x = self._longitudinal_force(omega, omega_dot)
        torque = self._motor_torque(readings, wheel_rate)
        lam, alpha = self._slip(omega, v_tx, v_ty)
        f_z = self._vertical_force(arm, arm_rate, arm_acc, f_x, accel_f, torque)
        c_alpha, f_y, alpha = self._lateral_force(a_body, alpha, accel_f, f_x, gyro, gyro_f, arm, v, v_tx, v_ty)
        contact, lam, alpha, f_y = forces.wheel_contact(f_z, self._fz_static, self.config.contact_load, lam, alpha, f_y)
        n = self.n
        return BatchEstimate(
            time=readings.time.copy(),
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
            cornering_stiffness=c_alpha,
            low_slip=self.low_slip.copy(),
            skipped={"wheel": self.wheel_kf.skipped.reshape(n, N_WHEELS).sum(axis=1),
                     "arm": self.arm_kf.skipped.reshape(n, N_WHEELS).sum(axis=1),
                     "imu": self.imu_skipped.copy()},
            contact=contact,
        )

    def update_one(self, reading: SensorReading, at_rest: bool = False) -> EstimatedState:
        """:meth:`update` for a batch of one vehicle (``n == 1``) on one :class:`SensorReading`,
        returning its :class:`EstimatedState` (:meth:`Estimator.update <rvas_gym.estimation.pipeline.Estimator.update>`): how the single
        environment runs the estimator (one implementation for one vehicle and for ``N``)."""
        if self.n != 1:
            raise ValueError(f"update_one is for an estimator of one vehicle, this one has {self.n}")
        if not isinstance(reading, SensorReading):
            raise ValueError(f"reading must be a SensorReading, got {type(reading).__name__}")
        if self.compiled and self._started[0]:
            c_reading = (np.array([float(reading.time)]),
                         *(np.ascontiguousarray(getattr(reading, f), float)[None] for f in _compiled.READING[1:]))
            out = self._run_compiled(c_reading, self._rest_one[bool(at_rest)],
                                     c_reading[_GROUND_SPEED])
            if out is not None:  # every array fresh: the row is views of them
                wheel, vec3, c_alpha, contact = out
                return EstimatedState(time=float(reading.time), cornering_stiffness=float(c_alpha[0]),
                                      low_slip=bool(self.low_slip[0]), contact=contact[0],
                                      skipped={"wheel": int(self.wheel_kf.skipped.sum()),
                                               "arm": int(self.arm_kf.skipped.sum()), "imu": int(self.imu_skipped[0])},
                                      **dict(zip(_compiled.WHEEL_FIELDS, wheel[:, 0])),
                                      **dict(zip(_compiled.VEC3_FIELDS, vec3[:, 0])))
        r = BatchReading(np.array([float(reading.time)]),
                         *(np.asarray(getattr(reading, f), float)[None] for f in SensorReading.FIELDS))
        return self._update_numpy(r, bool(at_rest)).row(0)  # row copies: NumPy's arrays may be views of the state

    _C_STATE = {"wheel_x": ("wheel_kf", "x"), "wheel_P": ("wheel_kf", "P"), "wheel_scale": ("wheel_kf", "noise_scale"),
                "wheel_nis_mean": ("wheel_kf", "nis_mean"), "wheel_nis": ("wheel_kf", "nis"), "arm_x": ("arm_kf", "x"),
                "arm_P": ("arm_kf", "P"), "arm_scale": ("arm_kf", "noise_scale"), "arm_nis_mean": ("arm_kf", "nis_mean"),
                "arm_nis": ("arm_kf", "nis"), "enc_age": (None, "_enc_age"), "rpy": (None, "_rpy"),
                "bv_x": (None, "_bv_x"), "bv_P": (None, "_bv_P"), "bv_imu_v": (None, "_bv_imu_v"),
                "bv_run_time": (None, "_bv_run_time"), "bv_reject_run": (None, "_bv_reject_run"),
                "bv_since": (None, "_bv_since"), "accel_last": (None, "_accel_last"), "gyro_last": (None, "_gyro_last"),
                "gs_t": (None, "_gs_t"), "gs_v": (None, "_gs_v"), "a_motion": (None, "_a_motion"),
                "rls_c": (None, "_rls_c"), "rls_P": (None, "_rls_P"), "low_slip": (None, "low_slip"),
                "rls_updates": (None, "rls_updates"), "torque_prev": (None, "_torque_prev"),
                "fz_prev": (None, "_fz_prev"), "gs_rejected": (None, "ground_speed_rejected"),
                "bv_run_z0": (None, "_bv_run_z0"), "bv_run_imu0": (None, "_bv_run_imu0")}
    """The state arrays the C path updates in place, by the names of ``_estimator.STATE``."""

    def _compiled_state(self) -> tuple:
        """The C path's state arrays in ``_estimator.STATE``'s order. After the NumPy steps, a reset
        or a :meth:`copy_row` (which rebind them, and after which an estimate handed out may hold
        views of some: the wheel angles of the filter's ``x``, the held gyro sample, the torque, the
        loads), they are first replaced by copies of their own; then the same arrays serve each C
        sample until the next of those."""
        if self._c_state is None:
            for owner, name in self._C_STATE.values():
                o = self if owner is None else getattr(self, owner)
                setattr(o, name, np.array(getattr(o, name), order="C"))
            self._c_state = tuple(getattr(self if o is None else getattr(self, o), a)
                                  for o, a in (self._C_STATE[k] for k in _compiled.STATE))
        return self._c_state

    def _run_compiled(self, reading: tuple, rest: np.ndarray, ground_speed: np.ndarray) -> tuple | None:
        """One sample in C (:mod:`rvas_gym.estimation._estimator`): the fresh output arrays
        ``(wheel, vec3, c_alpha, contact)``, or ``None``, with nothing changed, where a vehicle's
        sample is not of the common case the C code covers (a missing or out-of-range reading, a
        ground-speed relock due, wheel odometry due): the NumPy steps then run it."""
        n = self.n
        out = (np.empty((len(_compiled.WHEEL_FIELDS), n, N_WHEELS)), np.empty((len(_compiled.VEC3_FIELDS), n, 3)),
               np.empty(n), np.empty((n, N_WHEELS), bool))
        state = self._compiled_state()
        before = self.ground_speed_rejected.copy()
        if not _compiled.update(state, reading, out, self._consts, rest):
            return None
        self._gs_pending = (np.array(ground_speed), before)  # ground_speed_accepted, when asked
        self.odometry_applied = self._no_odometry  # a C sample has none due
        self.compiled_samples += n
        return out

    def _compiled_estimate(self, time: np.ndarray, out: tuple) -> BatchEstimate:
        """The :class:`BatchEstimate` of :meth:`_run_compiled`'s arrays."""
        wheel, vec3, c_alpha, contact = out
        n = self.n
        return BatchEstimate(
            time=time, cornering_stiffness=c_alpha, low_slip=self.low_slip.copy(), contact=contact,
            skipped={"wheel": self.wheel_kf.skipped.reshape(n, N_WHEELS).sum(axis=1),
                     "arm": self.arm_kf.skipped.reshape(n, N_WHEELS).sum(axis=1),
                     "imu": self.imu_skipped.copy()},
            **dict(zip(_compiled.WHEEL_FIELDS, wheel)), **dict(zip(_compiled.VEC3_FIELDS, vec3)))

    def _wheel_state(self, r: BatchReading):
        """Part 1, eq. (14)-(15), for every wheel of every vehicle: the wheel joint's angle, rate and
        acceleration, each ``(N, 6)``. A vehicle's first sample
        after a reset starts its rows at the measured angle (0 where it is missing, and 0 with
        speed measurements)."""
        n, kf = self.n, self.wheel_kf
        angle = r.encoder_counts * self._lsb
        self._enc_age = np.where(np.isfinite(angle), 0, self._enc_age + 1)
        if not self._started.all():
            new = ~self._started
            x0 = np.zeros((n, N_WHEELS, self.config.kalman_order))
            if self.config.measurement == "angle":
                x0[:, :, 0] = np.where(np.isfinite(angle), angle, 0.0)
            rows = np.repeat(new, N_WHEELS)
            self._reset_kf_rows(kf, rows, x0.reshape(n * N_WHEELS, -1)[rows], 1e2 * np.eye(self.config.kalman_order))
            self._started[:] = True
        if self.config.measurement == "angle":
            x = kf.update(angle.reshape(-1)).reshape(n, N_WHEELS, -1)
            return x[:, :, 0], x[:, :, 1], x[:, :, 2]
        # speed from successive counts; a wheel with no finite count yet (NaN) gives NaN
        fin = np.isfinite(angle)
        y = (angle - self._last_counts) / self.h
        self._last_counts = np.where(fin, angle, self._last_counts)
        x = kf.update(y.reshape(-1)).reshape(n, N_WHEELS, -1)
        return np.where(fin, angle, np.nan), x[:, :, 0], x[:, :, 1]

    def _arm_state(self, r: BatchReading):
        """Arm angle, rate and acceleration, ``(N, 6)`` each, from the third-order filter of
        eq. (14)-(15) on the arm angle."""
        a = self.arm_kf.update(r.arm_angle.reshape(-1)).reshape(self.n, N_WHEELS, 3)
        return a[:, :, 0], a[:, :, 1], a[:, :, 2]

    def _imu(self, r: BatchReading):
        """The raw gyro, the gyro with each missing axis holding its last sample (eq. 3's body
        rates) and the raw accelerometer, ``(N, 3)`` each; the
        accelerometer with its missing axes held is kept for :meth:`_body_velocity`. A vehicle's
        sample with any missing axis (a gyro axis beyond :data:`~rvas_gym.estimation.config.GYRO_RANGE`
        included) counts in :attr:`imu_skipped`. (Keeps the per-vehicle flags
        ``_gyro_ok``, ``_accel_ok`` and ``_imu_ok`` of this sample for the later steps.)"""
        gyro, accel = r.gyro, r.accel
        gfin, afin = np.abs(gyro) <= GYRO_RANGE, np.isfinite(accel)
        if not gfin.all():
            gyro = np.where(gfin, gyro, np.nan)  # beyond the range: no reading
        self._gyro_ok = g_ok = gfin.all(axis=1)
        self._accel_ok = a_ok = afin.all(axis=1)
        self._imu_ok = ok = g_ok & a_ok
        self._imu_all = bool(ok.all())
        if self._imu_all:
            self._gyro_last, self._accel_last = gyro.copy(), accel.copy()
            return gyro, self._gyro_last, accel  # a copy: the estimate's angular_velocity
        self.imu_skipped += ~ok
        self._gyro_last = np.where(gfin, gyro, self._gyro_last)
        self._accel_last = np.where(afin, accel, self._accel_last)
        return gyro, self._gyro_last.copy(), accel

    def _wheel_odometry(self, wheel_rate, gyro_f, arm, arm_rate):
        """The wheels' say on the body speed, ``(v_x, |R omega|)``, ``(N,)`` each: per vehicle, the
        median over the wheels that read (each encoder heard from within
        :data:`~rvas_gym.estimation.config.ENCODER_STALE` samples) of each one's rolling speed
        ``R omega`` less the body rotation's part of its centre velocity (eq. 3), and the median
        rolling speed (the scale of the odometry's slip-bound deviation); NaN where no wheel reads."""
        rolling = self.params.R * (wheel_rate + gyro_f[:, 1:2] + arm_rate)
        oz = -self.params.l_arm * np.sin(arm)
        piv = self._piv
        rot_x = gyro_f[:, 1:2] * (piv[:, 2] + oz) - gyro_f[:, 2:3] * piv[:, 1] + arm_rate * oz
        fresh = self._enc_age <= ENCODER_STALE
        if fresh.all():
            return np.median(rolling - rot_x, axis=1), np.abs(np.median(np.abs(rolling), axis=1))
        # the wheels whose encoders read; none: NaN, no say
        v = np.full(self.n, np.nan)
        roll = np.full(self.n, np.nan)
        for i in np.nonzero(fresh.any(axis=1))[0]:
            f = fresh[i]
            v[i] = np.median((rolling[i] - rot_x[i])[f])
            roll[i] = np.median(np.abs(rolling[i][f]))
        return v, np.abs(roll)

    def _confirms_relock(self, z, wheels, due) -> np.ndarray:
        """Per vehicle, whether the wheels and the IMU agree with the sample ``z`` (the relock's
        test, :class:`~rvas_gym.estimation.kinematics.BodyVelocityParams`)."""
        with np.errstate(invalid="ignore"):
            drift = (z - self._bv_run_z0) - (self._bv_imu_v - self._bv_run_imu0)
            imu_ok = np.hypot(drift[:, 0], drift[:, 1]) <= self._bv_relock_noise + self._bv_model_accel * self._bv_run_time * self.h
        if not (imu_ok & due).any():
            return imu_ok & due
        v_odo, rolling = wheels()
        with np.errstate(invalid="ignore"):
            wheel_ok = ~np.isfinite(v_odo) | (np.abs(z[:, 0] - v_odo) <= self._bv_odo_floor + self._bv_relock_slip * np.maximum(
                rolling, np.abs(z[:, 0])))
        return wheel_ok & imu_ok

    def _gate_ground_speed(self, z, wheels):
        """The ground-speed samples, ``(N, 2)``, with NaN where the innovation gate rejects one
        (:class:`~rvas_gym.estimation.kinematics.BodyVelocityParams`' gate; ``wheels`` a
        function giving :meth:`_wheel_odometry`, called only when a relock is due)."""
        fin = np.isfinite(z).all(axis=1)
        if not fin.any():
            self._bv_since += 1
            return z
        wild = fin & (np.abs(z) > self._bv_vmax).any(axis=1)  # rejected always, never relocked on
        if wild.any():
            self.ground_speed_rejected += wild
            z = np.where(wild[:, None], np.nan, z)
            fin = fin & ~wild
        P, x = self._bv_P, self._bv_x
        rq = self._bv_r + self._bv_qv
        s00, s01, s11 = P[:, 0, 0] + rq, P[:, 0, 1], P[:, 1, 1] + rq
        n0, n1 = z[:, 0] - x[:, 0], z[:, 1] - x[:, 1]
        with np.errstate(invalid="ignore"):
            nis = (s11 * n0 * n0 - 2 * s01 * n0 * n1 + s00 * n1 * n1) / (s00 * s11 - s01 * s01)
            over = fin & (nis > self._bv_gate)
        start = over & (self._bv_reject_run == 0)
        if start.any():
            self._bv_run_z0 = np.where(start[:, None], z, self._bv_run_z0)
            self._bv_run_imu0 = np.where(start[:, None], self._bv_imu_v, self._bv_run_imu0)
            self._bv_run_time = np.where(start, 0, self._bv_run_time)
        due = over & (self._bv_reject_run >= self._bv_relock)
        reject = over & ~due
        if due.any():
            refused = due & ~self._confirms_relock(z, wheels, due)
            self.ground_speed_relocks_refused += refused
            reject = reject | refused
        accept = fin & ~reject
        relock = over & ~reject
        if relock.any():  # a relock: forget the velocity (and the motion term's last sample)
            self._gs_t = np.where(relock, np.nan, self._gs_t)
            P = P.copy()
            P[relock, :2, :] = 0.0
            P[relock, :, :2] = 0.0
            P[relock, 0, 0] = P[relock, 1, 1] = 1.0
            self._bv_P = P
            self.ground_speed_relocks += relock
        self._bv_reject_run = np.where(reject, self._bv_reject_run + 1, np.where(accept, 0, self._bv_reject_run))
        self._bv_since = np.where(accept, 0, self._bv_since + 1)
        if not reject.any():
            return z
        self.ground_speed_rejected += reject
        return np.where(reject[:, None], np.nan, z)

    def _odometry(self, z, wheel_rate, gyro_f, arm, arm_rate):
        """``None``, or ``(mask, v_x, |R omega|)`` over the vehicles whose ground speed is stale
        (the values are NaN outside the mask)."""
        if not self.config.odometry:
            return None
        odo = (self._bv_since > self._bv_stale) & ~np.isfinite(z).all(axis=1)
        if not odo.any():
            return None
        v, rolling = self._wheel_odometry(wheel_rate, gyro_f, arm, arm_rate)
        odo &= np.isfinite(v)
        if not odo.any():
            return None
        return odo, np.where(odo, v, np.nan), rolling

    def _motion_acceleration(self, r: BatchReading, gs, odo, gyro_f):
        """The body's own acceleration, ``(N, 2)`` horizontal part (its vertical part is 0): the
        ground-speed differences low-passed with ``k = min(span / 0.3 s, 1)`` over the span since a
        vehicle's last finite ground-speed sample (none before its first, nor for a zero span),
        plus the rotating-frame terms of the previous body velocity (not an equation of the paper,
        which takes roll and pitch as measured): so the attitude filter does not read acceleration
        as tilt. While the odometry corrects the velocity its ``(v_x, 0)`` stands for the ground
        speed."""
        t = r.time
        if odo is not None:
            gs = np.where(odo[0][:, None], np.stack([odo[1], np.zeros(self.n)], axis=1), gs)
        ok = np.isfinite(gs).all(axis=1)
        if ok.any():
            span = t - self._gs_t                  # NaN before a vehicle's first finite sample
            upd = ok & (span > 0)
            if upd.any():
                s = np.where(upd, span, 1.0)
                d = (gs - self._gs_v) / s[:, None]
                k = np.minimum(s / 0.3, 1.0)[:, None]
                am = self._a_motion
                self._a_motion = np.where(upd[:, None], am + k * (d - am), am)
            self._gs_t = np.where(ok, t, self._gs_t)
            self._gs_v = np.where(ok[:, None], gs, self._gs_v)
        vx, vy = self._bv_x[:, 0], self._bv_x[:, 1]
        gz = gyro_f[:, 2]
        return self._a_motion[:, 0] + -gz * vy, self._a_motion[:, 1] + gz * vx

    def _attitude(self, r: BatchReading, gs, odo, gyro, accel, rest) -> np.ndarray:
        """Roll, pitch and yaw, ``(N, 3)``, by the complementary filter
        (:data:`~rvas_gym.estimation.kinematics.ATTITUDE_TAU`): the gyro's Euler rates (ZYX) integrated (a missing axis holding its
        last sample, ``gyro`` as :meth:`_imu` fills it); then, where the accelerometer minus the motion acceleration is finite
        and longer than g/2, a pull toward its tilt with ``k = h / (tau + h)``, ``tau`` 0.1 s for
        vehicles at rest and 5 s otherwise."""
        h = self.h
        amx, amy = self._motion_acceleration(r, gs, odo, gyro)
        ax, ay, az = accel[:, 0] - amx, accel[:, 1] - amy, accel[:, 2]  # the vertical motion term is 0
        rpy = self._rpy
        rr, p, y = rpy[:, 0], rpy[:, 1], rpy[:, 2]
        gx, gy, gz = gyro[:, 0], gyro[:, 1], gyro[:, 2]
        sin, cos = np.sin(rpy[:, :2]), np.cos(rpy[:, :2])
        sr, cr, cp = sin[:, 0], cos[:, 0], cos[:, 1]
        cp = np.where(np.abs(cp) > 1e-6, cp, 1e-6)
        tp = sin[:, 1] / cp
        out = np.empty((self.n, 3))
        out[:, 0] = rr + h * (gx + sr * tp * gy + cr * tp * gz)
        out[:, 1] = p + h * (cr * gy - sr * gz)
        out[:, 2] = y + h * (sr * gy + cr * gz) / cp
        a_ok = ax * ax + ay * ay + az * az > (0.5 * GRAVITY) ** 2
        if not self._accel_ok.all():
            a_ok &= np.isfinite(ax) & np.isfinite(ay) & np.isfinite(az)
        if a_ok.any():
            k = self._k_rest if rest is True else self._k_move if rest is False else np.where(rest, self._k_rest, self._k_move)
            rr, p = out[:, 0], out[:, 1]
            r2 = rr + k * (np.arctan2(ay, az) - rr)
            p2 = p + k * (np.arctan2(-ax, np.hypot(ay, az)) - p)
            if a_ok.all():
                out[:, 0], out[:, 1] = r2, p2
            else:
                out[:, 0], out[:, 1] = np.where(a_ok, r2, rr), np.where(a_ok, p2, p)
        self._rpy = out
        return out.copy()

    def _body_velocity(self, z, odo, gyro_f, accel, rpy):
        """The filled specific force (a missing axis holding its last sample), the body acceleration
        (specific force plus gravity in the body frame) and the velocity ``(v_x, v_y, 0)``, ``(N, 3)``
        each, by the filter of :class:`~rvas_gym.estimation.kinematics.BodyVelocityParams` over the
        vehicles (its 4 x 4 products as stacked matrix products): the eq. (3) ``v_x, v_y`` (also
        eq. 22's), corrected by the gated ground speed ``z`` or, where that is stale, by the wheel
        odometry."""
        h, n = self.h, self.n
        accel_f = accel if self._imu_all else self._accel_last.copy()
        sin, cos = np.sin(rpy[:, :2]), np.cos(rpy[:, :2])
        g_body = np.empty((n, 3))
        g_body[:, 0] = -GRAVITY * -sin[:, 1]
        g_body[:, 1] = -GRAVITY * (sin[:, 0] * cos[:, 1])
        g_body[:, 2] = -GRAVITY * (cos[:, 0] * cos[:, 1])
        a_body = accel_f + g_body
        # predict (with a held IMU sample: ten times the process noise)
        a0, a1, yaw = a_body[:, 0], a_body[:, 1], gyro_f[:, 2]
        x, P = self._bv_x, self._bv_P
        vx, vy, bx, by = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
        F = self._bv_F
        F[:, 0, 1] = h * yaw
        F[:, 1, 0] = -h * yaw
        x_pred = x.copy()
        dv = np.empty((n, 2))
        dv[:, 0] = h * (a0 - bx + yaw * vy)
        dv[:, 1] = h * (a1 - by - yaw * vx)
        x_pred[:, :2] += dv
        self._bv_imu_v += dv
        self._bv_run_time += 1
        P_pred = F @ P @ F.transpose(0, 2, 1)
        x, P = x_pred, P_pred
        if self._imu_all:
            P += self._bv_Q
        else:
            held = ~self._imu_ok
            P = P + np.where(held[:, None, None], 10 * self._bv_Q, self._bv_Q)
            self.body_velocity_skipped += held
        # update with the ground speed, H = [I 0] (the 2 x 2 inverse written out), Joseph form; where
        # it is stale, with the wheel odometry
        z_ok = np.isfinite(z).all(axis=1)
        if odo is not None:
            mask, v_odo, rolling = odo
            sd = self._bv_odo_floor + self._bv_odo_slip * np.maximum(rolling, np.abs(x[:, 0]))
            z = np.where(mask[:, None], np.stack([v_odo, np.zeros(n)], axis=1), z)
            rv = np.where(mask, sd * sd, self._bv_r)
            self.odometry_updates += mask
            self.odometry_applied = np.where(mask[:, None], np.stack([v_odo, sd], axis=1), np.nan)
            z_ok = z_ok | mask
        else:
            rv = self._bv_r
            self.odometry_applied = self._no_odometry
        if z_ok.any():
            s00, s01, s11 = P[:, 0, 0] + rv, P[:, 0, 1], P[:, 1, 1] + rv
            det = s00 * s11 - s01 * s01
            S_inv = np.empty((n, 2, 2))
            S_inv[:, 0, 0], S_inv[:, 0, 1], S_inv[:, 1, 0], S_inv[:, 1, 1] = s11, -s01, -s01, s00
            S_inv /= det[:, None, None]
            K = P[:, :, :2] @ S_inv
            x_up = x + (K @ (z - x[:, :2])[:, :, None])[:, :, 0]
            I_KH = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
            I_KH[:, :, :2] -= K
            P_up = I_KH @ P @ I_KH.transpose(0, 2, 1) + np.reshape(rv, (-1, 1, 1)) * (K @ K.transpose(0, 2, 1))
            if z_ok.all():
                x, P = x_up, P_up
            else:
                x = np.where(z_ok[:, None], x_up, x)
                P = np.where(z_ok[:, None, None], P_up, P)
        self._bv_x, self._bv_P = x, P
        v = np.zeros((n, 3))
        v[:, :2] = x[:, :2]
        return accel_f, a_body, v

    def _wheel_kinematics(self, wheel_rate, wheel_acc, gyro_f, arm, arm_rate, arm_acc, v):
        """The wheels' inertial spin rate and acceleration (joint rate plus the body's pitch rate and
        the arm's rate, eq. 6) and the wheel-centre velocities ``v_tx, v_ty`` of eq. (3)
        (:func:`~rvas_gym.estimation.kinematics.wheel_centre_velocity`, written out over ``N``)."""
        wx, wy, wz = gyro_f[:, 0:1], gyro_f[:, 1:2], gyro_f[:, 2:3]
        omega = wheel_rate + wy + arm_rate
        omega_dot = wheel_acc + arm_acc
        l_arm, piv = self.params.l_arm, self._piv
        ox = l_arm * np.cos(arm)
        oz = -l_arm * np.sin(arm)
        rx, ry, rz = piv[:, 0] + ox, piv[:, 1], piv[:, 2] + oz
        v_tx = v[:, 0:1] + (wy * rz - wz * ry) + arm_rate * oz
        v_ty = v[:, 1:2] + (wz * rx - wx * rz)
        return omega, omega_dot, v_tx, v_ty

    def _longitudinal_force(self, omega, omega_dot):
        """Part 2, eq. (16) (eq. 26 for the prototype): ``F_x = (T(k-1) + M_rr - J_w omega_dot) / R``
        with each vehicle's previous torque and, for ``M_rr``, its previous vertical force."""
        p = self.params
        m_rr = forces.rolling_resistance_nominal(self._fz_prev, omega, p, self.config.rolling_resistance)
        return forces.longitudinal_force(self._torque_prev + m_rr, omega_dot, p.R, p.J_w)

    def _motor_torque(self, r: BatchReading, wheel_rate):
        """This sample's wheel torques, ``(N, 6)``, kept as the next sample's ``T(k-1)``: eq. (24)-(25)
        from the measured current and the PWM duty for a DC motor, else the motor map of the
        command; missing commands and currents read as 0."""
        cmd = np.where(np.isfinite(r.command), r.command, 0.0)
        if self._dc:
            cur = np.where(np.isfinite(r.motor_current), r.motor_current, 0.0)
            torque = forces.dc_motor_torque(cur, cmd, self.params.motor, self.config.dc_torque)
        else:
            torque = np.asarray(self.motor.torque(cmd, wheel_rate), float)
        self._torque_prev = torque
        return torque

    def _slip(self, omega, v_tx, v_ty):
        """Part 4, eq. (2): slip ratios and angles, ``(N, 6)``, denominators floored at ``v_eps``."""
        veps = self.params.tire.v_eps_m_s
        return slip_ratio(omega, self.params.R, v_tx, veps), slip_angle(v_tx, v_ty, veps)

    def _vertical_force(self, arm, arm_rate, arm_acc, f_x, accel_f, torque):
        """Part 5, ``(N, 6)``: eq. (19) (``"arm"``) or eq. (17)-(18) (``"averaged"``: the static load
        plus the mean of a vehicle's last ``vertical_window`` eq. (18) deviations, a sample whose six
        deviations are not all finite left out), floored at 0 and kept for the next sample's rolling
        resistance."""
        p = self.params
        a = accel_f.T[:, :, None]  # (3, N, 1): forces' a[0], a[2] become per-vehicle columns
        if self.config.vertical_method == "arm":
            if self.config.force_balance:
                f_z = forces.balanced_vertical_force(p, arm, arm_rate, arm_acc, f_x, a, accel_f[:, 0], accel_f[:, 2],
                                                     torque)
            else:
                f_z = forces.vertical_force_arm(p, arm, arm_rate, arm_acc, f_x, a, torque)
        else:
            steady = forces.vertical_force_arm(p, arm, arm_rate, np.zeros(6), f_x, a, torque)
            d = steady - self._dev_static
            add = np.isfinite(d).all(axis=1)
            if add.any():
                shifted = np.concatenate([self._buf[:, 1:], d[:, None, :]], axis=1)
                self._buf = np.where(add[:, None, None], shifted, self._buf)
                self._buf_count = np.minimum(self._buf_count + add, self._window)
            cnt = self._buf_count
            mean = np.where(cnt[:, None] > 0, self._buf.sum(axis=1) / np.maximum(cnt, 1)[:, None], 0.0)
            f_z = self._fz_static + mean
        f_z = np.maximum(f_z, 0.0)
        self._fz_prev = f_z
        return f_z

    def _lateral_force(self, a_body, alpha, accel_f, f_x, gyro, gyro_f, arm, v, v_tx, v_ty):
        """Part 6, eq. (20)-(23): one RLS step of the cornering stiffness per vehicle
        (:class:`~rvas_gym.estimation.forces.CorneringStiffnessRLS`), applied where the sample is
        finite, in the low-slip regime (which also sets :attr:`low_slip`) and excites the regression;
        then ``F_y = C_alpha alpha`` (eq. 20). ``cornering_method="lateral"``: on ``m a_y = C_alpha sum
        alpha``; ``"yaw"``: on the yaw-moment balance, with the balancing lateral velocity's slip
        angles. Returns ``C_alpha`` ``(N,)``, ``F_y`` and the slip
        angles ``(N, 6)``."""
        a_y = a_body[:, 1]
        if self.config.cornering_method == "lateral":
            phi = np.sum(alpha, axis=1)
            fin = np.isfinite(a_y) & np.isfinite(phi)
            low = np.abs(a_y) < self._rls_aylim
            excited = np.abs(phi) >= self._rls_min
            y = self._rls_m * a_y
        else:
            p, r = self.params, gyro_f[:, 2]
            gz = np.isfinite(gyro[:, 2])
            prev = self._yaw_rate_prev
            have = np.isfinite(prev) & gz
            k_yaw = self.h / (0.1 + self.h)
            self._yaw_acc = np.where(have, self._yaw_acc + k_yaw * ((r - np.where(have, prev, 0.0)) / self.h
                                                                   - self._yaw_acc), self._yaw_acc)
            self._yaw_rate_prev = np.where(gz, r, prev)
            x = self._piv[:, 0] + p.l_arm * np.cos(arm)
            v_y = forces.balance_lateral_velocity(self._rls_c, p.m_total, accel_f[:, 1], v[:, 0], r,
                                                  np.sum(x, axis=1))
            alpha = slip_angle(v_tx, v_ty - v[:, 1:2] + v_y[:, None], p.tire.v_eps_m_s)
            y = forces.yaw_moment_of_lateral_forces(p, f_x, self._yaw_acc, self._piv[:, 1])
            phi = np.sum(x * alpha, axis=1)
            y = np.where(gz, y, np.nan)  # no yaw rate, no balance: the step is skipped, low_slip kept
            fin = np.isfinite(a_y) & np.isfinite(phi) & np.isfinite(y)
            low = np.abs(a_y) < self._rls_aylim
            with np.errstate(invalid="ignore"):
                excited = ((np.abs(phi) >= self._rls_min_yaw) & (np.abs(v[:, 0]) > self._rls_vmin)
                           & (np.max(np.abs(alpha), axis=1) < self._rls_alim))
        if fin.all():
            self.low_slip = low
            use = low & excited
        else:
            self.low_slip = np.where(fin, low, self.low_slip)
            use = fin & low & excited
        if use.any():
            c, P = self._rls_c, self._rls_P
            c_new, P_new = forces.rls_step(c, P, phi, y, self._rls_lam, (self._rls_lo, self._rls_hi), self._rls_Pmax)
            self._rls_c = np.where(use, c_new, c)
            self._rls_P = np.where(use, P_new, P)
            self.rls_updates += use
        c_alpha = self._rls_c.copy()
        return c_alpha, forces.lateral_force(c_alpha[:, None], alpha), alpha
