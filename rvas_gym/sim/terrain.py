"""Seeded terrain generators: a heightfield plus friction and rolling-resistance maps.

Every generator takes a :class:`TerrainSpec` and a seed and returns a :class:`Terrain` (plain NumPy
arrays, no PyBullet): the same spec and seed give the same terrain, bit for bit.

Kinds (:data:`TERRAIN_KINDS`):

``flat``
    Pavement: zero height, ``mu = 0.8`` (``params: mu``).
``rough``
    Fractal (multi-octave value-noise) heights; ``params: amplitude`` (RMS height, m; default
    0.05 m for the full-size vehicle), ``wavelength`` (longest wavelength, m), ``octaves``,
    ``persistence``, ``mu``.
``offroad``
    ``rough`` plus patches of gravel, mud and wet grass (:data:`SURFACES`) with lower friction and
    higher rolling resistance; ``params: patch_scale`` (m), ``patch_fraction`` (share of the area
    covered by patches), and the ``rough`` parameters.
``split_mu``
    Flat; ``y >= 0`` (the vehicle's left, driving along ``+x``) has ``mu_left`` (default 0.8),
    ``y < 0`` has ``mu_right`` (default 0.2).
``slope``
    A plane rising along ``+x`` with ``grade`` (rise over run, default 0.1), ``mu``.
``course``
    A climbing course (:func:`course_obstacles`): every ``spacing`` m (default 5, jittered) from
    ``first_step_x`` (default 6 m past the start line) one obstacle of ``height`` (default
    0.15 m), drawn from the seed among blocks (a short plateau the axles straddle), ledges (a
    plateau the whole vehicle climbs onto and drops off), ditches (``-height``) and rocks (a
    block under one side's wheels only, ``rock_offset`` from the centre line), at friction
    ``mu``; 120 x 16 m at 0.05 m.
``steps``
    Flat with discrete rectangular obstacles across the whole width: ``step_height`` (default
    0.05 m), ``step_length`` (plateau length along x, default 1.5 m), ``spacing`` (default 6 m),
    ``first_step_x`` (default 8 m past the start line). A negative ``step_height`` makes ditches.

Every parameter has a physical range (:data:`PARAM_BOUNDS`: friction in (0, 2], RMS roughness up
to 0.5 m, grades within +-100%, steps and ditches within +-1 m, whole octaves 1-12, fractions in
[0, 1]; lengths times the spec's ``scale``), and the rules that tie them together hold (a
wavelength and a patch scale of at least two grid cells, a plateau of at least one cell and no
longer than the spacing, the first step on the terrain): :class:`TerrainSpec` raises
``ValueError`` naming the parameter, its value and the range before anything is generated.

Sizes and frames. The terrain is centred on the world origin, ``x`` from ``-length/2`` to
``+length/2`` and ``y`` from ``-width/2`` to ``+width/2``; vehicles start at :attr:`Terrain.start_xy`,
10 m in from the ``-x`` edge, heading ``+x``. The default length (210 m) holds a 30 s episode at
the full-size vehicle's top speed (6.2 m/s, 186 m) from that start with 14 m to spare. ``scale``
rescales every length and height of a spec (0.1 suits the prototype).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy import ndimage, sparse

from rvas_gym.models.soil import SINKAGE_MODELS, Soil, as_soil

SURFACES: dict[str, tuple[float, float]] = {
    "pavement": (0.8, 0.015),
    "gravel": (0.6, 0.03),
    "mud": (0.35, 0.08),
    "wet_grass": (0.3, 0.05),
}
"""Surface name -> (friction coefficient mu, rolling-resistance coefficient f_rr)."""

_DEFAULT_RESOLUTION = {"flat": 1.0, "rough": 0.2, "offroad": 0.2, "split_mu": 1.0, "slope": 1.0, "steps": 0.05,
                       "course": 0.05}
_DEFAULT_SIZE = {
    "flat": (210.0, 60.0),
    "rough": (210.0, 40.0),
    "offroad": (210.0, 40.0),
    "split_mu": (210.0, 40.0),
    "slope": (210.0, 40.0),
    "steps": (60.0, 8.0),
    "course": (120.0, 16.0),
}
_DEFAULT_PARAMS: dict[str, dict[str, float]] = {
    "flat": {"mu": 0.8},
    "rough": {"amplitude": 0.05, "wavelength": 8.0, "octaves": 5, "persistence": 0.55, "mu": 0.8},
    "offroad": {
        "amplitude": 0.05,
        "wavelength": 8.0,
        "octaves": 5,
        "persistence": 0.55,
        "patch_scale": 12.0,
        "patch_fraction": 0.45,
    },
    "split_mu": {"mu_left": 0.8, "mu_right": 0.2},
    "slope": {"grade": 0.1, "mu": 0.8},
    "steps": {"step_height": 0.05, "step_length": 1.5, "spacing": 6.0, "first_step_x": 8.0, "mu": 0.8},
    "course": {"height": 0.15, "spacing": 5.0, "first_step_x": 6.0, "mu": 0.6, "rock_offset": 0.66},
}


PARAM_BOUNDS: dict[str, tuple[float, float, bool, bool]] = {
    "mu": (0.0, 2.0, True, False),
    "mu_left": (0.0, 2.0, True, False),
    "mu_right": (0.0, 2.0, True, False),
    "amplitude": (0.0, 0.5, False, True),
    "wavelength": (0.0, 1000.0, True, True),
    "octaves": (1, 12, False, False),
    "persistence": (0.0, 1.0, False, False),
    "patch_scale": (0.0, 1000.0, True, True),
    "patch_fraction": (0.0, 1.0, False, False),
    "grade": (-1.0, 1.0, False, False),
    "step_height": (-1.0, 1.0, False, True),
    "step_length": (0.0, 1000.0, True, True),
    "spacing": (0.0, 1000.0, True, True),
    "first_step_x": (0.0, 1000.0, False, True),
    "height": (0.0, 1.0, False, True),
    "rock_offset": (0.0, 10.0, False, True),
}
"""Parameter name -> ``(low, high, low_open, scaled)``: the accepted range ``[low, high]`` (``(low,
high]`` where ``low_open``), in m times the spec's :attr:`TerrainSpec.scale` where ``scaled``. The
bounds are those of ground the package's vehicles can meet: friction up to 2 (racing rubber on
dry asphalt reaches about 1.5); RMS roughness up to 0.5 m (ten times the default, beyond a
wheel's diameter); grades up to 100% (45 degrees) either way; steps and ditches up to 1 m (three
wheel radii of the RVAS); whole octaves 1 to 12 (a 12th octave of an 8 m wavelength is 2 mm);
``persistence`` and ``patch_fraction`` are fractions. Beyond a bound :class:`TerrainSpec` raises
``ValueError`` naming the parameter, its value and the range, before anything is generated."""


SLIP_SINKAGE_RESOLUTION = 0.1
"""m (times the vehicle's scale): the grid of a task's terrain with ``"slip"`` sinkage, fine enough
for the ruts of wheels 0.25 m wide to lie in three cells across (``rvas_gym.envs.tasks.terrain_for``)."""


def default_params(kind: str) -> dict[str, float]:
    """The parameters a terrain ``kind`` takes, with their defaults."""
    if kind not in _DEFAULT_PARAMS:
        raise ValueError(f"unknown terrain kind {kind!r}; choose one of {sorted(_DEFAULT_PARAMS)}")
    return dict(_DEFAULT_PARAMS[kind])


@dataclass(frozen=True)
class TerrainSpec:
    """What terrain to build. Unset fields take the kind's defaults (module docstring).

    :param kind: one of :data:`TERRAIN_KINDS`.
    :param size: ``(length, width)`` in m, along x and y.
    :param resolution: heightfield cell size, m.
    :param params: kind-specific parameters (module docstring); unknown names raise ``ValueError``.
    :param scale: multiplies every length and height (and the default resolution).
    :param soil: the ground under the whole terrain: ``None`` (rigid, the default), a name of
        :data:`rvas_gym.models.soil.SOILS` (``"dry_sand"``, ``"sandy_loam"``, ...) or a
        :class:`~rvas_gym.models.soil.Soil`: Bekker sinkage and compaction resistance and the soil's
        shear in series with the tire (:mod:`rvas_gym.models.soil`).
    :param sinkage: how a wheel sinks into the soil (:data:`rvas_gym.models.soil.SINKAGE_MODELS`):
        ``"static"`` (the default), Bekker's sinkage at the wheel's load; ``"slip"``, sinkage that
        grows with slip (Lyasko) and ruts that the following wheels run in, compacted (multi-pass).
        ``"slip"`` needs a ``soil``.
    """

    kind: str = "flat"
    size: tuple[float, float] | None = None
    resolution: float | None = None
    params: dict[str, float] = field(default_factory=dict)
    scale: float = 1.0
    soil: Any = None
    sinkage: str = "static"

    def __post_init__(self) -> None:
        as_soil(self.soil)  # ValueError on an unknown soil
        if self.sinkage not in SINKAGE_MODELS:
            raise ValueError(f"unknown sinkage {self.sinkage!r}; choose one of {list(SINKAGE_MODELS)}")
        if self.sinkage == "slip" and self.soil is None:
            raise ValueError("sinkage='slip' needs a soil (TerrainSpec(soil='dry_sand', sinkage='slip')); "
                             "rigid ground does not sink")
        if self.kind not in TERRAIN_KINDS:
            raise ValueError(f"unknown terrain {self.kind!r}; choose one of {sorted(TERRAIN_KINDS)}")
        unknown = set(self.params) - set(_DEFAULT_PARAMS[self.kind])
        if unknown:
            raise ValueError(
                f"unknown parameter(s) {sorted(unknown)} for terrain {self.kind!r}; "
                f"valid: {sorted(_DEFAULT_PARAMS[self.kind])}"
            )
        for k, v in self.params.items():
            if isinstance(v, bool) or not (isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v)):
                raise ValueError(f"terrain parameter {k}={v!r} must be a finite number")
        if not (isinstance(self.scale, (int, float, np.integer, np.floating)) and not isinstance(self.scale, bool)
                and math.isfinite(self.scale) and 0.01 <= self.scale <= 10.0):
            raise ValueError(f"terrain scale={self.scale!r} must lie in [0.01, 10] (the prototype's is 0.1)")
        def number(v) -> bool:
            return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))

        if self.size is not None and not (isinstance(self.size, (tuple, list)) and len(self.size) == 2
                                          and all(number(v) for v in self.size)):
            raise ValueError(f"terrain size must be (length, width), two numbers in m, got {self.size!r}")
        if self.resolution is not None and not number(self.resolution):
            raise ValueError(f"terrain resolution must be a number of m, got {self.resolution!r}")
        length, width = self.resolved_size
        res = self.resolved_resolution
        if not (length > 0 and width > 0 and math.isfinite(length) and math.isfinite(width)):
            raise ValueError(f"terrain size must be two positive lengths, got {self.size!r}")
        if not (math.isfinite(res) and res > 0):
            raise ValueError(f"terrain resolution must be positive, got {self.resolution!r}")
        n = (int(round(length / res)) + 1) * (int(round(width / res)) + 1)
        if n > 4_000_000:
            raise ValueError(f"terrain of {length} x {width} m at {res} m has {n} cells; the limit is 4,000,000")
        if min(length, width) < 4 * res:
            raise ValueError(f"terrain {length} x {width} m is smaller than 4 cells of {res} m")
        self._check_bounds(length, res)

    def _check_bounds(self, length: float, res: float) -> None:
        """Every parameter against :data:`PARAM_BOUNDS` (lengths times :attr:`scale`) and the
        rules that tie parameters to each other and to the grid (module docstring)."""
        for k in self.params:
            lo, hi, lo_open, scaled = PARAM_BOUNDS[k]
            v = self.params[k]
            lo_s, hi_s = (lo * self.scale, hi * self.scale) if scaled else (lo, hi)
            if k == "octaves" and (isinstance(v, bool) or float(v) != int(v)):
                raise ValueError(f"terrain parameter octaves={v!r} must be a whole number in [{lo:g}, {hi:g}]")
            if (v <= lo_s if lo_open else v < lo_s) or v > hi_s:
                unit = " m" if scaled else ""
                raise ValueError(f"terrain parameter {k}={v!r} is outside {'(' if lo_open else '['}{lo_s:g}, "
                                 f"{hi_s:g}]{unit} for terrain {self.kind!r}")
        kind = self.kind
        if kind in ("rough", "offroad") and self.param("wavelength") < 2 * res:
            raise ValueError(f"terrain parameter wavelength={self.param('wavelength')!r} m is below two grid cells "
                             f"({2 * res:g} m): every octave would alias, leaving flat ground")
        if kind == "offroad" and self.param("patch_scale") < 2 * res:
            raise ValueError(f"terrain parameter patch_scale={self.param('patch_scale')!r} m must be at least two "
                             f"grid cells ({2 * res:g} m)")
        if kind == "course":
            if self.param("spacing") < 3.0 * self.scale:
                raise ValueError(f"terrain parameter spacing={self.param('spacing')!r} m is below the course's "
                                 f"longest obstacle ({3.0 * self.scale:g} m)")
            start = min(10.0 * self.scale, 0.25 * length)
            if self.param("first_step_x") >= length - start:
                raise ValueError(f"terrain parameter first_step_x={self.param('first_step_x')!r} m lies beyond the "
                                 f"terrain's end ({length - start:g} m past the start line)")
            if self.param("rock_offset") + 0.3 * self.scale >= 0.5 * self.resolved_size[1]:
                raise ValueError(f"terrain parameter rock_offset={self.param('rock_offset')!r} m puts the rocks off "
                                 f"the terrain's width ({self.resolved_size[1]:g} m)")
        if kind == "steps":
            plateau, spacing = self.param("step_length"), self.param("spacing")
            if plateau < res:
                raise ValueError(f"terrain parameter step_length={plateau!r} m is below the grid's cell ({res:g} m): "
                                 "the steps would fall between grid nodes")
            if spacing < plateau:
                raise ValueError(f"terrain parameter spacing={spacing!r} m is shorter than step_length={plateau!r} m "
                                 "(steps would merge into one raised plane)")
            start = min(10.0 * self.scale, 0.25 * length)
            room = length - start
            if self.param("first_step_x") >= room:
                raise ValueError(f"terrain parameter first_step_x={self.param('first_step_x')!r} m lies beyond the "
                                 f"terrain's end ({room:g} m past the start line)")

    @property
    def resolved_size(self) -> tuple[float, float]:
        length, width = self.size if self.size is not None else _DEFAULT_SIZE[self.kind]
        if self.size is None:
            length, width = length * self.scale, width * self.scale
        return float(length), float(width)

    @property
    def resolved_resolution(self) -> float:
        if self.resolution is not None:
            return float(self.resolution)
        return _DEFAULT_RESOLUTION[self.kind] * self.scale

    def param(self, name: str) -> float:
        """A parameter's value, defaulted; lengths and heights are multiplied by :attr:`scale`."""
        value = self.params.get(name, _DEFAULT_PARAMS[self.kind][name])
        if name in ("amplitude", "wavelength", "patch_scale", "step_height", "step_length", "spacing", "first_step_x",
                    "height", "rock_offset"):
            if name not in self.params:
                value *= self.scale
        return float(value)

    def replace(self, **changes) -> "TerrainSpec":
        return dataclasses.replace(self, **changes)


@dataclass
class Terrain:
    """A generated terrain: heights and surface maps on a regular grid centred on the origin.

    Arrays have shape ``(ny, nx)``: row ``j`` is ``y = y0 + j * resolution``, column ``i`` is
    ``x = x0 + i * resolution``.

    :ivar heights: terrain height, m.
    :ivar mu: friction coefficient.
    :ivar rolling_resistance: rolling-resistance coefficient ``f_rr``.
    """

    spec: TerrainSpec
    seed: int | None
    heights: np.ndarray
    mu: np.ndarray
    rolling_resistance: np.ndarray
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def soil(self) -> Soil | None:
        """The spec's soil as a :class:`~rvas_gym.models.soil.Soil` (``None``: rigid ground)."""
        return as_soil(self.spec.soil)

    @property
    def x0(self) -> float:
        return -0.5 * (self.heights.shape[1] - 1) * self.resolution

    @property
    def y0(self) -> float:
        return -0.5 * (self.heights.shape[0] - 1) * self.resolution

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)``, m."""
        return (self.x0, -self.x0, self.y0, -self.y0)

    @property
    def start_xy(self) -> tuple[float, float]:
        """Where a vehicle starts: 10 m (times the spec's scale) in from the -x edge, on the centre line."""
        margin = min(10.0 * self.spec.scale, 0.25 * (-2 * self.x0))
        return (self.x0 + margin, 0.0)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        x_min, x_max, y_min, y_max = self.extent
        return x_min + margin <= x <= x_max - margin and y_min + margin <= y <= y_max - margin

    def height_at(self, x, y):
        """Height by bilinear interpolation (clamped at the edges), m."""
        return self._bilinear(self.heights, x, y)

    def mu_at(self, x, y):
        """Friction coefficient of the cell containing ``(x, y)`` (clamped at the edges)."""
        j, i = self._cell(x, y)
        return self.mu[j, i]

    def _cell(self, x, y):
        ny, nx = self.heights.shape
        i = np.clip(np.rint((np.asarray(x) - self.x0) / self.resolution).astype(int), 0, nx - 1)
        j = np.clip(np.rint((np.asarray(y) - self.y0) / self.resolution).astype(int), 0, ny - 1)
        return j, i

    def _bilinear(self, grid, x, y):
        ny, nx = grid.shape
        fx = np.clip((np.asarray(x, float) - self.x0) / self.resolution, 0, nx - 1)
        fy = np.clip((np.asarray(y, float) - self.y0) / self.resolution, 0, ny - 1)
        i0 = np.minimum(np.floor(fx).astype(int), nx - 2)
        j0 = np.minimum(np.floor(fy).astype(int), ny - 2)
        tx, ty = fx - i0, fy - j0
        g00, g01 = grid[j0, i0], grid[j0, i0 + 1]
        g10, g11 = grid[j0 + 1, i0], grid[j0 + 1, i0 + 1]
        return (1 - ty) * ((1 - tx) * g00 + tx * g01) + ty * ((1 - tx) * g10 + tx * g11)


def _grid(spec: TerrainSpec) -> tuple[np.ndarray, np.ndarray, float]:
    length, width = spec.resolved_size
    res = spec.resolved_resolution
    nx = int(round(length / res)) + 1
    ny = int(round(width / res)) + 1
    x = (np.arange(nx) - 0.5 * (nx - 1)) * res
    y = (np.arange(ny) - 0.5 * (ny - 1)) * res
    return x, y, res


def _bspline_weights(coords: np.ndarray, size: int):
    """Sparse ``(len(coords), size)`` matrix of the cubic B-spline basis: row ``i`` holds the four
    weights by which spline coefficients ``floor(c_i) - 1 .. floor(c_i) + 2`` make the spline's
    value at ``c_i`` (what ``ndimage.map_coordinates(order=3, prefilter=False)`` sums)."""
    base = np.floor(coords).astype(int)
    t = coords - base
    w = np.stack([(1 - t) ** 3, 3 * t**3 - 6 * t**2 + 4, -3 * t**3 + 3 * t**2 + 3 * t + 1, t**3], axis=1) / 6.0
    cols = base[:, None] + np.arange(-1, 3)[None, :]
    if cols.min() < 0 or cols.max() >= size:
        raise ValueError("spline lattice too small for the grid")
    rows = np.repeat(np.arange(len(coords)), 4)
    return sparse.csr_matrix((w.ravel(), (rows, cols.ravel())), shape=(len(coords), size))


def fractal_noise(shape: tuple[int, int], resolution: float, wavelength: float, octaves: int, persistence: float,
                  rng: np.random.Generator) -> np.ndarray:
    """Zero-mean, unit-RMS multi-octave value noise on a grid (cubic-spline interpolated lattices).

    Octave ``k`` has wavelength ``wavelength / 2^k`` and amplitude ``persistence^k``; octaves whose
    wavelength falls below two grid cells are dropped (they would alias).
    """
    ny, nx = shape
    total = np.zeros(shape)
    for k in range(int(octaves)):
        lam = wavelength / 2**k
        if lam < 2 * resolution:
            break
        cells = lam / resolution  # grid cells per lattice cell
        cy = int(math.ceil(ny / cells)) + 4
        cx = int(math.ceil(nx / cells)) + 4
        lattice = rng.standard_normal((cy, cx))
        coeffs = ndimage.spline_filter(lattice, order=3)
        # the cubic spline through the lattice at the grid's nodes: separable on a tensor grid, so
        # two sparse products (4 weights a row) instead of ndimage.map_coordinates' per-point sum
        wy = _bspline_weights(np.arange(ny) / cells + 1.5, cy)
        wx = _bspline_weights(np.arange(nx) / cells + 1.5, cx)
        layer = (wx @ (wy @ coeffs).T).T
        total += persistence**k * layer
    total -= total.mean()
    rms = float(np.sqrt(np.mean(total**2)))
    return total / rms if rms > 0 else total


def _flat(spec, rng):
    x, y, res = _grid(spec)
    h = np.zeros((len(y), len(x)))
    mu = np.full_like(h, spec.param("mu"))
    return h, mu, np.full_like(h, SURFACES["pavement"][1])


def _rough_heights(spec, rng, shape, res):
    noise = fractal_noise(shape, res, spec.param("wavelength"), int(spec.param("octaves")), spec.param("persistence"), rng)
    return spec.param("amplitude") * noise


def _rough(spec, rng):
    x, y, res = _grid(spec)
    h = _rough_heights(spec, rng, (len(y), len(x)), res)
    mu = np.full_like(h, spec.param("mu"))
    return h, mu, np.full_like(h, SURFACES["pavement"][1])


def _offroad(spec, rng):
    x, y, res = _grid(spec)
    shape = (len(y), len(x))
    h = _rough_heights(spec, rng, shape, res)
    # surface classes from a low-frequency field: the lowest `patch_fraction` quantile becomes
    # patches, split evenly into gravel, mud and wet grass by a second field
    scale = spec.param("patch_scale")
    field_a = fractal_noise(shape, res, scale, 2, 0.5, rng)
    field_b = fractal_noise(shape, res, 0.7 * scale, 2, 0.5, rng)
    frac = float(np.clip(spec.param("patch_fraction"), 0.0, 1.0))
    base_mu, base_rr = SURFACES["pavement"]
    mu = np.full(shape, base_mu)
    rr = np.full(shape, base_rr)
    if frac > 0:
        patch = field_a <= np.quantile(field_a, frac)
        cuts = np.quantile(field_b[patch], [1 / 3, 2 / 3]) if patch.any() else (0.0, 0.0)
        for name, sel in (
            ("gravel", field_b <= cuts[0]),
            ("mud", (field_b > cuts[0]) & (field_b <= cuts[1])),
            ("wet_grass", field_b > cuts[1]),
        ):
            m = patch & sel
            mu[m], rr[m] = SURFACES[name]
    return h, mu, rr


def _split_mu(spec, rng):
    x, y, res = _grid(spec)
    h = np.zeros((len(y), len(x)))
    mu = np.where(y[:, None] >= 0.0, spec.param("mu_left"), spec.param("mu_right")) * np.ones_like(h)
    return h, mu, np.full_like(h, SURFACES["pavement"][1])


def _slope(spec, rng):
    x, y, res = _grid(spec)
    h = np.broadcast_to(spec.param("grade") * (x - x[0]), (len(y), len(x))).copy()
    mu = np.full_like(h, spec.param("mu"))
    return h, mu, np.full_like(h, SURFACES["pavement"][1])


def _steps(spec, rng):
    x, y, res = _grid(spec)
    start = x[0] + min(10.0 * spec.scale, 0.25 * (x[-1] - x[0]))
    rel = x - start - spec.param("first_step_x")
    spacing, plateau = spec.param("spacing"), spec.param("step_length")
    raised = (rel >= 0) & (np.mod(rel, spacing) < plateau)
    h = np.broadcast_to(np.where(raised, spec.param("step_height"), 0.0), (len(y), len(x))).copy()
    mu = np.full_like(h, spec.param("mu"))
    return h, mu, np.full_like(h, SURFACES["pavement"][1])


COURSE_OBSTACLES = ("block", "ledge", "ditch", "rock")
"""The obstacles of a ``course`` terrain, in the order their kinds are drawn from."""


def course_obstacles(spec: TerrainSpec, rng: np.random.Generator) -> list[tuple[str, float, float, float]]:
    """The obstacles of a ``course`` terrain: ``(kind, x_start, x_end, y_sign)`` along the course (x
    in the terrain's frame; ``y_sign`` +1 left, -1 right for a rock, 0 for the full-width kinds),
    one every ``spacing`` m (jittered by +-20%) from ``first_step_x`` past the start line to 3 m
    short of the terrain's end. Lengths along x (times the spec's scale): a block's plateau
    0.8-2.0 m (shorter than the RVAS's 1.8 m wheelbase, so its axles stand on different levels), a
    ledge's 2.5-3.0 m (the whole vehicle climbs up and drops off), a ditch 0.4-1.0 m (narrower and
    wider than the wheel's 0.62 m diameter), a rock 0.5-1.0 m long and 0.6 m wide under one side's
    wheels (``rock_offset`` from the centre line)."""
    x, _, _ = _grid(spec)
    sc = spec.scale
    start = x[0] + min(10.0 * sc, 0.25 * (x[-1] - x[0]))
    spacing = spec.param("spacing")
    pos = start + spec.param("first_step_x")
    out = []
    lengths = {"block": (0.8, 2.0), "ledge": (2.5, 3.0), "ditch": (0.4, 1.0), "rock": (0.5, 1.0)}
    while pos + 3.0 * sc < x[-1] - 3.0 * sc:
        kind = COURSE_OBSTACLES[int(rng.integers(len(COURSE_OBSTACLES)))]
        lo, hi = lengths[kind]
        length = float(rng.uniform(lo, hi)) * sc
        side = float(rng.choice([-1.0, 1.0])) if kind == "rock" else 0.0
        out.append((kind, pos, pos + length, side))
        pos += spacing * float(rng.uniform(0.8, 1.2))
    return out


def _course(spec, rng):
    x, y, res = _grid(spec)
    h = np.zeros((len(y), len(x)))
    height, off, half = spec.param("height"), spec.param("rock_offset"), 0.3 * spec.scale
    for kind, x0, x1, side in course_obstacles(spec, rng):
        cols = (x >= x0) & (x < x1)
        if kind == "rock":
            rows = np.abs(y - side * off) <= half
            h[np.ix_(rows, cols)] = height
        else:
            h[:, cols] = -height if kind == "ditch" else height
    mu = np.full_like(h, spec.param("mu"))
    return h, mu, np.full_like(h, SURFACES["pavement"][1])


TERRAIN_KINDS: dict[str, Callable[[TerrainSpec, np.random.Generator], tuple[np.ndarray, np.ndarray, np.ndarray]]] = {
    "flat": _flat,
    "rough": _rough,
    "offroad": _offroad,
    "split_mu": _split_mu,
    "slope": _slope,
    "steps": _steps,
    "course": _course,
}


def as_spec(terrain: str | TerrainSpec | dict[str, Any]) -> TerrainSpec:
    """A :class:`TerrainSpec` from a kind name, a spec, or a dict of spec fields."""
    if isinstance(terrain, TerrainSpec):
        return terrain
    if isinstance(terrain, str):
        return TerrainSpec(kind=terrain)
    if isinstance(terrain, dict):
        try:
            return TerrainSpec(**terrain)
        except TypeError as e:
            raise ValueError(f"invalid terrain spec {terrain!r}: {e}") from None
    raise ValueError(f"terrain must be a name, a TerrainSpec or a dict, got {type(terrain).__name__}")


def generate(terrain: str | TerrainSpec | dict[str, Any], seed: int | None = None) -> Terrain:
    """Generate a terrain from a spec (or kind name) and a seed."""
    spec = as_spec(terrain)
    rng = np.random.default_rng(seed)
    heights, mu, rr = TERRAIN_KINDS[spec.kind](spec, rng)
    return Terrain(
        spec=spec,
        seed=seed,
        heights=np.ascontiguousarray(heights, dtype=np.float64),
        mu=np.ascontiguousarray(mu, dtype=np.float64),
        rolling_resistance=np.ascontiguousarray(rr, dtype=np.float64),
        resolution=spec.resolved_resolution,
    )
