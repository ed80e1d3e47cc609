"""rvas-study: a two-trial Ray Tune study runs locally, writes each trial's artefacts and the report,
and a second run resumes (nothing finished is redone)."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="the study trains with stable-baselines3 (pip install 'rvas-gym[train]')")
pytest.importorskip("ray.tune", reason="the study runs on Ray Tune (pip install 'rvas-gym[train]')")

from rvas_gym.experiments import study  # noqa: E402
from rvas_gym.experiments.seeds import EVAL_SEED_BASE  # noqa: E402

from conftest import SMALL_ROUGH as SMALL  # noqa: E402
from conftest import TINY_PPO as TINY  # noqa: E402


def _specs(tmp_path):
    hp = tmp_path / "ppo.yml"
    hp.write_text(TINY)
    specs = study.trial_specs(tmp_path / "out", tasks=["RVAS-v0"], rows=(1,), seeds=1, timesteps=256, episodes=2,
                              max_steps=30, eval_freq=128, eval_episodes=1, num_processes=1, num_envs=2,
                              hyperparams=str(hp), env_kwargs={"terrain": SMALL, "max_episode_steps": 40})
    return [s for s in specs if s["kind"] == "policy" or s["controller"] == "friction_circle"]


def test_a_two_trial_study_runs_locally_writes_its_artefacts_and_resumes(tmp_path):
    import ray

    specs = _specs(tmp_path)
    assert [s["kind"] for s in specs] == ["baseline", "policy"]
    out, report = tmp_path / "out", tmp_path / "docs" / "results.md"
    try:
        ran = study.run_study(specs, out, cpus_per_trial=1, report=report)
        assert len(ran) == 2
        # a second run finds both finished and runs nothing
        assert study.run_study(specs, out, cpus_per_trial=1) == []
    finally:
        ray.shutdown()
    run = out / "RVAS-v0" / "ppo-estimated-residual-s0"
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["timesteps_done"] >= 256 and cfg["env_kwargs"]["action_mode"] == "residual"
    for p in (run / "model.zip", run / "best" / "model.zip", run / "vecnormalize.pkl", run / "learning_curve.json"):
        assert p.is_file(), p
    for path in (run / "test.json", out / "RVAS-v0" / "baselines" / "friction_circle.json"):
        nominal = json.loads(path.read_text())["scenarios"]["nominal"]
        assert nominal["episodes"] == 2 and nominal["seed_base"] == EVAL_SEED_BASE
        assert len(nominal["metrics"]["return"]) == 2 and np.all(np.isfinite(nominal["metrics"]["return"]))
    text = report.read_text()
    assert "| friction-circle heuristic | - |" in text and "| PPO residual, estimated obs | 1 |" in text
    assert (report.parent / "results" / "RVAS-v0-metrics.png").is_file()
    assert (report.parent / "results" / "RVAS-v0-learning-curves.png").is_file()
    # the record beside the report holds each trial's results and nothing heavier, and the report
    # written from it alone (the trial folders gone) is the same
    record = report.parent / "results" / "trials"
    kept = sorted(str(p.relative_to(record)) for p in record.rglob("*") if p.is_file())
    assert kept == ["RVAS-v0/baselines/friction_circle.json"] + [
        f"RVAS-v0/ppo-estimated-residual-s0/{f}" for f in sorted(study.RECORD_FILES)], kept
    assert study.write_report(tmp_path / "gone", report).read_text() == text

    # a trial that trained but lost its test results is evaluated again, not retrained
    (run / "test.json").unlink()
    before = sorted(p.name for p in (run / "checkpoints").iterdir())
    study.run_trial(specs[1])
    assert (run / "test.json").is_file()
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == before
    assert json.loads((run / "config.json").read_text())["timesteps_done"] == cfg["timesteps_done"]


def test_the_grid_runs_headline_rows_seed_major_and_refuses_bad_arguments(tmp_path):
    specs = study.trial_specs(tmp_path, rows=(1, 2, 3), seeds=2)
    policies = [(s["seed"], s["config"], s["env_id"]) for s in specs if s["kind"] == "policy"]
    # every configuration's seed 0 before any seed 1; within a seed rows 1, 2, 3 in order
    assert [p[0] for p in policies] == sorted(p[0] for p in policies)
    assert [p[1] for p in policies[:6]] == ["residual"] * 2 + ["residual-ground-truth"] * 2 + ["plain"] * 2
    assert sum(s["kind"] == "baseline" for s in specs) == len(study.STUDY_ENV_IDS) * len(study.BASELINES)
    assert all(s["scenarios"] == ["nominal"] for s in specs)
    assert all("mismatch" in s["scenarios"] for s in study.trial_specs(tmp_path, rows=(1, 5), seeds=1))
    curriculum = [s for s in study.trial_specs(tmp_path, rows=(6,), seeds=1) if s["kind"] == "policy"]
    assert [s["config"] for s in curriculum] == ["residual-curriculum"] * len(study.STUDY_ENV_IDS)
    assert all(s["out"].endswith("ppo-estimated-residual-curriculum-s0") for s in curriculum)
    with pytest.raises(ValueError, match="row"):
        study.trial_specs(tmp_path, rows=(7,))
    with pytest.raises(ValueError, match="task"):
        study.trial_specs(tmp_path, tasks=["CartPole-v1"])
    with pytest.raises(ValueError, match="seeds"):
        study.trial_specs(tmp_path, seeds=0)


def test_the_report_of_an_empty_study_says_so_and_keeps_its_reading_across_rewrites(tmp_path):
    report = tmp_path / "results.md"
    text = study.write_report(tmp_path / "none", report).read_text()
    assert "No trial has finished yet." in text
    report.write_text(text.replace("(No reading of the results yet.)", "The policy ties the heuristic."))
    assert "The policy ties the heuristic." in study.write_report(tmp_path / "none", report).read_text()


def test_a_trial_trains_more_envs_than_a_vector_env_holds_in_one_process(tmp_path, monkeypatch):
    """``rvas-study --num-processes 1`` with hyperparameters of more envs than one vector env holds
    (17 here, 32 shipped) trains its trials in one process and evaluates them; ``--num-envs``
    reaches every policy trial."""
    hp = tmp_path / "ppo.yml"
    hp.write_text(TINY.replace("n_envs: 2", "n_envs: 17"))
    (spec,) = [s for s in study.trial_specs(tmp_path / "out", tasks=["RVAS-v0"], rows=(1,), seeds=1, timesteps=256,
                                            episodes=1, max_steps=20, eval_freq=10_000, eval_episodes=1,
                                            num_processes=1, hyperparams=str(hp),
                                            env_kwargs={"terrain": SMALL, "max_episode_steps": 40})
               if s["kind"] == "policy"]
    metrics = study.run_trial(spec)
    cfg = json.loads((tmp_path / "out" / "RVAS-v0" / "ppo-estimated-residual-s0" / "config.json").read_text())
    assert cfg["n_envs"] == 17 and cfg["num_processes"] == 1 and np.isfinite(metrics["test_return"])

    seen = []
    monkeypatch.setattr(study, "run_study", lambda specs, *a, **k: seen.extend(specs))
    assert study.main(["--num-processes", "1", "--num-envs", "16", "--out", str(tmp_path / "cli"),
                       "--report-path", str(tmp_path / "r.md")]) == 0
    policies = [s for s in seen if s["kind"] == "policy"]
    assert policies and all(s["num_processes"] == 1 and s["num_envs"] == 16 for s in policies)
