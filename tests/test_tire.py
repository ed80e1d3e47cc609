"""The brush (Fiala) tire in combined slip, against an independent integration of the brush model
over the contact patch, Fiala's closed form in pure slip, Coulomb friction in full sliding, and its
own invariants over swept and extreme inputs."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rvas_gym.models import tire
from rvas_gym.vehicle import RVAS

TP = RVAS.tire
CS, CA, A, VEPS = TP.slip_stiffness_n, TP.cornering_stiffness_n_rad, TP.contact_half_length_m, TP.v_eps_m_s
MU, FZ = 0.8, 2400.0


def brush_by_integration(r_omega, v_x, v_y, fz=FZ, mu=MU, n=200_000):
    """Pacejka's brush model integrated numerically over the patch (``u`` from the leading edge):
    bristles stick while their shear ``2 phi u`` (along the stiffness-weighted slip) is below
    ``mu q(u)``, ``q(u) = 6 F_z u (1 - u)``, and slide with shear ``mu q`` against the sliding
    velocity beyond. ``M_z`` is the lateral shear's moment about the patch centre (lever
    ``a (1 - 2 u)``). Written from the model, not from the closed form under test."""
    s_x, s_y = r_omega - v_x, -v_y
    den_x = max(abs(r_omega), abs(v_x), VEPS)
    den_y = max(abs(v_x), VEPS)
    phi = np.array([CS * s_x / den_x, CA * s_y / den_y])
    speed = math.hypot(s_x, s_y)
    e = np.array([s_x, s_y]) / speed if speed > 0 else np.zeros(2)
    u = (np.arange(n) + 0.5) / n
    stick = 2.0 * np.linalg.norm(phi) * u <= mu * 6.0 * fz * u * (1 - u)
    shear = np.where(stick, 2.0 * u * phi[:, None], mu * 6.0 * fz * u * (1 - u) * e[:, None]) / n
    fx, fy = shear.sum(axis=1)
    mz = np.sum(A * (1 - 2 * u) * shear[1])
    return fx, fy, mz


CASES = [  # (R omega, v_x, v_y): driving, braking, cornering, combined, locked, spinning, standstill
    (3.05, 3.0, 0.0), (3.3, 3.0, 0.0), (2.7, 3.0, 0.0), (3.0, 3.0, -0.1), (3.0, 3.0, 0.5),
    (3.2, 3.0, -0.2), (2.5, 3.0, 0.3), (3.6, 3.0, 0.4), (0.0, 3.0, -1.6), (6.0, 0.2, 0.1),
    (0.1, 0.0, 0.05), (1.0, 1.0, 0.001), (0.0, 0.5, 0.5), (-3.1, -3.0, 0.2),
]


@pytest.mark.parametrize("r_omega, v_x, v_y", CASES)
def test_closed_form_matches_the_integrated_brush_model(r_omega, v_x, v_y):
    """The midpoint rule with 2e5 cells is exact to ~1e-9 relative on the smooth parts; the switch
    from sticking to sliding falls inside one cell, an error of at most one cell's shear:
    6 mu F_z / n = 0.06 N (and a times that for M_z)."""
    fx, fy, mz = tire.fiala_forces(r_omega, v_x, v_y, FZ, MU, TP)
    ex, ey, ez = brush_by_integration(r_omega, v_x, v_y)
    cell = 6 * MU * FZ / 200_000
    assert fx == pytest.approx(ex, abs=cell)
    assert fy == pytest.approx(ey, abs=cell)
    assert mz == pytest.approx(ez, abs=A * cell)


def test_pure_side_slip_is_fialas_lateral_force_and_trail():
    """Fiala: F_y = mu F_z (1 - H^3), H = 1 - C_a |tan a| / (3 mu F_z); M_z = -mu F_z a theta H^3."""
    v = 3.0
    for alpha in np.radians([0.5, 2, 5, 10, 15]):
        theta = CA * math.tan(alpha) / (3 * MU * FZ)
        _, fy, mz = tire.fiala_forces(v, v, -v * math.tan(alpha), FZ, MU, TP)
        assert fy == pytest.approx(MU * FZ * (1 - (1 - theta) ** 3), rel=1e-12)
        assert mz == pytest.approx(-MU * FZ * A * theta * (1 - theta) ** 3, rel=1e-12)
    alpha_crit = math.atan(3 * MU * FZ / CA)
    _, fy, mz = tire.fiala_forces(v, v, -v * math.tan(alpha_crit * 1.01), FZ, MU, TP)
    assert fy == pytest.approx(MU * FZ) and mz == 0.0


def test_pure_longitudinal_slip_is_fialas_force():
    v = 3.0
    for lam in (0.001, 0.01, 0.03, 0.05):
        theta = CS * lam / (3 * MU * FZ)
        fx, fy, _ = tire.fiala_forces(v / (1 - lam), v, 0.0, FZ, MU, TP)
        assert fx == pytest.approx(MU * FZ * (1 - (1 - min(theta, 1.0)) ** 3), rel=1e-12)
        assert fy == 0.0


def test_small_slip_limits():
    """Linear region: F_x = C_s lambda, F_y = C_a tan(alpha), pneumatic trail a/3."""
    v = 3.0
    fx, _, _ = tire.fiala_forces(v * (1 + 1e-6), v, 0.0, FZ, MU, TP)
    assert fx == pytest.approx(CS * 1e-6, rel=1e-4)
    _, fy, mz = tire.fiala_forces(v, v, -v * 1e-6, FZ, MU, TP)
    assert fy == pytest.approx(CA * 1e-6, rel=1e-4)
    assert -mz / fy == pytest.approx(A / 3, rel=1e-4)


@pytest.mark.parametrize("alpha", [0.1, 0.3, 0.5, 1.0, 1.5])
def test_locked_wheel_slides_against_its_velocity(alpha):
    """A locked wheel sliding at slip angle alpha: Coulomb friction, mu F_z against the sliding
    velocity, so F_y = mu F_z sin(alpha) (922 N at 0.5 rad; 146 N when the force followed the
    stiffness-weighted slip)."""
    v = 3.0
    fx, fy, mz = tire.fiala_forces(0.0, v * math.cos(alpha), -v * math.sin(alpha), FZ, MU, TP)
    assert fx == pytest.approx(-MU * FZ * math.cos(alpha), rel=1e-12)
    assert fy == pytest.approx(MU * FZ * math.sin(alpha), rel=1e-12)
    assert mz == 0.0


def test_spinning_wheel_slides_against_its_velocity():
    """A wheel spinning at 6 m/s tread speed while the hub drifts sideways at 1 m/s, at rest along x."""
    fx, fy, _ = tire.fiala_forces(6.0, 0.0, 1.0, FZ, MU, TP)
    d = math.hypot(6.0, 1.0)
    assert (fx, fy) == pytest.approx((MU * FZ * 6.0 / d, -MU * FZ * 1.0 / d), rel=1e-12)


def test_blend_is_continuous_through_full_sliding():
    """Along a ray of combined slip the force is continuous where the whole patch starts to slide
    (theta = 1): the adhesion share vanishes like (1 - theta)^2."""
    v = 3.0
    scales = np.linspace(0.5, 4.0, 30001)
    fx, fy, mz = tire.fiala_forces(v * (1 + 0.02 * scales), v, -v * 0.1 * scales, FZ, MU, TP)
    step = np.hypot(np.diff(fx), np.diff(fy))
    k = int(np.argmax(mz == 0.0))  # the first fully sliding point
    assert 1000 < k < len(scales) - 1000
    # the step across theta = 1 is no larger than the smooth steps beside it (a jump would be
    # hundreds of times larger), and neither is M_z's
    assert step[k - 1] <= 1.01 * max(step[k - 50:k - 1].max(), step[k:k + 50].max())
    dmz = np.abs(np.diff(mz))
    assert dmz[k - 1] <= 1.01 * dmz[k - 50:k - 1].max()


def test_friction_circle_holds_at_random_combined_slips():
    rng = np.random.default_rng(0)
    n = 20000
    v_x = rng.uniform(-8, 8, n) * rng.choice([1e-3, 1e-1, 1], n)
    r_omega = v_x * (1 + rng.uniform(-1, 1, n) * rng.choice([1e-3, 1e-2, 1e-1, 1], n)) + rng.normal(0, 0.1, n)
    v_y = rng.uniform(-3, 3, n) * rng.choice([1e-3, 1e-2, 1e-1, 1], n)
    fz = rng.uniform(0, 5000, n)
    mu = rng.uniform(0.1, 1.2, n)
    fx, fy, _ = tire.fiala_forces(r_omega, v_x, v_y, fz, mu, TP)
    assert np.all(np.hypot(fx, fy) <= mu * fz * (1 + 1e-12))
    # and the bound is reached in full sliding
    fx, fy, _ = tire.fiala_forces(0.0, 2.0, 1.0, fz, mu, TP)
    np.testing.assert_allclose(np.hypot(fx, fy), mu * fz, rtol=1e-12)


def test_forces_oppose_the_slip():
    """Power dissipated by the tire, F . (s_x, -v_y), is never negative: it never drives the slip."""
    rng = np.random.default_rng(3)
    n = 5000
    v_x, v_y = rng.uniform(-5, 5, n), rng.uniform(-2, 2, n)
    r_omega = v_x + rng.uniform(-2, 2, n)
    fx, fy, _ = tire.fiala_forces(r_omega, v_x, v_y, FZ, MU, TP)
    assert np.all(fx * (r_omega - v_x) - fy * v_y >= -1e-9)


def test_odd_symmetry():
    rng = np.random.default_rng(1)
    v_x = rng.uniform(0.5, 5, 500)
    r_omega, v_y = v_x + rng.uniform(-1, 1, 500), rng.uniform(-1, 1, 500)
    fx, fy, mz = tire.fiala_forces(r_omega, v_x, v_y, FZ, MU, TP)
    fx2, fy2, mz2 = tire.fiala_forces(r_omega, v_x, -v_y, FZ, MU, TP)
    np.testing.assert_array_equal(fx2, fx)
    np.testing.assert_array_equal(fy2, -fy)
    np.testing.assert_array_equal(mz2, -mz)
    fx3, fy3, mz3 = tire.fiala_forces(-r_omega, -v_x, v_y, FZ, MU, TP)  # driving backwards
    np.testing.assert_array_equal(fx3, -fx)
    np.testing.assert_array_equal(fy3, fy)


def test_no_load_no_force():
    fx, fy, mz = tire.fiala_forces([3.3, 0.0], [3.0, 1.0], [0.1, -0.2], [0.0, -10.0], MU, TP)
    assert np.all(fx == 0) and np.all(fy == 0) and np.all(mz == 0)


def test_standstill_tire_is_finite_and_at_rest():
    """Exact zero slip, and slip below any resolution: zero force, no NaN (a vehicle standing
    still reached theta ~ 1e-17, where Fiala's trail rounds to 0/0)."""
    for v in (0.0, 1e-18, 1e-200, 5e-324):
        fx, fy, mz = tire.fiala_forces(v, v, v, FZ, MU, TP)
        assert all(math.isfinite(q) for q in (fx, fy, mz))
        assert abs(fy) <= CA / VEPS * max(v, 0) * 1.0000001 and abs(fx) == 0.0
    k_x, k_y, t = tire.brush_secant(0.0, 0.0, VEPS, VEPS, MU * FZ, CS, CA, A)
    assert (k_x, k_y, t) == (CS / VEPS, CA / VEPS, A / 3)


finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e300, max_value=1e300)
tiny_or_huge = st.one_of(finite, st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e-310, 1e-18, 1e300, -1e300]))


@settings(max_examples=3000, deadline=None)
@given(s_x=tiny_or_huge, v_y=tiny_or_huge, den_x=st.floats(min_value=1e-3, max_value=1e300),
       den_y=st.floats(min_value=1e-3, max_value=1e300), mu_fz=st.one_of(tiny_or_huge, st.just(0.0)))
def test_brush_law_is_finite_for_every_finite_input(s_x, v_y, den_x, den_y, mu_fz):
    k_x, k_y, t = tire.brush_secant(s_x, v_y, den_x, den_y, mu_fz, CS, CA, A)
    assert all(math.isfinite(q) for q in (k_x, k_y, t))
    assert k_x >= 0.0 and k_y >= 0.0
    fx, fy = k_x * s_x, -k_y * v_y
    assert math.isfinite(fx) and math.isfinite(fy) and math.isfinite(t * fy)
    if mu_fz > 0 and max(abs(s_x), abs(v_y)) < 1e150:
        # the friction circle, up to rounding: relative 1e-12, and where a stiffness k is itself
        # denormal (mu F_z below ~1e-300), its absolute granularity 5e-324 times the slip
        assert math.hypot(fx, fy) <= mu_fz * (1 + 1e-12) + 2 * 5e-324 * max(abs(s_x), abs(v_y))


@settings(max_examples=1000, deadline=None)
@given(r_omega=tiny_or_huge, v_x=st.floats(allow_nan=False, min_value=-1e150, max_value=1e150),
       v_y=tiny_or_huge, fz=st.floats(min_value=0.0, max_value=1e300), mu=st.floats(min_value=0.0, max_value=3.0))
def test_tire_forces_are_finite_for_every_finite_input(r_omega, v_x, v_y, fz, mu):
    r_omega = max(min(r_omega, 1e150), -1e150)
    out = tire.fiala_forces(r_omega, v_x, v_y, fz, mu, TP)
    assert all(math.isfinite(q) for q in out)


def test_slip_ratio_eq2():
    R = 0.31
    # driving: denominator R omega
    assert tire.slip_ratio(10.0, R, 2.5, 0.3) == pytest.approx((3.1 - 2.5) / 3.1)
    # braking: denominator v
    assert tire.slip_ratio(5.0, R, 2.0, 0.3) == pytest.approx((1.55 - 2.0) / 2.0)
    # locked wheel: -1; spinning at standstill: +1
    assert tire.slip_ratio(0.0, R, 3.0, 0.3) == pytest.approx(-1.0)
    assert tire.slip_ratio(20.0, R, 0.0, 0.3) == pytest.approx(1.0)
    # standstill: regularised, finite
    assert tire.slip_ratio(0.0, R, 0.0, 0.3) == 0.0
    assert tire.slip_ratio(0.1, R, 0.0, 0.3) == pytest.approx(0.031 / 0.3)
    # slip angle: moving left gives a negative angle (eq. 2)
    assert tire.slip_angle(2.0, 0.2, 0.3) == pytest.approx(-math.atan(0.1))


def _m_eff():
    p = RVAS
    return 1 / (p.R**2 / p.J_w + 1 / (p.m_total / 6)), p.m_total / 6


def test_implicit_force_is_the_brush_force_in_steady_state():
    """When the slip does not change over the step (drive torque balances the tire force), the
    semi-implicit force equals the law's force at that slip exactly, in combined slip too."""
    dt = 0.002
    m_x, m_y = _m_eff()
    v = 3.0
    for lam, v_y in ((0.002, 0.0), (0.01, 0.0), (0.05, 0.0), (0.01, -0.05)):
        r_omega = v / (1 - lam)
        s_x = r_omega - v
        f_x, f_y, _ = tire.fiala_forces(r_omega, v, v_y, FZ, MU, TP)
        k_x, k_y, _ = tire.brush_secant(s_x, v_y, r_omega, v, MU * FZ, CS, CA, A)
        # steady state: the drive's and the hub's accelerations hold both slip velocities still
        fx, fy, _ = tire.implicit_contact_force(s_x, v_y, f_x / m_x, r_omega, v, MU * FZ, CS, CA, A, m_x, m_y, dt,
                                                hub_accel_y=-f_y / m_y)
        assert fx == pytest.approx(f_x, rel=1e-12)
        assert fy == pytest.approx(f_y, rel=1e-12, abs=1e-12)


def test_implicit_force_does_not_overshoot_zero_slip():
    """At standstill the explicit slip stiffness would flip the slip velocity's sign in one step
    (C_s dt / (v_eps m_eff) >> 1); the implicit force brings it to zero without crossing."""
    dt = 0.002
    m_x, m_y = _m_eff()
    s_x = 0.05  # wheel surface creeping ahead at 5 cm/s, no torque
    fx, _, _ = tire.implicit_contact_force(s_x, 0.0, 0.0, VEPS, VEPS, MU * FZ, CS, CA, A, m_x, m_y, dt)
    s_next = s_x - dt * fx / m_x
    assert 0.0 <= s_next < s_x
    explicit = CS * s_x / VEPS
    assert s_x - dt * explicit / m_x < -s_x  # what explicit integration would have done


def test_rolling_resistance_opposes_spin_and_fades_at_rest():
    m = tire.rolling_resistance_moment([2400, 2400, 2400], [10.0, -10.0, 0.0], 0.31, 0.015, 0.5)
    np.testing.assert_allclose(m, [-0.015 * 2400 * 0.31, 0.015 * 2400 * 0.31, 0.0])
