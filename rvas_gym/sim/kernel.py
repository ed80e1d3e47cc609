"""The arithmetic of one physics substep, between PyBullet's state readout and its force inputs.

:func:`contact_math` turns what PyBullet returned this substep (wheel link states, joint states, the
ray batch) into what it must be sent (joint torques, one force per wheel in contact, the chassis
torque), updating the per-wheel record ``S``. It is pure: no PyBullet, no NumPy. The simulator
uses the C implementation in ``rvas_gym/sim/_kernel.c`` (the same statements, in the same order,
so both give bit-identical results) when it has been built, and this one otherwise; a test holds
them equal. :mod:`rvas_gym.sim.world` documents the model.

Layouts. ``P`` (``array('d')``, :func:`pack_params`) holds the parameters at the ``P_*`` indices;
``S`` (``array('d')`` of ``6 * S_STRIDE``) holds per wheel ``i`` the values at ``S_STRIDE * i +``
``S_*``. Terrain maps ``mu_map`` and ``rr_map`` are ``array('d')``, row-major ``(ny, nx)``.
"""

from __future__ import annotations

import math
from array import array

from rvas_gym.sim.motor import DCMotor, IdealMotor
from rvas_gym.sim.tire import implicit_contact_force
from rvas_gym.vehicle import DCMotorParams, IdealMotorParams, VehicleParams

# per-wheel record S
S_FX, S_FY, S_FZ, S_MZ, S_MRR, S_SLIP, S_TAN_ALPHA, S_VX, S_VY, S_MU, S_CONTACT, S_TORQUE, S_OMEGA = range(13)
S_STRIDE = 13

# parameters P
(P_R, P_KT, P_CT, P_CS, P_CA, P_A, P_VEPS, P_WEPS, P_MEX, P_MEY, P_DT, P_ROJ, P_JW, P_INV_MSHARE,
 P_X0, P_Y0, P_INV_RES, P_GNX, P_GNY, P_CHASSIS, P_KS, P_CD) = range(22)
P_PRELOAD = 22  # six values
P_NR = 28
P_MOTOR = 29  # 0 ideal, 1 DC
P_MOTOR_PARAMS = 30  # seven values
P_SIZE = 37

MOTOR_IDEAL, MOTOR_DC = 0, 1


def pack_params(params: VehicleParams, physics_dt: float, rays_per_wheel: int) -> array:
    """The parameter array ``P`` for a vehicle (terrain entries zero until :func:`set_grid`)."""
    p, tp = params, params.tire
    m_share = p.m_total / 6.0
    P = array("d", [0.0] * P_SIZE)
    P[P_R] = p.R
    P[P_KT] = tp.vertical_stiffness_n_m
    P[P_CT] = tp.vertical_damping_n_s_m
    P[P_CS] = tp.slip_stiffness_n
    P[P_CA] = tp.cornering_stiffness_n_rad
    P[P_A] = tp.contact_half_length_m
    P[P_VEPS] = tp.v_eps_m_s
    P[P_WEPS] = tp.omega_eps_rad_s
    P[P_MEX] = 1.0 / (p.R * p.R / p.J_w + 1.0 / m_share)
    P[P_MEY] = m_share
    P[P_DT] = physics_dt
    P[P_ROJ] = p.R / p.J_w
    P[P_JW] = p.J_w
    P[P_INV_MSHARE] = 1.0 / m_share
    P[P_CHASSIS] = 1.0 if p.drive_reaction == "chassis" else 0.0
    P[P_KS] = p.k_s
    P[P_CD] = p.c_d
    for i, v in enumerate(p.arm_preload_torques()):
        P[P_PRELOAD + i] = float(v)
    P[P_NR] = rays_per_wheel
    m = p.motor
    if isinstance(m, IdealMotorParams):
        P[P_MOTOR] = MOTOR_IDEAL
        vals = [m.max_torque_nm, m.max_power_w, m.max_speed_rad_s]
    elif isinstance(m, DCMotorParams):
        P[P_MOTOR] = MOTOR_DC
        vals = [m.supply_v, m.resistance_ohm, m.back_emf_v_s_rad, m.kt_rated_nm_a, m.kt_stall_nm_a, m.i_rated_a, m.i_stall_a]
    else:
        raise ValueError(f"unknown motor parameters {m!r}")
    for i, v in enumerate(vals):
        P[P_MOTOR_PARAMS + i] = float(v)
    return P


def set_grid(P: array, x0: float, y0: float, resolution: float, nx: int, ny: int) -> None:
    """Store a terrain grid's origin, cell size and shape in ``P``."""
    P[P_X0], P[P_Y0], P[P_INV_RES], P[P_GNX], P[P_GNY] = x0, y0, 1.0 / resolution, nx, ny


def new_record() -> array:
    """A zeroed per-wheel record ``S``."""
    return array("d", [0.0] * (6 * S_STRIDE))


def _motor_from_params(P) -> IdealMotor | DCMotor:
    q = [P[P_MOTOR_PARAMS + k] for k in range(7)]
    if int(P[P_MOTOR]) == MOTOR_IDEAL:
        return IdealMotor(IdealMotorParams(q[0], q[1], q[2]))
    return DCMotor(DCMotorParams(*q))


_motor_cache: dict[tuple, IdealMotor | DCMotor] = {}


def contact_math(states, joints, hits, cmd, P, S, mu_map, rr_map):
    """One substep's model arithmetic (see :mod:`rvas_gym.sim.world` for the model).

    :param states: ``getLinkStates`` of the six wheels with velocities.
    :param joints: ``getJointStates`` of the six arm joints then the six wheel joints.
    :param hits: ``rayTestBatch`` of the six ray fans, ``P[P_NR]`` rays each, wheel by wheel.
    :param cmd: six normalised motor commands.
    :returns: ``(joint_torques, applies, chassis_torque)``: twelve joint torques (arms, then
        wheels); ``(wheel, force, point)`` for each wheel in contact, world frame; the chassis's
        external torque, world frame.
    """
    key = tuple(P[P_MOTOR:P_SIZE])
    motor = _motor_cache.get(key)
    if motor is None:
        motor = _motor_cache[key] = _motor_from_params(P)
    motor_td = motor.torque_damping_scalar
    R = P[P_R]
    kt, ct, csl, cal, a_len = P[P_KT], P[P_CT], P[P_CS], P[P_CA], P[P_A]
    veps, weps = P[P_VEPS], P[P_WEPS]
    mex, mey, dt, roj, j_w = P[P_MEX], P[P_MEY], P[P_DT], P[P_ROJ], P[P_JW]
    inv_dt, inv_mshare, inv_mey = 1.0 / dt, P[P_INV_MSHARE], 1.0 / mey
    x0, y0, inv_res, gnx, gny = P[P_X0], P[P_Y0], P[P_INV_RES], int(P[P_GNX]), int(P[P_GNY])
    ks, cd = P[P_KS], P[P_CD]
    nr = int(P[P_NR])
    sqrt = math.sqrt
    lim2 = R * R
    # every joint turns about the chassis's y axis, so all wheel axes are the chassis's y axis
    qx, qy, qz, qw = states[0][1]
    ax = 2.0 * (qx * qy - qw * qz)
    ay = 1.0 - 2.0 * (qx * qx + qz * qz)
    az = 2.0 * (qy * qz + qw * qx)
    forces = [P[P_PRELOAD + i] - ks * joints[i][0] - cd * joints[i][1] for i in range(6)]
    applies = []
    mz_x = mz_y = mz_z = 0.0
    for i in range(6):
        o = S_STRIDE * i
        st = states[i]
        cx, cy, cz = st[0]
        wx, wy, wz = st[7]
        omega = wx * ax + wy * ay + wz * az
        S[o + S_OMEGA] = omega
        torque, damping = motor_td(cmd[i], joints[6 + i][1])
        # contact: the fan's hits, in order, form a polyline through the terrain's profile under
        # the wheel; the tire touches at the polyline's point closest to the centre
        best = lim2
        prev = None
        for h in hits[i * nr:i * nr + nr]:
            if h[0] < 0:
                prev = None
                continue
            hp = h[3]
            hx, hy, hz = hp
            dx, dy, dz = cx - hx, cy - hy, cz - hz
            d2 = dx * dx + dy * dy + dz * dz
            if d2 < best:
                best, qx, qy, qz = d2, hx, hy, hz
            if prev is not None:
                px_, py_, pz_ = prev
                sx, sy, sz = hx - px_, hy - py_, hz - pz_
                ss = sx * sx + sy * sy + sz * sz
                if ss > 0.0:
                    t = ((cx - px_) * sx + (cy - py_) * sy + (cz - pz_) * sz) / ss
                    if 0.0 < t < 1.0:
                        tx, ty, tz = px_ + t * sx, py_ + t * sy, pz_ + t * sz
                        dx, dy, dz = cx - tx, cy - ty, cz - tz
                        d2 = dx * dx + dy * dy + dz * dz
                        if d2 < best:
                            best, qx, qy, qz = d2, tx, ty, tz
            prev = hp
        if best >= lim2:
            for k in (S_FX, S_FY, S_FZ, S_MZ, S_MRR, S_SLIP, S_TAN_ALPHA, S_VX, S_VY, S_CONTACT):
                S[o + k] = 0.0
            if damping > 0.0:
                torque -= damping * dt * torque / (j_w + damping * dt)
            S[o + S_TORQUE] = torque
            forces.append(torque)
            continue
        dist = sqrt(best)
        pen = R - dist
        inv = 1.0 / dist
        nx_, ny_, nz_ = (cx - qx) * inv, (cy - qy) * inv, (cz - qz) * inv
        vx, vy, vz = st[6]
        fz = kt * pen - ct * (vx * nx_ + vy * ny_ + vz * nz_)
        if fz < 0.0:
            fz = 0.0
        # contact frame: heading = axis x normal, lateral = normal x heading
        hx_, hy_, hz_ = ay * nz_ - az * ny_, az * nx_ - ax * nz_, ax * ny_ - ay * nx_
        inv = 1.0 / sqrt(hx_ * hx_ + hy_ * hy_ + hz_ * hz_)
        hx_, hy_, hz_ = hx_ * inv, hy_ * inv, hz_ * inv
        lx, ly, lz = ny_ * hz_ - nz_ * hy_, nz_ * hx_ - nx_ * hz_, nx_ * hy_ - ny_ * hx_
        v_x = vx * hx_ + vy * hy_ + vz * hz_
        v_y = vx * lx + vy * ly + vz * lz
        px, py, pz = cx - R * nx_, cy - R * ny_, cz - R * nz_
        ci = int((px - x0) * inv_res + 0.5)
        cj = int((py - y0) * inv_res + 0.5)
        ci = 0 if ci < 0 else (gnx - 1 if ci >= gnx else ci)
        cj = 0 if cj < 0 else (gny - 1 if cj >= gny else cj)
        cell = cj * gnx + ci
        mu = mu_map[cell]
        mu_fz = mu * fz
        # rolling resistance: F_z's point of action shifted forward by e = f_rr R fade(omega)
        fade = omega / weps
        fade = 1.0 if fade > 1.0 else (-1.0 if fade < -1.0 else fade)
        e = rr_map[cell] * R * fade
        m_rr = -e * fz
        r_omega = R * omega
        s_x = r_omega - v_x
        ar = r_omega if r_omega > 0.0 else -r_omega
        av = v_x if v_x > 0.0 else -v_x
        den_x = ar if ar > av else av
        if den_x < veps:
            den_x = veps
        den_y = av if av > veps else veps
        # the hub's acceleration from everything but this tire, from the last substep
        if S[o + S_CONTACT] != 0.0:
            a_x = (v_x - S[o + S_VX]) * inv_dt - S[o + S_FX] * inv_mshare
            a_y = (v_y - S[o + S_VY]) * inv_dt - S[o + S_FY] * inv_mey
        else:
            a_x = a_y = 0.0
        # Fiala combined slip, semi-implicit
        f_x, f_y, trail = implicit_contact_force(s_x, v_y, roj * (torque + m_rr), den_x, den_y, mu_fz, csl, cal,
                                                 a_len, mex, mey, dt, a_x, a_y)
        mz = -trail * f_y
        if damping > 0.0:
            # motor speed dependence, backward Euler: T = T(omega) - b (omega' - omega)
            torque -= damping * dt * (torque + m_rr - R * f_x) / (j_w + damping * dt)
        S[o + S_FX], S[o + S_FY], S[o + S_FZ], S[o + S_MZ], S[o + S_MRR] = f_x, f_y, fz, mz, m_rr
        S[o + S_SLIP], S[o + S_TAN_ALPHA], S[o + S_VX], S[o + S_VY] = s_x / den_x, -v_y / den_y, v_x, v_y
        S[o + S_MU], S[o + S_CONTACT], S[o + S_TORQUE] = mu, 1.0, torque
        forces.append(torque)
        applies.append((
            i,
            (f_x * hx_ + f_y * lx + fz * nx_, f_x * hy_ + f_y * ly + fz * ny_, f_x * hz_ + f_y * lz + fz * nz_),
            (px + e * hx_, py + e * hy_, pz + e * hz_),
        ))
        mz_x += mz * nx_
        mz_y += mz * ny_
        mz_z += mz * nz_
    if P[P_CHASSIS] != 0.0:
        # the drive torque's reaction goes to the chassis, not the arm: an arm torque of +T
        # (reaction -T on the chassis) cancels the wheel motor's -T on the arm
        for i in range(6):
            forces[i] += forces[6 + i]
    return forces, applies, (mz_x, mz_y, mz_z)
