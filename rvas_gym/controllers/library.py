"""Controllers: the friction-circle heuristic, simpler baselines and saved SB3 policies."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rvas_gym.control import (FrictionCircleAllocator, UpperLayer, command_from_torques, equal_side_forces,
                              torques_from_forces)  # noqa: F401
from rvas_gym.envs.observations import decode
from rvas_gym.vehicle import VehicleParams


class Controller:
    """Base class: ``act(obs, info) -> action`` in ``[-1, 1]^6`` and ``reset()``.

    :param params: the vehicle the controller assumes.
    :param dt: control period, s.
    :param oracle: read the ground truth (``info["truth"]``) instead of the observation.
    """

    name = "controller"

    def __init__(self, params: VehicleParams, dt: float, oracle: bool = False):
        self.params = params
        self.dt = float(dt)
        self.oracle = bool(oracle)

    @classmethod
    def for_env(cls, env, **kwargs) -> "Controller":
        """A controller for a (possibly wrapped) :class:`~rvas_gym.envs.RVASEnv`."""
        u = env.unwrapped
        if u.obs_mode == "raw_sensors" and not kwargs.get("oracle", False):
            raise ValueError(f"{cls.__name__} needs obs_mode 'estimated' or 'ground_truth' (it reads the estimates)")
        if u.action_mode != "torque":
            raise ValueError(f"{cls.__name__} outputs torque commands: use action_mode='torque'")
        return cls(u.params, u.dt, **kwargs)

    def reset(self) -> None:
        pass

    def _state(self, obs, info) -> dict:
        """Named quantities the controller works from: decoded observation, or truth if oracle."""
        if self.oracle:
            t = info["truth"]
            return {"velocity": t["velocity"][:2], "angular_velocity": t["angular_velocity"],
                    "slip_ratio": t["slip_ratio"], "longitudinal_force": t["longitudinal_force"],
                    "lateral_force": t["lateral_force"], "vertical_force": t["vertical_force"],
                    "omega_dot": t["omega_dot"], "command": np.asarray(info["command"]), "omega": t["omega"],
                    "friction_estimate": t["mu"]}
        o = obs["policy"] if isinstance(obs, dict) else obs
        return decode(o, self.params)

    def act(self, obs, info) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


class FrictionCircleController(Controller):
    """The friction-circle torque distribution (``rvas_gym.control.FrictionCircleAllocator``):
    PI speed and yaw-rate upper layer, workload-minimising allocation within each wheel's
    friction circle using the estimated ``F_z`` and ``F_y``, and a nominal ``mu`` of 0.8 (the
    default); with ``online_mu=True`` the observation's online friction estimate (capped at the
    nominal value)."""

    name = "friction_circle"

    def __init__(self, params, dt, oracle=False, mu_nominal: float = 0.8, online_mu: bool = False):
        super().__init__(params, dt, oracle)
        self.allocator = FrictionCircleAllocator(params, dt, mu_nominal, online_mu)

    def reset(self) -> None:
        self.allocator.reset()

    def act(self, obs, info) -> np.ndarray:
        s = self._state(obs, info)
        v_cmd, r_cmd = s["command"]
        return self.allocator(v_cmd, r_cmd, v=s["velocity"][0], r=s["angular_velocity"][2],
                              slip=s["slip_ratio"], f_x=s["longitudinal_force"], f_y=s["lateral_force"],
                              f_z=s["vertical_force"], mu=s["friction_estimate"]).astype(np.float32)


class EqualTorqueController(Controller):
    """The same upper layer; every wheel of a side gets the same force (no distribution)."""

    name = "equal_torque"

    def __init__(self, params, dt, oracle=False):
        super().__init__(params, dt, oracle)
        self.upper = UpperLayer(params, dt)

    def reset(self) -> None:
        self.upper.reset()

    def _equal_torques(self, s) -> np.ndarray:
        v_cmd, r_cmd = s["command"]
        fx_des, mz_des = self.upper(v_cmd, r_cmd, s["velocity"][0], s["angular_velocity"][2])
        omega_dot_des = fx_des / (self.params.m_total * self.params.R)
        return torques_from_forces(self.params, equal_side_forces(self.params, fx_des, mz_des), omega_dot_des)

    def act(self, obs, info) -> np.ndarray:
        s = self._state(obs, info)
        return command_from_torques(self.params, self._equal_torques(s)).astype(np.float32)


class SlipPIController(EqualTorqueController):
    """Equal torque per side, with a per-wheel slip-ratio PI limiter: torque is cut in proportion
    to (and with the integral of) the slip ratio's excess over ``slip_target`` (0.1), once the
    wheel or the vehicle moves faster than five times the tire's ``v_eps``."""

    name = "slip_pi"

    def __init__(self, params, dt, oracle=False, slip_target: float = 0.1, kp: float = 4.0, ki: float = 20.0):
        super().__init__(params, dt, oracle)
        self.slip_target, self.kp, self.ki = slip_target, kp, ki
        self.min_speed = 5 * params.tire.v_eps_m_s
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.integral = np.zeros(6)

    def act(self, obs, info) -> np.ndarray:
        s = self._state(obs, info)
        base = command_from_torques(self.params, self._equal_torques(s))
        # slip is only meaningful once the wheel or the vehicle moves (eq. 2's regularised
        # denominator makes it noise at standstill)
        moving = np.maximum(np.abs(s["omega"]) * self.params.R, abs(s["velocity"][0])) > self.min_speed
        excess = np.where(moving, np.abs(s["slip_ratio"]) - self.slip_target, -self.slip_target)
        self.integral = np.clip(self.integral + np.where(excess > 0, excess, -0.5 * self.slip_target) * self.dt, 0.0, 1.0)
        cut = np.clip(self.kp * np.maximum(excess, 0.0) + self.ki * self.integral, 0.0, 1.0)
        return (base * (1.0 - cut)).astype(np.float32)


class SB3PolicyController(Controller):
    """A saved Stable-Baselines3 policy (``.zip``), acting deterministically."""

    name = "sb3"

    def __init__(self, params, dt, path: str | Path, oracle: bool = False):
        super().__init__(params, dt, oracle)
        from stable_baselines3 import PPO

        self.path = Path(path)
        if not self.path.exists():
            raise ValueError(f"no saved policy at {self.path}")
        self.model = PPO.load(str(self.path), device="cpu")
        self.name = f"sb3:{self.path.stem}"

    def act(self, obs, info) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float32)


CONTROLLERS = {c.name: c for c in (FrictionCircleController, EqualTorqueController, SlipPIController)}


def make_controller(name: str, env, **kwargs) -> Controller:
    """A controller by name (``friction_circle``, ``equal_torque``, ``slip_pi``, or ``sb3:PATH``)."""
    if name.startswith("sb3:"):
        return SB3PolicyController.for_env(env, path=name[4:], **kwargs)
    try:
        return CONTROLLERS[name].for_env(env, **kwargs)
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose one of {sorted(CONTROLLERS)} or sb3:PATH") from None
