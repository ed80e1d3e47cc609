"""Sweep the upper layer's time constants on the validation episodes.

    python scripts/tune_upper_layer.py [--episodes 10] [--controller friction_circle] [--workers 2]
        [--tasks RVAS-Traction-v0 ...] [--tau-v 0.5 0.3 ...] [--tau-r 0.3 0.2 ...] [--test]

:class:`rvas_gym.allocation.UpperLayer`'s PI loops settle in about ``tau_v`` (speed) and ``tau_r``
(yaw rate) seconds; the heuristic and both baselines share it. For each task and each pair
``(tau_v, tau_r)`` of the grid this runs ``--controller`` on the training's validation episodes
(seeds ``rvas_gym.experiments.seeds.VALIDATION_SEED_BASE + k``: disjoint from the training seeds and from
the test suite that the study reports, so that choosing the defaults here does not tune them on
the test suite) and prints each pair's mean return and speed and yaw-rate RMSE, best first per
task. ``--test`` runs the test suite (``rvas_gym.experiments.seeds.EVAL_SEED_BASE``) instead, to report the
chosen pair there. The defaults :data:`rvas_gym.allocation.TAU_V` and ``TAU_R`` came from this sweep.
"""

import argparse
import itertools
from concurrent.futures import ProcessPoolExecutor

import numpy as np

DEFAULT_TASKS = ("RVAS-Traction-v0", "RVAS-SkidSteer-v0", "RVAS-v0")


def _run(job: tuple) -> tuple:
    import gymnasium as gym

    import rvas_gym  # noqa: F401
    from rvas_gym.controllers import make_controller
    from rvas_gym.experiments.harness import run_episode

    env_id, controller, tau_v, tau_r, seeds = job
    env = gym.make(env_id)
    try:
        ctrl = make_controller(controller, env, tau_v=tau_v, tau_r=tau_r)
        rows = [run_episode(env, ctrl, s) for s in seeds]
    finally:
        env.close()
    return job, {k: float(np.mean([r[k] for r in rows])) for k in ("return", "speed_rmse", "yaw_rmse")}


def main(argv=None) -> int:
    from rvas_gym.experiments.seeds import EVAL_SEED_BASE
    from rvas_gym.experiments.seeds import VALIDATION_SEED_BASE

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", nargs="+", default=list(DEFAULT_TASKS))
    ap.add_argument("--controller", default="friction_circle", help="friction_circle, equal_torque or slip_pi")
    ap.add_argument("--tau-v", nargs="+", type=float, default=[0.5, 0.3, 0.2, 0.15, 0.1])
    ap.add_argument("--tau-r", nargs="+", type=float, default=[0.3, 0.2, 0.12, 0.08])
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--test", action="store_true", help="the test suite instead of the validation episodes")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        ap.error("--episodes and --workers must be positive")
    if any(t <= 0 for t in args.tau_v + args.tau_r):
        ap.error("time constants must be positive")
    base = EVAL_SEED_BASE if args.test else VALIDATION_SEED_BASE
    seeds = list(range(base, base + args.episodes))
    jobs = [(task, args.controller, tv, tr, seeds)
            for task, tv, tr in itertools.product(args.tasks, args.tau_v, args.tau_r)]
    results = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for k, (job, res) in enumerate(pool.map(_run, jobs), 1):
            results[job[:4]] = res
            print(f"[{k}/{len(jobs)}] {job[0]} tau_v {job[2]} tau_r {job[3]}: return {res['return']:.1f}", flush=True)
    suite = "test" if args.test else "validation"
    print(f"\n{args.controller} on {args.episodes} {suite} episodes (seeds {base}..{base + args.episodes - 1})\n")
    print("| task | tau_v (s) | tau_r (s) | return | speed RMSE (m/s) | yaw-rate RMSE (rad/s) |")
    print("|---|---|---|---|---|---|")
    for task in args.tasks:
        rows = sorted(((k, v) for k, v in results.items() if k[0] == task), key=lambda kv: -kv[1]["return"])
        for (_, _, tv, tr), r in rows:
            print(f"| {task} | {tv:g} | {tr:g} | {r['return']:,.1f} | {r['speed_rmse']:.3f} | {r['yaw_rmse']:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
