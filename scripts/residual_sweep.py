"""Summarise a residual-scale sweep: the validation learning curves of ``rvas-train`` runs that differ
only in ``--residual-scale``, against the heuristic's level on the same validation episodes.

    python scripts/residual_sweep.py --out docs/study-climb/residual-sweep \\
        runs/RVAS-Climb-v0/ppo-estimated-residual-rs0.3-s0 runs/RVAS-Climb-v0/ppo-estimated-residual-rs0.6-s0 ...

writes ``sweep.json`` (per run: its scale, steps, wall time, the validation curve, the best and the
last evaluation, the heuristic's reference) and ``sweep.png`` (the curves against steps).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def summarise(run: Path) -> dict:
    cfg = json.loads((run / "config.json").read_text())
    curve = json.loads((run / "learning_curve.json").read_text())
    scale = cfg["env_kwargs"].get("residual_scale", 0.3)
    return {"run": str(run), "env_id": cfg["env_id"], "residual_scale": scale, "seed": cfg["seed"],
            "timesteps": curve[-1]["timesteps"] if curve else 0, "wall_s": curve[-1]["wall_s"] if curve else None,
            "heuristic_validation": cfg["reference"]["friction_circle"],
            "curve": [{k: c[k] for k in ("timesteps", "wall_s", "mean_return", "ci95")} for c in curve],
            "best": max(curve, key=lambda c: c["mean_return"])["mean_return"] if curve else None,
            "last": curve[-1]["mean_return"] if curve else None,
            "provenance": cfg.get("provenance")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="rvas-train run folders")
    ap.add_argument("--out", type=Path, required=True, help="folder for sweep.json and sweep.png")
    args = ap.parse_args(argv)
    rows = sorted((summarise(r) for r in args.runs), key=lambda r: r["residual_scale"])
    if len({r["env_id"] for r in rows}) != 1:
        ap.error("the runs are on different env ids")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sweep.json").write_text(json.dumps(rows, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for r in rows:
        t = [c["timesteps"] for c in r["curve"]]
        m = [c["mean_return"] for c in r["curve"]]
        ax.plot(t, m, marker="o", label=f"residual scale {r['residual_scale']:g}")
    ax.axhline(rows[0]["heuristic_validation"], color="k", ls="--", lw=1, label="heuristic")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean return, validation episodes")
    ax.set_title(f"Residual PPO on {rows[0]['env_id']}, estimated observations, seed {rows[0]['seed']}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "sweep.png", dpi=110)
    for r in rows:
        print(f"scale {r['residual_scale']:g}: {r['timesteps']} steps, best {r['best']:.1f}, last {r['last']:.1f}, "
              f"heuristic {r['heuristic_validation']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
