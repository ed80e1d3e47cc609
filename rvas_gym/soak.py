"""Long-run soak of the environments: non-finite values, spurious energy, tire deflection, memory.

:func:`soak` drives one registered environment for a stretch of simulated time under one kind of
command (``"zero"``, ``"constant"`` or ``"random"``), resetting as episodes end, and reports what
must not happen in hours of training: non-finite numbers anywhere in observations, rewards or the
ground truth; energy appearing from nowhere (with zero torque the chassis's kinetic plus potential
energy may only fall: motors off, every tire force dissipative); tires pressed beyond reason into the
ground; memory that grows. ``rvas-benchmark --suite soak`` runs it over every registered id,
both vehicles and the three commands.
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
