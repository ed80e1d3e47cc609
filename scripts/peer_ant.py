"""The peer of the single env's speed goal: AntBulletEnv-v0's steps per second and real-time factor.

pybullet ships pybullet_envs, written for gym < 0.22. To run it beside this package without touching
its environment, install gym 0.26 into a folder of its own, with a one-line pkg_resources shim:

    pip install --target /tmp/gymlib "gym==0.26.2" gym_notices --no-deps
    echo 'from packaging.version import parse as parse_version' > /tmp/gymlib/pkg_resources.py
    PYTHONPATH=/tmp/gymlib python scripts/peer_ant.py

Three rounds of 1,000 random-action steps of the bare env (its old four-tuple step), one core.
"""
import sys, time, warnings
warnings.filterwarnings("ignore")
import gym
import gym.envs.registration as reg
class _Registry(dict):
    """gym 0.26's registry with the pre-0.22 attribute pybullet_envs reads."""
    @property
    def env_specs(self):
        return self
reg.registry = _Registry(reg.registry)
gym.envs.registry = reg.registry
import pybullet_envs  # noqa: F401
import numpy as np
env = gym.make("AntBulletEnv-v0", disable_env_checker=True).unwrapped  # the bare env (old 4-tuple API)
u = env.unwrapped
env.reset()
rng = np.random.default_rng(0)
rates = []
for r in range(3):
    t0 = time.perf_counter()
    for _ in range(1000):
        out = env.step(rng.uniform(-1, 1, env.action_space.shape))
        if out[2]:
            env.reset()
    rates.append(1000 / (time.perf_counter() - t0))
dt = u.scene.dt  # timestep 0.0165/4 times frame_skip 4
import json
print("RESULT " + json.dumps({"steps_per_s": [round(x) for x in rates], "control_dt": dt, "rtf": [round(x * dt, 2) for x in rates]}))
