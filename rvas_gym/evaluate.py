"""One evaluation harness for every controller: ``rvas-evaluate`` (or ``python -m rvas_gym.evaluate``).

Runs each controller (``friction_circle``, ``equal_torque``, ``slip_pi``, a saved policy as
``sb3:PATH``, or ``agent`` for the shipped agent of the env's id) on the same seeded held-out
suite: episodes ``k = 0..N-1`` of an environment id, reset with seed ``EVAL_SEED_BASE + k``
(training uses seeds below :data:`EVAL_SEED_BASE`, so the suites are disjoint). A trained policy
drives an env built in the modes it was trained in (``obs_mode``, ``action_mode``, ``privileged``
from its run's ``config.json``: :func:`rvas_gym.controllers.controller_modes`); the terrain, the
commands and the sensor noise of episode ``k`` are the same for every controller. Writes a markdown
table (mean and 95% confidence interval per metric) and PNG plots: the metrics per controller, and
per-step traces of one episode (commanded against actual speed and yaw rate, slip per wheel,
estimated against true ``F_z``).

Confidence intervals are **bootstrap percentile intervals** (:func:`bootstrap_ci`, 2,000
resamples of the episodes, seeded): they stay inside the range of the data, so a non-negative
metric never gets a negative bound, and they do not assume normal errors over a handful of episodes.

Metrics per episode: return; speed and yaw-rate tracking RMSE (ground truth against the command);
mean ``|slip ratio|``; energy per metre (drive energy drawn, the integral of
:func:`rvas_gym.envs.tasks.drive_power`, over the distance covered, at least 1 m); mean drive power
(the same energy per second: the measure for turns in place and holds, where the distance is near
zero and energy per metre says nothing); roll-over.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

import rvas_gym  # noqa: F401  (registers the ids)

EVAL_SEED_BASE = 10_000
"""Evaluation episodes are reset with seeds from here on; training uses seeds below it."""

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
                env = RecordVideo(env, str(video), episode_trigger=lambda k: k == 0, name_prefix=_file_label(label),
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


def _file_label(label: str) -> str:
    return label.replace(":", "_").replace("/", "_")


def evaluate(controllers: list[str], env_id: str = "RVAS-v0", episodes: int = 5, max_steps: int | None = None,
             out: Path | None = None, env_kwargs: dict | None = None, progress: bool = True,
             video: Path | None = None) -> dict:
    """Evaluate controllers on the held-out suite; returns ``{label: {metric: [per episode]}}`` and,
    with ``out``, writes ``out/evaluation.md`` and PNG plots. A policy's label is short
    (``sb3:<env id>/<algo>`` for a shipped agent, ``sb3:<run>/best`` for a run's best model).
    ``video``: one MP4 of each controller's first episode in that folder (:func:`evaluate_controller`)."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    results, traces = {}, {}
    bar = _bar(len(controllers) * episodes, progress)
    try:
        for name in controllers:
            label, res, trace = evaluate_controller(name, env_id, episodes, max_steps, env_kwargs,
                                                    record_first=True, progress=bar, video=video)
            if label in results:
                label = name
            results[label], traces[label] = res, trace
    finally:
        bar(close=True)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "evaluation.md").write_text(markdown_table(results, env_id, episodes, max_steps, _pays_progress(env_id)))
        _plots(results, traces, out)
    return results


def _pays_progress(env_id: str) -> bool:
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


def _bar(total: int, enabled: bool):
    tq = None
    if enabled and sys.stderr.isatty():
        try:
            from tqdm import tqdm

            tq = tqdm(total=total, unit="episode", desc="evaluating", leave=False)
        except ImportError:
            tq = None

    def step(close: bool = False):
        if tq is None:
            return
        tq.close() if close else tq.update(1)

    return step


def _plots(results: dict, traces: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.2 * len(METRICS), 3.4))
    for ax, (m, label, _) in zip(axes, METRICS):
        cis = [bootstrap_ci(results[n][m]) for n in names]
        means = np.array([c[0] for c in cis])
        lo = np.array([c[1] if np.isfinite(c[1]) else c[0] for c in cis])
        hi = np.array([c[2] if np.isfinite(c[2]) else c[0] for c in cis])
        ax.bar(range(len(names)), means, yerr=[means - lo, hi - means], capsize=3)
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(names, rotation=30, ha="right", fontsize=7)
        ax.set_ylabel(label, fontsize=8)
        ax.set_title(label, fontsize=9)
    fig.suptitle("mean over the held-out episodes, 95% bootstrap interval", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "metrics.png", dpi=110)
    plt.close(fig)
    from rvas_gym.vehicle import WHEEL_NAMES as wheels

    for name, tr in traces.items():
        fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
        ax[0].plot(tr["t"], tr["v_cmd"], "k--", label="commanded")
        ax[0].plot(tr["t"], tr["v"], label="actual")
        ax[0].set_ylabel("speed (m/s)")
        ax[1].plot(tr["t"], tr["r_cmd"], "k--", label="commanded")
        ax[1].plot(tr["t"], tr["r"], label="actual")
        ax[1].set_ylabel("yaw rate (rad/s)")
        for j in range(tr["slip"].shape[1]):
            ax[2].plot(tr["t"], tr["slip"][:, j], lw=0.7, label=wheels[j] if j < len(wheels) else str(j))
        ax[2].set_ylabel("slip ratio per wheel")
        ax[2].set_ylim(-1, 1)
        ax[2].legend(fontsize=7, ncol=6, loc="upper right")
        ax[3].plot(tr["t"], tr["fz_true"][:, 0], "k", lw=0.8, label="true F_z, FL")
        ax[3].plot(tr["t"], tr["fz_est"][:, 0], lw=0.8, label="estimated F_z, FL")
        ax[3].set_ylabel("F_z (N)")
        ax[3].set_xlabel("t (s)")
        for a in (ax[0], ax[1], ax[3]):
            a.legend(fontsize=7)
        ax[0].set_title(f"{name}: episode seed {EVAL_SEED_BASE}")
        fig.tight_layout()
        fig.savefig(out / f"trace_{_file_label(name)}.png", dpi=100)
        plt.close(fig)


def side_by_side(videos: list[Path], out: Path, seconds: float | None = None) -> Path:
    """One MP4 of ``videos`` (``--video``'s files) next to each other, left to right, cut to the
    shortest (or to ``seconds``): the same episode driven by each controller, for a person to look
    at. Needs ``moviepy``."""
    from moviepy import VideoFileClip, clips_array

    clips = [VideoFileClip(str(v)) for v in videos]
    try:
        length = min(c.duration for c in clips)
        if seconds is not None:
            length = min(length, float(seconds))
        grid = clips_array([[c.subclipped(0, length) for c in clips]])
        out.parent.mkdir(parents=True, exist_ok=True)
        grid.write_videofile(str(out), fps=clips[0].fps, codec="libx264", audio=False, logger=None,
                             ffmpeg_params=["-crf", "30", "-pix_fmt", "yuv420p"])
    finally:
        for c in clips:
            c.close()
    return out


def shipped_agents() -> list[tuple[str, str]]:
    """``(env id, algo)`` of every agent shipped in ``rvas_gym/agents/``
    (:data:`rvas_gym.controllers.library.AGENTS_DIR`)."""
    from rvas_gym.controllers.library import AGENTS_DIR

    return sorted((p.parent.parent.name, p.parent.name) for p in AGENTS_DIR.glob("RVAS-*/*/model.zip"))


def evaluate_shipped(episodes: int = 3, max_steps: int | None = 500, out: Path | None = None,
                     progress: bool = True) -> dict:
    """Every shipped agent against the friction-circle heuristic, equal torque and slip PI on its
    env's held-out suite (what ``make demo`` runs); returns ``{env id: results}`` and, with
    ``out``, writes one folder of tables and plots per env id."""
    agents = shipped_agents()
    if not agents:
        raise ValueError("no agent is shipped in rvas_gym/agents/ (see rvas_gym/agents/README.md)")
    found = {}
    for env_id, algo in agents:
        names = [f"agent:{algo}", "friction_circle", "equal_torque", "slip_pi"]
        found[env_id] = evaluate(names, env_id, episodes, max_steps, None if out is None else out / env_id,
                                 progress=progress)
        print(markdown_table(found[env_id], env_id, episodes, max_steps, _pays_progress(env_id)), flush=True)
    return found


def shipped_videos(out: Path, max_steps: int = 400, env_ids: list[str] | None = None) -> list[Path]:
    """For every shipped agent (or those of ``env_ids``), its env's first held-out episode driven by
    the agent (left) and by the friction-circle heuristic (right), side by side in
    ``out/<env id>-agent-vs-heuristic.mp4`` (``max_steps`` control steps, 50 per second of video;
    ``make videos``). Videos are generated, not committed."""
    import tempfile

    out = Path(out)
    made = []
    agents = [(e, a) for e, a in shipped_agents() if env_ids is None or e in env_ids]
    if not agents:
        raise ValueError(f"no shipped agent for {env_ids} (shipped: {[e for e, _ in shipped_agents()]})")
    for env_id, algo in agents:
        with tempfile.TemporaryDirectory() as tmp:
            clips = []
            for name in (f"agent:{algo}", "friction_circle"):
                folder = Path(tmp) / name.replace(":", "_")
                evaluate_controller(name, env_id, 1, max_steps, video=folder)
                clips.append(next(folder.glob("*.mp4")))
            made.append(side_by_side(clips, out / f"{env_id}-agent-vs-heuristic.mp4"))
    return made


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Evaluate controllers side by side on a held-out suite.")
    ap.add_argument("--controllers", nargs="+", default=["friction_circle", "equal_torque", "slip_pi"],
                    help="friction_circle, equal_torque, slip_pi, sb3:PATH, or agent (the shipped agent of --env)")
    ap.add_argument("--env", default="RVAS-v0")
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--max-steps", type=int, default=None, help="cut episodes at this many steps")
    ap.add_argument("--out", type=Path, default=Path("out/evaluation"))
    ap.add_argument("--video", type=Path, help="write each controller's first episode as an MP4 into this folder")
    ap.add_argument("--shipped", action="store_true",
                    help="every shipped agent (rvas_gym/agents/) against the three controllers on its own env "
                         "(make demo)")
    ap.add_argument("--shipped-videos", type=Path, metavar="DIR",
                    help="write each shipped agent and the heuristic side by side as DIR/<env id>-agent-vs-heuristic.mp4 "
                         "(--max-steps long, default 400; make videos)")
    args = ap.parse_args(argv)
    if args.shipped_videos is not None:
        for path in shipped_videos(args.shipped_videos, args.max_steps or 400):
            print(f"wrote {path}")
        return 0
    if args.shipped:
        try:
            evaluate_shipped(args.episodes, args.max_steps, args.out)
        except ValueError as e:
            ap.error(str(e))
        print(f"wrote {args.out}/<env id>/evaluation.md and plots")
        return 0
    try:
        res = evaluate(args.controllers, args.env, args.episodes, args.max_steps, args.out, video=args.video)
    except ValueError as e:
        ap.error(str(e))
    print(markdown_table(res, args.env, args.episodes, args.max_steps, _pays_progress(args.env)))
    print(f"wrote {args.out / 'evaluation.md'} and plots")
    return 0


if __name__ == "__main__":
    sys.exit(main())
