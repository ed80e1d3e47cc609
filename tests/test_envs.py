"""The Gymnasium environments: API conformance, determinism, vectorisation, rendering, bad input."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rvas_gym  # noqa: F401

IDS = ["RVAS-v0", "RVAS-Traction-v0", "RVAS-SkidSteer-v0", "RVAS-Climb-v0", "RVAS-SoftSoil-v0"]
SMALL = {"kind": "rough", "size": (40.0, 12.0), "resolution": 0.2, "params": {"amplitude": 0.03}}


def _check_both(env):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


@pytest.mark.parametrize("env_id", IDS)
def test_registered_ids_pass_the_checkers(env_id):
    env = gym.make(env_id)
    try:
        _check_both(env)
        assert env.unwrapped.dt == pytest.approx(0.02)
        assert env.spec.max_episode_steps in (1000, 750)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("obs_mode", ["estimated", "ground_truth", "raw_sensors"])
@pytest.mark.parametrize("action_mode", ["torque", "residual"])
def test_every_mode_passes_the_checkers(env_id, obs_mode, action_mode):
    env = gym.make(env_id, terrain=SMALL, obs_mode=obs_mode, action_mode=action_mode)
    try:
        _check_both(env)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_privileged_dict_observation(env_id):
    env = gym.make(env_id, terrain=SMALL, privileged=True)
    try:
        _check_both(env)
        obs, _ = env.reset(seed=0)
        assert set(obs) == {"policy", "critic"} and obs["critic"].shape == (63,)
    finally:
        env.close()


def _rollout(env, seed, steps=200):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(1)
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(rng.uniform(-0.5, 1.0, 6).astype(np.float32))
        out.append(obs)
    return np.array(out)


def test_same_seed_identical_observations_for_200_steps():
    a = gym.make("RVAS-v0", terrain=SMALL)
    b = gym.make("RVAS-v0", terrain=SMALL)
    try:
        np.testing.assert_array_equal(_rollout(a, 7), _rollout(b, 7))
        assert not np.array_equal(_rollout(a, 7, 20), _rollout(a, 8, 20))
    finally:
        a.close(), b.close()


def test_reset_seed_then_reset_follows_gymnasium_semantics():
    """reset(seed=s) then reset() starts a new episode from the seeded stream: two envs doing the
    same see the same second episode, and it differs from the first."""
    a = gym.make("RVAS-v0")
    b = gym.make("RVAS-v0")
    try:
        o1, _ = a.reset(seed=3)
        o2, _ = a.reset()
        p1, _ = b.reset(seed=3)
        p2, _ = b.reset()
        np.testing.assert_array_equal(o1, p1)
        np.testing.assert_array_equal(o2, p2)
        assert a.unwrapped.schedule == b.unwrapped.schedule
    finally:
        a.close(), b.close()


def test_async_vector_env_and_sb3_subproc():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = gym.make_vec("RVAS-v0", num_envs=2, vectorization_mode="async", terrain=SMALL)
    try:
        obs, _ = venv.reset(seed=0)
        assert obs.shape == (2, 63)
        obs, r, term, trunc, _ = venv.step(np.zeros((2, 6), np.float32))
        assert r.shape == (2,)
    finally:
        venv.close()
    # SB3's subprocesses start fresh interpreters (forkserver): "rvas_gym:RVAS-v0" makes each
    # import the package, which registers the ids
    sb = make_vec_env("rvas_gym:RVAS-v0", n_envs=2, vec_env_cls=SubprocVecEnv, env_kwargs={"terrain": SMALL})
    try:
        obs = sb.reset()
        obs, r, done, info = sb.step(np.zeros((2, 6), np.float32))
        assert obs.shape == (2, 63) and r.shape == (2,)
    finally:
        sb.close()


def test_rgb_array_frames_have_the_documented_shape():
    env = gym.make("RVAS-v0", terrain=SMALL, render_mode="rgb_array", render_size=(160, 120))
    try:
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    finally:
        env.close()


def test_bad_input():
    with pytest.raises(TypeError, match="valid"):
        gym.make("RVAS-v0", turbo=True)
    with pytest.raises(ValueError, match="obs_mode"):
        gym.make("RVAS-v0", obs_mode="pixels")
    with pytest.raises(ValueError, match="multiple"):
        gym.make("RVAS-v0", terrain=SMALL, control_hz=30.0)
    env = gym.make("RVAS-v0", terrain=SMALL).unwrapped  # the env itself, without Gymnasium's wrappers
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(6, np.float32))
    env.reset(seed=0)
    env.step(np.zeros(6, np.float32))
    with pytest.raises(ValueError, match="step 1"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0], np.float32))
    _, _, _, _, info = env.step(np.full(6, 3.0, np.float32))
    assert info["clipped_actions"] == 6
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(6, np.float32))


def test_domain_randomisation_is_seeded_and_changes_the_vehicle():
    env = gym.make("RVAS-v0", terrain=SMALL, domain_randomization=True)
    try:
        env.reset(seed=1)
        m1 = env.unwrapped.world.params.m_s
        env.reset(seed=2)
        m2 = env.unwrapped.world.params.m_s
        env.reset(seed=1)
        assert env.unwrapped.world.params.m_s == m1 != m2
        assert 0.9 * 833.4 <= m1 <= 1.1 * 833.4
    finally:
        env.close()
    with pytest.raises(ValueError, match="domain_randomization"):
        gym.make("RVAS-v0", terrain=SMALL, domain_randomization={"gravity": (0.9, 1.1)})


def test_friction_estimate_in_the_observation_finds_the_icy_side():
    """Full torque on split friction: the right wheels (mu 0.2) slip, and the online estimate the
    policy observes for them falls near 0.2, well below the left wheels' (mu 0.8; some of those
    slip too at full torque, and their estimated utilisation reads lower than 0.8)."""
    from rvas_gym.envs.observations import decode

    env = gym.make("RVAS-Traction-v0", terrain={"kind": "split_mu", "size": (210.0, 40.0),
                                                "params": {"mu_left": 0.8, "mu_right": 0.2}})
    try:
        obs, _ = env.reset(seed=0)
        for _ in range(50):
            obs, *_ = env.step(np.ones(6, np.float32))
        mu = decode(obs, env.unwrapped.params)["friction_estimate"]
        assert np.all(mu[1::2] < 0.35), mu
        assert mu[0::2].min() > mu[1::2].max() + 0.2, mu
    finally:
        env.close()


def test_randomised_truth_stays_in_the_simulator():
    """With randomisation on, the estimator and the heuristic know the nominal vehicle (what a
    real vehicle's designer knows), while the simulated one differs."""
    from rvas_gym.vehicle import RVAS

    env = gym.make("RVAS-v0", terrain=SMALL, domain_randomization=True, action_mode="residual")
    try:
        for seed in (1, 2, 3):
            env.reset(seed=seed)
            u = env.unwrapped
            assert u.estimator.params == RVAS and u.params == RVAS
            assert u.estimator.sensors == u.sensor_config  # tuned to the nominal sensors ...
            assert u.sensors.config.noise_scale != u.sensor_config.noise_scale  # ... not the drawn noise
            assert u.heuristic.params == RVAS
            assert u.world.params.m_s != RVAS.m_s and u.world.params.motor != RVAS.motor
    finally:
        env.close()


def test_randomised_reset_starts_at_rest_with_a_converged_attitude():
    """After a randomised reset the vehicle stands (truth acceleration ~0, not the 0.7-11 m/s^2 a
    settle that skipped the reference velocity gave) and the first pitch estimate is within the
    IMU's bias-limited accuracy of the truth (the settle had left it 0.8 rad off)."""
    env = gym.make("RVAS-v0", terrain=SMALL, domain_randomization=True)
    try:
        for seed in range(5):
            _, info = env.reset(seed=seed)
            assert np.linalg.norm(info["truth"]["acceleration"]) < 0.05
            assert abs(info["estimate"]["rpy"][1] - info["truth"]["rpy"][1]) < 0.02
    finally:
        env.close()
