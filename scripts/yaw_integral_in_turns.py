"""What the upper layer's yaw integral in turns changes for the hand-written controllers.

    python scripts/yaw_integral_in_turns.py [episodes]

With ``turn_integral=False`` (``UpperLayer``) the yaw integral grows only within 0.5 rad/s of the
command and while the allocation keeps inside its friction circles. In a skid-steer turn in place
the tires' scrub can hold the yaw rate further than that from the command against the
proportional moment alone, and the turn's wheels sit at their circles by its nature, so the
integral that would overcome the scrub never grows. ``turn_integral=True`` (the default) sets the
band aside while the command exceeds 0.25 rad/s and holds the integral only while the yaw moment
itself was not delivered.

Runs the friction-circle heuristic, equal torque and slip PI, each with the option off and on, on
the held-out test episodes (seeds from ``rvas_gym.experiments.seeds.EVAL_SEED_BASE``, as ``rvas-evaluate``
and ``rvas-study``) of RVAS-SkidSteer-v0, RVAS-Traction-v0 and RVAS-v0, and prints the return,
yaw-rate RMSE, mean |slip| and speed RMSE of each (means over the episodes) and the return paired
by episode against the option off.
"""

import sys

import gymnasium as gym
import numpy as np

import rvas_gym  # noqa: F401
from rvas_gym.controllers.library import CONTROLLERS
from rvas_gym.experiments.seeds import EVAL_SEED_BASE
from rvas_gym.experiments.harness import run_episode

ENV_IDS = ("RVAS-SkidSteer-v0", "RVAS-Traction-v0", "RVAS-v0")
KEYS = ("return", "yaw_rmse", "mean_abs_slip", "speed_rmse")


def main(episodes: int = 10) -> None:
    print("| task | controller | turn_integral | return | yaw-rate RMSE | mean abs slip | speed RMSE | return paired vs default |")
    print("|---|---|---|---|---|---|---|---|")
    for env_id in ENV_IDS:
        env = gym.make(env_id, info_level="full")
        try:
            for name, cls in CONTROLLERS.items():
                base = None
                for flag in (False, True):
                    ctl = cls.for_env(env, turn_integral=flag)
                    rows = [run_episode(env, ctl, EVAL_SEED_BASE + k) for k in range(episodes)]
                    ret = np.array([r["return"] for r in rows])
                    means = [float(np.mean([r[k] for r in rows])) for k in KEYS]
                    paired = "" if base is None else f"{np.mean(ret - base):+.1f}"
                    base = ret if base is None else base
                    print(f"| {env_id} | {name} | {flag} | {means[0]:.1f} | {means[1]:.3f} | {means[2]:.3f} | "
                          f"{means[3]:.3f} | {paired} |", flush=True)
        finally:
            env.close()


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10)
