"""Gymnasium environments (registered by ``import rvas_gym``): see :class:`RVASEnv`."""

from rvas_gym.envs.rvas_env import RVASEnv, default_config_dict

__all__ = ["RVASEnv", "default_config_dict"]
