"""Fiala combined-slip tire model: pure functions, vectorised over wheels.

The paper models its tires with Fiala's model (section 2.1, Fig. 4). Fiala's model is the brush
model with a parabolic contact-pressure distribution; we use it in its combined-slip form, which
keeps the resultant tire force inside the friction circle at every combination of slips (Chrono's
``ChFialaTire`` evaluates ``F_x`` and ``F_y`` independently and can exceed it).

Equations (all forces in the tire's contact frame: ``x`` along the wheel's heading, ``y`` along its
spin axis, ``z`` along the ground normal)::

    lambda   = (R omega - v_x) / max(|R omega|, |v_x|, v_eps)         slip ratio, eq. (2)
    tan_a    = -v_y / max(|v_x|, v_eps)                               alpha = atan(tan_a), eq. (2)
    phi_x    = C_s lambda,  phi_y = C_alpha tan_a,  phi = |(phi_x, phi_y)|
    theta    = phi / (3 mu F_z)
    F        = mu F_z (1 - (1 - theta)^3)        if theta < 1, else mu F_z
    (F_x, F_y) = F (phi_x, phi_y) / phi
    M_z      = -t F_y,  t = a theta (1 - theta)^3 / (1 - (1 - theta)^3)   (0 once sliding)

``F`` is the Fiala lateral force ``mu F_z (1 - H^3)`` with ``H = 1 - theta`` (for pure side slip it
is exactly Fiala's ``F_y``); the same brush characteristic is used along the combined slip vector,
so ``|F_xy| <= mu F_z`` holds by construction. Small-slip limits: ``F_x = C_s lambda``,
``F_y = C_alpha alpha``, pneumatic trail ``a / 3``.

Signs. ``alpha`` follows eq. (2): ``alpha = -atan(v_y / v_x)``, so a wheel drifting left
(``v_y > 0``) has a negative slip angle and feels a force to the right: ``F_y = +C_alpha alpha``
at small slip. The paper's eq. (20) writes ``F_y = -C_alpha alpha``, the form that belongs to the
SAE convention ``alpha = +atan(v_y / v_x)``; the two agree on the force, which always opposes the
side slip.

Regularisation. The slip denominators are bounded below by ``v_eps`` so that slip stays finite at
standstill (a wheel spun up from rest has ``lambda -> (R omega) / v_eps`` until ``R omega`` exceeds
``v_eps``, then ``lambda = 1``). The simulator integrates these forces semi-implicitly
(:func:`implicit_contact_force`) so that the stiff low-speed slip dynamics stay stable and do not
creep at the physics step.

Rolling resistance is a moment ``-f_rr F_z R`` opposing the wheel's spin
(:func:`rolling_resistance_moment`), faded to zero below ``omega_eps`` so a wheel at rest feels none.
"""

from __future__ import annotations

import math

import numpy as np


def slip_ratio(omega, radius, v_x, v_eps):
    """Slip ratio of eq. (2): ``(R omega - v_x) / max(|R omega|, |v_x|, v_eps)``.

    Positive when driving (``R omega > v_x``, denominator ``R omega``), negative when braking
    (denominator ``v_x``), bounded by 1 in magnitude while wheel and ground move the same way.

    :param omega: wheel spin rate, rad/s.
    :param radius: rolling radius ``R``, m.
    :param v_x: wheel-centre velocity along the wheel's heading, m/s.
    :param v_eps: regularisation speed, m/s (denominator floor at standstill).
    """
    r_omega = np.asarray(omega, dtype=float) * radius
    v_x = np.asarray(v_x, dtype=float)
    denom = np.maximum(np.maximum(np.abs(r_omega), np.abs(v_x)), v_eps)
    return (r_omega - v_x) / denom


def slip_angle(v_x, v_y, v_eps):
    """Slip angle of eq. (2): ``alpha = -atan(v_y / max(|v_x|, v_eps))``, rad.

    :param v_x: wheel-centre velocity along the wheel's heading, m/s.
    :param v_y: wheel-centre velocity along the wheel's spin axis (left), m/s.
    :param v_eps: regularisation speed, m/s.
    """
    v_x = np.asarray(v_x, dtype=float)
    return -np.arctan(np.asarray(v_y, dtype=float) / np.maximum(np.abs(v_x), v_eps))


def fiala_forces(slip, tan_alpha, fz, mu, slip_stiffness, cornering_stiffness, contact_half_length):
    """Fiala combined-slip forces and self-aligning torque (module docstring for the equations).

    All array arguments broadcast together.

    :param slip: slip ratio ``lambda`` (eq. 2).
    :param tan_alpha: tangent of the slip angle, ``tan(alpha)``.
    :param fz: vertical load ``F_z``, N (loads <= 0 give zero force).
    :param mu: tire-road friction coefficient.
    :param slip_stiffness: ``C_s``, N per unit slip.
    :param cornering_stiffness: ``C_alpha``, N/rad.
    :param contact_half_length: contact half length ``a``, m.
    :returns: ``(F_x, F_y, M_z)`` in N, N, N m.
    """
    slip, tan_alpha, fz, mu = np.broadcast_arrays(
        np.asarray(slip, float), np.asarray(tan_alpha, float), np.asarray(fz, float), np.asarray(mu, float)
    )
    phi_x = slip_stiffness * slip
    phi_y = cornering_stiffness * tan_alpha
    phi = np.hypot(phi_x, phi_y)
    mu_fz = mu * np.maximum(fz, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = np.where(mu_fz > 0, phi / (3.0 * mu_fz), np.inf)
        sliding = theta >= 1.0
        th = np.where(sliding, 1.0, theta)
        one_minus_cubed = (1.0 - th) ** 3
        force = np.where(sliding, mu_fz, mu_fz * (1.0 - one_minus_cubed))
        trail = np.where(
            sliding | (th <= 0.0), 0.0, contact_half_length * th * one_minus_cubed / (1.0 - one_minus_cubed)
        )
        # the trail's limit at theta -> 0 is a/3
        trail = np.where(th <= 0.0, contact_half_length / 3.0, trail)
        scale = np.where(phi > 0.0, force / phi, 0.0)
    scale = np.where(mu_fz > 0, scale, 0.0)
    fx = scale * phi_x
    fy = scale * phi_y
    mz = -trail * fy
    return fx, fy, mz


def fiala_secant(phi: float, mu_fz: float, contact_half_length: float) -> tuple[float, float]:
    """Scalar core of :func:`fiala_forces` for the physics substep: ``(F / phi, trail)``.

    ``F / phi`` is the secant of the brush characteristic, in [0, 1]; multiply the slip vector
    ``(phi_x, phi_y)`` by it to get the forces. ``trail`` is the pneumatic trail ``t``
    (``M_z = -t F_y``).
    """
    if mu_fz <= 0.0:
        return 0.0, 0.0
    theta = phi / (3.0 * mu_fz)
    if theta >= 1.0:
        return mu_fz / phi, 0.0
    if theta <= 0.0:
        return 1.0, contact_half_length / 3.0
    omc = 1.0 - theta
    omc3 = omc * omc * omc
    force = mu_fz * (1.0 - omc3)
    return force / phi, contact_half_length * theta * omc3 / (1.0 - omc3)


def implicit_contact_force(
    slip_vel_x: float,
    v_y: float,
    drive_accel: float,
    denom_x: float,
    denom_y: float,
    mu_fz: float,
    slip_stiffness: float,
    cornering_stiffness: float,
    contact_half_length: float,
    m_eff_x: float,
    m_eff_y: float,
    dt: float,
    hub_accel_x: float = 0.0,
    hub_accel_y: float = 0.0,
) -> tuple[float, float, float]:
    """Tire force integrated semi-implicitly over one physics step (the reference for the hot loop).

    At low speed the slip dynamics are far stiffer than any affordable physics step (for the RVAS
    wheel, ``R^2 C_s / (J_w v)`` is 5,000 1/s at 1 m/s). The force is therefore evaluated against
    the slip velocity *at the end of the step*, with the Fiala secant stiffness frozen over it:
    writing ``F_x = K_x s_x`` with ``s_x = R omega - v_x`` and ``K_x = g C_s / denom_x``
    (``g = F / phi``), and predicting
    ``s_x' = s_x + dt (drive_accel - hub_accel_x - F_x / m_eff_x)``::

        F_x = K_x (s_x + dt (drive_accel - hub_accel_x)) / (1 + K_x dt / m_eff_x)
        F_y = -K_y (v_y + dt hub_accel_y) / (1 + K_y dt / m_eff_y),   K_y = g C_alpha / denom_y

    ``drive_accel = R (T + M_rr) / J_w`` is what the wheel's torques do to the slip velocity;
    ``hub_accel_*`` is the hub's acceleration from everything but this tire (the simulator takes it
    from the previous physics step); ``1 / m_eff_x = R^2 / J_w + 1 / m_share``. When that
    prediction holds (steady driving, steady acceleration) the force is exactly the Fiala force at
    the end-of-step slip; in transients it never overshoots the slip's zero crossing, so the wheel
    neither chatters nor creeps. The result is finally held inside the friction circle.

    :returns: ``(F_x, F_y, trail)``.
    """
    phi_x = slip_stiffness * slip_vel_x / denom_x
    phi_y = -cornering_stiffness * v_y / denom_y
    phi = math.sqrt(phi_x * phi_x + phi_y * phi_y)
    g, trail = fiala_secant(phi, mu_fz, contact_half_length)
    k_x = g * slip_stiffness / denom_x
    k_y = g * cornering_stiffness / denom_y
    fx = k_x * (slip_vel_x + dt * (drive_accel - hub_accel_x)) / (1.0 + k_x * dt / m_eff_x)
    fy = -k_y * (v_y + dt * hub_accel_y) / (1.0 + k_y * dt / m_eff_y)
    f2 = fx * fx + fy * fy
    if f2 > mu_fz * mu_fz:
        s = mu_fz / math.sqrt(f2)
        fx *= s
        fy *= s
    return fx, fy, trail


def rolling_resistance_moment(fz, omega, radius, coefficient, omega_eps):
    """Rolling-resistance moment about the spin axis, N m: ``-f_rr F_z R clip(omega/omega_eps, -1, 1)``."""
    fade = np.clip(np.asarray(omega, float) / omega_eps, -1.0, 1.0)
    return -np.asarray(coefficient, float) * np.maximum(np.asarray(fz, float), 0.0) * radius * fade
