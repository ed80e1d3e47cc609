"""One evaluation harness for every controller: ``rvas-evaluate`` (or ``python -m rvas_gym.experiments.evaluate``).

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

The episodes, their metrics and the intervals are :mod:`rvas_gym.experiments.harness`'s, shared with
``rvas-headroom``, ``rvas-train``'s validation and ``rvas-study``; the seeds are
:mod:`rvas_gym.experiments.seeds`'.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import rvas_gym  # noqa: F401  (registers the ids)
from rvas_gym.experiments.harness import (METRICS, bootstrap_ci, evaluate_controller, file_label, markdown_table,
                                          pays_progress)
from rvas_gym.experiments.seeds import EVAL_SEED_BASE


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
        (out / "evaluation.md").write_text(markdown_table(results, env_id, episodes, max_steps, pays_progress(env_id)))
        _plots(results, traces, out)
    return results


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
        fig.savefig(out / f"trace_{file_label(name)}.png", dpi=100)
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
        print(markdown_table(found[env_id], env_id, episodes, max_steps, pays_progress(env_id)), flush=True)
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
    print(markdown_table(res, args.env, args.episodes, args.max_steps, pays_progress(args.env)))
    print(f"wrote {args.out / 'evaluation.md'} and plots")
    return 0


if __name__ == "__main__":
    sys.exit(main())
