"""Soft ground (``rvas_gym.models.soil``) against terramechanics' closed forms, and the simulator on
it against the force balance; the tire's effective rolling radius against kinematics."""

import dataclasses
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from rvas_gym.models.soil import SOILS, Soil, as_soil, series_stiffness, soil_constants, wheel_on_soil
from rvas_gym.experiments.paper import OFFROAD_SOIL
from rvas_gym.sim.terrain import TerrainSpec
from rvas_gym.sim.world import World
from rvas_gym.vehicle import PROTOTYPE, RVAS

WHEELS = [(PROTOTYPE.wheel_width, PROTOTYPE.R, PROTOTYPE.tire.contact_half_length_m),
          (RVAS.wheel_width, RVAS.R, RVAS.tire.contact_half_length_m)]


def test_n_equal_one_matches_the_hand_derived_closed_form():
    """n = 1: z_0 = (3 W / (2 b k sqrt(D)))^(2/3) and R_c = b k z_0^2 / 2, with k = k_c / b + k_phi."""
    soil = Soil(n=1.0, k_c=20e3, k_phi=800e3, cohesion=2e3, friction_angle_deg=30.0, shear_modulus=0.02)
    b, r, a = RVAS.wheel_width, RVAS.R, 0.0
    w = 2000.0
    k = 20e3 / b + 800e3
    z0 = (3 * w / (2 * b * k * math.sqrt(2 * r))) ** (2 / 3)
    got = wheel_on_soil(soil_constants(soil, b, r), w, r, a)
    assert got[0] == pytest.approx(z0, rel=1e-12)
    assert got[1] == pytest.approx(b * k * z0**2 / 2, rel=1e-12)
    length = math.sqrt(2 * r * z0)
    f_max = 2e3 * b * length + w * math.tan(math.radians(30.0))
    assert got[2] == pytest.approx(f_max, rel=1e-12)
    assert got[3] == pytest.approx(f_max * length / (2 * 0.02), rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(name=st.sampled_from(sorted(SOILS)), wheel=st.sampled_from(WHEELS), fz=st.floats(1e-3, 1e5))
def test_sinkage_carries_the_load_and_resistance_is_the_pressure_integral(name, wheel, fz):
    """Bekker's rigid wheel: the static sinkage z_0 carries the load, W = (3 - n) b k sqrt(D) z_0^(n+1/2) / 3
    (the relation z_0 is solved from), and the compaction resistance is the work of sinking a plate of
    width b per metre, R_c = b * integral_0^z_0 k z^n dz (by quadrature)."""
    soil, (b, r, a) = SOILS[name], wheel
    z0, r_c, f_max, c_soil = wheel_on_soil(soil_constants(soil, b, r), fz, r, a)
    k, n = soil.modulus(b), soil.n
    assert (3 - n) * b * k * math.sqrt(2 * r) * z0 ** (n + 0.5) / 3 == pytest.approx(fz, rel=1e-9)
    work, _ = integrate.quad(lambda z: k * z**n, 0.0, z0, epsabs=0.0, epsrel=1e-11)
    assert r_c == pytest.approx(b * work, rel=1e-8)
    assert f_max >= fz * math.tan(math.radians(soil.friction_angle_deg)) and c_soil > 0.0


@pytest.mark.parametrize("name", sorted(SOILS))
def test_soil_stiffness_is_the_janosi_hanamoto_slope_at_zero_slip(name):
    """C_soil = dF/ds at s = 0 of F(s) = F_max (1 - K / (s L) (1 - exp(-s L / K))), by a finite difference."""
    soil, (b, r, a) = SOILS[name], WHEELS[1]
    z0, _, f_max, c_soil = wheel_on_soil(soil_constants(soil, b, r), 1500.0, r, a)
    length = max(2 * a, math.sqrt(2 * r * z0))
    x = 1e-4 * length / soil.shear_modulus  # s L / K at s = 1e-4
    thrust = f_max * (1 - (1 - math.exp(-x)) / x)
    assert thrust / 1e-4 == pytest.approx(c_soil, rel=1e-3)


def test_edge_loads_and_the_series_law():
    c = soil_constants(SOILS["dry_sand"], PROTOTYPE.wheel_width, PROTOTYPE.R)
    assert wheel_on_soil(c, 0.0, PROTOTYPE.R, 0.006) == (0.0, 0.0, 0.0, 0.0)
    tiny = wheel_on_soil(c, 5e-324, PROTOTYPE.R, 0.006)
    assert all(math.isfinite(v) and v >= 0.0 for v in tiny)
    huge = wheel_on_soil(c, 1e12, PROTOTYPE.R, 0.006)
    assert all(math.isfinite(v) and v > 0.0 for v in huge)
    assert series_stiffness(50.0, 0.0) == 50.0  # no soil stiffness: the carcass alone
    assert series_stiffness(50.0, 50.0) == 25.0
    assert series_stiffness(50.0, 1e300) == pytest.approx(50.0)


@pytest.mark.parametrize("bad, message", [
    (dict(n=0.0), "Soil.n=0.0 is out of range"), (dict(n=3.0), "Soil.n=3.0 is out of range"),
    (dict(k_c=-1.0), "Soil.k_c=-1.0 is out of range"), (dict(cohesion=-1.0), "Soil.cohesion=-1.0 is out of range"),
    (dict(friction_angle_deg=90.0), "Soil.friction_angle_deg=90.0 is out of range"),
    (dict(shear_modulus=0.0), "Soil.shear_modulus=0.0 is out of range"),
    (dict(k_c=0.0, k_phi=0.0), "Soil needs k_c + k_phi > 0"), (dict(n=float("nan")), "Soil.n=nan is out of range"),
])
def test_out_of_range_soils_are_refused(bad, message):
    """Each out-of-range field is refused by its own rule, the message naming the field and value."""
    with pytest.raises(ValueError, match=re.escape(message)):
        dataclasses.replace(SOILS["sandy_loam"], **bad)


def test_unknown_soils_and_radius_ratios_are_refused():
    with pytest.raises(ValueError, match="unknown soil 'moon'"):
        TerrainSpec("flat", soil="moon")
    with pytest.raises(ValueError, match="soil must be"):
        as_soil(3.0)
    for ratio in (0.4, 1.01, float("nan")):
        with pytest.raises(ValueError, match="rolling_radius_ratio"):
            PROTOTYPE.replace(tire=dataclasses.replace(PROTOTYPE.tire, rolling_radius_ratio=ratio))


def _steady_drive(soil, seconds=2.5, average=0.5):
    """The prototype at 30% PWM on flat ground: the last ``average`` s of tire forces, loads and speeds."""
    rows = []
    with World("prototype", TerrainSpec("flat", scale=0.1, soil=soil), seed=1, control_dt=0.02) as w:
        for k in range(int(seconds / 0.02)):
            tr = w.step(np.full(6, 0.3))
            if tr.time > seconds - average:
                rows.append(tr)
    return rows


def test_on_soil_the_tires_push_exactly_the_compaction_resistance():
    """Driving steadily on level soil nothing but the soil resists the vehicle (rolling resistance is a
    moment on the wheel): the six tires' longitudinal forces sum to the six wheels' Bekker compaction
    resistance at their loads, averaged over the last 0.5 s of a 2.5 s drive, to 0.1% (by then the
    drive is steady: they agree to 1e-12); on rigid ground they sum to below 0.5% of the weight."""
    rows = _steady_drive(OFFROAD_SOIL)
    c = soil_constants(OFFROAD_SOIL, PROTOTYPE.wheel_width, PROTOTYPE.R)
    pushed = np.mean([tr.longitudinal_force.sum() for tr in rows])
    resisted = np.mean([sum(wheel_on_soil(c, fz, PROTOTYPE.R, PROTOTYPE.tire.contact_half_length_m)[1]
                            for fz in tr.vertical_force) for tr in rows])
    assert np.mean([tr.velocity[0] for tr in rows]) > 0.2  # moving, not bogged down
    assert pushed == pytest.approx(resisted, rel=1e-3)
    assert resisted > 0.05 * PROTOTYPE.m_total * 9.81  # a resistance worth the name
    rigid = _steady_drive(None)
    assert abs(np.mean([tr.longitudinal_force.sum() for tr in rigid])) < 0.005 * PROTOTYPE.m_total * 9.81


def test_a_free_rolling_tire_advances_its_effective_radius_per_radian():
    """On rigid level ground at steady speed the tire barely slips (|slip| < 1e-3), so the body moves
    ``R_e = 0.919 R`` per radian of wheel: v_x / (R omega) equals the prototype tire's ratio to 0.5%,
    and the ratio an estimator assuming R reads as slip, 1 - v_x / (R omega), is the 8.1% the paper
    measured by distance on pavement."""
    rows = _steady_drive(None)
    ratio = np.mean([tr.velocity[0] / (PROTOTYPE.R * tr.omega.mean()) for tr in rows])
    assert ratio == pytest.approx(PROTOTYPE.tire.rolling_radius_ratio, rel=0.005)
    assert max(np.abs(tr.slip_ratio).max() for tr in rows) < 1e-3
    assert 1 - ratio == pytest.approx(0.08075, abs=0.005)


@pytest.mark.parametrize("name", sorted(SOILS))
def test_bekkers_closed_forms_are_the_rim_pressure_integrals(name):
    """An independent check of the closed forms: a rigid wheel sunk by z_0 carries the rim's pressure
    p = k z(theta)^n, z(theta) = R (cos(theta) - cos(theta_0)), on its front arc (0 <= theta <=
    theta_0; the soil behind does not rebound): its vertical load is b R integral p cos(theta) and its
    horizontal resistance b R integral p sin(theta). The resistance is then exactly the compaction work
    (R sin(theta) d theta = -dz), to quadrature precision; the load is Bekker's chord approximation,
    which for the full-size wheel at its static load on the four soils (z_0 / D from 0.07% to 10%)
    the rim integral confirms to within 10% (measured 0.93-0.99 of it)."""
    soil, (b, r, a) = SOILS[name], WHEELS[1]
    fz = RVAS.static_wheel_loads().mean()
    z0, r_c, _, _ = wheel_on_soil(soil_constants(soil, b, r), fz, r, a)
    k, n, th0 = soil.modulus(b), soil.n, math.acos(1 - z0 / r)
    p = lambda th: k * (r * (math.cos(th) - math.cos(th0))) ** n
    load, _ = integrate.quad(lambda th: b * r * p(th) * math.cos(th), 0.0, th0, epsrel=1e-10)
    drag, _ = integrate.quad(lambda th: b * r * p(th) * math.sin(th), 0.0, th0, epsrel=1e-10)
    assert load == pytest.approx(fz, rel=0.10)
    assert drag == pytest.approx(r_c, rel=1e-6)


def test_the_resistance_opposes_travel_and_vanishes_at_rest():
    """The hub force of a wheel on soil points against its heading velocity, with the same size driving
    forward and backward, and is zero for a wheel at rest (the kernel's ``on_soil``); the grip is
    capped at the soil's strength."""
    from rvas_gym.sim import kernel

    P = kernel.pack_params(RVAS, 0.002)
    kernel.set_soil(P, SOILS["sandy_loam"], RVAS)
    fz = RVAS.static_wheel_loads().mean()
    forward, backward, rest = (kernel.on_soil(P, fz, 0.8 * fz, v) for v in (1.0, -1.0, 0.0))
    assert forward[3] > 0.0 and backward[3] == -forward[3] and rest[3] == 0.0
    _, _, f_max, c_soil = wheel_on_soil(soil_constants(SOILS["sandy_loam"], RVAS.wheel_width, RVAS.R), fz, RVAS.R,
                                        RVAS.tire.contact_half_length_m)
    assert forward[0] == min(0.8 * fz, f_max) and f_max < 0.8 * fz  # sandy loam holds less than mu 0.8
    assert forward[1] == series_stiffness(RVAS.tire.slip_stiffness_n, c_soil) < RVAS.tire.slip_stiffness_n
    assert forward[2] == series_stiffness(RVAS.tire.cornering_stiffness_n_rad, c_soil)


def test_truth_reports_the_grip_the_soil_allows():
    """On a soil weaker than the surface's friction, the truth's mu is the soil's F_max / F_z (what the
    tire can get), not the terrain map's 0.8."""
    rows = _steady_drive(OFFROAD_SOIL, seconds=1.0, average=0.2)
    c = soil_constants(OFFROAD_SOIL, PROTOTYPE.wheel_width, PROTOTYPE.R)
    for tr in rows:
        cap = [wheel_on_soil(c, fz, PROTOTYPE.R, PROTOTYPE.tire.contact_half_length_m)[2] / fz for fz in tr.vertical_force]
        np.testing.assert_allclose(tr.mu, np.minimum(0.8, cap), rtol=1e-12)
    assert np.all(rows[-1].mu < 0.8)


def test_soil_fields_accept_numpy_numbers_and_refuse_strings_with_a_value_error():
    assert Soil(n=np.float32(1.0), k_c=0.0, k_phi=np.float64(1e6), cohesion=0, friction_angle_deg=30,
                shear_modulus=0.01).n == 1.0
    for bad in ("1", True):
        with pytest.raises(ValueError, match="Soil.n"):
            dataclasses.replace(SOILS["sandy_loam"], n=bad)


# ---------------------------------------------------------------------------- slip-sinkage and ruts
from rvas_gym.models.soil import (drawbar_pull, lyasko_sinkage, sinkage_step, static_sinkage,  # noqa: E402
                                  wheel_in_rut)


@settings(max_examples=200, deadline=None)
@given(z0=st.floats(1e-6, 0.5), i=st.floats(0.0, 1.0), j=st.floats(0.0, 1.0))
def test_lyasko_sinkage_grows_with_slip_from_the_static_to_four_times_it(z0, i, j):
    """Lyasko: z = z_0 (1 + i) / (1 - 0.5 i): z_0 at i = 0, 4 z_0 spinning in place (i = 1), 2 z_0 at
    i = 0.5 (the closed form at three points), increasing in between; braking slip and slip beyond 1
    are clipped."""
    assert lyasko_sinkage(z0, 0.0) == z0 and lyasko_sinkage(z0, -0.7) == z0
    assert lyasko_sinkage(z0, 1.0) == pytest.approx(4 * z0) and lyasko_sinkage(z0, 3.0) == pytest.approx(4 * z0)
    assert lyasko_sinkage(z0, 0.5) == pytest.approx(2 * z0)
    lo, hi = sorted((i, j))
    assert lyasko_sinkage(z0, lo) <= lyasko_sinkage(z0, hi)


def test_a_wheel_spinning_in_place_digs_in_and_climbs_out_only_by_rolling():
    """sinkage_step: a loaded wheel sinks z_0 at once; spinning in place (v = 0, slip 1, 1 m/s of
    slip velocity) it reaches Lyasko's 4 z_0 within a few contact lengths of slip; stopped, it stays
    as deep; rolling on without slip it rises back to z_0 within a few contact lengths of travel."""
    z0, length, dt = 0.05, 0.2, 0.002
    z = sinkage_step(0.0, z0, 0.0, 0.0, 0.0, length, dt)
    assert z == z0
    for _ in range(500):  # 1 s: 1 m of slip, five contact lengths
        z = sinkage_step(z, z0, 1.0, 0.0, 1.0, length, dt)
    assert z == pytest.approx(4 * z0, rel=0.01)
    dug = z
    for _ in range(500):
        z = sinkage_step(z, z0, 0.0, 0.0, 0.0, length, dt)
    assert z == dug
    for _ in range(500):  # 1 m of travel at 1 m/s
        z = sinkage_step(z, z0, 0.0, 1.0, 0.0, length, dt)
    assert z == pytest.approx(z0, rel=0.02)


def test_a_wheel_in_a_rut_as_deep_as_it_sinks_compacts_nothing():
    """Multi-pass: the compaction resistance is the work below the rut, b k (z^(n+1) - z_r^(n+1)) / (n + 1)
    (by quadrature of Bekker's pressure from z_r to z), zero in a rut as deep as the wheel sinks."""
    soil, (b, r, a) = SOILS["dry_sand"], WHEELS[1]
    c = soil_constants(soil, b, r)
    z, z_r = 0.09, 0.06
    work, _ = integrate.quad(lambda q: soil.modulus(b) * q**soil.n, z_r, z, epsrel=1e-11)
    assert wheel_in_rut(c, 2400.0, r, a, z, z_r)[0] == pytest.approx(b * work, rel=1e-8)
    assert wheel_in_rut(c, 2400.0, r, a, z, z)[0] == 0.0 and wheel_in_rut(c, 2400.0, r, a, z, 0.2)[0] == 0.0


@pytest.mark.parametrize("name", ["dry_sand", "sandy_loam", "clayey_soil"])
def test_drawbar_pull_peaks_at_a_slip_well_above_zero(name):
    """With slip-sinkage a wheel on fresh soil at its static load pulls most at a slip between 0.1
    and 0.45 (more slip buys Janosi-Hanamoto thrust and costs sinkage), and past it pulls less; at
    the peak slip, a wheel running in the rut of one ahead pulls more."""
    soil, (b, r, a) = SOILS[name], WHEELS[1]
    fz = RVAS.static_wheel_loads().mean()
    slips = np.linspace(0.01, 1.0, 100)
    pull = np.array([drawbar_pull(soil, b, r, a, fz, i) for i in slips])
    peak = slips[pull.argmax()]
    assert 0.1 <= peak <= 0.45
    assert pull[-1] < pull.max() - 0.1 * fz
    z_rut = static_sinkage(soil_constants(soil, b, r), fz)
    assert drawbar_pull(soil, b, r, a, fz, peak, z_rut) > pull.max()


def _flat_soil_drive(soil, level, seconds=12.0, average=2.0):
    rows = []
    t = TerrainSpec("flat", size=(80.0, 12.0), resolution=0.1, soil=soil, sinkage="slip")
    with World("rvas", t, seed=1) as w:
        for _ in range(int(seconds / 0.02)):
            tr = w.step(np.full(6, level))
            if tr.time > seconds - average:
                rows.append(tr)
    return rows


@pytest.mark.parametrize("name, level", [("dry_sand", 0.2), ("clayey_soil", 0.15)])
def test_in_the_simulator_sinkage_is_lyaskos_and_the_ruts_save_the_following_wheels_work(name, level):
    """The full-size vehicle driving straight on level soil at a constant torque, over the last 2 s of
    12 s: (1) each wheel's sinkage is Lyasko's at its load and slip, to 0.5% (the sinkage is a state
    that follows its target within a contact length of travel); (2) Newton along the heading: the six
    tires' thrust minus the vehicle's mass times its acceleration is the multi-pass compaction
    resistance, each wheel pressing the soil only below the deepest rut ahead of it on its side (the
    front pair's on fresh soil), to 0.5%; (3) that is less than 60% of what six wheels on fresh soil
    would compact."""
    rows = _flat_soil_drive(name, level)
    c = soil_constants(SOILS[name], RVAS.wheel_width, RVAS.R)
    z = np.array([tr.sinkage for tr in rows])
    target = np.array([[lyasko_sinkage(static_sinkage(c, f), s) for f, s in zip(tr.vertical_force, tr.slip_ratio)]
                       for tr in rows])
    np.testing.assert_allclose(z.mean(0), target.mean(0), rtol=5e-3)
    thrust = np.mean([tr.longitudinal_force.sum() - RVAS.m_total * tr.acceleration[0] for tr in rows])
    rc, n1 = c[2], c[3]
    multipass = fresh = 0.0
    for side in (0, 1):
        rut = 0.0
        for zz in z.mean(0)[[side, 2 + side, 4 + side]]:  # FL/FR, ML/MR, RL/RR
            multipass += rc * (zz**n1 - rut**n1) if zz > rut else 0.0
            fresh += rc * zz**n1
            rut = max(rut, zz)
    assert np.mean([tr.velocity[0] for tr in rows]) > 1.0  # moving, not dug in
    assert thrust == pytest.approx(multipass, rel=5e-3)
    assert multipass < 0.6 * fresh


def test_slip_sinkage_needs_a_soil_and_a_grid_fine_enough_for_ruts():
    with pytest.raises(ValueError, match="sinkage='slip' needs a soil"):
        TerrainSpec("flat", sinkage="slip")
    with pytest.raises(ValueError, match="unknown sinkage 'deep'"):
        TerrainSpec("flat", soil="dry_sand", sinkage="deep")
    with pytest.raises(ValueError, match="coarser than the wheels"):
        World("rvas", TerrainSpec("slope", soil="dry_sand", sinkage="slip"), seed=0)


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(sorted(SOILS)), wheel=st.sampled_from(WHEELS), fz=st.floats(1e-9, 1e7),
       slip=st.floats(0.0, 1.0), rut=st.floats(0.0, 1.0))
def test_drawbar_pull_is_finite_and_continuous_at_zero_slip(name, wheel, fz, slip, rut):
    """Drawbar pull is finite for every slip in [0, 1], load from a nanonewton to 10 MN and rut up to
    a metre; at a slip too small to shear the soil (1e-20 to 1e-12) the Janosi-Hanamoto thrust
    F_max x / 2 (x = i L / K) and the slip-sinkage's change of the compaction resistance (about
    1.5 (n + 1) i R_c) are below 1e-9 of F_max + R_c, so the pull is the one at zero slip, -R_c, to that."""
    soil, (b, r, a) = SOILS[name], wheel
    assert math.isfinite(drawbar_pull(soil, b, r, a, fz, slip, rut * r))
    c = soil_constants(soil, b, r)
    r_c, f_max, _ = wheel_in_rut(c, fz, r, a, static_sinkage(c, fz), rut * r)
    at_zero = drawbar_pull(soil, b, r, a, fz, 0.0, rut * r)
    assert at_zero == -r_c
    for tiny in (1e-20, 1e-17, 1e-15, 1e-12):
        assert drawbar_pull(soil, b, r, a, fz, tiny, rut * r) == pytest.approx(at_zero, rel=0, abs=1e-9 * (f_max + r_c))


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(sorted(SOILS)), wheel=st.sampled_from(WHEELS), fz=st.floats(1e-6, 1e6),
       z=st.floats(0.0, 1.0), dz=st.floats(0.0, 1.0), z_rut=st.floats(0.0, 1.0))
def test_compaction_below_a_rut_is_non_negative_and_grows_with_the_sinkage(name, wheel, fz, z, dz, z_rut):
    """wheel_in_rut: the work of pressing soil from the rut's depth down to the sinkage is never
    negative, never decreases as the wheel sinks deeper, and with F_max and C_soil is finite."""
    soil, (b, r, a) = SOILS[name], wheel
    c = soil_constants(soil, b, r)
    lo, hi = wheel_in_rut(c, fz, r, a, z, z_rut), wheel_in_rut(c, fz, r, a, z + dz, z_rut)
    assert all(math.isfinite(v) for v in lo + hi)
    assert 0.0 <= lo[0] <= hi[0]


@settings(max_examples=2000, deadline=None)
@given(z0=st.floats(1e-5, 0.3), z_frac=st.floats(0.0, 6.0), slip=st.floats(-2.0, 2.0), v_x=st.floats(-100.0, 100.0),
       s_x=st.floats(-100.0, 100.0), length=st.floats(1e-3, 1.0), dt=st.floats(1e-4, 0.1))
def test_sinkage_step_stays_between_the_load_sinkage_and_lyaskos_target(z0, z_frac, slip, v_x, s_x, length, dt):
    """sinkage_step over speeds up to 100 m/s and substeps up to 0.1 s (enough to close the gap in one
    step): a loaded wheel's new sinkage is finite, never below the static sinkage z_0 of its load,
    and lies between where it started (at least z_0) and Lyasko's target: the step never overshoots."""
    z = z_frac * z0
    out = sinkage_step(z, z0, slip, v_x, s_x, length, dt)
    start, target = max(z, z0), lyasko_sinkage(z0, slip)
    assert math.isfinite(out)
    assert out >= z0
    assert min(start, target) <= out <= max(start, target)


# ---------------------------------------------------------------------------- the substep's sinkage, wheel by wheel
from array import array  # noqa: E402

from rvas_gym.sim import kernel as pykernel  # noqa: E402

try:
    from rvas_gym.sim import _kernel as _ckernel
except ImportError:  # pragma: no cover - depends on the install
    _ckernel = None
KERNELS = [pytest.param(pykernel.contact_math, id="python"),
           pytest.param(None if _ckernel is None else _ckernel.contact_math, id="c",
                        marks=pytest.mark.skipif(_ckernel is None, reason="the C kernel was not built"))]
_FZ = 2400.0  # N, about the full-size vehicle's static wheel load


def _wheels_on_sand(contact_math, v_x, r_omega, substeps, S=None, rut=None, lift=0.0):
    """``substeps`` calls of the substep kernel for six full-size wheels on level dry sand with
    ``"slip"`` sinkage, each pressed in to carry ``_FZ``, moving at ``v_x`` along the heading (+x)
    with rim speed ``r_omega`` (``R_e omega``), ``lift`` m above that (off the ground for more than
    the deflection): the record and the rut map afterwards."""
    n, res, p = 81, 0.1, RVAS
    P = pykernel.pack_params(p, 0.002)
    pykernel.set_grid(P, -4.0, -4.0, res, n, n)
    pykernel.set_soil(P, SOILS["dry_sand"], p, "slip")
    h, mu, rr = array("d", [0.0] * n * n), array("d", [0.8] * n * n), array("d", [0.0] * n * n)
    S = pykernel.new_record() if S is None else S
    rut = array("d", [0.0] * n * n) if rut is None else rut
    z = p.R - _FZ / p.tire.vertical_stiffness_n_m + lift
    omega = r_omega / (p.R * p.tire.rolling_radius_ratio)
    states = []
    for i in range(6):
        centre = ((1 - i // 2) * 0.9, 0.66 if i % 2 == 0 else -0.66, z)
        states.append((centre, (0, 0, 0, 1), (0, 0, 0), (0, 0, 0, 1), centre, (0, 0, 0, 1), (v_x, 0.0, 0.0),
                       (0.0, omega, 0.0)))
    joints = tuple((0.0, 0.0, (0.0,) * 6, 0.0) for _ in range(12))
    for _ in range(substeps):
        contact_math(tuple(states), joints, [0.0] * 6, P, S, h, mu, rr, rut)
    return S, rut


def _sinkage(S) -> np.ndarray:
    return np.array([S[pykernel.S_STRIDE * i + pykernel.S_SINK] for i in range(6)])



@settings(max_examples=500, deadline=None)
@given(params=st.sampled_from([RVAS, PROTOTYPE]), cells_per_width=st.floats(1.0, 12.0), yaw=st.floats(-math.pi, math.pi),
       length_frac=st.floats(0.0, 1.0), x=st.floats(-1.0, 1.0), y=st.floats(-1.0, 1.0), backward=st.booleans())
def test_a_wheels_read_node_is_never_one_it_writes_in_the_same_substep(params, cells_per_width, yaw, length_frac, x, y,
                                                                       backward):
    """kernel.rut_cells for every heading (diagonals included), every cell from the wheel's width
    (the coarsest allowed) down to a twelfth of it, every contact length from the tire's patch to
    the wheel's diameter: the node ahead that the wheel reads is 2 max(L / 2, 1.5 res) >= 3 cells
    from the line of nodes it writes behind, so it is never one of them."""
    res = params.wheel_width / cells_per_width
    P = pykernel.pack_params(params, 0.002)
    pykernel.set_grid(P, -2.0, -2.0, res, int(4.0 / res) + 1, int(4.0 / res) + 1)
    a = params.tire.contact_half_length_m
    length = 2 * a + length_frac * (2 * params.R - 2 * a)
    heading, lateral = (math.cos(yaw), math.sin(yaw), 0.0), (-math.sin(yaw), math.cos(yaw), 0.0)
    front, rear = pykernel.rut_cells(P, (x, y), heading, lateral, -1.0 if backward else 1.0, length)
    assert front not in rear

@pytest.mark.parametrize("contact_math", KERNELS)
def test_a_wheel_sinks_by_its_slip_whichever_way_it_travels(contact_math):
    """Lyasko's slip-sinkage depends on how much the wheel slips, not on which way it goes: driven in
    reverse (-0.5 m/s, rim at -0.6 m/s) a wheel digs exactly as deep as driven forward (+0.5, +0.6; slip
    1/6, 0.4 s), and locked and sliding backward it stays at the static sinkage z_0 as it does sliding
    forward (a braked wheel, whose slip the module takes as i < 0)."""
    z0 = static_sinkage(soil_constants(SOILS["dry_sand"], RVAS.wheel_width, RVAS.R), _FZ)
    forward = _sinkage(_wheels_on_sand(contact_math, 0.5, 0.6, 200)[0])
    reverse = _sinkage(_wheels_on_sand(contact_math, -0.5, -0.6, 200)[0])
    assert np.all(forward > 1.1 * z0)  # it dug
    np.testing.assert_allclose(reverse, forward, rtol=1e-12)
    locked_forward = _sinkage(_wheels_on_sand(contact_math, 0.5, 0.0, 200)[0])
    locked_backward = _sinkage(_wheels_on_sand(contact_math, -0.5, 0.0, 200)[0])
    np.testing.assert_allclose(locked_forward, z0, rtol=1e-9)
    np.testing.assert_allclose(locked_backward, locked_forward, rtol=1e-12)


@pytest.mark.parametrize("contact_math", KERNELS)
def test_a_dug_in_wheel_lifted_for_one_substep_lands_in_its_hole(contact_math):
    """A wheel spun in place for 1 s (1 m/s of slip) digs to nearly Lyasko's 4 z_0 and, stopped, stays
    there; lifted 2 mm off the ground for one substep (2 ms) and set down where it stood, it has not
    rolled onto fresh soil, so it is as deep as before (sinkage_step: out of a hole only by travelling);
    only while it is off the ground does the truth's sinkage read zero."""
    S, rut = _wheels_on_sand(contact_math, 0.0, 1.0, 500)
    S, rut = _wheels_on_sand(contact_math, 0.0, 0.0, 10, S, rut)
    dug = _sinkage(S)
    z0 = static_sinkage(soil_constants(SOILS["dry_sand"], RVAS.wheel_width, RVAS.R), _FZ)
    assert np.all(dug > 3.5 * z0)
    S, rut = _wheels_on_sand(contact_math, 0.0, 0.0, 1, S, rut, lift=0.002 + _FZ / RVAS.tire.vertical_stiffness_n_m)
    assert all(S[pykernel.S_STRIDE * i + pykernel.S_CONTACT] == 0.0 for i in range(6))
    S, rut = _wheels_on_sand(contact_math, 0.0, 0.0, 1, S, rut)
    np.testing.assert_allclose(_sinkage(S), dug, rtol=1e-12)


def test_a_grid_too_coarse_for_ruts_is_refused_naming_its_cell_and_the_tasks_grid():
    """The refusal of a grid coarser than the wheel names the cell as given (0.2500001 m is not
    printed as 0.25, the wheel's width) and the grid RVAS-SoftSoil-v0 really uses for that vehicle
    (0.1 m times its scale: 0.01 m for the prototype, 0.1 m for the full-size vehicle)."""
    from rvas_gym.envs import tasks

    with pytest.raises(ValueError, match=r"cells of 0\.2500001 m are coarser than the wheels \(0\.25 m wide\).*"
                                         r"the soft-soil task uses 0\.1 m"):
        World("rvas", TerrainSpec("flat", soil="dry_sand", sinkage="slip", resolution=0.2500001), seed=0)
    with pytest.raises(ValueError, match=r"the soft-soil task uses 0\.01 m") as info:
        World("prototype", TerrainSpec("flat", scale=0.1, soil="dry_sand", sinkage="slip"), seed=0)
    assert tasks.terrain_for(tasks.TASKS["soft_soil"], np.random.default_rng(0), PROTOTYPE.terrain_scale).resolution \
        == pytest.approx(0.01)
    assert "0.0104" not in str(info.value)
