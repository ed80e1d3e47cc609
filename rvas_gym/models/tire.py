"""Tire laws: slip (eq. 2), the brush (Fiala) tire in combined slip, rolling resistance.

Pure functions, no PyBullet: the simulator's substep (:mod:`rvas_gym.sim.kernel` and its C mirror)
and the estimator both import them. :func:`brush_secant` is the one definition of the tire law;
everything else here is built on it.

The paper models its tires with Fiala's model (section 2.1, Fig. 4): the brush model with a
parabolic contact-pressure distribution. In combined slip we follow Pacejka's brush model (*Tire
and Vehicle Dynamics*, section 3.2.2): in the adhesion zone the bristles deflect along the
*stiffness-weighted* slip, in the sliding zone the shear is ``mu q`` along the *sliding velocity*,
and the split between the zones follows from the pressure. Forces in the tire's contact frame
(``x`` along the wheel's heading, ``y`` along its spin axis, ``z`` along the ground normal)::

    s_x     = R omega - v_x                    sliding (slip) velocity of the tread, along x
    s_y     = -v_y                             ... along y (the force opposes the drift)
    den_x   = max(|R omega|, |v_x|, v_eps),  den_y = max(|v_x|, v_eps)
    lambda  = s_x / den_x,  tan_a = s_y / den_y                            eq. (2)
    phi     = |(C_s lambda, C_alpha tan_a)|      stiffness-weighted slip, N
    theta   = phi / (3 mu F_z)                   (theta >= 1: the whole patch slides)
    F_adh   = (1 - theta)^2 (C_s lambda, C_alpha tan_a)       adhesion zone
    F_sl    = mu F_z theta^2 (3 - 2 theta) (s_x, s_y) / |s|   sliding zone, opposing the sliding
    F       = F_adh + F_sl                       (theta < 1);   mu F_z (s_x, s_y) / |s|  (theta >= 1)
    M_z     = a l^2 (phi_y (1 - 4 l / 3) - 3 mu F_z theta^2 s_y / |s|),  l = 1 - theta   (0 once sliding)

With a parabolic pressure ``q(u) = 6 F_z u (1 - u)`` over the patch (``u`` from the leading edge),
the adhesion zone ends at ``u = 1 - theta``; integrating the two zones' shear (and its moment about
the patch centre, lever ``a (1 - 2 u)``, for ``M_z``) gives the expressions above, and
``|F_adh| + |F_sl| = mu F_z (1 - (1 - theta)^3)``, which is Fiala's force: for pure longitudinal or
pure lateral slip (where the two directions coincide) the law is exactly Fiala's, with the small-slip
limits ``F_x = C_s lambda``, ``F_y = C_alpha tan(alpha)`` and trail ``a / 3`` (pure side slip:
``M_z = -t F_y`` with Fiala's ``t = a (1 - theta)^3 / (3 - 3 theta + theta^2)``). In combined slip the
resultant never exceeds ``mu F_z`` (the friction circle holds exactly, with equality once sliding),
and a fully sliding tire (a locked wheel, a wheel spinning in place) pushes exactly against its
sliding velocity, as Coulomb friction does. Nothing is divided by a vanishing quantity (Fiala's
trail ``theta (1 - theta)^3 / (1 - (1 - theta)^3)`` has a removable singularity at ``theta -> 0``
that rounds to ``0 / 0``), so the law is finite for every finite input, exact zeros and denormals
included.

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


def brush_secant(
    s_x: float,
    v_y: float,
    den_x: float,
    den_y: float,
    mu_fz: float,
    slip_stiffness: float,
    cornering_stiffness: float,
    contact_half_length: float,
) -> tuple[float, float, float]:
    """The combined-slip brush law (module docstring) as secant stiffnesses: ``(k_x, k_y, t)``.

    The tire force is ``F_x = k_x s_x``, ``F_y = -k_y v_y`` and ``M_z = -t F_y`` (``t`` the
    effective pneumatic trail, ``a / 3`` at small slip, negative in strongly combined slip), with
    ``k_x = (1 - theta)^2 C_s / den_x + F_sl / |s|`` and ``k_y = (1 - theta)^2 C_alpha / den_y +
    F_sl / |s|`` (``F_sl`` the sliding zone's force, ``|s| = |(s_x, v_y)|``). Both are finite and
    non-negative for every finite input (``k <= C / den + phi / (3 |s|)``, and ``phi / |s|`` is
    bounded by the stiffnesses over the denominators), so the products stay within the friction
    circle. This form is what the semi-implicit step needs (:func:`implicit_contact_force`); it is
    scalar and plain Python because the physics substep calls it (the C kernel mirrors it
    statement for statement).

    :param s_x: slip velocity ``R omega - v_x``, m/s.
    :param v_y: lateral velocity of the wheel centre, m/s.
    :param den_x: slip-ratio denominator ``max(|R omega|, |v_x|, v_eps)`` (eq. 2), m/s, > 0.
    :param den_y: slip-angle denominator ``max(|v_x|, v_eps)``, m/s, > 0.
    :param mu_fz: friction times load, ``mu F_z``, N (``<= 0``: no force).
    :param slip_stiffness: ``C_s``, N per unit slip ratio.
    :param cornering_stiffness: ``C_alpha``, N/rad.
    :param contact_half_length: ``a``, m.
    """
    if mu_fz <= 0.0:
        return 0.0, 0.0, 0.0
    ax_ = s_x if s_x > 0.0 else -s_x
    ay_ = v_y if v_y > 0.0 else -v_y
    m = ax_ if ax_ > ay_ else ay_
    if m == 0.0:
        return slip_stiffness / den_x, cornering_stiffness / den_y, contact_half_length / 3.0
    # the sliding direction, scaled so that neither denormals nor huge values under- or overflow
    ux, uy = s_x / m, v_y / m
    n = math.sqrt(ux * ux + uy * uy)
    speed = m * n
    cx = slip_stiffness / den_x
    cy = cornering_stiffness / den_y
    rx = cx * ux if ux > 0.0 else -cx * ux
    ry = cy * uy if uy > 0.0 else -cy * uy
    if rx < ry:
        rx, ry = ry, rx
    q = ry / rx if rx > 0.0 else 0.0
    r = rx * math.sqrt(1.0 + q * q) / n  # phi / |s|, without underflow
    theta = r * speed / (3.0 * mu_fz)
    if theta >= 1.0:
        k = mu_fz / speed
        return k, k, 0.0
    lam = 1.0 - theta
    g = lam * lam
    k_s = theta * (3.0 - 2.0 * theta) * r / 3.0
    k_y = g * cy + k_s
    return g * cx + k_s, k_y, contact_half_length * g * (theta * r + cy * (4.0 * lam / 3.0 - 1.0)) / k_y


def fiala_forces(r_omega, v_x, v_y, fz, mu, tire):
    """Steady-state tire forces of the brush law (module docstring), vectorised over wheels.

    All array arguments broadcast together.

    :param r_omega: tread speed ``R omega``, m/s.
    :param v_x: wheel-centre velocity along the wheel's heading, m/s.
    :param v_y: wheel-centre velocity along the spin axis (left), m/s.
    :param fz: vertical load ``F_z``, N (loads <= 0 give zero force).
    :param mu: tire-road friction coefficient.
    :param tire: a :class:`~rvas_gym.vehicle.TireParams` (``C_s``, ``C_alpha``, ``a``, ``v_eps``).
    :returns: ``(F_x, F_y, M_z)`` in N, N, N m.
    """
    r_omega, v_x, v_y, fz, mu = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (r_omega, v_x, v_y, fz, mu)))
    out = np.empty((3,) + r_omega.shape)
    veps = tire.v_eps_m_s
    for idx in np.ndindex(r_omega.shape):
        ro, vx, vy = float(r_omega[idx]), float(v_x[idx]), float(v_y[idx])
        s_x = ro - vx
        den_x = max(abs(ro), abs(vx), veps)
        den_y = max(abs(vx), veps)
        mu_fz = float(mu[idx]) * max(float(fz[idx]), 0.0)
        k_x, k_y, t = brush_secant(s_x, vy, den_x, den_y, mu_fz, tire.slip_stiffness_n,
                                   tire.cornering_stiffness_n_rad, tire.contact_half_length_m)
        f_y = -k_y * vy
        out[(0,) + idx], out[(1,) + idx], out[(2,) + idx] = k_x * s_x, f_y, -t * f_y
    if r_omega.ndim == 0:
        return float(out[0]), float(out[1]), float(out[2])
    return out[0], out[1], out[2]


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
    the slip velocity *at the end of the step*, with the brush law's secant stiffnesses
    (:func:`brush_secant`, ``F_x = k_x s_x``, ``F_y = -k_y v_y``) frozen over it. Predicting
    ``s_x' = s_x + dt (drive_accel - hub_accel_x - F_x / m_eff_x)``::

        F_x = k_x (s_x + dt (drive_accel - hub_accel_x)) / (1 + k_x dt / m_eff_x)
        F_y = -k_y (v_y + dt hub_accel_y) / (1 + k_y dt / m_eff_y)

    ``drive_accel = R (T + M_rr) / J_w`` is what the wheel's torques do to the slip velocity;
    ``hub_accel_*`` is the hub's acceleration from everything but this tire (the simulator takes it
    from the previous physics step); ``1 / m_eff_x = R^2 / J_w + 1 / m_share`` and ``m_eff_y`` is
    the hub's lateral mass (:attr:`~rvas_gym.vehicle.VehicleParams.lateral_hub_mass`: the chassis
    rolls under lateral forces, so the hub is lighter sideways than its share of the mass; taken
    heavier than it is, the previous step's hub acceleration would feed the force back with a gain
    above one and the force would alternate sign every step). When that
    prediction holds (steady driving, steady acceleration) the force is exactly the brush force at
    the end-of-step slip; in transients it never overshoots the slip's zero crossing, so the wheel
    neither chatters nor creeps. The result is finally held inside the friction circle.

    :returns: ``(F_x, F_y, trail)``.
    """
    k_x, k_y, trail = brush_secant(slip_vel_x, v_y, denom_x, denom_y, mu_fz, slip_stiffness,
                                   cornering_stiffness, contact_half_length)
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
    fade = np.minimum(np.maximum(np.asarray(omega, float) / omega_eps, -1.0), 1.0)  # np.clip's, cheaper
    return -np.asarray(coefficient, float) * np.maximum(np.asarray(fz, float), 0.0) * radius * fade
