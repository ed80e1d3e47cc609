"""Each task pays for what its name asks: on skid steering, making the commanded turn must earn more
than declining it (with the default weights a plain PPO policy learned to skip every turn: the slip
a skid-steer turn needs cost more than the yaw rate earned)."""

import gymnasium as gym
import numpy as np
import pytest

import rvas_gym  # noqa: F401
from rvas_gym.controllers import make_controller
from rvas_gym.controllers.library import FrictionCircleController
from rvas_gym.envs import tasks
from rvas_gym.evaluate import run_episode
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
             orientation=np.array([0.0, 0.0, 0.0, 1.0]))
    return TruthState(**f)


def _reward(weights, r, slip, r_cmd):
    s = tasks.RewardInputs(_turning(r, slip), (0.0, r_cmd), np.zeros(6), np.zeros(6), RVAS, 0.5, None)
    return tasks.compute_reward(s, weights, tasks.reward_terms())[0]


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


def test_on_skid_steering_the_heuristic_outscores_itself_declining_the_turns():
    """A held-out episode (three turns, two of them in place): the heuristic's return is at least
    30% above that of the same heuristic driving straight (measured: 1,414 against 798 over six
    episodes; with the default weights it was 575 against 750)."""
    env = gym.make("RVAS-SkidSteer-v0")
    try:
        turned = run_episode(env, make_controller("friction_circle", env), 10_000)
        declined = run_episode(env, _Straight.for_env(env), 10_000)
    finally:
        env.close()
    assert turned["yaw_rmse"] < declined["yaw_rmse"], (turned, declined)
    assert turned["return"] > 1.3 * declined["return"], (turned, declined)
