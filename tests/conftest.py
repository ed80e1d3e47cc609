import numpy as np
import pytest

from rvas_gym.sim.terrain import TerrainSpec

SMALL_FLAT = TerrainSpec("flat", size=(60.0, 20.0), resolution=1.0)


@pytest.fixture
def small_flat():
    return SMALL_FLAT


def run(world, command, seconds):
    """Step ``world`` with a constant command; returns the list of truths."""
    n = int(round(seconds / world.control_dt))
    u = np.asarray(command, dtype=float)
    return [world.step(u) for _ in range(n)]

SMALL_ROUGH = {"kind": "rough", "size": (60.0, 16.0), "resolution": 0.2, "params": {"amplitude": 0.05}}
"""A small rough terrain for training smoke tests."""
TINY_PPO = """
RVAS-v0:
  n_envs: 2
  n_timesteps: 256
  policy: 'MlpPolicy'
  n_steps: 32
  batch_size: 32
  n_epochs: 1
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  policy_kwargs: "dict(net_arch=[16])"
"""
"""rl-zoo hyperparameters of a PPO run of a few hundred steps."""


def reward_alone(inputs, weights, terms, only_positive: bool = True):
    """One vehicle's reward and terms, ``(float, {name: float})``: ``compute_rewards`` of a batch of
    that vehicle alone (the one reward path)."""
    from rvas_gym.envs import tasks

    r, parts = tasks.compute_rewards(tasks.RewardInputs.stack([inputs]), weights, terms, only_positive)
    return float(r[0]), {k: float(v[0]) for k, v in parts.items()}
