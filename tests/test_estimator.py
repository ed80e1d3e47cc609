"""The estimator's parts on synthetic inputs, and the whole pipeline against the simulator."""

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import SMALL_FLAT
from rvas_gym.estimation import (Estimator, EstimatorConfig, MovingAverageDifferentiator, estimate_offline,
                                 make_estimator)
from rvas_gym.experiments.drives import weave_command
from rvas_gym.estimation import forces, kinematics
from rvas_gym.estimation.offline import read_csv, write_csv
from rvas_gym.sensors import SensorReading, SensorSuite, default_config
from rvas_gym.sim.world import World
from rvas_gym.vehicle import GRAVITY, PROTOTYPE, RVAS


def test_eq16_recovers_a_known_force():
    """J dw/dt = T - R F (eq. 1) => F = (T - J dw/dt) / R (eq. 16)."""
    T = np.array([1, 2, 3, 4, 5, 6.0])
    F = np.ones(6)
    wdot = (T - RVAS.R * F) / RVAS.J_w
    np.testing.assert_allclose(forces.longitudinal_force(T, wdot, RVAS.R, RVAS.J_w), F)


def test_eq25_dc_motor_torque_from_current_and_pwm():
    m = PROTOTYPE.motor
    assert forces.dc_motor_torque(1.0, 128 / 255, m) == pytest.approx(0.335 * 1.0 * 128 / 255)
    assert forces.dc_motor_torque(3.0, 1.0, m) == pytest.approx((0.335 - 1.3 * 0.124 / 3.9) * 3.0)


def test_eq2_slip_from_known_speeds():
    lam = kinematics.slip_ratio(np.array([10.0, 9.0]), 0.31, np.array([3.0, 3.1]), 0.3)
    np.testing.assert_allclose(lam, [(3.1 - 3.0) / 3.1, (2.79 - 3.1) / 3.1])


def test_eq3_wheel_centre_velocities():
    """Pure yaw at rate r: each wheel centre moves at r x (its position); an arm swinging at
    theta_dot adds l theta_dot (-sin theta) along x."""
    r = 0.5
    vx, vy = kinematics.wheel_centre_velocity(RVAS, [0, 0, 0], [0, 0, r], RVAS.theta_static, np.zeros(6))
    c = RVAS.wheel_centres_static()
    np.testing.assert_allclose(vx, -r * c[:, 1])
    np.testing.assert_allclose(vy, r * c[:, 0])
    vx, _ = kinematics.wheel_centre_velocity(RVAS, [1.0, 0, 0], [0, 0, 0], RVAS.theta_static, np.full(6, 2.0))
    np.testing.assert_allclose(vx, 1.0 - 2.0 * RVAS.l_arm * np.sin(RVAS.theta_static))


@pytest.mark.parametrize("p", [RVAS, PROTOTYPE, RVAS.replace(drive_reaction="arm")], ids=["rvas", "prototype", "arm"])
def test_eq19_gives_the_static_loads_at_rest(p):
    fz = forces.vertical_force_arm(p, p.theta_static, np.zeros(6), np.zeros(6), np.zeros(6),
                                   np.array([0.0, 0.0, GRAVITY]), np.zeros(6))
    np.testing.assert_allclose(fz, p.static_wheel_loads(), rtol=1e-12)
    # eq. (18)'s deviation vanishes at rest, so eq. (17) gives the static loads there too
    dev = forces.vertical_force_deviation(p, p.theta_static, np.zeros(6), np.zeros(6), [0, 0, GRAVITY], np.zeros(6))
    np.testing.assert_allclose(dev, 0.0, atol=1e-12 * p.static_wheel_loads().max())


def test_eq23_rls_recovers_a_known_cornering_stiffness():
    # m a_y = C_alpha sum(alpha) with noise: the RLS step, from a prior 65% off, lands within 3%
    rng = np.random.default_rng(0)
    c_true = 14e3
    rls = forces.CorneringStiffnessRLS(c0=5e3, m_total=RVAS.m_total, forgetting=0.99)
    c, P = rls.c0, rls.P0
    for _ in range(2000):
        alphas = rng.normal(0, 0.02, 6)
        a_y = c_true * alphas.sum() / RVAS.m_total + rng.normal(0, 0.05)
        c, P = forces.rls_step(c, P, alphas.sum(), rls.m_total * a_y, rls.forgetting, rls.bounds, rls.P0)
    assert c == pytest.approx(c_true, rel=0.03)
    assert 0.0 < P < rls.P0  # the estimate's variance fell and stays positive
    np.testing.assert_allclose(forces.lateral_force(c_true, [0.01, -0.01]), [140.0, -140.0])


def _standing(t: float, accel=(0.0, 0.0, GRAVITY), ground_speed=(0.0, 0.0)) -> SensorReading:
    """The reading of an RVAS standing level: encoders still, arms at their static angle."""
    return SensorReading(time=t, encoder_counts=np.zeros(6), motor_current=np.zeros(6), accel=np.array(accel, float),
                         gyro=np.zeros(3), arm_angle=RVAS.theta_static.copy(), ground_speed=np.array(ground_speed, float),
                         command=np.zeros(6))


def test_the_rls_is_frozen_and_flagged_outside_the_low_slip_regime():
    # a lateral acceleration beyond 3 m/s^2 (A_Y_LIMIT) is out of eq. (22)'s linear tire regime: the
    # sample does not step the RLS, and the estimate says so (low_slip False)
    est = Estimator("rvas", default_config())
    inside = est.update(_standing(0.0, accel=(0.0, 0.5, GRAVITY)))
    assert inside.low_slip
    c = est.cornering_stiffness
    out = est.update(_standing(0.01, accel=(0.0, 4.0, GRAVITY)))
    assert not out.low_slip and est.cornering_stiffness == c and est.rls_updates == 0


def test_moving_average_lags_by_half_its_window():
    h = 0.01
    ma = MovingAverageDifferentiator(h, 40, 50, channels=1)
    t = np.arange(600) * h
    v = []
    for k in range(600):
        vel, _ = ma.update([0.5 * t[k] ** 2])  # speed = t
        v.append(vel[0])
    lag = t[-1] - v[-1]  # speed is t, so the estimate's delay in seconds is t - v
    assert lag == pytest.approx((40 - 1) / 2 * h + h / 2, abs=1e-9)


def _drive(vehicle, terrain, seconds, sensors, seed=0, command=None, friction_scale=None):
    """Sensor readings and truths of a drive at 100 Hz; ``command(t)`` the wheel command (default:
    0.25 + 0.1 sin(0.8 t) on every wheel), ``friction_scale`` scales the ground's friction."""
    with World(vehicle, terrain, seed=seed, control_dt=0.02) as w:
        if friction_scale is not None:
            w.set_friction_scale(friction_scale)
        suite = SensorSuite(vehicle, sensors, seed=seed)
        out = []
        for k in range(int(seconds / 0.02)):
            t = k * 0.02
            u = command(t) if command is not None else np.full(6, 0.25 + 0.1 * math.sin(0.8 * t))
            for tr in w.step_sampled(u, 2):
                out.append((tr, suite.sample(tr, u)))
        return out


@pytest.fixture(scope="module")
def flat_drive():
    return _drive("rvas", SMALL_FLAT, 6.0, default_config())


@pytest.fixture(scope="module")
def slippery_launch():
    """Full torque on every wheel from rest for 3 s on flat ground at 0.3 of its friction: the
    wheels spin up at a slip ratio near 0.9 and the slip falls to 0 as the vehicle reaches its top
    speed (true slip RMS about 0.3 after the first second)."""
    return _drive("rvas", SMALL_FLAT, 3.0, default_config(), command=lambda t: np.ones(6), friction_scale=0.3)


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


def _window_mean(x, n=10):
    """Means over consecutive windows of ``n`` samples (along axis 0)."""
    x = np.asarray(x)[: len(x) // n * n]
    return x.reshape(-1, n, *x.shape[1:]).mean(axis=1)


def _assert_vertical_force_follows_the_load_transfer(tail):
    """Eq. (19)'s F_z against the truth where the loads move away from the static ones: raw, its
    RMSE is below that of the static loads themselves; averaged over 0.1 s (eq. 17's window, which
    takes the arm-acceleration noise of about 160 N down to about 30 N and keeps the load transfer,
    whose time scale is the drive's) it errs by less than a quarter of the static loads' error. A
    constant (static) F_z is off by the whole transfer and fails both."""
    truth = np.array([t.vertical_force for t, _ in tail])
    est = np.array([e.vertical_force for _, e in tail])
    static = RVAS.static_wheel_loads()
    static_err = _rms(truth - static)
    assert _rms(est - truth) < static_err, f"F_z RMSE {_rms(est - truth):.0f} N, static loads' {static_err:.0f} N"
    avg_err, avg_static_err = _rms(_window_mean(est) - _window_mean(truth)), _rms(_window_mean(truth) - static)
    assert avg_err < 0.25 * avg_static_err, \
        f"0.1 s means: F_z RMSE {avg_err:.0f} N, static loads' {avg_static_err:.0f} N"


def test_closed_loop_tracks_the_simulator_within_noise(flat_drive):
    """On a gentle flat drive the fused body speed errs by less than the ground-speed sensor's noise,
    the wheel speed by less than a raw encoder difference's quantisation, the slip ratio by less than
    the project's 0.02 target, F_x and F_z by less than 5% and 10% of the mean static load, and F_z
    follows the front-to-rear load transfer of the acceleration (up to 600 N on the front wheels)
    far closer than the static loads do."""
    est = Estimator("rvas", default_config())
    pairs = [(tr, est.update(r)) for tr, r in flat_drive]
    tail = pairs[100:]  # after 1 s of convergence
    err = lambda f: np.array([getattr(e, f) - getattr(t, f) for t, e in tail])
    # body speed: the 10 Hz ground-speed sensor has 0.05 m/s of noise; fused with the IMU the error
    # must stay below it
    assert np.sqrt(np.mean(err("velocity")[:, 0] ** 2)) < 0.05
    # wheel speed from 4096-count encoders at 100 Hz: quantisation alone is 0.15 rad/s per raw
    # difference; the filter must do better than a raw difference
    assert np.sqrt(np.mean(err("omega") ** 2)) < 0.15
    # slip ratio on flat: the project's target, 0.02 (the true slip here is smaller than that, so
    # this bounds the noise only; test_closed_loop_reads_the_slip_of_a_launch_on_low_friction
    # checks slip that matters)
    assert np.sqrt(np.mean(err("slip_ratio") ** 2)) < 0.02
    # longitudinal force within 5% and vertical within 10% of the mean static wheel load
    load = RVAS.static_wheel_loads().mean()
    assert np.sqrt(np.mean(err("longitudinal_force") ** 2)) < 0.05 * load
    _assert_vertical_force_follows_the_load_transfer(tail)
    assert np.sqrt(np.mean(err("vertical_force") ** 2)) < 0.10 * load
    assert all(np.all(np.isfinite(e.slip_ratio)) for _, e in pairs)


def test_closed_loop_reads_the_slip_of_a_launch_on_low_friction(slippery_launch):
    """A full-torque launch at 0.3 of the ground's friction (true slip ratio from 0.6 down to 0 after
    the first second, RMS about 0.3): the estimated slip ratio's RMSE is below a tenth of the true
    slip's RMS (the estimate's noise floor, seen on flat ground, is about 0.01), so an estimate
    that misses the slip, or reads only part of it, fails; F_z follows the load transfer of the
    launch as on the gentle drive."""
    est = Estimator("rvas", default_config())
    tail = [(tr, est.update(r)) for tr, r in slippery_launch][100:]
    truth = np.array([t.slip_ratio for t, _ in tail])
    lam = np.array([e.slip_ratio for _, e in tail])
    assert _rms(truth) > 0.2  # the wheels really slip
    assert _rms(lam - truth) < 0.1 * _rms(truth), f"slip RMSE {_rms(lam - truth):.4f}, true slip RMS {_rms(truth):.4f}"
    _assert_vertical_force_follows_the_load_transfer(tail)


def test_dropouts_are_skipped_counted_and_survived(flat_drive):
    cfg = default_config(dropout=0.1)
    noisy = _drive("rvas", SMALL_FLAT, 3.0, cfg)
    est = Estimator("rvas", cfg)
    # a burst: every sensor silent for 0.3 s
    for k, (tr, r) in enumerate(noisy):
        if 100 <= k < 130:
            r = SensorReading(r.time, *(np.full_like(getattr(r, f), np.nan) for f in SensorReading.FIELDS))
        e = est.update(r)
        for f in ("slip_ratio", "longitudinal_force", "vertical_force", "omega", "velocity"):
            assert np.all(np.isfinite(getattr(e, f))), (k, f)
    assert e.skipped["wheel"] > 30 * 6
    assert abs(e.omega - tr.omega).max() < 0.5  # recovered by the end


def test_offline_matches_live_and_reads_csv(flat_drive, tmp_path):
    readings = [r for _, r in flat_drive[:200]]
    live = Estimator("rvas", default_config())
    live_out = np.array([live.update(r).slip_ratio for r in readings])
    path = tmp_path / "log.csv"
    write_csv(path, readings)
    data = read_csv(path)
    off = estimate_offline(data, "rvas", default_config())
    np.testing.assert_allclose(off["slip_ratio"], live_out, rtol=1e-12, atol=1e-12)
    assert off["vertical_force"].shape == (200, 6)


def test_offline_input_errors():
    with pytest.raises(ValueError, match="time"):
        estimate_offline({}, "rvas")
    t = np.arange(10) * 0.01
    good = {"time": t, "encoder_counts": np.zeros((10, 6)), "motor_current": np.zeros((10, 6)),
            "accel": np.zeros((10, 3)), "gyro": np.zeros((10, 3)), "arm_angle": np.zeros((10, 6)),
            "ground_speed": np.zeros((10, 2)), "command": np.zeros((10, 6))}
    with pytest.raises(ValueError, match="shape"):
        estimate_offline(good | {"accel": np.zeros((10, 2))}, "rvas")
    with pytest.raises(ValueError, match="lack"):
        estimate_offline({k: v for k, v in good.items() if k != "gyro"}, "rvas")


@pytest.mark.parametrize("change, message", [
    (dict(kalman_order=1), "kalman_order must be an integer in [2, 12], got 1"),
    (dict(kalman_order=13, measurement="speed"), "kalman_order must be an integer in [2, 12], got 13"),
    (dict(measurement="pulse"), "measurement must be 'angle' or 'speed', got 'pulse'"),
    (dict(vertical_method="x"), "vertical_method must be 'arm' or 'averaged', got 'x'"),
    (dict(kalman_order=2, measurement="angle"), "kalman_order must be >= 3 with angle measurements"),
    (dict(rls_forgetting=0.0), "rls_forgetting must lie in (0, 1], got 0.0"),
    (dict(contact_load=1.0), "contact_load=1.0 must lie in [0, 1)"),
    (dict(contact_load=-0.1), "contact_load=-0.1 must lie in [0, 1)"),
    (dict(contact_load=math.nan), "contact_load=nan must lie in [0, 1)"),
    (dict(contact_load="high"), "contact_load='high' must be a number"),
    (dict(force_balance="yes"), "force_balance='yes' must be True or False"),
])
def test_bad_estimator_config_raises(change, message):
    """Each bad setting is refused by its own rule, with that rule's message (``kalman_order=1``
    breaks the range and, with angle measurements, the order-3 rule too: the range speaks first)."""
    with pytest.raises(ValueError, match=re.escape(message)):
        EstimatorConfig(**change)


def test_estimator_never_imports_pybullet():
    """Nor the simulator: the estimator runs on recorded data without it."""
    import subprocess
    import sys

    code = ("import sys, rvas_gym.estimation, rvas_gym.sensors, rvas_gym.state; "
            "sys.exit(1 if 'pybullet' in sys.modules or any(m.startswith('rvas_gym.sim') for m in sys.modules) else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# ------------------------------------------------------------------ ground-speed faults
def _copy(readings):
    return [SensorReading(r.time, *(np.array(getattr(r, f)) for f in SensorReading.FIELDS)) for r in readings]


def _vx(readings, sensors=None, config=None):
    est = Estimator("rvas", sensors or default_config(), config)
    return np.array([est.update(r).velocity[0] for r in readings]), est


UNDEFENDED = EstimatorConfig(ground_speed_gate=float("inf"), odometry=False)


@pytest.mark.parametrize("outlier", [100.0, 1e6])
def test_a_ground_speed_outlier_is_rejected_by_the_innovation_gate(flat_drive, outlier):
    """One ground-speed sample of 100 m/s (or 1e6) at 3 s is rejected: the velocity estimate moves by
    less than the sensor's own noise (0.05 m/s) anywhere in the drive, where without the gate it
    jumps by more than a tenth of the outlier."""
    clean, _ = _vx([r for _, r in flat_drive])
    bad = _copy([r for _, r in flat_drive])
    k = next(i for i, r in enumerate(bad) if r.time >= 3.0 and np.isfinite(r.ground_speed[0]))
    bad[k].ground_speed[0] = outlier
    gated, est = _vx(bad)
    assert est.ground_speed_rejected == 1
    assert np.max(np.abs(gated - clean)) < 0.05
    ungated, _ = _vx(bad, config=UNDEFENDED)
    assert np.max(np.abs(ungated - clean)) > 0.1 * outlier


def test_the_gate_relocks_after_a_real_jump(flat_drive):
    """A ground speed that is off by 2 m/s from 3 s on (the filter, not the sensor, would then be
    wrong) is rejected ``ground_speed_relock`` (5) times, then accepted: 1 s later the estimate has
    followed it to within 0.1 m/s."""
    shifted = _copy([r for _, r in flat_drive])
    for r in shifted:
        if r.time >= 3.0:
            r.ground_speed[0] += 2.0
    clean, _ = _vx([r for _, r in flat_drive])
    v, est = _vx(shifted)
    assert est.ground_speed_rejected == 5
    t = np.array([r.time for r in shifted])
    k = int(np.searchsorted(t, 4.0))
    assert abs(v[k] - clean[k] - 2.0) < 0.1


def _without_ground_speed(drive):
    """A vehicle without the ground-speed sensor on ``drive``: its sensors' configuration, the
    readings with the ground speed blanked, the true v_x, and the mask of samples after 1 s."""
    readings = _copy([r for _, r in drive])
    for r in readings:
        r.ground_speed[:] = np.nan
    truth = np.array([tr.velocity[0] for tr, _ in drive])
    late = np.array([tr.time for tr, _ in drive]) > 1.0
    return default_config(has_ground_speed=False), readings, truth, late


def test_without_ground_speed_odometry_bounds_the_drift(flat_drive):
    """With no ground-speed sensor the wheel odometry keeps the v_x error within its own deviation
    model, 0.02 m/s + 0.2 |v| (the slip bound), after the first second of the drive; the accelerometer
    alone (odometry off) drifts past 1 m/s in the same 6 s."""
    sensors, readings, truth, late = _without_ground_speed(flat_drive)
    v, est = _vx(readings, sensors)
    assert est.odometry_updates == len(readings)
    err = np.abs(v - truth)[late]
    assert np.all(err < 0.02 + 0.2 * np.abs(truth[late])), f"worst {err.max():.3f} m/s"
    assert np.sqrt(np.mean(err**2)) < 0.1
    drift, _ = _vx(readings, sensors, UNDEFENDED)
    assert np.max(np.abs(drift - truth)) > 1.0


def test_without_ground_speed_a_standing_vehicle_stays_at_zero():
    """15 s standing on flat ground with no ground-speed sensor: the wheels at rest make the odometry
    a zero-velocity update (0.02 m/s deviation), so |v_x| stays below 0.05 m/s (2.5 sigma); the
    accelerometer's bias integrated alone gives more than 0.1 m/s."""
    sensors = default_config(has_ground_speed=False)
    with World("rvas", SMALL_FLAT, seed=0, control_dt=0.02) as w:
        suite = SensorSuite("rvas", sensors, seed=3)
        readings = [suite.sample(tr, np.zeros(6)) for _ in range(750) for tr in w.step_sampled(np.zeros(6), 2)]
    v, _ = _vx(readings, sensors)
    assert np.max(np.abs(v[100:])) < 0.05
    drift, _ = _vx(readings, sensors, UNDEFENDED)
    assert abs(drift[-1]) > 0.1


# ------------------------------------------------------------------ cornering stiffness in turns
def test_yaw_moment_method_learns_the_tires_cornering_stiffness_in_turns():
    """Weaving on flat ground (left-right torque difference +-30%), ``cornering_method="yaw"`` (the
    yaw-moment balance of skid steering) holds the cornering stiffness within 20% of the tire's
    13,963 N/rad from 5 s on, where the paper's lateral balance (``"lateral"``), whose regressor
    carries the lateral velocity's noise, sits below half of it; and its F_y errs less."""
    ests = {m: Estimator("rvas", default_config(), EstimatorConfig(cornering_method=m)) for m in ("yaw", "lateral")}
    suite = SensorSuite("rvas", default_config(), seed=0)
    c, fy = {m: [] for m in ests}, {m: [] for m in ests}
    fy_true = []
    with World("rvas", SMALL_FLAT, seed=0, control_dt=0.02) as w:
        w.place(5.0, 0.0)
        for k in range(500):
            t = k * 0.02
            u = weave_command(t)
            for tr in w.step_sampled(u, 2):
                r = suite.sample(tr, u)
                for m, est in ests.items():
                    e = est.update(r)
                    if tr.time > 5.0:
                        c[m].append(e.cornering_stiffness)
                        fy[m].append(e.lateral_force)
                if tr.time > 5.0:
                    fy_true.append(tr.lateral_force)
    c_tire = RVAS.tire.cornering_stiffness_n_rad
    assert np.all(np.abs(np.array(c["yaw"]) / c_tire - 1) < 0.2)
    assert np.median(c["lateral"]) < 0.5 * c_tire
    rmse = {m: np.sqrt(np.mean((np.array(fy[m]) - fy_true) ** 2)) for m in ests}
    assert rmse["yaw"] < rmse["lateral"]


# ------------------------------------------------------------------ the alternative: UKF
def test_ukf_estimator_tracks_the_simulator_behind_the_same_interface(flat_drive):
    """``EstimatorConfig(method="ukf")`` through ``make_estimator``: the unscented Kalman filter on
    the body and wheel states gives an EstimatedState per sample, finite throughout, with the body
    speed within the ground-speed sensor's noise (0.05 m/s RMSE, the paper estimator's own bound) and
    F_x within the paper estimator's 2x; reset starts it over identically."""
    from rvas_gym.estimation.ukf import UKFEstimator

    est = make_estimator("rvas", default_config(), EstimatorConfig(method="ukf"))
    assert isinstance(est, UKFEstimator) and isinstance(make_estimator("rvas"), Estimator)
    paper = Estimator("rvas", default_config())
    out = [(tr, est.update(r), paper.update(r)) for tr, r in flat_drive]
    tail = out[100:]
    for _, e, _ in out:
        for f in ("slip_ratio", "slip_angle", "longitudinal_force", "lateral_force", "velocity", "omega"):
            assert np.all(np.isfinite(getattr(e, f))), f
    rmse = lambda f, k: np.sqrt(np.mean([(getattr(x[k], f) - getattr(x[0], f)) ** 2 for x in tail]))
    v_err = np.sqrt(np.mean([(e.velocity[0] - tr.velocity[0]) ** 2 for tr, e, _ in tail]))
    assert v_err < 0.05
    assert rmse("longitudinal_force", 1) < 2 * rmse("longitudinal_force", 2)
    first = est.update(flat_drive[0][1]).velocity
    est.reset()
    again = make_estimator("rvas", default_config(), EstimatorConfig(method="ukf"))
    np.testing.assert_array_equal(est.update(flat_drive[0][1]).velocity, again.update(flat_drive[0][1]).velocity)
    assert np.all(np.isfinite(first))


def test_ukf_without_ground_speed_leans_on_the_wheel_odometry(flat_drive):
    """With no ground-speed sensor the UKF takes the paper estimator's wheel odometry as a v_x
    measurement: after the first second its v_x error stays within the odometry's deviation model
    (0.02 m/s + 0.2 |v|) with an RMS below 0.1 m/s, as the paper estimator's does; without it (the
    odometry row withheld) nothing observes v_x and the error passes 0.5 m/s in the 6 s drive."""
    from rvas_gym.estimation.ukf import UKFEstimator

    sensors, readings, truth, late = _without_ground_speed(flat_drive)

    def run(odometry):
        est = UKFEstimator("rvas", sensors, EstimatorConfig(method="ukf", odometry=odometry))
        return np.array([est.update(r).velocity[0] for r in readings])

    err = np.abs(run(True) - truth)[late]
    assert np.all(err < 0.02 + 0.2 * np.abs(truth[late])), f"worst {err.max():.3f} m/s"
    assert np.sqrt(np.mean(err**2)) < 0.1
    assert np.max(np.abs(run(False) - truth)) > 0.5


def test_ukf_is_selectable_in_gym_make_and_in_the_vector_env():
    # the vector env runs it over its rows (BatchUKF); tests/test_vector.py holds a sub-environment
    # equal to its single env
    import gymnasium as gym

    import rvas_gym  # noqa: F401

    env = gym.make("RVAS-v0", estimator={"method": "ukf"}, terrain=SMALL_FLAT)
    try:
        obs, _ = env.reset(seed=0)
        for _ in range(20):
            obs, *_ = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs))
        assert type(env.unwrapped.estimator).__name__ == "BatchUKF"
    finally:
        env.close()
    venv = gym.make_vec("RVAS-v0", num_envs=2, vectorization_mode="vector_entry_point", estimator={"method": "ukf"},
                        terrain=SMALL_FLAT)
    try:
        obs, _ = venv.reset(seed=0)
        for _ in range(5):
            obs, *_ = venv.step(venv.action_space.sample())
        assert np.all(np.isfinite(obs)) and type(venv.unwrapped._batch).__name__ == "BatchUKF"
    finally:
        venv.close()
    with pytest.raises(ValueError, match="method"):
        EstimatorConfig(method="ekf")


def test_a_missing_yaw_rate_holds_the_yaw_acceleration(flat_drive):
    """cornering_method="yaw": a sample whose gyro is missing neither kicks the yaw acceleration
    (a missing rate read as 0 would inject -r/h) nor steps the RLS."""
    est = Estimator("rvas", default_config(), EstimatorConfig(cornering_method="yaw"))
    readings = _copy([r for _, r in flat_drive])
    for r in readings[:200]:
        est.update(r)
    acc, c, n = est.batch._yaw_acc.copy(), est.cornering_stiffness, est.rls_updates
    r = readings[200]
    r.gyro[:] = np.nan
    est.update(r)
    assert np.array_equal(est.batch._yaw_acc, acc) and est.cornering_stiffness == c and est.rls_updates == n


def test_odometry_of_locked_wheels_does_not_pin_a_sliding_vehicle_to_zero():
    """Wheels locked in a slide (the encoders still: odometry says 0 m/s) while the filter knows
    5 m/s from the ground speed; then the ground speed stops and the vehicle brakes at 3 m/s^2. The
    odometry's deviation scales with the filter's own speed (0.02 + 0.2 |v|), so once it takes over
    the estimate follows the accelerometer, near the truth, not the wheels' zero."""
    sensors = default_config()
    est = Estimator("rvas", sensors)
    h = sensors.period
    k = 0
    for _ in range(300):  # 3 s at 5 m/s: the ground speed every sample, the wheels locked
        est.update(_standing(k * h, ground_speed=(5.0, 0.0)))
        k += 1
    assert abs(est.body_velocity[0] - 5.0) < 0.05
    v_truth = 5.0
    for _ in range(40):  # 0.4 s braking at 3 m/s^2, no ground speed: odometry from sample 26 on
        v_truth -= 3.0 * h
        est.update(_standing(k * h, accel=(-3.0, 0.0, GRAVITY), ground_speed=(np.nan, np.nan)))
        k += 1
    assert est.odometry_updates > 10
    assert abs(est.body_velocity[0] - v_truth) < 0.3, (est.body_velocity[0], v_truth)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True),
                          st.floats(allow_nan=True, allow_infinity=True)), min_size=1, max_size=30))
def test_any_ground_speed_sequence_leaves_the_velocity_finite_and_plausible(samples):
    """Whatever the ground-speed sensor sends to a standing vehicle (NaN, infinities, 1e308,
    denormals, exact zeros), the fused velocity stays finite and within the plausibility bound
    (three times the top speed): samples beyond it are rejected always, so a sensor stuck at
    garbage cannot be relocked onto."""
    est = Estimator("rvas", default_config())
    bound = 3.0 * RVAS.top_ground_speed
    k = 0
    for z in samples:
        for j in range(10):  # the 10 Hz sensor between 100 Hz IMU samples
            e = est.update(_standing(0.01 * k, ground_speed=z if j == 0 else (math.nan, math.nan)))
            k += 1
            assert np.all(np.isfinite(e.velocity)) and np.all(np.abs(e.velocity) <= bound * (1 + 1e-9))
