"""Physical parameters of the six-wheeled robotic vehicle with articulated suspension (RVAS).

Two presets:

* :data:`RVAS` -- the full-size vehicle of the paper's Table 1.
* :data:`PROTOTYPE` -- the small experimental prototype of the paper's section 5
  (64 mm tires, CHR-GM25-370 gear motors).

Coordinate convention
---------------------
Body frame (ISO 8855, the same as PyBullet's world axes at zero yaw): ``x`` forward, ``y`` left,
``z`` up, origin at the sprung mass's centre of gravity.

* ``l_f``, ``l_m``, ``l_r`` are the *signed* ``x`` coordinates of the front, middle and rear arm
  pivots. Table 1 gives ``l_r = -0.497 m``: the rear pivot lies behind the c.g. (``l_m`` is
  positive: the middle pivot lies ahead of it).
* The pivots lie at ``y = +t_w`` (left) and ``y = -t_w`` (right), ``z = 0``.
* The arm angle ``theta`` is the rotation of the arm about the body's ``+y`` axis, measured from the
  body's ``+x`` axis, so the wheel centre sits at
  ``pivot + l_arm * (cos(theta), 0, -sin(theta))``. Table 1's static angles then read: the front
  arm at ``pi/4`` leads (wheel ahead of and below its pivot) and the middle and rear arms at
  ``3pi/4`` trail (wheel behind and below). With Table 1's pivots the three wheel centres land at
  ``x = 1.069, 0.175, -0.745 m``: almost evenly spaced (0.894 m and 0.920 m), which is what makes
  this reading of the paper's geometry credible. In this convention the horizontal lever of a
  vertical tire force about the pivot is ``l_arm * cos(theta)`` and the vertical lever of a
  longitudinal force is ``l_arm * sin(theta)``; the paper's eq. (3) and (9) measure the angle from
  the vertical instead, which swaps ``sin`` and ``cos`` (at ``+-pi/4`` they have equal magnitude).

Wheel numbering follows the paper's eq. (13): wheels 1, 3, 5 (indices 0, 2, 4) on one side and
2, 4, 6 (indices 1, 3, 5) on the other. Here the odd paper numbers are the left side, so the order
of every per-wheel array in the package is ``FL, FR, ML, MR, RL, RR``. All wheels spin about the
body's ``+y`` axis, so a positive wheel speed rolls the vehicle forward on either side.

Static stance
-------------
The suspension torque at each pivot is ``k_s (theta - theta_static) + c_d theta_dot`` (eq. 10,
written about the static angle) plus a constant preload, computed from these parameters
(:meth:`VehicleParams.static_wheel_loads`, :meth:`VehicleParams.arm_preload_torques`), that holds
the vehicle in equilibrium at exactly ``theta = theta_static`` on flat ground. The six loads are
chosen linear in the wheel's ``x`` position (the only distribution for which every tire's static
deflection lies on one plane, so the body can settle with all six arms at their static angle).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np

GRAVITY = 9.81
"""Gravitational acceleration used everywhere in the package, m/s^2."""

WHEEL_NAMES = ("FL", "FR", "ML", "MR", "RL", "RR")
"""Names of the six wheels, in the order of every per-wheel array."""

N_WHEELS = 6


@dataclass(frozen=True)
class TireParams:
    """Parameters of the Fiala combined-slip tire model (:mod:`rvas_gym.models.tire`).

    :param slip_stiffness_n: longitudinal slip stiffness ``C_s``, N per unit slip ratio.
    :param cornering_stiffness_n_rad: cornering stiffness ``C_alpha``, N/rad.
    :param vertical_stiffness_n_m: radial stiffness of the tire carcass, N/m.
    :param vertical_damping_n_s_m: radial damping of the tire carcass, N s/m.
    :param contact_half_length_m: half length ``a`` of the contact patch; the pneumatic trail at
        small slip is ``a / 3``.
    :param v_eps_m_s: regularisation speed of the slip denominators (eq. 2 at standstill): below it
        slip is computed against ``v_eps`` instead of the vanishing wheel or ground speed.
    :param omega_eps_rad_s: wheel speed below which the rolling-resistance moment fades linearly to
        zero (so a wheel at rest feels no moment).
    :param rolling_radius_ratio: the effective rolling radius over ``R``: a free-rolling wheel
        advances ``R_e = ratio * R`` per radian (a loaded pneumatic tire's ``R_e`` lies between its
        loaded and unloaded radii). The slip the tire feels is ``R_e omega - v_x``, while an
        estimator that assumes ``R`` sees ``1 - ratio`` more (the paper's prototype on pavement:
        8.1% by distance, section 5.2). Default 1.
    """

    slip_stiffness_n: float
    cornering_stiffness_n_rad: float
    vertical_stiffness_n_m: float
    vertical_damping_n_s_m: float
    contact_half_length_m: float
    v_eps_m_s: float
    omega_eps_rad_s: float
    rolling_radius_ratio: float = 1.0


@dataclass(frozen=True)
class IdealMotorParams:
    """An ideal in-wheel motor: torque limit, power limit and top speed (:class:`~rvas_gym.models.motor.IdealMotor`).

    :param max_torque_nm: peak torque at the wheel, N m.
    :param max_power_w: power limit per wheel, W; above ``max_power_w / max_torque_nm`` rad/s the
        available torque falls as ``P / |omega|``.
    :param max_speed_rad_s: no drive torque in the direction of rotation above this wheel speed.
    """

    max_torque_nm: float
    max_power_w: float
    max_speed_rad_s: float


@dataclass(frozen=True)
class DCMotorParams:
    """A brushed DC gear motor driven by PWM (:class:`~rvas_gym.models.motor.DCMotor`, eq. 24-25).

    Torque constant ``k_t(i)`` of the paper's section 5.3: ``kt_rated`` up to ``i_rated``, then
    falling linearly to ``kt_stall`` at ``i_stall``. All values at the gearbox output.

    :param supply_v: supply voltage, V.
    :param resistance_ohm: armature resistance, ohm.
    :param back_emf_v_s_rad: back-EMF constant at the output shaft, V s/rad.
    :param kt_rated_nm_a: torque constant up to the rated current, N m/A.
    :param kt_stall_nm_a: torque constant at the stall current, N m/A.
    :param i_rated_a: rated current, A.
    :param i_stall_a: stall current, A.
    """

    supply_v: float
    resistance_ohm: float
    back_emf_v_s_rad: float
    kt_rated_nm_a: float
    kt_stall_nm_a: float
    i_rated_a: float
    i_stall_a: float


@dataclass(frozen=True)
class VehicleParams:
    """Every physical parameter of the vehicle, in SI units.

    Symbols follow the paper's nomenclature and Table 1; see the module docstring for the
    coordinate convention. Construct with :meth:`replace` to derive variants: the result is
    validated.

    ``drive_reaction`` says what carries the reaction of the wheel's drive torque. The paper's arm
    moment balance (eq. 9) has the longitudinal tire force acting on the arm with the lever of the
    wheel *centre* (``l_arm cos theta`` in its convention) and no motor torque: the drive's reaction
    is carried by the chassis (``"chassis"``, the default). With ``"arm"`` it is carried by the arm,
    as by an in-wheel motor's stator; then a traction force ``F_x`` loads or unloads the wheel by
    ``F_x (l_arm sin theta + R) / (l_arm |cos theta|)``, 2.25 F_x with Table 1's geometry, which
    exceeds 1/mu: a wheel driven against its arm's sense presses itself down faster than its grip
    grows and can never spin, and the Table 1 vehicle barely turns on the spot.
    """

    name: str
    # masses, kg
    m_s: float
    m_arm: float
    m_w: float
    # sprung-mass inertia about roll, pitch, yaw, kg m^2
    I_x: float
    I_y: float
    I_z: float
    # arm inertia about roll, pitch, yaw (body axes, about the arm's c.g.), kg m^2
    I_arm_x: float
    I_arm_y: float
    I_arm_z: float
    # wheel inertia: about roll and yaw (I_w_x, I_w_z) and about the spin axis (J_w), kg m^2
    I_w_x: float
    I_w_z: float
    J_w: float
    # geometry, m
    l_f: float
    l_m: float
    l_r: float
    t_w: float
    l_arm: float
    R: float
    wheel_width: float
    # static arm angles (front, middle, rear), rad
    theta_static_f: float
    theta_static_m: float
    theta_static_r: float
    # suspension: rotational spring and damper at each pivot
    k_s: float
    c_d: float
    # sprung-mass box used for collision and rendering (length, width, height), m
    body_size: tuple[float, float, float]
    tire: TireParams
    motor: IdealMotorParams | DCMotorParams
    # where the wheel drive torque reacts: "chassis" (the paper's eq. 9) or "arm" (see class doc)
    drive_reaction: str = "chassis"
    # scale of the terrain a kind name gives this vehicle (TerrainSpec.scale): lengths and heights
    terrain_scale: float = 1.0
    # which sensor kit the vehicle carries (rvas_gym.sensors.SENSOR_KITS): "rvas" or "prototype"
    sensor_kit: str = "rvas"
    # notes on choices made where the paper is silent or inconsistent
    notes: tuple[str, ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        positive = (
            "m_s m_arm m_w I_x I_y I_z I_arm_x I_arm_y I_arm_z I_w_x I_w_z J_w "
            "t_w l_arm R wheel_width k_s"
        ).split()
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"VehicleParams.{name} must be a finite positive number, got {value!r}")
        for name in ("c_d", "l_f", "l_m", "l_r", "theta_static_f", "theta_static_m", "theta_static_r"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"VehicleParams.{name} must be a finite number, got {value!r}")
        if self.c_d < 0:
            raise ValueError(f"VehicleParams.c_d must be >= 0, got {self.c_d!r}")
        if not (self.l_f > self.l_m > self.l_r):
            raise ValueError(
                f"arm pivots must be ordered front to rear (l_f > l_m > l_r), got "
                f"l_f={self.l_f}, l_m={self.l_m}, l_r={self.l_r}"
            )
        for name in ("theta_static_f", "theta_static_m", "theta_static_r"):
            theta = getattr(self, name)
            if not (0.05 < theta < math.pi - 0.05):
                raise ValueError(
                    f"VehicleParams.{name}={theta!r} rad puts the wheel level with or above its pivot; "
                    "static arm angles must lie in (0, pi) so the wheel hangs below the pivot"
                )
        if not (math.isfinite(self.terrain_scale) and self.terrain_scale > 0):
            raise ValueError(f"VehicleParams.terrain_scale must be positive, got {self.terrain_scale!r}")
        if not isinstance(self.sensor_kit, str) or not self.sensor_kit:
            raise ValueError(f"VehicleParams.sensor_kit must be a sensor kit's name, got {self.sensor_kit!r}")
        if self.drive_reaction not in ("chassis", "arm"):
            raise ValueError(f"VehicleParams.drive_reaction must be 'chassis' or 'arm', got {self.drive_reaction!r}")
        if len(self.body_size) != 3 or not all(math.isfinite(s) and s > 0 for s in self.body_size):
            raise ValueError(f"VehicleParams.body_size must be three positive lengths, got {self.body_size!r}")
        tire_positive = (
            "slip_stiffness_n cornering_stiffness_n_rad vertical_stiffness_n_m contact_half_length_m "
            "v_eps_m_s omega_eps_rad_s"
        ).split()
        for name in tire_positive:
            value = getattr(self.tire, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TireParams.{name} must be a finite positive number, got {value!r}")
        if not (math.isfinite(self.tire.vertical_damping_n_s_m) and self.tire.vertical_damping_n_s_m >= 0):
            raise ValueError(f"TireParams.vertical_damping_n_s_m must be >= 0, got {self.tire.vertical_damping_n_s_m!r}")
        if not (math.isfinite(self.tire.rolling_radius_ratio) and 0.5 <= self.tire.rolling_radius_ratio <= 1.0):
            raise ValueError("TireParams.rolling_radius_ratio must lie in [0.5, 1] (R_e between half the radius "
                             f"and the radius), got {self.tire.rolling_radius_ratio!r}")
        for f in dataclasses.fields(self.motor):
            value = getattr(self.motor, f.name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{type(self.motor).__name__}.{f.name} must be a finite positive number, got {value!r}")
        if isinstance(self.motor, DCMotorParams):
            m = self.motor
            if not (m.i_stall_a > m.i_rated_a and m.kt_rated_nm_a >= m.kt_stall_nm_a):
                raise ValueError("DCMotorParams needs i_stall_a > i_rated_a and kt_rated_nm_a >= kt_stall_nm_a")

    def replace(self, **changes) -> "VehicleParams":
        """A copy with some fields changed (validated like the original)."""
        return dataclasses.replace(self, **changes)

    # ----- derived geometry -------------------------------------------------------------
    @property
    def m_total(self) -> float:
        """Total vehicle mass, kg: sprung mass plus six arms and six wheels."""
        return self.m_s + 6.0 * (self.m_arm + self.m_w)

    @property
    def peak_torque(self) -> float:
        """The motor's peak torque at the wheel, N m (the DC motor's: at stall, full duty,
        ``k_t(i_stall) i_stall``, eq. 25); a normalised command of 1 asks for it."""
        m = self.motor
        if isinstance(m, DCMotorParams):
            return m.kt_stall_nm_a * m.i_stall_a
        return m.max_torque_nm

    @property
    def top_speed(self) -> float:
        """The wheel's top spin rate, rad/s: the ideal motor's speed limit, or the DC motor's
        no-load speed at full duty ``V / k_e``."""
        m = self.motor
        if isinstance(m, DCMotorParams):
            return m.supply_v / m.back_emf_v_s_rad
        return m.max_speed_rad_s

    @property
    def top_ground_speed(self) -> float:
        """The vehicle's top speed on the ground without slip, ``R * top_speed``, m/s."""
        return self.R * self.top_speed

    @property
    def peak_drive_power(self) -> float:
        """Six motors at peak torque and top speed, ``6 T_peak omega_top``, W (the scale of the
        energy reward and of the energy metrics)."""
        return 6.0 * self.peak_torque * self.top_speed

    @property
    def mean_static_load(self) -> float:
        """Mean static vertical tire force, ``m_total g / 6``, N."""
        return float(self._static_loads.mean())

    @property
    def theta_static(self) -> np.ndarray:
        """Static arm angle per wheel (FL, FR, ML, MR, RL, RR), rad."""
        f, m, r = self.theta_static_f, self.theta_static_m, self.theta_static_r
        return np.array([f, f, m, m, r, r])

    @property
    def pivot_positions(self) -> np.ndarray:
        """Arm pivot positions in the body frame, shape (6, 3), m."""
        xs = [self.l_f, self.l_f, self.l_m, self.l_m, self.l_r, self.l_r]
        ys = [self.t_w, -self.t_w] * 3
        return np.array([[x, y, 0.0] for x, y in zip(xs, ys)])

    def wheel_offsets(self, theta: np.ndarray | None = None) -> np.ndarray:
        """Wheel-centre offset from its pivot, ``l_arm (cos theta, 0, -sin theta)``, shape (6, 3)."""
        th = self.theta_static if theta is None else np.asarray(theta, dtype=float)
        return self.l_arm * np.stack([np.cos(th), np.zeros_like(th), -np.sin(th)], axis=-1)

    def wheel_centres_static(self) -> np.ndarray:
        """Wheel-centre positions in the body frame at the static stance, shape (6, 3), m."""
        return self.pivot_positions + self.wheel_offsets()

    @property
    def ride_height(self) -> float:
        """Height of the sprung mass's c.g. above flat ground at the static stance, m
        (wheel centre depth below the c.g. plus the loaded tire radius)."""
        loads = self.static_wheel_loads()
        deflection = loads / self.tire.vertical_stiffness_n_m
        z = self.wheel_centres_static()[:, 2]
        # wheel loads are linear in x, so deflections lie on a plane; the body settles pitched by
        # a tiny angle. The c.g. height is the mean over wheels of (R - deflection - z).
        return float(np.mean(self.R - deflection - z))

    def static_wheel_loads(self) -> np.ndarray:
        """Static vertical tire force per wheel on flat ground, N, shape (6,) (a copy).

        Loads sum to ``m_total * g``, balance pitch about the vehicle's c.g., are symmetric left to
        right, and are linear in the wheel-centre ``x`` (see the module docstring). Computed once
        per parameter set.
        """
        return self._static_loads.copy()

    @functools.cached_property
    def _static_loads(self) -> np.ndarray:
        centres = self.wheel_centres_static()
        x_w = centres[:, 0]
        # c.g. of the whole vehicle (body at the origin, arms at mid-length, wheels at centres)
        arm_mid = self.pivot_positions + 0.5 * self.wheel_offsets()
        x_cg = (self.m_arm * arm_mid[:, 0].sum() + self.m_w * x_w.sum()) / self.m_total
        d = x_w - x_cg
        weight = self.m_total * GRAVITY
        # F_i = a + b d_i with sum F = W and sum F d = 0 (d measured from the c.g.)
        n = len(d)
        a_mat = np.array([[n, d.sum()], [d.sum(), (d * d).sum()]])
        a, b = np.linalg.solve(a_mat, np.array([weight, 0.0]))
        loads = a + b * d
        loads.flags.writeable = False
        return loads

    def lateral_mobility(self) -> np.ndarray:
        """The vehicle's lateral mobility at its wheels, 1/kg, shape (6, 6) (a copy).

        Entry ``(j, i)`` is the lateral (body ``y``) acceleration of wheel centre ``j`` per newton
        of lateral force at wheel ``i``'s contact point (``R`` below its centre), for the vehicle at
        rest in its static stance, free of the ground, its arms and wheels free on their joints.
        Every joint turns about ``y``, so a lateral force passes them whole to the chassis, and no
        joint moves a wheel centre sideways; but the arms swing freely as the chassis rolls, so the
        chassis carries the arms' and wheels' inertia only in the directions their joints do not
        free: the chassis answers with its articulated-body inertia (each wheel projected out of its
        spin about its axle, then each arm with its wheel out of its swing about its pivot). The
        contact points lie below the c.g., so a lateral force also rolls the vehicle (and, off the
        c.g.'s ``x``, yaws it): all six pushing together move the wheel centres faster than the
        vehicle's mass alone would. This is the mobility of PyBullet's multibody (a test
        steps it). Computed once per parameter set.
        """
        return self._lateral_mobility.copy()

    @property
    def lateral_hub_mass(self) -> float:
        """The wheel hub's effective mass against its tire's lateral force, kg: the inverse of the
        largest eigenvalue of :meth:`lateral_mobility` (the modal mass of the most mobile pattern of
        lateral wheel forces, all six pushing together: the vehicle translates and rolls).

        The tire's semi-implicit step takes it as the hub's lateral mass
        (:func:`rvas_gym.models.tire.implicit_contact_force`; the hub's acceleration from
        everything else comes from the previous physics step). Being no heavier than any pattern's
        modal mass, it never takes the hub for heavier than it is. A hub taken for heavier lets the
        previous step's hub acceleration carry the error of the assumed mass back into the next
        force; for a single hub with ``k_y dt / m >> 1`` (a light vehicle at rest, where ``k_y`` is
        the cornering stiffness over ``v_eps``) that feedback's gain passes one once the assumed
        mass exceeds the true one by 4/3, and the vehicle then oscillates at half the physics rate.
        ``m_total / 6`` is 1.27 times this mass for the RVAS and 1.36 times for the prototype.
        """
        return float(1.0 / self._lateral_mobility_peak)

    @functools.cached_property
    def _lateral_mobility(self) -> np.ndarray:
        def skew(a):
            return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])

        def spatial_inertia(mass, centre, inertia):
            # about the body origin, coordinates (omega, v_origin): v_cg = v_origin - [c]x omega
            g = np.hstack([-skew(centre), np.eye(3)])
            out = mass * g.T @ g
            out[:3, :3] += np.diag(inertia)
            return out

        def freed(inertia, axis_point):
            # articulated inertia through a passive hinge about +y at axis_point (no joint torque)
            s = np.concatenate([[0.0, 1.0, 0.0], np.cross(axis_point, [0.0, 1.0, 0.0])])
            i_s = inertia @ s
            return inertia - np.outer(i_s, i_s) / (s @ i_s)

        pivots = self.pivot_positions
        hubs = self.wheel_centres_static()
        arm_cg = pivots + 0.5 * self.wheel_offsets()
        chassis = spatial_inertia(self.m_s, np.zeros(3), (self.I_x, self.I_y, self.I_z))
        for i in range(N_WHEELS):
            wheel = spatial_inertia(self.m_w, hubs[i], (self.I_w_x, self.J_w, self.I_w_z))
            arm = spatial_inertia(self.m_arm, arm_cg[i], (self.I_arm_x, self.I_arm_y, self.I_arm_z))
            chassis = chassis + freed(arm + freed(wheel, hubs[i]), pivots[i])
        inv = np.linalg.inv(chassis)
        e_y = np.array([0.0, 1.0, 0.0])
        contacts = hubs - np.array([0.0, 0.0, self.R])
        mob = np.empty((N_WHEELS, N_WHEELS))
        for i in range(N_WHEELS):
            acc = inv @ np.concatenate([np.cross(contacts[i], e_y), e_y])  # (alpha, a_origin)
            mob[:, i] = acc[4] + np.cross(acc[:3], hubs)[:, 1]
        mob.flags.writeable = False
        return mob

    @functools.cached_property
    def _lateral_mobility_peak(self) -> float:
        return float(np.max(np.linalg.eigvals(self._lateral_mobility).real))

    def arm_preload_torques(self) -> np.ndarray:
        """Constant torque at each pivot (on the arm, about +y) that holds the static stance, N m.

        Moment balance of arm plus wheel about the pivot at ``theta_static`` with the static load
        ``F_z`` at the contact point below the wheel centre: the preload cancels the moments of the
        tire force and of the arm and wheel weights.
        """
        loads = self.static_wheel_loads()
        dx = self.wheel_offsets()[:, 0]  # wheel-centre x offset from the pivot
        # torque about +y of a vertical force f_z at horizontal offset dx is -dx * f_z
        # (r x F with r = (dx, 0, dz), F = (0, 0, f_z): y-component = dz*0 - dx*f_z)
        tau_tire = -dx * loads
        tau_gravity = dx * self.m_w * GRAVITY + 0.5 * dx * self.m_arm * GRAVITY
        return -(tau_tire + tau_gravity)


# ---------------------------------------------------------------------------------------
# Presets
# ---------------------------------------------------------------------------------------

_RVAS_NOTES = (
    "Table 1 lists C_alpha = 13.963 N/rad and CSLIP = 1 kN/m. For a wheel carrying about 2.4 kN "
    "these are off by the same factor of 1000 in opposite senses of plausibility: 13.963 N/rad would "
    "give 1 N of side force at 4 degrees of slip. We read C_alpha as 13.963 kN/rad (5.8 x the static "
    "wheel load per radian, a normal off-road tire) and CSLIP as 1 kN per percent of slip ratio, "
    "i.e. C_s = 100 kN per unit slip (about 40 x the static load: a stiff tire, which with the "
    "C_s / C_alpha ratio of 7 lets the vehicle skid-steer on mu = 0.8: a spinning wheel's force "
    "turns longitudinal and its lateral grip, which resists the turn, falls).",
    "Table 1 gives inertias without units; we read them as kg m^2, about each body's own c.g.",
    "Tire radial stiffness 250 kN/m and damping 2 kN s/m (10 mm static deflection, damping ratio "
    "about 0.3 on the 45 kg wheel) are not in the paper; they are typical of a 0.62 m off-road tire.",
    "Motor: 600 N m peak (spins a wheel on mu <= 0.8: R mu F_z = 0.31 * 0.8 * 2.4 kN = 595 N m), "
    "10 kW per wheel, top speed 20 rad/s (6.2 m/s).",
)

RVAS = VehicleParams(
    name="rvas",
    m_s=833.4,
    m_arm=61.2,
    m_w=44.83,
    I_x=289.8,
    I_y=915.0,
    I_z=915.0,
    I_arm_x=0.702,
    I_arm_y=1.5,
    I_arm_z=1.5,
    I_w_x=1.14,
    I_w_z=1.14,
    J_w=1.8,
    l_f=0.821,
    l_m=0.423,
    l_r=-0.497,
    t_w=0.660,
    l_arm=0.351,
    R=0.310,
    wheel_width=0.25,
    theta_static_f=math.pi / 4,
    theta_static_m=3 * math.pi / 4,
    theta_static_r=3 * math.pi / 4,
    k_s=8021.0,
    c_d=286.0,
    body_size=(2.0, 0.9, 0.45),
    tire=TireParams(
        slip_stiffness_n=100e3,
        cornering_stiffness_n_rad=13.963e3,
        vertical_stiffness_n_m=250e3,
        vertical_damping_n_s_m=2000.0,
        contact_half_length_m=0.08,
        v_eps_m_s=0.3,
        omega_eps_rad_s=0.5,
    ),
    motor=IdealMotorParams(max_torque_nm=600.0, max_power_w=10e3, max_speed_rad_s=20.0),
    notes=_RVAS_NOTES,
)
"""The full-size RVAS of the paper's Table 1 (1,470 kg in all)."""

_PROTOTYPE_NOTES = (
    "Section 5 gives the wheel (64 mm tire, 32 g tire, 144 g tire plus in-wheel motor, J_w = "
    "0.5 m r^2 = 1.638e-5 kg m^2) and the motor; the chassis is ours: Table 1's geometry scaled by "
    "the tire-radius ratio 0.032/0.31 (rounded), a 1.0 kg sprung mass (Table 1's 833 kg scaled by "
    "that ratio cubed is 0.92 kg) and 20 g arms; 1.98 kg in all.",
    "Suspension k_s = 1.1 N m/rad gives the same static arm deflection under load (0.07 rad) as "
    "Table 1's k_s does on the RVAS; c_d keeps Table 1's ratio c_d / k_s = 0.036 s.",
    "Tire: C_s = 15 x and C_alpha = 10 x the static wheel load (3.2 N), rubber on a small wheel; "
    "radial stiffness 3.2 kN/m (1 mm static deflection).",
    "Terrain named by kind is built at 0.1 scale for it (TerrainSpec.scale): a 5 mm rough amplitude, "
    "a 21 m long course.",
    "Motor CHR-GM25-370 (12 V, 350 rpm no-load, 1:34): back-EMF 12 V / 36.65 rad/s = 0.327 V s/rad, "
    "armature resistance 12 V / 5.6 A = 2.14 ohm; k_t(i) from section 5.3.",
)

PROTOTYPE = VehicleParams(
    name="prototype",
    m_s=1.0,
    m_arm=0.02,
    m_w=0.144,
    I_x=1.0 * (0.11**2 + 0.06**2) / 12,
    I_y=1.0 * (0.24**2 + 0.06**2) / 12,
    I_z=1.0 * (0.24**2 + 0.11**2) / 12,
    I_arm_x=2e-7,
    I_arm_y=2.2e-6,
    I_arm_z=2.2e-6,
    I_w_x=1.2e-5,
    I_w_z=1.2e-5,
    J_w=1.638e-5,
    l_f=0.085,
    l_m=0.044,
    l_r=-0.051,
    t_w=0.068,
    l_arm=0.036,
    R=0.032,
    wheel_width=0.026,
    theta_static_f=math.pi / 4,
    theta_static_m=3 * math.pi / 4,
    theta_static_r=3 * math.pi / 4,
    k_s=1.1,
    c_d=0.04,
    body_size=(0.24, 0.11, 0.06),
    tire=TireParams(
        slip_stiffness_n=50.0,
        cornering_stiffness_n_rad=32.0,
        vertical_stiffness_n_m=3200.0,
        vertical_damping_n_s_m=20.0,
        contact_half_length_m=0.006,
        v_eps_m_s=0.03,
        omega_eps_rad_s=0.5,
        # calibrated once on the paper's section 5.2: on pavement the prototype covered 2,590 mm
        # while its Hall sensors counted 2,817.51 mm (8.075%), so R_e / R = 2590 / 2817.51
        rolling_radius_ratio=2590.0 / 2817.51,
    ),
    motor=DCMotorParams(
        supply_v=12.0,
        resistance_ohm=12.0 / 5.6,
        back_emf_v_s_rad=12.0 / (350 * 2 * math.pi / 60),
        kt_rated_nm_a=0.335,
        kt_stall_nm_a=0.335 - 0.124,
        i_rated_a=1.7,
        i_stall_a=5.6,
    ),
    terrain_scale=0.1,
    sensor_kit="prototype",
    notes=_PROTOTYPE_NOTES,
)
"""The small experimental prototype of the paper's section 5."""

PRESETS = {"rvas": RVAS, "prototype": PROTOTYPE}


def get_vehicle(vehicle: str | VehicleParams) -> VehicleParams:
    """Resolve a preset name (``"rvas"``, ``"prototype"``) or pass a :class:`VehicleParams` through."""
    if isinstance(vehicle, VehicleParams):
        return vehicle
    try:
        return PRESETS[vehicle]
    except (KeyError, TypeError):
        raise ValueError(f"unknown vehicle {vehicle!r}; choose one of {sorted(PRESETS)} or pass VehicleParams") from None
