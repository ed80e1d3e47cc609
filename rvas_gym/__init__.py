"""rvas-gym: a reinforcement-learning testbed for traction control and torque distribution on a
six-wheeled in-wheel-motor vehicle with articulated suspension (RVAS).

``import rvas_gym`` registers the Gymnasium ids ``RVAS-v0``, ``RVAS-Traction-v0``,
``RVAS-SkidSteer-v0``, ``RVAS-Climb-v0`` and ``RVAS-SoftSoil-v0`` (:class:`rvas_gym.envs.RVASEnv` documents
them).
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

ENV_IDS = {
    "RVAS-v0": ("general", 1000),
    "RVAS-Traction-v0": ("traction", 1000),
    "RVAS-SkidSteer-v0": ("skid_steer", 750),
    "RVAS-Climb-v0": ("climb", 750),
    "RVAS-SoftSoil-v0": ("soft_soil", 750),
}
"""The registered ids: ``{id: (task name, max_episode_steps)}`` (the tasks are
:data:`rvas_gym.envs.tasks.TASKS`; an episode is the task's ``episode_seconds`` at 50 Hz)."""

for _id, (_task, _steps) in ENV_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point="rvas_gym.envs.rvas_env:RVASEnv", max_episode_steps=_steps,
                 kwargs={"task": _task}, vector_entry_point="rvas_gym.envs.vector:RVASVectorEnv")
