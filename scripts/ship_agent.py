"""Ship a training run's best model as the agent of its env id.

    python scripts/ship_agent.py RUN [--episodes 10] [--model best-selected]

``RUN`` is an ``rvas-train`` (or ``rvas-study`` trial) folder. Copies its best validation model
(``best/model.zip`` and ``best/vecnormalize.pkl``; the final model where the run kept no best) with
its ``config.json``, ``learning_curve.json`` and ``learning_curve.png`` into
``rvas_gym/agents/<env id>/<algo>/``, where ``rvas_gym.controllers.load_agent(env_id)`` finds them.
``--model NAME`` ships ``RUN/NAME/`` instead (``best-selected``: the model
``scripts/select_checkpoint.py`` picked on a larger validation set). The
run's ``test.json`` (the held-out test suite, seeds from ``rvas_gym.experiments.seeds.EVAL_SEED_BASE``) is
copied too; a run without one (a plain ``rvas-train`` run) is first evaluated on ``--episodes``
test episodes, as ``rvas-study`` evaluates its trials. Prints the shipped agent's test return, to
be set as its regression threshold in ``tests/test_training.py`` (``SHIPPED_RETURNS``, measured on
two 400-step episodes: the script prints that number too).
"""

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from rvas_gym.controllers.library import AGENTS_DIR


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="the run's folder (config.json, model.zip, best/)")
    ap.add_argument("--episodes", type=int, default=10, help="test episodes where the run has no test.json")
    ap.add_argument("--model", default="best", help="the run's folder of the model to ship (default best)")
    args = ap.parse_args(argv)
    run = args.run.resolve()
    cfg_path = run / "config.json"
    if not cfg_path.is_file():
        print(f"ship_agent: {run} holds no config.json: not an rvas-train run", file=sys.stderr)
        return 2
    cfg = json.loads(cfg_path.read_text())
    env_id, algo = cfg["env_id"], cfg["algo"].lower()
    if args.model != "best" and not (run / args.model / "model.zip").is_file():
        print(f"ship_agent: {run / args.model} holds no model.zip", file=sys.stderr)
        return 2
    src = run / args.model if (run / args.model / "model.zip").is_file() else run
    missing = [f for f in ("model.zip", "vecnormalize.pkl") if not (src / f).is_file()]
    if missing:
        print(f"ship_agent: {src} lacks {missing}", file=sys.stderr)
        return 2
    # the shipped model's own test results: beside it, or the run's (a study trial's, of its best/)
    test_path = src / "test.json" if (src / "test.json").is_file() or args.model != "best" else run / "test.json"
    if not test_path.is_file():
        from rvas_gym.experiments import study

        spec = {"kind": "policy", "env_id": env_id, "episodes": args.episodes, "robustness_episodes": 0, "max_steps": None,
                "scenarios": ["nominal"], "env_kwargs": {}, "out": str(run)}
        study.evaluate_trial(spec, f"sb3:{src / 'model.zip'}", test_path)
    dst = AGENTS_DIR / env_id / algo
    dst.mkdir(parents=True, exist_ok=True)
    for f in ("model.zip", "vecnormalize.pkl"):
        shutil.copyfile(src / f, dst / f)
    for f in ("config.json", "learning_curve.json", "learning_curve.png"):
        if (run / f).is_file():
            shutil.copyfile(run / f, dst / f)
    shutil.copyfile(test_path, dst / "test.json")
    test = json.loads((dst / "test.json").read_text())["scenarios"]["nominal"]
    print(f"ship_agent: {env_id} from {run} ({src.name}) -> {dst}")
    print(f"  test return over {test['episodes']} episodes: {np.mean(test['metrics']['return']):.1f}")

    import gymnasium as gym

    from rvas_gym.controllers import load_agent
    from rvas_gym.experiments.harness import run_episode

    agent = load_agent(env_id)
    env = gym.make(env_id, **agent.env_kwargs)
    try:
        agent = load_agent(env)
        returns = [run_episode(env, agent, s, max_steps=400)["return"] for s in (10_000, 10_001)]
    finally:
        env.close()
    print(f"  SHIPPED_RETURNS[{env_id!r}] (two 400-step episodes, seeds 10,000 and 10,001): {np.mean(returns):.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
