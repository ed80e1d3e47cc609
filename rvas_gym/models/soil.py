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
