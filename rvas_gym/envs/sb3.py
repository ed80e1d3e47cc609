"""Stable-Baselines3 on the vector environment: :class:`SB3VecEnv` adapts one
:class:`~rvas_gym.envs.vector.RVASVectorEnv` to SB3's ``VecEnv``, :class:`SubprocSB3VecEnv` runs
several in processes of their own (one per core) behind one ``VecEnv``, and
:func:`make_sb3_vec_env` picks between them::

    from stable_baselines3 import PPO
    from rvas_gym.envs import make_sb3_vec_env

    venv = make_sb3_vec_env("RVAS-v0", num_envs=16, num_processes=2)   # 2 x 8 vehicles
    PPO("MlpPolicy", venv).learn(100_000)

A vector env holds at most :data:`~rvas_gym.envs.vector.MAX_ENVS` (16) vehicles (one PyBullet
client, a collision-filter pair each); more sub-environments than that in one process go into as
few further vector envs as hold them, in that process, stepped in turn (:func:`chunk_sizes`): 32
envs in one process are two vector envs of 16.

What SB3 gets per sub-environment: the observation, the reward, ``done = terminated or
truncated``, and an info dict with ``terminal_observation`` and ``TimeLimit.truncated`` when an
episode ends (SB3's conventions, which match the vector env's ``SAME_STEP`` autoreset), plus the
scalar entries named in ``info_keys`` (default: the weighted reward terms and the terminating
cause), so that logging them costs nothing else.

This module needs ``stable-baselines3`` (``pip install "rvas-gym[train]"``); nothing else in
:mod:`rvas_gym.envs` imports it.
"""

from __future__ import annotations

import multiprocessing as mp
from typing import Any, Sequence

import gymnasium as gym
import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError as e:  # pragma: no cover - depends on the install
    raise ImportError('rvas_gym.envs.sb3 needs stable-baselines3: pip install "rvas-gym[train]"') from e

from rvas_gym.envs.tasks import REWARD_TERMS  # noqa: E402

DEFAULT_INFO_KEYS = tuple(f"reward_{name}" for name in REWARD_TERMS) + ("terminated_by",)
"""Every reward term's per-step value (the progress tasks' ``reward_progress`` among them) and the
termination's cause."""


def _info_list(infos: dict, n: int, keys: Sequence[str]) -> list[dict]:
    """Gymnasium's masked vector ``info`` as SB3's list of per-environment dicts (only ``keys``,
    and the end-of-episode entries)."""
    out: list[dict] = [{} for _ in range(n)]
    for key in keys:
        if key in infos:
            vals, mask = infos[key], infos.get(f"_{key}", np.ones(n, bool))
            for i in np.nonzero(mask)[0]:
                v = vals[i]
                out[i][key] = v.item() if isinstance(v, np.generic) else v
    if "final_obs" in infos:
        final = infos["final_info"]
        for i in np.nonzero(infos["_final_obs"])[0]:
            out[i]["terminal_observation"] = infos["final_obs"][i]
            trunc = bool(final["_terminated_by"][i]) and final["terminated_by"][i] is None
            out[i]["TimeLimit.truncated"] = trunc
            for key in keys:
                if key in final and final.get(f"_{key}", np.ones(n, bool))[i]:
                    v = final[key][i]
                    out[i][key] = v.item() if isinstance(v, np.generic) else v
    return out


def chunk_sizes(num_envs: int) -> list[int]:
    """The sizes of the vector envs that hold ``num_envs`` sub-environments in one process: as
    few as :data:`~rvas_gym.envs.vector.MAX_ENVS` vehicles each allow, as even as can be (32: two
    of 16; 20: two of 10)."""
    from rvas_gym.envs.vector import MAX_ENVS

    k = -(-num_envs // MAX_ENVS)
    base, extra = divmod(num_envs, k)
    return [base + 1] * extra + [base] * (k - extra)


def _concat(parts):
    """The observations of consecutive sub-environments, one array (or one per Dict key)."""
    if len(parts) == 1:
        return parts[0]
    if isinstance(parts[0], dict):
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return np.concatenate(parts)


class SB3VecEnv(VecEnv):
    """SB3's ``VecEnv`` over Gymnasium vector envs of this package (``gym.make_vec`` of an id), one
    or several in a row: sub-environment ``i`` of the second follows the last of the first.

    :param venv: an :class:`~rvas_gym.envs.vector.RVASVectorEnv` (or any Gymnasium ``VectorEnv``
        with ``SAME_STEP`` autoreset), or a list of them with the same spaces (for more
        sub-environments than one holds: :func:`chunk_sizes`).
    :param info_keys: scalar info entries passed on to SB3 each step.
    """

    def __init__(self, venv: gym.vector.VectorEnv | Sequence[gym.vector.VectorEnv],
                 info_keys: Sequence[str] = DEFAULT_INFO_KEYS):
        from gymnasium.vector import AutoresetMode

        venvs = list(venv) if isinstance(venv, (list, tuple)) else [venv]
        if not venvs:
            raise ValueError("SB3VecEnv needs at least one vector env")
        if any(v.metadata.get("autoreset_mode") != AutoresetMode.SAME_STEP for v in venvs):
            raise ValueError("SB3VecEnv needs a vector env with SAME_STEP autoreset (SB3's convention)")
        first = venvs[0]
        if any(v.single_observation_space != first.single_observation_space
               or v.single_action_space != first.single_action_space for v in venvs[1:]):
            raise ValueError("SB3VecEnv's vector envs must share their observation and action spaces")
        self.venvs = venvs
        ends = np.cumsum([v.num_envs for v in venvs])
        self._spans = list(zip([0, *ends[:-1].tolist()], ends.tolist()))
        self.info_keys = tuple(info_keys)
        self._seeds: list[int | None] = [None] * int(ends[-1])
        self._actions = None
        super().__init__(int(ends[-1]), first.single_observation_space, first.single_action_space)

    def reset(self):
        obs = self._reset(self._seeds)
        self._seeds = [None] * self.num_envs
        self._reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def _reset(self, seeds: Sequence[int | None] | None):
        """Reset every vector env, sub-environment ``i`` with ``seeds[i]`` (all ``None``, or no
        ``seeds``: unseeded); the observations."""
        parts = []
        for v, (a, b) in zip(self.venvs, self._spans):
            s = None if seeds is None else list(seeds[a:b])
            obs, _ = v.reset(seed=None if s is None or all(x is None for x in s) else s)
            parts.append(obs)
        return _concat(parts)

    def seed(self, seed: int | None = None):
        self._seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        return self._seeds

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, dones, infos = [], [], [], []
        for v, (a, b) in zip(self.venvs, self._spans):
            o, r, terminated, truncated, info = v.step(self._actions[a:b])
            obs.append(o)
            rewards.append(r)
            dones.append(terminated | truncated)
            infos += _info_list(info, b - a, self.info_keys)
        return _concat(obs), np.concatenate(rewards).astype(np.float32), np.concatenate(dones), infos

    def close(self) -> None:
        for v in self.venvs:
            v.close()

    # attributes of the sub-environments (SB3's VecEnv interface)
    def _targets(self, indices):
        envs = []
        for v in self.venvs:
            sub = getattr(v, "envs", None)
            if sub is None:
                raise AttributeError("the wrapped vector env exposes no sub-environments")
            envs += list(sub)
        return [envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(e, attr_name) for e in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for e in self._targets(indices):
            setattr(e, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(e, method_name)(*method_args, **method_kwargs) for e in self._targets(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def _vector_envs(env_id: str, num_envs: int, kwargs: dict) -> list[gym.vector.VectorEnv]:
    """``num_envs`` sub-environments of ``env_id`` as vector envs of :func:`chunk_sizes` (those
    already built are closed if a later one fails)."""
    venvs: list[gym.vector.VectorEnv] = []
    try:
        for n in chunk_sizes(num_envs):
            venvs.append(gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs))
    except BaseException:
        for v in venvs:
            v.close()
        raise
    return venvs


def _worker(remote, env_id: str, num_envs: int, kwargs: dict, info_keys: tuple) -> None:
    import rvas_gym  # noqa: F401  (registers the ids in a fresh interpreter)

    try:
        venv = SB3VecEnv(_vector_envs(env_id, num_envs, kwargs), info_keys)
    except BaseException as e:  # noqa: BLE001 - reported to the parent
        remote.send(("error", repr(e)))
        remote.close()
        return
    remote.send(("ok", None))
    try:
        while True:
            cmd, data = remote.recv()
            if cmd == "step":
                venv.step_async(data)
                remote.send(venv.step_wait())
            elif cmd == "reset":
                remote.send(venv._reset(data))
            elif cmd == "env_method":
                name, args, kwargs_, local = data
                try:
                    remote.send(("ok", venv.env_method(name, *args, indices=local, **kwargs_)))
                except Exception as e:  # noqa: BLE001 - raised again in the parent
                    remote.send(("error", e))
            elif cmd == "close":
                break
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        venv.close()
        remote.close()


class SubprocSB3VecEnv(VecEnv):
    """Several :class:`~rvas_gym.envs.vector.RVASVectorEnv`, one per process, as one SB3 ``VecEnv``
    (the sub-environments in process order). Processes start with ``spawn`` (a fresh interpreter:
    PyBullet and torch threads stay out of each other's way).

    :param env_id: a registered id.
    :param num_envs: sub-environments in all; split evenly over ``num_processes`` (a process with
        more than :data:`~rvas_gym.envs.vector.MAX_ENVS` holds several vector envs:
        :func:`chunk_sizes`).
    :param num_processes: worker processes (use the cores you have).
    :param kwargs: ``gym.make`` keyword arguments for every sub-environment.
    """

    def __init__(self, env_id: str, num_envs: int, num_processes: int = 2, info_keys=DEFAULT_INFO_KEYS, **kwargs):
        _check_split(num_envs, num_processes)
        self.per = num_envs // num_processes
        probe = gym.make(env_id, **kwargs)  # validates the arguments here, and gives the spaces
        obs_space, act_space = probe.observation_space, probe.action_space
        probe.close()
        ctx = mp.get_context("spawn")
        self.remotes, self.processes = [], []
        for _ in range(num_processes):
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker, args=(child, env_id, self.per, kwargs, tuple(info_keys)), daemon=True)
            p.start()
            child.close()
            self.remotes.append(parent)
            self.processes.append(p)
        for r in self.remotes:
            status, err = r.recv()
            if status != "ok":
                self.close()
                raise RuntimeError(f"a worker could not build its vector env: {err}")
        self._seeds: list[int | None] = [None] * num_envs
        self._closed = False
        super().__init__(num_envs, obs_space, act_space)

    def _require_open(self) -> None:
        if self._closed:
            raise RuntimeError("the SubprocSB3VecEnv is closed (its worker processes have ended)")

    def reset(self):
        self._require_open()
        for k, r in enumerate(self.remotes):
            seeds = self._seeds[k * self.per:(k + 1) * self.per]
            r.send(("reset", None if all(s is None for s in seeds) else seeds))
        self._seeds = [None] * self.num_envs
        self._reset_infos = [{} for _ in range(self.num_envs)]
        return _concat([r.recv() for r in self.remotes])

    def seed(self, seed: int | None = None):
        self._seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        return self._seeds

    def step_async(self, actions: np.ndarray) -> None:
        self._require_open()
        for k, r in enumerate(self.remotes):
            r.send(("step", actions[k * self.per:(k + 1) * self.per]))

    def step_wait(self):
        results = [r.recv() for r in self.remotes]
        obs = _concat([o for o, _, _, _ in results])
        rew = np.concatenate([x for _, x, _, _ in results]).astype(np.float32)
        dones = np.concatenate([d for _, _, d, _ in results])
        infos = [i for _, _, _, inf in results for i in inf]
        return obs, rew, dones, infos

    def close(self) -> None:
        if getattr(self, "_closed", True) and not getattr(self, "processes", None):
            return
        for r in self.remotes:
            try:
                r.send(("close", None))
            except (BrokenPipeError, EOFError, OSError):
                pass
        for p in self.processes:
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()
        for r in self.remotes:
            r.close()
        self.processes = []
        self._closed = True

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        if attr_name == "render_mode":  # asked by SB3's VecEnv; the vector envs render nothing
            return [None for _ in self._get_indices(indices)]
        raise AttributeError("SubprocSB3VecEnv keeps its sub-environments in other processes")

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError("SubprocSB3VecEnv keeps its sub-environments in other processes")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """Call ``method_name`` on the sub-environments ``indices`` (all by default) in their
        worker processes; the results in index order (they must pickle). An exception the method
        raises is raised here."""
        self._require_open()
        idx = list(self._get_indices(indices))
        by_proc: dict[int, list[int]] = {}
        for i in idx:
            by_proc.setdefault(i // self.per, []).append(i % self.per)
        for k, local in by_proc.items():
            self.remotes[k].send(("env_method", (method_name, method_args, method_kwargs, local)))
        replies = {k: self.remotes[k].recv() for k in by_proc}  # every reply read, so no pipe falls behind
        out: dict[int, Any] = {}
        for k, local in by_proc.items():
            status, res = replies[k]
            if status != "ok":
                raise res
            for j, r in zip(local, res):
                out[k * self.per + j] = r
        return [out[i] for i in idx]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def _check_split(num_envs, num_processes) -> None:
    if isinstance(num_processes, bool) or not (isinstance(num_processes, int) and num_processes >= 1):
        raise ValueError(f"num_processes must be an integer >= 1, got {num_processes!r}")
    if isinstance(num_envs, bool) or not (isinstance(num_envs, int) and num_envs >= 1):
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    if num_envs % num_processes:
        raise ValueError(f"num_envs={num_envs} must split evenly over num_processes={num_processes}")


def make_sb3_vec_env(env_id: str = "RVAS-v0", num_envs: int = 8, num_processes: int = 1, **kwargs) -> VecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` sub-environments of ``env_id``: vector envs in this process
    (``num_processes=1``) or in ``num_processes`` worker processes, each process's share in as few
    vector envs as hold it (:func:`chunk_sizes`: 16 vehicles each at most). ``kwargs`` go to every
    sub-environment (``info_level="minimal"`` unless given: SB3 reads no truth dicts)."""
    _check_split(num_envs, num_processes)
    kwargs.setdefault("info_level", "minimal")  # SB3 reads no truth or estimate dicts
    if num_processes == 1:
        return SB3VecEnv(_vector_envs(env_id, num_envs, kwargs))
    return SubprocSB3VecEnv(env_id, num_envs, num_processes, **kwargs)
