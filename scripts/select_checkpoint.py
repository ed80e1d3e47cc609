"""Pick a training run's model on a larger validation set than training's own evaluations used.

    python scripts/select_checkpoint.py RUN --from-step 3000000 --every 200000 --episodes 10 \\
        --out docs/study-softsoil/torque-s0-selection

``rvas-train`` keeps as ``best/`` the model of its best held-out evaluation, over ``--eval-episodes``
validation episodes (4 by default). Where the episodes' returns spread widely, the best of many
such small evaluations is mostly the luckiest: a model chosen that way can score well below what
its evaluation said on the test suite. This script evaluates the run's checkpoints (``checkpoints/
rl_model_<n>_steps.zip``, each with its own normaliser) from ``--from-step`` on, one every
``--every`` steps, and the friction-circle heuristic, on ``--episodes`` validation episodes
(``rvas_gym.experiments.seeds.VALIDATION_SEED_BASE + k``: never the test suite's), and copies the
checkpoint of the highest mean return to ``RUN/best-selected/`` (``model.zip``,
``vecnormalize.pkl``). Writes ``selection.json`` (every episode's return per checkpoint, kept as
each finishes, so an interrupted run resumes) and ``selection.png`` (mean return against steps,
95% bootstrap intervals, the heuristic's level).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from pathlib import Path

import numpy as np

from rvas_gym.experiments.harness import bootstrap_ci, evaluate_controller
from rvas_gym.experiments.seeds import VALIDATION_SEED_BASE


def checkpoints(run: Path) -> dict[int, Path]:
    """``{step: zip}`` of the run's checkpoints."""
    out = {}
    for p in (run / "checkpoints").glob("rl_model_*_steps.zip"):
        m = re.fullmatch(r"rl_model_(\d+)_steps", p.stem)
        if m:
            out[int(m.group(1))] = p
    return dict(sorted(out.items()))


def pick(steps: list[int], start: int, every: int) -> list[int]:
    """The checkpoints nearest to ``start, start + every, ...`` (each once)."""
    if not steps:
        return []
    chosen, target = [], start
    while target <= steps[-1] + every // 2:
        near = min(steps, key=lambda s: abs(s - target))
        if abs(near - target) <= every // 2 and near not in chosen:
            chosen.append(near)
        target += every
    return chosen


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--from-step", type=int, default=0)
    ap.add_argument("--every", type=int, default=200_000)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    run = args.run.resolve()
    cfg_path = run / "config.json"
    if not cfg_path.is_file():
        print(f"select_checkpoint: {run} holds no config.json: not an rvas-train run", file=sys.stderr)
        return 2
    if args.episodes < 2 or args.every < 1:
        print("select_checkpoint: --episodes must be at least 2 and --every positive", file=sys.stderr)
        return 2
    cfg = json.loads(cfg_path.read_text())
    env_id = cfg["env_id"]
    ckpts = checkpoints(run)
    steps = pick(list(ckpts), args.from_step, args.every)
    if not steps:
        print(f"select_checkpoint: no checkpoint in {run / 'checkpoints'} from step {args.from_step}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "selection.json"
    done = json.loads(path.read_text()) if path.is_file() else {}
    if done and (done.get("env") != env_id or done.get("episodes") != args.episodes or done.get("run") != str(run)):
        print(f"select_checkpoint: {path} is of another selection (run, env or episodes); remove it first",
              file=sys.stderr)
        return 2
    done.update({"env": env_id, "run": str(run), "episodes": args.episodes, "seed_base": VALIDATION_SEED_BASE})
    results = done.setdefault("returns", {})
    jobs = [("friction_circle", "friction_circle")] + [(str(s), f"sb3:{ckpts[s]}") for s in steps]
    for key, name in jobs:
        if key in results:
            continue
        _, res, _ = evaluate_controller(name, env_id, args.episodes, env_kwargs=None, seed_base=VALIDATION_SEED_BASE)
        results[key] = res["return"]
        path.write_text(json.dumps(done, indent=1))
        m, lo, hi = bootstrap_ci(res["return"])
        print(f"{key}: {m:.1f} [{lo:.1f}, {hi:.1f}]", flush=True)
    scored = {int(k): np.mean(v) for k, v in results.items() if k != "friction_circle"}
    best = max(scored, key=scored.get)
    done["selected_step"] = best
    done["selected_mean"] = float(scored[best])
    path.write_text(json.dumps(done, indent=1))
    dst = run / "best-selected"
    dst.mkdir(exist_ok=True)
    shutil.copyfile(ckpts[best], dst / "model.zip")
    shutil.copyfile(ckpts[best].parent / f"rl_model_vecnormalize_{best}_steps.pkl", dst / "vecnormalize.pkl")
    _plot(results, args.out / "selection.png", env_id, args.episodes, best)
    print(f"selected: step {best}, mean validation return {scored[best]:.1f} over {args.episodes} episodes; "
          f"copied to {dst}")
    return 0


def _plot(results: dict, path: Path, env_id: str, episodes: int, best: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs = sorted(int(k) for k in results if k != "friction_circle")
    cis = np.array([bootstrap_ci(results[str(x)]) for x in xs])
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.errorbar(np.array(xs) / 1e6, cis[:, 0], yerr=[cis[:, 0] - cis[:, 1], cis[:, 2] - cis[:, 0]], fmt="o-",
                capsize=3, label="checkpoint")
    h = bootstrap_ci(results["friction_circle"])
    ax.axhline(h[0], color="k", ls="--", label="friction-circle heuristic")
    ax.axhspan(h[1], h[2], color="k", alpha=0.1)
    ax.axvline(best / 1e6, color="C2", ls=":", label=f"selected ({best / 1e6:.2f}M)")
    ax.set_xlabel("training steps (millions)")
    ax.set_ylabel(f"mean return, {episodes} validation episodes")
    ax.set_title(f"{env_id}: checkpoints on the validation seeds (95% bootstrap)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
