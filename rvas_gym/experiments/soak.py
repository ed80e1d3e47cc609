"""Long-run soak of the environments: non-finite values, spurious energy, tire deflection, memory.

:func:`soak` drives one registered environment for a stretch of simulated time under one kind of
command (``"zero"``, ``"constant"`` or ``"random"``), resetting as episodes end, and reports what
must not happen in hours of training: non-finite numbers anywhere in observations, rewards or the
ground truth; energy appearing from nowhere (with zero torque the chassis's kinetic plus potential
energy may only fall: motors off, every tire force dissipative); tires pressed beyond reason into the
ground; memory that grows. ``rvas-benchmark --suite soak`` runs it over every registered id,
both vehicles and the three commands.

:func:`reliability` runs many short random-action episodes over every terrain kind and both
vehicles, in single and in vector environments, and counts the episodes with a non-finite value or
a body beyond physical bounds (:func:`out_of_bounds`); ``rvas-benchmark --suite reliability``.
"""

from __future__ import annotations

import math
import os

import gymnasium as gym
import numpy as np

import rvas_gym  # noqa: F401  (registers the ids)
from rvas_gym.vehicle import GRAVITY, get_vehicle

COMMANDS = ("zero", "constant", "random")


def rss_mb() -> float:
    """Resident set size of this process, MB (Linux ``/proc``; ``nan`` elsewhere)."""
    try:
        with open(f"/proc/{os.getpid()}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def _finite_count(x) -> int:
    """Number of non-finite entries in a (nested) observation, info or number."""
    if isinstance(x, dict):
        return sum(_finite_count(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        return sum(_finite_count(v) for v in x)
    if isinstance(x, (float, int, np.floating, np.integer, np.ndarray)):
        a = np.asarray(x)
        return int(np.count_nonzero(~np.isfinite(a))) if a.dtype.kind in "fc" else 0
    return 0


def soak(env_id: str, vehicle: str = "rvas", command: str = "random", seconds: float = 600.0,
         seed: int = 0, kernel: str = "auto") -> dict:
    """Drive ``env_id`` for ``seconds`` of simulated time; see the module docstring.

    :param kernel: the physics kernel (``"auto"``, ``"c"``, ``"python"``); ``kernel`` in the result
        names the one that ran.

    :returns: ``non_finite`` (count over every observation, reward and info value), ``episodes``,
        ``worst_energy_gain_j`` (zero command only: the largest rise of the chassis's translational
        kinetic plus potential energy above its value at the episode's start; ``nan`` for other
        commands), ``worst_tire_deflection_r`` (the largest ``F_z / k_t`` over ``R``),
        ``rss_start_mb`` and ``rss_end_mb``, ``steps``.
    """
    if command not in COMMANDS:
        raise ValueError(f"command must be one of {COMMANDS}, got {command!r}")
    params = get_vehicle(vehicle)
    env = gym.make(env_id, vehicle=vehicle, kernel=kernel)
    rng = np.random.default_rng(seed)
    try:
        obs, info = env.reset(seed=seed)
        dt = env.unwrapped.dt
        n = int(math.ceil(seconds / dt))
        rss0 = rss_mb()
        m = params.m_total
        bad = _finite_count(obs) + _finite_count(info)
        worst_gain = 0.0
        worst_defl = 0.0
        e0 = None
        episodes = 1
        for k in range(n):
            if command == "zero":
                a = np.zeros(6, np.float32)
            elif command == "constant":
                a = np.full(6, 0.5, np.float32)
            else:
                a = rng.uniform(-1, 1, 6).astype(np.float32)
            obs, r, term, trunc, info = env.step(a)
            bad += _finite_count(obs) + _finite_count(r) + _finite_count(info)
            tr = info["truth"]
            worst_defl = max(worst_defl, float(np.max(tr["vertical_force"])) / params.tire.vertical_stiffness_n_m / params.R)
            if command == "zero":
                e = 0.5 * m * float(np.dot(tr["velocity"], tr["velocity"])) + m * GRAVITY * float(tr["position"][2])
                e0 = e if e0 is None else e0
                worst_gain = max(worst_gain, e - e0)
            if term or trunc:
                obs, info = env.reset()
                episodes += 1
                e0 = None
        return {
            "env": env_id, "vehicle": vehicle, "command": command, "kernel": env.unwrapped.world.kernel,
            "steps": n, "episodes": episodes,
            "non_finite": bad, "worst_energy_gain_j": worst_gain if command == "zero" else float("nan"),
            "worst_tire_deflection_r": worst_defl, "rss_start_mb": rss0, "rss_end_mb": rss_mb(),
        }
    finally:
        env.close()


KINDS = ("flat", "rough", "offroad", "split_mu", "slope", "steps")


def out_of_bounds(truth: dict, params, terrain) -> list[str]:
    """What in a truth record (``info["truth"]``) lies beyond physical bounds: the c.g. off the
    terrain's extent by more than a vehicle length, or more than 5 m (times the vehicle's scale)
    above its highest point or 1 m below its lowest; a speed above three times the top ground
    speed; a wheel spinning faster than three times the top speed; a tire force above twenty
    times the static wheel load."""
    bad = []
    x, y, z = np.asarray(truth["position"], float)
    x0, x1, y0, y1 = terrain.extent
    m = params.body_size[0]
    s = params.terrain_scale
    if not (x0 - m <= x <= x1 + m and y0 - m <= y <= y1 + m):
        bad.append("position")
    if not (float(terrain.heights.min()) - 1.0 * s <= z <= float(terrain.heights.max()) + 5.0 * s):
        bad.append("height")
    if np.linalg.norm(truth["velocity"]) > 3.0 * params.top_ground_speed:
        bad.append("speed")
    if np.max(np.abs(truth["omega"])) > 3.0 * params.top_speed:
        bad.append("wheel speed")
    f = np.hypot(np.hypot(truth["longitudinal_force"], truth["lateral_force"]), truth["vertical_force"])
    if np.max(f) > 20.0 * params.mean_static_load:
        bad.append("tire force")
    return bad


def reliability(episodes: int = 1000, steps: int = 100, seed: int = 0, num_envs: int = 8) -> dict:
    """Random-action episodes of ``steps`` steps over every terrain kind and both vehicles, half in
    single environments and half in vector environments of ``num_envs``; counts episodes with any
    non-finite observation, reward or info value and episodes with a body beyond
    :func:`out_of_bounds`.

    :returns: ``episodes``, ``steps``, ``non_finite_episodes``, ``out_of_bounds_episodes`` and the
        first few offending ``(mode, vehicle, kind, seed, what)``.
    """
    from rvas_gym.envs.vector import RVASVectorEnv

    rng = np.random.default_rng(seed)
    combos = [(v, k) for v in ("rvas", "prototype") for k in KINDS]
    counts = {"episodes": 0, "steps": 0, "non_finite_episodes": 0, "out_of_bounds_episodes": 0, "examples": []}

    def record(mode, vehicle, kind, ep_seed, nonfinite, oob):
        counts["episodes"] += 1
        counts["non_finite_episodes"] += int(nonfinite > 0)
        counts["out_of_bounds_episodes"] += int(bool(oob))
        if (nonfinite or oob) and len(counts["examples"]) < 10:
            counts["examples"].append((mode, vehicle, kind, ep_seed, "non-finite" if nonfinite else ",".join(oob)))

    single_eps = episodes // 2
    per_combo = max(1, math.ceil(single_eps / len(combos)))
    for vehicle, kind in combos:
        env = gym.make("RVAS-v0", vehicle=vehicle, terrain=kind, max_episode_steps=steps)
        params, ep = env.unwrapped.params, 0
        try:
            while ep < per_combo and counts["episodes"] < single_eps:
                ep_seed = int(rng.integers(2**31))
                obs, info = env.reset(seed=ep_seed)
                bad, oob = _finite_count(obs) + _finite_count(info), set()
                while True:
                    obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
                    counts["steps"] += 1
                    bad += _finite_count(obs) + _finite_count(r) + _finite_count(info)
                    oob.update(out_of_bounds(info["truth"], params, env.unwrapped.world.terrain))
                    if term or trunc:
                        break
                record("single", vehicle, kind, ep_seed, bad, sorted(oob))
                ep += 1
        finally:
            env.close()
    vector_eps = episodes - counts["episodes"]
    per_combo = max(1, math.ceil(vector_eps / len(combos)))
    for vehicle, kind in combos:
        if counts["episodes"] >= episodes:
            break
        venv = RVASVectorEnv(num_envs=num_envs, vehicle=vehicle, terrain=kind, max_episode_steps=steps)
        params, done = venv.envs[0].params, 0
        try:
            ep_seed = int(rng.integers(2**31))
            obs, info = venv.reset(seed=ep_seed)
            bad = np.zeros(num_envs, int)
            oob = [set() for _ in range(num_envs)]
            while done < per_combo and counts["episodes"] < episodes:
                terrains = [e.world.terrain for e in venv.envs]  # an ended episode's, before its autoreset
                obs, r, term, trunc, info = venv.step(rng.uniform(-1, 1, (num_envs, 6)).astype(np.float32))
                counts["steps"] += num_envs
                for i in range(num_envs):
                    bad[i] += _finite_count(obs[i]) + _finite_count(r[i])
                    ended = term[i] or trunc[i]
                    src = info["final_info"] if ended else info
                    t = {k: v[i] for k, v in src["truth"].items()}
                    bad[i] += _finite_count(t)
                    oob[i].update(out_of_bounds(t, params, terrains[i]))
                    if ended:
                        record("vector", vehicle, kind, ep_seed + i, bad[i], sorted(oob[i]))
                        bad[i], oob[i] = 0, set()
                        done += 1
        finally:
            venv.close()
    return counts
