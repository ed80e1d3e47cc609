"""Deformable ground: Bekker's pressure-sinkage law and the Janosi-Hanamoto shear law, as the
terramechanics of a rigid wheel on soft soil (Wong, *Theory of Ground Vehicles*, 4th ed., sections
2.2-2.4; Bekker, *Theory of Land Locomotion*, 1956).

Pure functions, no PyBullet: the simulator's substep (:mod:`rvas_gym.sim.kernel` and its C mirror)
calls them per wheel in contact when the terrain has a soil (``TerrainSpec(soil=...)``). A wheel
of width ``b`` and diameter ``D`` carrying ``W`` (the tire's vertical force ``F_z``)::

    p       = (k_c / b + k_phi) z^n                         pressure at sinkage z (Bekker)
    z_0     = (3 W / ((3 - n) (k_c / b + k_phi) b sqrt(D)))^(2 / (2n + 1))     static sinkage
    R_c     = b (k_c / b + k_phi) z_0^(n + 1) / (n + 1)     compaction resistance, N
    L       = max(2 a, sqrt(D z_0))                         contact length: the tire's own patch (half
                                                            length a) or the sunk arc, the longer
    F_max   = c b L + W tan(phi)                            the soil's shear strength (Mohr-Coulomb)
    F(s)    = F_max (1 - K / (s L) (1 - exp(-s L / K)))     thrust at slip s (Janosi-Hanamoto)
    C_soil  = dF/ds at s = 0 = F_max L / (2 K)              the soil's slip stiffness, N

How the simulator uses them: the compaction resistance ``R_c`` is a force on the wheel's hub
against its travel (the horizontal part of the soil's pressure on the rim, whose line of action
passes through the axle: it loads the vehicle, not the wheel's spin), faded in over ``|v_x| <=
v_eps`` so a wheel at rest feels none; the tire's own grip is capped at the soil's strength
(``mu F_z <= F_max``); and the tire carcass and the soil shear in series, so the brush model's
slip and cornering stiffnesses become ``C C_soil / (C + C_soil)``. A tire that must push the
vehicle through the soil therefore slips: the thrust it needs is ``R_c`` on every wheel, on a
slip stiffness far below the carcass's. Sinkage itself is not modelled as geometry (the wheel
rides on the heightfield); ``z_0`` only sets the contact length and the resistance.

That is ``TerrainSpec(sinkage="static")``, the default. With ``sinkage="slip"`` (the soft-soil task,
``RVAS-SoftSoil-v0``) two effects of real soft ground are added:

- **Slip-sinkage** (Lyasko 2010; Ding et al. 2011 measured it on rover wheels): the sinkage a driven
  wheel settles at grows with its slip ratio ``i``, ``z = z_0 (1 + i) / (1 - 0.5 i)``, up to ``4 z_0``
  spinning in place (:func:`lyasko_sinkage`). Each wheel's sinkage is a state of the simulation
  (``TruthState.sinkage``): it digs toward that value as soil passes under it, by travel and by slip,
  and climbs out of a hole only by travelling (:func:`sinkage_step`). The contact length, the
  shear strength and the compaction resistance follow the sunk depth.
- **Multi-pass** (Wong, section 2.5): each wheel leaves a rut as deep as it sank, laid on the
  terrain's grid (the kernel's rut map, as wide as the wheel), and a wheel that runs in a rut pays
  only for compacting the soil below it, ``R_c = b k (z^(n+1) - z_rut^(n+1)) / (n + 1)``
  (:func:`wheel_in_rut`). Driving straight, the middle and rear wheels run in the front wheels'
  ruts: the front pair compact fresh soil, the others little more.

Together they give a drawbar pull that peaks at a slip well above zero (:func:`drawbar_pull`):
more slip buys Janosi-Hanamoto thrust and costs sinkage, and a wheel pushed past the peak digs
itself in. ``tests/test_soil.py`` holds the simulator to these laws (the sinkage to Lyasko's at
each wheel's load and slip, Newton along a straight drive to the multi-pass resistance).

:data:`SOILS` holds Wong's measured Bekker and Mohr-Coulomb values (his table of terrain values)
for a few soils; their shear moduli ``K`` are assumed, typical of each class (about 2.5 cm for
sand and loam, 0.6 cm for clay at its densest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


@dataclass(frozen=True)
class Soil:
    """A soil's terramechanics parameters.

    :param n: exponent of sinkage (Bekker), dimensionless.
    :param k_c: cohesive modulus of deformation, N/m^(n+1).
    :param k_phi: frictional modulus of deformation, N/m^(n+2).
    :param cohesion: cohesion ``c``, Pa.
    :param friction_angle_deg: angle of internal shearing resistance ``phi``, degrees.
    :param shear_modulus: shear deformation modulus ``K`` (Janosi-Hanamoto), m.
    """

    n: float
    k_c: float
    k_phi: float
    cohesion: float
    friction_angle_deg: float
    shear_modulus: float

    def __post_init__(self) -> None:
        checks = {"n": lambda: 0.0 < self.n < 3.0, "k_c": lambda: self.k_c >= 0.0, "k_phi": lambda: self.k_phi >= 0.0,
                  "cohesion": lambda: self.cohesion >= 0.0,
                  "friction_angle_deg": lambda: 0.0 <= self.friction_angle_deg < 90.0,
                  "shear_modulus": lambda: self.shear_modulus > 0.0}
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and ok()):
                raise ValueError(f"Soil.{name}={value!r} is out of range (n in (0, 3), moduli and cohesion >= 0, "
                                 "friction angle in [0, 90) degrees, shear modulus > 0)")
        if self.k_c + self.k_phi <= 0.0:
            raise ValueError("Soil needs k_c + k_phi > 0 (a soil with no modulus would sink without bound)")

    def modulus(self, width: float) -> float:
        """Bekker's ``k_c / b + k_phi`` for a wheel of width ``b``, N/m^(n+2)."""
        return self.k_c / width + self.k_phi


SOILS: dict[str, Soil] = {
    # n, k_c, k_phi, c, phi: Wong, Theory of Ground Vehicles (terrain values); K assumed
    "dry_sand": Soil(n=1.1, k_c=0.99e3, k_phi=1528.43e3, cohesion=1.04e3, friction_angle_deg=28.0,
                     shear_modulus=0.025),
    "sandy_loam": Soil(n=0.7, k_c=5.27e3, k_phi=1515.04e3, cohesion=1.72e3, friction_angle_deg=29.0,
                       shear_modulus=0.025),
    "clayey_soil": Soil(n=0.5, k_c=13.19e3, k_phi=692.15e3, cohesion=4.14e3, friction_angle_deg=13.0,
                        shear_modulus=0.006),
    "heavy_clay": Soil(n=0.13, k_c=12.70e3, k_phi=1555.95e3, cohesion=68.95e3, friction_angle_deg=34.0,
                       shear_modulus=0.006),
}
"""Named soils (Wong's measurements: dry sand at 0% moisture, sandy loam at 15%, clayey soil at 38%,
heavy clay at 25%); ``TerrainSpec(soil="dry_sand")`` or a :class:`Soil`."""


def as_soil(soil) -> Soil | None:
    """A :class:`Soil` from a name of :data:`SOILS`, a ``Soil``, or ``None`` (rigid ground)."""
    if soil is None or isinstance(soil, Soil):
        return soil
    if isinstance(soil, str):
        if soil not in SOILS:
            raise ValueError(f"unknown soil {soil!r}; choose one of {sorted(SOILS)} or pass a Soil")
        return SOILS[soil]
    raise ValueError(f"soil must be None, a name of {sorted(SOILS)} or a Soil, got {type(soil).__name__}")


def soil_constants(soil: Soil, width: float, radius: float) -> tuple[float, ...]:
    """What the substep needs per soil and wheel: ``(q, z_exp, rc, n1, cb, tan_phi, inv_2k)`` with
    ``z_0 = (q W)^z_exp``, ``R_c = rc z_0^n1``, ``F_max = cb L + W tan_phi`` and ``C_soil = F_max L
    inv_2k`` (module docstring)."""
    k = soil.modulus(width)
    d = 2.0 * radius
    q = 3.0 / ((3.0 - soil.n) * k * width * math.sqrt(d))
    return (q, 2.0 / (2.0 * soil.n + 1.0), width * k / (soil.n + 1.0), soil.n + 1.0, soil.cohesion * width,
            math.tan(math.radians(soil.friction_angle_deg)), 1.0 / (2.0 * soil.shear_modulus))


def wheel_on_soil(constants, fz: float, radius: float, half_length: float) -> tuple[float, float, float, float]:
    """``(z_0, R_c, F_max, C_soil)`` of a wheel of ``radius`` whose tire's patch has
    ``half_length``, carrying ``fz`` >= 0 (module docstring); all zero for an unloaded wheel."""
    q, z_exp, rc, n1, cb, tan_phi, inv_2k = constants
    if not fz > 0.0:  # written as the C kernel's test, so that NaN takes the same branch
        return 0.0, 0.0, 0.0, 0.0
    z0 = _pow(q * fz, z_exp)
    length = math.sqrt(2.0 * radius * z0)
    if length < 2.0 * half_length:
        length = 2.0 * half_length
    f_max = cb * length + fz * tan_phi
    return z0, rc * _pow(z0, n1), f_max, f_max * length * inv_2k


def _pow(x: float, y: float) -> float:
    """``x ** y`` for ``x >= 0``, ``inf`` where Python would raise ``OverflowError`` (as C's ``pow``)."""
    try:
        return x ** y
    except OverflowError:
        return math.inf


def series_stiffness(c_tire: float, c_soil: float) -> float:
    """The carcass and the soil in series: ``C C_soil / (C + C_soil)`` (``C`` where there is no soil
    stiffness to add, ``c_soil <= 0``)."""
    return c_tire if c_soil <= 0.0 else c_tire * c_soil / (c_tire + c_soil)


# ---------------------------------------------------------------------------- slip-sinkage, ruts
SINKAGE_MODELS = ("static", "slip")
"""How a wheel sinks (``TerrainSpec(sinkage=...)``): ``"static"``, Bekker's static sinkage ``z_0`` at
the wheel's load, whatever it does (the model above); ``"slip"``, sinkage that grows with slip (Lyasko)
and ruts that the following wheels run in (multi-pass), below."""


def lyasko_sinkage(z0: float, slip: float) -> float:
    """Slip-sinkage after Lyasko (2010, *J. Terramechanics* 47, "LSA model for sinkage predictions"):
    ``z = z_0 (1 + i) / (1 - 0.5 i)`` for a driven wheel at slip ratio ``i``, clipped to ``[0, 1]``:
    a free-rolling wheel sinks ``z_0``, one spinning in place ``4 z_0`` (a braked wheel, ``i < 0``, is
    taken at ``z_0``). Ding et al. (2011) measured the same rise of sinkage with slip for planetary-rover
    wheels in sand: the soil the grousers shear away under the wheel lets it dig down."""
    i = 0.0 if not slip > 0.0 else (1.0 if slip > 1.0 else slip)
    return z0 * (1.0 + i) / (1.0 - 0.5 * i)


def sinkage_step(z: float, z0: float, slip: float, v_x: float, s_x: float, length: float, dt: float) -> float:
    """A wheel's sinkage after a physics substep of ``dt`` (``"slip"`` sinkage).

    The load sinks the wheel at once: ``z >= z_0``. Toward the slip-sinkage of
    :func:`lyasko_sinkage` the wheel digs as soil passes under it, by travel and by slip: the gap
    closes at the rate ``(|v_x| + |s_x|) / L`` (``s_x = R_e omega - v_x`` the slip velocity, ``L`` the
    contact length), so a wheel spinning in place digs itself in within a few contact lengths of
    slip. Out of a hole it climbs only by travelling (rate ``|v_x| / L``): a wheel that stops spinning
    stays as deep as it dug until it rolls onto fresh soil.
    """
    if z < z0:
        z = z0
    target = lyasko_sinkage(z0, slip)
    av = v_x if v_x > 0.0 else -v_x
    if target > z:
        rate = av + (s_x if s_x > 0.0 else -s_x)
    else:
        rate = av
    k = rate * dt / length
    if k > 1.0:
        k = 1.0
    step = z + k * (target - z)
    # rounding may carry one ulp past the target: the sinkage stays between where it was and its target
    if target > z:
        return step if step < target else target
    return step if step > target else target


def contact_length(radius: float, half_length: float, z: float) -> float:
    """``L = max(2 a, sqrt(2 R z))``: the tire's own patch or the sunk arc, the longer."""
    length = math.sqrt(2.0 * radius * z)
    return length if length > 2.0 * half_length else 2.0 * half_length


def wheel_in_rut(constants, fz: float, radius: float, half_length: float, z: float,
                 z_rut: float) -> tuple[float, float, float]:
    """``(R_c, F_max, C_soil)`` of a wheel sunk by ``z`` into soil that a wheel ahead already pressed
    down by ``z_rut`` (multi-pass: the middle and rear wheels run in the front wheel's rut).

    The compaction resistance is the work of pressing the soil from ``z_rut`` on down to ``z``,
    ``R_c = b k (z^(n+1) - z_rut^(n+1)) / (n + 1)`` (zero inside a rut as deep as the wheel sinks:
    Wong's multi-pass observation that the following wheels of a column roll on the soil the first one
    compacted); the shear strength ``F_max`` and the slip stiffness take the contact length of the
    sunk wheel. All zero for an unloaded wheel."""
    _, _, rc, n1, cb, tan_phi, inv_2k = constants
    if not fz > 0.0:
        return 0.0, 0.0, 0.0
    length = contact_length(radius, half_length, z)
    f_max = cb * length + fz * tan_phi
    r_c = rc * (_pow(z, n1) - _pow(z_rut, n1)) if z > z_rut else 0.0
    return r_c, f_max, f_max * length * inv_2k


def static_sinkage(constants, fz: float) -> float:
    """Bekker's static sinkage ``z_0`` at load ``fz`` (zero for an unloaded wheel)."""
    if not fz > 0.0:
        return 0.0
    return _pow(constants[0] * fz, constants[1])


def drawbar_pull(soil: Soil, width: float, radius: float, half_length: float, fz: float, slip: float,
                 z_rut: float = 0.0) -> float:
    """Steady drawbar pull of one wheel at slip ``slip`` under ``"slip"`` sinkage: the Janosi-Hanamoto
    thrust at the slip-sunk contact length minus the compaction resistance below ``z_rut`` (N). Its
    maximum lies at a slip well above zero on the weaker soils: more slip buys thrust and costs sinkage.

    The soil's side alone: the simulator also caps the tire's grip at ``mu F_z`` and shears the carcass
    in series with the soil (module docstring), which this leaves out. So where cohesion dominates it
    exceeds what a tire can pull (1.65 ``F_z`` on heavy clay at the full-size wheel's load), and a
    barely loaded wheel still pulls the cohesion over the tire's patch, ``c b 2 a`` times the
    Janosi-Hanamoto factor (23 N on dry sand at slip 0.3).
    """
    c = soil_constants(soil, width, radius)
    z = lyasko_sinkage(static_sinkage(c, fz), slip)
    r_c, f_max, _ = wheel_in_rut(c, fz, radius, half_length, z, z_rut)
    length = contact_length(radius, half_length, z)
    x = slip * length / soil.shear_modulus
    # 1 - (1 - e^-x) / x = (x + expm1(-x)) / x: written with expm1 so that a slip too small to shear
    # the soil gives the thrust F_max x / 2, not the F_max that 1 - exp(-x) == 0 would round to
    thrust = f_max * ((x + math.expm1(-x)) / x) if x > 0.0 else 0.0
    return thrust - r_c
