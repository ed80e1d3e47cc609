"""The estimator's error budget as figures (``python -m rvas_gym.experiments.estimator_report``).

One 20 s drive of the RVAS on the ``rough`` terrain (seed 0; the torque of ``rvas-benchmark
--suite estimator``'s drives, weaving with a +-30% left-right difference so the vehicle turns), the
default sensors, and the estimator in its default configuration and with
``cornering_method="yaw"``. Writes one plot per estimated quantity (estimate against truth, the
front-left wheel, and the error's RMSE in the title) and ``figures.json`` with every quantity's
RMSE, bias and 95th percentile over all wheels after the first second. ``docs/estimator.md``
reads these figures.

Usage::

    python -m rvas_gym.experiments.estimator_report --out docs/estimator

With ``--env``, the error budget on a task instead (:func:`task_drive`): the heuristic (or
``--controller``) drives the task's held-out episodes, and every quantity the controllers read
(loads, forces, slip, body speed, the friction estimate) is compared with the truth per control
step, one plot per quantity through one episode::

    python -m rvas_gym.experiments.estimator_report --env RVAS-Climb-v0 --episodes 10 --plot-episode 5 --out docs/estimator/climb
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

QUANTITIES = {
    "slip_ratio": ("slip ratio", "-"),
    "slip_angle": ("slip angle", "rad"),
    "longitudinal_force": ("longitudinal force F_x", "N"),
    "lateral_force": ("lateral force F_y", "N"),
    "vertical_force": ("vertical force F_z", "N"),
    "omega": ("wheel speed", "rad/s"),
}


def drive(terrain: str = "rough", seconds: float = 20.0, seed: int = 0) -> dict:
    """Truth and the two estimators' outputs per sample of the drive (arrays keyed by quantity)."""
    from rvas_gym.experiments.drives import weave_command
    from rvas_gym.estimation import Estimator, EstimatorConfig
    from rvas_gym.sensors import SensorSuite, default_config
    from rvas_gym.sim.world import World

    ests = {"default": Estimator("rvas", default_config()),
            "yaw": Estimator("rvas", default_config(), EstimatorConfig(cornering_method="yaw"))}
    suite = SensorSuite("rvas", default_config(), seed=seed)
    rec: dict = {"time": [], "truth": {q: [] for q in QUANTITIES}, "speed": [], "speed_est": []}
    for name in ests:
        rec[name] = {q: [] for q in QUANTITIES}
    with World("rvas", terrain, seed=seed) as w:
        for k in range(int(round(seconds / w.control_dt))):
            t = k * w.control_dt
            u = weave_command(t)
            for tr in w.step_sampled(u, 2):
                r = suite.sample(tr, u)
                rec["time"].append(tr.time)
                for q in QUANTITIES:
                    rec["truth"][q].append(np.array(getattr(tr, q), float))
                rec["speed"].append(tr.velocity[0])
                for name, est in ests.items():
                    e = est.update(r)
                    for q in QUANTITIES:
                        rec[name][q].append(np.array(getattr(e, q), float))
                    if name == "default":
                        rec["speed_est"].append(e.velocity[0])
            if not w.on_terrain():
                break
    out = {"time": np.array(rec["time"]), "speed": np.array(rec["speed"]), "speed_est": np.array(rec["speed_est"])}
    for key in ("truth", "default", "yaw"):
        out[key] = {q: np.array(v) for q, v in rec[key].items()}
    return out


def figures(d: dict) -> dict:
    """RMSE, bias and 95th percentile of each quantity's error after 1 s, with the truth's RMS."""
    from rvas_gym.estimation.metrics import error_stats

    late = d["time"] > 1.0
    res = {}
    for name in ("default", "yaw"):
        res[name] = {}
        for q in QUANTITIES:
            err = (d[name][q] - d["truth"][q])[late]
            s = error_stats(err)
            s["truth_rms"] = float(np.sqrt(np.mean(d["truth"][q][late] ** 2)))
            res[name][q] = s
    res["speed"] = error_stats((d["speed_est"] - d["speed"])[late])
    return res


def plot(d: dict, res: dict, out: Path) -> list[Path]:
    t = d["time"]
    paths = []
    for q, (label, unit) in QUANTITIES.items():
        lines = [(d["default"][q][:, 0], "tab:blue", f"estimate (RMSE {res['default'][q]['rmse']:.3g} {unit})")]
        if q in ("slip_angle", "lateral_force"):
            lines.append((d["yaw"][q][:, 0], "tab:orange",
                          f"cornering_method='yaw' (RMSE {res['yaw'][q]['rmse']:.3g} {unit})"))
        title = f"{label}, front-left wheel, rough terrain (truth RMS {res['default'][q]['truth_rms']:.3g} {unit})"
        paths.append(_figure(t, d["truth"][q][:, 0], lines, f"{label} ({unit})", title, out / f"{q}.png"))
    return paths


def _figure(t, truth, lines, ylabel: str, title: str, path: Path, title_size: float | None = None) -> Path:
    """One estimate-against-truth figure: the truth in black, then ``(values, colour, label)`` lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(t, truth, "k", lw=1.0, label="truth")
    for values, colour, label in lines:
        ax.plot(t, values, colour, lw=0.7, alpha=0.8, label=label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=title_size)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


TASK_QUANTITIES = {**QUANTITIES, "speed": ("body speed v_x", "m/s"), "friction": ("friction estimate", "-")}
"""What the controllers read on a task: the estimator's quantities, the body speed and the online
friction estimate of the observation (against the truth's grip under each wheel)."""


def task_drive(env_id: str, episodes: int = 10, controller: str = "friction_circle", max_steps: int | None = None,
               seed_base: int = 10_000) -> dict:
    """Estimate against truth on a task's held-out episodes, driven by ``controller``: per control
    step and wheel, each quantity of :data:`TASK_QUANTITIES` (arrays ``(steps, 6)``; the speed is one
    column repeated), the episode index and time."""
    import gymnasium as gym

    import rvas_gym  # noqa: F401
    from rvas_gym.controllers import make_controller
    from rvas_gym.envs.observations import decode

    env = gym.make(env_id)
    rec = {"truth": {q: [] for q in TASK_QUANTITIES}, "estimate": {q: [] for q in TASK_QUANTITIES},
           "episode": [], "time": []}
    try:
        ctrl = make_controller(controller, env)
        params = env.unwrapped.params
        for k in range(episodes):
            obs, info = env.reset(seed=seed_base + k)
            ctrl.reset()
            n = 0
            while True:
                obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
                n += 1
                t, e = info["truth"], info["estimate"]
                o = decode(obs["policy"] if isinstance(obs, dict) else obs, params)
                for q in QUANTITIES:
                    rec["truth"][q].append(np.asarray(t[q], float))
                    rec["estimate"][q].append(np.asarray(e[q], float))
                rec["truth"]["speed"].append(np.full(6, t["velocity"][0]))
                rec["estimate"]["speed"].append(np.full(6, e["velocity"][0]))
                rec["truth"]["friction"].append(np.asarray(t["mu"], float))
                rec["estimate"]["friction"].append(np.asarray(o["friction_estimate"], float))
                rec["episode"].append(k)
                rec["time"].append(n * env.unwrapped.dt)
                if term or trunc or (max_steps is not None and n >= max_steps):
                    break
    finally:
        env.close()
    out = {"env": env_id, "controller": controller, "episode": np.array(rec["episode"]), "time": np.array(rec["time"]),
           "static_load": float(env.unwrapped.params.static_wheel_loads().mean())}
    for key in ("truth", "estimate"):
        out[key] = {q: np.array(v) for q, v in rec[key].items()}
    return out


def task_figures(d: dict) -> dict:
    """Each quantity's error statistics after the first second of every episode
    (:func:`rvas_gym.estimation.metrics.error_stats`), with the truth's RMS; the vertical force's RMSE
    also as a share of the static load."""
    from rvas_gym.estimation.metrics import error_stats

    late = d["time"] > 1.0
    res = {}
    for q in TASK_QUANTITIES:
        err = (d["estimate"][q] - d["truth"][q])[late]
        st = error_stats(err)
        st["truth_rms"] = float(np.sqrt(np.mean(d["truth"][q][late] ** 2)))
        st["rmse_over_truth_rms"] = st["rmse"] / st["truth_rms"] if st["truth_rms"] > 0 else float("nan")
        res[q] = st
    res["vertical_force"]["rmse_over_static_load"] = res["vertical_force"]["rmse"] / d["static_load"]
    return res


def task_plot(d: dict, res: dict, out: Path, episode: int = 0) -> list[Path]:
    """One figure per quantity: estimate against truth of the front-left wheel through ``episode``."""
    rows = d["episode"] == episode
    t = d["time"][rows]
    paths = []
    for q, (label, unit) in TASK_QUANTITIES.items():
        lines = [(d["estimate"][q][rows, 0], "tab:blue", f"estimate (RMSE over all episodes {res[q]['rmse']:.3g} {unit})")]
        title = f"{label}, front-left wheel, {d['env']} episode {10_000 + episode}, {d['controller']}"
        paths.append(_figure(t, d["truth"][q][rows, 0], lines, f"{label} ({unit})", title, out / f"{q}.png", 9))
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="The estimator's error budget: estimate against truth on a rough drive.")
    ap.add_argument("--out", type=Path, default=Path("out", "estimator"), help="output folder (default out/estimator)")
    ap.add_argument("--terrain", default="rough", help="terrain kind (default rough)")
    ap.add_argument("--env", default=None, help="instead of the drive: a task's held-out episodes (e.g. RVAS-Climb-v0)")
    ap.add_argument("--episodes", type=int, default=10, help="with --env: episodes from seed 10,000 (default 10)")
    ap.add_argument("--plot-episode", type=int, default=0, help="with --env: the episode plotted (default 0)")
    ap.add_argument("--controller", default="friction_circle", help="with --env: who drives (default the heuristic)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.env is not None:
        d = task_drive(args.env, args.episodes, args.controller)
        res = task_figures(d)
        task_plot(d, res, args.out, args.plot_episode)
        (args.out / "figures.json").write_text(json.dumps({"env": args.env, "episodes": args.episodes,
                                                           "controller": args.controller, "figures": res}, indent=1))
        for q, st in res.items():
            print(f"  {q:20s} RMSE {st['rmse']:10.4g}  bias {st['bias']:10.4g}  truth RMS {st['truth_rms']:10.4g}  "
                  f"RMSE/RMS {st['rmse_over_truth_rms']:.3f}")
        print(f"wrote {args.out}")
        return 0
    d = drive(args.terrain)
    res = figures(d)
    plot(d, res, args.out)
    (args.out / "figures.json").write_text(json.dumps(res, indent=1))
    for name in ("default", "yaw"):
        print(name)
        for q, s in res[name].items():
            print(f"  {q:20s} RMSE {s['rmse']:10.4g}  bias {s['bias']:10.4g}  truth RMS {s['truth_rms']:10.4g}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
