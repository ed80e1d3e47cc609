"""The headline study (``rvas-study``, ``python -m rvas_gym.experiments.study``): policies trained on the
estimator's output against the friction-circle heuristic, run as Ray Tune trials.

::

    rvas-study                                   # rows 1-2 on both tasks, 3 seeds, locally
    rvas-study --rows 1 2 3 4 5 6 --seeds 5      # the whole grid
    rvas-study --address auto                    # on a running Ray cluster (ray start --head ...)
    rvas-study --report                          # only rewrite docs/results.md from what has finished

**Rows** (each a set of configurations; every policy is SB3 PPO with
``rvas_gym/agents/hyperparams/ppo.yml``):

1. ``residual``: PPO on estimated observations, acting as a residual on the friction-circle
   heuristic (``action_mode="residual"``), against the heuristic itself, equal torque and slip PI
   (the *baselines*, evaluated once per task).
2. ``residual-ground-truth``: the same PPO observing the simulator's ground truth instead of the
   estimate (the heuristic underneath keeps the estimate): what the estimator costs the policy.
3. ``plain``: PPO commanding the torques itself, on estimated observations.
4. ``residual-asymmetric``: the row-1 policy with an asymmetric critic
   (:class:`rvas_gym.policies.AsymmetricActorCriticPolicy`: the value network also sees the
   ground-truth vector, the actor does not).
5. Robustness: every finished policy and the baselines evaluated again with the sensor noise doubled
   (``sensor_noise=2``) and with the vehicle 20% heavier on 20% less friction than the estimator
   and the heuristic assume (``domain_randomization`` fixed at mass x1.2, mu x0.8).
6. ``residual-curriculum``: the row-1 policy trained with the terrain curriculum (``rvas-train
   --curriculum``: eased terrain first, harder as the policy reaches the heuristic's return on
   the validation episodes at the current difficulty).

**Trials.** One Ray Tune trial per (task, configuration, training seed), plus one per (task,
baseline controller); ``--seeds`` training seeds (0, 1, ...) per configuration. The grid is
ordered seed-major (every configuration's seed 0 first), headline rows first, so that an
interrupted study has the most to show. A trial reserves ``--cpus-per-trial`` CPUs (default 2: its
two environment worker processes), so a 2-core machine runs one at a time and a cluster as many as
it has room for.

**Artefacts** go to ``--out`` (default ``runs/study/<name>``), one folder per trial,
``<task>/ppo-<obs>-<action>[-privileged][-curriculum]-s<seed>/`` as ``rvas-train`` writes it (model, normaliser,
``config.json``, learning curve, checkpoints, TensorBoard logs), plus ``test.json``: the best
model's metrics on the held-out test suite (``rvas-evaluate``'s seeds from
:data:`~rvas_gym.experiments.seeds.EVAL_SEED_BASE`, disjoint from the validation seeds that chose the best
model), one entry per scenario. Baselines write ``<task>/baselines/<controller>.json``.

**Resuming.** Run the same command again: a trial whose ``test.json`` holds every scenario it needs
is skipped, a trial interrupted in training goes on from its last checkpoint (``rvas-train
--resume``: step counter, optimizer and normaliser restored), and one that trained but was not
evaluated is only evaluated. Raising ``--timesteps`` continues finished runs. Ray Tune's own
experiment records go to ``<out>/ray``.

**A Ray cluster.** ``--address`` connects to one (``ray start --head`` on one machine, ``ray start
--address=HEAD:6379`` on the others, then ``rvas-study --address auto`` on the head). The trial
folders are written by whichever machine runs the trial, so ``--out`` must be a path every machine
sees (a shared file system mounted at the same path), and every machine needs the same checkout
installed (``make install``).

**The record.** Each finished trial's results (``config.json``, ``learning_curve.json``, ``test.json``,
and each baseline's JSON: tens of kB) are copied into ``docs/results/trials/`` in the same layout,
which is committed: the report is written from it, so it outlives the trial folders. A trial
rerun after a change to the code replaces its record.

**The report.** :func:`write_report` turns whatever has finished into ``docs/results.md`` (tables of
each task's metrics with 95% two-level bootstrap intervals over training seeds and episodes, the
goals checked, throughput and the wall time to reach the heuristic) and its plots in
``docs/results/`` (learning curves against steps and wall time with the heuristic's level, and the
metrics per controller). The study rewrites it after every finished trial.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from rvas_gym.experiments.harness import METRICS, bootstrap_ci
from rvas_gym.experiments.seeds import EVAL_SEED_BASE
from rvas_gym.sensors import CHANNELS

STUDY_ENV_IDS = ("RVAS-Traction-v0", "RVAS-SkidSteer-v0")
"""The environment ids the study runs by default (``--tasks``); the tasks themselves are
:data:`rvas_gym.envs.tasks.TASKS`."""
CONFIGS: dict[str, dict[str, Any]] = {
    "residual": {"obs_mode": "estimated", "action_mode": "residual"},
    "residual-ground-truth": {"obs_mode": "ground_truth", "action_mode": "residual"},
    "plain": {"obs_mode": "estimated", "action_mode": "torque"},
    "residual-asymmetric": {"obs_mode": "estimated", "action_mode": "residual", "privileged": True},
    "residual-curriculum": {"obs_mode": "estimated", "action_mode": "residual", "curriculum": True},
}
"""Each policy configuration: the env options it trains and is evaluated in (``curriculum``: the
training's terrain curriculum, ``rvas-train --curriculum``)."""
ROWS: dict[int, tuple[str, ...]] = {1: ("residual",), 2: ("residual-ground-truth",), 3: ("plain",),
                                    4: ("residual-asymmetric",), 5: (), 6: ("residual-curriculum",)}
BASELINES = ("friction_circle", "equal_torque", "slip_pi")
SCENARIOS: dict[str, dict[str, Any]] = {
    "nominal": {},
    "noise_x2": {"sensor_noise": 2.0},
    "mismatch": {"domain_randomization": {"mass": (1.2, 1.2), "mu": (0.8, 0.8)}},
    "faults": {"sensor_faults": {c: {"dropout": 0.1} for c in CHANNELS}
               | {"ground_speed": {"dropout": 0.1, "bias": (5.0, 0.0), "start": 6.0, "duration": 0.6}}},
}
"""Test conditions: ``nominal``; row 5's doubled sensor noise, a vehicle 20% heavier on 20% less
friction than the estimator and the heuristic assume, and sensor faults (``sensor_faults``: 10% of
every channel's samples lost, and a 0.6 s burst of ground speed 5 m/s too fast at 6 s)."""
LABELS = {"friction_circle": "friction-circle heuristic", "equal_torque": "equal torque", "slip_pi": "slip PI",
          "residual": "PPO residual, estimated obs", "residual-ground-truth": "PPO residual, ground-truth obs",
          "plain": "PPO plain, estimated obs", "residual-asymmetric": "PPO residual, asymmetric critic",
          "residual-curriculum": "PPO residual, terrain curriculum"}


def trial_name(config: str, seed: int) -> str:
    """The trial folder's name, as ``rvas-train``'s default (``ppo-<obs>-<action>[-privileged]-s<seed>``;
    ``-curriculum`` before the seed for a curriculum's run)."""
    kw = CONFIGS[config]
    return (f"ppo-{kw['obs_mode']}-{kw['action_mode']}{'-privileged' if kw.get('privileged') else ''}"
            f"{'-curriculum' if kw.get('curriculum') else ''}-s{seed}")


def trial_specs(out: Path, tasks=STUDY_ENV_IDS, rows=(1, 2), seeds: int = 3, timesteps: int = 200_000,
                episodes: int = 10, robustness_episodes: int = 6, eval_freq: int = 30_000,
                eval_episodes: int = 6, max_steps: int | None = None, num_processes: int = 2,
                num_envs: int | None = None, hyperparams: str | None = None,
                env_kwargs: dict | None = None) -> list[dict]:
    """The study's trials, in the order they run (seed-major, headline rows first)."""
    import gymnasium as gym

    import rvas_gym  # noqa: F401 - registers the ids

    bad = [t for t in tasks if t not in gym.registry or not t.startswith("RVAS-")]
    if bad:
        raise ValueError(f"unknown task(s) {bad}; the study's tasks are {list(STUDY_ENV_IDS)}")
    bad = [r for r in rows if r not in ROWS]
    if bad:
        raise ValueError(f"unknown row(s) {bad}; rows are {sorted(ROWS)}")
    for k, v in (("seeds", seeds), ("timesteps", timesteps), ("episodes", episodes)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{k} must be a positive integer, got {v!r}")
    out = Path(out).resolve()
    scenarios = ["nominal"] + ([k for k in SCENARIOS if k != "nominal"] if 5 in rows else [])
    common = {"episodes": episodes, "robustness_episodes": robustness_episodes, "max_steps": max_steps,
              "scenarios": scenarios, "env_kwargs": dict(env_kwargs or {})}
    specs = []
    for task in tasks:
        for b in BASELINES:
            specs.append({"kind": "baseline", "env_id": task, "controller": b,
                          "out": str(out / task / "baselines" / f"{b}.json"), **common})
    configs = [c for r in sorted(rows) for c in ROWS[r]]
    for seed in range(seeds):
        for config in configs:
            for task in tasks:
                specs.append({"kind": "policy", "env_id": task, "config": config, "seed": seed,
                              "out": str(out / task / trial_name(config, seed)), "timesteps": timesteps,
                              "eval_freq": eval_freq, "eval_episodes": eval_episodes,
                              "num_processes": num_processes, "num_envs": num_envs, "hyperparams": hyperparams,
                              **common})
    return specs


def _needs(spec: dict) -> list[str]:
    """The scenarios ``spec``'s result file still lacks."""
    p = Path(spec["out"])
    path = p if spec["kind"] == "baseline" else p / "test.json"
    have = json.loads(path.read_text()).get("scenarios", {}) if path.is_file() else {}
    return [s for s in spec["scenarios"] if s not in have]


def _trained(out: Path, timesteps: int) -> bool:
    cfg = out / "config.json"
    if not cfg.is_file() or not (out / "model.zip").is_file():
        return False
    c = json.loads(cfg.read_text())
    return int(c.get("timesteps_done") or 0) >= timesteps


def trial_done(spec: dict) -> bool:
    """Whether ``spec`` has nothing left to do (trained to its steps, every scenario evaluated)."""
    if spec["kind"] == "policy" and not _trained(Path(spec["out"]), spec["timesteps"]):
        return False
    return not _needs(spec)


def evaluate_trial(spec: dict, controller: str, result_path: Path) -> dict:
    """Evaluate ``controller`` on a trial's scenarios (``spec``: its env id, episodes and
    scenarios) on the test suite, into ``result_path`` (``test.json``: kept per scenario as each
    finishes, so an interrupted evaluation resumes); returns the result."""
    from rvas_gym.experiments.harness import evaluate_controller

    result = json.loads(result_path.read_text()) if result_path.is_file() else {"scenarios": {}}
    for scen in _needs(spec):
        episodes = spec["episodes"] if scen == "nominal" else spec["robustness_episodes"]
        t0 = time.perf_counter()
        label, res, _ = evaluate_controller(controller, spec["env_id"], episodes, spec["max_steps"],
                                            {**spec["env_kwargs"], **SCENARIOS[scen]})
        result["scenarios"][scen] = {"episodes": episodes, "seed_base": EVAL_SEED_BASE, "metrics": res,
                                     "wall_s": time.perf_counter() - t0}
        result.update(controller=controller, label=label, env_id=spec["env_id"], max_steps=spec["max_steps"])
        result_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = result_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(result, indent=1))
        tmp.replace(result_path)
    return result


def run_trial(spec: dict) -> dict:
    """One trial: train (or resume) the policy of ``spec`` and evaluate its best model on the test
    suite, or evaluate a baseline controller; returns the nominal means (what Tune reports)."""
    if spec["kind"] == "baseline":
        result = evaluate_trial(spec, spec["controller"], Path(spec["out"]))
    else:
        from rvas_gym.experiments.training import train

        out = Path(spec["out"])
        if not _trained(out, spec["timesteps"]):
            train(spec["env_id"], "ppo", total_timesteps=spec["timesteps"], seed=spec["seed"], out=out,
                  resume=(out / "config.json").is_file(), num_processes=spec["num_processes"],
                  num_envs=spec["num_envs"], eval_freq=spec["eval_freq"], eval_episodes=spec["eval_episodes"],
                  checkpoint_freq=spec["eval_freq"], hyperparams=spec["hyperparams"], progress=False,
                  **spec["env_kwargs"], **CONFIGS[spec["config"]])
        best = out / "best" / "model.zip"
        result = evaluate_trial(spec, f"sb3:{best if best.is_file() else out / 'model.zip'}", out / "test.json")
    nominal = result["scenarios"]["nominal"]["metrics"]
    return {f"test_{m}": float(np.mean(v)) for m, v in nominal.items()}


def _tune_trial(cfg: dict) -> None:  # runs inside a Ray worker
    from ray import tune

    metrics = run_trial(cfg["spec"])
    tune.report({**metrics, "done": True})


def run_study(specs: list[dict], out: Path, address: str | None = None, cpus_per_trial: int = 2,
              report: Path | None = None, name: str = "study") -> list[dict]:
    """Run every unfinished trial of ``specs`` through Ray Tune (locally, or on the cluster at
    ``address``), rewriting the report after each one; returns the specs that ran."""
    import ray
    from ray import tune

    todo = [s for s in specs if not trial_done(s)]
    print(f"rvas-study: {len(specs)} trials, {len(specs) - len(todo)} finished, {len(todo)} to run; out {out}",
          flush=True)
    if not todo:
        if report is not None:
            write_report(out, report)
        return []
    out.mkdir(parents=True, exist_ok=True)
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            cpus = os.cpu_count() or 1
            ray.init(num_cpus=max(cpus, cpus_per_trial), include_dashboard=False, log_to_driver=False)

    t0 = time.perf_counter()

    class _Report(tune.Callback):
        finished = 0

        def on_trial_start(self, iteration, trials, trial, **info):
            spec = trial.config["spec"]
            what = spec.get("controller") or f"{spec['config']} seed {spec['seed']}"
            print(f"rvas-study: [{self.finished}/{len(todo)} done, {(time.perf_counter() - t0) / 60:.1f} min] "
                  f"running {spec['env_id']} {what}", flush=True)

        def on_trial_complete(self, iteration, trials, trial, **info):
            spec = trial.config["spec"]
            what = spec.get("controller") or f"{spec['config']} seed {spec['seed']}"
            self.finished += 1
            print(f"rvas-study: [{self.finished}/{len(todo)} done, {(time.perf_counter() - t0) / 60:.1f} min] "
                  f"finished {spec['env_id']} {what}", flush=True)
            if report is not None:
                write_report(out, report)

        def on_trial_error(self, iteration, trials, trial, **info):
            spec = trial.config["spec"]
            print(f"rvas-study: trial {spec['env_id']} {spec.get('controller') or spec['config']} failed; "
                  f"see {out / 'ray'}", file=sys.stderr, flush=True)

    trainable = tune.with_resources(_tune_trial, {"cpu": cpus_per_trial})
    tuner = tune.Tuner(
        trainable,
        param_space={"spec": tune.grid_search(todo)},
        tune_config=tune.TuneConfig(reuse_actors=False,
                                    trial_dirname_creator=lambda t: f"trial_{t.trial_id}"),
        run_config=tune.RunConfig(name=name, storage_path=str((out / "ray").resolve()), verbose=0,
                                  callbacks=[_Report()],
                                  failure_config=tune.FailureConfig(max_failures=0)),
    )
    grid = tuner.fit()
    failed = [r for r in grid if r.error is not None]
    if report is not None:
        write_report(out, report)
    if failed:
        raise RuntimeError(f"{len(failed)} of {len(todo)} trials failed: {failed[0].error}")
    return todo


# ----------------------------------------------------------------------------------------------- report


RECORD_FILES = ("config.json", "learning_curve.json", "test.json")
"""A trial's results that the report is built from (tens of kB; the model and its logs stay in ``--out``)."""


def record_results(out: Path, record: Path) -> None:
    """Copy every trial's :data:`RECORD_FILES` and every baseline's result from the trial folders
    under ``out`` into ``record`` (same layout), replacing older copies. ``record`` is the study's
    committed record (``docs/results/trials/``): the report is written from it, so that it survives
    the trial folders (which hold models, checkpoints and TensorBoard logs and are not kept)."""
    out, record = Path(out), Path(record)
    if not out.is_dir():
        return
    for task_dir in (p for p in out.iterdir() if p.is_dir() and p.name.startswith("RVAS-")):
        files = list((task_dir / "baselines").glob("*.json"))
        for run in task_dir.glob("ppo-*-s*"):
            if (run / "config.json").is_file():
                files += [run / f for f in RECORD_FILES if (run / f).is_file()]
        for f in files:
            dst = record / f.relative_to(out)
            dst.parent.mkdir(parents=True, exist_ok=True)
            tmp = dst.with_suffix(".tmp")
            shutil.copyfile(f, tmp)
            tmp.replace(dst)


def _load(out: Path) -> dict:
    """``{task: {"baselines": {name: result}, "policies": {config: [ (seed, config.json, curve, test) ]}}}``."""
    found: dict = {}
    dirs = [p for p in out.iterdir() if p.is_dir() and p.name.startswith("RVAS-")] if out.is_dir() else []
    order = {t: i for i, t in enumerate(STUDY_ENV_IDS)}
    for task_dir in sorted(dirs, key=lambda p: (order.get(p.name, len(order)), p.name)):
        task = found.setdefault(task_dir.name, {"baselines": {}, "policies": {}})
        for b in sorted((task_dir / "baselines").glob("*.json")):
            task["baselines"][b.stem] = json.loads(b.read_text())
        for run in sorted(task_dir.glob("ppo-*-s*")):
            config = next((c for c in CONFIGS if trial_name(c, 0)[:-3] == run.name.rsplit("-s", 1)[0]), None)
            if config is None or not (run / "config.json").is_file():
                continue
            cfg = json.loads((run / "config.json").read_text())
            curve = json.loads((run / "learning_curve.json").read_text()) if (run / "learning_curve.json").is_file() else []
            test = json.loads((run / "test.json").read_text()) if (run / "test.json").is_file() else None
            task["policies"].setdefault(config, []).append({"seed": cfg["seed"], "config": cfg, "curve": curve,
                                                             "test": test, "dir": run})
    return found


def _groups(entries, scen: str, metric: str) -> list[list[float]]:
    return [e["test"]["scenarios"][scen]["metrics"][metric] for e in entries
            if e["test"] and scen in e["test"]["scenarios"]]


def _cell(groups, fmt) -> str:
    if not groups:
        return "-"
    mean, lo, hi = bootstrap_ci(groups)
    return fmt.format(mean) + ("" if not np.isfinite(lo) else f" [{fmt.format(lo)}, {fmt.format(hi)}]")


def _rows(task: dict, scen: str):
    """(label, n seeds, {metric: groups}) per baseline and configuration with results in ``scen``."""
    rows = []
    for b in BASELINES:
        r = task["baselines"].get(b)
        if r and scen in r["scenarios"]:
            rows.append((LABELS[b], "-", {m: [r["scenarios"][scen]["metrics"][m]] for m, _, _ in METRICS}))
    for c in CONFIGS:
        entries = [e for e in task["policies"].get(c, []) if e["test"] and scen in e["test"]["scenarios"]]
        if entries:
            rows.append((LABELS[c], str(len(entries)), {m: _groups(entries, scen, m) for m, _, _ in METRICS}))
    return rows


def _goals(task: dict) -> list[str]:
    """The issue's goals checked on the nominal test suite for the best configuration on estimated
    observations against the heuristic."""
    fc = task["baselines"].get("friction_circle")
    lines = []
    if not fc or "nominal" not in fc["scenarios"]:
        return ["- the heuristic's test results are not in yet"]
    fcm = fc["scenarios"]["nominal"]["metrics"]
    better_is_lower = ("speed_rmse", "yaw_rmse", "mean_abs_slip", "energy_per_m", "power")
    for c in ("residual", "plain", "residual-asymmetric", "residual-curriculum"):
        entries = [e for e in task["policies"].get(c, []) if e["test"]]
        if not entries:
            continue
        g = _groups(entries, "nominal", "return")
        m, lo, hi = bootstrap_ci(g)
        fm, flo, fhi = bootstrap_ci(fcm["return"])
        verdict = ("beats it, intervals apart" if lo > fhi else "loses, intervals apart" if hi < flo
                   else "intervals overlap")
        lines.append(f"- **{LABELS[c]}** ({len(entries)} seed(s)): return {m:.1f} [{lo:.1f}, {hi:.1f}] against the "
                     f"heuristic's {fm:.1f} [{flo:.1f}, {fhi:.1f}]: {verdict}.")
        # the same episodes for both: the per-episode difference is the sharper test
        n = len(fcm["return"])
        diffs = [list(np.asarray(gi[:n]) - np.asarray(fcm["return"][:len(gi)])) for gi in g]
        dm, dlo, dhi = bootstrap_ci(diffs)
        lines.append(f"  Paired by episode (policy minus heuristic on the same seeds): {dm:+.1f} [{dlo:+.1f}, {dhi:+.1f}]"
                     f"{' (zero outside the interval)' if dlo > 0 or dhi < 0 else ' (zero inside the interval)'}.")
        parts = []
        for metric in better_is_lower:
            pm = bootstrap_ci(_groups(entries, "nominal", metric))[0]
            hm = float(np.mean(fcm[metric]))
            change = (hm - pm) / hm * 100 if hm else float("nan")
            parts.append(f"{metric} {change:+.0f}%")
        lines.append("  Improvement over the heuristic (positive: lower is better and the policy is lower; "
                     "goal: >= +20% on two, none negative): " + ", ".join(parts) + ".")
    gt = [e for e in task["policies"].get("residual-ground-truth", []) if e["test"]]
    est = [e for e in task["policies"].get("residual", []) if e["test"]]
    if gt and est:
        a = bootstrap_ci(_groups(est, "nominal", "return"))[0]
        b = bootstrap_ci(_groups(gt, "nominal", "return"))[0]
        lines.append(f"- Estimated against ground-truth observations (residual PPO): {a:.1f} against {b:.1f}, "
                     f"{(a - b) / abs(b) * 100:+.1f}% (goal: within 5%).")
    return lines


def _reach(curve: list[dict], level: float) -> tuple[int, float] | None:
    for c in curve:
        if c["mean_return"] >= level:
            return c["timesteps"], c["wall_s"]
    return None


def _plot_curves(task_name: str, task: dict, path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not any(e["curve"] for es in task["policies"].values() for e in es):
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    refs = []
    for i, (c, entries) in enumerate(task["policies"].items()):
        color = f"C{i}"
        for j, e in enumerate(entries):
            if not e["curve"]:
                continue
            steps = [p["timesteps"] for p in e["curve"]]
            wall = [p["wall_s"] / 60 for p in e["curve"]]
            ret = [p["mean_return"] for p in e["curve"]]
            lab = f"{LABELS[c]}" if j == 0 else None
            axes[0].plot(steps, ret, "o-", ms=2.5, lw=1, color=color, alpha=0.8, label=lab)
            axes[1].plot(wall, ret, "o-", ms=2.5, lw=1, color=color, alpha=0.8)
            refs.extend((e["config"].get("reference") or {}).values())
    # one line per level the trials were trained against: a trial keeps the level its training
    # measured, so trials trained on an earlier heuristic keep theirs
    levels = Counter(round(float(r), 1) for r in refs)
    for n, (level, count) in enumerate(sorted(levels.items(), reverse=True)):
        lab = "friction-circle heuristic, same episodes"
        if len(levels) > 1:
            lab += f" ({count} trial{'s' if count > 1 else ''} trained against {level:,.1f})"
        for k, ax in enumerate(axes):
            ax.axhline(level, color="k", ls=("--", ":", "-.")[n % 3], lw=1, label=lab if k == 0 else None)
    axes[0].set_xlabel("environment steps")
    axes[1].set_xlabel("wall time (min)")
    axes[0].set_ylabel("mean validation return")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{task_name}: held-out validation return during training (one line per training seed)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _plot_metrics(task_name: str, rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [m for m in METRICS if m[0] != "rollover"]
    fig, axes = plt.subplots(1, len(shown), figsize=(2.9 * len(shown), 3.6))
    labels = [r[0] for r in rows]
    for ax, (m, label, _) in zip(axes, shown):
        cis = [bootstrap_ci(r[2][m]) for r in rows]
        mean = np.array([c[0] for c in cis])
        lo = np.array([c[1] if np.isfinite(c[1]) else c[0] for c in cis])
        hi = np.array([c[2] if np.isfinite(c[2]) else c[0] for c in cis])
        ax.bar(range(len(rows)), mean, yerr=[mean - lo, hi - mean], capsize=3,
               color=[f"C{i}" for i in range(len(rows))])
        ax.set_xticks(range(len(rows)))
        ax.set_xticklabels(labels, rotation=35, ha="right", fontsize=6)
        ax.set_ylabel(label, fontsize=8)
    fig.suptitle(f"{task_name}: test suite, mean and 95% bootstrap interval", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


NOTES_BEGIN, NOTES_END = "<!-- reading: kept when the report is rewritten -->", "<!-- /reading -->"


def _kept_notes(report: Path) -> str:
    """The hand-written reading of the results between the report's markers, kept across rewrites."""
    if not report.is_file():
        return ""
    text = report.read_text()
    i, j = text.find(NOTES_BEGIN), text.find(NOTES_END)
    return text[i + len(NOTES_BEGIN):j].strip() if 0 <= i < j else ""


def write_report(out: Path, report: Path) -> Path:
    """Write the study's report (markdown, plots in ``<report's folder>/results/``): first copy what
    the trial folders under ``out`` hold into the record ``<report's folder>/results/trials/``
    (:func:`record_results`), then write every table from the record. Every table holds what has
    finished; nothing is filled in."""
    report = Path(report)
    figs = report.parent / "results"
    record = figs / "trials"
    record_results(Path(out), record)
    found = _load(record)
    notes = _kept_notes(report)
    figs.mkdir(parents=True, exist_ok=True)
    lines = ["# Results: PPO on estimated states against the friction-circle heuristic", "",
             "Written by `rvas-study` (`rvas_gym/experiments/study.py`) from the finished trials; rerun `rvas-study --report` "
             "to refresh it. Every number below is measured on held-out test episodes (seeds from "
             f"{EVAL_SEED_BASE}, disjoint from the training seeds and from the validation seeds that picked "
             "each run's best model). Policies: SB3 PPO, `rvas_gym/agents/hyperparams/ppo.yml`, 32 envs in 2 "
             "worker processes; each policy is its run's best validation checkpoint.", "",
             "Intervals are 95% bootstrap percentile intervals: over the episodes for a controller, and over "
             "training seeds then episodes (two-level) for a policy, so they hold the spread between training "
             "seeds. 'Improvement' is the relative drop of a lower-is-better metric against the heuristic.", "",
             NOTES_BEGIN, notes or "(No reading of the results yet.)", NOTES_END, ""]
    if not found:
        lines.append("No trial has finished yet.")
    for task_name, task in found.items():
        lines += [f"## {task_name}", ""]
        for scen in SCENARIOS:
            rows = _rows(task, scen)
            if not rows:
                continue
            any_res = next(iter(task["baselines"].values()), None)
            n = (any_res or {}).get("scenarios", {}).get(scen, {}).get("episodes", "?")
            title = {"nominal": "Test suite", "noise_x2": "Row 5: sensor noise doubled",
                     "mismatch": "Row 5: vehicle 20% heavier, friction 20% lower than the estimator assumes",
                     "faults": "Row 5: sensor faults (10% of every channel lost, a 5 m/s ground-speed burst)"}[scen]
            lines += [f"### {title} ({n} episodes)", "",
                      "| controller | seeds | " + " | ".join(lab for _, lab, _ in METRICS) + " |",
                      "|---|---|" + "---|" * len(METRICS)]
            for label, seeds, groups in rows:
                lines.append(f"| {label} | {seeds} | " + " | ".join(_cell(groups[m], fmt) for m, _, fmt in METRICS) + " |")
            lines.append("")
            if scen == "nominal":
                png = figs / f"{task_name}-metrics.png"
                _plot_metrics(task_name, rows, png)
                lines += [f"![{task_name} metrics](results/{png.name})", ""]
        lines += ["### Goals", ""] + _goals(task) + [""]
        png = figs / f"{task_name}-learning-curves.png"
        if _plot_curves(task_name, task, png):
            lines += ["### Training", "", f"![{task_name} learning curves](results/{png.name})", "",
                      "| configuration | seed | steps | env steps/s (training) | best validation return (at step) "
                      "| heuristic on the same episodes | heuristic's level first reached (steps, wall min) |",
                      "|---|---|---|---|---|---|---|"]
            for c, entries in task["policies"].items():
                for e in sorted(entries, key=lambda e: e["seed"]):
                    cfg = e["config"]
                    ref = (cfg.get("reference") or {}).get("friction_circle")
                    best = max(e["curve"], key=lambda p: p["mean_return"]) if e["curve"] else None
                    reach = _reach(e["curve"], ref) if ref is not None else None
                    sps = cfg.get("env_steps_per_s")
                    done = cfg.get("timesteps_done") or (e["curve"][-1]["timesteps"] if e["curve"] else 0)
                    unfinished = done < int(cfg.get("total_timesteps") or 0)
                    cells = [LABELS[c], str(e["seed"]), f"{done:,}" + (" (unfinished: resumes)" if unfinished else ""),
                             f"{sps:.0f}" if sps else "-",
                             f"{best['mean_return']:.1f} ({best['timesteps']:,})" if best else "-",
                             f"{ref:.1f}" if ref is not None else "-",
                             f"{reach[0]:,}, {reach[1] / 60:.1f}" if reach else "not reached"]
                    lines.append("| " + " | ".join(cells) + " |")
            lines.append("")
    report.parent.mkdir(parents=True, exist_ok=True)
    report.write_text("\n".join(lines) + "\n")
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="rvas-study", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--name", default="headline", help="study name (default headline)")
    ap.add_argument("--out", type=Path, help="trial folders (default runs/study/<name>; shared storage on a cluster)")
    ap.add_argument("--tasks", nargs="+", default=list(STUDY_ENV_IDS), help="environment ids (default both tasks)")
    ap.add_argument("--rows", nargs="+", type=int, default=[1, 2], help="study rows 1-6 (default 1 2)")
    ap.add_argument("--seeds", type=int, default=3, help="training seeds per configuration (default 3)")
    ap.add_argument("--timesteps", type=int, default=200_000, help="environment steps per training run")
    ap.add_argument("--episodes", type=int, default=10, help="test episodes per controller (default 10)")
    ap.add_argument("--robustness-episodes", type=int, default=6, help="test episodes per row-5 scenario")
    ap.add_argument("--max-steps", type=int, help="cut test episodes at this many steps")
    ap.add_argument("--eval-freq", type=int, default=30_000, help="steps between validation evaluations")
    ap.add_argument("--eval-episodes", type=int, default=6, help="validation episodes per evaluation")
    ap.add_argument("--num-processes", type=int, default=2,
                    help="environment worker processes per trial (1: the envs in the trial's own process)")
    ap.add_argument("--num-envs", type=int,
                    help="sub-environments per training run (default: the hyperparameters' n_envs, 32)")
    ap.add_argument("--cpus-per-trial", type=int, default=2, help="CPUs Ray reserves per trial (default 2)")
    ap.add_argument("--address", help="Ray cluster address ('auto' for the local cluster); default: a local Ray")
    ap.add_argument("--report-path", type=Path, default=Path("docs/results.md"), help="the report (default docs/results.md)")
    ap.add_argument("--report", action="store_true", help="only write the report from what has finished")
    args = ap.parse_args(argv)
    out = (args.out or Path("runs") / "study" / args.name).resolve()
    try:
        if args.report:
            print(f"rvas-study: wrote {write_report(out, args.report_path)}")
            return 0
        specs = trial_specs(out, args.tasks, args.rows, args.seeds, args.timesteps, args.episodes,
                            args.robustness_episodes, args.eval_freq, args.eval_episodes, args.max_steps,
                            args.num_processes, args.num_envs)
        run_study(specs, out, args.address, args.cpus_per_trial, args.report_path, args.name)
    except (ValueError, RuntimeError) as e:
        print(f"rvas-study: {e}", file=sys.stderr)
        return 2
    print(f"rvas-study: wrote {args.report_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
