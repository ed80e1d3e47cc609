"""Gymnasium environments (registered by ``import rvas_gym``): see :class:`RVASEnv`, its vector
form :class:`RVASVectorEnv` (``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``),
and the Stable-Baselines3 adapters in :mod:`rvas_gym.envs.sb3` (``SB3VecEnv``,
``SubprocSB3VecEnv``, ``make_sb3_vec_env``; they need the ``train`` extra)."""

from rvas_gym.envs.rvas_env import MODE_KEYS, RVASEnv, default_config_dict
from rvas_gym.envs.vector import RVASVectorEnv

__all__ = ["RVASEnv", "RVASVectorEnv", "MODE_KEYS", "default_config_dict", "SB3VecEnv", "SubprocSB3VecEnv",
           "make_sb3_vec_env"]


def __getattr__(name):  # the SB3 adapters load stable-baselines3 only when asked for
    if name in ("SB3VecEnv", "SubprocSB3VecEnv", "make_sb3_vec_env"):
        from rvas_gym.envs import sb3

        return getattr(sb3, name)
    raise AttributeError(f"module 'rvas_gym.envs' has no attribute {name!r}")
