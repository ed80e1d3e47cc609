"""The headroom of a task (``python -m rvas_gym.experiments.headroom``): how much better than the heuristic a
controller can do, measured before anything is trained on it.

On the held-out episodes (seeds from 10,000) it runs, side by side:

* ``oracle``: sampling MPC in the simulator from the true state
  (:class:`~rvas_gym.controllers.oracle.SamplingMPCOracle`), an upper-bound estimate;
* ``friction_circle:truth``: the heuristic fed the ground truth (what knowledge is worth);
* ``friction_circle``: the heuristic on the estimate (the baseline);
* ``equal_torque``, ``slip_pi``: the simpler baselines;
* ``constant:<u>``: the same torque ``u`` on every wheel, open loop (the cheapest bound),

and writes ``headroom.json`` (every episode's metrics) and ``headroom.md`` (the table of
:func:`rvas_gym.experiments.harness.markdown_table` with each controller's normalised score ``(R -
R_heuristic) / (R_oracle - R_heuristic)``, and the oracle's cost). Each (controller, episode) is
one job, fanned out over ``--workers`` processes and kept in ``jobs/`` as it finishes, so an
interrupted run resumes where it stopped.

Usage::

    python -m rvas_gym.experiments.headroom --env RVAS-Climb-v0 --episodes 10 --workers 2 --out docs/headroom/climb
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

DEFAULT_CONTROLLERS = ("oracle", "friction_circle:truth", "friction_circle", "equal_torque", "slip_pi",
                       "constant:0.3", "constant:0.6", "constant:1.0")


class ConstantTorque:
    """The same normalised torque on every wheel, whatever happens (open loop)."""

    def __init__(self, u: float):
        if not (isinstance(u, (int, float)) and -1.0 <= u <= 1.0):
            raise ValueError(f"a constant torque must lie in [-1, 1], got {u!r}")
        self.u = float(u)
        self.name = f"constant:{self.u:g}"

    def reset(self) -> None:
        pass

    def act(self, obs, info) -> np.ndarray:
        return np.full(6, self.u)


def _controller(name: str, env):
    if name.startswith("constant:"):
        return ConstantTorque(float(name.split(":", 1)[1]))
    from rvas_gym.controllers import make_controller

    return make_controller(name, env)


def run_job(env_id: str, name: str, seed: int, max_steps: int | None, env_kwargs: dict) -> dict:
    """One episode of controller ``name`` on ``env_id`` with ``seed``: :func:`rvas_gym.experiments.harness.run_episode`'s
    metrics, its wall time and, for the oracle, its plans and simulated vehicle-steps."""
    import gymnasium as gym

    import rvas_gym  # noqa: F401 - registers the ids
    from rvas_gym.experiments.harness import run_episode

    env = gym.make(env_id, **env_kwargs)
    try:
        ctrl = _controller(name, env)
        t0 = time.perf_counter()
        res = run_episode(env, ctrl, seed, max_steps)
        res["wall_s"] = time.perf_counter() - t0
        if hasattr(ctrl, "plans"):
            res["plans"], res["rollout_steps"] = ctrl.plans, ctrl.rollout_steps
            res["oracle"] = {k: getattr(ctrl, k) for k in ("horizon", "samples", "iterations", "elites", "replan",
                                                            "knots", "sigma0", "tail")}
            ctrl.close()
    finally:
        env.close()
    return res


def headroom(env_id: str, episodes: int = 10, controllers=DEFAULT_CONTROLLERS, out: Path | None = None,
             workers: int = 1, max_steps: int | None = None, env_kwargs: dict | None = None,
             progress: bool = True) -> dict:
    """Run every controller on episodes ``10,000 .. 10,000 + episodes - 1`` (module docstring);
    returns ``{controller: {metric: [per episode]}}``."""
    from rvas_gym.experiments.harness import METRICS, PROGRESS_METRICS, markdown_table
    from rvas_gym.experiments.seeds import EVAL_SEED_BASE

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    env_kwargs = dict(env_kwargs or {})
    jobs_dir = None if out is None else Path(out) / "jobs"
    if jobs_dir is not None:
        jobs_dir.mkdir(parents=True, exist_ok=True)
    metrics = [m for m, _, _ in METRICS + PROGRESS_METRICS]
    todo, done = [], {}
    for name in controllers:
        for k in range(episodes):
            key = (name, EVAL_SEED_BASE + k)
            path = None if jobs_dir is None else jobs_dir / f"{name.replace(':', '_')}-{key[1]}.json"
            record = json.loads(path.read_text()) if path is not None and path.is_file() else {}
            if all(m in record for m in metrics):
                done[key] = record
            else:  # not run yet, or recorded before a metric was added: run it
                todo.append((key, path))
    bar = None
    if progress and sys.stderr.isatty():
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), unit="episode", desc=f"headroom {env_id}")
        except ImportError:
            bar = None
    if todo:
        # the oracle's episodes first: they are the long ones
        todo.sort(key=lambda j: j[0][0] != "oracle")
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(run_job, env_id, key[0], key[1], max_steps, env_kwargs): (key, path)
                       for key, path in todo}
            for fut in as_completed(futures):
                key, path = futures[fut]
                res = fut.result()
                done[key] = res
                if path is not None:
                    path.write_text(json.dumps(res, indent=1))
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    results = {name: {m: [done[(name, EVAL_SEED_BASE + k)][m] for k in range(episodes)] for m in metrics + ["wall_s"]}
               for name in controllers}
    if out is not None:
        out = Path(out)
        table = markdown_table(results, env_id, episodes, max_steps, progress=True)
        cost = ""
        if "oracle" in controllers:
            o = [done[("oracle", EVAL_SEED_BASE + k)] for k in range(episodes)]
            cfg = o[0]["oracle"]
            cost = (f"\nOracle: CEM over torque sequences, horizon {cfg['horizon']} steps "
                    f"({cfg['horizon'] * 0.02:.2f} s), {cfg['samples']} samples x {cfg['iterations']} iterations, "
                    f"{cfg['elites']} elites, {cfg['knots']} knots, replanning every {cfg['replan']} steps; "
                    f"{np.mean([r['rollout_steps'] / r['steps'] for r in o]):.0f} simulated vehicle-steps per "
                    f"control step, {np.mean([r['wall_s'] for r in o]):.0f} s per episode here (the heuristic: "
                    f"{np.mean(results['friction_circle']['wall_s']) if 'friction_circle' in results else float('nan'):.1f} s).\n")
        (out / "headroom.md").write_text(table + cost)
        (out / "headroom.json").write_text(json.dumps({"env": env_id, "episodes": episodes, "env_kwargs": env_kwargs,
                                                       "results": results}, indent=1))
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="A task's headroom: the oracle, the truth-fed heuristic, the heuristic "
                                             "and the baselines on the held-out episodes.")
    ap.add_argument("--env", default="RVAS-Climb-v0", help="env id (default RVAS-Climb-v0)")
    ap.add_argument("--episodes", type=int, default=10, help="held-out episodes (seeds from 10,000)")
    ap.add_argument("--controllers", nargs="+", default=list(DEFAULT_CONTROLLERS), help="controllers to run")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes")
    ap.add_argument("--max-steps", type=int, default=None, help="cut each episode at this many steps")
    ap.add_argument("--out", type=Path, default=Path("out/headroom"), help="folder of headroom.md/json and jobs/")
    args = ap.parse_args(argv)
    headroom(args.env, args.episodes, args.controllers, args.out, args.workers, args.max_steps)
    print((args.out / "headroom.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
