"""The estimator's force balance (``EstimatorConfig.force_balance``) and contact test
(``contact_load``): the law on swept inputs, and both against the simulator."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rvas_gym  # noqa: F401
from rvas_gym.controllers import make_controller
from rvas_gym.estimation import Estimator, EstimatorConfig, forces
from rvas_gym.estimation.batch import BatchEstimator
from rvas_gym.sensors import SensorSuite, default_config
from rvas_gym.sim.terrain import TerrainSpec
from rvas_gym.sim.world import World
from rvas_gym.vehicle import RVAS

_FORCE = st.floats(-5e3, 5e3, allow_nan=False)


def _k(theta):
    _, lever, lever_v, _ = forces._arm_terms(RVAS, theta)
    return lever_v / lever


def _thetas(swing):
    """Arm angles: the static ones moved by ``swing`` (six values in rad)."""
    return RVAS.theta_static + np.asarray(swing)


@settings(max_examples=200, deadline=None)
@given(z=st.lists(_FORCE, min_size=6, max_size=6), fx=st.lists(_FORCE, min_size=6, max_size=6),
       swing=st.lists(st.floats(-0.4, 0.4), min_size=6, max_size=6),
       ax=st.floats(-10, 10), az=st.floats(0, 30))
def test_the_corrected_loads_close_both_balances(z, fx, swing, ax, az):
    """Whatever eq. (19) and eq. (16) say, the corrected loads sum to ``m f_z`` and the hub forces
    they imply, ``F_x,i - r_i`` with ``r_i = (F_z,i - F_z,arm,i) / k_i``, sum to ``m f_x``: the two
    balances the correction is built to close, to rounding."""
    theta = _thetas(swing)
    out = forces.force_balance_loads(RVAS, z, theta, fx, ax, az)
    m = RVAS.m_total
    scale = m * 30 + 6 * 5e3
    assert np.sum(out) == pytest.approx(m * az, abs=1e-9 * scale)
    r = (out - np.asarray(z)) / _k(theta)
    assert np.sum(np.asarray(fx) - r) == pytest.approx(m * ax, abs=1e-9 * scale)


@settings(max_examples=200, deadline=None)
@given(loads=st.lists(st.floats(0, 5e3), min_size=6, max_size=6), fx=st.lists(_FORCE, min_size=6, max_size=6),
       swing=st.lists(st.floats(-0.4, 0.4), min_size=6, max_size=6), r=st.floats(-2e3, 2e3))
def test_an_equal_resistance_on_every_hub_is_recovered_exactly(loads, fx, swing, r):
    """Eq. (19) fed the tires' ``F_x`` where every hub is also pushed back by the same ``r`` (a soil
    resisting each wheel alike) reads ``F_z - k_i r``; the accelerometer sees the true sums. The
    correction gives back the true loads, to rounding. With ``r = 0`` it changes nothing."""
    theta = _thetas(swing)
    loads, fx = np.asarray(loads), np.asarray(fx)
    z_arm = loads - _k(theta) * r
    m = RVAS.m_total
    out = forces.force_balance_loads(RVAS, z_arm, theta, fx, (fx.sum() - 6 * r) / m, loads.sum() / m)
    np.testing.assert_allclose(out, loads, rtol=0, atol=1e-9 * (3e4 + 6 * abs(r) + np.abs(fx).sum()))


def test_the_batched_form_equals_one_vehicle_at_a_time():
    rng = np.random.default_rng(0)
    z, fx, sw = rng.normal(2000, 800, (7, 6)), rng.normal(0, 500, (7, 6)), rng.uniform(-0.3, 0.3, (7, 6))
    ax, az = rng.normal(0, 2, 7), rng.normal(9.8, 2, 7)
    batch = forces.force_balance_loads(RVAS, z, _thetas(sw), fx, ax, az)
    for i in range(7):
        np.testing.assert_array_equal(batch[i], forces.force_balance_loads(RVAS, z[i], _thetas(sw[i]), fx[i], ax[i], az[i]))


def _steady_drive(terrain: TerrainSpec, seconds=8.0, settle=4.0):
    """Per-wheel mean error of F_z over the last ``seconds - settle`` s, as a fraction of the static
    load, with and without the force balance, on a drive at half command on every wheel."""
    static = RVAS.static_wheel_loads()
    with World("rvas", terrain, seed=0, control_dt=0.02) as w:
        suite = SensorSuite("rvas", default_config(), seed=0)
        ests = {fb: Estimator("rvas", config=EstimatorConfig(force_balance=fb)) for fb in (False, True)}
        errs = {False: [], True: []}
        u = np.full(6, 0.5)
        for k in range(int(seconds / 0.02)):
            for tr in w.step_sampled(u, 2):
                reading = suite.sample(tr, u)
                for fb, est in ests.items():
                    e = est.update(reading)
                    if k * 0.02 >= settle:
                        errs[fb].append(e.vertical_force - tr.vertical_force)
    return {fb: np.mean(v, axis=0) / static for fb, v in errs.items()}


@pytest.mark.parametrize("grade", [0.0, 0.15])
def test_on_soft_soil_the_force_balance_takes_out_the_compaction_resistances_moment(grade):
    """Driving steadily on sandy loam (level, and up a 15% grade), each hub is pushed back by the
    soil's compaction resistance besides the tire's force, and eq. (19) reads that push's moment
    about the arm's pivot as load: it underestimates the front wheels (leading arms) and
    overestimates the others (trailing arms) by 7-18% of the static load (measured: -11% / +14% /
    +16% level). Closed by the accelerometer's two balances, every wheel's mean error is within 5%
    of its static load: what remains is the resistance's unequal shares (it grows with each wheel's
    load, ``R_c ~ W^((n+1)/n)``, where the correction shares it equally)."""
    kind = "slope" if grade else "flat"
    spec = TerrainSpec(kind, size=(60.0, 12.0), resolution=0.2, soil="sandy_loam",
                       **({"params": {"grade": grade}} if grade else {}))
    err = _steady_drive(spec)
    assert np.all(err[False][:2] < -0.05) and np.all(err[False][2:] > 0.05), f"eq. 19 alone: {np.round(err[False], 3)}"
    assert np.all(np.abs(err[True]) < 0.05), f"with the force balance: {np.round(err[True], 3)}"


def test_on_rigid_ground_the_force_balance_changes_the_mean_load_little():
    """Without a soil nothing but the tires pushes the hubs: the correction moves each wheel's mean
    error by less than 1% of its static load, and eq. (19)'s is already below 1% (measured 0.2-0.5%)."""
    err = _steady_drive(TerrainSpec("flat", size=(80.0, 12.0), resolution=1.0))
    assert np.all(np.abs(err[False]) < 0.01) and np.all(np.abs(err[True] - err[False]) < 0.01), err


@pytest.fixture(scope="module")
def climb_steps():
    """Two held-out episodes of RVAS-Climb-v0 (seeds 10,009 and 10,005, whose wheels leave the ground
    at the steps), 300 steps each under the heuristic: the estimates and the truths."""
    env = gym.make("RVAS-Climb-v0")
    try:
        ctrl = make_controller("friction_circle", env)
        out = []
        for seed in (10_009, 10_005):
            obs, info = env.reset(seed=seed)
            ctrl.reset()
            for _ in range(300):
                obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
                out.append((info["estimate"], info["truth"]))
                if term or trunc:
                    break
    finally:
        env.close()
    return out


def test_a_wheel_taken_off_the_ground_reads_no_slip(climb_steps):
    """Wherever the estimator takes a wheel to be off the ground its slip ratio, slip angle and
    lateral force are exactly 0 (the truth's convention), and wherever it takes it in contact its
    estimated load is at least a tenth of the static load (``contact_load``'s default)."""
    static = RVAS.static_wheel_loads()
    off_seen = 0
    for e, _ in climb_steps:
        c = np.asarray(e["contact"], bool)
        off_seen += int((~c).sum())
        for q in ("slip_ratio", "slip_angle", "lateral_force"):
            assert np.all(np.asarray(e[q])[~c] == 0.0), q
        assert np.all(np.asarray(e["vertical_force"])[c] >= 0.1 * static[c])
    assert off_seen > 0, "no wheel was taken off the ground: the test checks nothing"


def test_most_wheels_in_the_air_are_found(climb_steps):
    """Of the wheel-steps the simulator has in the air, the estimator finds more than half (measured
    61% over the ten held-out episodes: the arm drops and the load estimate with it, but the 100 Hz
    arm sensor misses short hops); and more than half of the wheels it takes off the ground are
    (measured 59%: the rest are mostly wheels striking a step's edge, whose load the arm balance
    cannot see because the edge's push points nearly through the arm's pivot)."""
    air = np.array([~np.asarray(t["contact"], bool) for _, t in climb_steps])
    est = np.array([~np.asarray(e["contact"], bool) for e, _ in climb_steps])
    assert air.sum() > 50, f"only {air.sum()} wheel-steps in the air: the episodes no longer test this"
    assert (est & air).sum() / air.sum() > 0.5, f"found {(est & air).sum()} of {air.sum()}"
    assert (est & air).sum() / est.sum() > 0.5, f"{(est & air).sum()} of the {est.sum()} taken off are in the air"


def test_contact_load_zero_keeps_every_wheel_in_contact():
    """``contact_load=0`` turns the test off: every wheel is in contact, even one whose load reads 0."""
    static = RVAS.static_wheel_loads()
    c, lam = forces.wheel_contact(np.zeros(6), static, 0.0, np.ones(6))
    assert c.all() and np.all(lam == 1.0)
    c, lam = forces.wheel_contact(np.array([0.0, 0.1, 0.3, 1.0, 5.0, 0.19]) * static, static, 0.2, np.ones(6))  # a 0.2 test
    np.testing.assert_array_equal(c, [False, False, True, True, True, False])
    np.testing.assert_array_equal(lam, [0, 0, 1, 1, 1, 0])


def test_the_batch_estimator_finds_the_same_contacts():
    """A BatchEstimator and an Estimator fed the same readings of a drive over 0.2 m steps, where
    wheels leave the ground, agree sample by sample on the contact flags and on the slip they zero
    (tests/test_batch_estimator.py compares every field, on drives that stay on the ground)."""
    from rvas_gym.estimation.batch import BatchReading
    spec = TerrainSpec("steps", size=(40.0, 8.0), resolution=0.05,
                       params={"step_height": 0.2, "spacing": 3.0, "first_step_x": 3.0, "mu": 0.6})
    readings = []
    with World("rvas", spec, seed=1, control_dt=0.02) as w:
        suite = SensorSuite("rvas", default_config(), seed=1)
        for _ in range(200):
            for tr in w.step_sampled(np.ones(6), 2):
                readings.append(suite.sample(tr, np.ones(6)))
    batch, single = BatchEstimator(1, "rvas"), Estimator("rvas")
    flags = 0
    for r in readings:
        out, e = batch.update(BatchReading.stack([r])), single.update(r)
        np.testing.assert_array_equal(out.contact[0], e.contact)
        np.testing.assert_allclose(out.slip_ratio[0], e.slip_ratio, rtol=1e-9, atol=1e-9)
        flags += int((~e.contact).sum())
    assert flags > 0, "no wheel left the ground on the steps: the test checks nothing"
