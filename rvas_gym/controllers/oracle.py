"""The oracle: sampling model-predictive control in the simulator itself, from the true state.

:class:`SamplingMPCOracle` plans the six wheel torques over a receding horizon by the
cross-entropy method (CEM; Rubinstein, 1999; as in Chua et al.'s PETS and Williams et al.'s MPPI
family): every ``replan`` control steps it takes the env's world as it is (``World.snapshot``:
pose, velocities, joints, the kernel's record, the terrain), restores it into ``samples``
candidate vehicles of one shared PyBullet client (as the vector env's: their physics advance
together, each candidate on the env's own terrain), drives each with one torque sequence over
``horizon`` steps, scores each by the task's own reward (the env's weights, terms, clip and
terminations, with the task's command schedule), and refits a Gaussian over the sequences to the
``elites`` best, ``iterations`` times; then the env is driven by the best sequence found.

**It is an upper-bound estimate, not a controller a vehicle could run**: it knows the whole true
state (the friction under every wheel, the terrain ahead, the simulator's own dynamics) and
simulates the future ``samples x iterations`` times per replan. It is what a task's reward
allows a controller to reach with perfect knowledge and a 0.5 s preview (the defaults); the
margin of it over the heuristic is the headroom a learned policy can win. It is not the optimum:
a longer horizon or more samples can only raise it, so the headroom it shows is a lower bound of
the true headroom.

Cost (its :attr:`plans`, :attr:`rollout_steps` and ``rvas-benchmark --suite oracle``): each
replan simulates ``samples x iterations x horizon`` vehicle-steps; with the defaults (16 x 2 x 25,
every 5 steps) that is 160 vehicle-steps per control step, about 25 times an env step.

Sequences are piecewise constant over ``knots`` equal pieces of the horizon (6 torques a piece),
so that 16 samples search 30 numbers rather than 150; each plan starts from the previous one
shifted by ``replan`` steps (warm start), the first candidate of each iteration is the current
mean itself, and the first iteration also tries constant torques (``anchors``) and the
friction-circle heuristic fed the truth, closed loop (``guide``), so a plan never scores below the
mean it started from, the best constant torque or that heuristic over its horizon, on the same
model.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np

from rvas_gym.allocation import FrictionCircleAllocator
from rvas_gym.envs import tasks as task_mod
from rvas_gym.sim.client import disconnect, new_client
from rvas_gym.sim.shared import step_shared
from rvas_gym.sim.world import World


class SamplingMPCOracle:
    """CEM over torque sequences in the simulator (module docstring).

    :param env: the :class:`~rvas_gym.envs.RVASEnv` (or a wrapper of one) to drive, in
        ``action_mode="torque"``; the oracle reads its world, task and reward, never its observation.
    :param horizon: planning horizon, control steps (25: 0.5 s at 50 Hz).
    :param samples: candidate sequences per iteration (at most 16: one shared client's slots).
    :param iterations: CEM iterations per replan.
    :param elites: sequences the Gaussian is refitted to.
    :param replan: control steps between plans (the plan's first ``replan`` steps are executed).
    :param knots: pieces of the horizon over which a sequence is constant.
    :param sigma: the sampling Gaussian's initial standard deviation (of normalised torques).
    :param anchors: constant torques tried as candidates of their own in every first iteration
        (the same torque on every wheel over the whole horizon), so that a plan never scores below
        the best of them on the simulator's own model (the cheap open-loop bound).
    :param guide: also try, in every first iteration, the friction-circle heuristic fed the
        truth, closed loop over the horizon in its own candidate (its state kept in step with the
        episode): a plan then never scores below that heuristic's over the horizon either, and the
        short horizon's greed (a torque pattern that pays progress now and rolls the vehicle over
        later) has a competent alternative at every plan.
    :param tail: control steps after the horizon over which every candidate is driven on by the
        truth-fed heuristic (the base policy of a rollout algorithm, Bertsekas): its return there is
        the value of the state the candidate's sequence ends in, so a payoff beyond the horizon
        counts (a launch from standstill on a tracking task pays only after a second or more);
        0 (the default): the horizon's return alone, which suits a dense reward such as the
        climbing task's progress. Each candidate's heuristic follows its own trajectory over the
        horizon, so its integrators are its own when the tail begins.
    :param seed: seed of the sampling.
    """

    name = "oracle"

    def __init__(self, env, horizon: int = 25, samples: int = 16, iterations: int = 2, elites: int = 4,
                 replan: int = 5, knots: int = 5, sigma: float = 0.4, anchors=(0.3, 0.6, 1.0), guide: bool = True,
                 tail: int = 0, seed: int = 0):
        u = env.unwrapped
        if u.action_mode != "torque":
            raise ValueError("SamplingMPCOracle plans torque commands: use action_mode='torque'")
        for name, v, lo, hi in (("horizon", horizon, 1, 500), ("samples", samples, 2, 16),
                                ("iterations", iterations, 1, 50), ("replan", replan, 1, horizon),
                                ("knots", knots, 1, horizon), ("elites", elites, 1, samples)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise ValueError(f"{name}={v!r} must be an integer in [{lo}, {hi}]")
        if not (isinstance(sigma, (int, float)) and 0 < sigma <= 2):
            raise ValueError(f"sigma={sigma!r} must lie in (0, 2]")
        anchors = tuple(float(a) for a in anchors)
        if len(anchors) + bool(guide) > samples - 2 or not all(-1.0 <= a <= 1.0 for a in anchors):
            raise ValueError(f"anchors={anchors!r} must be at most samples - 2 torques in [-1, 1] (one fewer with "
                             "the guide)")
        self.anchors = anchors
        self.guide = bool(guide)
        if isinstance(tail, bool) or not isinstance(tail, (int, np.integer)) or not 0 <= tail <= 500:
            raise ValueError(f"tail={tail!r} must be an integer in [0, 500]")
        self.tail = int(tail)
        self.env = u
        self.horizon, self.samples, self.iterations = int(horizon), int(samples), int(iterations)
        self.elites, self.replan, self.knots, self.sigma0 = int(elites), int(replan), int(knots), float(sigma)
        self.seed = seed
        self._client = None
        self._worlds: list[World] = []
        self.reset()

    # ------------------------------------------------------------------ controller interface
    def reset(self) -> None:
        """A new episode: the plan and the sampling stream start over (the candidate worlds are
        kept and take the env's terrain at the next plan)."""
        self.rng = np.random.default_rng(self.seed)
        self._guide = FrictionCircleAllocator(self.env.params, self.env.dt) if self.guide or self.tail else None
        self.guide_chosen = 0
        self._mean = np.zeros((self.knots, 6))
        self._plan: np.ndarray | None = None
        self._k = 0
        self.plans = 0
        self.rollout_steps = 0
        self.plan_seconds = 0.0
        self.last_plan_return = math.nan

    @staticmethod
    def _heuristic(alloc, truth, v_cmd: float, r_cmd: float) -> np.ndarray:
        """The friction-circle allocation fed one vehicle's truth (as ``friction_circle:truth``)."""
        return alloc(v_cmd, r_cmd, v=truth.velocity[0], r=truth.angular_velocity[2], slip=truth.slip_ratio,
                     f_x=truth.longitudinal_force, f_y=truth.lateral_force, f_z=truth.vertical_force, mu=truth.mu,
                     pitch=truth.rpy[1], omega=truth.omega)

    def act(self, obs=None, info=None) -> np.ndarray:
        """The next torque command (the observation and ``info`` are not read)."""
        due = self._plan is None or self._k >= self.replan
        if self._guide is not None:  # the guide's integrators follow the episode
            env = self.env
            if due:  # the guide as it stands before this step: each plan's candidates start from it
                self._guide_before = copy.deepcopy(self._guide)
            self._heuristic(self._guide, env.world.truth(), *task_mod.command_at(env.schedule, env.steps * env.dt))
        if due:
            self._plan = self._make_plan()
            self._k = 0
        a = self._plan[self._k]
        self._k += 1
        return a.copy()

    def close(self) -> None:
        for w in self._worlds:
            w.close()
        self._worlds = []
        disconnect(self._client)
        self._client = None

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    # ------------------------------------------------------------------ planning
    def _candidates(self) -> list[World]:
        env = self.env
        if not self._worlds:
            w0 = env.world
            self._client = new_client(w0.physics_dt)
            self._worlds = [World(w0.params, w0.terrain, seed=0, physics_dt=w0.physics_dt, control_dt=w0.control_dt,
                                  settle_time=0.0, kernel=w0.kernel, client=self._client, slot=i)
                            for i in range(self.samples)]
        return self._worlds

    def _sequences(self, mean: np.ndarray, std: np.ndarray, anchored: bool) -> np.ndarray:
        """``(samples, horizon, 6)`` torque sequences: the mean first, then (``anchored``) the
        constant anchors, then Gaussian draws around the mean, piecewise constant over the knots,
        clipped to [-1, 1]."""
        knots = mean[None] + std[None] * self.rng.standard_normal((self.samples, self.knots, 6))
        knots[0] = mean
        if anchored:
            for i, a in enumerate(self.anchors):
                knots[1 + i] = a
        knots = np.clip(knots, -1.0, 1.0)
        idx = np.minimum((np.arange(self.horizon) * self.knots) // self.horizon, self.knots - 1)
        return knots[:, idx, :], knots

    def _rollout(self, snap: dict, seqs: np.ndarray, guided: int | None = None) -> np.ndarray:
        """Each sequence's return over the horizon under the env's reward (a candidate that rolls
        over or leaves the terrain stops there, paying its termination term). Candidate ``guided``
        is driven closed loop by a copy of the guide instead, and its row of ``seqs`` is overwritten
        with the commands it gave."""
        env = self.env
        worlds = self._candidates()
        for w in worlds:
            w.restore(snap)
        n, dt = len(worlds), env.dt
        ret = np.zeros(n)
        alive = np.ones(n, bool)
        prev = np.tile(env.prev_action, (n, 1))
        now = env.world.truth()
        pos = np.tile(now.position[:2], (n, 1))
        # the heuristic fed each candidate's truth: it drives the guided candidate, and with a tail
        # it follows every candidate over the horizon and then drives it over the tail
        followed = list(range(n)) if self.tail else ([guided] if guided is not None else [])
        allocs = {i: copy.deepcopy(self._guide_before) for i in followed}
        rows = {i: now for i in followed}
        for h in range(self.horizon + self.tail):
            t = (env.steps + h) * dt
            v_cmd, r_cmd = task_mod.command_at(env.schedule, t)
            acts = seqs[:, h] if h < self.horizon else np.zeros((n, 6))
            for i in followed:
                a = self._heuristic(allocs[i], rows[i], v_cmd, r_cmd)
                if h >= self.horizon or i == guided:
                    acts[i] = a
            truth = step_shared(worlds, acts, 1)[-1]
            self.rollout_steps += n
            for i in followed:
                rows[i] = truth.row(i)
            ended = task_mod.terminations(truth, [w.terrain for w in worlds], env.params.body_size[0])
            inputs = task_mod.RewardInputs(truth, np.tile([v_cmd, r_cmd], (n, 1)), acts, prev, env.params,
                                           env.speed_sigma, ended, truth.position[:, :2] - pos, dt)
            r, _ = task_mod.compute_rewards(inputs, env.reward_weights, env.reward_terms, env.only_positive_rewards)
            ret += np.where(alive, r, 0.0)
            alive &= ended == None  # noqa: E711 - elementwise on an object array
            prev, pos = acts, truth.position[:, :2].copy()
        return ret

    def _make_plan(self) -> np.ndarray:
        t0 = time.perf_counter()
        snap = self.env.world.snapshot()
        shift = max(1, round(self.replan * self.knots / self.horizon))
        mean = np.concatenate([self._mean[shift:], np.repeat(self._mean[-1:], shift, axis=0)])
        std = np.full((self.knots, 6), self.sigma0)
        best, best_ret = None, -math.inf
        best_guided = False
        for it in range(self.iterations):
            seqs, knots = self._sequences(mean, std, anchored=it == 0)
            guided = 1 + len(self.anchors) if it == 0 and self.guide else None
            ret = self._rollout(snap, seqs, guided)
            order = np.argsort(-ret)
            if ret[order[0]] > best_ret:
                best_ret, best, best_knots = float(ret[order[0]]), seqs[order[0]].copy(), knots[order[0]]
                if order[0] == guided:
                    # the guide's knots: its commands averaged over each piece (a warm start for the next plan)
                    idx = np.minimum((np.arange(self.horizon) * self.knots) // self.horizon, self.knots - 1)
                    best_knots = np.stack([best[idx == k].mean(axis=0) for k in range(self.knots)])
                best_guided = order[0] == guided
            elite = knots[order[:self.elites]]
            mean = elite.mean(axis=0)
            std = np.maximum(elite.std(axis=0), 0.05)
        self._mean = best_knots
        self.guide_chosen += best_guided
        self.plans += 1
        self.last_plan_return = best_ret
        self.plan_seconds += time.perf_counter() - t0
        return best
