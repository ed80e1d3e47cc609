"""Motor models: the section 5.3 torque-constant curve, eq. 24-25, and the ideal motor's limits."""

import dataclasses

import numpy as np
import pytest

from rvas_gym.estimation import forces
from rvas_gym.models.motor import DCMotor, IdealMotor, make_motor, torque_constant
from rvas_gym.vehicle import PROTOTYPE, RVAS


def test_kt_curve_of_section_5_3():
    """k_t = 0.335 up to the rated 1.7 A, then 0.335 - (i - 1.7) 0.124 / 3.9 down to 5.6 A."""
    m = DCMotor(PROTOTYPE.motor)
    kt = m.torque_constant([0.0, 1.7, 3.0, 5.6])
    np.testing.assert_allclose(kt, [0.335, 0.335, 0.335 - 1.3 * 0.124 / 3.9, 0.211], rtol=1e-12)
    # the curve is continuous at the rated current and flat beyond stall
    assert m.torque_constant(1.7 + 1e-9) == pytest.approx(0.335, abs=1e-9)
    assert m.torque_constant(8.0) == pytest.approx(0.211)


def test_dc_motor_mean_current_follows_the_mean_voltage():
    """Continuous conduction: i = (u V - k_e omega) / R_a (the current the sensor reads) and
    T = k_t(i) i (eq. 24), so the free speed is u V / k_e: at 30% PWM the motor runs free at 30%
    of its full-duty speed, and faster than that it brakes."""
    m = DCMotor(PROTOTYPE.motor)
    p = PROTOTYPE.motor
    for pwm in (40, 128, 255):
        u = pwm / 255
        for omega in (1.0, 10.0, 30.0):
            i = (u * p.supply_v - p.back_emf_v_s_rad * omega) / p.resistance_ohm
            assert m.current(u, omega) == pytest.approx(i)
            assert m.torque(u, omega) == pytest.approx(float(m.torque_constant(i)) * i)
            t, b = m.torque_damping_scalar(u, omega)
            assert t == pytest.approx(float(m.torque(u, omega)), rel=1e-12)
            # the damping is -dT/domega
            t2, _ = m.torque_damping_scalar(u, omega + 1e-6)
            assert b == pytest.approx(-(t2 - t) / 1e-6, rel=1e-4)
        w_free = u * p.supply_v / p.back_emf_v_s_rad
        assert abs(m.torque(u, w_free)) < 1e-12
        assert m.torque(u, 0.9 * w_free) > 0 > m.torque(u, 1.1 * w_free)
    assert PROTOTYPE.top_speed == pytest.approx(p.supply_v / p.back_emf_v_s_rad)
    # stall at full duty: 5.6 A, k_t 0.211; at 30% duty a third of that current
    assert m.torque(1.0, 0.0) == pytest.approx(0.211 * 5.6, rel=1e-9)
    assert m.current(0.3, 0.0) == pytest.approx(0.3 * 5.6)
    # reverse direction is the mirror image; zero duty is an open bridge
    assert m.torque(-0.5, -10.0) == pytest.approx(-m.torque(0.5, 10.0))
    assert m.torque(0.0, 5.0) == 0.0 and m.current(0.0, 5.0) == 0.0


def test_ideal_motor_limits():
    p = RVAS.motor
    m = IdealMotor(p)
    assert m.torque(1.0, 0.0) == pytest.approx(p.max_torque_nm)
    # power limit above the base speed
    base = p.max_power_w / p.max_torque_nm
    assert m.torque(1.0, 1.1 * base) == pytest.approx(p.max_power_w / (1.1 * base))
    assert m.torque(-1.0, -1.1 * base) == pytest.approx(-p.max_power_w / (1.1 * base))
    # no drive torque at or above top speed, braking torque still available
    assert m.torque(1.0, p.max_speed_rad_s) == 0.0
    assert m.torque(-1.0, p.max_speed_rad_s + 1) < 0.0
    # spins a wheel on mu = 0.5 (static load), the reason traction control matters
    load = RVAS.static_wheel_loads().max()
    assert p.max_torque_nm > RVAS.R * 0.5 * load
    # and its damping is -dT/domega
    for omega in (0.5 * base, 1.1 * base, 0.97 * p.max_speed_rad_s):
        t, b = m.torque_damping_scalar(1.0, omega)
        t2, _ = m.torque_damping_scalar(1.0, omega + 1e-6)
        assert b == pytest.approx(-(t2 - t) / 1e-6, rel=1e-4, abs=1e-6)


def test_make_motor():
    assert isinstance(make_motor(RVAS.motor), IdealMotor)
    assert isinstance(make_motor(PROTOTYPE.motor), DCMotor)
    with pytest.raises(ValueError, match="unknown motor parameters <object object"):
        make_motor(object())


def test_vectorised_ideal_torque_matches_the_scalar_one():
    m = IdealMotor(RVAS.motor)
    rng = np.random.default_rng(0)
    u = rng.uniform(-1.2, 1.2, 500)
    w = rng.uniform(-25, 25, 500)
    np.testing.assert_allclose(m.torque(u, w), [m.torque_damping_scalar(float(np.clip(a, -1, 1)), b)[0] for a, b in zip(u, w)],
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("motor", [PROTOTYPE.motor,
                                   # k_e = 12/32 exactly, so omega = +-32 gives an exactly zero current
                                   dataclasses.replace(PROTOTYPE.motor, back_emf_v_s_rad=0.375)],
                         ids=["prototype", "exact-zero-current"])
def test_scalar_dc_torque_is_the_vectorised_law(motor):
    """The physics substep's inline k_t(i) (``torque_damping_scalar``) gives the torque of eq. (24) with
    :func:`torque_constant`, over currents below ``i_rated``, on the ramp, beyond ``i_stall``,
    both signs (driving and braking, both bridge directions) and exactly zero.

    The two write the ramp differently (``kt_rated + slope (|i| - i_rated)`` against
    ``kt_rated - frac (kt_rated - kt_stall)``), a few roundings each: at most ``5 eps`` of ``k_t``,
    ``8 eps`` relative to the torque once ``k_t`` has fallen to ``kt_stall`` (0.211/0.335); off
    the ramp, below ``i_rated``, both are ``kt_rated`` exactly.
    """
    m = DCMotor(motor)
    targets = np.concatenate([np.linspace(-9.0, 9.0, 361), [-motor.i_stall_a, -motor.i_rated_a, -1e-3, 0.0,
                                                             1e-3, motor.i_rated_a, motor.i_stall_a]])
    for u in (1.0, 0.6, 0.05, -0.05, -0.6, -1.0):
        omega = (u * motor.supply_v - targets * motor.resistance_ohm) / motor.back_emf_v_s_rad
        i = m.current(u, omega)
        law = torque_constant(motor, i) * i
        scalar = np.array([m.torque_damping_scalar(u, float(w))[0] for w in omega])
        a = np.abs(i)
        assert (a < motor.i_rated_a).any() and ((a > motor.i_rated_a) & (a < motor.i_stall_a)).any()
        assert (i > motor.i_stall_a).any() and (i < -motor.i_stall_a).any()
        if motor.back_emf_v_s_rad == 0.375:
            assert (i == 0.0).any()
        np.testing.assert_array_equal(m.torque(u, omega), law)
        np.testing.assert_array_equal(forces.dc_motor_torque(i, u, motor, "eq24"), law)
        np.testing.assert_array_equal(forces.dc_motor_torque(i, u, motor), law * abs(u))  # eq. (25)
        below = a <= motor.i_rated_a
        np.testing.assert_array_equal(scalar[below], law[below])
        np.testing.assert_allclose(scalar, law, rtol=8 * np.finfo(float).eps, atol=0.0)
        assert np.all(scalar[i == 0.0] == 0.0)
    # zero duty: the bridge is open, no current and no torque on either path
    assert m.torque_damping_scalar(0.0, 3.0) == (0.0, 0.0) and m.torque(0.0, 3.0) == 0.0
