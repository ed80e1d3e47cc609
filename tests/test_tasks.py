"""Each task pays for what its name asks: making the commanded turn must earn more than declining it
(with the default weights a plain PPO policy learned to skip every skid-steer turn: the slip a turn
needs cost more than the yaw rate earned), and on the general task a vehicle that makes the turns
stays on the terrain."""

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import reward_alone
import rvas_gym  # noqa: F401
from rvas_gym.controllers import make_controller
from rvas_gym.controllers.library import FrictionCircleController
from rvas_gym.envs import tasks
from rvas_gym.experiments.harness import run_episode
from rvas_gym.state import COMMON_FIELDS, TruthState
from rvas_gym.vehicle import RVAS

SKID = tasks.TASKS["skid_steer"]


def _turning(r, slip):
    """A vehicle turning in place (v_x 0) at yaw rate ``r`` with every wheel at ``slip``."""
    f = {k: np.zeros(6) for k in COMMON_FIELDS}
    f.update(time=0.0, rpy=np.zeros(3), velocity=np.zeros(3), acceleration=np.zeros(3),
             angular_velocity=np.array([0.0, 0.0, r]), slip_ratio=np.full(6, slip), motor_torque=np.zeros(6),
             wheel_rate=np.zeros(6), aligning_torque=np.zeros(6), rolling_resistance_torque=np.zeros(6),
             mu=np.full(6, 0.8), contact=np.ones(6, bool), motor_current=np.zeros(6), position=np.zeros(3),
             orientation=np.array([0.0, 0.0, 0.0, 1.0]), sinkage=np.zeros(6))
    return TruthState(**f)


def _reward(weights, r, slip, r_cmd):
    s = tasks.RewardInputs(_turning(r, slip), (0.0, r_cmd), np.zeros(6), np.zeros(6), RVAS, 0.5, None)
    return reward_alone(s, weights, tasks.reward_terms())[0]


@pytest.mark.parametrize("r_cmd", np.linspace(0.3, 1.2, 7))
def test_a_skid_steer_turn_made_with_heavy_slip_earns_more_than_declining_it(r_cmd):
    """For every turn-in-place rate the task commands: turning at the commanded rate with every wheel
    at slip 0.5 (twice the heuristic's mean |slip| on the task) earns more per step than standing
    still with no slip, by at least half the yaw term's weight. With the default weights it earns
    less (the flaw the task's own weights remove)."""
    weights = tasks.reward_weights(task=SKID)
    turned, declined = _reward(weights, r_cmd, 0.5, r_cmd), _reward(weights, 0.0, 0.0, r_cmd)
    assert turned - declined > 0.5 * weights["yaw_rate"], (turned, declined)
    default = tasks.reward_weights()
    assert _reward(default, r_cmd, 0.5, r_cmd) < _reward(default, 0.0, 0.0, r_cmd)


def test_task_weights_sit_between_the_defaults_and_a_users():
    assert tasks.reward_weights(task=SKID)["yaw_rate"] == 2.0
    assert tasks.reward_weights({"yaw_rate": 0.7}, task=SKID)["yaw_rate"] == 0.7
    assert tasks.reward_weights(task=tasks.TASKS["traction"]) == tasks.reward_weights()
    env = gym.make("RVAS-SkidSteer-v0")
    try:
        assert env.unwrapped.reward_weights["slip"] == 1.0
    finally:
        env.close()


class _Straight(FrictionCircleController):
    """The friction-circle heuristic told the yaw-rate command is 0: it declines every turn."""

    def _state(self, obs, info):
        s = super()._state(obs, info)
        s["command"] = np.array([s["command"][0], 0.0])
        return s


@pytest.mark.parametrize("env_id, seed", [("RVAS-SkidSteer-v0", 10_000), ("RVAS-v0", 10_002)])
def test_the_heuristic_outscores_itself_declining_the_turns(env_id, seed):
    """A held-out episode (skid steering: three turns, two of them in place; general: turns at
    speed and in place on rough ground): the heuristic's return is at least 30% above that of the
    same heuristic driving straight, and it tracks the yaw rate better. Measured on the ten test
    episodes: skid steering 1,744.2 against 807.3; RVAS-v0 2,651.8 against 2,053.1 (with the
    default weights skid steering had been 575 against 750 over six episodes, and RVAS-v0, on a
    40 m wide terrain with turns drawn at random, 928.3 against 1,100.0)."""
    env = gym.make(env_id)
    try:
        turned = run_episode(env, make_controller("friction_circle", env), seed)
        declined = run_episode(env, _Straight.for_env(env), seed)
    finally:
        env.close()
    assert turned["yaw_rmse"] < declined["yaw_rmse"], (turned, declined)
    assert turned["return"] > 1.3 * declined["return"], (turned, declined)


# ----------------------------------------------------------------------- the general task's course


@settings(max_examples=300, deadline=None)
@given(heading=st.floats(-1e3, 1e3, allow_nan=False), y=st.floats(-1e4, 1e4, allow_nan=False),
       drawn=st.sampled_from([-0.4, -1e-300, 0.0, 1e-300, 0.4]))
def test_a_turn_beyond_the_deadband_turns_toward_the_course_the_shorter_way(heading, y, drawn):
    """``course_sign``: a turn whose start heading is more than the deadband off the course's
    heading ``-atan(y / L)`` turns toward it, the shorter way round (a small turn in that direction
    shrinks the wrapped heading error); within the deadband it keeps the drawn direction."""
    sign = tasks.course_sign(heading, y, drawn)
    assert sign in (-1.0, 1.0)
    err = math.remainder(-math.atan2(y, tasks.COURSE_LOOKAHEAD) - heading, 2 * math.pi)
    if abs(err) <= tasks.COURSE_DEADBAND:
        assert sign == (1.0 if drawn >= 0 else -1.0)
    elif abs(err) < math.pi - 1e-6:
        after = math.remainder(-math.atan2(y, tasks.COURSE_LOOKAHEAD) - (heading + sign * 1e-3), 2 * math.pi)
        assert abs(after) < abs(err)


def test_course_sign_on_the_centre_line_and_off_it():
    """On the centre line, heading along +x: the drawn direction stands; 10 m left of it (y > 0),
    heading along +x: turn right (clockwise); heading back along -x on the centre line: either way
    is as short, and the turn is made (no NaN, no zero); a non-finite heading keeps the drawn turn."""
    assert tasks.course_sign(0.0, 0.0, -0.3) == -1.0 and tasks.course_sign(0.0, 0.0, 0.3) == 1.0
    assert tasks.course_sign(0.0, 10.0, 0.3) == -1.0 and tasks.course_sign(0.0, -10.0, -0.3) == 1.0
    assert tasks.course_sign(math.pi, 0.0, 0.3) in (-1.0, 1.0)
    assert tasks.course_sign(float("nan"), 0.0, -0.3) == -1.0


def test_only_the_general_task_keeps_its_course_and_widens_its_terrain():
    """The traction and skid-steering tasks keep their terrain (40 m wide) and their drawn turns."""
    assert tasks.TASKS["general"].keep_course and tasks.TASKS["general"].width == 120.0
    for name in ("traction", "skid_steer"):
        assert not tasks.TASKS[name].keep_course and tasks.TASKS[name].width == 40.0
    spec = tasks.terrain_for(tasks.TASKS["general"], np.random.default_rng(0), 1.0)
    assert spec.size == (210.0, 120.0)


@pytest.mark.parametrize("seed", [10_005, 10_007, 10_009])
def test_the_heuristic_making_the_general_tasks_turns_stays_on_the_terrain(seed):
    """Held-out RVAS-v0 episodes on which the heuristic, tracking every drawn turn, left the old
    40 m wide terrain sideways after 524, 761 and 651 steps: with the turns steered toward the
    course on the 120 m wide terrain it drives all 1,000 steps."""
    env = gym.make("RVAS-v0")
    try:
        ctrl = make_controller("friction_circle", env)
        result = run_episode(env, ctrl, seed)
    finally:
        env.close()
    assert result["steps"] == 1000, result["steps"]


def test_each_registered_id_is_its_tasks_episode():
    """rvas_gym.ENV_IDS names a task of tasks.TASKS for every id, and its max_episode_steps is that
    task's episode_seconds at the default control rate (50 Hz), as gym.make registers it."""
    import gymnasium as gym

    from rvas_gym import ENV_IDS
    from rvas_gym.envs.tasks import TASKS

    for env_id, (task, steps) in ENV_IDS.items():
        assert task in TASKS, env_id
        assert steps == round(TASKS[task].episode_seconds * 50.0), env_id
        assert gym.spec(env_id).max_episode_steps == steps and gym.spec(env_id).kwargs["task"] == task
