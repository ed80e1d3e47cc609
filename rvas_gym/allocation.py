"""Torque distribution for six skid-steered wheels: the friction-circle allocation and its upper
layer, shared by the controllers in :mod:`rvas_gym.controllers` and the environments' residual action mode.

After K. Yi et al.'s torque distribution for six-wheeled vehicles using each wheel's friction
circle (the paper's ref. [9]):

* **Upper layer** (:class:`UpperLayer`): PI controllers on body speed and yaw rate give the
  desired total longitudinal force ``F_x,des`` and yaw moment ``M_z,des``.
* **Lower layer** (:func:`allocate`): wheel forces ``F_xi`` that meet both,
  ``sum F_xi = F_x,des`` and ``sum -y_i F_xi = M_z,des`` (``y_i = +-t_w``), while minimising the
  tyre workload ``sum (F_xi / (mu F_zi))^2`` subject to each wheel's friction circle
  ``|F_xi| <= sqrt((mu F_zi)^2 - F_yi^2)`` and the motor limit ``|F_xi| <= T_max / R``. Without an
  active bound this is the weighted minimum-norm solution in closed form; with one, a small
  bounded least-squares problem (:func:`scipy.optimize.lsq_linear`) that keeps the bounds and
  meets the two targets as closely as they allow.
* Torques: ``T_i = R F_xi + J_w omega_dot_i`` (eq. 1) with the wheel acceleration the allocated
  forces give the vehicle, ``omega_dot_des = (sum F_xi / m) / R`` (not the measured one: adding a
  spinning wheel's own acceleration would feed its spin; nor the demand's, which on low friction
  asks more than the tires carry).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import lsq_linear

from rvas_gym.estimation.friction import FrictionEstimator
from rvas_gym.vehicle import VehicleParams


def allocation_matrix(params: VehicleParams) -> np.ndarray:
    """Rows: total longitudinal force and yaw moment of the six wheel forces (``2 x 6``)."""
    y = params.pivot_positions[:, 1]
    return np.stack([np.ones(6), -y])


LATERAL_SHARE_MAX = 0.3
"""The largest share of a wheel's friction circle its lateral force may claim in the allocation's
bound: eq. (20)'s ``F_y = C_alpha alpha`` is linear in the slip angle and overstates the lateral
force at the large slip angles of a skid-steer turn (where the force turns with the sliding
velocity instead), and a bound of zero would leave the turn no wheel to drive it."""


def force_bounds(params: VehicleParams, mu, f_z, f_y) -> np.ndarray:
    """Per-wheel bound on ``|F_x|``: the friction circle's remainder after the lateral force (at
    most :data:`LATERAL_SHARE_MAX` of the circle's radius), and the motor's limit, N."""
    cap = np.asarray(mu) * np.maximum(f_z, 0.0)
    f_y = np.minimum(np.abs(np.asarray(f_y)), LATERAL_SHARE_MAX * cap)
    circle = np.sqrt(np.maximum(cap**2 - f_y**2, 0.0))
    return np.minimum(circle, params.peak_torque / params.R)


def allocate(params: VehicleParams, fx_des: float, mz_des: float, mu, f_z, f_y) -> tuple[np.ndarray, bool]:
    """Lower layer: wheel forces meeting ``(F_x,des, M_z,des)`` at minimum tyre workload.

    :returns: ``(F_x per wheel, constrained)``; ``constrained`` is True when a bound was active
        (then the targets are met as closely as the bounds allow, force first).
    """
    A = allocation_matrix(params)
    b = np.array([fx_des, mz_des], float)
    cap = np.maximum(np.asarray(mu, float) * np.maximum(np.asarray(f_z, float), 1.0), 1.0)
    w_inv = cap**2  # W^-1 with W = diag(1 / (mu F_z)^2)
    # closed form: F = W^-1 A^T (A W^-1 A^T)^-1 b
    M = (A * w_inv) @ A.T
    f = w_inv * (A.T @ np.linalg.solve(M, b))
    bound = force_bounds(params, mu, f_z, f_y)
    if np.all(np.abs(f) <= bound + 1e-9):
        return f, False
    # bounded: min rho |A F - b|^2 + |F / (mu F_z)|^2, lo <= F <= hi (targets dominate, scaled)
    scale = np.array([1.0, 1.0 / max(params.t_w, 1e-3)])
    rho = 1e3
    G = np.vstack([math.sqrt(rho) * (A * scale[:, None]) / cap.mean(), np.diag(1.0 / cap)])
    h = np.concatenate([math.sqrt(rho) * b * scale / cap.mean(), np.zeros(6)])
    res = lsq_linear(G, h, bounds=(-bound - 1e-9, bound + 1e-9), method="bvls")
    return np.clip(res.x, -bound, bound), True


TURN_RATE = 0.25
"""Yaw-rate command, rad/s, above which the controllers treat the vehicle as turning
(:attr:`FrictionCircleAllocator.TURN_RATE`, and :class:`UpperLayer`'s ``turn_integral``)."""

TAU_V, TAU_R, TAU_HOLD = 0.15, 0.12, 0.5
"""Default time constants, s, of :class:`UpperLayer`'s speed and yaw-rate loops, and of its speed
loop while it holds the vehicle still (how they were chosen: its docstring)."""


class UpperLayer:
    """PI speed and yaw-rate controllers giving ``(F_x,des, M_z,des)``, with the grade fed forward.

    Gains are set from the vehicle's mass and yaw inertia so that the closed loops have time
    constants of about ``tau_v`` and ``tau_r`` seconds.

    **Time constants** (:data:`TAU_V` 0.15 s, :data:`TAU_R` 0.12 s) were chosen on the training's
    validation episodes (seeds 60,000-60,009, apart from the test suite) by
    ``scripts/tune_upper_layer.py``: the speed and yaw-rate rewards' kernels are narrow (0.5 m/s,
    0.3 rad/s), so a loop that settles in 0.5 s gives away much of each step of the command. The
    heuristic's mean validation return, ``tau_v`` 0.5 s and ``tau_r`` 0.3 s (the package's earlier
    gains) against these (with the hold below): traction 937.3 against 996.6, skid steering 1,665.4
    against 1,739.9, RVAS-v0 2,365.9 against 2,634.4. In the sweep (before the hold) faster still
    gained nothing (traction: ``tau_v`` 0.1 s 997.8 and 0.07 s 998.6 against 0.15 s 998.7; skid
    steering: ``tau_r`` 0.08 s 1,745.5 against 0.12 s 1,740.7).

    **Holding still** (``tau_hold``, 0.5 s). While the speed command is zero and the speed is within
    ``band_v`` of it, the speed loop's gains are those of ``tau_hold``. The estimated speed lags
    the truth by 0.1-0.15 m/s as a stop ends (it read 0.17 m/s with the vehicle at 0.015 m/s on
    the traction task's 10% grade, test seed 10001), and at ``tau_v`` 0.15 s the proportional
    term and the integral braked the vehicle on through zero: it rolled back at 0.13-0.18 m/s
    (heuristic, equal torque, slip PI) where with ``tau_hold`` its slowest is -0.014, -0.045 and
    -0.027 m/s (a test holds every stop above -0.05 m/s). The speed integral is kept as a force
    (``fx_i``, each step adding the gain in use times the error times ``dt``), so that it carries
    over unchanged where the gains change (a bumpless transfer); it is bounded at
    ``grade_max * m g``.

    **Grade.** With the body's (estimated) pitch ``theta`` the force gravity pulls along the body's
    ``x`` axis, ``m g sin(theta)`` (positive pitch is nose down), is fed forward with the opposite
    sign: a vehicle commanded to stand on a slope holds from the first step instead of rolling back
    while an integral learns the grade.

    **Integrals.** They stand for the disturbances neither term sees (rolling resistance, an
    error of the pitch estimate, the yaw moment of scrubbing tires), and are bounded by what those
    can be: the speed integral's force at ``grade_max * m g`` (35% of the weight by default), the
    yaw integral's moment at the drive's largest. They integrate only near the command (speed
    error below ``band_v``, 0.5 m/s; yaw-rate error below ``band_r``, 0.5 rad/s): a large error is
    a transient the proportional term answers, and integrating it (a stop from 4 m/s) would wind the
    speed integral up into a braking force that, the vehicle stopped, drives it back in reverse.
    They also stop while the output is saturated, and while the caller says the wheels could not
    deliver it (``hold=True``: the allocation hit its friction circles), so that a launch limited by
    friction does not wind them up into an overshoot.

    **Turns** (``turn_integral=True``, the default). While the yaw-rate command exceeds
    ``turn_rate`` (0.25 rad/s) the yaw integral sets the band aside, and holds only while the
    caller says the yaw moment itself was not delivered (``hold_yaw``): the scrub of a skid-steer
    turn lasts as long as the turn, it can hold the yaw rate further than the band from the command
    against the proportional moment alone, and a turn's wheels sit at their friction circles by its
    nature. With ``turn_integral=False`` (the band everywhere, as the package had it before) a turn
    in place on low friction stalls at 0.15-0.3 rad/s of a 0.8-1.0 rad/s command for as long as it
    is commanded (at ``tau_r`` 0.3 s): on the skid-steering task's ten test episodes the heuristic
    scores 1,528.8 that way against 1,744.2 (yaw-rate RMSE 0.275 against 0.212; at the earlier
    time constants 1,239.4 against 1,664.7), and on RVAS-v0 2,625.1 against 2,651.8;
    ``scripts/yaw_integral_in_turns.py`` measures both settings on each task.
    """

    def __init__(self, params: VehicleParams, dt: float, tau_v: float = TAU_V, tau_r: float = TAU_R,
                 ki_ratio: float = 0.5, grade_max: float = 0.35, band_v: float = 0.5, band_r: float = 0.5,
                 turn_integral: bool = True, turn_rate: float = TURN_RATE, tau_hold: float = TAU_HOLD):
        for name, tau in (("tau_v", tau_v), ("tau_r", tau_r), ("tau_hold", tau_hold)):
            if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not (math.isfinite(tau) and tau > 0):
                raise ValueError(f"{name} must be a positive time constant in seconds, got {tau!r}")
        self.params = params
        self.dt = dt
        m = params.m_total
        # yaw inertia of the whole vehicle about its c.g. (chassis plus wheels and arms as points)
        c = params.wheel_centres_static()
        self.i_z = params.I_z + (params.m_w + params.m_arm) * float(np.sum(c[:, 0] ** 2 + c[:, 1] ** 2))
        self.kp_v, self.ki_v = m / tau_v, ki_ratio * m / tau_v**2
        self.kp_hold, self.ki_hold = m / tau_hold, ki_ratio * m / tau_hold**2
        self.kp_r, self.ki_r = self.i_z / tau_r, ki_ratio * self.i_z / tau_r**2
        self.weight = m * 9.81
        self.band_v, self.band_r = float(band_v), float(band_r)
        self.turn_integral, self.turn_rate = bool(turn_integral), float(turn_rate)
        self.f_max = 6 * params.peak_torque / params.R
        self.m_max = self.f_max * params.t_w
        self.grade_force = grade_max * m * 9.81
        self.i_r_max = self.m_max / self.ki_r
        self.reset()

    def reset(self) -> None:
        self.fx_i = 0.0  # the speed integral's force, N (kept as a force: bumpless across gains)
        self.i_r = 0.0

    def __call__(self, v_cmd: float, r_cmd: float, v: float, r: float, hold: bool = False,
                 pitch: float = 0.0, hold_yaw: bool | None = None) -> tuple[float, float]:
        """``(F_x,des, M_z,des)`` for the commands, the (estimated) speed and yaw rate, and the
        body's pitch (rad, positive nose down; 0 where unknown); ``hold``: the last output could not
        be delivered, so the integrals keep still; ``hold_yaw`` (``None``: as ``hold``): the last
        yaw moment could not be delivered, which is what holds the yaw integral in a turn with
        ``turn_integral``."""
        ev, er = v_cmd - v, r_cmd - r
        pitch = float(pitch) if math.isfinite(pitch) else 0.0
        holding = v_cmd == 0.0 and abs(ev) < self.band_v
        kp_v, ki_v = (self.kp_hold, self.ki_hold) if holding else (self.kp_v, self.ki_v)
        fx = -self.weight * math.sin(pitch) + kp_v * ev + self.fx_i
        mz = self.kp_r * er + self.ki_r * self.i_r
        # integrate only near the command and while not saturated (anti-windup), within the bounds
        if abs(fx) < self.f_max and abs(ev) < self.band_v and not hold:
            self.fx_i = min(max(self.fx_i + ki_v * ev * self.dt, -self.grade_force), self.grade_force)
        if self.turn_integral and abs(r_cmd) > self.turn_rate:
            grow_r = not (hold if hold_yaw is None else hold_yaw)
        else:
            grow_r = abs(er) < self.band_r and not hold
        if abs(mz) < self.m_max and grow_r:
            self.i_r = min(max(self.i_r + er * self.dt, -self.i_r_max), self.i_r_max)
        return float(np.clip(fx, -self.f_max, self.f_max)), float(np.clip(mz, -self.m_max, self.m_max))


def torques_from_forces(params: VehicleParams, f_x, omega_dot) -> np.ndarray:
    """``T_i = R F_xi + J_w omega_dot_i`` (eq. 1), N m."""
    return params.R * np.asarray(f_x, float) + params.J_w * np.asarray(omega_dot, float)


def command_from_torques(params: VehicleParams, torques) -> np.ndarray:
    """Normalised motor commands in ``[-1, 1]`` for wheel torques (a fraction of the peak torque)."""
    return np.clip(np.asarray(torques, float) / params.peak_torque, -1.0, 1.0)


class SlipLimiter:
    """Per-wheel slip-ratio PI limiter: a wheel's command is cut in proportion to (and with the
    integral of) its slip ratio's excess over ``slip_target`` (0.1), once the wheel or the vehicle
    moves faster than ``min_speed`` (eq. 2's regularised denominator makes slip noise at
    standstill); the integral bleeds off at half the target's rate while the wheel grips. The
    traction-control loop of the slip-PI baseline, and the friction-circle heuristic's last stage
    (what the allocation's friction estimate has not caught yet, the wheel's own slip does)."""

    def __init__(self, dt: float, min_speed: float, slip_target: float = 0.1, kp: float = 4.0, ki: float = 20.0):
        self.dt, self.min_speed = float(dt), float(min_speed)
        self.slip_target, self.kp, self.ki = float(slip_target), float(kp), float(ki)
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(6)

    def __call__(self, command, slip, wheel_speed, v: float) -> np.ndarray:
        """The limited commands for ``command`` given the wheels' slip ratio, their rim speed
        ``|omega R|`` (m/s) and the body speed ``v`` (m/s)."""
        moving = np.maximum(np.abs(np.asarray(wheel_speed, float)), abs(v)) > self.min_speed
        excess = np.where(moving, np.abs(np.asarray(slip, float)) - self.slip_target, -self.slip_target)
        self.integral = np.clip(self.integral + np.where(excess > 0, excess, -0.5 * self.slip_target) * self.dt,
                                0.0, 1.0)
        cut = np.clip(self.kp * np.maximum(excess, 0.0) + self.ki * self.integral, 0.0, 1.0)
        return np.asarray(command, float) * (1.0 - cut)


class FrictionCircleAllocator:
    """Upper plus lower layer: ``(commands, velocities, loads, ...) -> normalised wheel commands``.

    :param mu_nominal: the friction coefficient assumed (the default: the paper estimates none).
    :param online_mu: use ``min(nominal, estimate)`` per wheel, with the estimate passed in as
        ``mu`` (the environment's :class:`FrictionEstimator`, in the observation) or, if none is
        passed, this allocator's own :class:`FrictionEstimator`.
    """

    TURN_RATE = TURN_RATE
    """Yaw-rate command (rad/s) above which the online friction estimate and the slip limiter are
    set aside: a skid-steer turn's slip is kinematic, and the longitudinal slip frees the front and
    rear wheels from their lateral scrub. With the limiter cutting at slip 0.1 in turns the heuristic
    tracked the skid-steering task's yaw rate worse than equal torque (its yaw reward 155 against
    220 over six test episodes); set aside, 222."""

    def __init__(self, params: VehicleParams, dt: float, mu_nominal: float = 0.8, online_mu: bool = False,
                 mu_margin: float = 1.3, slip_limit: bool = True, turn_integral: bool = True,
                 tau_v: float = TAU_V, tau_r: float = TAU_R, slip_speed: float = 5.0):
        self.mu_margin = float(mu_margin)
        self.slip_limiter = SlipLimiter(dt, slip_speed * params.tire.v_eps_m_s) if slip_limit else None
        self.params = params
        self.dt = dt
        self.mu_nominal = float(mu_nominal)
        self.online_mu = bool(online_mu)
        self.upper = UpperLayer(params, dt, tau_v, tau_r, turn_integral=turn_integral, turn_rate=self.TURN_RATE)
        self._yaw_row = allocation_matrix(params)[1] if turn_integral else None
        self.friction = FrictionEstimator(dt, mu_nominal)
        self.reset()

    def reset(self) -> None:
        self.upper.reset()
        self.friction.reset()
        if self.slip_limiter is not None:
            self.slip_limiter.reset()
        self.constrained = False
        self.yaw_short = False

    def __call__(self, v_cmd: float, r_cmd: float, *, v: float, r: float, slip, f_x, f_y, f_z,
                 mu=None, pitch: float = 0.0, omega=None) -> np.ndarray:
        """Normalised wheel commands in ``[-1, 1]`` (FL, FR, ML, MR, RL, RR).

        :param v_cmd: commanded body speed, m/s.
        :param r_cmd: commanded yaw rate, rad/s.
        :param v: (estimated) body speed ``v_x``, m/s.
        :param r: (estimated) yaw rate, rad/s.
        :param slip: slip ratio per wheel (eq. 2), used by the online friction estimate.
        :param f_x: longitudinal tire force per wheel (eq. 16), N.
        :param f_y: lateral tire force per wheel (eq. 20), N: it takes its share of the circle.
        :param f_z: vertical tire force per wheel (eq. 19), N: the circle's radius is ``mu F_z``.
        :param mu: an online friction estimate per wheel (with ``online_mu``); ``None``: this
            allocator's own :class:`FrictionEstimator`.
        :param pitch: the body's (estimated) pitch, rad, positive nose down: the grade fed forward
            (:class:`UpperLayer`).
        :param omega: the wheels' (estimated) spin rates, rad/s, for the slip limiter's "moving"
            test (``None``: the body speed alone decides).
        """
        est = None
        if self.online_mu:
            est = self.friction.update(slip, f_x, f_y, f_z) if mu is None else np.asarray(mu, float)
        if est is None or abs(r_cmd) > self.TURN_RATE:
            # in a skid-steer turn the wheels must slide sideways: their slip is the turn's
            # kinematics, not a lack of grip, and shrinking their circles would take the drive that
            # frees them from the scrub (more longitudinal slip, less lateral resistance)
            mu_used = np.full(6, self.mu_nominal)
        else:
            mu_used = np.minimum(self.mu_margin * est, self.mu_nominal)
        fx_des, mz_des = self.upper(v_cmd, r_cmd, v, r, hold=self.constrained, pitch=pitch, hold_yaw=self.yaw_short)
        fx, self.constrained = allocate(self.params, fx_des, mz_des, mu_used, f_z, f_y)
        if self._yaw_row is not None:
            # the yaw moment the bounded allocation delivered fell short of the demand (5%)
            self.yaw_short = self.constrained and abs(float(self._yaw_row @ fx)) < 0.95 * abs(mz_des)
        # the wheels' acceleration is the one the force they can carry gives the vehicle: adding the
        # inertia torque of an unreachable demand would spin (or lock) them outside their circles
        omega_dot_des = float(np.sum(fx)) / (self.params.m_total * self.params.R)
        cmd = command_from_torques(self.params, torques_from_forces(self.params, fx, omega_dot_des))
        if self.slip_limiter is not None and abs(r_cmd) <= self.TURN_RATE:
            rim = np.zeros(6) if omega is None else np.asarray(omega, float) * self.params.R
            limited = self.slip_limiter(cmd, slip, rim, v)
            # a cut wheel does not deliver its share: the upper layer's integrals hold
            self.constrained = self.constrained or bool(np.any(np.abs(limited) < np.abs(cmd) - 1e-9))
            cmd = limited
        return cmd


def equal_side_forces(params: VehicleParams, fx_des: float, mz_des: float) -> np.ndarray:
    """Equal force on every wheel of a side: ``F_des/6 -+ M_z,des/(6 t_w)`` (left, right)."""
    left = fx_des / 6 - mz_des / (6 * params.t_w)
    right = fx_des / 6 + mz_des / (6 * params.t_w)
    return np.array([left, right] * 3)
