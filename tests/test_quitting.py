"""Ending an episode never pays: the reward's law, and the issue's scenario on every registered id
(a PPO run once learned to drive off the terrain, because the per-step penalties outweighed what
staying earned)."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import reward_alone
import rvas_gym  # noqa: F401
from rvas_gym import ENV_IDS
from rvas_gym.envs import tasks
from rvas_gym.state import COMMON_FIELDS, TruthState
from rvas_gym.vehicle import RVAS

finite = st.floats(-1e6, 1e6, allow_nan=False)
six = st.lists(finite, min_size=6, max_size=6).map(np.array)
unit6 = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array)


def _truth(slip, torque, rate, v, r):
    f = {k: np.zeros(6) for k in COMMON_FIELDS}
    f.update(time=0.0, rpy=np.zeros(3), velocity=np.array([v, 0.0, 0.0]), acceleration=np.zeros(3),
             angular_velocity=np.array([0.0, 0.0, r]), slip_ratio=slip, motor_torque=torque, wheel_rate=rate,
             aligning_torque=np.zeros(6), rolling_resistance_torque=np.zeros(6), mu=np.full(6, 0.8),
             contact=np.ones(6, bool), motor_current=np.zeros(6), position=np.zeros(3),
             orientation=np.array([0.0, 0.0, 0.0, 1.0]), sinkage=np.zeros(6))
    return TruthState(**f)


@settings(max_examples=300, deadline=None)
@given(slip=six, torque=six, rate=six, v=finite, r=finite, cmd=st.tuples(finite, finite), a=unit6, a_prev=unit6,
       end=st.sampled_from([None, "rollover", "off_terrain"]))
def test_a_running_step_earns_at_least_zero_and_a_terminating_one_at_most_its_running_part(
        slip, torque, rate, v, r, cmd, a, a_prev, end):
    """With the default weights and clip, for any state: a step that does not terminate earns >= 0;
    the same step ending the episode earns exactly that minus a non-negative penalty. So a return
    cut short by a termination is at most the return of going on (which adds steps earning >= 0)."""
    weights, terms = tasks.reward_weights(), tasks.reward_terms()
    s = tasks.RewardInputs(_truth(slip, torque, rate, v, r), cmd, a, a_prev, RVAS, 0.5, None)
    going_on, _ = reward_alone(s, weights, terms)
    assert going_on >= 0.0
    ending, _ = reward_alone(dataclasses.replace(s, terminated_by=end), weights, terms)
    assert ending <= going_on
    if end is not None:
        assert ending == pytest.approx(going_on - 10.0, abs=1e-9)


def _episode(env_id, policy, seed=10_001, rollover_at=None):
    env = gym.make(env_id)
    try:
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        ret, k = 0.0, 0
        while True:
            if rollover_at == k:  # roll it over on purpose: tip it onto its side
                w = env.unwrapped.world
                c = w.client
                x, y, z = info["truth"]["position"]
                c.resetBasePositionAndOrientation(w.body, [x, y, z + 0.5], c.getQuaternionFromEuler([1.4, 0.0, 0.0]))
            a = {"still": np.zeros(6), "random": rng.uniform(-1, 1, 6), "reverse": -np.ones(6)}[policy]
            obs, reward, terminated, truncated, info = env.step(a.astype(np.float32))
            ret += reward
            k += 1
            if terminated or truncated:
                return ret, info["terminated_by"]
    finally:
        env.close()


def _level_seed(env_id, first=10_001):
    """The first seed from ``first`` on whose terrain is level (not a slope, or one of grade 0): there zero torque is not
    standing still (the vehicle rolls back off the low edge, which is quitting, not a baseline);
    the slope's own test is that a controller holds and climbs it (below)."""
    env = gym.make(env_id)
    try:
        for seed in range(first, first + 50):
            env.reset(seed=seed)
            spec = env.unwrapped.world.terrain.spec
            if spec.kind != "slope" or spec.params.get("grade", 0.1) == 0.0:  # a level "slope" of soft soil
                return seed
    finally:
        env.close()
    raise AssertionError(f"no level terrain among 50 seeds of {env_id}")


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_driving_off_or_rolling_over_earns_less_than_standing_still_or_random_driving(env_id):
    seed = _level_seed(env_id)
    still, end_still = _episode(env_id, "still", seed)
    random, end_random = _episode(env_id, "random", seed)
    off, end_off = _episode(env_id, "reverse", seed)  # full reverse torque from the start: off the -x edge
    rolled, end_rolled = _episode(env_id, "still", seed, rollover_at=50)
    assert end_still is None and end_random is None  # both ran the whole episode
    assert end_off == "off_terrain" and end_rolled == "rollover"
    assert off < min(still, random), (off, still, random)
    assert rolled < min(still, random), (rolled, still, random)


def test_on_a_slope_the_heuristic_holds_and_climbs_where_zero_torque_rolls_off():
    """A 10% grade (RVAS-Traction-v0, seed 10001): with the motors off the vehicle rolls back off
    the low edge; the friction-circle heuristic holds it through the stops and completes the
    episode, earning more than the roll-back."""
    from rvas_gym.controllers import make_controller
    from rvas_gym.experiments.harness import run_episode

    env = gym.make("RVAS-Traction-v0")
    try:
        env.reset(seed=10_001)
        assert env.unwrapped.world.terrain.spec.kind == "slope"
        held = run_episode(env, make_controller("friction_circle", env), 10_001)
    finally:
        env.close()
    rolled, end = _episode("RVAS-Traction-v0", "still", 10_001)
    assert end == "off_terrain" and held["steps"] == 1000 and held["return"] > rolled
