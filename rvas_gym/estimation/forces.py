"""Parts 2, 5 and 6 of the estimator: longitudinal (eq. 16, 26), vertical (eq. 17-19) and lateral
(eq. 20-23) tire forces. Pure NumPy, batched over the six wheels.

Conventions are the package's (:mod:`rvas_gym.vehicle`): the arm angle ``theta`` is measured from
the body's ``+x`` axis, so the horizontal lever of a vertical force about the pivot is
``l cos(theta)`` (negative for the trailing arms) and the vertical lever of the arm is
``l sin(theta)``. The paper measures its angle from the vertical, which swaps ``sin`` and ``cos``
in eq. (9), (18) and (19); the forms below are those equations rewritten in this convention.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from rvas_gym.models.motor import torque_constant
from rvas_gym.models.suspension import suspension_torque
from rvas_gym.models.tire import rolling_resistance_moment
from rvas_gym.vehicle import GRAVITY, DCMotorParams, VehicleParams


def longitudinal_force(torque_prev, omega_dot, radius: float, j_w: float):
    """Eq. (16): ``F_tx(k) = (T(k-1) - J_w omega_dot(k)) / R``, N (eq. 26 for the prototype)."""
    return (np.asarray(torque_prev, float) - j_w * np.asarray(omega_dot, float)) / radius


def rolling_resistance_nominal(fz, omega, params: VehicleParams, coefficient: float):
    """Rolling-resistance moment about the spin axis with a nominal coefficient, N m: the
    simulator's law (:func:`rvas_gym.models.tire.rolling_resistance_moment`) with the estimator's
    vertical force and spin rate."""
    return rolling_resistance_moment(fz, omega, params.R, coefficient, params.tire.omega_eps_rad_s)


DC_TORQUE_LAWS = ("eq25", "eq24")


def dc_motor_torque(current, pwm_fraction, motor: DCMotorParams, law: str = "eq25"):
    """The DC motor's torque from the measured current, with the section 5.3 curve ``k_t(i)`` of
    :func:`rvas_gym.models.motor.torque_constant`: eq. (25), ``T = k_t(|i|) i pwm/255`` (``law="eq25"``,
    the paper's), or eq. (24), ``T = k_t(|i|) i`` (``"eq24"``: right for a current sensor in series
    with the armature, whose mean current already follows the duty, as the simulator's
    :class:`~rvas_gym.models.motor.DCMotor`)."""
    i = np.asarray(current, float)
    if law == "eq24":
        return torque_constant(motor, i) * i
    return torque_constant(motor, i) * i * np.abs(np.asarray(pwm_fraction, float))


@functools.lru_cache(maxsize=16)
def static_terms(params: VehicleParams):
    """Per-vehicle constants of eq. (19), computed once per vehicle: the arms' preload torques, the
    static wheel loads, the static arm angles and ``I_p = I_arm_y + m_arm (l/2)^2 + m_w l^2`` (the arm
    and wheel's inertia about the pivot)."""
    i_p = params.I_arm_y + params.m_arm * (0.5 * params.l_arm) ** 2 + params.m_w * params.l_arm**2
    return params.arm_preload_torques(), params.static_wheel_loads(), params.theta_static, i_p


def _arm_terms(params: VehicleParams, theta):
    th = np.asarray(theta, float)
    lever = params.l_arm * np.cos(th)
    # keep the horizontal lever away from zero (an arm standing vertical carries no F_z moment)
    small = 0.05 * params.l_arm
    lever = np.where(np.abs(lever) < small, np.where(lever < 0, -small, small), lever)
    return th, lever, params.l_arm * np.sin(th), params.m_w + 0.5 * params.m_arm


def vertical_force_arm(params: VehicleParams, theta, theta_dot, theta_ddot, f_x, accel, drive_torque=None):
    """Eq. (19), the arm-moment form: the vertical tire force from the moment balance of arm and
    wheel about the pivot (eq. 5 and 9), N.

    In this package's convention, with ``m_e = m_w + m_arm/2`` and the specific force ``f`` measured
    by the IMU (gravity and the body's acceleration together)::

        F_z = [T_s&d - l sin(theta) F_x + m_e l (sin(theta) f_x + cos(theta) f_z) - I_p theta_ddot] / (l cos(theta))

    where ``T_s&d`` is the suspension torque (:func:`suspension_torque`) and
    ``I_p = I_arm_y + m_arm (l/2)^2 + m_w l^2``. The wheel's drive torque cancels against eq. (1)
    when its reaction goes to the chassis (``drive_reaction="chassis"``, the paper's eq. 9); when it
    goes to the arm, ``-T`` joins the numerator (``drive_torque`` is then required).

    :param f_x: estimated longitudinal tire force, N (eq. 16).
    :param accel: accelerometer specific force ``(f_x, f_y, f_z)`` in the body frame, m/s^2.
    """
    return _vertical_force_arm(params, theta, theta_dot, theta_ddot, f_x, accel, drive_torque)[0]


def _vertical_force_arm(params: VehicleParams, theta, theta_dot, theta_ddot, f_x, accel, drive_torque=None):
    """:func:`vertical_force_arm` and the arms' lever ratios ``k = l sin(theta) / (l cos(theta))``
    (:func:`force_balance_loads`), from one evaluation of the levers."""
    th, lever, lever_v, m_e = _arm_terms(params, theta)
    a = np.asarray(accel, float)
    i_p = static_terms(params)[3]
    num = (suspension_torque(params, th, theta_dot) - lever_v * np.asarray(f_x, float)
           + m_e * (lever_v * a[0] + lever * a[2]) - i_p * np.asarray(theta_ddot, float))
    if params.drive_reaction == "arm":
        if drive_torque is None:
            raise ValueError("drive_reaction='arm' needs the drive torque")
        num = num - np.asarray(drive_torque, float)
    return num / lever, lever_v / lever


def balanced_vertical_force(params: VehicleParams, theta, theta_dot, theta_ddot, f_x, accel, specific_x, specific_z,
                            drive_torque=None):
    """Eq. (19) (:func:`vertical_force_arm`) corrected by the vehicle's force balance
    (:func:`force_balance_loads`), the levers evaluated once: what the estimator runs with
    ``force_balance=True``. ``f_x`` an array; ``specific_x``, ``specific_z`` as
    :func:`force_balance_loads` takes them."""
    z, k = _vertical_force_arm(params, theta, theta_dot, theta_ddot, f_x, accel, drive_torque)
    return _balance(z, k, f_x, specific_x, specific_z, params.m_total)


def force_balance_loads(params: VehicleParams, z_arm, theta, f_x, specific_x, specific_z):
    """Eq. (19)'s vertical forces corrected by the whole vehicle's force balance, N (not an
    equation of the paper; ``EstimatorConfig(force_balance=True)``, the default).

    Eq. (19) takes the horizontal force on each hub to be the tire's ``F_x`` of eq. (16), which
    the wheel's torque balance gives. Whatever else pushes a wheel back along the body's ``x`` is
    missing from it: a soft soil's compaction resistance on the hub, a step's edge. Call it ``r_i``,
    so the hub's horizontal force is ``F_x,i - r_i``; the arm's moment balance then gives
    ``F_z,i = F_z,arm,i + k_i r_i`` with ``k_i = l sin(theta_i) / (l cos(theta_i))`` (the levers of
    :func:`vertical_force_arm`: +1 for a leading arm at 45 degrees, -1 for a trailing one). The
    accelerometer's specific force ``f`` closes the vehicle's balance along both body axes
    (the tires' and the ground's forces are all the forces but gravity)::

        sum_i (F_x,i - r_i) = m f_x          sum_i F_z,i = m f_z

    Of the ``r`` that satisfy both, this takes the one nearest an equal share, ``R / n`` with
    ``R = sum_i F_x,i - m f_x``::

        r_i = R / n + mu (k_i - k_mean),   mu = (m f_z - sum_i F_z,arm,i - R k_mean) / sum_i (k_i - k_mean)^2

    On soft soil that is the compaction resistance shared among the wheels; at a step the edge
    pushes one axle, which the two sums cannot place (the docs' error budget says how much remains).

    :param z_arm: eq. (19)'s vertical forces, ``(..., 6)`` (:func:`vertical_force_arm`, not floored).
    :param theta: arm angles, ``(..., 6)``.
    :param f_x: eq. (16)'s longitudinal tire forces, ``(..., 6)``.
    :param specific_x: the accelerometer's specific force along the body's ``x``, m/s^2, ``(...)``.
    :param specific_z: the same along the body's ``z``, m/s^2, ``(...)``.
    """
    _, lever, lever_v, _ = _arm_terms(params, theta)
    return _balance(np.asarray(z_arm, float), lever_v / lever, np.asarray(f_x, float), np.asarray(specific_x, float),
                    np.asarray(specific_z, float), params.m_total)


def _balance(z, k, fx, specific_x, specific_z, m: float):
    """:func:`force_balance_loads` on arrays, given the lever ratios ``k`` (few NumPy calls: it runs
    every sample)."""
    if z.ndim == 1:  # one vehicle: six numbers, cheaper in Python floats than in NumPy calls
        zl, kl = z.tolist(), k.tolist()
        n = len(zl)
        r_tot = sum(fx.tolist()) - m * float(specific_x)
        k_mean = sum(kl) / n
        dk = [ki - k_mean for ki in kl]
        den = sum(d * d for d in dk)
        mu = (m * float(specific_z) - sum(zl) - r_tot * k_mean) / den if den > 1e-9 else 0.0
        share = r_tot / n
        return np.array([zi + ki * (share + mu * di) for zi, ki, di in zip(zl, kl, dk)])
    r_tot = fx.sum(axis=-1) - m * specific_x
    k_mean = k.sum(axis=-1) / z.shape[-1]
    dk = k - k_mean[..., None]
    den = (dk * dk).sum(axis=-1)
    num = m * specific_z - z.sum(axis=-1) - r_tot * k_mean
    # arms that all lean alike (every k_i equal) cannot move load between wheels: the equal share alone
    ok = den > 1e-9
    mu = np.where(ok, num, 0.0) / np.where(ok, den, 1.0)
    return z + k * (r_tot[..., None] / z.shape[-1] + mu[..., None] * dk)


def wheel_contact(f_z, static_load, contact_load: float, *per_wheel):
    """Whether each wheel touches the ground, and ``per_wheel``'s arrays with the wheels off it
    zeroed: a wheel is in contact while its estimated vertical force is at least ``contact_load``
    of its static load (``EstimatorConfig.contact_load``). Off the ground a wheel's slip ratio, slip
    angle and lateral force are 0, the simulator's convention (a free wheel's spin is no slip).
    Returns ``(contact, *zeroed)``; any shape, ``static_load`` broadcast against ``f_z``."""
    contact = np.asarray(f_z) >= contact_load * np.asarray(static_load)
    if contact.all():
        return (contact, *per_wheel)
    return (contact, *(np.where(contact, q, 0.0) for q in per_wheel))


def vertical_force_deviation(params: VehicleParams, theta, theta_dot, f_x, accel, drive_torque=None):
    """Eq. (18) in this convention: the steady-state change of the vertical force from its static
    value (the arm-moment balance without the arm's inertia, about the static stance), N."""
    a = np.asarray(accel, float)
    steady = vertical_force_arm(params, theta, theta_dot, np.zeros(6), f_x, a, drive_torque)
    static = vertical_force_arm(params, params.theta_static, np.zeros(6), np.zeros(6), np.zeros(6),
                                np.array([0.0, 0.0, GRAVITY]), np.zeros(6))
    return steady - static


@dataclass(frozen=True)
class CorneringStiffnessRLS:
    """Part 6 (eq. 20-23): the parameters of the cornering stiffness's recursive least squares with
    forgetting (the RLS runs over N vehicles in :class:`~rvas_gym.estimation.batch.BatchEstimator`,
    its step :func:`rls_step`).

    Eq. (22) balances the sum of the lateral tire forces against the vehicle's lateral inertia; with
    ``F_y,i = C_alpha alpha_i`` (eq. 20 in eq. 2's sign convention, where the force opposes the side
    slip: see :mod:`rvas_gym.models.tire`) it is the scalar regression::

        m_total a_y = C_alpha * sum_i alpha_i

    which eq. (23) solves by dividing by ``sum alpha`` (ill-posed when the vehicle goes straight).
    RLS instead weighs each sample by its excitation: ``K = P phi / (lambda + P phi^2)``,
    ``C += K (y - C phi)``, ``P = (P - K phi P) / lambda`` (``P`` capped so it cannot wind up while
    there is no excitation). Samples outside the low-slip regime ``|a_y| < 3 m/s^2`` are not used,
    and the estimate's ``low_slip`` says whether the latest one was inside it; nor are samples whose slip-angle
    sum is below ``min_excitation`` (rad), where the regressor is mostly estimation noise and would
    bias the estimate toward zero.

    :param c0: initial cornering stiffness, N/rad.
    :param forgetting: ``lambda`` in (0, 1].
    :param m_total: vehicle mass, kg.
    :param length_scale: the vehicle's size against the RVAS (its ``terrain_scale``): the yaw
        method's excitation threshold (0.02 rad m) scales with it and its speed floor (0.5 m/s) with
        its square root.
    """

    c0: float
    m_total: float
    forgetting: float = 0.995
    min_excitation: float = 0.02
    length_scale: float = 1.0

    A_Y_LIMIT: ClassVar[float] = 3.0
    """The low-slip regime's bound on ``|a_y|``, m/s^2."""
    ALPHA_LIMIT: ClassVar[float] = 0.15
    """The yaw method's bound on every ``|alpha_i|``, rad."""

    def __post_init__(self):
        if not (0 < self.forgetting <= 1) or not (self.c0 > 0) or not (self.m_total > 0):
            raise ValueError("CorneringStiffnessRLS needs c0 > 0, m_total > 0 and forgetting in (0, 1]")

    @property
    def bounds(self) -> tuple[float, float]:
        """The estimate's bounds, ``(0.05 c0, 20 c0)``, N/rad."""
        return 0.05 * self.c0, 20.0 * self.c0

    @property
    def P0(self) -> float:
        """The estimate's initial variance ``c0^2`` (100% uncertain), also its cap, (N/rad)^2."""
        return self.c0**2

    @property
    def min_excitation_yaw(self) -> float:
        """The yaw method's excitation threshold, ``0.02 length_scale`` rad m."""
        return 0.02 * self.length_scale

    @property
    def v_min(self) -> float:
        """The yaw method's speed floor, ``0.5 sqrt(length_scale)`` m/s."""
        return 0.5 * math.sqrt(self.length_scale)


def rls_step(c, P, phi, y, lam: float, bounds: tuple[float, float], P_max: float):
    """One step of eq. (23)'s recursive least squares ``y = C_alpha phi`` with forgetting ``lam``
    (elementwise over arrays): ``K = P phi / (lam + P phi^2)``, ``C += K (y - C phi)`` clipped to
    ``bounds``, ``P = (P - K phi P) / lam`` capped at ``P_max`` (it cannot wind up while there is no
    excitation). Returns ``(C, P)``."""
    k = P * phi / (lam + phi * phi * P)
    c_new = np.minimum(np.maximum(c + k * (y - c * phi), bounds[0]), bounds[1])
    return c_new, np.minimum((P - k * phi * P) / lam, P_max)
@functools.lru_cache(maxsize=16)
def yaw_inertia(params: VehicleParams) -> float:
    """The whole vehicle's yaw inertia about the body frame's origin at the static arm angles, kg m^2:
    the sprung mass's ``I_z`` plus each arm's and wheel's own inertia and parallel-axis term."""
    piv, th = params.pivot_positions, params.theta_static
    wx = piv[:, 0] + params.l_arm * np.cos(th)
    ax = piv[:, 0] + 0.5 * params.l_arm * np.cos(th)
    ry2 = piv[:, 1] ** 2
    return float(params.I_z + np.sum(params.I_arm_z + params.m_arm * (ax**2 + ry2))
                 + np.sum(params.I_w_z + params.m_w * (wx**2 + ry2)))


def yaw_moment_of_lateral_forces(params: VehicleParams, f_x, yaw_acc, wheel_y):
    """``sum_i x_i F_y,i``: the yaw balance ``I_z psi_ddot = sum_i (x_i F_y,i - y_i F_x,i)`` solved for
    the lateral forces' moment, ``I_z psi_ddot + sum_i y_i F_x,i`` (N m; :func:`yaw_inertia`). On a
    skid-steered vehicle the longitudinal forces' left-right difference turns it and the lateral
    forces resist: the moment they supply is known from the estimated ``F_x`` and the gyro alone."""
    return yaw_inertia(params) * np.asarray(yaw_acc, float) + np.sum(np.asarray(wheel_y) * np.asarray(f_x), axis=-1)


def balance_lateral_velocity(c_alpha, m_total: float, f_y, v_x, yaw_rate, sum_x, n_wheels: int = 6):
    """The body's lateral velocity that makes the lateral forces balance the lateral specific force,
    ``sum_i C_alpha alpha_i = m f_y`` with ``alpha_i = -(v_y + x_i psi_dot) / |v_x|`` (eq. 2, 3 and 20
    at small angles): ``v_y = -(m f_y |v_x| / C_alpha + psi_dot sum_i x_i) / n``, m/s. ``f_y`` is the
    accelerometer's own reading (the tires' and the ground's forces; gravity is not among them)."""
    return -(m_total * np.asarray(f_y, float) * np.abs(v_x) / np.asarray(c_alpha, float)
             + np.asarray(yaw_rate, float) * sum_x) / n_wheels


def lateral_force(c_alpha, alpha):
    """Eq. (20): ``F_y = C_alpha alpha`` per wheel (eq. 2's sign convention), N."""
    return np.asarray(c_alpha, float) * np.asarray(alpha, float)
