"""Time this checkout against another one (a git worktree of an earlier commit), alternating, in one run.

The machine's speed varies from run to run, so a speed-up is a ratio against a peer measured in the
same run. Each round runs the same suites in a fresh process of each checkout (``PYTHONPATH`` points
at it, so its own code and its own built extensions run) and the rounds alternate which goes first.

    git worktree add /tmp/base <commit> && (cd /tmp/base && python setup.py build_ext --inplace)
    python scripts/speed_against.py /tmp/base --rounds 2 --out out/speed.json

Suites: ``env`` (``rvas-benchmark --suite env``: RVAS-v0 steps per second and the physics floor),
``vector`` (the vector env per env step at N = 1, 16 against its floor, and the single env), and
``train`` (SB3 PPO with updates, 32 envs in 2 processes: torque, residual, and torque at
``physics_hz=200``). Do not run anything else meanwhile: the machine has two cores.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

PROBE = r"""
import functools, json, sys
import rvas_gym.envs
try:
    from rvas_gym.experiments import benchmark as b
except ImportError:  # a checkout from before the commands moved to rvas_gym.experiments
    from rvas_gym import benchmark as b
which = sys.argv[1]
if which == "env":
    out = b.suite_env(repeats=3)
elif which == "vector":
    out = b.suite_vector(repeats=3, sizes=(1, 16))
else:
    kw = json.loads(which.split(":", 1)[1])
    make = rvas_gym.envs.make_sb3_vec_env
    rvas_gym.envs.make_sb3_vec_env = functools.partial(make, **kw)  # an older suite_train has no env_kwargs
    out = b.suite_train(timesteps=16384)
    out["env_kwargs"] = kw
print("RESULT " + json.dumps(out))
"""

SUITES = ("env", "vector", 'train:{}', 'train:{"action_mode": "residual"}', 'train:{"physics_hz": 200}')


def run(tree: Path, suite: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    p = subprocess.run([sys.executable, "-c", PROBE, suite], cwd=tree, env=env, capture_output=True, text=True,
                       timeout=1800)
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
    if p.returncode != 0 or not line:
        raise RuntimeError(f"{tree} {suite} failed:\n{p.stderr[-2000:]}")
    return json.loads(line[-1][7:])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("base", type=Path, help="the other checkout (its extensions built in place)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--suites", nargs="+", default=list(SUITES))
    ap.add_argument("--out", type=Path)
    ap.add_argument("--ant", type=Path, help="a folder holding gym 0.26 (scripts/peer_ant.py): AntBulletEnv-v0 "
                                             "joins each round as the single env's peer")
    args = ap.parse_args(argv)
    trees = {"base": args.base.resolve(), "this": HERE}
    results: dict = {k: {s: [] for s in args.suites} for k in trees}
    results["ant"] = []
    for r in range(args.rounds):
        order = list(trees) if r % 2 == 0 else list(trees)[::-1]
        if args.ant:
            p = subprocess.run([sys.executable, str(HERE / "scripts" / "peer_ant.py")], capture_output=True, text=True,
                               env=dict(os.environ, PYTHONPATH=str(args.ant)), timeout=600)
            line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
            if not line:
                raise RuntimeError(f"peer_ant.py failed:\n{p.stderr[-2000:]}")
            results["ant"].append(json.loads(line[-1][7:].replace("'", '"')))
            print(f"round {r} AntBulletEnv-v0: {results['ant'][-1]}", flush=True)
        for suite in args.suites:
            for k in order:
                res = run(trees[k], suite)
                results[k][suite].append(res)
                print(f"round {r} {suite:40s} {k}: {json.dumps(_headline(suite, res))}", flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"trees": {k: str(v) for k, v in trees.items()}, "results": results},
                                       indent=1) + "\n")
    return 0


def _headline(suite: str, res: dict) -> dict:
    if suite == "env":
        return {k: round(res[k], 3) for k in ("steps_per_s", "real_time_factor", "physics_floor_steps_per_s",
                                              "ratio_to_floor")}
    if suite == "vector":
        return {k: {"env_steps_per_s": round(v["env_steps_per_s"], 1), "time_per_floor": round(v["time_per_floor"], 3)}
                for k, v in res.items()}
    return {"env_steps_per_s_with_updates": round(res["env_steps_per_s_with_updates"], 1),
            "rollout_share": round(res["rollout_share"], 3)}


if __name__ == "__main__":
    sys.exit(main())
