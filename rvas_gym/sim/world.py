"""The PyBullet world: one client, one vehicle, one terrain, a fixed physics step.

Per physics substep (:func:`rvas_gym.sim.shared.substep_runner`, the hot loop of the whole package):

1. one ``getLinkStates`` (six wheels, with velocities and forward kinematics: the wheels' state
   now, not as Bullet cached it before the last step's integration) and one ``getJointStates`` (twelve joints);
2. contact from the terrain's heights (:func:`rvas_gym.sim.kernel.profile_contact`): the wheel
   plane's cut through the heightfield over the tire's footprint is an exact polyline (its vertices
   are where the cut crosses the cells' edges, so every edge of the terrain under the tire, a
   step's corner included, is one of them); the tire touches at the polyline's point ``q`` closest
   to the wheel centre ``c``, with deflection ``R - |c - q|`` and normal along ``c - q``. A wheel
   rolling onto a step meets its corner ahead of its centre, its normal tilts back continuously,
   and it climbs; on a plane the contact is exact. No ray is cast: the kernel reads the
   terrain's own height map;
3. tire vertical force ``F_z = max(0, k_t delta - c_t (v . n))`` (carcass stiffness and damping);
4. tire forces from the Fiala combined-slip model (:mod:`rvas_gym.models.tire`), integrated
   semi-implicitly (:func:`~rvas_gym.models.tire.implicit_contact_force`) with the local friction
   coefficient; rolling resistance as a forward shift ``f_rr R`` of the vertical force's point of
   action (the moment ``-f_rr R F_z`` about the spin axis, the physical mechanism);
5. one ``applyExternalForce`` per wheel at ``c - R n`` (so the tire force's lever about the axle is
   exactly ``R``, as in eq. 1), one ``applyExternalTorque`` on the chassis with the sum of the
   self-aligning torques (a couple about the ground normal passes through the pitch joints rigidly);
6. one ``setJointMotorControlArray`` (torque control, re-sent every substep): suspension torque
   ``preload - k_s (theta - theta_static) - c_d theta_dot`` at each pivot (eq. 10) and the motor
   torque (:mod:`rvas_gym.models.motor`) at each wheel. Where the drive torque reacts is the vehicle's
   ``drive_reaction``: on the ``"chassis"`` (default; the arm pivot joint also carries ``+T``, so the
   arm sees only the tire force, as in the paper's arm moment balance, eq. 9) or on the ``"arm"``
   (an in-wheel motor's stator);
7. ``stepSimulation``.

Steps 2-6's arithmetic is one call, :func:`rvas_gym.sim.kernel.contact_math`, pure and scalar on the
tuples PyBullet returns (for six wheels that beats building NumPy arrays), in C when the optional
extension was built (``rvas_gym/sim/_kernel.c``, bit-identical to the Python). The bare cost of
the same PyBullet calls is measured by ``rvas-benchmark --suite physics``.

Body and arm links keep Bullet's rigid contact with the terrain (bottoming out, roll-over); the
wheels have no collision shape.

Terrain in PyBullet
-------------------
The tires never touch a PyBullet shape: they read the terrain's full maps. PyBullet needs the
ground only for the chassis and arms, so it holds a *collision patch*: one heightfield shape of
``collision_patch`` metres a side (16 m for the RVAS, 81 x 81 nodes at 0.2 m), built once with the
world and refilled in place (``replaceHeightfieldIndex``) with the terrain's triangulated surface
around the chassis whenever the chassis has moved a quarter side from the patch's centre, and at
every :meth:`World.place`. Refilling it costs a few milliseconds, where building a 210 m x 40 m
heightfield cost 0.8-1.5 s and refilling one 0.3 s, and PyBullet never frees a heightfield it built
(``removeBody`` keeps its memory, ``removeCollisionShape`` refuses one in use): memory stays flat
however often the terrain changes.

Renders (:meth:`World.render`, DIRECT mode) draw a coarser copy of the same square instead of the
patch's own heightfield: the terrain's triangulated surface at ``render_resolution`` (0.4 m for the
RVAS, twice the collision grid's cell) in a heightfield that collides with nothing, refilled with
the patch. The software renderer's cost is the ground's triangles (the 81 x 81 heightfield: 12,800)
as much as its pixels.

The module's parts
------------------
:class:`World` is one vehicle on one terrain (build, reset, settle, place, snapshot, restore,
parameters); :mod:`rvas_gym.sim.shared` steps N worlds of one client together (the substep loop,
the control step, the truth: a world alone is N = 1); :mod:`rvas_gym.sim.patch` is the collision
patch; :mod:`rvas_gym.sim.render` the rendering; :mod:`rvas_gym.sim.client` the client's setup and
the kernel's choice.
"""

from __future__ import annotations

import math
import os
import time
from array import array
from typing import Sequence

import numpy as np
import pybullet as pb
from pybullet_utils import bullet_client
from scipy.spatial.transform import Rotation

from rvas_gym.models.motor import IdealMotor, make_motor
from rvas_gym.sim import kernel
from rvas_gym.sim import terrain as terrain_mod
from rvas_gym.sim.client import new_client, select_kernel
from rvas_gym.sim.patch import CollisionPatch
from rvas_gym.sim.render import Rendering
from rvas_gym.sim.shared import batch_truth, step_shared, substep_runner
from rvas_gym.sim.urdf import urdf_path
from rvas_gym.state import BatchTruth, TruthState
from rvas_gym.vehicle import N_WHEELS, WHEEL_NAMES, VehicleParams, get_vehicle


def _signed32(v: int) -> int:
    return v - (1 << 32) if v >= 1 << 31 else v


_WORLD_FRAME = pb.WORLD_FRAME
_TORQUE_CONTROL = pb.TORQUE_CONTROL


_NO_COPY = ("a World cannot be copied or pickled: it owns a PyBullet physics client, which a copy would share "
            "(stepping one would move the other); build another World from the same vehicle, terrain and seed")


def _check_dt(physics_dt: float, control_dt: float) -> int:
    for name, v in (("physics_dt", physics_dt), ("control_dt", control_dt)):
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number of seconds, got {v!r}")
    ratio = control_dt / physics_dt
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ValueError(
            f"the physics step {physics_dt!r} s must divide the control step {control_dt!r} s evenly "
            f"(ratio {ratio:.6g} is not a whole number)"
        )
    if physics_dt > 0.01:
        raise ValueError(f"physics_dt={physics_dt} s is too coarse for the tire model (at most 0.01 s)")
    if physics_dt < 1e-4:
        raise ValueError(f"physics_dt={physics_dt} s is finer than 1e-4 s (10 kHz), which buys no accuracy")
    if control_dt > 1.0:
        raise ValueError(f"control_dt={control_dt} s is longer than 1 s")
    return n


class World(CollisionPatch, Rendering):
    """A PyBullet simulation of one RVAS on one terrain.

    :param vehicle: ``"rvas"``, ``"prototype"`` or a :class:`~rvas_gym.vehicle.VehicleParams`.
    :param terrain: a terrain kind name (built at the vehicle's ``terrain_scale``), a
        :class:`~rvas_gym.sim.terrain.TerrainSpec`, a dict of its fields, or an already generated
        :class:`~rvas_gym.sim.terrain.Terrain`.
    :param seed: seed for terrain generation (see :meth:`reset`).
    :param physics_dt: physics step, s (default 1/500). Must divide ``control_dt`` evenly.
    :param control_dt: control step, s (default 1/50): :meth:`step` advances this much.
    :param gui: open the PyBullet GUI instead of the headless DIRECT client.
    :param fixed_base: hold the chassis fixed in the air at its static ride height (a wheel test rig:
        the wheels press on the ground with their static loads but the vehicle cannot move).
    :param settle_time: seconds simulated with zero torque at each :meth:`reset` so the vehicle
        starts at rest on its suspension (default 1.0 s; the time is reset to 0 afterwards).
    :param collision_patch: side of the square of terrain, m, that PyBullet holds under the chassis
        for its body and arm collisions (default ``16 m`` times the vehicle's ``terrain_scale``); see
        the module docstring's *Terrain in PyBullet*.
    :param client: a PyBullet client to share with other worlds (a vector environment's): this world
        then adds its vehicle and its collision patch to it, never steps it (:meth:`apply_substep`
        prepares a substep, the client's owner calls ``stepSimulation`` once for every vehicle),
        starts unsettled (:meth:`restore` a :meth:`snapshot` of a settled world) and leaves the
        client connected when closed. ``None`` (default): its own client.
    :param slot: which of the 16 collision-filter pairs this world's vehicle and patch use in a
        shared client (vehicles in different slots pass through each other: they can share one
        place).
    :param kernel: the substep arithmetic: ``"c"`` (the compiled :mod:`rvas_gym.sim._kernel`),
        ``"python"`` (:mod:`rvas_gym.sim.kernel`, bit-identical, slower) or ``"auto"`` (default: C
        when it was built; the environment variable ``RVAS_GYM_KERNEL=python`` forces Python).

    Invalid arguments raise ``ValueError`` before any PyBullet client exists; a failure while
    building the scene disconnects the client it created.
    """

    def __init__(
        self,
        vehicle: str | VehicleParams = "rvas",
        terrain: str | terrain_mod.TerrainSpec | dict | terrain_mod.Terrain = "flat",
        *,
        seed: int | None = None,
        physics_dt: float = 1.0 / 500.0,
        control_dt: float = 1.0 / 50.0,
        gui: bool = False,
        fixed_base: bool = False,
        settle_time: float = 1.0,
        kernel: str = "auto",
        collision_patch: float | None = None,
        client: bullet_client.BulletClient | None = None,
        slot: int = 0,
        renderer: str = "tiny",
    ):
        if renderer not in ("tiny", "egl", "auto"):
            raise ValueError(f"renderer must be 'tiny', 'egl' or 'auto', got {renderer!r}")
        self._renderer_asked = renderer
        self.renderer = "tiny"
        self._egl_plugin = None
        self._visual_bodies: list[tuple[int, int]] = []  # the render's ground tiles (body, shape) and the
        self._visual_key = None  # patch centre they were filled at
        self.params = get_vehicle(vehicle)
        self.n_substeps = _check_dt(physics_dt, control_dt)
        self.physics_dt = float(physics_dt)
        self.control_dt = float(control_dt)
        self._terrain_source = self._resolve_terrain(terrain)
        if not (math.isfinite(settle_time) and settle_time >= 0):
            raise ValueError(f"settle_time must be >= 0 s, got {settle_time!r}")
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed must be an int or None, got {seed!r}")
        self._contact_math, self.kernel = select_kernel(kernel)
        patch = 16.0 * self.params.terrain_scale if collision_patch is None else collision_patch
        if isinstance(patch, bool) or not (isinstance(patch, (int, float)) and math.isfinite(patch)
                                           and patch >= 4.0 * max(self.params.body_size[0], 2 * self.params.t_w)):
            raise ValueError(f"collision_patch must be a side in m of at least four vehicle lengths, got {collision_patch!r}")
        self.collision_patch = float(patch)
        if gui and not os.environ.get("DISPLAY") and os.name != "nt" and not os.environ.get("WAYLAND_DISPLAY"):
            raise ValueError("gui=True needs a display, and DISPLAY is not set (headless: use rendering to "
                             "arrays instead, World.render or render_mode='rgb_array')")
        self.gui = bool(gui)
        self.fixed_base = bool(fixed_base)
        self.settle_time = float(settle_time)
        self.seed = seed
        self.motor = make_motor(self.params.motor)
        if not (isinstance(slot, (int, np.integer)) and not isinstance(slot, bool) and 0 <= slot < 16):
            raise ValueError(f"slot must be an integer in [0, 16), got {slot!r}")
        if client is not None and gui:
            raise ValueError("a world on a shared client cannot open its own GUI")
        # two of the 32 collision-filter bits per slot (as signed C ints: bit 31 is negative)
        self._vehicle_group, self._terrain_group = (_signed32(1 << (2 * int(slot) + k)) for k in (0, 1))
        self._owns_client = client is None
        self._client: bullet_client.BulletClient | None = client
        self._closed = False
        self.terrain: terrain_mod.Terrain | None = None
        try:
            self._build()
            if self._owns_client:
                self.reset(seed=seed)
            else:
                self.set_terrain(self._terrain_source, seed=seed)
                self.place(*self.terrain.start_xy)
                self.time = 0.0
        except BaseException:
            self.close()
            raise

    def _resolve_terrain(self, terrain) -> terrain_mod.TerrainSpec | terrain_mod.Terrain:
        """A kind name becomes a spec at the vehicle's ``terrain_scale``; specs pass through."""
        if isinstance(terrain, terrain_mod.Terrain):
            return terrain
        if isinstance(terrain, str):
            return terrain_mod.TerrainSpec(kind=terrain, scale=self.params.terrain_scale)
        return terrain_mod.as_spec(terrain)

    # ------------------------------------------------------------------ construction
    def _build(self) -> None:
        p = self.params
        if self._owns_client:
            self._client = new_client(self.physics_dt, gui=self.gui)
        c = self._client
        self._cid = c._client
        if self.gui:
            c.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0)
        if self._owns_client and not self.gui and self._renderer_asked != "tiny":
            self._load_egl()  # before any body: the plugin renders only what is created after it
        self._build_patch()
        start = [0.0, 0.0, 1.0]
        self.body = c.loadURDF(
            urdf_path(p), start, [0, 0, 0, 1],
            useFixedBase=self.fixed_base,
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
        )
        index = {c.getJointInfo(self.body, j)[1].decode(): j for j in range(c.getNumJoints(self.body))}
        self.arm_joints = [index[f"arm_joint_{w}"] for w in WHEEL_NAMES]
        self.wheel_joints = [index[f"wheel_joint_{w}"] for w in WHEEL_NAMES]
        self._joints = self.arm_joints + self.wheel_joints
        for link in [-1] + list(range(c.getNumJoints(self.body))):
            c.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0, lateralFriction=0.8,
                             restitution=0.0, jointDamping=0.0)
            c.setCollisionFilterGroupMask(self.body, link, self._vehicle_group, self._terrain_group)
            if link >= 0:
                # Bullet caps joint speeds at 100 rad/s by default: a wheel spinning free can exceed it
                c.changeDynamics(self.body, link, maxJointVelocity=1e4)
        c.setJointMotorControlArray(self.body, self._joints, pb.VELOCITY_CONTROL, forces=[0.0] * 12)
        self._precompute()

    def _precompute(self) -> None:
        p = self.params
        self._P = kernel.pack_params(p, self.physics_dt)
        self._S = kernel.new_record()
        self._rut = array("d", [0.0])
        self._command = [0.0] * N_WHEELS
        self._base_vel_prev = (0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ terrain

    def set_terrain(self, terrain, seed: int | None = None) -> float:
        """Replace the terrain (a spec, name, dict or generated :class:`Terrain`).

        The tires read the terrain's full height, friction and rolling-resistance maps (the
        kernel's input); PyBullet only holds the collision patch under the chassis, refilled at the
        next :meth:`place` (no shape is ever built again, whatever the terrain's size or kind).
        Returns the seconds this took (the terrain's generation excluded).
        """
        self._require_open()
        if isinstance(terrain, terrain_mod.Terrain):
            t = terrain
        else:
            t = terrain_mod.generate(terrain, seed=seed)
        kernel.check_grid(self.params.R, t.resolution)
        if t.soil is not None and t.spec.sinkage == "slip" and t.resolution > self.params.wheel_width:
            task_res = terrain_mod.SLIP_SINKAGE_RESOLUTION * self.params.terrain_scale
            raise ValueError(f"sinkage='slip' lays its ruts on the terrain's grid: cells of {t.resolution!r} m are coarser "
                             f"than the wheels ({self.params.wheel_width!r} m wide); pass a resolution of at most "
                             f"{self.params.wheel_width!r} m (the soft-soil task uses {task_res:.6g} m for this vehicle)")
        t0 = time.perf_counter()
        self.terrain = t
        ny, nx = t.mu.shape
        kernel.set_grid(self._P, t.x0, t.y0, t.resolution, nx, ny)
        kernel.set_soil(self._P, t.soil, self.params, t.spec.sinkage)
        self._rut = _new_ruts(t)
        self._h_map = _as_doubles(t.heights)
        self._mu_map = _as_doubles(t.mu)
        self.friction_scale = 1.0
        self._rr_map = _as_doubles(t.rolling_resistance)
        self._patch_centre = None
        return time.perf_counter() - t0

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, terrain=None, pose: tuple[float, float, float] | None = None,
              friction_scale: float | None = None) -> TruthState:
        """Regenerate the terrain (new ``seed`` and/or ``terrain``) and place the vehicle at rest.

        :param seed: terrain seed; ``None`` keeps the current one.
        :param terrain: a new terrain spec; ``None`` keeps the current one.
        :param pose: ``(x, y, yaw)`` of the start; default the terrain's start, heading ``+x``.
        :param friction_scale: multiply the terrain's friction by this (:meth:`set_friction_scale`)
            before the vehicle settles; ``None`` keeps the terrain's own.
        :returns: the ground truth after settling (:meth:`settle`, ``settle_time`` seconds).
        """
        self._require_open()
        if seed is not None:
            if not isinstance(seed, (int, np.integer)):
                raise ValueError(f"seed must be an int or None, got {seed!r}")
            self.seed = int(seed)
        if terrain is not None:
            self._terrain_source = self._resolve_terrain(terrain)
        if self.terrain is None or seed is not None or terrain is not None:
            self.set_terrain(self._terrain_source, seed=self.seed)
        if friction_scale is not None:
            self.set_friction_scale(friction_scale)
        x, y, yaw = pose if pose is not None else (*self.terrain.start_xy, 0.0)
        self.place(x, y, yaw)
        return self.settle()

    def settle(self, duration: float | None = None, *, brake: bool = True) -> TruthState:
        """Let the vehicle come to rest where it stands, then start the clock at zero.

        Simulates ``duration`` seconds (default: ``settle_time``) with zero motor torque, the wheels
        held by a brake of the motors' peak torque (``brake=True``, default), so that the vehicle
        stands still on a slope instead of rolling away (zero torque free-wheels). The brake is
        released afterwards: holding the vehicle is then the controller's job. The truth's body
        acceleration is taken over the last physics step, as :meth:`step` does. Use it after
        :meth:`place` or :meth:`set_vehicle_params` (a domain-randomisation step).

        :returns: the ground truth at rest, at time 0.
        """
        self._require_owner("settle")
        d = self.settle_time if duration is None else duration
        if not (isinstance(d, (int, float)) and math.isfinite(d) and d >= 0):
            raise ValueError(f"settle duration must be >= 0 s, got {duration!r}")
        c = self._client
        wheels = self.wheel_joints
        if brake:
            c.setJointMotorControlArray(self.body, wheels, pb.VELOCITY_CONTROL, targetVelocities=[0.0] * N_WHEELS,
                                        forces=[float(self.motor.max_torque)] * N_WHEELS)
        self._command = [0.0] * N_WHEELS
        n = int(round(d / self.physics_dt))
        try:
            if n > 0:
                run = substep_runner([self])
                run(n - 1)
                self._base_vel_prev = c.getBaseVelocity(self.body)[0]
                run(1)
        finally:
            if brake:
                c.setJointMotorControlArray(self.body, wheels, pb.VELOCITY_CONTROL, forces=[0.0] * N_WHEELS)
        if brake and n > 0:
            # braked, the vehicle stands: the tire model's regularised slip (v_eps) lets a held wheel
            # creep a few cm/s down a slope, which a real brake would not, so the settled state is
            # put at rest exactly (positions and the suspension's deflection kept)
            c.resetBaseVelocity(self.body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
            for j, (q, _, _, _) in zip(self._joints, c.getJointStates(self.body, self._joints)):
                c.resetJointState(self.body, j, q, 0.0)
            self._base_vel_prev = (0.0, 0.0, 0.0)
            for i in range(N_WHEELS):
                o = kernel.S_STRIDE * i
                self._S[o + kernel.S_VX] = self._S[o + kernel.S_VY] = self._S[o + kernel.S_OMEGA] = 0.0
        self.time = 0.0
        return self.truth()

    def place(self, x: float, y: float, yaw: float = 0.0) -> None:
        """Put the vehicle at ``(x, y)`` with heading ``yaw``, in its static stance, at rest.

        The chassis is tilted to the plane fitted through the terrain under the six wheels and
        raised so the tires carry their static deflection.
        """
        self._require_open()
        p = self.params
        t = self.terrain
        if not t.contains(x, y, margin=1.5 * max(p.body_size[0], 2 * p.t_w)):
            raise ValueError(f"start ({x}, {y}) is outside or too close to the edge of the terrain {t.extent}")
        cy, sy = math.cos(yaw), math.sin(yaw)
        centres = p.wheel_centres_static()
        wx = x + cy * centres[:, 0] - sy * centres[:, 1]
        wy = y + sy * centres[:, 0] + cy * centres[:, 1]
        wz = t.height_at(wx, wy)
        a_mat = np.stack([np.ones(N_WHEELS), wx - x, wy - y], axis=1)
        (z0, gx, gy), *_ = np.linalg.lstsq(a_mat, wz, rcond=None)
        n = np.array([-gx, -gy, 1.0])
        n /= np.linalg.norm(n)
        heading = np.array([cy, sy, 0.0])
        fwd = heading - n * heading.dot(n)
        fwd /= np.linalg.norm(fwd)
        left = np.cross(n, fwd)
        rot = np.stack([fwd, left, n], axis=1)  # world from body
        quat = Rotation.from_matrix(rot).as_quat(canonical=True).tolist()  # (x, y, z, w), w >= 0
        pos = np.array([x, y, z0]) + n * (p.ride_height + 1e-4)
        c = self._client
        c.resetBasePositionAndOrientation(self.body, pos.tolist(), quat)
        c.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0])
        for j in self._joints:
            c.resetJointState(self.body, j, 0.0, 0.0)
        self._S = kernel.new_record()
        self._base_vel_prev = (0.0, 0.0, 0.0)
        if len(self._rut) > 1:  # placed afresh: on undisturbed soil
            self._rut = _new_ruts(self.terrain)
        self._refill_patch(x, y)

    # ------------------------------------------------------------------ stepping
    def step(self, command: Sequence[float]) -> TruthState:
        """Advance one control step with six normalised motor commands in ``[-1, 1]``.

        ``command[i]`` is a fraction of the motor's peak torque (:class:`IdealMotor`) or the signed
        PWM duty ``pwm/255`` (:class:`DCMotor`); values outside ``[-1, 1]`` are clipped.
        NaN, infinite or wrongly shaped commands raise ``ValueError`` and leave the world untouched.
        """
        return self.step_sampled(command, 1)[-1]

    def step_sampled(self, command: Sequence[float], samples: int) -> list[TruthState]:
        """Like :meth:`step`, returning the ground truth at ``samples`` evenly spaced instants of the
        control step (the last at its end): how sensors faster than the control rate see it.
        ``samples`` must divide the number of physics substeps per control step."""
        return [bt.row(0) for bt in self.step_batch(command, samples)]

    def step_batch(self, command: Sequence[float], samples: int) -> list[BatchTruth]:
        """:meth:`step_sampled`'s truths as :class:`~rvas_gym.state.BatchTruth` of this one world
        (what the envs' stages take, for one vehicle as for N): the one stepping loop,
        :func:`~rvas_gym.sim.shared.step_shared`, with this world alone in its client."""
        self._require_owner("step")
        u = np.asarray(command, dtype=float)
        if u.shape != (N_WHEELS,):
            raise ValueError(f"command must have shape (6,), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError(f"command must be finite, got {u.tolist()}")
        return step_shared([self], u[None], samples)

    def _substep_plan(self) -> tuple:
        """What the C kernel's ``substeps`` needs to make :meth:`apply_substep`'s PyBullet calls
        itself, with the same arguments (built per control step: it holds this step's command)."""
        cid = self._cid
        kw = {"physicsClientId": cid}
        b = self.bullet
        return (b.getLinkStates, (self.body, self.wheel_joints),
                {"computeLinkVelocity": 1, "computeForwardKinematics": 1, "physicsClientId": cid},
                b.getJointStates, (self.body, self._joints), kw,
                (self._command, self._P, self._S, self._h_map, self._mu_map, self._rr_map, self._rut),
                b.applyExternalForce, self.body, tuple(self.wheel_joints), _WORLD_FRAME, kw,
                b.applyExternalTorque, (self.body, -1),
                b.setJointMotorControlArray, (self.body, self._joints, _TORQUE_CONTROL), dict(kw))

    def apply_substep(self) -> None:
        """Everything of a physics substep but ``stepSimulation``: read the wheel and joint states,
        run the kernel, apply the tire forces and the joint torques (the module docstring's steps
        1-6). A shared client's owner calls it for every world, then steps the client once."""
        cid = self._cid
        body = self.body
        b = self.bullet
        states = b.getLinkStates(body, self.wheel_joints, computeLinkVelocity=1, computeForwardKinematics=1,
                                 physicsClientId=cid)
        joints = b.getJointStates(body, self._joints, physicsClientId=cid)
        forces, applies, torque = self._contact_math(states, joints, self._command, self._P, self._S,
                                                     self._h_map, self._mu_map, self._rr_map, self._rut)
        links = self.wheel_joints
        for i, f, p in applies:
            b.applyExternalForce(body, links[i], f, p, _WORLD_FRAME, physicsClientId=cid)
        b.applyExternalTorque(body, -1, torque, _WORLD_FRAME, physicsClientId=cid)
        b.setJointMotorControlArray(body, self._joints, _TORQUE_CONTROL, forces=forces, physicsClientId=cid)

    # ------------------------------------------------------------------ ground truth
    def truth(self) -> TruthState:
        """Ground truth now (forces are those applied during the last physics step):
        :func:`~rvas_gym.sim.shared.batch_truth` of this world alone."""
        return batch_truth([self])[0]

    bullet = pb
    """The PyBullet API through which the stepping makes its calls: the substep loop's
    (``getLinkStates``, ``getJointStates``, ``applyExternalForce``, ``applyExternalTorque``,
    ``setJointMotorControlArray``, ``stepSimulation``) and the truth's reads after it: the
    ``pybullet`` module. Set on a world, an object that forwards those calls
    watches them (``rvas-benchmark``'s recorder of the bare floor, :mod:`rvas_gym.experiments.benchmark`);
    the worlds of a shared client step through the first one's ``stepSimulation``. It takes effect at
    the next control step."""

    _RETUNABLE = ("m_s", "I_x", "I_y", "I_z", "motor", "tire", "k_s", "c_d", "drive_reaction", "notes", "name")

    def set_vehicle_params(self, params: VehicleParams) -> None:
        """Swap in parameters that differ from the current ones only in the chassis's mass and
        inertia, the motor, the tire, the suspension's ``k_s`` and ``c_d`` or the drive reaction (a
        domain-randomisation step: the URDF's geometry stays). Preloads follow the new mass.
        Takes effect at the next physics step."""
        self._require_open()
        if not isinstance(params, VehicleParams):
            raise ValueError(f"params must be VehicleParams, got {type(params).__name__}")
        for f in VehicleParams.__dataclass_fields__:
            if f not in self._RETUNABLE and getattr(params, f) != getattr(self.params, f):
                raise ValueError(f"set_vehicle_params cannot change {f!r} (it is in the URDF's geometry); build a new World")
        self.params = params
        self.motor = make_motor(params.motor)
        P = kernel.pack_params(params, self.physics_dt)
        t = self.terrain
        kernel.set_grid(P, t.x0, t.y0, t.resolution, t.mu.shape[1], t.mu.shape[0])
        kernel.set_soil(P, t.soil, params, t.spec.sinkage)
        self._P = P
        self._client.changeDynamics(self.body, -1, mass=params.m_s,
                                    localInertiaDiagonal=[params.I_x, params.I_y, params.I_z])

    def snapshot(self) -> dict:
        """This world's state, for :meth:`restore` into another world of the same vehicle (how a
        vector environment hands a vehicle settled in a world of its own to its shared client): the
        terrain and its maps, the vehicle's parameters, pose, velocities and joint states, the
        kernel's record, the command and the clock."""
        self._require_open()
        c = self._client
        pos, orn = c.getBasePositionAndOrientation(self.body)
        lin, ang = c.getBaseVelocity(self.body)
        joints = [(q, qd) for q, qd, _, _ in c.getJointStates(self.body, self._joints)]
        return {"params": self.params, "terrain": self.terrain, "maps": (self._h_map, self._mu_map, self._rr_map),
                "pose": (pos, orn), "velocity": (lin, ang), "joints": joints, "S": array("d", self._S),
                "ruts": array("d", self._rut),
                "base_vel_prev": tuple(self._base_vel_prev), "command": list(self._command), "time": self.time,
                "friction_scale": self.friction_scale,
                "seed": self.seed}

    def restore(self, snap: dict) -> TruthState:
        """Take the state of :meth:`snapshot` (from a world of the same vehicle geometry): terrain,
        parameters, pose, velocities, joints and records, exactly; the collision patch is refilled
        under the vehicle. Returns the ground truth then."""
        self._require_open()
        if snap["params"] != self.params:
            self.set_vehicle_params(snap["params"])
        t = snap["terrain"]
        kernel.check_grid(self.params.R, t.resolution)
        self.terrain = t
        ny, nx = t.mu.shape
        kernel.set_grid(self._P, t.x0, t.y0, t.resolution, nx, ny)
        kernel.set_soil(self._P, t.soil, self.params, t.spec.sinkage)
        self._h_map, self._mu_map, self._rr_map = snap["maps"]
        self._rut = array("d", snap["ruts"])
        self.friction_scale = snap.get("friction_scale", 1.0)
        c = self._client
        pos, orn = snap["pose"]
        c.resetBasePositionAndOrientation(self.body, pos, orn)
        c.resetBaseVelocity(self.body, *snap["velocity"])
        for j, (q, qd) in zip(self._joints, snap["joints"]):
            c.resetJointState(self.body, j, q, qd)
        self._S = array("d", snap["S"])
        self._base_vel_prev = snap["base_vel_prev"]
        self._command = list(snap["command"])
        self.time = snap["time"]
        self.seed = snap["seed"]
        self._refill_patch(pos[0], pos[1])
        return self.truth()

    def set_friction_scale(self, scale: float) -> None:
        """Multiply the terrain's friction map by ``scale`` (until the next terrain change)."""
        self._require_open()
        if not (math.isfinite(scale) and 0.05 <= scale <= 3.0):
            raise ValueError(f"friction scale must lie in [0.05, 3], got {scale!r}")
        self._mu_map = _as_doubles(self.terrain.mu * scale)
        self.friction_scale = float(scale)

    def on_terrain(self, margin: float | None = None) -> bool:
        """Whether the chassis is over the terrain, at least ``margin`` (default: the vehicle's
        length) from its edge."""
        self._require_open()
        m = self.params.body_size[0] if margin is None else margin
        x, y, _ = self._client.getBasePositionAndOrientation(self.body)[0]
        return self.terrain.contains(x, y, margin=m)

    # ------------------------------------------------------------------ rendering

    def _motor_current(self, command, torque, wheel_rate) -> np.ndarray:
        """The current a sensor reads: the DC motor's mean armature current, or the ideal motor's
        mechanical power (of the torque it applied) over its bus voltage."""
        if isinstance(self.motor, IdealMotor):
            return torque * wheel_rate / IdealMotor.bus_voltage_v
        return np.asarray(self.motor.current(command, wheel_rate), dtype=float)

    # ------------------------------------------------------------------ misc
    @property
    def client(self) -> bullet_client.BulletClient:
        """The PyBullet client (for rendering and inspection; do not step it directly)."""
        self._require_open()
        return self._client

    @property
    def closed(self) -> bool:
        return self._closed

    def _require_owner(self, what: str) -> None:
        self._require_open()
        if not self._owns_client:
            raise RuntimeError(f"cannot {what} a World that shares its PyBullet client: stepping it would move "
                               "every vehicle in the client; its owner steps them together (apply_substep)")

    def _require_open(self) -> None:
        if self._closed or self._client is None:
            raise RuntimeError("this World is closed")

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent); a shared client stays connected."""
        if self._client is not None and self._owns_client:
            try:
                if self._egl_plugin is not None:
                    self._client.unloadPlugin(self._egl_plugin)
                    self._egl_plugin = None
                self._client.disconnect()
            except pb.error:
                pass
        self._client = None
        self._closed = True

    def __deepcopy__(self, memo):
        raise TypeError(_NO_COPY)

    def __reduce_ex__(self, protocol):
        raise TypeError(_NO_COPY)

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def _new_ruts(t: terrain_mod.Terrain) -> array:
    """A terrain's rut map, m, as the kernel reads it (row-major, zero: undisturbed soil); one
    unused entry where the wheels leave no rut (rigid ground or static sinkage)."""
    if t.soil is None or t.spec.sinkage != "slip":
        return array("d", [0.0])
    return array("d", bytes(8 * t.mu.size))


def _as_doubles(grid: np.ndarray) -> array:
    """A grid as the flat ``array('d')`` the kernel reads (row-major, x fastest), copied as bytes."""
    out = array("d")
    out.frombytes(np.ascontiguousarray(grid, dtype=np.float64).tobytes())
    return out


