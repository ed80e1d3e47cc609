"""The evaluation harness every command shares: one episode of a controller in an env and its
metrics (:func:`run_episode`), a controller over a seeded suite (:func:`evaluate_controller`), the
bootstrap intervals (:func:`bootstrap_ci`: one or two levels), the normalised score against the
heuristic and the oracle (:func:`normalised_score`) and the markdown table of a comparison.

Confidence intervals are **bootstrap percentile intervals** (2,000 resamples, seeded): they stay
inside the range of the data, so a non-negative metric never gets a negative bound, and they do
not assume normal errors over a handful of episodes.

Metrics per episode: return; speed and yaw-rate tracking RMSE (ground truth against the command);
mean ``|slip ratio|``; energy per metre (drive energy drawn, the integral of
:func:`rvas_gym.envs.tasks.drive_power`, over the distance covered, at least 1 m); mean drive power
(the same energy per second: the measure for turns in place and holds, where the distance is near
zero and energy per metre says nothing); roll-over; and on a task that pays progress, the
:data:`PROGRESS_METRICS`.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

import rvas_gym  # noqa: F401  (registers the ids)
from rvas_gym.experiments.seeds import EVAL_SEED_BASE


METRICS = [
    ("return", "return", "{:.1f}"),
    ("speed_rmse", "speed RMSE (m/s)", "{:.3f}"),
    ("yaw_rmse", "yaw-rate RMSE (rad/s)", "{:.3f}"),
    ("mean_abs_slip", "mean abs slip", "{:.3f}"),
    ("energy_per_m", "energy per metre (J/m)", "{:.0f}"),
    ("power", "mean drive power (W)", "{:.0f}"),
    ("rollover", "roll-overs", "{:.2f}"),
]

PROGRESS_METRICS = [
    ("progress_m", "progress along x (m)", "{:.1f}"),
    ("success", "success rate", "{:.2f}"),
    ("time_to_goal_s", "time to goal (s)", "{:.1f}"),
]
"""Reported beside :data:`METRICS` on a task that pays progress (``RVAS-Climb-v0``,
``RVAS-SoftSoil-v0``): how far along the course the vehicle got; whether it got at least
:data:`GOAL_FRACTION` of the distance its speed commands asked for in the episode (success, 1 or 0);
and when it first got there (an episode that never does counts its whole length, so that the mean
is a lower bound where some episodes fail)."""

GOAL_FRACTION = 0.5
"""The share of the commanded distance (the speed command integrated over the episode) that counts
as getting there."""

def run_episode(env, controller, seed: int, max_steps: int | None = None, record: bool = False) -> dict:
    """One episode; returns its metrics (and per-step traces with ``record=True``)."""
    obs, info = env.reset(seed=seed)
    controller.reset()
    ret, energy = 0.0, 0.0
    ev, er, slip = [], [], []
    trace = {k: [] for k in ("t", "v", "v_cmd", "r", "r_cmd", "slip", "fz_true", "fz_est")} if record else None
    start = np.asarray(info["truth"]["position"])[:2].copy()
    dt = env.unwrapped.dt
    rolled = False
    k = 0
    advance, commanded = [], 0.0
    while True:
        action = controller.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action)
        k += 1
        ret += reward
        tr = info["truth"]
        v_cmd, r_cmd = info.get("command_applied", info["command"])
        ev.append(tr["velocity"][0] - v_cmd)
        er.append(tr["angular_velocity"][2] - r_cmd)
        slip.append(np.abs(tr["slip_ratio"]).mean())
        advance.append(float(tr["position"][0] - start[0]))
        commanded += abs(v_cmd) * dt
        energy += info["drive_power"] * dt  # rvas_gym.envs.tasks.drive_power, the energy reward's too
        if record:
            trace["t"].append(k * dt)
            trace["v"].append(tr["velocity"][0])
            trace["v_cmd"].append(v_cmd)
            trace["r"].append(tr["angular_velocity"][2])
            trace["r_cmd"].append(r_cmd)
            trace["slip"].append(tr["slip_ratio"])
            trace["fz_true"].append(tr["vertical_force"])
            trace["fz_est"].append(info["estimate"]["vertical_force"])
        if terminated and info.get("terminated_by") == "rollover":
            rolled = True
        if terminated or truncated or (max_steps is not None and k >= max_steps):
            break
    end = np.asarray(tr["position"])[:2]
    distance = float(np.linalg.norm(end - start))
    goal = GOAL_FRACTION * commanded
    reached = np.flatnonzero(np.asarray(advance) >= goal) if goal > 0.0 else np.array([], int)
    out = {
        "progress_m": float(end[0] - start[0]),
        "success": float(reached.size > 0),
        "time_to_goal_s": float((reached[0] + 1) * dt if reached.size else k * dt),
        "return": ret,
        "speed_rmse": float(np.sqrt(np.mean(np.square(ev)))),
        "yaw_rmse": float(np.sqrt(np.mean(np.square(er)))),
        "mean_abs_slip": float(np.mean(slip)),
        "energy_per_m": energy / max(distance, 1.0),
        "power": energy / (k * dt),
        "rollover": float(rolled),
        "steps": k,
    }
    if record:
        out["trace"] = {key: np.asarray(v) for key, v in trace.items()}
    return out

def bootstrap_ci(groups, n_boot: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """Mean and its 95% bootstrap percentile interval ``(mean, low, high)``.

    ``groups`` is one sequence of per-episode values, or a list of them (one per training seed of a
    policy): then the mean is the mean over groups of each group's mean, and each resample draws
    the groups with replacement and then the episodes within each drawn group (a two-level
    bootstrap, so that the interval holds the spread between training seeds as well as between
    episodes). The interval lies inside the data's range. One value: its interval is ``nan``."""
    if len(groups) and np.ndim(groups[0]) == 0:
        groups = [groups]
    gs = [np.asarray(g, float) for g in groups if len(g)]
    if not gs:
        raise ValueError("bootstrap_ci needs at least one value")
    mean = float(np.mean([g.mean() for g in gs]))
    if sum(len(g) for g in gs) < 2:
        return mean, float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(gs), size=(n_boot, len(gs))) if len(gs) > 1 else np.zeros((n_boot, 1), int)
    boot = np.zeros(n_boot)
    for j, g in enumerate(gs):
        # the mean of a resample of group j, for every bootstrap draw (used where group j is drawn)
        m = g[rng.integers(0, len(g), size=(n_boot, len(gs), len(g)))].mean(axis=-1)
        boot += np.where(pick == j, m, 0.0).sum(axis=1)
    boot /= len(gs)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return mean, float(lo), float(hi)

def evaluate_controller(name: str, env_id: str, episodes: int, max_steps: int | None = None,
                        env_kwargs: dict | None = None, record_first: bool = False, progress=None,
                        seed_base: int = EVAL_SEED_BASE, video: Path | None = None) -> tuple[str, dict, dict | None]:
    """Run controller ``name`` on episodes ``seed_base + k``, ``k < episodes``, of ``env_id`` built
    with ``env_kwargs`` and the controller's own modes; returns its label (a short one for a
    policy), ``{metric: [per episode]}`` and, with ``record_first``, the first episode's traces.
    ``video``: a folder where Gymnasium's ``RecordVideo`` writes the first episode as
    ``<label>-episode-0.mp4`` (``render_mode="rgb_array"``)."""
    from rvas_gym.controllers import controller_modes, make_controller

    kwargs = {**(env_kwargs or {}), **controller_modes(name, env_id)}
    if video is not None:
        kwargs["render_mode"] = "rgb_array"
    env = gym.make(env_id, **kwargs)
    try:
        ctrl = make_controller(name, env)
        label = ctrl.name if name.startswith(("sb3:", "agent")) else name
        if video is not None:
            from gymnasium.wrappers import RecordVideo

            with warnings.catch_warnings():  # one folder for every controller: the files' prefixes differ
                warnings.filterwarnings("ignore", message=".*Overwriting existing videos")
                env = RecordVideo(env, str(video), episode_trigger=lambda k: k == 0, name_prefix=file_label(label),
                                  disable_logger=True)
        rows, trace = [], None
        for k in range(episodes):
            r = run_episode(env, ctrl, seed_base + k, max_steps, record=record_first and k == 0)
            if "trace" in r:
                trace = r.pop("trace")
            rows.append(r)
            if progress is not None:
                progress()
    finally:
        env.close()
    return label, {m: [r[m] for r in rows] for m, _, _ in METRICS + PROGRESS_METRICS}, trace

def file_label(label: str) -> str:
    return label.replace(":", "_").replace("/", "_")

def pays_progress(env_id: str) -> bool:
    from rvas_gym.envs import tasks

    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        return False
    task = tasks.TASKS.get((spec.kwargs or {}).get("task", "general"))
    if task is None:
        return False
    return dict(task.reward_weights).get("progress", tasks.REWARD_WEIGHTS["progress"]) != 0.0

def normalised_score(returns, heuristic, oracle, n_boot: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """``(R - R_heuristic) / (R_oracle - R_heuristic)`` of mean returns over the same episodes (0: the
    heuristic's, 1: the oracle's), with its 95% bootstrap interval (the episodes resampled together,
    paired); ``nan`` where the oracle's mean does not exceed the heuristic's."""
    r, h, o = (np.asarray(x, float) for x in (returns, heuristic, oracle))
    if not (len(r) == len(h) == len(o) >= 1):
        raise ValueError("normalised_score needs the same episodes for the three controllers")

    def score(idx):
        gap = o[idx].mean() - h[idx].mean()
        return (r[idx].mean() - h[idx].mean()) / gap if gap > 0 else math.nan

    mean = score(np.arange(len(r)))
    if len(r) < 2 or not math.isfinite(mean):
        return mean, math.nan, math.nan
    rng = np.random.default_rng(seed)
    boot = np.array([score(rng.integers(0, len(r), len(r))) for _ in range(n_boot)])
    boot = boot[np.isfinite(boot)]
    if not len(boot):
        return mean, math.nan, math.nan
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(mean), float(lo), float(hi)

def markdown_table(results: dict, env_id: str, episodes: int, max_steps: int | None,
                   progress: bool = False) -> str:
    metrics = METRICS + (PROGRESS_METRICS if progress else [])
    scored = "oracle" in results and "friction_circle" in results
    head = "| controller | " + " | ".join(label for _, label, _ in metrics) + (
        " | normalised score |" if scored else " |")
    lines = [
        f"Evaluation on `{env_id}`: {episodes} held-out episode(s) (seeds {EVAL_SEED_BASE}..{EVAL_SEED_BASE + episodes - 1})"
        + (f", at most {max_steps} steps each" if max_steps else "")
        + "; mean [95% bootstrap interval].",
        "",
        head,
        "|" + "---|" * (len(metrics) + 1 + scored),
    ]
    for name, res in results.items():
        row = f"| {name} | " + " | ".join(format_ci(res[m], fmt) for m, _, fmt in metrics) + " |"
        if scored:
            m, lo, hi = normalised_score(res["return"], results["friction_circle"]["return"],
                                         results["oracle"]["return"])
            if not math.isfinite(m):
                row += " - (the oracle's mean return is not above the heuristic's) |"
            else:
                row += f" {m:.2f} [{lo:.2f}, {hi:.2f}] |" if math.isfinite(lo) else f" {m:.2f} |"
        lines.append(row)
    if scored:
        lines += ["", "Normalised score: (R - R_heuristic) / (R_oracle - R_heuristic) of the mean returns, 95% "
                  "bootstrap interval over the episodes (paired). The oracle is sampling MPC in the simulator from "
                  "the true state (rvas_gym.controllers.oracle): an upper-bound estimate, not a controller a vehicle "
                  "could run."]
    return "\n".join(lines) + "\n"

def format_ci(values, fmt: str = "{:.3g}") -> str:
    """``mean [low, high]`` of :func:`bootstrap_ci` (the mean alone for a single value)."""
    mean, lo, hi = bootstrap_ci(values)
    if not np.isfinite(lo):
        return fmt.format(mean)
    return f"{fmt.format(mean)} [{fmt.format(lo)}, {fmt.format(hi)}]"
