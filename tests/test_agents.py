"""Controllers: the friction-circle heuristic against equal torque where distribution matters, and
the rule that none of them reads the ground truth unless asked."""

import gymnasium as gym
import numpy as np
import pytest

import rvas_gym  # noqa: F401
from rvas_gym.controllers import make_controller
from rvas_gym.control import allocate, allocation_matrix
from rvas_gym.evaluate import run_episode
from rvas_gym.vehicle import RVAS

SPLIT = {"kind": "split_mu", "size": (210.0, 40.0), "params": {"mu_left": 0.8, "mu_right": 0.2}}
LOW_MU = {"kind": "flat", "size": (60.0, 40.0), "params": {"mu": 0.3}}


def test_allocation_meets_both_targets_at_minimum_workload():
    fz = RVAS.static_wheel_loads()
    mu = np.full(6, 0.8)
    f, constrained = allocate(RVAS, 3000.0, 500.0, mu, fz, np.zeros(6))
    assert not constrained
    np.testing.assert_allclose(allocation_matrix(RVAS) @ f, [3000.0, 500.0], rtol=1e-9)
    # the weighted minimum-norm property: the gradient of the workload lies in the row space of A
    grad = f / (mu * fz) ** 2
    A = allocation_matrix(RVAS)
    coef, *_ = np.linalg.lstsq(A.T, grad, rcond=None)
    np.testing.assert_allclose(A.T @ coef, grad, rtol=1e-6, atol=1e-12)


def test_allocation_respects_the_friction_circle_when_a_bound_binds():
    fz = RVAS.static_wheel_loads()
    mu = np.array([0.8, 0.2] * 3)  # right wheels on ice
    f, constrained = allocate(RVAS, 6000.0, 0.0, mu, fz, np.zeros(6))
    assert constrained
    assert np.all(np.abs(f) <= mu * fz + 1e-6)
    # the icy side is held at its friction circle; the grippy side pushes harder, as far as the yaw
    # moment target lets it: more total force than six wheels each held to the icy side's grip
    np.testing.assert_allclose(f[1::2], (mu * fz)[1::2], rtol=1e-6)
    assert f.sum() > 6 * (0.2 * fz).mean() * 1.3


def _compare(env_id, terrain, steps=400, seeds=(10_000, 10_001)):
    env = gym.make(env_id, terrain=terrain)
    out = {}
    try:
        for name in ("friction_circle", "equal_torque"):
            ctrl = make_controller(name, env)
            runs = [run_episode(env, ctrl, s, max_steps=steps) for s in seeds]
            out[name] = {k: float(np.mean([r[k] for r in runs])) for k in ("return", "yaw_rmse", "mean_abs_slip")}
    finally:
        env.close()
    return out


def test_heuristic_beats_equal_torque_on_split_mu_straight_line():
    """Left wheels on mu 0.8, right on 0.2, straight-line speed commands: distributing the force by
    each wheel's estimated load must hold the heading at least 10% better, slip at least 10% less,
    and earn more return than equal torque."""
    r = _compare("RVAS-Traction-v0", SPLIT)
    fc, et = r["friction_circle"], r["equal_torque"]
    assert fc["yaw_rmse"] < 0.9 * et["yaw_rmse"], r
    assert fc["mean_abs_slip"] < 0.9 * et["mean_abs_slip"], r
    assert fc["return"] > et["return"], r


def test_heuristic_beats_equal_torque_turning_on_low_mu():
    """Turning on mu 0.3: at least 5% more return than equal torque, with less wheel slip."""
    r = _compare("RVAS-SkidSteer-v0", LOW_MU)
    assert r["friction_circle"]["return"] > 1.05 * r["equal_torque"]["return"], r
    assert r["friction_circle"]["mean_abs_slip"] < r["equal_torque"]["mean_abs_slip"], r


@pytest.mark.parametrize("name", ["friction_circle", "equal_torque", "slip_pi"])
def test_controllers_never_read_the_truth_unless_oracle(name):
    env = gym.make("RVAS-v0", terrain={"kind": "flat", "size": (60.0, 20.0)})
    try:
        ctrl = make_controller(name, env)
        obs, info = env.reset(seed=0)
        for _ in range(20):
            blind = {k: v for k, v in info.items() if k != "truth"}
            a = ctrl.act(obs, blind)
            assert a.shape == (6,) and np.all(np.abs(a) <= 1)
            obs, _, _, _, info = env.step(a)
        oracle = make_controller(name, env, oracle=True)
        with pytest.raises(KeyError):
            oracle.act(obs, {k: v for k, v in info.items() if k != "truth"})
        assert oracle.act(obs, info).shape == (6,)
    finally:
        env.close()


def test_unknown_controller_and_bad_modes():
    env = gym.make("RVAS-v0", terrain={"kind": "flat", "size": (60.0, 20.0)}, obs_mode="raw_sensors")
    try:
        with pytest.raises(ValueError, match="unknown controller"):
            make_controller("magic", env)
        with pytest.raises(ValueError, match="obs_mode"):
            make_controller("friction_circle", env)
    finally:
        env.close()
