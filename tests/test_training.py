"""rvas-train: a training smoke test (save, reload, identical deterministic actions), resume, and
the shipped hyperparameter files."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import rvas_gym  # noqa: F401
from rvas_gym import ENV_IDS

pytest.importorskip("stable_baselines3", reason="training needs stable-baselines3 (pip install 'rvas-gym[train]')")
pytest.importorskip("yaml", reason="training reads YAML hyperparameters (pip install 'rvas-gym[train]')")

from rvas_gym.experiments import training  # noqa: E402

from conftest import SMALL_ROUGH as SMALL  # noqa: E402
from conftest import TINY_PPO as TINY  # noqa: E402


def _tiny(tmp_path, **kw):
    hp = tmp_path / "ppo.yml"
    hp.write_text(TINY)
    args = dict(num_processes=1, eval_freq=128, eval_episodes=2, checkpoint_freq=128, hyperparams=hp,
                progress=False, out=tmp_path / "run", terrain=SMALL, max_episode_steps=40)
    args.update(kw)
    return training.train("RVAS-v0", "ppo", **args)


@pytest.mark.parametrize("algo", training.ALGOS)
@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_the_shipped_hyperparameters_load_for_every_id(algo, env_id):
    hp = training.load_hyperparams(algo, env_id)
    n_envs, n_timesteps, norm, pk, kwargs, ignored = training._split(hp, 2 if algo == "ppo" else 1)
    assert n_envs >= 1 and n_timesteps >= 10_000 and isinstance(pk, dict) and not ignored
    assert kwargs["policy"] == "MlpPolicy"


def test_a_trained_run_saves_what_evaluation_reloads(tmp_path):
    """A few hundred PPO steps leave model, normaliser, configuration, learning curve, the best model
    and checkpoints; the SB3 controller reloads model and normaliser and acts exactly as the model
    does on the normalised observation, deterministically, twice over."""
    import pickle

    from stable_baselines3 import PPO

    from rvas_gym.controllers.library import SB3PolicyController

    out = _tiny(tmp_path)
    for name in ("model.zip", "vecnormalize.pkl", "config.json", "learning_curve.json", "learning_curve.png",
                 "best/model.zip", "best/vecnormalize.pkl"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("rl_model_*_steps.zip"))
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["timesteps_done"] == 256 and cfg["versions"]["stable_baselines3"] and cfg["env_kwargs"]["terrain"]
    prov = cfg["provenance"]
    assert len(prov["code"]["source_sha256"]) == 64 and prov["seeds"]["model"] == 0 and prov["torch_threads"] >= 1
    assert cfg["reference"]["friction_circle"] == pytest.approx(
        training.heuristic_level("RVAS-v0", 2, terrain=SMALL, max_episode_steps=40), rel=1e-12)
    curve = json.loads((out / "learning_curve.json").read_text())
    assert [c["timesteps"] for c in curve] == [128, 256] and all(len(c["returns"]) == 2 for c in curve)

    env = gym.make("RVAS-v0", terrain=SMALL)
    try:
        obs, info = env.reset(seed=3)
        a = SB3PolicyController.for_env(env, path=out / "model.zip")
        b = SB3PolicyController.for_env(env, path=out / "model.zip")
        model = PPO.load(out / "model.zip", device="cpu")
        with open(out / "vecnormalize.pkl", "rb") as f:
            stats = pickle.load(f)
        for _ in range(5):
            ua, ub = a.act(obs, info), b.act(obs, info)
            ref, _ = model.predict(stats.normalize_obs(obs), deterministic=True)
            np.testing.assert_array_equal(ua, ub)
            np.testing.assert_array_equal(ua, ref)
            obs, _, _, _, info = env.step(ua)
    finally:
        env.close()


def test_more_envs_than_a_vector_env_holds_train_in_one_process(tmp_path):
    """17 sub-environments (one more than a vector env holds) train in one process: one rollout of
    17 x 32 steps, recorded as 17 envs in 1 process."""
    out = _tiny(tmp_path, num_envs=17, eval_freq=10_000, checkpoint_freq=10_000)
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["n_envs"] == 17 and cfg["num_processes"] == 1 and cfg["timesteps_done"] == 17 * 32


def test_a_resume_keeps_a_best_model_from_after_its_checkpoint(tmp_path):
    """A resume goes on from the last checkpoint and drops the curve's evaluations after it; best/
    may hold the model of such an evaluation, and a lower evaluation of the resumed run must not
    replace it (it did: the resumed run compared only with the curve it kept)."""
    out = _tiny(tmp_path)
    curve_path = out / "learning_curve.json"
    curve = json.loads(curve_path.read_text())
    best = out / "best" / "model.zip"
    # the kept evaluations low (every resumed one beats them), and one after the last checkpoint
    # (256), which best/ holds, better than any to come
    curve = [dict(c, mean_return=-1e9, best=False) for c in curve]
    curve.append(dict(curve[-1], timesteps=300, mean_return=1e9, best=True))
    curve_path.write_text(json.dumps(curve))
    before = best.read_bytes()
    _tiny(tmp_path, resume=True, total_timesteps=512)
    assert best.read_bytes() == before, "a resumed run's lower evaluation replaced the best model"
    kept = json.loads(curve_path.read_text())
    assert [c["timesteps"] for c in kept] == [128, 256, 384, 512] and not any(c.get("best") for c in kept[2:])


def test_resume_continues_the_step_counter_and_the_curve(tmp_path):
    # the first sitting names the default observation mode, the resume leaves it out: the same run
    out = _tiny(tmp_path, obs_mode="estimated")
    out2 = _tiny(tmp_path, resume=True, total_timesteps=512)
    assert out2 == out
    with pytest.raises(ValueError, match="has env_kwargs="):  # another mode is another run
        _tiny(tmp_path, resume=True, total_timesteps=640, obs_mode="ground_truth")
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["timesteps_done"] == 512
    curve = json.loads((out / "learning_curve.json").read_text())
    assert [c["timesteps"] for c in curve] == [128, 256, 384, 512]
    assert all(b["wall_s"] > a["wall_s"] for a, b in zip(curve, curve[1:]))  # wall time goes on, too
    # each sitting's code is kept: a resume under changed code does not erase what the first part ran on
    sittings = cfg["sittings"]
    assert [st["from_step"] for st in sittings] == [0, 256]
    assert all(st["provenance"]["code"]["source_sha256"] for st in sittings) and sittings[-1]["provenance"] == cfg["provenance"]


def test_bad_training_arguments_say_what_is_wrong(tmp_path):
    with pytest.raises(ValueError, match="algo must be one of"):
        training.train("RVAS-v0", "dqn", out=tmp_path / "x")
    with pytest.raises(ValueError, match="seed must be an integer"):
        training.train("RVAS-v0", seed=10, out=tmp_path / "x")
    with pytest.raises(ValueError, match="unknown env id"):
        training.train("RVAS-v9", out=tmp_path / "x")
    with pytest.raises(ValueError, match="holds no config.json"):
        training.train("RVAS-v0", out=tmp_path / "nothing", resume=True)
    assert not (tmp_path / "x").exists()


def test_rl_zoo_trains_from_the_shipped_hyperparameters_and_its_policy_loads(tmp_path):
    """`python -m rl_zoo3.train --conf-file rvas_gym/agents/hyperparams/ppo.yml` trains on RVAS-v0 (one PPO
    rollout of the file's 16 envs), and the SB3 controller loads what it saved, normaliser included
    (the zoo's <stem>/vecnormalize.pkl)."""
    import subprocess
    import sys

    pytest.importorskip("rl_zoo3", reason="rl_zoo3 is a dev dependency (pip install 'rvas-gym[dev]')")
    from rvas_gym.controllers.library import SB3PolicyController

    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "RVAS-v0", "--gym-packages", "rvas_gym",
           "--conf-file", str(training.HYPERPARAMS_DIR / "ppo.yml"), "-n", "2048", "--eval-freq", "-1",
           "--log-folder", str(tmp_path / "logs"), "--seed", "0"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    run = tmp_path / "logs" / "ppo" / "RVAS-v0_1"
    assert (run / "RVAS-v0.zip").is_file() and (run / "RVAS-v0" / "vecnormalize.pkl").is_file()
    env = gym.make("RVAS-v0")
    try:
        obs, info = env.reset(seed=1)
        ctrl = SB3PolicyController.for_env(env, path=run / "RVAS-v0.zip")
        assert ctrl.normalizer is not None and ctrl.act(obs, info).shape == (6,)
    finally:
        env.close()


def test_the_controller_refuses_an_env_of_another_mode_than_the_policys_training(tmp_path):
    """Estimated and ground-truth observations share a space: the run's config.json tells them apart."""
    from rvas_gym.controllers.library import SB3PolicyController

    out = _tiny(tmp_path, eval_freq=256, checkpoint_freq=256)
    for kwargs, what in (({"obs_mode": "ground_truth"}, "obs_mode"), ({"action_mode": "residual"}, "action_mode")):
        env = gym.make("RVAS-v0", terrain=SMALL, **kwargs)
        try:
            with pytest.raises(ValueError, match=f"trained with {what}="):
                SB3PolicyController.for_env(env, path=out / "best" / "model.zip")
        finally:
            env.close()


def test_a_residual_policy_is_bound_to_its_residual_scale(tmp_path):
    """A residual policy trained at ``residual_scale=0.6`` refuses an env at the default 0.3 (its
    corrections would act at half their size), ``rvas-evaluate`` builds its env at 0.6, and a torque
    policy is not bound to the scale it never reads."""
    from rvas_gym.controllers import controller_modes
    from rvas_gym.controllers.library import SB3PolicyController

    out = _tiny(tmp_path, eval_freq=256, checkpoint_freq=256, action_mode="residual", residual_scale=0.6)
    path = out / "best" / "model.zip"
    env = gym.make("RVAS-v0", terrain=SMALL, action_mode="residual")
    try:
        with pytest.raises(ValueError, match="trained with residual_scale=0.6, the env has residual_scale=0.3"):
            SB3PolicyController.for_env(env, path=path)
    finally:
        env.close()
    assert controller_modes(f"sb3:{path}", "RVAS-v0")["residual_scale"] == 0.6
    env = gym.make("RVAS-v0", terrain=SMALL, action_mode="residual", residual_scale=0.6)
    try:
        SB3PolicyController.for_env(env, path=path).check_modes(env)
    finally:
        env.close()
    (tmp_path / "t").mkdir()
    torque = _tiny(tmp_path / "t", eval_freq=256, checkpoint_freq=256)
    env = gym.make("RVAS-v0", terrain=SMALL, residual_scale=1.0)
    try:
        SB3PolicyController.for_env(env, path=torque / "best" / "model.zip").check_modes(env)
    finally:
        env.close()


SHIPPED_RETURNS = {"RVAS-Traction-v0": 473.6, "RVAS-SkidSteer-v0": 955.0, "RVAS-v0": 1073.9, "RVAS-SoftSoil-v0": 201.7}
"""Each shipped agent's mean return on two fixed held-out 400-step episodes (seeds 10,000 and
10,001) (``scripts/ship_agent.py`` prints it, to one decimal). Measured when shipped as 470.7,
956.4 and 1,074.2; re-recorded when the tire's lateral step took the hub's modal lateral mass
(``VehicleParams.lateral_hub_mass``) instead of ``m_total / 6``, which moved them by -0.24, +0.10
and +2.15 (to 470.5, 956.5, 1,076.3); and when the estimator took the force balance and the
wheels' contact (``EstimatorConfig.force_balance``, ``contact_load``), a change of the agents'
observations, which moved them by +3.08, -1.46 and -2.40. The soft-soil agent's, 201.7, was measured
when it was shipped."""


@pytest.mark.parametrize("env_id", sorted(SHIPPED_RETURNS))
def test_a_shipped_agent_loads_with_its_normaliser_and_keeps_its_return(env_id):
    """rvas_gym/agents/<id>/ppo loads by env id with its normaliser and training modes (in one call), refuses
    an env of another action mode, and on two fixed held-out 400-step episodes repeats the mean
    return measured when it was shipped, to the 0.05 of its one-decimal record. The deterministic
    policy on fixed seeds repeats its return exactly, and the closed loop is not chaotic: observations
    perturbed by a relative 1e-9 (far beyond the rounding differences of another machine's BLAS or
    thread count) move the mean return by less than 1e-6. So any change of the return is a change
    of the agent's closed loop (physics, sensors, estimator, heuristic, normaliser) and must be
    re-measured on purpose, not absorbed by a margin."""
    from rvas_gym.controllers import load_agent
    from rvas_gym.experiments.harness import run_episode

    by_id = load_agent(env_id)
    assert by_id.normalizer is not None and by_id.algo == "PPO"
    modes = by_id.env_kwargs
    env = gym.make(env_id, **modes)
    try:
        agent = load_agent(env)
        returns = [run_episode(env, agent, s, max_steps=400)["return"] for s in (10_000, 10_001)]
    finally:
        env.close()
    assert np.mean(returns) == pytest.approx(SHIPPED_RETURNS[env_id], abs=0.05), returns
    other = "torque" if modes.get("action_mode") == "residual" else "residual"
    wrong = gym.make(env_id, **{**modes, "action_mode": other})
    try:
        with pytest.raises(ValueError, match="trained with action_mode="):
            load_agent(wrong)
    finally:
        wrong.close()


def test_every_shipped_agent_has_its_regression_threshold():
    from rvas_gym.experiments.evaluate import shipped_agents

    assert sorted(e for e, _ in shipped_agents()) == sorted(SHIPPED_RETURNS)


def test_privileged_training_gives_an_asymmetric_critic_whose_actor_ignores_the_ground_truth(tmp_path):
    """rvas-train with privileged=True trains AsymmetricActorCriticPolicy: the controller reloads it
    (as PPO), the actor's action does not move when the ground-truth entry changes, the value does."""
    import torch as th

    from rvas_gym.controllers.library import SB3PolicyController
    from rvas_gym.policies import AsymmetricActorCriticPolicy

    out = _tiny(tmp_path, privileged=True)
    assert json.loads((out / "config.json").read_text())["policy_class"].endswith("AsymmetricActorCriticPolicy")
    env = gym.make("RVAS-v0", privileged=True, terrain=SMALL, max_episode_steps=40)
    try:
        ctrl = SB3PolicyController.for_env(env, path=out / "model.zip")
        assert ctrl.algo == "PPO" and isinstance(ctrl.model.policy, AsymmetricActorCriticPolicy)
        obs, info = env.reset(seed=3)
        pol = ctrl.model.policy
        o = {k: th.as_tensor(v[None]) for k, v in ctrl.normalize(obs).items()}
        shifted = {**o, "critic": o["critic"] + 10.0}
        with th.no_grad():
            assert th.equal(pol.get_distribution(o).distribution.mean, pol.get_distribution(shifted).distribution.mean)
            assert not th.equal(pol.predict_values(o), pol.predict_values(shifted))
        a = ctrl.act(obs, info)
        assert a.shape == (6,) and np.all(np.isfinite(a))
    finally:
        env.close()
    with pytest.raises(ValueError, match="Dict observation"):
        AsymmetricActorCriticPolicy(gym.spaces.Box(-1, 1, (3,)), gym.spaces.Box(-1, 1, (6,)), lambda _: 1e-3)


def test_the_terrain_curriculum_raises_the_difficulty_when_the_policy_reaches_its_target(tmp_path, monkeypatch):
    """With the heuristic's return at zero (reached by any policy: the running reward is never
    negative) and a decision every 64 steps, each decision raises the level by its step: 0, 0.5, 1
    and no further. Each decision compares the deterministic policy on the validation episodes at
    the current difficulty with the heuristic measured there (once per level; the full task's for
    the reference line), and the held-out evaluation's env goes back to the full task after it; the
    run records it, and a resume with another curriculum is refused."""
    from stable_baselines3.common import evaluation

    asked, ran = [], []

    def level(env_id, episodes, **kw):
        asked.append(kw.get("difficulty"))
        return 0.0

    real = evaluation.evaluate_policy

    def evaluate(model, env, **kw):
        ran.append(env.get_attr("difficulty")[0])  # before the reset: the level it was told
        return real(model, env, **kw)

    monkeypatch.setattr(training, "heuristic_level", level)
    monkeypatch.setattr(training, "CURRICULUM_CHECK", 64)
    monkeypatch.setattr(evaluation, "evaluate_policy", evaluate)
    out = _tiny(tmp_path, curriculum=True, curriculum_step=0.5, eval_freq=10_000)
    cur = json.loads((out / "curriculum.json").read_text())
    assert [h["level"] for h in cur["history"]] == [0.0, 0.5, 1.0] and cur["level"] == 1.0
    assert asked == [None, 0.0, 0.5] and cur["heuristic"] == {"0.0": 0.0, "0.5": 0.0}
    # the two decisions, then the run's final held-out evaluation: back on the full task
    assert ran == [0.0, 0.5, 1.0] and all(h["policy_return"] >= 0.0 for h in cur["history"][1:])
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["curriculum"] == {"start": 0.0, "step": 0.5}
    with pytest.raises(ValueError, match="has curriculum="):
        _tiny(tmp_path, resume=True, total_timesteps=512, curriculum=False)
    with pytest.raises(ValueError, match="curriculum_start must be"):
        _tiny(tmp_path, out=tmp_path / "b", curriculum=True, curriculum_step=0.0)


def test_the_terrain_curriculum_holds_its_level_while_the_policy_trails_the_heuristic(tmp_path, monkeypatch):
    """A policy more than the margin (1%) below the heuristic keeps the training at its starting
    difficulty: every decision evaluates and none raises the level; within the margin it passes."""
    from stable_baselines3.common import evaluation

    monkeypatch.setattr(training, "heuristic_level", lambda *a, **k: 100.0)
    monkeypatch.setattr(training, "CURRICULUM_CHECK", 64)
    for got, passes in ((98.9, False), (99.1, True)):
        monkeypatch.setattr(evaluation, "evaluate_policy", lambda model, env, n_eval_episodes, **kw:
                            ([got] * n_eval_episodes, [40] * n_eval_episodes))
        out = _tiny(tmp_path, out=tmp_path / f"r{got}", curriculum=True, curriculum_start=0.3,
                    curriculum_step=0.7, eval_freq=10_000)
        cur = json.loads((out / "curriculum.json").read_text())
        assert cur["heuristic"] == {"0.3": 100.0}
        assert [h["level"] for h in cur["history"]] == ([0.3, 1.0] if passes else [0.3]), got


def test_provenance_names_the_code_and_every_seed(tmp_path, monkeypatch):
    """config.json's provenance: the source hash changes with any source byte and only then; the
    seeds are the ones the run uses (sub-environment i of seed s first resets with 1000 s + i)."""
    import shutil

    import rvas_gym

    pkg = Path(rvas_gym.__file__).resolve().parent
    a = training.provenance(3, 4, 2, 1)
    assert a["seeds"] == {"model": 3, "training_envs_first_reset": [3000, 3003],
                          "evaluation_episodes": [training.VALIDATION_SEED_BASE, training.VALIDATION_SEED_BASE + 1]}
    assert training.provenance(5, 8, 3, 2)["code"] == a["code"], "the code's fingerprint depends on the seeds"
    if a["code"]["git_commit"] is not None:
        assert len(a["code"]["git_commit"]) == 40 and isinstance(a["code"]["git_dirty"], bool)
    copy = tmp_path / "rvas_gym"
    shutil.copytree(pkg, copy, ignore=shutil.ignore_patterns("__pycache__", "*.so", "agents"))
    shutil.copytree(pkg / "agents" / "hyperparams", copy / "agents" / "hyperparams")
    monkeypatch.setattr(rvas_gym, "__file__", str(copy / "__init__.py"))
    same = training.provenance(3, 4, 2, 1)["code"]
    assert same["source_sha256"] == a["code"]["source_sha256"] and same["git_commit"] is None
    (copy / "sim" / "kernel.py").write_text((copy / "sim" / "kernel.py").read_text() + "\n# one byte more\n")
    assert training.provenance(3, 4, 2, 1)["code"]["source_sha256"] != a["code"]["source_sha256"]


def test_a_residual_scale_names_its_run_folder_and_reaches_the_env(monkeypatch):
    """``--residual-scale`` goes to the env as ``residual_scale`` and into the default run folder's
    name, so the runs of a sweep over it do not overwrite each other."""
    assert training.default_out("RVAS-Climb-v0", "ppo", 1, {"action_mode": "residual", "residual_scale": 0.6}).name \
        == "ppo-estimated-residual-rs0.6-s1"
    assert training.default_out("RVAS-Climb-v0", "ppo", 1, {"action_mode": "residual"}).name == "ppo-estimated-residual-s1"
    seen = {}
    monkeypatch.setattr(training, "train", lambda *a, **kw: seen.update(kw))
    assert training.main(["--env", "RVAS-Climb-v0", "--action-mode", "residual", "--residual-scale", "0.6"]) == 0
    assert seen["residual_scale"] == 0.6 and seen["action_mode"] == "residual"
