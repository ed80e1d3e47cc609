"""Score a trained policy against the heuristic on a task's held-out test suite, as the study reports it.

Runs ``rvas_gym.experiments.evaluate.evaluate`` on the test episodes (seeds from 10,000) for the friction-circle
heuristic and the policy, then reports per controller the mean return, progress and success, the
policy's paired difference from the heuristic (95% bootstrap interval over episodes) and, where
``docs/headroom/<task>/headroom.json`` holds the oracle on the same episodes, the normalised score
``(R - R_heuristic) / (R_oracle - R_heuristic)`` with its paired interval.

    python scripts/score_policy.py --env RVAS-SoftSoil-v0 --policy runs/RVAS-SoftSoil-v0/ppo-estimated-torque-s0/best/model.zip \\
        --headroom docs/headroom/softsoil/headroom.json --out docs/study-softsoil/torque-s0/test_suite.json

The JSON holds every per-episode metric of both controllers and the summary.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from rvas_gym.experiments.harness import bootstrap_ci, normalised_score
from rvas_gym.experiments.evaluate import evaluate


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", required=True)
    ap.add_argument("--policy", required=True, type=Path, help="an rvas-train model.zip (its normaliser beside it)")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--headroom", type=Path, help="headroom.json of the same env and episodes (the oracle)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    policy = f"sb3:{args.policy}"
    res = evaluate(["friction_circle", policy], args.env, args.episodes, None, args.out.parent / "evaluation")
    names = list(res)
    heur, pol = res[names[0]], res[names[1]]
    summary = {}
    for name, r in res.items():
        summary[name] = {k: bootstrap_ci(r[k]) for k in ("return", "progress_m", "success", "energy_per_m") if k in r}
    d = np.asarray(pol["return"]) - np.asarray(heur["return"])
    summary["paired_return_vs_heuristic"] = bootstrap_ci(d)
    if "progress_m" in pol:
        summary["paired_progress_m_vs_heuristic"] = bootstrap_ci(np.asarray(pol["progress_m"]) - np.asarray(heur["progress_m"]))
    if args.headroom:
        oracle = json.loads(args.headroom.read_text())
        if oracle["env"] != args.env or oracle["episodes"] != args.episodes:
            ap.error(f"{args.headroom} is of {oracle['env']} over {oracle['episodes']} episodes")
        o = oracle["results"]["oracle"]["return"]
        summary["oracle_return"] = float(np.mean(o))
        summary["normalised_score"] = normalised_score(pol["return"], heur["return"], o)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"env": args.env, "episodes": args.episodes, "policy": str(args.policy),
                                    "controllers": names, "metrics": res, "summary": summary}, indent=1,
                                   default=float) + "\n")
    for k, v in summary.items():
        print(k, json.dumps(v, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
