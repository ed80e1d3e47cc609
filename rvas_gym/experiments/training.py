"""Train Stable-Baselines3 agents on the RVAS environments (``rvas-train``, ``python -m rvas_gym.experiments.training``).

::

    rvas-train --env RVAS-Traction-v0                       # PPO, rvas_gym/agents/hyperparams/ppo.yml
    rvas-train --env RVAS-Traction-v0 --action-mode residual --seed 1 --total-timesteps 300000
    rvas-train --env RVAS-v0 --algo sac --num-processes 1
    rvas-train --env RVAS-Traction-v0 --action-mode residual --privileged   # asymmetric critic
    rvas-train --env RVAS-Traction-v0 --action-mode residual --curriculum   # terrain curriculum
    rvas-train --out runs/mine --resume                     # go on from the run's last checkpoint

What a run does:

* **Environments**: ``num_envs`` sub-environments (the hyperparameters' ``n_envs``) as
  :class:`~rvas_gym.envs.RVASVectorEnv` vector envs, split over ``--num-processes`` worker
  processes (:func:`~rvas_gym.envs.make_sb3_vec_env`; default 2, one per core here; 1 keeps them
  in this process), each process's share in vector envs of at most 16 vehicles (32 envs in one
  process are two vector envs), wrapped in ``VecMonitor`` and, with ``normalize`` in the
  hyperparameters, ``VecNormalize``.
* **Privileged observations** (``--privileged``): the env observes ``Dict(policy, critic)`` and PPO
  trains :class:`rvas_gym.policies.AsymmetricActorCriticPolicy`: the actor sees the ``policy`` entry
  only, the value network the ground-truth ``critic`` vector too.
* **Terrain curriculum** (``--curriculum``): training starts on eased terrain (friction toward 0.8,
  grades and roughness scaled down: ``difficulty`` 0); every 10,000 steps the deterministic policy
  runs the validation episodes at the current difficulty, and once it scores within 1% of the
  heuristic's return on them, the difficulty rises by ``curriculum_step`` (0.2). ``curriculum.json``
  keeps the level, the heuristic's returns and the history; the evaluation that keeps the best
  model always runs the full task.
* **Torch threads**: ``torch.set_num_threads(max(1, cores - num_processes))``, printed: with
  torch's default thread count beside two environment workers PPO ran 5x slower on a 2-core
  machine (127 s against 24.6 s for 6,144 steps).
* **Held-out evaluation**: every ``--eval-freq`` steps the deterministic policy runs
  ``--eval-episodes`` episodes reset with the validation seeds ``VALIDATION_SEED_BASE + k`` (above
  the training seeds, apart from :data:`rvas_gym.experiments.seeds.EVAL_SEED_BASE`'s test suite, so that
  choosing the best model does not look at the test episodes); the best model is kept in
  ``best/`` with its normaliser. The curve (steps, wall seconds, mean return and its 95% CI) is
  written to ``learning_curve.json`` and plotted against steps and wall time in
  ``learning_curve.png``, with the friction-circle heuristic's return on the same episodes as a
  line (:func:`heuristic_level`, in ``config.json`` as ``reference``).
* **Checkpoints** every ``--checkpoint-freq`` steps in ``checkpoints/`` (model with its optimizer
  state, the normaliser's statistics; SAC's replay buffer), so that ``--resume`` goes on from
  the last one with the step counter, optimizer and normaliser restored.
* **Outputs** in ``--out`` (default ``runs/<env id>/<algo>-<obs mode>-<action mode>-s<seed>``):
  ``model.zip`` and ``vecnormalize.pkl`` (what ``rvas-evaluate --controllers sb3:OUT/model.zip``
  loads), ``config.json`` (the exact configuration, hyperparameters and package versions, the code's
  commit and hash and every seed (:func:`provenance`); ``sittings``: for a resumed run, each
  sitting's first step, versions and provenance, since a run resumed later may go on under other
  code), the run's throughput, and TensorBoard logs in ``tb/`` (``tensorboard --logdir OUT/tb``).

Hyperparameters live in ``rvas_gym/agents/hyperparams/<algo>.yml`` (package data, installed with
``rvas_gym``) in rl-baselines3-zoo's format, keyed by env id, so that ``python -m rl_zoo3.train
--algo ppo --env RVAS-v0 --gym-packages rvas_gym --conf-file rvas_gym/agents/hyperparams/ppo.yml``
trains from the same file (on the zoo's own vectorisation of single envs).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from rvas_gym.experiments.seeds import MAX_TRAINING_SEED, VALIDATION_SEED_BASE, first_training_seed

ALGOS = ("ppo", "sac")
HYPERPARAMS_DIR = Path(__file__).resolve().parent.parent / "agents" / "hyperparams"
"""The shipped hyperparameter files (``rvas_gym/agents/hyperparams/<algo>.yml``, package data)."""

_ENV_OPTIONS = ("obs_mode", "action_mode", "vehicle", "physics_hz", "privileged", "residual_scale")


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The hyperparameters of ``algo`` for ``env_id`` from an rl-baselines3-zoo YAML file
    (default ``rvas_gym/agents/hyperparams/<algo>.yml``): the env id's entry, else the file's ``default``
    entry; ``ValueError`` when there is neither."""
    import yaml

    algo = _check_algo(algo)
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"no hyperparameter file {path}")
    with open(path) as f:
        table = yaml.safe_load(f) or {}
    if env_id in table:
        return dict(table[env_id])
    if "default" in table:
        return dict(table["default"])
    raise ValueError(f"{path} has no entry for {env_id!r} (nor a 'default'); entries: {sorted(table)}")


def _check_algo(algo: str) -> str:
    a = str(algo).lower()
    if a not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    return a


def _policy_kwargs(spec) -> dict:
    """rl-zoo's ``policy_kwargs``: a dict, or a string such as ``"dict(net_arch=[64, 64],
    activation_fn=nn.Tanh)"`` evaluated with only ``dict`` and ``torch.nn`` in scope."""
    if spec is None:
        return {}
    if isinstance(spec, dict):
        return dict(spec)
    import torch.nn as nn

    try:
        value = eval(str(spec), {"__builtins__": {}}, {"dict": dict, "nn": nn})  # noqa: S307 - no builtins
    except Exception as e:  # noqa: BLE001 - say which entry is wrong
        raise ValueError(f"policy_kwargs {spec!r} does not evaluate: {e}") from None
    if not isinstance(value, dict):
        raise ValueError(f"policy_kwargs must evaluate to a dict, got {value!r}")
    return value


def _schedule(value):
    """rl-zoo's ``lin_<x>`` strings: a linear schedule from ``x`` to 0; numbers as they are."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress: progress * start
    return value


def _split(hp: dict, num_processes: int) -> tuple[int, int, Any, dict, dict, dict]:
    """``(n_envs, n_timesteps, normalize kwargs or None, policy_kwargs, algo kwargs, the rest)``."""
    hp = dict(hp)
    n_envs = int(hp.pop("n_envs", 16))
    n_timesteps = int(float(hp.pop("n_timesteps", 1e6)))
    norm = hp.pop("normalize", False)
    if isinstance(norm, str):
        norm = _policy_kwargs(norm)
    norm = {"norm_obs": True, "norm_reward": True} if norm is True else (dict(norm) if norm else None)
    pk = _policy_kwargs(hp.pop("policy_kwargs", None))
    policy = hp.pop("policy", "MlpPolicy")
    ignored = {k: hp.pop(k) for k in ("env_wrapper", "frame_stack", "callback", "vec_env_wrapper") if k in hp}
    for k in ("learning_rate", "clip_range"):
        if k in hp:
            hp[k] = _schedule(hp[k])
    if n_envs % num_processes:
        raise ValueError(f"n_envs={n_envs} must split evenly over num_processes={num_processes}")
    return n_envs, n_timesteps, norm, pk, dict(hp, policy=policy), ignored


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch
    from importlib.metadata import version

    import rvas_gym

    return {"rvas_gym": rvas_gym.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__, "pybullet": version("pybullet"),
            "numpy": np.__version__, "python": platform.python_version()}


SOURCE_SUFFIXES = (".py", ".c", ".h", ".urdf", ".yml")
"""The files whose bytes :func:`provenance`'s ``source_sha256`` covers (the package's code, model
and hyperparameters; not the shipped agents)."""


def provenance(seed: int, n_envs: int, eval_episodes: int, torch_threads: int) -> dict:
    """What a rerun needs besides the configuration, as ``config.json`` records it (``provenance``):

    - ``code``: the package's git commit and whether its checkout had uncommitted changes (``None``
      outside a git checkout, as in a wheel), and a SHA-256 over the package's source files
      (:data:`SOURCE_SUFFIXES`; it tells two installs apart where there is no git). A run repeats
      only on the same code: any change to the physics, the sensors or the estimator changes every
      observation after it.
    - ``seeds``: every random source and its seed. The model's (SB3's ``set_random_seed``: Python,
      NumPy and torch) is ``seed``. Training sub-environment ``i`` first resets with ``1000 seed + i``,
      which seeds its terrain, domain randomisation, sensor noise and command schedule; later
      episodes draw from the sub-environment's own generator. Evaluation episode ``k`` resets with
      ``VALIDATION_SEED_BASE + k``.
    - ``torch_threads``: torch's intra-op threads. Its reductions may sum in another order on another
      thread count, so a rerun that must repeat to the bit uses the same number.
    """
    import hashlib
    import subprocess

    import rvas_gym

    pkg = Path(rvas_gym.__file__).resolve().parent
    digest = hashlib.sha256()
    for f in sorted(pkg.rglob("*")):
        rel = f.relative_to(pkg)
        shipped_agent = rel.parts[0] == "agents" and rel.parts[:2] != ("agents", "hyperparams")
        if f.suffix in SOURCE_SUFFIXES and f.is_file() and "__pycache__" not in rel.parts and not shipped_agent:
            digest.update(rel.as_posix().encode() + b"\0" + f.read_bytes())
    commit = dirty = None
    try:
        r = subprocess.run(["git", "-C", str(pkg), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        if r.returncode == 0:
            commit = r.stdout.strip()
            d = subprocess.run(["git", "-C", str(pkg), "status", "--porcelain", "--untracked-files=no", "--", "."],
                               capture_output=True, text=True, timeout=10)
            dirty = bool(d.stdout.strip()) if d.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        pass
    return {"code": {"git_commit": commit, "git_dirty": dirty, "source_sha256": digest.hexdigest()},
            "seeds": {"model": seed, "training_envs_first_reset": [first_training_seed(seed), first_training_seed(seed) + n_envs - 1],
                      "evaluation_episodes": [VALIDATION_SEED_BASE, VALIDATION_SEED_BASE + eval_episodes - 1]},
            "torch_threads": torch_threads}


def _with_env_defaults(env_kwargs: dict) -> dict:
    """``env_kwargs`` with the env's default for each training option it leaves out
    (:data:`_ENV_OPTIONS`), as JSON stores them: what ``--resume`` compares."""
    from rvas_gym.envs.rvas_env import default_config_dict

    defaults = default_config_dict()
    full = {k: defaults.get(k) for k in _ENV_OPTIONS}
    full.update(env_kwargs)
    return json.loads(json.dumps(full, default=str))


def default_out(env_id: str, algo: str, seed: int, env_kwargs: dict) -> Path:
    obs = env_kwargs.get("obs_mode", "estimated")
    act = env_kwargs.get("action_mode", "torque")
    priv = "-privileged" if env_kwargs.get("privileged") else ""
    scale = f"-rs{env_kwargs['residual_scale']:g}" if env_kwargs.get("residual_scale") is not None else ""
    return Path("runs") / env_id / f"{algo}-{obs}-{act}{scale}{priv}-s{seed}"


def _latest_checkpoint(out: Path) -> tuple[Path, Path | None, int] | None:
    ck = out / "checkpoints"
    found = []
    for p in ck.glob("rl_model_*_steps.zip"):
        try:
            found.append((int(p.stem.split("_")[-2]), p))
        except ValueError:
            continue
    if not found:
        return None
    steps, model = max(found)
    norm = ck / f"rl_model_vecnormalize_{steps}_steps.pkl"
    return model, (norm if norm.is_file() else None), steps


def plot_learning_curve(curve: list[dict], path: Path, title: str, reference: dict[str, float] | None = None) -> None:
    """Mean held-out return (95% CI band) against environment steps and against wall time, with
    each ``reference`` level (a controller's return) as a horizontal line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not curve:
        return
    steps = np.array([c["timesteps"] for c in curve], float)
    wall = np.array([c["wall_s"] for c in curve], float) / 60.0
    mean = np.array([c["mean_return"] for c in curve], float)
    ci = np.array([c["ci95"] for c in curve], float)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, x, label in ((axes[0], steps, "environment steps"), (axes[1], wall, "wall time, min")):
        ax.plot(x, mean, "o-", ms=3, label="policy (held-out episodes)")
        ax.fill_between(x, mean - ci, mean + ci, alpha=0.25, label="95% CI")
        for name, level in (reference or {}).items():
            ax.axhline(level, ls="--", lw=1, color="k", alpha=0.6)
            ax.annotate(name, (x[0], level), fontsize=8, va="bottom")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("episode return")
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def heuristic_level(env_id: str, episodes: int, **env_kwargs) -> float:
    """The friction-circle heuristic's mean return on the validation episodes (seeds
    ``VALIDATION_SEED_BASE + k``, ``k < episodes``) of ``env_id``: the level a training curve is
    drawn against. It drives in torque mode on estimated observations, whatever modes the policy
    trains in; the terrain and episode length are the run's."""
    import gymnasium as gym

    from rvas_gym.controllers import make_controller
    from rvas_gym.experiments.harness import run_episode

    kw = {k: v for k, v in env_kwargs.items() if k not in ("action_mode", "obs_mode", "privileged")}
    env = gym.make(env_id, **kw)
    try:
        ctrl = make_controller("friction_circle", env)
        return float(np.mean([run_episode(env, ctrl, VALIDATION_SEED_BASE + k)["return"] for k in range(episodes)]))
    finally:
        env.close()


def _callbacks(out: Path, eval_env, eval_freq: int, eval_episodes: int, checkpoint_freq: int, num_envs: int,
               algo: str, curve: list, wall_offset: float, title: str, reference: dict,
               best_so_far: float = -math.inf):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize, sync_envs_normalization

    class HeldOutEval(BaseCallback):
        """Evaluate on the validation seeds every ``eval_freq`` steps; keep the best model."""

        def __init__(self):
            super().__init__()
            self.next_at = None
            self.t0 = time.perf_counter()
            # best/ may hold the model of an evaluation after the checkpoint a resume goes on from,
            # which the resumed curve no longer lists: only a better one replaces it
            self.best = max(max((c["mean_return"] for c in curve), default=-math.inf), best_so_far)

        def _on_training_start(self) -> None:
            self.next_at = (self.num_timesteps // eval_freq + 1) * eval_freq

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                self.next_at += eval_freq
                self.evaluate()
            return True

        def evaluate(self) -> None:
            if isinstance(self.model.get_env(), VecNormalize):
                sync_envs_normalization(self.model.get_env(), eval_env)
            eval_env.seed(VALIDATION_SEED_BASE)
            returns, lengths = evaluate_policy(self.model, eval_env, n_eval_episodes=eval_episodes,
                                               deterministic=True, return_episode_rewards=True)
            r = np.asarray(returns, float)
            ci = float(1.96 * r.std(ddof=1) / math.sqrt(len(r))) if len(r) > 1 else 0.0
            point = {"timesteps": int(self.num_timesteps), "wall_s": wall_offset + time.perf_counter() - self.t0,
                     "mean_return": float(r.mean()), "ci95": ci, "mean_length": float(np.mean(lengths)),
                     "returns": r.tolist()}
            curve.append(point)
            self.logger.record("eval/mean_return", point["mean_return"])
            self.logger.record("eval/mean_length", point["mean_length"])
            if point["mean_return"] > self.best:
                self.best = point["mean_return"]
                (out / "best").mkdir(exist_ok=True)
                self.model.save(out / "best" / "model.zip")
                if isinstance(self.model.get_env(), VecNormalize):
                    self.model.get_env().save(str(out / "best" / "vecnormalize.pkl"))
                point["best"] = True
            (out / "learning_curve.json").write_text(json.dumps(curve, indent=1))
            plot_learning_curve(curve, out / "learning_curve.png", title, reference)

    ckpt = CheckpointCallback(save_freq=max(checkpoint_freq // num_envs, 1), save_path=str(out / "checkpoints"),
                              name_prefix="rl_model", save_vecnormalize=True, save_replay_buffer=algo == "sac")
    return HeldOutEval(), ckpt


CURRICULUM_CHECK = 10_000
"""Environment steps between the terrain curriculum's decisions."""

CURRICULUM_MARGIN = 0.01
"""How far (a fraction of the heuristic's return) the policy may trail the heuristic at a level and
still pass it: a residual policy starts at the heuristic and stays within a few tenths of a percent
of it on the validation episodes (1,181.5 against 1,181.7 on eased traction at the first decision),
so a strict "reaches it" held the curriculum at level 0; legged_gym raises its levels at fractions
of the task's best too."""


def _curriculum_callback(out: Path, eval_env, eval_episodes: int, heuristic_at, start: float, step: float,
                         check: int | None = None):
    """The terrain curriculum (legged_gym's, on this package's terrains), raised as the policy
    succeeds: the training envs start at difficulty ``start``; every ``check`` steps the
    deterministic policy runs the validation episodes at the current difficulty, and once its mean
    return comes within :data:`CURRICULUM_MARGIN` (1%) of the friction-circle heuristic's on the
    same episodes (``heuristic_at(level)``, measured once per level) or passes it, the difficulty
    rises by ``step``, up to 1 (:func:`rvas_gym.envs.tasks.ease_terrain`).

    Both sides of the comparison run the same episodes the same way. A target taken from the full
    task, or from the training episodes' rewards (which exploration noise and other seeds lower by
    5-20% here), does not: on skid steering the eased terrain pays the heuristic less than the full
    task (2.315 against 2.322 per step; higher friction resists the turn), and such a curriculum
    never left level 0. The held-out evaluation that keeps the best model always runs the full task.
    The level, the heuristic's returns measured so far and the history are kept in
    ``curriculum.json`` (``--resume`` goes on from it)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize, sync_envs_normalization

    path = out / "curriculum.json"
    check = CURRICULUM_CHECK if check is None else int(check)

    class TerrainCurriculum(BaseCallback):
        def __init__(self):
            super().__init__()
            saved = json.loads(path.read_text()) if path.is_file() else None
            self.level = float(saved["level"]) if saved else float(start)
            self.history = saved["history"] if saved else []
            self.heuristic = dict(saved.get("heuristic", {})) if saved else {}  # str(level) -> return
            self.next_at = None

        def _save(self) -> None:
            path.write_text(json.dumps({"level": self.level, "step": step, "check": check,
                                        "heuristic": self.heuristic, "history": self.history}, indent=1))

        def _on_training_start(self) -> None:
            if not self.history:
                self.history.append({"timesteps": int(self.num_timesteps), "level": self.level})
            self.next_at = (self.num_timesteps // check + 1) * check
            self.training_env.env_method("set_difficulty", self.level)
            self._save()

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                self.next_at += check
                if self.level < 1.0:
                    self._decide()
                self.logger.record("curriculum/difficulty", self.level)
            return True

        def _policy_return(self) -> float:
            if isinstance(self.model.get_env(), VecNormalize):
                sync_envs_normalization(self.model.get_env(), eval_env)
            eval_env.env_method("set_difficulty", self.level)
            try:
                eval_env.seed(VALIDATION_SEED_BASE)
                returns, _ = evaluate_policy(self.model, eval_env, n_eval_episodes=eval_episodes,
                                             deterministic=True, return_episode_rewards=True)
            finally:
                eval_env.env_method("set_difficulty", 1.0)
            return float(np.mean(returns))

        def _decide(self) -> None:
            key = str(self.level)
            if key not in self.heuristic:
                self.heuristic[key] = float(heuristic_at(self.level))
            policy, heuristic = self._policy_return(), self.heuristic[key]
            self.logger.record("curriculum/policy_return", policy)
            self.logger.record("curriculum/heuristic_return", heuristic)
            if policy >= heuristic - CURRICULUM_MARGIN * abs(heuristic):
                self.level = min(1.0, round(self.level + step, 6))
                self.history.append({"timesteps": int(self.num_timesteps), "level": self.level,
                                     "policy_return": policy, "heuristic_return": heuristic})
                self.training_env.env_method("set_difficulty", self.level)
            self._save()

    return TerrainCurriculum()


def train(env_id: str = "RVAS-v0", algo: str = "ppo", *, total_timesteps: int | None = None, seed: int = 0,
          out: str | Path | None = None, num_processes: int = 2, num_envs: int | None = None,
          eval_freq: int = 50_000, eval_episodes: int = 4, checkpoint_freq: int = 50_000, resume: bool = False,
          hyperparams: str | Path | None = None, progress: bool = True, verbose: int = 0,
          curriculum: bool = False, curriculum_start: float = 0.0, curriculum_step: float = 0.2,
          **env_kwargs) -> Path:
    """Train ``algo`` on ``env_id`` (module docstring); returns the run's folder.

    :param total_timesteps: environment steps in all (default: the hyperparameters' ``n_timesteps``);
        with ``resume`` the run goes on until the step counter reaches it.
    :param seed: training seed, ``0 <= seed < 10``: torch, NumPy and the environments'
        first resets (sub-environment ``i`` with ``1000 seed + i``).
    :param num_processes: environment worker processes (1: the vector env in this process).
    :param num_envs: sub-environments in all (default: the hyperparameters' ``n_envs``).
    :param curriculum: a terrain curriculum (:func:`_curriculum_callback`): training starts at
        difficulty ``curriculum_start`` and rises by ``curriculum_step`` each time the policy's
        return on the validation episodes at the current difficulty comes within 1% of the
        heuristic's there.
    :param env_kwargs: ``obs_mode``, ``action_mode``, ``vehicle``, ``physics_hz``, ``privileged``
        (anything ``gym.make(env_id, ...)`` takes), the same for training and evaluation.
    """
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    import rvas_gym  # noqa: F401 - registers the ids
    from rvas_gym.envs import make_sb3_vec_env

    algo = _check_algo(algo)
    if env_id not in gym.registry:
        raise ValueError(f"unknown env id {env_id!r}")
    if isinstance(seed, bool) or not (isinstance(seed, int) and 0 <= seed < MAX_TRAINING_SEED):
        raise ValueError(f"seed must be an integer in [0, {MAX_TRAINING_SEED}), got {seed!r}")
    for k, v in (("eval_freq", eval_freq), ("eval_episodes", eval_episodes), ("checkpoint_freq", checkpoint_freq)):
        if isinstance(v, bool) or not (isinstance(v, int) and v >= 1):
            raise ValueError(f"{k} must be a positive integer, got {v!r}")
    env_kwargs = {k: v for k, v in env_kwargs.items() if v is not None}
    out = Path(out) if out is not None else default_out(env_id, algo, seed, env_kwargs)
    hp_source = Path(hyperparams or HYPERPARAMS_DIR / f"{algo}.yml").resolve()
    root = HYPERPARAMS_DIR.parents[2]  # the folder holding rvas_gym: a checkout, or site-packages
    hp_source = str(hp_source.relative_to(root) if hp_source.is_relative_to(root) else hp_source)
    hp = load_hyperparams(algo, env_id, hyperparams)
    if curriculum and not (0.0 <= curriculum_start <= 1.0 and 0.0 < curriculum_step <= 1.0):
        raise ValueError(f"curriculum_start must be in [0, 1] and curriculum_step in (0, 1], got "
                         f"{curriculum_start!r} and {curriculum_step!r}")
    if curriculum and "difficulty" in env_kwargs:
        raise ValueError("curriculum sets the training difficulty itself: do not pass difficulty=")
    config: dict[str, Any] = {"env_id": env_id, "algo": algo, "seed": seed, "env_kwargs": env_kwargs,
                              "hyperparams": hp, "hyperparams_file": hp_source, "num_processes": num_processes,
                              "curriculum": ({"start": curriculum_start, "step": curriculum_step}
                                             if curriculum else None)}
    if num_envs is not None:
        hp["n_envs"] = int(num_envs)
    if resume:
        saved = json.loads((out / "config.json").read_text()) if (out / "config.json").is_file() else None
        if saved is None:
            raise ValueError(f"--resume: {out} holds no config.json of an earlier run")
        for k in ("env_id", "algo", "seed", "env_kwargs", "curriculum"):
            was, now = saved.get(k), json.loads(json.dumps(config[k], default=str))  # as config.json stores it
            if k == "curriculum" and was:
                was = {kk: was[kk] for kk in ("start", "step")}
            if k == "env_kwargs":  # an option left out is its default: the same run
                was, now = _with_env_defaults(was or {}), _with_env_defaults(now)
            if was != now:
                raise ValueError(f"--resume: the run in {out} has {k}={saved.get(k)!r}, not {config[k]!r}")
        hp = saved["hyperparams"]
        config["hyperparams"] = hp
    n_envs, n_timesteps, norm, policy_kwargs, algo_kwargs, ignored = _split(hp, num_processes)
    total = int(total_timesteps if total_timesteps is not None else n_timesteps)
    if total < 1:
        raise ValueError(f"total_timesteps must be positive, got {total}")
    config.update(total_timesteps=total, n_envs=n_envs, ignored_hyperparams=sorted(ignored))
    out.mkdir(parents=True, exist_ok=True)

    threads = max(1, (os.cpu_count() or 1) - (num_processes if num_processes > 1 else 0))
    torch.set_num_threads(threads)
    print(f"rvas-train: {algo.upper()} on {env_id}{' ' + str(env_kwargs) if env_kwargs else ''}, {n_envs} envs in {num_processes} "
          f"process(es), torch threads {threads} (cores {os.cpu_count()}), out {out}", flush=True)

    venv = VecMonitor(make_sb3_vec_env(env_id, num_envs=n_envs, num_processes=num_processes, **env_kwargs))
    eval_env = VecMonitor(make_sb3_vec_env(env_id, num_envs=eval_episodes, num_processes=1, **env_kwargs))
    try:
        latest = _latest_checkpoint(out) if resume else None
        if norm is not None:
            if latest is not None and latest[1] is not None:
                venv = VecNormalize.load(str(latest[1]), venv)
            else:
                venv = VecNormalize(venv, gamma=float(algo_kwargs.get("gamma", 0.99)), **norm)
            eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                    **{k: v for k, v in norm.items() if k != "norm_reward"})
        cls = {"ppo": PPO, "sac": SAC}[algo]
        curve: list = []
        wall_offset, best_so_far = 0.0, -math.inf
        if latest is not None:
            model = cls.load(str(latest[0]), env=venv, device="cpu", tensorboard_log=str(out / "tb"))
            if algo == "sac":
                buf = out / "checkpoints" / f"rl_model_replay_buffer_{latest[2]}_steps.pkl"
                if buf.is_file():
                    model.load_replay_buffer(str(buf))
            if (out / "learning_curve.json").is_file():
                full = json.loads((out / "learning_curve.json").read_text())
                curve = [c for c in full if c["timesteps"] <= model.num_timesteps]
                wall_offset = curve[-1]["wall_s"] if curve else 0.0
                best_so_far = max((c["mean_return"] for c in full if c.get("best")), default=-math.inf)
            print(f"rvas-train: resumed from {latest[0].name} at step {model.num_timesteps}", flush=True)
        else:
            policy = algo_kwargs.pop("policy")
            if env_kwargs.get("privileged") and policy == "MlpPolicy":
                if algo != "ppo":
                    raise ValueError("privileged=True trains the asymmetric actor-critic, an on-policy PPO policy: "
                                     "use --algo ppo")
                from rvas_gym.policies import AsymmetricActorCriticPolicy

                policy = AsymmetricActorCriticPolicy
                config["policy_class"] = "rvas_gym.policies.AsymmetricActorCriticPolicy"
            venv.seed(first_training_seed(seed))
            model = cls(policy, venv, seed=seed, device="cpu", verbose=verbose, tensorboard_log=str(out / "tb"),
                        policy_kwargs=policy_kwargs or None, **algo_kwargs)
            venv.seed(first_training_seed(seed))  # SB3's set_random_seed seeds the env with `seed`: ours is 1000 seed + i
        config["versions"] = _versions()
        config["provenance"] = provenance(seed, n_envs, eval_episodes, threads)
        # a resumed run may go on under other code: each sitting's code and versions, from its first step
        sitting = {"from_step": int(model.num_timesteps), "versions": config["versions"],
                   "provenance": config["provenance"]}
        earlier = (saved.get("sittings") or [{"from_step": 0, "versions": saved.get("versions"),
                                              "provenance": saved.get("provenance")}]) if resume else []
        config["sittings"] = earlier + [sitting]
        saved_ref = saved.get("reference") if resume else None
        config["reference"] = saved_ref or {"friction_circle": heuristic_level(env_id, eval_episodes, **env_kwargs)}
        (out / "config.json").write_text(json.dumps(config, indent=1, default=str))
        title = f"{algo.upper()} on {env_id}" + "".join(f", {k}={v}" for k, v in env_kwargs.items()) + f", seed {seed}"
        ev, ck = _callbacks(out, eval_env, eval_freq, eval_episodes, checkpoint_freq, n_envs, algo, curve,
                            wall_offset, title, config["reference"], best_so_far)
        callbacks = [ev, ck]
        if curriculum:
            def heuristic_at(level: float) -> float:
                return heuristic_level(env_id, eval_episodes, **env_kwargs, difficulty=level)

            callbacks.append(_curriculum_callback(out, eval_env, eval_episodes, heuristic_at, curriculum_start,
                                                  curriculum_step))
        remaining = total - model.num_timesteps
        t0, start_steps = time.perf_counter(), model.num_timesteps
        if remaining > 0:
            model.learn(remaining, callback=callbacks, progress_bar=progress, reset_num_timesteps=latest is None,
                        tb_log_name="run")
        wall = time.perf_counter() - t0
        ev.evaluate() if not curve or curve[-1]["timesteps"] < model.num_timesteps else None
        model.save(out / "model.zip")
        if isinstance(venv, VecNormalize):
            venv.save(str(out / "vecnormalize.pkl"))
        done = model.num_timesteps - start_steps
        config.update(timesteps_done=int(model.num_timesteps), session_wall_s=wall,
                      env_steps_per_s=(done / wall if wall > 0 and done > 0 else None),
                      final_eval=curve[-1] if curve else None,
                      best_eval=max(curve, key=lambda c: c["mean_return"]) if curve else None)
        (out / "config.json").write_text(json.dumps(config, indent=1, default=str))
        print(f"rvas-train: {model.num_timesteps} steps, {done} this session in {wall:.0f} s "
              f"({config['env_steps_per_s'] or 0:.0f} steps/s); held-out return "
              f"{curve[-1]['mean_return']:.1f} +- {curve[-1]['ci95']:.1f}; saved {out / 'model.zip'}", flush=True)
    finally:
        venv.close()
        eval_env.close()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="rvas-train", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="RVAS-v0", help="environment id (default RVAS-v0)")
    ap.add_argument("--algo", default="ppo", choices=ALGOS, help="SB3 algorithm (default ppo)")
    ap.add_argument("--total-timesteps", type=int, help="environment steps (default: the hyperparameters')")
    ap.add_argument("--seed", type=int, default=0, help=f"training seed, 0..{MAX_TRAINING_SEED - 1}")
    ap.add_argument("--out", help="run folder (default runs/<env>/<algo>-<obs>-<action>-s<seed>)")
    ap.add_argument("--resume", action="store_true", help="go on from the run folder's last checkpoint")
    ap.add_argument("--num-processes", type=int, default=2, help="environment worker processes (default 2)")
    ap.add_argument("--num-envs", type=int, help="sub-environments in all (default: the hyperparameters' n_envs)")
    ap.add_argument("--obs-mode", choices=("estimated", "ground_truth", "raw_sensors"))
    ap.add_argument("--action-mode", choices=("torque", "residual"))
    ap.add_argument("--privileged", action="store_true",
                    help="asymmetric actor-critic: the value network also sees the ground truth, the policy does not")
    ap.add_argument("--residual-scale", type=float,
                    help="with --action-mode residual: the correction's scale on the heuristic's command "
                         "(default 0.3, the env's; 0 to 2)")
    ap.add_argument("--vehicle", help="vehicle preset (rvas, prototype)")
    ap.add_argument("--physics-hz", type=float, help="physics rate (default 500; 200 trains faster, see the rates benchmark)")
    ap.add_argument("--hyperparams", help="rl-zoo YAML file (default rvas_gym/agents/hyperparams/<algo>.yml)")
    ap.add_argument("--eval-freq", type=int, default=50_000, help="steps between held-out evaluations")
    ap.add_argument("--eval-episodes", type=int, default=4, help="held-out episodes per evaluation")
    ap.add_argument("--checkpoint-freq", type=int, default=50_000, help="steps between checkpoints")
    ap.add_argument("--curriculum", action="store_true",
                    help="terrain curriculum: start on easy terrain, harder as the policy reaches the heuristic")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    try:
        train(args.env, args.algo, total_timesteps=args.total_timesteps, seed=args.seed, out=args.out,
              num_processes=args.num_processes, num_envs=args.num_envs, eval_freq=args.eval_freq,
              eval_episodes=args.eval_episodes, checkpoint_freq=args.checkpoint_freq, resume=args.resume,
              hyperparams=args.hyperparams, progress=not args.no_progress, obs_mode=args.obs_mode,
              action_mode=args.action_mode, vehicle=args.vehicle, physics_hz=args.physics_hz,
              privileged=True if args.privileged else None, curriculum=args.curriculum,
              residual_scale=args.residual_scale)
    except ValueError as e:
        print(f"rvas-train: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
