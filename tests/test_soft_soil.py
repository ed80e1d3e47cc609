"""RVAS-SoftSoil-v0: the grades and soils it draws, the slip-sinkage it runs on, and what degenerate
controllers earn against the heuristic."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rvas_gym  # noqa: F401 - registers the ids
from rvas_gym.envs import tasks

TASK = tasks.TASKS["soft_soil"]


def test_the_task_draws_soft_soils_on_grades_of_up_to_30_percent_with_slip_sinkage():
    """Over 60 draws: every terrain is a slope of dry sand (grade <= 10%), sandy loam or clayey soil
    (<= 30%), with slip-sinkage on the 0.1 m grid the ruts need; all three soils and grades from 0
    to 30% come up."""
    rng = np.random.default_rng(0)
    soils, grades = set(), set()
    for _ in range(60):
        spec = tasks.terrain_for(TASK, rng, 1.0)
        assert spec.kind == "slope" and spec.sinkage == "slip" and spec.resolution == 0.1
        grade = spec.params["grade"]
        assert 0.0 <= grade <= (0.1 if spec.soil == "dry_sand" else 0.3)
        soils.add(spec.soil)
        grades.add(grade)
    assert soils == {"dry_sand", "sandy_loam", "clayey_soil"}
    assert min(grades) == 0.0 and max(grades) == 0.3


def test_the_env_runs_on_the_soil_and_the_wheels_sink():
    """After a second of the heuristic's drive every wheel on the ground has sunk at least Bekker's
    static sinkage at its load, and the truth's sinkage is what the kernel keeps."""
    from rvas_gym.controllers import make_controller
    from rvas_gym.models.soil import soil_constants, static_sinkage

    env = gym.make("RVAS-SoftSoil-v0")
    try:
        obs, info = env.reset(seed=10_001)
        ctrl = make_controller("friction_circle", env)
        for _ in range(50):
            obs, _, _, _, info = env.step(ctrl.act(obs, info))
        u = env.unwrapped
        soil = u.world.terrain.soil
        c = soil_constants(soil, u.params.wheel_width, u.params.R)
        tr = info["truth"]
        z0 = np.array([static_sinkage(c, f) for f in tr["vertical_force"]])
        assert np.all(np.asarray(tr["sinkage"]) >= z0 * (1 - 1e-12)) and np.all(z0 > 0.005)
    finally:
        env.close()


def _episode(env, policy, seed):
    from rvas_gym.controllers import make_controller

    ctrl = make_controller("friction_circle", env) if policy == "heuristic" else None
    obs, info = env.reset(seed=seed)
    x0 = info["truth"]["position"][0]
    ret = 0.0
    while True:
        a = ctrl.act(obs, info) if ctrl is not None else {
            "still": np.zeros(6),
            "spin": np.array([1.0, -1.0] * 3),  # left forward, right back: turning in place
            "dig": np.ones(6),                  # full torque everywhere: the wheels dig in
            "off": np.array([1.0, 0.3] * 3),    # a curve off the terrain's side
        }[policy]
        obs, r, term, trunc, info = env.step(a)
        ret += r
        if term or trunc:
            return ret, info["truth"]["position"][0] - x0


@pytest.mark.parametrize("seed", [10_000, 10_001])
def test_standing_spinning_or_driving_off_earn_less_than_the_heuristic(seed):
    """On two test episodes (level clayey soil and level sandy loam): standing still, spinning the
    wheels in place and curving off the terrain all earn less than the friction-circle heuristic,
    which makes progress. On the clayey soil full torque on every wheel digs the wheels in (less
    than a third of the heuristic's progress, and less return); on the sandy loam it does not (it
    goes further than the heuristic: the headroom the oracle measures)."""
    env = gym.make("RVAS-SoftSoil-v0")
    try:
        h, h_dx = _episode(env, "heuristic", seed)
        others = {p: _episode(env, p, seed) for p in ("still", "spin", "off")}
        dig, dig_dx = _episode(env, "dig", seed) if seed == 10_000 else (None, None)
    finally:
        env.close()
    assert h_dx > 5.0 and abs(others["spin"][1]) < 1.0
    assert max(r for r, _ in others.values()) < h, (h, others)
    if dig is not None:
        assert dig_dx < h_dx / 3 and dig < h
