"""Tasks: command schedules, terrains, reward terms and terminations, as small pure functions
(after IsaacLab's manager-based terms). :class:`~rvas_gym.envs.rvas_env.RVASEnv` composes them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rvas_gym.sim.terrain import TerrainSpec
from rvas_gym.vehicle import VehicleParams


@dataclass(frozen=True)
class Task:
    """What an environment id asks of the vehicle.

    :param name: task name.
    :param episode_seconds: episode length (the registered ``max_episode_steps`` at 50 Hz).
    :param segment_s: range of the duration of each constant command, s.
    :param speed_range: range of commanded speeds as fractions of the top speed.
    :param yaw_range: range of commanded yaw rates, rad/s (symmetric about 0).
    :param turn_in_place: probability that a segment is a turn in place (speed 0).
    :param terrains: terrain kinds drawn per episode.
    :param friction: friction coefficients drawn per episode for flat terrains (``None``: the kind's).
    """

    name: str
    episode_seconds: float
    segment_s: tuple[float, float]
    speed_range: tuple[float, float]
    yaw_range: tuple[float, float]
    turn_in_place: float
    terrains: tuple[str, ...]
    friction: tuple[float, ...] | None = None


TASKS = {
    "general": Task("general", 20.0, (3.0, 6.0), (0.1, 0.75), (0.0, 0.4), 0.2, ("offroad",)),
    "traction": Task("traction", 20.0, (4.0, 8.0), (0.15, 0.9), (0.0, 0.0), 0.0, ("offroad", "split_mu", "slope")),
    "skid_steer": Task("skid_steer", 15.0, (2.0, 4.0), (0.0, 0.15), (0.3, 1.2), 0.5, ("flat",), (0.8, 0.3)),
}


def terrain_for(task: Task, rng: np.random.Generator, scale: float) -> TerrainSpec:
    """The episode's terrain: a kind drawn from the task's, on a shared grid so that the PyBullet
    heightfield can be refilled in place between episodes of the same kind."""
    kind = task.terrains[int(rng.integers(len(task.terrains)))]
    size = (210.0 * scale, 40.0 * scale)
    res = 0.2 * scale if kind in ("offroad", "rough") else 1.0 * scale
    params = {}
    if kind == "slope":
        params = {"grade": float(rng.choice([0.08, 0.15]))}
    if kind == "split_mu":
        params = {"mu_left": 0.8, "mu_right": float(rng.choice([0.2, 0.3, 0.4]))}
    if task.friction is not None and kind == "flat":
        params = {"mu": float(rng.choice(task.friction))}
    return TerrainSpec(kind, size=size, resolution=res, params=params, scale=scale)


def command_schedule(task: Task, rng: np.random.Generator, v_top: float, seconds: float | None = None):
    """Piecewise-constant ``(time, speed, yaw_rate)`` segments covering the episode."""
    total = task.episode_seconds if seconds is None else seconds
    t, out = 0.0, []
    while t < total + 1e-9:
        dur = float(rng.uniform(*task.segment_s))
        if rng.random() < task.turn_in_place:
            v = 0.0
            r = float(rng.uniform(max(task.yaw_range[0], 0.3), max(task.yaw_range[1], 0.3))) * rng.choice([-1, 1])
        else:
            v = float(rng.uniform(*task.speed_range)) * v_top
            r = float(rng.uniform(*task.yaw_range)) * rng.choice([-1, 1]) if task.yaw_range[1] > 0 else 0.0
        out.append((t, v, float(r)))
        t += dur
    return out


def command_at(schedule, t: float) -> tuple[float, float]:
    """The command in force at time ``t``."""
    v, r = schedule[0][1], schedule[0][2]
    for t0, vv, rr in schedule:
        if t0 <= t:
            v, r = vv, rr
        else:
            break
    return v, r


# ------------------------------------------------------------------ reward terms (each a function)
REWARD_WEIGHTS = {
    "speed": 1.0, "yaw_rate": 0.5, "slip": 2.0, "energy": 0.2, "action_rate": 0.1, "rollover": 10.0,
}
SPEED_SIGMA, YAW_SIGMA = 0.5, 0.3  # m/s (times the vehicle's scale), rad/s


def reward_speed(v: float, v_cmd: float, sigma: float) -> float:
    """Speed tracking, in (0, 1]: ``exp(-((v - v_cmd) / sigma)^2)``."""
    return float(np.exp(-((v - v_cmd) / sigma) ** 2))


def reward_yaw_rate(r: float, r_cmd: float, sigma: float = YAW_SIGMA) -> float:
    """Yaw-rate tracking, in (0, 1]."""
    return float(np.exp(-((r - r_cmd) / sigma) ** 2))


def reward_slip(slip) -> float:
    """Slip penalty, <= 0: minus the mean squared slip ratio."""
    return -float(np.mean(np.square(slip)))


def reward_energy(torque, omega, params: VehicleParams, peak_power: float) -> float:
    """Energy penalty, in [-1, 0]: the drive power drawn (positive part) over the peak power."""
    p = float(np.sum(np.maximum(np.asarray(torque) * np.asarray(omega), 0.0)))
    return -min(p / peak_power, 1.0)


def reward_action_rate(action, previous_action) -> float:
    """Action-rate penalty, <= 0: minus the mean squared change of the action."""
    return -float(np.mean(np.square(np.asarray(action) - np.asarray(previous_action))))


def rolled_over(rpy, limit: float = 1.0) -> bool:
    """Roll or pitch beyond ``limit`` rad."""
    return bool(abs(rpy[0]) > limit or abs(rpy[1]) > limit)
