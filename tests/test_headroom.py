"""rvas_gym.experiments.headroom and the oracle: the table, its normalised score, resuming, and the oracle's
plan against the cheap bounds it contains."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import rvas_gym  # noqa: F401 - registers the ids
from rvas_gym.controllers.oracle import SamplingMPCOracle
from rvas_gym.experiments.harness import normalised_score
from rvas_gym.experiments.headroom import headroom


def test_normalised_score_is_zero_at_the_heuristic_one_at_the_oracle_and_undefined_without_a_gap():
    h, o = [1.0, 2.0, 3.0], [3.0, 4.0, 5.0]
    assert normalised_score(h, h, o)[0] == 0.0 and normalised_score(o, h, o)[0] == 1.0
    assert normalised_score([2.0, 3.0, 4.0], h, o)[0] == pytest.approx(0.5)
    assert np.isnan(normalised_score(h, h, h)[0])
    m, lo, hi = normalised_score([2.0, 3.5, 3.9], h, o)
    assert lo <= m <= hi
    with pytest.raises(ValueError, match="same episodes"):
        normalised_score([1.0], h, o)


def test_the_oracles_plan_scores_at_least_its_best_constant_anchor_on_its_own_model():
    """A plan's return (on the simulator, over its horizon) is at least that of each constant
    torque it tried: the anchors are candidates, and the best candidate is kept. Checked by rolling
    the anchors out through the oracle's own candidate worlds from the same snapshot."""
    env = gym.make("RVAS-Climb-v0")
    try:
        env.reset(seed=10_001)
        oracle = SamplingMPCOracle(env, horizon=10, samples=6, iterations=1, replan=5, knots=2)
        oracle.act()
        best = oracle.last_plan_return
        snap = env.unwrapped.world.snapshot()
        seqs = np.stack([np.full((10, 6), a) for a in (0.3, 0.6, 1.0, 0.0, 0.0, 0.0)])
        anchors = oracle._rollout(snap, seqs)[:3]
        assert best >= anchors.max() - 1e-9, (best, anchors)
        assert oracle.plans == 1 and oracle.rollout_steps == 6 * 10 + 6 * 10
        oracle.close()
    finally:
        env.close()


def test_the_oracle_refuses_a_residual_env_and_bad_settings():
    env = gym.make("RVAS-Climb-v0", action_mode="residual")
    with pytest.raises(ValueError, match="plans torque commands: use action_mode='torque'"):
        SamplingMPCOracle(env)
    env.close()
    env = gym.make("RVAS-Climb-v0")
    with pytest.raises(ValueError, match=r"samples=17 must be an integer in \[2, 16\]"):
        SamplingMPCOracle(env, samples=17)
    with pytest.raises(ValueError, match=r"anchors=\(2.0,\) must be at most samples - 2 torques"):
        SamplingMPCOracle(env, anchors=(2.0,))
    env.close()


def test_headroom_writes_its_table_and_resumes_from_its_jobs(tmp_path):
    """Two short episodes of the oracle, the heuristic and a constant torque: the table holds each
    with a normalised-score column and the oracle's cost; a second run finds every job done and
    gives the same numbers."""
    kw = dict(episodes=2, controllers=("oracle", "friction_circle", "constant:0.5"), out=tmp_path, workers=1,
              max_steps=8, progress=False)
    first = headroom("RVAS-Climb-v0", **kw)
    table = (tmp_path / "headroom.md").read_text()
    assert "| friction_circle |" in table and "normalised score" in table and "Oracle: CEM" in table
    assert "progress along x (m)" in table
    assert len(list((tmp_path / "jobs").glob("*.json"))) == 6
    again = headroom("RVAS-Climb-v0", **kw)
    assert json.dumps(first["oracle"]["return"]) == json.dumps(again["oracle"]["return"])


def test_the_guided_candidate_is_the_truth_fed_heuristic_closed_loop():
    """The guide's candidate replays the friction-circle heuristic fed the truth: its first command
    is what ``friction_circle:truth`` commands on the same first step, and the plan scores at least
    the guide's rollout."""
    from rvas_gym.controllers import make_controller

    env = gym.make("RVAS-Climb-v0")
    try:
        obs, info = env.reset(seed=10_002)
        ref = make_controller("friction_circle:truth", env)
        ref.reset()
        first = ref.act(obs, info)
        oracle = SamplingMPCOracle(env, horizon=10, samples=6, iterations=1, replan=5, knots=2)
        oracle.act()
        snap = env.unwrapped.world.snapshot()
        seqs = np.zeros((6, 10, 6))
        ret = oracle._rollout(snap, seqs, guided=4)
        np.testing.assert_allclose(seqs[4, 0], first, atol=1e-6)
        assert oracle.last_plan_return >= ret[4] - 1e-9
        oracle.close()
    finally:
        env.close()


def test_a_tail_values_a_launch_that_pays_only_beyond_the_horizon():
    """RVAS-Traction-v0 from the first launch (the command jumps to about 5.6 m/s): over a 0.5 s
    horizon alone no candidate reaches the speed kernel, so the best plan barely moves the
    vehicle; with a 1 s tail of the truth-fed heuristic after it, the plan launches: over the
    next 0.5 s the vehicle gains more than ten times the speed."""
    env = gym.make("RVAS-Traction-v0")
    try:
        speeds = {}
        for tail in (0, 50):
            _, info = env.reset(seed=10_000)
            u = env.unwrapped
            while info["command"][0] == 0.0:  # the stop before the first launch
                *_, info = env.step(np.zeros(6))
            oracle = SamplingMPCOracle(env, tail=tail, iterations=1)
            v0 = u.world.truth().velocity[0]
            for _ in range(25):
                env.step(oracle.act())
            speeds[tail] = u.world.truth().velocity[0] - v0
            oracle.close()
    finally:
        env.close()
    assert speeds[50] > 0.5 and speeds[50] > 10 * max(speeds[0], 0.01), speeds


def test_a_heuristic_fed_part_of_the_truth_reads_that_part_from_the_truth_and_the_rest_estimated():
    """``friction_circle:truth=loads+slip`` works from the true vertical forces and slip ratios and
    from the estimate of everything else; with every group it acts exactly as ``:truth``; unknown
    names are refused, naming the choices."""
    from rvas_gym.controllers import make_controller
    from rvas_gym.controllers.library import TRUTH_GROUPS, truth_fields
    from rvas_gym.envs.observations import decode

    env = gym.make("RVAS-SoftSoil-v0")
    try:
        obs, info = env.reset(seed=10_001)
        for _ in range(20):
            obs, _, _, _, info = env.step(np.full(6, 0.4, np.float32))
        part = make_controller("friction_circle:truth=loads+slip", env)
        s = part._state(obs, info)
        est = decode(obs, env.unwrapped.params)
        np.testing.assert_array_equal(s["vertical_force"], info["truth"]["vertical_force"])
        np.testing.assert_array_equal(s["slip_ratio"], info["truth"]["slip_ratio"])
        np.testing.assert_array_equal(s["longitudinal_force"], est["longitudinal_force"])
        np.testing.assert_array_equal(s["velocity"], est["velocity"])
        assert not np.allclose(est["vertical_force"], info["truth"]["vertical_force"])  # the two differ here
        every = make_controller("friction_circle:truth=" + "+".join(TRUTH_GROUPS), env)
        full = make_controller("friction_circle:truth", env)
        np.testing.assert_array_equal(every.act(obs, info), full.act(obs, info))
        with pytest.raises(ValueError, match="unknown truth quantity 'mass'.*groups"):
            make_controller("friction_circle:truth=mass", env)
        with pytest.raises(ValueError, match="True, False or a collection"):
            truth_fields("loads")
    finally:
        env.close()
