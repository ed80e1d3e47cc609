"""Fiala combined-slip tire model against hand-computed values and its physical invariants."""

import math

import numpy as np
import pytest

from rvas_gym.sim import tire
from rvas_gym.vehicle import RVAS

CS, CA, A = 100e3, 14e3, 0.08
MU, FZ = 0.8, 2400.0


def hand_fiala(lam, tan_a, fz=FZ, mu=MU):
    """The module docstring's equations, written out independently."""
    phi_x, phi_y = CS * lam, CA * tan_a
    phi = math.hypot(phi_x, phi_y)
    if phi == 0:
        return 0.0, 0.0, 0.0
    theta = phi / (3 * mu * fz)
    if theta < 1:
        H = 1 - theta
        F = mu * fz * (1 - H**3)
        trail = A * theta * H**3 / (1 - H**3)
    else:
        F, trail = mu * fz, 0.0
    fx, fy = F * phi_x / phi, F * phi_y / phi
    return fx, fy, -trail * fy


@pytest.mark.parametrize("lam", [-1.0, -0.2, -0.02, -0.001, 0.0, 0.003, 0.01, 0.05, 0.3, 1.0])
@pytest.mark.parametrize("tan_a", [-0.5, -0.05, 0.0, 0.01, 0.1, 1.0])
def test_grid_matches_hand_computation(lam, tan_a):
    fx, fy, mz = tire.fiala_forces(lam, tan_a, FZ, MU, CS, CA, A)
    ex, ey, ez = hand_fiala(lam, tan_a)
    assert fx == pytest.approx(ex, rel=1e-12, abs=1e-9)
    assert fy == pytest.approx(ey, rel=1e-12, abs=1e-9)
    assert mz == pytest.approx(ez, rel=1e-12, abs=1e-9)


def test_pure_side_slip_is_fialas_lateral_force():
    """Fiala: F_y = mu F_z (1 - H^3), H = 1 - C_a |tan a| / (3 mu F_z), below the critical slip angle."""
    for alpha in np.radians([0.5, 2, 5, 10, 15]):
        H = 1 - CA * abs(math.tan(alpha)) / (3 * MU * FZ)
        _, fy, _ = tire.fiala_forces(0.0, math.tan(alpha), FZ, MU, CS, CA, A)
        assert fy == pytest.approx(MU * FZ * (1 - H**3), rel=1e-12)
    alpha_crit = math.atan(3 * MU * FZ / CA)
    _, fy, mz = tire.fiala_forces(0.0, math.tan(alpha_crit * 1.01), FZ, MU, CS, CA, A)
    assert fy == pytest.approx(MU * FZ) and mz == 0.0


def test_small_slip_limits():
    """Linear region: F_x = C_s lambda, F_y = C_a tan(alpha), pneumatic trail a/3."""
    fx, _, _ = tire.fiala_forces(1e-6, 0.0, FZ, MU, CS, CA, A)
    assert fx == pytest.approx(CS * 1e-6, rel=1e-4)
    _, fy, mz = tire.fiala_forces(0.0, 1e-6, FZ, MU, CS, CA, A)
    assert fy == pytest.approx(CA * 1e-6, rel=1e-4)
    assert -mz / fy == pytest.approx(A / 3, rel=1e-4)


def test_friction_circle_holds_at_random_combined_slips():
    rng = np.random.default_rng(0)
    lam = rng.uniform(-1, 1, 20000) * rng.choice([1e-3, 1e-2, 1e-1, 1], 20000)
    tan_a = rng.uniform(-3, 3, 20000) * rng.choice([1e-3, 1e-2, 1e-1, 1], 20000)
    fz = rng.uniform(0, 5000, 20000)
    mu = rng.uniform(0.1, 1.2, 20000)
    fx, fy, _ = tire.fiala_forces(lam, tan_a, fz, mu, CS, CA, A)
    assert np.all(np.hypot(fx, fy) <= mu * fz * (1 + 1e-12))
    # and the bound is reached: deep in the sliding region the force is mu F_z
    fx, fy, _ = tire.fiala_forces(0.7, 0.7, fz, mu, CS, CA, A)
    np.testing.assert_allclose(np.hypot(fx, fy), mu * fz, rtol=1e-12)


def test_odd_symmetry():
    rng = np.random.default_rng(1)
    lam, tan_a = rng.uniform(-1, 1, 500), rng.uniform(-1, 1, 500)
    fx, fy, mz = tire.fiala_forces(lam, tan_a, FZ, MU, CS, CA, A)
    fx2, fy2, mz2 = tire.fiala_forces(-lam, tan_a, FZ, MU, CS, CA, A)
    np.testing.assert_array_equal(fx2, -fx)
    np.testing.assert_array_equal(fy2, fy)
    fx3, fy3, mz3 = tire.fiala_forces(lam, -tan_a, FZ, MU, CS, CA, A)
    np.testing.assert_array_equal(fy3, -fy)
    np.testing.assert_array_equal(mz3, -mz)
    np.testing.assert_array_equal(fx3, fx)


def test_no_load_no_force():
    fx, fy, mz = tire.fiala_forces([0.1, 0.5], [0.1, -0.2], [0.0, -10.0], MU, CS, CA, A)
    assert np.all(fx == 0) and np.all(fy == 0) and np.all(mz == 0)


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


def test_scalar_secant_matches_vectorised():
    rng = np.random.default_rng(2)
    for _ in range(200):
        lam, tan_a = rng.uniform(-1, 1) * 0.1, rng.uniform(-1, 1) * 0.3
        fx, fy, mz = tire.fiala_forces(lam, tan_a, FZ, MU, CS, CA, A)
        phi_x, phi_y = CS * lam, CA * tan_a
        g, trail = tire.fiala_secant(math.hypot(phi_x, phi_y), MU * FZ, A)
        assert g * phi_x == pytest.approx(float(fx), rel=1e-12, abs=1e-9)
        assert -trail * g * phi_y == pytest.approx(float(mz), rel=1e-12, abs=1e-9)


def test_implicit_force_is_fiala_in_steady_state():
    """When the slip does not change over the step (drive torque balances the tire force), the
    semi-implicit force equals the Fiala force at that slip exactly."""
    p = RVAS
    dt = 0.002
    m_share = p.m_total / 6
    m_x = 1 / (p.R**2 / p.J_w + 1 / m_share)
    v = 3.0
    for lam in (0.002, 0.01, 0.05):
        r_omega = v / (1 - lam)
        s_x = r_omega - v
        f_expected, _, _ = tire.fiala_forces(lam, 0.0, FZ, MU, CS, CA, A)
        # steady state: drive acceleration of the slip velocity equals the tire's deceleration
        drive = float(f_expected) / m_x
        fx, fy, _ = tire.implicit_contact_force(s_x, 0.0, drive, r_omega, v, MU * FZ, CS, CA, A, m_x, m_share, dt)
        assert fx == pytest.approx(float(f_expected), rel=1e-12)
        assert fy == 0.0


def test_implicit_force_does_not_overshoot_zero_slip():
    """At standstill the explicit slip stiffness would flip the slip velocity's sign in one step
    (C_s dt / (v_eps m_eff) >> 1); the implicit force brings it to zero without crossing."""
    p = RVAS
    dt = 0.002
    m_x = 1 / (p.R**2 / p.J_w + 1 / (p.m_total / 6))
    s_x = 0.05  # wheel surface creeping ahead at 5 cm/s, no torque
    fx, _, _ = tire.implicit_contact_force(s_x, 0.0, 0.0, p.tire.v_eps_m_s, p.tire.v_eps_m_s, MU * FZ, CS, CA, A, m_x, 245.0, dt)
    s_next = s_x - dt * fx / m_x
    assert 0.0 <= s_next < s_x
    explicit = CS * s_x / p.tire.v_eps_m_s
    assert s_x - dt * explicit / m_x < -s_x  # what explicit integration would have done


def test_rolling_resistance_opposes_spin_and_fades_at_rest():
    m = tire.rolling_resistance_moment([2400, 2400, 2400], [10.0, -10.0, 0.0], 0.31, 0.015, 0.5)
    np.testing.assert_allclose(m, [-0.015 * 2400 * 0.31, 0.015 * 2400 * 0.31, 0.0])
