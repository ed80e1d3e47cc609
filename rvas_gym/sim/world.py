"""The PyBullet world: one client, one vehicle, one terrain, a fixed physics step.

Per physics substep (:func:`_substep_runner`, the hot loop of the whole package):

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
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
import warnings
from array import array
from typing import Sequence

import numpy as np
import pybullet as pb
from pybullet_utils import bullet_client
from scipy.spatial.transform import Rotation

from rvas_gym.sim import kernel
from rvas_gym.sim import terrain as terrain_mod
from rvas_gym.models.motor import IdealMotor, make_motor
from rvas_gym.sim.urdf import urdf_path
from rvas_gym.state import BatchTruth, TruthState
from rvas_gym.vehicle import GRAVITY, N_WHEELS, WHEEL_NAMES, VehicleParams, get_vehicle

_QUARTER_TURN = (0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5))  # +90 degrees about z


def _signed32(v: int) -> int:
    return v - (1 << 32) if v >= 1 << 31 else v


def load_egl_plugin(client) -> int:
    """Load PyBullet's EGL renderer plugin into ``client`` (a :class:`BulletClient`, or the
    ``pybullet`` module bound to a client); its id, or -1 where it does not load. The plugin prints
    its OpenGL version to the process's stdout: that is kept out of the user's."""
    import pkgutil

    loader = pkgutil.get_loader("eglRenderer")
    if loader is None:
        return -1
    fd = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            return client.loadPlugin(loader.get_filename(), "_eglRendererPlugin")
    finally:
        os.dup2(fd, 1)
        os.close(fd)


def _pinned_heightfield(c, res: float, n: int, bound: float) -> int:
    """A new ``n x n`` heightfield shape of cell ``res``, flat but for two corners at ``-bound`` and
    ``+bound``: Bullet keeps a shape's first height bounds for its life and centres it between them,
    so every later fill in place (``replaceHeightfieldIndex``) within ``+-bound`` sits at its own
    heights about the body's origin."""
    data = [0.0] * (n * n)
    data[0], data[-1] = -bound, bound
    return c.createCollisionShape(pb.GEOM_HEIGHTFIELD, meshScale=[res, res, 1.0], numHeightfieldRows=n,
                                  numHeightfieldColumns=n, heightfieldData=data)


def new_client(physics_dt: float, gui: bool = False) -> bullet_client.BulletClient:
    """A PyBullet client set up as every world needs it: gravity, a fixed step of ``physics_dt``
    with no substeps, deterministic pair ordering; PyBullet's connection banner silenced."""
    with _quiet_stdout():  # PyBullet prints "argv[0]=" on every connection
        c = bullet_client.BulletClient(connection_mode=pb.GUI if gui else pb.DIRECT)
    c.setGravity(0, 0, -GRAVITY)
    c.setPhysicsEngineParameter(fixedTimeStep=physics_dt, numSubSteps=0, deterministicOverlappingPairs=1)
    return c
def disconnect(client: bullet_client.BulletClient | None) -> None:
    """Disconnect a client of :func:`new_client` (``None``, or one already gone: nothing to do)."""
    if client is None:
        return
    try:
        client.disconnect()
    except Exception:  # noqa: BLE001 - already gone
        pass


_WORLD_FRAME = pb.WORLD_FRAME
_TORQUE_CONTROL = pb.TORQUE_CONTROL


_NO_COPY = ("a World cannot be copied or pickled: it owns a PyBullet physics client, which a copy would share "
            "(stepping one would move the other); build another World from the same vehicle, terrain and seed")


@contextlib.contextmanager
def _quiet_stdout():
    """Silence the process's C-level standard output (file descriptor 1, where PyBullet's printf
    goes whatever ``sys.stdout`` is) for the block."""
    fd = 1
    try:
        sys.stdout.flush()
    except (AttributeError, OSError, ValueError):
        pass
    try:
        saved = os.dup(fd)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _select_kernel(name: str):
    """``(function, name)`` of the substep kernel asked for (see :class:`World`)."""
    if name not in ("auto", "c", "python"):
        raise ValueError(f"kernel must be 'auto', 'c' or 'python', got {name!r}")
    if name == "auto":
        name = "python" if os.environ.get("RVAS_GYM_KERNEL", "").lower() == "python" else "auto"
    if name in ("auto", "c"):
        try:
            from rvas_gym.sim import _kernel
        except ImportError:
            if name == "c":
                raise ValueError("kernel='c' asked for, but the C kernel rvas_gym.sim._kernel was not built "
                                 "(reinstall with a C compiler: make install)") from None
            warnings.warn("the C kernel rvas_gym.sim._kernel was not built (no C compiler at install?): the "
                          "physics runs on the pure-Python kernel, several times slower; reinstall with a C "
                          "compiler (make install) for the fast path", RuntimeWarning, stacklevel=3)
        else:
            return _kernel.contact_math, "c"
    return kernel.contact_math, "python"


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


class World:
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
        self._contact_math, self.kernel = _select_kernel(kernel)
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
    def _build_patch(self) -> None:
        """The PyBullet heightfield under the chassis: one shape for the world's whole life."""
        c = self._client
        res = 0.2 * self.params.terrain_scale
        half = int(math.ceil(0.5 * self.collision_patch / res))
        n = 2 * half + 1
        self._patch_res = res
        self._patch_n = n
        self._patch_bound = 0.5 * self.collision_patch  # heights within +-half the side of the centre's
        self._patch_shape = _pinned_heightfield(c, res, n, self._patch_bound)
        # Headless, the renderers draw the coarse ground of _update_visual_terrain instead: a body
        # without a visual shape is drawn from its collision shape, and this heightfield, even
        # with alpha 0, cost EGL a full-screen pass (about 11 ms of a 480x360 frame). A speck of a
        # visual, buried under the patch, leaves nothing of it to draw.
        speck = -1 if self.gui else c.createVisualShape(pb.GEOM_SPHERE, radius=1e-3, rgbaColor=[0, 0, 0, 0],
                                                        visualFramePosition=[0.0, 0.0, -self._patch_bound])
        self._terrain_body = c.createMultiBody(0, self._patch_shape, speck)
        c.changeDynamics(self._terrain_body, -1, lateralFriction=0.8, restitution=0.0)
        c.setCollisionFilterGroupMask(self._terrain_body, -1, self._terrain_group, self._vehicle_group)
        if self.gui:
            c.changeVisualShape(self._terrain_body, -1, rgbaColor=[0.55, 0.5, 0.42, 1])
        self._patch_centre: tuple[float, float] | None = None
        self.patch_refills = 0
        self.patch_refill_s = 0.0

    def _refill_patch(self, x: float, y: float) -> None:
        """Centre the PyBullet heightfield on ``(x, y)``: the terrain's triangulated surface sampled
        at the patch's nodes (exact where the grids align), relative to its height at the centre."""
        t0 = time.perf_counter()
        t = self.terrain
        res, n = self._patch_res, self._patch_n
        # centre on a node of the terrain's grid when the grids share a resolution (exact copy)
        step = t.resolution if abs(t.resolution - res) < 1e-12 else res
        cx = t.x0 + round((x - t.x0) / step) * step
        cy = t.y0 + round((y - t.y0) / step) * step
        k = (np.arange(n) - (n - 1) // 2) * res
        heights = _triangulated_heights(t, cx + k[None, :], cy + k[:, None])
        z_ref = float(heights[(n - 1) // 2, (n - 1) // 2])
        rel = heights - z_ref
        b = self._patch_bound
        if np.any(np.abs(rel) > b):
            warnings.warn(f"the terrain rises more than {b:g} m within the collision patch at ({cx:.1f}, {cy:.1f}): "
                          "chassis collisions there see it clipped (the tires do not)", RuntimeWarning, stacklevel=3)
            rel = np.clip(rel, -b, b)
        # Bullet splits each cell along its (i+1, j)-(i, j+1) diagonal, the tires' kernel along
        # (i, j)-(i+1, j+1): the patch's rows are stored a quarter turn round (np.rot90) and its body
        # turned back by +90 degrees about z, which maps Bullet's diagonal onto the kernel's, so the
        # chassis and the tires see one triangulated surface (a test ray-casts it)
        data = np.rot90(rel, 1).ravel().tolist()
        data[0], data[-1] = -b, b  # Bullet keeps a shape's first height bounds: pin them at the corners
        c = self._client
        c.createCollisionShape(pb.GEOM_HEIGHTFIELD, meshScale=[res, res, 1.0], numHeightfieldRows=n,
                               numHeightfieldColumns=n, heightfieldData=data, replaceHeightfieldIndex=self._patch_shape)
        c.resetBasePositionAndOrientation(self._terrain_body, [cx, cy, z_ref], _QUARTER_TURN)
        self._patch_centre = (cx, cy)
        self.patch_refills += 1
        self.patch_refill_s += time.perf_counter() - t0

    def _follow(self, x: float, y: float) -> None:
        """Recentre the collision patch once the chassis is a quarter side from its centre."""
        cx, cy = self._patch_centre
        if max(abs(x - cx), abs(y - cy)) > 0.25 * self.collision_patch:
            self._refill_patch(x, y)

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
                run = _substep_runner([self])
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
        :func:`step_shared`, with this world alone in its client."""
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
        return (pb.getLinkStates, (self.body, self.wheel_joints),
                {"computeLinkVelocity": 1, "computeForwardKinematics": 1, "physicsClientId": cid},
                pb.getJointStates, (self.body, self._joints), kw,
                (self._command, self._P, self._S, self._h_map, self._mu_map, self._rr_map, self._rut),
                pb.applyExternalForce, self.body, tuple(self.wheel_joints), _WORLD_FRAME, kw,
                pb.applyExternalTorque, (self.body, -1),
                pb.setJointMotorControlArray, (self.body, self._joints, _TORQUE_CONTROL), dict(kw))

    def apply_substep(self) -> None:
        """Everything of a physics substep but ``stepSimulation``: read the wheel and joint states,
        run the kernel, apply the tire forces and the joint torques (the module docstring's steps
        1-6). A shared client's owner calls it for every world, then steps the client once."""
        cid = self._cid
        body = self.body
        states = pb.getLinkStates(body, self.wheel_joints, computeLinkVelocity=1, computeForwardKinematics=1,
                                physicsClientId=cid)
        joints = pb.getJointStates(body, self._joints, physicsClientId=cid)
        forces, applies, torque = self._contact_math(states, joints, self._command, self._P, self._S,
                                                     self._h_map, self._mu_map, self._rr_map, self._rut)
        links = self.wheel_joints
        for i, f, p in applies:
            pb.applyExternalForce(body, links[i], f, p, _WORLD_FRAME, physicsClientId=cid)
        pb.applyExternalTorque(body, -1, torque, _WORLD_FRAME, physicsClientId=cid)
        pb.setJointMotorControlArray(body, self._joints, _TORQUE_CONTROL, forces=forces, physicsClientId=cid)

    # ------------------------------------------------------------------ ground truth
    def truth(self) -> TruthState:
        """Ground truth now (forces are those applied during the last physics step):
        :func:`batch_truth` of this world alone."""
        return batch_truth([self])[0]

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
    def render(self, width: int = 640, height: int = 480, distance: float | None = None,
               yaw_deg: float = 35.0, pitch_deg: float = -25.0) -> np.ndarray:
        """An RGB frame (``height x width x 3``, uint8) from a camera following the chassis.

        Headless (DIRECT mode): with the world's ``renderer="egl"`` (or ``"auto"`` where the plugin
        loads) PyBullet's EGL OpenGL renderer, else its CPU TinyRenderer; no segmentation mask is
        computed (a third of the TinyRenderer's time).
        """
        self._require_open()
        if not (isinstance(width, int) and isinstance(height, int) and 16 <= width <= 4096 and 16 <= height <= 4096):
            raise ValueError(f"render size must be two integers in [16, 4096], got {width!r} x {height!r}")
        c = self._client
        pos, orn = c.getBasePositionAndOrientation(self.body)
        yaw = math.degrees(c.getEulerFromQuaternion(orn)[2])
        dist = distance if distance is not None else 3.2 * self.params.body_size[0]
        view = c.computeViewMatrixFromYawPitchRoll(pos, dist, yaw + yaw_deg, pitch_deg, 0.0, 2)
        proj = c.computeProjectionMatrixFOV(50.0, width / height, 0.01 * dist, 100.0 * dist)
        if not self.gui:
            self._update_visual_terrain()
        which = pb.ER_BULLET_HARDWARE_OPENGL if self.renderer == "egl" else pb.ER_TINY_RENDERER
        _, _, rgba, _, _ = c.getCameraImage(width, height, view, proj, renderer=which, shadow=1,
                                            lightDirection=[0.4, -0.3, 1.0], flags=pb.ER_NO_SEGMENTATION_MASK)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    render_resolution = 0.4
    """Cell of the rendered terrain mesh, m (times the vehicle's ``terrain_scale``)."""

    render_tile = 4.0
    """Side of one tile of the rendered ground, m (times the vehicle's ``terrain_scale``). EGL draws
    PyBullet's two-by-two checker on every heightfield, so on tiles laid on a world-fixed grid the
    ground shows a checker of half this side that stays put as the vehicle drives over it (the
    TinyRenderer draws the ground in one plain colour)."""

    def _update_visual_terrain(self) -> None:
        """Refill the render's coarse ground over the collision patch's square when the patch has
        moved or the terrain changed; built once, at the first render, with the patch's own
        heightfield kept out of the renderers (see :meth:`_build_patch`).

        The ground is a square of :attr:`render_tile` tiles on a world-fixed grid, each a heightfield
        shape on a body that collides with nothing (collision group and mask 0), refilled in place
        like the patch (``replaceHeightfieldIndex``): PyBullet never frees a shape, so new meshes per
        refill would leak about a megabyte each time. Bullet draws a heightfield about the middle of
        the height bounds of its first fill; each tile's are pinned at +-half the patch's side at
        creation, so every later fill is drawn at the terrain's own height (nodes exact)."""
        key = (id(self.terrain), self._patch_centre)
        if self._patch_centre is None or key == self._visual_key:
            return
        c = self._client
        res = self.render_resolution * self.params.terrain_scale
        cells = max(1, int(round(self.render_tile / self.render_resolution)))  # cells per tile side
        tile = cells * res
        per_side = int(math.ceil(self.collision_patch / tile)) + 1  # covers the patch at any offset
        half = 0.5 * self.collision_patch
        cx, cy = self._patch_centre
        x0 = math.floor((cx - half) / tile) * tile
        y0 = math.floor((cy - half) / tile) * tile
        k = np.arange(per_side * cells + 1) * res
        heights = _triangulated_heights(self.terrain, x0 + k[None, :], y0 + k[:, None])
        b = self._patch_bound
        n = cells + 1
        if not self._visual_bodies:
            for _ in range(per_side * per_side):
                shape = _pinned_heightfield(c, res, n, b)
                body = c.createMultiBody(0, shape)
                c.setCollisionFilterGroupMask(body, -1, 0, 0)
                # plain colour: PyBullet's checker texture on heightfields costs the software
                # renderer a sixth of a frame (EGL keeps its checker whatever is asked)
                c.changeVisualShape(body, -1, rgbaColor=[0.55, 0.5, 0.42, 1], textureUniqueId=-1)
                self._visual_bodies.append((body, shape))
        for t, (body, shape) in enumerate(self._visual_bodies):
            i, j = divmod(t, per_side)
            h = heights[i * cells:(i + 1) * cells + 1, j * cells:(j + 1) * cells + 1]
            z_ref = float(h[cells // 2, cells // 2])
            # stored a quarter turn round and the body turned back, as the collision patch
            data = np.rot90(np.clip(h - z_ref, -b, b), 1).ravel().tolist()
            c.createCollisionShape(pb.GEOM_HEIGHTFIELD, meshScale=[res, res, 1.0], numHeightfieldRows=n,
                                   numHeightfieldColumns=n, heightfieldData=data, replaceHeightfieldIndex=shape)
            c.resetBasePositionAndOrientation(body, [x0 + (j + 0.5) * tile, y0 + (i + 0.5) * tile, z_ref], _QUARTER_TURN)
        self._visual_key = key

    def _load_egl(self) -> None:
        """PyBullet's EGL renderer plugin (OpenGL without a display: a GPU's, or Mesa's llvmpipe on
        the CPU); ``renderer="auto"`` falls back to the TinyRenderer where it does not load."""
        pid = load_egl_plugin(self._client)
        if pid < 0:
            if self._renderer_asked == "egl":
                raise ValueError("renderer='egl': PyBullet's EGL plugin did not load here (use 'tiny' or 'auto')")
            return
        self._egl_plugin = pid
        self.renderer = "egl"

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


def _triangulated_heights(t: terrain_mod.Terrain, x, y) -> np.ndarray:
    """The terrain's height at world points ``(x, y)`` (broadcast), on the triangulated surface the
    tires see (:func:`rvas_gym.sim.kernel.terrain_height`, vectorised), clamped at the edges."""
    h = t.heights
    ny, nx = h.shape
    fx = np.clip((np.asarray(x, float) - t.x0) / t.resolution, 0.0, nx - 1.0)
    fy = np.clip((np.asarray(y, float) - t.y0) / t.resolution, 0.0, ny - 1.0)
    fx, fy = np.broadcast_arrays(fx, fy)
    i = np.minimum(fx.astype(int), nx - 2)
    j = np.minimum(fy.astype(int), ny - 2)
    tx, ty = fx - i, fy - j
    h00, h11 = h[j, i], h[j + 1, i + 1]
    lower = tx >= ty
    h10, h01 = h[j, i + 1], h[j + 1, i]
    return np.where(lower, h00 + tx * (h10 - h00) + ty * (h11 - h10), h00 + ty * (h01 - h00) + tx * (h11 - h01))


def _substep_runner(worlds: Sequence[World]):
    """``run(k)``: ``k`` physics substeps of ``worlds`` (one client): each world's
    :meth:`World.apply_substep`, then one ``stepSimulation``. With the C kernel the loop itself runs
    in C (``_kernel.substeps``: the same PyBullet calls with the same arguments, no Python between
    them); with the Python kernel, in Python."""
    cid = worlds[0]._cid
    if all(w.kernel == "c" for w in worlds):
        from rvas_gym.sim import _kernel

        plans = tuple(w._substep_plan() for w in worlds)
        step, kw = pb.stepSimulation, {"physicsClientId": cid}
        return lambda k: _kernel.substeps(plans, step, kw, k) if k > 0 else None

    def run(k: int) -> None:
        for _ in range(k):
            for w in worlds:
                w.apply_substep()
            pb.stepSimulation(physicsClientId=cid)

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
    run = _substep_runner(worlds)
    for _ in range(samples):
        run(per - 1)
        for w in worlds:
            w._base_vel_prev = pb.getBaseVelocity(w.body, physicsClientId=cid)[0]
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
    getpos, getvel, getlinks, getjoints = (pb.getBasePositionAndOrientation, pb.getBaseVelocity, pb.getLinkStates,
                                           pb.getJointStates)
    matrix, euler = pb.getMatrixFromQuaternion, pb.getEulerFromQuaternion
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
