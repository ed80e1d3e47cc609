"""RVAS-Climb-v0: the course terrain, the progress reward, and what degenerate controllers earn
against the heuristic."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import rvas_gym  # noqa: F401 - registers the ids
from rvas_gym.envs import tasks
from rvas_gym.envs.tasks import RewardInputs, reward_progress
from rvas_gym.sim.terrain import TerrainSpec, course_obstacles, generate
from rvas_gym.vehicle import RVAS


# ------------------------------------------------------------------ the course
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_course_holds_its_obstacles_at_their_height_where_it_says(seed):
    """Heights are 0 or +-height only; every full-width obstacle spans the width at its x range, a
    rock only the 0.6 m strip under one side's wheels; obstacles start ``first_step_x`` past the
    start line and come every 4-6 m (5 m +-20%); the same seed gives the same course."""
    spec = TerrainSpec("course", params={"height": 0.2, "mu": 0.5})
    t = generate(spec, seed=seed)
    assert set(np.unique(t.heights)) <= {-0.2, 0.0, 0.2}
    obs = course_obstacles(spec, np.random.default_rng(seed))
    start = t.start_xy[0]
    assert obs[0][1] == pytest.approx(start + 6.0)
    gaps = np.diff([o[1] for o in obs])
    assert np.all((gaps >= 4.0 - 1e-9) & (gaps <= 6.0 + 1e-9))
    ys = t.y0 + np.arange(t.shape[0]) * t.resolution
    for kind, x0, x1, side in obs:
        mid = t.height_at(np.full_like(ys, 0.5 * (x0 + x1)), ys)
        if kind == "rock":
            under = np.abs(ys - side * 0.66) <= 0.3 - 1e-9
            assert np.all(mid[under] == 0.2) and np.all(mid[np.abs(ys - side * 0.66) > 0.3 + 0.05] == 0.0)
        else:
            assert np.all(mid == (-0.2 if kind == "ditch" else 0.2)), kind
    np.testing.assert_array_equal(t.heights, generate(spec, seed=seed).heights)
    assert {o[0] for o in course_obstacles(spec, np.random.default_rng(0))} == {"block", "ledge", "ditch", "rock"}


def test_the_climb_task_draws_heights_of_a_tenth_to_one_wheel_radius():
    heights = dict(tasks.TASKS["climb"].terrains[0][1])["height"]
    assert min(heights) == pytest.approx(0.1 * RVAS.R, rel=1e-3) and max(heights) == pytest.approx(RVAS.R, rel=1e-3)


# ------------------------------------------------------------------ the progress reward
def _inputs(dx, v_cmd=1.5, dt=0.02):
    return RewardInputs(None, (v_cmd, 0.0), np.zeros(6), np.zeros(6), RVAS, 0.5, None,
                        np.array([dx, 0.0]), dt)


@pytest.mark.parametrize("v_cmd, dx, expected", [
    (1.5, 0.03, 1.0),          # at the commanded speed: 1 a step
    (1.5, 0.015, 0.5),         # at half of it
    (1.5, 0.06, 1.0),          # twice as fast earns no more
    (1.5, -0.03, -1.0),        # backing off costs as much
    (0.0, 0.0124, 1.0),        # a zero command: the reference is 10% of top speed (0.62 m/s)
    (0.0, 0.0062, 0.5),
])
def test_progress_pays_the_advance_against_the_commanded_speed(v_cmd, dx, expected):
    assert float(reward_progress(_inputs(dx, v_cmd))) == pytest.approx(expected, rel=1e-12)


def test_progress_over_an_episode_is_the_distance_made_along_the_course():
    """With only the progress term on (weight 1, no clip at 0), an equal-torque drive's summed
    progress reward times the reference step ``v_cmd dt`` is the c.g.'s advance along x, to
    rounding (each step's displacement telescopes), as long as no step was clipped at +-1."""
    w = {k: 0.0 for k in tasks.REWARD_WEIGHTS} | {"progress": 1.0}
    env = gym.make("RVAS-Climb-v0", reward_weights=w, only_positive_rewards=False)
    obs, info = env.reset(seed=10_006)  # 8 cm obstacles at mu 0.8
    x0 = info["truth"]["position"][0]
    total, clipped = 0.0, 0
    for _ in range(300):
        obs, r, term, trunc, info = env.step(np.full(6, 0.03))
        total += info["reward_progress"]
        clipped += abs(info["reward_progress"]) >= 1.0
    v_cmd = info["command_applied"][0]
    assert clipped == 0
    assert total * v_cmd * 0.02 == pytest.approx(info["truth"]["position"][0] - x0, rel=1e-9, abs=1e-12)
    assert info["truth"]["position"][0] - x0 > 1.0
    env.close()


# ------------------------------------------------------------------ what the task pays for
def _episode(env, policy, seed):
    from rvas_gym.controllers import make_controller

    ctrl = make_controller("friction_circle", env) if policy == "heuristic" else None
    obs, info = env.reset(seed=seed)
    x0 = info["truth"]["position"][0]
    if ctrl is not None:
        ctrl.reset()
    ret = 0.0
    while True:
        a = ctrl.act(obs, info) if ctrl is not None else {
            "still": np.zeros(6),
            "spin": np.array([1.0, -1.0] * 3),  # left forward, right back: turning in place, no progress
            "off": np.array([1.0, 0.3] * 3),    # a curve off the course's side
        }[policy]
        obs, r, term, trunc, info = env.step(a)
        ret += r
        if term or trunc:
            return ret, info["truth"]["position"][0] - x0, info["terminated_by"]


@pytest.mark.parametrize("seed", [10_005, 10_006])
def test_standing_spinning_in_place_or_driving_off_earn_less_than_the_heuristic(seed):
    """On two test courses (0.16 m and 0.08 m obstacles at mu 0.8): standing still, spinning the
    wheels in place (a turn on the spot makes no progress) and curving off the course's side all
    earn less than the friction-circle heuristic, which makes progress."""
    env = gym.make("RVAS-Climb-v0")
    try:
        h, h_dx, _ = _episode(env, "heuristic", seed)
        still, _, _ = _episode(env, "still", seed)
        spin, spin_dx, _ = _episode(env, "spin", seed)
        off, _, end = _episode(env, "off", seed)
    finally:
        env.close()
    assert h_dx > 5.0 and abs(spin_dx) < 1.0 and end == "off_terrain"
    assert max(still, spin, off) < h, (h, still, spin, off)


# ------------------------------------------------------------------ the terrain preview
def test_the_terrain_preview_reports_a_step_ahead_of_the_front_wheels_before_they_reach_it():
    """``terrain_preview`` with its noise off, on a step field whose first 0.1 m step begins 1.9 m
    past the start line: at the start every wheel's four readings (0.25-1.0 m ahead) are the
    step's height over R exactly where the step lies by its own geometry (the front wheels'
    centres sit 1.07 m ahead of the c.g., so their last reading falls on the step) and 0 where the
    ground is flat; the friction readings are the terrain's mu; the layout appends 48 entries."""
    terrain = {"kind": "steps", "params": {"step_height": 0.1, "first_step_x": 1.9, "step_length": 1.5,
                                           "spacing": 6.0, "mu": 0.55}}
    env = gym.make("RVAS-Climb-v0", terrain=terrain,
                   terrain_preview={"height_noise": 0.0, "mu_noise": 0.0})
    plain = gym.make("RVAS-Climb-v0", terrain=terrain)
    try:
        obs, info = env.reset(seed=1)
        assert obs.shape == (plain.observation_space.shape[0] + 48,) == env.observation_space.shape
        u = env.unwrapped
        x_cg = info["truth"]["position"][0]
        start = u.world.terrain.start_xy[0]
        wheel_x = x_cg + RVAS.wheel_centres_static()[:, 0]
        d = np.array([0.25, 0.5, 0.75, 1.0])
        rel = wheel_x[:, None] + d[None, :] - (start + 1.9)
        on_step = (rel >= 0) & (rel < 1.5)
        expected = np.where(on_step, 0.1 / RVAS.R, 0.0)
        got = obs[-48:-24].reshape(6, 4)
        np.testing.assert_allclose(got, expected, atol=1e-6)
        assert on_step[:2].any() and not on_step[2:].any()
        np.testing.assert_allclose(obs[-24:], 0.55, atol=1e-6)
    finally:
        env.close()
        plain.close()


def test_the_preview_is_seeded_noisy_and_refused_when_malformed():
    """Its noise is the stated deviation (0.01 m over R on flat ground, to 15% on 240 readings), the
    same seed repeats it, and a bad field is refused naming it."""
    a, b = gym.make("RVAS-Climb-v0", terrain="flat", terrain_preview=True), gym.make(
        "RVAS-Climb-v0", terrain="flat", terrain_preview=True)
    try:
        oa, _ = a.reset(seed=3)
        ob, _ = b.reset(seed=3)
        np.testing.assert_array_equal(oa, ob)
        heights = np.concatenate([a.step(np.zeros(6))[0][-48:-24] for _ in range(10)])
        assert np.std(heights) == pytest.approx(0.01 / RVAS.R, rel=0.15)
    finally:
        a.close()
        b.close()
    with pytest.raises(ValueError, match=r"unknown terrain_preview field\(s\) \['range'\]"):
        gym.make("RVAS-Climb-v0", terrain_preview={"range": 2.0})
    with pytest.raises(ValueError, match=r"terrain_preview\['distances'\]=\(0.0,\) must be 1 to 16 distances"):
        gym.make("RVAS-Climb-v0", terrain_preview={"distances": (0.0,)})


def test_the_prototype_climbs_a_course_at_its_own_scale_and_a_curriculum_lowers_the_obstacles():
    """The task's heights are the full-size vehicle's wheel radii: for the prototype (scale 0.1)
    they scale with it, so its obstacles stay within 0.1-1.0 of its own wheel radius (unscaled, the
    largest would be ten of its radii); at difficulty 0.5 they are half as high."""
    from rvas_gym.vehicle import PROTOTYPE

    env = gym.make("RVAS-Climb-v0", vehicle="prototype")
    try:
        for seed in range(10_000, 10_005):
            env.reset(seed=seed)
            h = float(np.abs(env.unwrapped.world.terrain.heights).max())
            assert 0.1 * 0.31 * 0.1 - 1e-12 <= h <= 0.31 * 0.1 + 1e-12 and h <= 1.0 * PROTOTYPE.R
        env.unwrapped.set_difficulty(0.5)
        env.reset(seed=10_000)
        half = float(np.abs(env.unwrapped.world.terrain.heights).max())
        env.unwrapped.set_difficulty(1.0)
        env.reset(seed=10_000)
        assert half == pytest.approx(0.5 * float(np.abs(env.unwrapped.world.terrain.heights).max()))
    finally:
        env.close()
