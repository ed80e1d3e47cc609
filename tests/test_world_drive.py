"""Driving: straight lines, split friction, skid steering, the wheel test rig (eq. 1), a 5 cm step."""

import numpy as np
import pytest

from conftest import SMALL_FLAT, run
from rvas_gym.models import tire
from rvas_gym.sim.terrain import TerrainSpec
from rvas_gym.sim.world import World


def test_straight_line_with_equal_torques():
    with World("rvas", SMALL_FLAT) as w:
        y0 = w.truth().position[1]
        truths = run(w, np.full(6, 0.3), 4.0)
        tr = truths[-1]
        assert tr.velocity[0] > 4.0  # it went somewhere
        # goes straight: a left-right symmetric vehicle with equal torques has no reason to turn;
        # allow 1 mm of drift and 1e-4 rad of yaw over ~15 m (numerical round-off only)
        assert abs(tr.position[1] - y0) < 1e-3
        assert max(abs(t.rpy[2]) for t in truths) < 1e-4
        # while accelerating (180 N m a wheel, 0.3 of peak) slip ratios are positive and small:
        # F_x ~ 180 / R = 580 N against C_s = 100 kN per unit slip gives lambda ~ 0.006
        accel = [t for t in truths if 0.5 < t.velocity[0] < 4.0]
        slips = np.array([t.slip_ratio for t in accel])
        assert np.all(slips > 0) and np.all(slips < 0.02)


def test_cruise_force_is_fiala_at_the_reported_slip():
    """In steady driving the force the simulator applied equals the Fiala force at the truth's slip
    (the semi-implicit step is exact in steady state)."""
    with World("rvas", SMALL_FLAT) as w:
        tr = run(w, np.full(6, 0.15), 3.0)[-1]
        p = w.params.tire
        # the tread speed the kernel saw at that slip (driving: lambda = (R omega - v) / R omega);
        # the truth's omega is read a physics step later, which at 0.4 m/s^2 moves the slip by 9%
        assert np.all(tr.slip_ratio > 0)
        r_omega = tr.wheel_velocity_x / (1.0 - tr.slip_ratio)
        fx, fy, _ = tire.fiala_forces(r_omega, tr.wheel_velocity_x, tr.wheel_velocity_y, tr.vertical_force, tr.mu, p)
        # acceleration ~0.4 m/s^2 changes slip by < 1e-5 per physics step: 1% is generous
        np.testing.assert_allclose(tr.longitudinal_force, fx, rtol=0.01)


def test_split_mu_yaws_toward_the_low_mu_side():
    """Left wheels on mu 0.8, right on 0.2: accelerating hard, the left side pushes more and the
    vehicle yaws right (negative yaw)."""
    with World("rvas", TerrainSpec("split_mu", size=(60.0, 20.0), resolution=1.0)) as w:
        truths = run(w, np.ones(6), 1.0)
        tr = truths[-1]
        np.testing.assert_allclose(truths[0].mu, [0.8, 0.2] * 3)
        assert tr.angular_velocity[2] < -0.05
        assert tr.rpy[2] < -0.02
        # the right (low-mu) wheels spin: larger slip than the left ones
        assert np.all(tr.slip_ratio[1::2] > tr.slip_ratio[0::2])


def test_skid_steer_turns_in_place():
    """Full opposite torques on the two sides on mu = 0.8 turn the vehicle about a point inside its
    footprint: over 2 s it turns by more than 0.4 rad, and the instantaneous centre of rotation stays
    closer to the c.g. than the front wheel (1.07 m)."""
    with World("rvas", SMALL_FLAT) as w:
        truths = run(w, np.array([-1.0, 1.0] * 3), 2.0)
        assert truths[-1].rpy[2] > 1.0
        turning = [t for t in truths if t.angular_velocity[2] > 0.2]
        assert len(turning) > len(truths) // 2
        icr = [np.linalg.norm(t.velocity[:2]) / t.angular_velocity[2] for t in turning]
        assert max(icr) < w.params.wheel_centres_static()[0, 0]


def test_drive_reaction_on_the_arm_jacks_the_wheels():
    """With the drive torque reacting on the arms (in-wheel stators), each traction force loads or
    unloads its wheel by 2.25 F_x through the arm geometry (VehicleParams docstring): the same
    skid-steer command lifts the right front wheel off the ground and turns far more slowly."""
    from rvas_gym.vehicle import RVAS

    with World(RVAS.replace(drive_reaction="arm"), SMALL_FLAT) as w:
        truths = run(w, np.array([-1.0, 1.0] * 3), 2.0)
    assert truths[-1].vertical_force[1] == 0.0 and not truths[-1].contact[1]
    assert 0.0 < truths[-1].rpy[2] < 0.7


def test_physics_step_has_converged():
    """The same skid-steer manoeuvre at the default 500 Hz and at 2,500 Hz ends within 5% in yaw:
    the semi-implicit tire and motor integration make the result independent of the step."""
    yaws = []
    for dt in (1 / 500, 1 / 2500):
        with World("rvas", SMALL_FLAT, physics_dt=dt) as w:
            yaws.append(run(w, np.array([-1.0, 1.0] * 3), 2.0)[-1].rpy[2])
    assert yaws[0] == pytest.approx(yaws[1], rel=0.05)


def test_wheel_rig_obeys_eq_1():
    """Chassis held in the air at ride height, wheels pressing on the ground: each wheel's angular
    acceleration is (T - R F_x + M_rr) / J_w (eq. 1 plus rolling resistance) at every step; with
    torques above R mu F_z the force saturates at mu F_z and the acceleration is constant.
    (The motor's power and speed limits are lifted so the spinning wheels are not capped; the
    drive torque's reaction on the arm unloads the front wheels, which then spin.)"""
    from rvas_gym.vehicle import RVAS, IdealMotorParams

    rig = RVAS.replace(motor=IdealMotorParams(max_torque_nm=600.0, max_power_w=1e9, max_speed_rad_s=1e4))
    with World(rig, SMALL_FLAT, fixed_base=True, control_dt=0.002) as w:
        p = w.params
        u = np.array([0.9, 1.0, 0.2, 0.4, 0.6, 0.8])
        truths = run(w, u, 1.0)
        for tr in truths:
            pred = (tr.motor_torque - p.R * tr.longitudinal_force + tr.rolling_resistance_torque) / p.J_w
            np.testing.assert_allclose(tr.omega_dot, pred, rtol=1e-6, atol=1e-6)
        tr = truths[-1]
        spinning = tr.motor_torque > p.R * tr.mu * tr.vertical_force * 1.05
        assert spinning.tolist() == [True, True, False, False, False, False]
        np.testing.assert_allclose(tr.longitudinal_force[:2], (tr.mu * tr.vertical_force)[:2], rtol=1e-3)
        acc = np.array([t.omega_dot[:2] for t in truths[-125:]])
        assert np.ptp(acc, axis=0).max() < 0.01 * np.abs(acc).min()  # constant acceleration
        assert acc[-1, 1] > acc[-1, 0] > 0  # ordered by torque, as in the paper's test scenario 1
        # the others hold their torque with a small slip and no acceleration
        assert np.all(np.abs(tr.omega_dot[2:]) < 1e-3) and np.all(tr.slip_ratio[2:] < 0.2)


def test_climbs_a_5cm_step_without_a_force_spike():
    """At 0.5 m/s all six wheels climb a 5 cm step. Bound on each wheel's peak load: its static load
    plus the force that lifting that wheel by h = 5 cm against its suspension and tire in series
    costs with the body held still (k_eff h, k_eff = 1 / (1/k_tire + (l_arm cos theta)^2 / k_s)),
    the quasi-static worst case; a snag (the tire hitting the step face with no contact ahead of it)
    would add an impulse on top of it."""
    spec = TerrainSpec("steps", size=(24.0, 6.0), params={"first_step_x": 3.0, "spacing": 30.0, "step_length": 5.0})
    with World("rvas", spec, control_dt=0.01) as w:
        p = w.params
        h = 0.05
        x0 = w.truth().position[0]
        fz_max = np.zeros(6)
        integ = 0.0
        for _ in range(int(14.0 / w.control_dt)):
            v = w.truth().velocity[0]
            integ += (0.5 - v) * w.control_dt
            u = np.clip(0.05 + 1.0 * (0.5 - v) + 0.5 * integ, -1, 1)
            tr = w.step(np.full(6, u))
            fz_max = np.maximum(fz_max, tr.vertical_force)
        # all wheels are on the step: the rear wheel centre is past its edge
        step_x = x0 + 3.0
        assert tr.position[0] + p.wheel_centres_static()[-1, 0] > step_x + 0.3
        assert tr.position[2] == pytest.approx(w.truth().position[2])  # settled on top
        lever = p.l_arm * np.abs(np.cos(p.theta_static))
        k_eff = 1.0 / (1.0 / p.tire.vertical_stiffness_n_m + lever**2 / p.k_s)
        bound = p.static_wheel_loads() + k_eff * h
        assert np.all(fz_max < bound), (fz_max, bound)
        assert np.all(fz_max > p.static_wheel_loads() * 1.2)  # and the step was felt
