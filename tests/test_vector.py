"""The vector environment: N vehicles in one PyBullet client, each the single env of its seed;
Gymnasium's vector semantics; bad input; SB3 on it."""

import math

import gymnasium as gym
import numpy as np
import pytest

from conftest import reward_alone
import rvas_gym  # noqa: F401
from rvas_gym import ENV_IDS
from rvas_gym.envs import RVASVectorEnv

SMALL = {"kind": "rough", "size": (60.0, 16.0), "resolution": 0.2, "params": {"amplitude": 0.05}}


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_make_vec_gives_the_vector_env_for_every_id(env_id):
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", terrain=SMALL)
    try:
        assert isinstance(venv.unwrapped, RVASVectorEnv) and venv.num_envs == 2
        assert venv.single_observation_space.shape == (63,) and venv.observation_space.shape == (2, 63)
        assert venv.unwrapped.max_episode_steps == gym.spec(env_id).max_episode_steps
        obs, info = venv.reset(seed=0)
        assert obs.shape == (2, 63) and venv.observation_space.contains(obs)
        obs, r, term, trunc, info = venv.step(np.zeros((2, 6), np.float32))
        assert r.shape == term.shape == trunc.shape == (2,)
        assert info["reward_speed"].shape == (2,) and info["_reward_speed"].all()
    finally:
        venv.close()


def test_each_sub_environment_is_the_single_env_of_its_seed():
    """Sub-environment i reset with seed s + i follows gym.make(id) reset with s + i: the same first
    observation, and positions, rewards and observations (the vector env's batched estimator
    against the single env's) equal to rounding over 200 random-action steps (Bullet
    solves each vehicle as its own island; what differs is rounding in its batched solver, 3e-14 m
    after 300 steps when measured; 1e-9 m bounds that with margin, while a real difference, a
    substep's motion, is 1e-3 m)."""
    n, seed = 3, 50
    venv = gym.make_vec("RVAS-v0", num_envs=n, vectorization_mode="vector_entry_point", terrain=SMALL)
    singles = [gym.make("RVAS-v0", terrain=SMALL) for _ in range(n)]
    try:
        obs, _ = venv.reset(seed=seed)
        for i, s in enumerate(singles):
            np.testing.assert_array_equal(obs[i], s.reset(seed=seed + i)[0])
        rng = np.random.default_rng(0)
        for _ in range(200):
            a = rng.uniform(-1, 1, (n, 6)).astype(np.float32)
            obs, rewards, _, _, info = venv.step(a)
            for i, s in enumerate(singles):
                o, r, _, _, si = s.step(a[i])
                np.testing.assert_allclose(info["truth"]["position"][i], si["truth"]["position"], rtol=0, atol=1e-9)
                assert rewards[i] == pytest.approx(r, abs=1e-9)
                # the batched estimator agrees with the single one to rounding: the scaled float32
                # observation to a few float32 steps (obs are of order 1, clipped at 10)
                np.testing.assert_allclose(obs[i], o, rtol=0, atol=1e-5)
    finally:
        venv.close()
        for s in singles:
            s.close()


def test_same_step_autoreset_hands_back_the_final_observation():
    venv = RVASVectorEnv(num_envs=2, max_episode_steps=5, terrain=SMALL)
    try:
        venv.reset(seed=1)
        for k in range(5):
            obs, _, term, trunc, info = venv.step(np.zeros((2, 6), np.float32))
        assert trunc.all() and not term.any() and info["_final_obs"].all()
        assert all(e.steps == 0 for e in venv.envs)  # already reset: obs is the new episode's first
        assert not np.array_equal(info["final_obs"][0], obs[0])
        assert info["final_info"]["step"].tolist() == [5, 5]
        _, _, _, trunc, info = venv.step(np.zeros((2, 6), np.float32))
        assert not trunc.any() and "final_obs" not in info
    finally:
        venv.close()


def test_reset_mask_resets_only_the_masked_sub_environments():
    venv = RVASVectorEnv(num_envs=3, terrain=SMALL)
    try:
        venv.reset(seed=2)
        for _ in range(10):
            venv.step(np.full((3, 6), 0.5, np.float32))
        before = [e.world.truth().position.copy() for e in venv.envs]
        venv.reset(seed=[None, 7, None], options={"reset_mask": np.array([False, True, False])})
        assert [e.steps for e in venv.envs] == [10, 0, 10]
        after = [e.world.truth().position for e in venv.envs]
        np.testing.assert_array_equal(after[0], before[0])
        np.testing.assert_array_equal(after[2], before[2])
        assert not np.allclose(after[1], before[1])
    finally:
        venv.close()


def test_bad_actions_name_the_sub_environment_and_move_nothing():
    venv = RVASVectorEnv(num_envs=3, terrain=SMALL)
    try:
        venv.reset(seed=3)
        venv.step(np.full((3, 6), 0.5, np.float32))
        before = [(e.steps, e.world.truth().position.copy(), e.world.time) for e in venv.envs]
        a = np.full((3, 6), 0.5, np.float32)
        a[1, 4] = np.nan
        with pytest.raises(ValueError, match="sub-environment 1"):
            venv.step(a)
        with pytest.raises(ValueError, match=r"shape \(3, 6\)"):
            venv.step(np.zeros((2, 6), np.float32))
        for e, (steps, pos, t) in zip(venv.envs, before):
            assert e.steps == steps and e.world.time == t
            np.testing.assert_array_equal(e.world.truth().position, pos)
    finally:
        venv.close()
    with pytest.raises(ValueError, match="num_envs"):
        RVASVectorEnv(num_envs=17)
    with pytest.raises(ValueError, match="renders nothing"):
        RVASVectorEnv(num_envs=2, render_mode="rgb_array")
    with pytest.raises(TypeError, match="valid"):
        RVASVectorEnv(num_envs=2, turbo=True)


def test_sb3_trains_on_the_vector_env_and_sees_episode_ends():
    pytest.importorskip("stable_baselines3", reason="the SB3 adapter needs the train extra")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from rvas_gym.envs import SB3VecEnv

    torch.set_num_threads(1)
    venv = SB3VecEnv(RVASVectorEnv(num_envs=2, max_episode_steps=20, terrain=SMALL))
    try:
        obs = venv.reset()
        assert obs.shape == (2, 63)
        for k in range(20):
            venv.step_async(np.zeros((2, 6), np.float32))
            obs, rew, dones, infos = venv.step_wait()
        assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
        assert infos[0]["terminal_observation"].shape == (63,) and "reward_speed" in infos[0]
        model = PPO("MlpPolicy", VecMonitor(venv), n_steps=20, batch_size=40, n_epochs=1, device="cpu",
                    policy_kwargs={"net_arch": [16]})
        model.learn(80)
        assert model.num_timesteps >= 80 and len(model.ep_info_buffer) >= 2
    finally:
        venv.close()


@pytest.mark.parametrize("kwargs", [
    {"obs_mode": "raw_sensors"}, {"obs_mode": "ground_truth", "privileged": True}, {"action_mode": "residual"},
    {"vehicle": "prototype"}, {"domain_randomization": True}, {"sensor_noise": 0.0, "estimator": {"kalman_order": 5}},
    {"estimator": {"method": "ukf"}},
], ids=["raw", "privileged", "residual", "prototype", "randomised", "ideal-sensors", "ukf"])
def test_every_mode_runs_vectorised_as_its_single_env_does(kwargs):
    """In each observation, action, vehicle and randomisation mode, sub-environment 1 (seed s + 1)
    gives the single env's observations and rewards over 25 steps, to rounding."""
    terrain = SMALL if kwargs.get("vehicle") != "prototype" else None
    extra = {} if terrain is None else {"terrain": terrain}
    venv = RVASVectorEnv(num_envs=2, **extra, **kwargs)
    single = gym.make("RVAS-v0", **extra, **kwargs)
    try:
        obs, _ = venv.reset(seed=20)
        o1, _ = single.reset(seed=21)
        rng = np.random.default_rng(1)
        for _ in range(25):
            a = rng.uniform(-1, 1, (2, 6)).astype(np.float32)
            obs, rew, _, _, _ = venv.step(a)
            o1, r1, _, _, _ = single.step(a[1])
            assert venv.observation_space.contains(obs)
            if isinstance(o1, dict):
                for k in o1:
                    np.testing.assert_allclose(obs[k][1], o1[k], rtol=0, atol=1e-5, err_msg=k)
            else:
                np.testing.assert_allclose(obs[1], o1, rtol=0, atol=1e-5)
            assert rew[1] == pytest.approx(r1, abs=1e-9)
    finally:
        venv.close()
        single.close()


def test_bad_seeds_and_splits_are_refused_with_what_is_wrong():
    venv = RVASVectorEnv(num_envs=2, terrain=SMALL)
    try:
        for bad in ("a", 1.5, [1, 2, 3], [1, "x"], True):
            with pytest.raises(ValueError, match="seed must be an int, None, or a list of 2"):
                venv.reset(seed=bad)
    finally:
        venv.close()
    pytest.importorskip("stable_baselines3", reason="the SB3 adapters need the train extra")
    from rvas_gym.envs import make_sb3_vec_env

    with pytest.raises(ValueError, match="num_envs=5 must split evenly over num_processes=2"):
        make_sb3_vec_env("RVAS-v0", num_envs=5, num_processes=2)
    with pytest.raises(ValueError, match="num_processes must be an integer >= 1"):
        make_sb3_vec_env("RVAS-v0", num_envs=4, num_processes=0)


def test_more_envs_than_a_vector_env_holds_run_in_one_process_as_several_vector_envs():
    """18 sub-environments in one process are two vector envs of 9; sub-environment 17 (the second
    one's last), seeded s + 17, gives the single env's observations and rewards to rounding, its
    episode end is SB3's like the first one's, and attribute calls reach every sub-environment."""
    pytest.importorskip("stable_baselines3", reason="the SB3 adapters need the train extra")
    from rvas_gym.envs import SB3VecEnv, make_sb3_vec_env
    from rvas_gym.envs.sb3 import chunk_sizes

    assert chunk_sizes(16) == [16] and chunk_sizes(32) == [16, 16] and chunk_sizes(18) == [9, 9]
    assert chunk_sizes(33) == [11, 11, 11] and chunk_sizes(20) == [10, 10]
    venv = make_sb3_vec_env("RVAS-v0", num_envs=18, num_processes=1, terrain=SMALL, max_episode_steps=6)
    single = gym.make("RVAS-v0", terrain=SMALL, max_episode_steps=6)
    try:
        assert isinstance(venv, SB3VecEnv) and [v.num_envs for v in venv.venvs] == [9, 9]
        assert venv.num_envs == 18 and len(venv.get_attr("difficulty")) == 18
        venv.seed(30)
        obs = venv.reset()
        o1, _ = single.reset(seed=47)
        assert obs.shape == (18, 63)
        np.testing.assert_allclose(obs[17], o1, rtol=0, atol=1e-5)
        rng = np.random.default_rng(2)
        for k in range(6):
            a = rng.uniform(-1, 1, (18, 6)).astype(np.float32)
            venv.step_async(a)
            obs, rew, dones, infos = venv.step_wait()
            o1, r1, _, trunc, _ = single.step(a[17])
            assert rew.shape == dones.shape == (18,) and len(infos) == 18
            assert rew[17] == pytest.approx(r1, abs=1e-6)
            if k < 5:
                np.testing.assert_allclose(obs[17], o1, rtol=0, atol=1e-5)
        assert trunc and dones.all() and all(i["TimeLimit.truncated"] for i in (infos[0], infos[17]))
        np.testing.assert_allclose(infos[17]["terminal_observation"], o1, rtol=0, atol=1e-5)
    finally:
        venv.close()
        single.close()


# ---------------------------------------------------------------------- the batched laws
def _random_batch_truth(rng, n):
    """A BatchTruth of n vehicles with every field drawn at random (extremes included: exact zeros,
    huge values), the shapes of TruthState's fields with a leading axis."""
    from rvas_gym.state import TRUTH_FIELDS, BatchTruth

    width = {"time": (), "rpy": (3,), "velocity": (3,), "acceleration": (3,), "angular_velocity": (3,),
             "position": (3,), "orientation": (4,)}
    kw = {}
    for f in TRUTH_FIELDS:
        a = rng.normal(0.0, 3.0, (n,) + width.get(f, (6,)))
        a[rng.random(a.shape) < 0.1] = 0.0
        a[rng.random(a.shape) < 0.05] *= 1e6
        kw[f] = a
    kw["contact"] = kw["contact"] > 0
    return BatchTruth(**kw)


def test_batched_reward_is_each_vehicles_reward_alone():
    """compute_rewards over N vehicles (built-in terms once over the batch, a user's term per
    vehicle) gives every vehicle the reward and terms it gets in a batch of its own, with and
    without the non-negative clip, on every termination cause. Equal to rounding: NumPy's
    vectorised exp may differ from its scalar one in the last bit (1e-16 relative)."""
    from rvas_gym.envs import tasks
    from rvas_gym.vehicle import RVAS

    rng = np.random.default_rng(3)
    n = 24
    extra = {"lean": lambda s: -abs(float(s.truth.rpy[0]))}
    terms = tasks.reward_terms(extra)
    weights = tasks.reward_weights({"lean": 0.7}, extra)
    for only_positive in (True, False):
        truth = _random_batch_truth(rng, n)
        by = np.array([None, "rollover", "off_terrain"] * (n // 3), dtype=object)
        inputs = tasks.RewardInputs(truth, rng.normal(0, 2, (n, 2)), rng.uniform(-1, 1, (n, 6)),
                                    rng.uniform(-1, 1, (n, 6)), RVAS, 0.5, by)
        rewards, parts = tasks.compute_rewards(inputs, weights, terms, only_positive)
        assert rewards.shape == (n,) and set(parts) == set(terms)
        for i in range(n):
            r, p = reward_alone(inputs.row(i), weights, terms, only_positive)
            assert rewards[i] == pytest.approx(r, rel=1e-14, abs=1e-300)
            for k in terms:
                assert parts[k][i] == pytest.approx(p[k], rel=1e-14, abs=1e-300), k
        assert (parts["rollover"] == np.where(by == "rollover", -weights["rollover"], 0.0)).all()


def test_batched_state_observation_is_each_vehicles_observation_alone():
    """StateObservation.build over (N, ...) inputs returns the rows it builds for each vehicle alone,
    bit for bit (the same elementwise arithmetic), NaN and huge inputs included (clipped at 10)."""
    from rvas_gym.envs.observations import GroundTruthObservation
    from rvas_gym.vehicle import RVAS

    rng = np.random.default_rng(4)
    n = 10
    truth = _random_batch_truth(rng, n)
    truth.slip_ratio[0, 0] = np.nan
    ob = GroundTruthObservation(RVAS)
    cmd, prev = rng.normal(0, 1, (n, 2)), rng.uniform(-1, 1, (n, 6))
    rows = ob.build(truth, cmd, prev, truth.mu)
    assert rows.shape == (n, ob.size) and rows.dtype == np.float32 and np.isfinite(rows).all()
    for i in range(n):
        np.testing.assert_array_equal(rows[i], ob.build(truth.row(i), cmd[i], prev[i], truth.mu[i]))


def _friction_law(mu, slip, f_x, f_y, f_z, speed, dt, mu_nominal=0.8, tau=5.0, v_min=0.3):
    """:class:`~rvas_gym.estimation.friction.FrictionEstimator`'s documented law for one wheel, one step: a
    wheel slipping (``|slip| > 0.08``) faster than ``v_min`` reads its utilisation ``|F_xy| / F_z``
    (``F_z`` floored at 1 N), clipped to [0.05, nominal]; any other relaxes toward the nominal
    value with time constant ``tau``, ``mu + (dt / tau)(nominal - mu)``."""
    if abs(slip) > 0.08 and speed > v_min:
        return min(max(math.hypot(f_x, f_y) / max(f_z, 1.0), 0.05), mu_nominal)
    return mu + (dt / tau) * (mu_nominal - mu)


def test_batched_friction_estimate_is_each_vehicles_alone():
    """``FrictionEstimator.advance`` on ``(N, 6)`` arrays, from estimates spread away from the
    nominal 0.8, with wheel speeds on both sides of ``v_min``: each vehicle's row is what its own
    estimator's ``update`` gives, and both are the documented law computed wheel by wheel
    (:func:`_friction_law`); the steps exercise both the relaxation and the slipping reading."""
    from rvas_gym.estimation.friction import FrictionEstimator

    rng = np.random.default_rng(5)
    n, dt = 7, 0.02
    alone = [FrictionEstimator(dt) for _ in range(n)]
    law = FrictionEstimator(dt)
    mu = rng.uniform(0.05, 0.8, (n, 6))
    for i, f in enumerate(alone):
        f.mu = mu[i].copy()
    ref = mu.copy()
    relaxed = read = gated = 0
    for _ in range(60):
        slip = rng.normal(0, 0.08, (n, 6))
        fx, fy = rng.normal(0, 1, (2, n, 6))
        fz = rng.uniform(-10.0, 800.0, (n, 6))
        speed = rng.uniform(0.0, 1.0, (n, 6))
        mu = law.advance(mu, slip, fx * 500, fy * 300, fz, speed)
        for i, f in enumerate(alone):
            f.update(slip[i], fx[i] * 500, fy[i] * 300, fz[i], speed[i])
            np.testing.assert_array_equal(mu[i], f.mu)
        for i in range(n):
            for j in range(6):
                slipping = abs(slip[i, j]) > 0.08
                read += slipping and speed[i, j] > 0.3
                gated += slipping and speed[i, j] <= 0.3
                relaxed += not (slipping and speed[i, j] > 0.3)
                ref[i, j] = _friction_law(ref[i, j], slip[i, j], fx[i, j] * 500, fy[i, j] * 300, fz[i, j],
                                          speed[i, j], dt)
        np.testing.assert_allclose(mu, ref, rtol=1e-12, atol=0)
    assert read > 200 and relaxed > 1000 and gated > 100  # both branches; slip below v_min relaxes
    assert np.any(np.abs(ref - 0.8) > 0.1)  # estimates still away from nominal, where relaxing moves them


def test_subprocess_env_method_reaches_every_sub_environment_and_raises_their_errors():
    """SubprocSB3VecEnv.env_method calls the method in the worker that holds each sub-environment
    (index order kept); an exception there is raised in the parent, and the pipes stay in step (the
    next call and a step still work)."""
    from rvas_gym.envs import make_sb3_vec_env

    v = make_sb3_vec_env("RVAS-Traction-v0", num_envs=2, num_processes=2, max_episode_steps=20)
    try:
        assert v.env_method("set_difficulty", 0.25) == [None, None]
        assert v.env_method("__getattribute__", "difficulty") == [0.25, 0.25]
        v.env_method("set_difficulty", 0.75, indices=[1])
        assert v.env_method("__getattribute__", "difficulty") == [0.25, 0.75]
        with pytest.raises(ValueError, match="difficulty"):
            v.env_method("set_difficulty", 3.0)
        assert v.env_method("__getattribute__", "difficulty") == [0.25, 0.75]
        v.seed(0)
        v.reset()
        obs, rew, done, info = v.step(np.zeros((2, 6), np.float32))
        assert obs.shape[0] == 2 and np.all(np.isfinite(rew))
    finally:
        v.close()


def test_soft_soil_runs_vectorised_as_its_single_env_does_ruts_included():
    """RVAS-SoftSoil-v0 in the vector env (its worlds settled alone, then restored into the shared
    client, ruts and sinkage with them) follows the single env of the same seed: positions to 1e-9 m
    and sinkage to 1e-12 m over 150 steps of forward torques (the rounding bound of the test above),
    and its ruts are each world's own: after a reset they are those of a single env reset with the
    same seed (what settling on its wheels pressed), the drive's gone."""
    n, seed = 2, 10_000
    venv = gym.make_vec("RVAS-SoftSoil-v0", num_envs=n, vectorization_mode="vector_entry_point")
    singles = [gym.make("RVAS-SoftSoil-v0") for _ in range(n)]
    try:
        venv.reset(seed=seed)
        for i, s in enumerate(singles):
            s.reset(seed=seed + i)
        rng = np.random.default_rng(1)
        for _ in range(150):
            a = rng.uniform(0.0, 1.0, (n, 6)).astype(np.float32)
            _, _, _, _, info = venv.step(a)
            for i, s in enumerate(singles):
                _, _, _, _, si = s.step(a[i])
                np.testing.assert_allclose(info["truth"]["position"][i], si["truth"]["position"], rtol=0, atol=1e-9)
                np.testing.assert_allclose(info["truth"]["sinkage"][i], si["truth"]["sinkage"], rtol=0, atol=1e-12)
        worlds = venv.unwrapped.worlds
        assert all(max(w._rut) > 0.0 for w in worlds)  # the drive left ruts
        driven = [np.frombuffer(w._rut).copy() for w in worlds]
        venv.reset(seed=seed)
        for i, s in enumerate(singles):
            s.reset(seed=seed + i)
            fresh = np.frombuffer(s.unwrapped.world._rut)
            np.testing.assert_array_equal(np.frombuffer(venv.unwrapped.worlds[i]._rut), fresh)
            assert np.count_nonzero(fresh) < np.count_nonzero(driven[i])  # the drive's ruts are gone
    finally:
        venv.close()
        for s in singles:
            s.close()


@pytest.mark.parametrize("task", ["climb", "soft_soil"])
def test_sb3_trains_on_the_new_tasks_through_the_adapter(task):
    """The SB3 adapter over the vector env of each new task: PPO collects and updates, the episode
    ends reach its monitor, and the progress reward is in the infos."""
    pytest.importorskip("stable_baselines3", reason="the SB3 adapter needs the train extra")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from rvas_gym.envs import SB3VecEnv

    torch.set_num_threads(1)
    venv = SB3VecEnv(RVASVectorEnv(num_envs=2, max_episode_steps=20, task=task))
    try:
        model = PPO("MlpPolicy", VecMonitor(venv), n_steps=20, batch_size=40, n_epochs=1, device="cpu",
                    policy_kwargs={"net_arch": [16]})
        model.learn(80)
        assert model.num_timesteps >= 80 and len(model.ep_info_buffer) >= 2
        venv.step_async(np.zeros((2, 6), np.float32))
        _, _, _, infos = venv.step_wait()
        assert "reward_progress" in infos[0]
    finally:
        venv.close()
