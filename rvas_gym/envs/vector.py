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
after 6 s when measured; the test bounds it over 200 steps). What is batched over the vehicles: the physics step, the truth
(:func:`~rvas_gym.sim.world.batch_truth`), the sensors (:func:`~rvas_gym.sensors.sample_batch`,
each vehicle's noise stream its own) and the estimator
(:class:`~rvas_gym.estimation.batch.BatchEstimator`), each equal to its single-vehicle form
(bit for bit, or to rounding for the estimator); rewards and observations are still computed per
vehicle. A reset settles the vehicle in a world of its own (the *settler*, one
per vector env) and hands the settled state to the shared client: the other vehicles do not move
meanwhile.

Semantics (Gymnasium 1.x):

* autoreset ``SAME_STEP``: a sub-environment whose episode ends is reset within the same ``step``;
  the returned observation is the new episode's first, and ``info["final_obs"]`` /
  ``info["final_info"]`` (masked by ``info["_final_obs"]``) hold the last one's;
* ``reset(seed=s)`` seeds sub-environment ``i`` with ``s + i`` (a list gives one seed each);
  ``options={"reset_mask": mask}`` resets only those;
* ``info`` is Gymnasium's vector form: each key an array over sub-environments with a boolean
  ``_key`` mask;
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

from rvas_gym.envs.rvas_env import RVASEnv
from rvas_gym.estimation.batch import BatchEstimator, BatchReading
from rvas_gym.sensors import sample_batch
from rvas_gym.sim.world import new_client, step_shared

MAX_ENVS = 16
"""Sub-environments per vector env (one collision-filter pair each); run several vector envs in
processes of their own for more."""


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
        # one estimator for every vehicle (BatchEstimator), and one of a single vehicle in which a
        # sub-environment's reset warms its estimate up before handing it over (copy_row)
        est_args = (first.params, first.sensor_config, first.estimator_config)
        self._batch = BatchEstimator(self.num_envs, *est_args)
        self._warm = BatchEstimator(1, *est_args)
        self.metadata = {**type(self).metadata, "render_fps": first.metadata["render_fps"]}
        self._obs = create_empty_array(self.single_observation_space, n=self.num_envs, fn=np.zeros)
        self._env_obs: list = [None] * self.num_envs
        self._rewards = np.zeros(self.num_envs, dtype=np.float64)
        self._terminations = np.zeros(self.num_envs, dtype=np.bool_)
        self._truncations = np.zeros(self.num_envs, dtype=np.bool_)
        self._needs_reset = True
        self._closed = False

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
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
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
            self._env_obs[i], info = self._reset_one(int(i), seed=seeds[i], options=options or None)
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
        begun = [env._begin_step(a[i]) for i, env in enumerate(self.envs)]
        truths = step_shared(self.worlds, [cmd for cmd, _ in begun], self.samples_per_step)
        suites = [env.sensors for env in self.envs]
        cmds = [cmd for cmd, _ in begun]
        per_sample = []
        for k in range(self.samples_per_step):
            per_sample.append(sample_batch(suites, [t[k] for t in truths], cmds))
            est = self._batch.update(BatchReading.stack(per_sample[-1]))
        readings = [[row[i] for row in per_sample] for i in range(self.num_envs)]
        infos: dict = {}
        for i, env in enumerate(self.envs):
            cmd, ctx = begun[i]
            obs, reward, terminated, _, info = env._end_step(truths[i], cmd, ctx, readings[i], est.row(i))
            # as Gymnasium's TimeLimit: truncated at the limit, also when the episode terminated there
            truncated = self.max_episode_steps is not None and env.steps >= self.max_episode_steps
            self._rewards[i], self._terminations[i], self._truncations[i] = reward, terminated, truncated
            if terminated or truncated:
                infos = self._add_info(infos, {"final_obs": obs, "final_info": info}, i)
                obs, info = self._reset_one(i)
            self._env_obs[i] = obs
            infos = self._add_info(infos, info, i)
        self._obs = concatenate(self.single_observation_space, self._env_obs, self._obs)
        return self._copy_obs(), self._rewards.copy(), self._terminations.copy(), self._truncations.copy(), infos

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
        if getattr(self, "_settler_env", None) is not None:
            self._settler_env.close()
        if self._client is not None:
            try:
                self._client.disconnect()
            except Exception:  # noqa: BLE001 - already gone
                pass
            self._client = None
        self._closed = True

    # ------------------------------------------------------------------ helpers
    def _reset_one(self, i: int, seed=None, options=None):
        """Reset sub-environment ``i``; its estimate, warmed up on the vehicle standing, goes into
        row ``i`` of the shared estimator."""
        env = self.envs[i]
        obs, info = env.reset(seed=seed, options=options)
        self._warm.reset()
        for r in env._warmup_readings:
            self._warm.update(BatchReading.stack([r]), at_rest=True)
        self._batch.copy_row(i, self._warm)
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
