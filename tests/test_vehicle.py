"""Vehicle presets: Table 1 values, the static stance they imply, and validation."""

import math

import numpy as np
import pytest

from rvas_gym.vehicle import GRAVITY, PROTOTYPE, RVAS, get_vehicle


def test_table_1_values():
    p = RVAS
    assert (p.m_s, p.m_arm, p.m_w) == (833.4, 61.2, 44.83)
    assert (p.I_x, p.I_y, p.I_z, p.J_w) == (289.8, 915.0, 915.0, 1.8)
    assert (p.l_f, p.l_m, p.l_r, p.t_w, p.l_arm, p.R) == (0.821, 0.423, -0.497, 0.660, 0.351, 0.310)
    assert (p.k_s, p.c_d) == (8021.0, 286.0)
    assert p.theta_static_f == pytest.approx(math.pi / 4) and p.theta_static_r == pytest.approx(3 * math.pi / 4)


def test_prototype_section_5():
    p = PROTOTYPE
    assert p.R == 0.032 and p.m_w == 0.144
    assert p.J_w == pytest.approx(0.5 * 0.032 * 0.032**2, rel=1e-3)  # the paper rounds to 1.638e-5
    assert p.motor.i_rated_a == 1.7 and p.motor.i_stall_a == 5.6


@pytest.mark.parametrize("p", [RVAS, PROTOTYPE], ids=lambda p: p.name)
def test_static_loads_balance_the_vehicle(p):
    loads = p.static_wheel_loads()
    assert loads.sum() == pytest.approx(p.m_total * GRAVITY, rel=1e-12)
    assert np.all(loads > 0)
    np.testing.assert_allclose(loads[0::2], loads[1::2])  # left = right
    # pitch balance about the whole vehicle's c.g.
    x_w = p.wheel_centres_static()[:, 0]
    arm_mid = p.pivot_positions + 0.5 * p.wheel_offsets()
    x_cg = (p.m_arm * arm_mid[:, 0].sum() + p.m_w * x_w.sum()) / p.m_total
    assert np.dot(loads, x_w - x_cg) == pytest.approx(0.0, abs=1e-9 * loads.sum())


def test_wheels_evenly_spaced_under_the_arm_reading():
    """The coordinate convention puts Table 1's wheel centres almost evenly along the body."""
    x = RVAS.wheel_centres_static()[::2, 0]
    gaps = -np.diff(x)
    assert gaps == pytest.approx([0.894, 0.920], abs=2e-3)


def test_can_skid_steer_in_principle():
    """C_s / C_alpha well above 1: a spinning wheel's force turns longitudinal (module notes)."""
    assert RVAS.tire.slip_stiffness_n / RVAS.tire.cornering_stiffness_n_rad > 5


@pytest.mark.parametrize(
    "change, match",
    [
        ({"m_s": -1.0}, "m_s"),
        ({"J_w": 0.0}, "J_w"),
        ({"k_s": float("nan")}, "k_s"),
        ({"l_f": -1.0}, "ordered"),
        ({"theta_static_f": 3.2}, "theta_static_f"),
        ({"body_size": (1.0, 0.0, 1.0)}, "body_size"),
    ],
)
def test_invalid_parameters_raise(change, match):
    with pytest.raises(ValueError, match=match):
        RVAS.replace(**change)


def test_get_vehicle():
    assert get_vehicle("rvas") is RVAS and get_vehicle(PROTOTYPE) is PROTOTYPE
    with pytest.raises(ValueError, match="unknown vehicle"):
        get_vehicle("tank")
