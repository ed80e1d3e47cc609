"""The estimator's error budget as figures (``python -m rvas_gym.estimator_report``).

One 20 s drive of the RVAS on the ``rough`` terrain (seed 0; the torque of ``rvas-benchmark
--suite estimator``'s drives, weaving with a +-30% left-right difference so the vehicle turns), the
default sensors, and the estimator in its default configuration and with
``cornering_method="yaw"``. Writes one plot per estimated quantity (estimate against truth, the
front-left wheel, and the error's RMSE in the title) and ``figures.json`` with every quantity's
RMSE, bias and 95th percentile over all wheels after the first second. ``docs/estimator.md``
reads these figures.

Usage::

    python -m rvas_gym.estimator_report --out docs/estimator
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
    from rvas_gym.benchmark import weave_command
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = d["time"]
    paths = []
    for q, (label, unit) in QUANTITIES.items():
        fig, ax = plt.subplots(figsize=(8, 3.2))
        ax.plot(t, d["truth"][q][:, 0], "k", lw=1.0, label="truth")
        ax.plot(t, d["default"][q][:, 0], "tab:blue", lw=0.7, alpha=0.8,
                label=f"estimate (RMSE {res['default'][q]['rmse']:.3g} {unit})")
        if q in ("slip_angle", "lateral_force"):
            ax.plot(t, d["yaw"][q][:, 0], "tab:orange", lw=0.7, alpha=0.8,
                    label=f"cornering_method='yaw' (RMSE {res['yaw'][q]['rmse']:.3g} {unit})")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{label} ({unit})")
        ax.set_title(f"{label}, front-left wheel, rough terrain (truth RMS {res['default'][q]['truth_rms']:.3g} {unit})")
        ax.legend(fontsize=8, loc="upper right")
        fig.tight_layout()
        p = out / f"{q}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="The estimator's error budget: estimate against truth on a rough drive.")
    ap.add_argument("--out", type=Path, default=Path("out", "estimator"), help="output folder (default out/estimator)")
    ap.add_argument("--terrain", default="rough", help="terrain kind (default rough)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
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
