"""N RVAS environments in one PyBullet client, as one Gymnasium vector environment.

``gym.make_vec("RVAS-v0", num_envs=N, vectorization_mode="vector_entry_point")`` (any registered id,
the same keyword arguments as ``gym.make``) returns a :class:`RVASVectorEnv`: N vehicles, each with
its own terrain, sensors, estimator, reward and observation, whose physics advance together, one
``stepSimulation`` per substep for all of them.

How the vehicles share one client without meeting: each vehicle and its collision patch (the
PyBullet heightfield under its chassis, :mod:`rvas_gym.sim.world`) use their own pair of
collision-filter bits (``slot`` 0-15), so the vehicles pass through each other and can all stand in
the same place, on the coordinates their single-env twins use; their tires read their own terrain
maps. Bullet solves each vehicle as an island of its own, so sub-environment ``i`` follows the
trajectory of ``gym.make(id)`` reset with the same seed to rounding (3e-15 m after 4 s, 3e-14 m
after 6 s when measured; the test bounds it over 200 steps). What is batched over the vehicles: the physics step (one C loop
over every vehicle's substep calls, :func:`~rvas_gym.sim.shared.step_shared`), the truth
(:class:`~rvas_gym.state.BatchTruth`), the sensors (:func:`~rvas_gym.sensors.sample_batch`, each
vehicle's noise stream its own), the estimator (:class:`~rvas_gym.estimation.batch.BatchEstimator`, or the UKF's
:class:`~rvas_gym.estimation.ukf.BatchUKF`),
the friction estimate, the termination checks, the reward's built-in terms
(:func:`~rvas_gym.envs.tasks.compute_rewards`; a user's term runs per vehicle), the observation
(for an observation type with ``batched = True``: the estimated and ground-truth ones; the raw
sensors' keeps per-vehicle state and runs per vehicle) and ``info``. Each equals its
single-vehicle form bit for bit, or to rounding (the estimator; NumPy's vectorised ``exp`` in the
tracking terms). A reset settles the vehicle in a world of its own (the *settler*, one
per vector env) and hands the settled state to the shared client: the other vehicles do not move
meanwhile.

Semantics (Gymnasium 1.x):

* autoreset ``SAME_STEP``: a sub-environment whose episode ends is reset within the same ``step``;
  the returned observation is the new episode's first, and ``info["final_obs"]`` /
  ``info["final_info"]`` (masked by ``info["_final_obs"]``) hold the last one's;
* ``reset(seed=s)`` seeds sub-environment ``i`` with ``s + i`` (a list gives one seed each);
  ``options={"reset_mask": mask}`` resets only those; a reset is all or nothing: every seed and
  option is checked (non-negative integers, a boolean mask, no other option) before any
  sub-environment is touched;
* ``info`` is Gymnasium's vector form: each key an array over sub-environments with a boolean
  ``_key`` mask; the single env's ``info["modes"]`` at reset is left out (every sub-environment
  has the same: :attr:`RVASVectorEnv.modes`);
* truncation at ``max_episode_steps`` (the registration's, or the keyword), as Gymnasium's
  ``TimeLimit`` does it (``truncated`` is also true when the episode terminated on that step);
* a bad action (wrong shape, NaN) raises ``ValueError`` naming the sub-environment, before any
  sub-environment has moved.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array

from rvas_gym.envs import core
from rvas_gym.envs.rvas_env import RVASEnv
from rvas_gym.estimation.factory import make_batch_estimator
from rvas_gym.sensors import sample_batch
from rvas_gym.sim.client import disconnect, new_client
from rvas_gym.sim.shared import step_shared

MAX_ENVS = 16
"""Sub-environments per vector env (one collision-filter pair each); for more, several vector
envs (:func:`rvas_gym.envs.make_sb3_vec_env` builds as many as it needs, in one process or
several)."""


class RVASVectorEnv(VectorEnv):
    """``num_envs`` RVAS environments in one PyBullet client (see the module docstring).

    :param num_envs: 1 to 16.
    :param max_episode_steps: truncate episodes at this many steps (``None``: never).
    :param kwargs: what ``gym.make(id, ...)`` takes (:class:`~rvas_gym.envs.RVASEnv`), ``task``
        included; ``render_mode`` must stay ``None`` (the vehicles overlap in one scene).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 4, max_episode_steps: int | None = None, **kwargs: Any):
        if isinstance(num_envs, bool) or not (isinstance(num_envs, (int, np.integer)) and 1 <= num_envs <= MAX_ENVS):
            raise ValueError(f"num_envs must be an integer in [1, {MAX_ENVS}], got {num_envs!r}")
        if max_episode_steps is not None and not (isinstance(max_episode_steps, (int, np.integer))
                                                  and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
        if kwargs.get("render_mode") is not None:
            raise ValueError("RVASVectorEnv renders nothing (its vehicles share one scene): use gym.make(id, "
                             "render_mode=...) for pictures")
        self.num_envs = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self._client = None
        self.envs: list[RVASEnv] = []
        # the settler's env: validates the arguments like gym.make would, and its world (a client of
        # its own) settles every reset's vehicle before the shared client takes it over
        self._settler_env = RVASEnv(**kwargs)
        try:
            self._client = new_client(self._settler_env.world.physics_dt)
            shared = {"client": self._client, "settler": self._settler_env.world}
            for i in range(self.num_envs):
                self.envs.append(RVASEnv(_shared=dict(shared, slot=i), **kwargs))
        except BaseException:
            self.close()
            raise
        first = self.envs[0]
        self.worlds = [e.world for e in self.envs]
        self.samples_per_step = first.samples_per_step
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.dt = first.dt
        # one estimator for every vehicle (make_batch_estimator: the paper's, or the UKF, over N rows);
        # a sub-environment's reset warms its own up (the same implementation at N = 1), whose state
        # then goes into its row (copy_row)
        self._batch = make_batch_estimator(self.num_envs, first.params, first.sensor_config, first.estimator_config)
        self.metadata = {**type(self).metadata, "render_fps": first.metadata["render_fps"]}
        self._obs = create_empty_array(self.single_observation_space, n=self.num_envs, fn=np.zeros)
        self._env_obs: list = [None] * self.num_envs
        self._rewards = np.zeros(self.num_envs, dtype=np.float64)
        self._terminations = np.zeros(self.num_envs, dtype=np.bool_)
        self._truncations = np.zeros(self.num_envs, dtype=np.bool_)
        # one observation call for all vehicles where the type allows it; per-vehicle sensor records
        # are built only for a type that observes per vehicle
        self._batched_obs = core.batched_observation(first)
        self._needs_reset = True
        self._closed = False

    @property
    def modes(self) -> dict[str, Any]:
        """The sub-environments' modes (:attr:`RVASEnv.modes <rvas_gym.envs.RVASEnv.modes>`, the
        same for all): ``obs_mode``, ``action_mode``, ``privileged``."""
        return self.envs[0].modes

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        self._require_open()
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed) if isinstance(seed, (list, tuple, np.ndarray)) else None
            if seeds is None or len(seeds) != self.num_envs or not all(
                    s is None or isinstance(s, (int, np.integer)) and not isinstance(s, bool) for s in seeds):
                raise ValueError(f"seed must be an int, None, or a list of {self.num_envs} ints or None, got {seed!r}")
        negative = [i for i, s in enumerate(seeds) if s is not None and s < 0]
        if negative:
            i = negative[0]
            raise ValueError(f"seed of sub-environment {i} is {seeds[i]!r}: seeds must be non-negative integers "
                             "(no sub-environment was reset)")
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be None or a dict (the only key: 'reset_mask'), got {options!r} "
                             "(no sub-environment was reset)")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; the only one is 'reset_mask' "
                             "(no sub-environment was reset)")
        if mask is None:
            mask = np.ones(self.num_envs, dtype=np.bool_)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a boolean array of shape ({self.num_envs},) with "
                                 f"at least one True, got {mask!r}")
            if self._needs_reset and not mask.all():
                raise ValueError("the first reset must reset every sub-environment (no reset_mask)")
        infos: dict = {}
        for i in np.nonzero(mask)[0]:
            self._env_obs[i], info = self._reset_one(int(i), seed=seeds[i])
            infos = self._add_info(infos, info, int(i))
            self._terminations[i] = self._truncations[i] = False
        self._needs_reset = False
        self._obs = concatenate(self.single_observation_space, self._env_obs, self._obs)
        return self._copy_obs(), infos

    def step(self, actions):
        self._require_open()
        if self._needs_reset:
            raise RuntimeError("step() called before reset(): call reset() first")
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 6) or a.dtype.kind not in "biuf":
            raise ValueError(f"actions must be numbers of shape ({self.num_envs}, 6), got shape {a.shape} "
                             f"of dtype {a.dtype}")
        bad = np.nonzero(~np.all(np.isfinite(a), axis=1))[0]
        if len(bad):
            i = int(bad[0])
            raise ValueError(f"action of sub-environment {i} is not finite: {a[i].tolist()} (no sub-environment "
                             f"was stepped)")
        envs, n = self.envs, self.num_envs
        guards = [env._guard() for env in envs] if envs[0]._user_terms else None
        begun = [env._begin_step(a[i]) for i, env in enumerate(envs)]
        cmds = [cmd for cmd, _ in begun]
        truths = step_shared(self.worlds, cmds, self.samples_per_step)
        user = core.user_rewards(envs, truths[-1], begun, guards)
        suites = [env.sensors for env in envs]
        readings = []
        for bt in truths:
            readings.append(sample_batch(suites, bt, cmds))
            est = self._batch.update(readings[-1])
        truth = truths[-1]
        obs, rewards, terminated, step_info = core.end_step(envs, truth, readings, est, begun, user, self._batched_obs)
        truncated = np.array([self.max_episode_steps is not None and e.steps >= self.max_episode_steps for e in envs])
        done = terminated | truncated
        self._rewards[:], self._terminations[:], self._truncations[:] = rewards, terminated, truncated
        infos = self._vector_info(step_info, ~done)
        if done.any():
            infos["final_info"] = self._vector_info(step_info, done)
            infos["_final_info"] = done.copy()
            final_obs = np.full(n, None, dtype=object)
            for i in np.nonzero(done)[0]:
                final_obs[i] = obs[i] if not isinstance(obs, dict) else {k: v[i] for k, v in obs.items()}
                self._env_obs[i], info = self._reset_one(int(i))
                infos = self._add_info(infos, info, int(i))
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
        for i in np.nonzero(~done)[0]:
            self._env_obs[i] = obs[i] if not isinstance(obs, dict) else {k: v[i] for k, v in obs.items()}
        self._obs = concatenate(self.single_observation_space, self._env_obs, self._obs)
        return self._copy_obs(), self._rewards.copy(), self._terminations.copy(), self._truncations.copy(), infos

    def _vector_info(self, step_info: dict, mask: np.ndarray) -> dict:
        """Gymnasium's vector ``info`` of the rows in ``mask`` from :func:`~rvas_gym.envs.core.end_step`'s arrays:
        each key with its ``_key`` mask, a key no row has left out (as ``_add_info`` builds it)."""
        out: dict = {}
        if not mask.any():
            return out
        for k, v in step_info.items():
            if k == "_per_env":
                continue
            if v.dtype == object:
                arr = np.full(len(v), None, dtype=object)
            else:
                arr = np.zeros_like(v)
            arr[mask] = v[mask]
            out[k], out[f"_{k}"] = arr, mask.copy()
        for i in np.nonzero(mask)[0]:
            if "_per_env" in step_info:
                out = self._add_info(out, step_info["_per_env"][i], int(i))
        return out

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
        if getattr(self, "_settler_env", None) is not None:
            self._settler_env.close()
        disconnect(self._client)
        self._client = None
        self._closed = True

    # ------------------------------------------------------------------ helpers
    def _reset_one(self, i: int, seed=None, options=None):
        """Reset sub-environment ``i``; its estimator's state, warmed up on the vehicle standing
        (the first observation comes from it), goes into row ``i`` of the shared estimator."""
        env = self.envs[i]
        obs, info = env.reset(seed=seed, options=options)
        del info["modes"]  # the vector env's own (self.modes), not a per-row entry
        self._batch.copy_row(i, env.estimator)
        return obs, info

    def _copy_obs(self):
        o = self._obs
        return {k: v.copy() for k, v in o.items()} if isinstance(o, dict) else o.copy()

    def _require_open(self) -> None:
        if getattr(self, "_closed", False):
            raise RuntimeError("the vector env is closed")

    def __deepcopy__(self, memo):
        raise TypeError("an RVASVectorEnv cannot be copied or pickled: it owns a PyBullet client; make another")

    def __reduce_ex__(self, protocol):
        raise TypeError("an RVASVectorEnv cannot be copied or pickled: it owns a PyBullet client; make another")
