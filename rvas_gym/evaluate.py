"""One evaluation harness for every controller: ``rvas-evaluate`` (or ``python -m rvas_gym.evaluate``).

Runs each controller (``friction_circle``, ``equal_torque``, ``slip_pi``, or a saved policy as
``sb3:PATH``) on the same seeded held-out suite: episodes ``k = 0..N-1`` of an environment id, reset
with seed ``EVAL_SEED_BASE + k`` (training uses seeds below :data:`EVAL_SEED_BASE`, so the suites
are disjoint). Writes a markdown table (mean and 95% confidence interval, Student's t, per metric)
and PNG plots: the metrics per controller, and per-step traces of one episode (commanded against
actual speed and yaw rate, slip per wheel, estimated against true ``F_z``).

Metrics per episode: return; speed and yaw-rate tracking RMSE (ground truth against the command);
mean ``|slip ratio|``; energy per metre (drive energy drawn, the integral of
:func:`rvas_gym.envs.tasks.drive_power`, over the distance covered); roll-over.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from scipy import stats

import rvas_gym  # noqa: F401  (registers the ids)

EVAL_SEED_BASE = 10_000
"""Evaluation episodes are reset with seeds from here on; training uses seeds below it."""

METRICS = [
    ("return", "return", "{:.1f}"),
    ("speed_rmse", "speed RMSE (m/s)", "{:.3f}"),
    ("yaw_rmse", "yaw-rate RMSE (rad/s)", "{:.3f}"),
    ("mean_abs_slip", "mean abs slip", "{:.3f}"),
    ("energy_per_m", "energy per metre (J/m)", "{:.0f}"),
    ("rollover", "roll-overs", "{:.2f}"),
]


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
    distance = float(np.linalg.norm(np.asarray(tr["position"])[:2] - start))
    out = {
        "return": ret,
        "speed_rmse": float(np.sqrt(np.mean(np.square(ev)))),
        "yaw_rmse": float(np.sqrt(np.mean(np.square(er)))),
        "mean_abs_slip": float(np.mean(slip)),
        "energy_per_m": energy / max(distance, 1.0),
        "rollover": float(rolled),
        "steps": k,
    }
    if record:
        out["trace"] = {key: np.asarray(v) for key, v in trace.items()}
    return out


def summarise(values) -> tuple[float, float]:
    """Mean and the half-width of its 95% confidence interval (Student's t)."""
    a = np.asarray(values, float)
    if len(a) < 2:
        return float(a.mean()), float("nan")
    half = stats.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / np.sqrt(len(a))
    return float(a.mean()), float(half)


def evaluate(controllers: list[str], env_id: str = "RVAS-v0", episodes: int = 5, max_steps: int | None = None,
             out: Path | None = None, env_kwargs: dict | None = None, progress: bool = True) -> dict:
    """Evaluate controllers on the held-out suite; returns ``{name: {metric: [per episode]}}`` and,
    with ``out``, writes ``out/evaluation.md`` and PNG plots."""
    from rvas_gym.controllers import make_controller

    if episodes < 1:
        raise ValueError("episodes must be >= 1")
    env = gym.make(env_id, **(env_kwargs or {}))
    results, traces = {}, {}
    try:
        bar = _bar(len(controllers) * episodes, progress)
        for name in controllers:
            ctrl = make_controller(name, env)
            rows = []
            for k in range(episodes):
                r = run_episode(env, ctrl, EVAL_SEED_BASE + k, max_steps, record=(k == 0))
                if k == 0:
                    traces[name] = r.pop("trace")
                rows.append(r)
                bar()
            results[name] = {m: [r[m] for r in rows] for m, _, _ in METRICS}
        bar(close=True)
    finally:
        env.close()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "evaluation.md").write_text(markdown_table(results, env_id, episodes, max_steps))
        _plots(results, traces, out)
    return results


def markdown_table(results: dict, env_id: str, episodes: int, max_steps: int | None) -> str:
    head = "| controller | " + " | ".join(label for _, label, _ in METRICS) + " |"
    lines = [
        f"Evaluation on `{env_id}`: {episodes} held-out episode(s) (seeds {EVAL_SEED_BASE}..{EVAL_SEED_BASE + episodes - 1})"
        + (f", at most {max_steps} steps each" if max_steps else "") + "; mean +- 95% CI.",
        "",
        head,
        "|" + "---|" * (len(METRICS) + 1),
    ]
    for name, res in results.items():
        cells = []
        for m, _, fmt in METRICS:
            mean, half = summarise(res[m])
            cells.append(fmt.format(mean) + ("" if not np.isfinite(half) else " +- " + fmt.format(half)))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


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
    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.2 * len(METRICS), 3.2))
    for ax, (m, label, _) in zip(axes, METRICS):
        means, halves = zip(*(summarise(results[n][m]) for n in names))
        ax.bar(range(len(names)), means, yerr=[h if np.isfinite(h) else 0 for h in halves], capsize=3)
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(names, rotation=30, ha="right", fontsize=7)
        ax.set_title(label, fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "metrics.png", dpi=110)
    plt.close(fig)
    for name, tr in traces.items():
        fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
        ax[0].plot(tr["t"], tr["v_cmd"], "k--", label="commanded")
        ax[0].plot(tr["t"], tr["v"], label="actual")
        ax[0].set_ylabel("speed (m/s)")
        ax[1].plot(tr["t"], tr["r_cmd"], "k--", label="commanded")
        ax[1].plot(tr["t"], tr["r"], label="actual")
        ax[1].set_ylabel("yaw rate (rad/s)")
        ax[2].plot(tr["t"], tr["slip"], lw=0.7)
        ax[2].set_ylabel("slip ratio per wheel")
        ax[2].set_ylim(-1, 1)
        ax[3].plot(tr["t"], tr["fz_true"][:, 0], "k", lw=0.8, label="true F_z, FL")
        ax[3].plot(tr["t"], tr["fz_est"][:, 0], lw=0.8, label="estimated F_z, FL")
        ax[3].set_ylabel("F_z (N)")
        ax[3].set_xlabel("t (s)")
        for a in (ax[0], ax[1], ax[3]):
            a.legend(fontsize=7)
        ax[0].set_title(f"{name}: episode seed {EVAL_SEED_BASE}")
        fig.tight_layout()
        fig.savefig(out / f"trace_{name.replace(':', '_').replace('/', '_')}.png", dpi=100)
        plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Evaluate controllers side by side on a held-out suite.")
    ap.add_argument("--controllers", nargs="+", default=["friction_circle", "equal_torque", "slip_pi"],
                    help="friction_circle, equal_torque, slip_pi, or sb3:PATH")
    ap.add_argument("--env", default="RVAS-v0")
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--max-steps", type=int, default=None, help="cut episodes at this many steps")
    ap.add_argument("--out", type=Path, default=Path("out/evaluation"))
    args = ap.parse_args(argv)
    try:
        res = evaluate(args.controllers, args.env, args.episodes, args.max_steps, args.out)
    except ValueError as e:
        ap.error(str(e))
    print(markdown_table(res, args.env, args.episodes, args.max_steps))
    print(f"wrote {args.out / 'evaluation.md'} and plots")
    return 0


if __name__ == "__main__":
    sys.exit(main())
