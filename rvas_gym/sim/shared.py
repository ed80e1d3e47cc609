"""N worlds of one PyBullet client, stepped together: the substep loop (:func:`substep_runner`),
the control step of every world at once (:func:`step_shared`, the one stepping loop: a world alone
in its client is the case N = 1) and the ground truth of all of them as one
:class:`~rvas_gym.state.BatchTruth` (:func:`batch_truth_arrays`).

The loop calls PyBullet's hot-loop functions (``getLinkStates``, ``getJointStates``,
``applyExternalForce``, ``applyExternalTorque``, ``setJointMotorControlArray``,
``stepSimulation``), and the truth its reads, through each world's
:attr:`~rvas_gym.sim.world.World.bullet`: the
``pybullet`` module, or what a caller puts there to watch them (the benchmark's recorder of the
bare floor).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from rvas_gym.models.motor import IdealMotor
from rvas_gym.sim import kernel
from rvas_gym.state import BatchTruth, TruthState
from rvas_gym.vehicle import N_WHEELS

if TYPE_CHECKING:
    from rvas_gym.sim.world import World


def substep_runner(worlds: Sequence[World]):
    """``run(k)``: ``k`` physics substeps of ``worlds`` (one client): each world's
    :meth:`World.apply_substep`, then one ``stepSimulation``. With the C kernel the loop itself runs
    in C (``_kernel.substeps``: the same PyBullet calls with the same arguments, no Python between
    them); with the Python kernel, in Python."""
    cid = worlds[0]._cid
    if all(w.kernel == "c" for w in worlds):
        from rvas_gym.sim import _kernel

        plans = tuple(w._substep_plan() for w in worlds)
        step, kw = worlds[0].bullet.stepSimulation, {"physicsClientId": cid}
        return lambda k: _kernel.substeps(plans, step, kw, k) if k > 0 else None

    def run(k: int) -> None:
        for _ in range(k):
            for w in worlds:
                w.apply_substep()
            worlds[0].bullet.stepSimulation(physicsClientId=cid)

    return run

def step_shared(worlds: Sequence[World], commands, samples: int) -> list[BatchTruth]:
    """Advance every world of one shared PyBullet client by a control step, together: each world's
    :meth:`World.apply_substep`, then one ``stepSimulation`` for all, per physics substep. The
    result for world ``i`` is what ``worlds[i].step_sampled(commands[i], samples)`` gives a world
    with a client of its own (vehicles in different slots never touch, and Bullet solves each
    vehicle's contacts and joints as its own island: the trajectories agree to rounding, 3e-15 m
    after 4 s in the test).

    Returns one :class:`~rvas_gym.state.BatchTruth` per sample, oldest first (row ``i`` is world
    ``i``'s truth at that instant).

    :param worlds: worlds built with the same ``client`` (and the same physics and control steps).
    :param commands: ``(len(worlds), 6)`` normalised motor commands; clipped to ``[-1, 1]``.
    :param samples: truth samples per control step (it must divide the substeps).
    """
    if not worlds:
        return []
    first = worlds[0]
    client = first._client
    for w in worlds:
        w._require_open()
        if w._client is not client or w._owns_client and len(worlds) > 1:
            raise ValueError("step_shared needs worlds that share one client (built with client=...)")
        if w.n_substeps != first.n_substeps:
            raise ValueError("step_shared needs worlds with the same physics and control steps")
    u = np.asarray(commands, dtype=float)
    if u.shape != (len(worlds), N_WHEELS):
        raise ValueError(f"commands must have shape ({len(worlds)}, 6), got {u.shape}")
    if not np.all(np.isfinite(u)):
        bad = sorted(set(np.nonzero(~np.isfinite(u))[0].tolist()))
        raise ValueError(f"commands of world(s) {bad} are not finite")
    n = first.n_substeps
    if not (isinstance(samples, (int, np.integer)) and samples >= 1 and n % samples == 0):
        raise ValueError(f"samples={samples!r} must divide the {n} physics substeps of a control step")
    for w, row in zip(worlds, np.clip(u, -1.0, 1.0)):
        w._command = row.tolist()
    cid = first._cid
    per = n // samples
    out: list[BatchTruth] = []
    run = substep_runner(worlds)
    for _ in range(samples):
        run(per - 1)
        for w in worlds:
            w._base_vel_prev = w.bullet.getBaseVelocity(w.body, physicsClientId=cid)[0]
        run(1)
        for w in worlds:
            w.time += per * w.physics_dt
        out.append(batch_truth_arrays(worlds))
    for w, (x, y) in zip(worlds, out[-1].position[:, :2].tolist()):
        w._follow(x, y)
    return out

def batch_truth(worlds: Sequence[World]) -> list[TruthState]:
    """The ground truth of several worlds of one client at once (:meth:`World.truth` is this for
    one world): :func:`batch_truth_arrays`' rows, each vehicle's record equal to the one it gets
    alone (test-checked)."""
    if not worlds:
        return []
    bt = batch_truth_arrays(worlds)
    return [bt.row(i) for i in range(len(worlds))]

def _truth_compiled(worlds, pos, orn, lin, ang, rot, rpy, links, joints) -> BatchTruth:
    """:func:`batch_truth_arrays`' arithmetic in C on its PyBullet reads: one buffer, the fields its
    views (the DC motor's current, a model of its own, filled in here)."""
    from rvas_gym.sim import _kernel

    n = len(worlds)
    buf = np.empty((n, _kernel.TRUTH_WIDTH))
    bus = IdealMotor.bus_voltage_v
    _kernel.truth(tuple((pos[i], orn[i], lin[i], ang[i], rot[i], rpy[i], links[i], joints[i], w._S, w._base_vel_prev,
                         float(w.physics_dt), float(w.time), tuple(w.params.theta_static.tolist()),
                         bus if isinstance(w.motor, IdealMotor) else 0.0) for i, w in enumerate(worlds)), buf)
    fields, o = {}, 0
    for name, width in _kernel.TRUTH_LAYOUT:
        fields[name] = buf[:, o] if width == 1 else buf[:, o:o + width]
        o += width
    fields["contact"] = fields["contact"] != 0.0
    for i, w in enumerate(worlds):
        if not isinstance(w.motor, IdealMotor):
            fields["motor_current"][i] = w._motor_current(np.asarray(w._command), fields["motor_torque"][i],
                                                          fields["wheel_rate"][i])
    return BatchTruth(**fields)

def batch_truth_arrays(worlds: Sequence[World], compiled: bool | None = None) -> BatchTruth:
    """The ground truth of several worlds of one client as one :class:`~rvas_gym.state.BatchTruth`:
    the PyBullet reads per vehicle, the arithmetic once over all of them. Nothing writes to its
    arrays afterwards.

    :param compiled: the arithmetic in C (``_kernel.truth``, into one ``(N, TRUTH_WIDTH)`` buffer of
        which the fields are views) or in NumPy (the reference); ``None``: C where every world
        runs the C kernel. The two agree to rounding (the matrix-vector products' summation order).
    """
    n = len(worlds)
    if n == 0:
        raise ValueError("batch_truth_arrays needs at least one world")
    if compiled is None:
        compiled = all(w.kernel == "c" for w in worlds)
    cid = worlds[0]._cid
    pos, orn, lin, ang, rot, rpy, wvel, jq, jqd = ([] for _ in range(9))
    b = worlds[0].bullet  # the reads count in a benchmark's floor, as the substeps' do
    getpos, getvel, getlinks, getjoints = (b.getBasePositionAndOrientation, b.getBaseVelocity, b.getLinkStates,
                                           b.getJointStates)
    matrix, euler = b.getMatrixFromQuaternion, b.getEulerFromQuaternion
    for w in worlds:
        w._require_open()
        body = w.body
        p, o = getpos(body, physicsClientId=cid)
        v, a = getvel(body, physicsClientId=cid)
        states = getlinks(body, w.wheel_joints, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=cid)
        joints = getjoints(body, w._joints, physicsClientId=cid)
        pos.append(p), orn.append(o), lin.append(v), ang.append(a)
        rot.append(matrix(o, physicsClientId=cid))
        rpy.append(euler(o, physicsClientId=cid))
        if compiled:
            wvel.append(states), jq.append(joints)
        else:
            wvel.append([st[7] for st in states])
            jq.append([j[0] for j in joints])
            jqd.append([j[1] for j in joints])
    if compiled:
        return _truth_compiled(worlds, pos, orn, lin, ang, rot, rpy, wvel, jq)
    R = np.array(rot).reshape(n, 3, 3)
    omega = (np.array(wvel) @ R[:, :, 1, None])[:, :, 0]
    rec = np.stack([np.frombuffer(w._S, dtype=np.float64).reshape(N_WHEELS, kernel.S_STRIDE) for w in worlds])
    dts = np.array([w.physics_dt for w in worlds])
    omega_dot = (omega - rec[:, :, kernel.S_OMEGA]) / dts[:, None]
    lin_a = np.array(lin)
    accel_world = (lin_a - np.array([w._base_vel_prev for w in worlds])) / dts[:, None]
    RT = np.transpose(R, (0, 2, 1))
    vel_b = (RT @ lin_a[:, :, None])[:, :, 0]  # R^T v per vehicle, as World.truth computes it
    acc_b = (RT @ accel_world[:, :, None])[:, :, 0]
    ang_b = (RT @ np.array(ang)[:, :, None])[:, :, 0]
    q, qd = np.array(jq), np.array(jqd)
    wheel_rate = qd[:, 6:]
    torque = rec[:, :, kernel.S_TORQUE].copy()
    current = np.empty((n, N_WHEELS))
    for i, w in enumerate(worlds):
        current[i] = w._motor_current(np.asarray(w._command), torque[i], wheel_rate[i])
    theta = np.array([w.params.theta_static for w in worlds], dtype=float).reshape(n, -1)
    return BatchTruth(
        slip_ratio=rec[:, :, kernel.S_SLIP].copy(), slip_angle=np.arctan(rec[:, :, kernel.S_TAN_ALPHA]),
        longitudinal_force=rec[:, :, kernel.S_FX].copy(), lateral_force=rec[:, :, kernel.S_FY].copy(),
        vertical_force=rec[:, :, kernel.S_FZ].copy(), aligning_torque=rec[:, :, kernel.S_MZ].copy(),
        rolling_resistance_torque=rec[:, :, kernel.S_MRR].copy(), omega=omega, omega_dot=omega_dot,
        wheel_angle=q[:, 6:], wheel_rate=wheel_rate, wheel_velocity_x=rec[:, :, kernel.S_VX].copy(),
        wheel_velocity_y=rec[:, :, kernel.S_VY].copy(), mu=rec[:, :, kernel.S_MU].copy(),
        contact=rec[:, :, kernel.S_CONTACT] != 0.0, arm_angle=theta + q[:, :6], arm_rate=qd[:, :6],
        motor_torque=torque, motor_current=current, time=np.array([float(w.time) for w in worlds]),
        position=np.array(pos), orientation=np.array(orn), rpy=np.array(rpy), velocity=vel_b, acceleration=acc_b,
        angular_velocity=ang_b,
        # a wheel off the ground keeps its hole in the record (it lands in it), the truth reads none
        sinkage=np.where(rec[:, :, kernel.S_CONTACT] != 0.0, rec[:, :, kernel.S_SINK], 0.0),
    )
