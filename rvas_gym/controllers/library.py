"""Controllers: the friction-circle heuristic, simpler baselines and saved SB3 policies."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from rvas_gym.allocation import (TAU_R, TAU_V, FrictionCircleAllocator, SlipLimiter, UpperLayer,  # noqa: F401
                                 command_from_torques, equal_side_forces, torques_from_forces)
from rvas_gym.envs.observations import decode
from rvas_gym.envs.rvas_env import MODE_KEYS, default_config_dict
from rvas_gym.vehicle import VehicleParams, get_vehicle


TRUTH_QUANTITIES = {
    "velocity": lambda t: np.asarray(t["velocity"])[:2], "angular_velocity": lambda t: np.asarray(t["angular_velocity"]),
    "slip_ratio": lambda t: np.asarray(t["slip_ratio"]), "longitudinal_force": lambda t: np.asarray(t["longitudinal_force"]),
    "lateral_force": lambda t: np.asarray(t["lateral_force"]), "vertical_force": lambda t: np.asarray(t["vertical_force"]),
    "omega_dot": lambda t: np.asarray(t["omega_dot"]), "omega": lambda t: np.asarray(t["omega"]),
    "friction_estimate": lambda t: np.asarray(t["mu"]), "attitude": lambda t: np.asarray(t["rpy"])[:2],
}
"""What a controller fed the ground truth reads from ``info["truth"]`` in place of each estimate it
works from (the observation's names, :func:`rvas_gym.envs.observations.decode`)."""

TRUTH_GROUPS = {
    "loads": ("vertical_force",),
    "slip": ("slip_ratio",),
    "grip": ("friction_estimate",),
    "speed": ("velocity", "angular_velocity"),
    "forces": ("longitudinal_force", "lateral_force"),
    "wheels": ("omega", "omega_dot"),
    "attitude": ("attitude",),
}
"""Groups of :data:`TRUTH_QUANTITIES` for feeding a controller the truth one kind of knowledge at a time
(``friction_circle:truth=loads``, ``friction_circle:truth=slip+loads``): which knowledge buys what."""


def truth_fields(oracle) -> tuple[str, ...]:
    """The quantities a controller reads from the truth: ``oracle=True`` all of
    :data:`TRUTH_QUANTITIES`, ``False`` none, or a collection of their names and of
    :data:`TRUTH_GROUPS`' names."""
    if isinstance(oracle, (bool, np.bool_)):
        return tuple(TRUTH_QUANTITIES) if oracle else ()
    if isinstance(oracle, str) or not hasattr(oracle, "__iter__"):
        raise ValueError(f"oracle={oracle!r}: True, False or a collection of the names of {sorted(TRUTH_QUANTITIES)} "
                         f"and {sorted(TRUTH_GROUPS)}")
    out: list[str] = []
    for name in oracle:
        got = TRUTH_GROUPS.get(name, (name,) if name in TRUTH_QUANTITIES else None)
        if got is None:
            raise ValueError(f"unknown truth quantity {name!r}; choose from {sorted(TRUTH_QUANTITIES)} or the groups "
                             f"{sorted(TRUTH_GROUPS)}")
        out += [g for g in got if g not in out]
    return tuple(out)


def env_modes(env) -> dict:
    """The :data:`~rvas_gym.envs.rvas_env.MODE_KEYS` of ``env`` (a possibly wrapped env: its
    unwrapped env's ``modes``), or of a reset's ``info["modes"]`` (a mapping), each missing one at
    the env's default."""
    if isinstance(env, Mapping):
        given = env
    else:
        u = getattr(env, "unwrapped", env)
        given = getattr(u, "modes", None)
        if given is None:
            given = {k: getattr(u, k) for k in MODE_KEYS if hasattr(u, k)}
    defaults = default_config_dict()
    return {k: given.get(k, defaults[k]) for k in MODE_KEYS}


class Controller:
    """Base class: ``act(obs, info) -> action`` in ``[-1, 1]^6`` and ``reset()``.

    :param params: the vehicle the controller assumes.
    :param dt: control period, s.
    :param oracle: read the ground truth (``info["truth"]``) instead of the observation: ``True``
        for every quantity, or a collection of names of :data:`TRUTH_QUANTITIES` and
        :data:`TRUTH_GROUPS` for those alone (the rest from the observation).

    A controller knows the env modes it works in (:meth:`check_modes`): :meth:`for_env` refuses an
    env of other modes, and ``act`` refuses on the reset's ``info["modes"]`` (the env's
    :attr:`~rvas_gym.envs.RVASEnv.modes`), so that a controller built apart from its env does not
    drive one of other modes either.

    The heuristic and the two baselines share :class:`rvas_gym.allocation.UpperLayer`; each takes its
    time constants ``tau_v`` and ``tau_r`` (s; defaults :data:`rvas_gym.allocation.TAU_V` and
    :data:`~rvas_gym.allocation.TAU_R`), so that a comparison of allocations holds the upper layer
    fixed.
    """

    name = "controller"

    def __init__(self, params: VehicleParams, dt: float, oracle=False):
        self.params = params
        self.dt = float(dt)
        self.truth_fields = truth_fields(oracle)
        self.oracle = bool(self.truth_fields)

    @classmethod
    def for_env(cls, env, **kwargs) -> "Controller":
        """A controller for a (possibly wrapped) :class:`~rvas_gym.envs.RVASEnv`; ``ValueError``
        for an env of modes it does not work in (:meth:`check_modes`)."""
        u = env.unwrapped
        fields = truth_fields(kwargs.get("oracle", False))
        refusal = cls._mode_refusal(env_modes(u), len(fields) == len(TRUTH_QUANTITIES))
        if refusal:
            raise ValueError(refusal)
        if fields and getattr(u, "info_level", "full") != "full":
            raise ValueError(f"{cls.__name__}(oracle=True) reads info['truth']: use info_level='full'")
        return cls(u.params, u.dt, **kwargs)

    @classmethod
    def _mode_refusal(cls, modes: dict, full_truth: bool) -> str | None:
        """Why a hand-written controller cannot work in an env of ``modes`` (``None`` if it can):
        it decodes the estimated or ground-truth layout (unless fed all of the truth) and commands
        torques."""
        if modes["obs_mode"] == "raw_sensors" and not full_truth:
            return f"{cls.__name__} needs obs_mode 'estimated' or 'ground_truth' (it reads the estimates)"
        if modes["action_mode"] != "torque":
            return (f"{cls.__name__} outputs torque commands: use action_mode='torque' (the env has "
                    f"action_mode={modes['action_mode']!r})")
        return None

    def check_modes(self, env) -> None:
        """``ValueError`` unless this controller works in the modes of ``env`` (an env, or a reset's
        ``info["modes"]``)."""
        refusal = self._mode_refusal(env_modes(env), len(self.truth_fields) == len(TRUTH_QUANTITIES))
        if refusal:
            raise ValueError(refusal)

    def reset(self) -> None:
        pass

    def _state(self, obs, info) -> dict:
        """Named quantities the controller works from: the decoded observation, with the quantities
        of :attr:`truth_fields` taken from the ground truth instead (all of them: ``oracle=True``),
        after :meth:`check_modes` on a reset's ``info["modes"]``."""
        if isinstance(info, Mapping) and "modes" in info:
            self.check_modes(info["modes"])
        fields = self.truth_fields
        if len(fields) == len(TRUTH_QUANTITIES):
            s = {"command": np.asarray(info["command"])}
        else:
            o = obs["policy"] if isinstance(obs, dict) else obs
            s = decode(o, self.params)
        if fields:
            t = info["truth"]
            for name in fields:
                s[name] = TRUTH_QUANTITIES[name](t)
        return s

    def act(self, obs, info) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


class FrictionCircleController(Controller):
    """The friction-circle torque distribution (``rvas_gym.allocation.FrictionCircleAllocator``):
    PI speed and yaw-rate upper layer with the grade fed forward, workload-minimising allocation
    within each wheel's friction circle using the estimated ``F_z`` and ``F_y`` (at
    ``mu_nominal`` 0.8), then a per-wheel slip limiter outside turns (``rvas_gym.allocation.SlipLimiter``, the
    slip-PI baseline's loop) for what the nominal circles overstate.

    ``online_mu=True`` also shrinks each wheel's circle to the observation's online friction
    estimate (``friction_estimate``; a wheel found slipping keeps the force it could carry): on the
    traction task's held-out episodes that cost return with the slip limiter in place (933 against
    1,007 over six episodes: the estimate is a lower bound that holds the drive back after each
    slip), so it is off by default."""

    name = "friction_circle"

    def __init__(self, params, dt, oracle=False, mu_nominal: float = 0.8, online_mu: bool = False,
                 turn_integral: bool = True, tau_v: float = TAU_V, tau_r: float = TAU_R, slip_speed: float = 5.0):
        super().__init__(params, dt, oracle)
        self.allocator = FrictionCircleAllocator(params, dt, mu_nominal, online_mu, turn_integral=turn_integral,
                                                 tau_v=tau_v, tau_r=tau_r, slip_speed=slip_speed)

    def reset(self) -> None:
        self.allocator.reset()

    def act(self, obs, info) -> np.ndarray:
        s = self._state(obs, info)
        v_cmd, r_cmd = s["command"]
        return self.allocator(v_cmd, r_cmd, v=s["velocity"][0], r=s["angular_velocity"][2],
                              slip=s["slip_ratio"], f_x=s["longitudinal_force"], f_y=s["lateral_force"],
                              f_z=s["vertical_force"], mu=s["friction_estimate"],
                              pitch=s["attitude"][1], omega=s["omega"]).astype(np.float32)


class EqualTorqueController(Controller):
    """The same upper layer; every wheel of a side gets the same force (no distribution)."""

    name = "equal_torque"

    def __init__(self, params, dt, oracle=False, turn_integral: bool = True, tau_v: float = TAU_V,
                 tau_r: float = TAU_R):
        super().__init__(params, dt, oracle)
        self.upper = UpperLayer(params, dt, tau_v, tau_r, turn_integral=turn_integral)

    def reset(self) -> None:
        self.upper.reset()

    def _equal_torques(self, s) -> np.ndarray:
        v_cmd, r_cmd = s["command"]
        fx_des, mz_des = self.upper(v_cmd, r_cmd, s["velocity"][0], s["angular_velocity"][2], pitch=s["attitude"][1])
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

    def __init__(self, params, dt, oracle=False, slip_target: float = 0.1, kp: float = 4.0, ki: float = 20.0,
                 turn_integral: bool = True, tau_v: float = TAU_V, tau_r: float = TAU_R):
        super().__init__(params, dt, oracle, turn_integral=turn_integral, tau_v=tau_v, tau_r=tau_r)
        self.limiter = SlipLimiter(dt, 5 * params.tire.v_eps_m_s, slip_target, kp, ki)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.limiter.reset()

    def act(self, obs, info) -> np.ndarray:
        s = self._state(obs, info)
        base = command_from_torques(self.params, self._equal_torques(s))
        return self.limiter(base, s["slip_ratio"], s["omega"] * self.params.R, s["velocity"][0]).astype(np.float32)


class ConstantTorqueController(Controller):
    """Every wheel at one constant command ``level`` in ``[-1, 1]`` (a fraction of the motor's peak
    torque, or the PWM duty), whatever the vehicle does: the open-loop baseline of a task that pays
    progress, where the best level over a grid is the cheap bound beside the oracle
    (``constant:0.4`` by name; ``docs/tasks.md``). It reads nothing, so it runs in any
    observation mode."""

    name = "constant"

    def __init__(self, params, dt, oracle=False, level: float = 0.5):
        super().__init__(params, dt, oracle)
        if isinstance(level, bool) or not (isinstance(level, (int, float, np.integer, np.floating))
                                           and math.isfinite(level) and -1.0 <= level <= 1.0):
            raise ValueError(f"constant torque level={level!r} must be a number in [-1, 1]")
        self.level = float(level)

    @classmethod
    def _mode_refusal(cls, modes: dict, full_truth: bool) -> str | None:
        if modes["action_mode"] != "torque":
            return (f"{cls.__name__} outputs torque commands: use action_mode='torque' (the env has "
                    f"action_mode={modes['action_mode']!r})")
        return None

    def act(self, obs, info) -> np.ndarray:
        return np.full(6, self.level, dtype=np.float32)


_TRAIN_EXTRA = 'pip install "rvas-gym[train]"'

_SB3_ALGOS = ("A2C", "DDPG", "PPO", "SAC", "TD3")
"""Algorithms of ``stable_baselines3`` a saved policy may come from."""

_CONTRIB_ALGOS = ("RecurrentPPO", "TQC", "TRPO")
"""Algorithms of ``sb3_contrib``, used if that package is installed."""

_POLICY_MODULE_ALGO = {
    "stable_baselines3.sac.policies": "SAC",
    "sb3_contrib.tqc.policies": "TQC",
    "sb3_contrib.common.recurrent.policies": "RecurrentPPO",
}
"""Algorithm of a saved ``policy_class``'s module, where the module names one (TD3 and DDPG share
``stable_baselines3.td3.policies``; PPO, A2C and TRPO share ``stable_baselines3.common.policies``:
:func:`_infer_algo` tells them apart by the hyperparameters each saves)."""


def _require_sb3():
    try:
        import stable_baselines3
    except ImportError as e:
        raise ImportError(f"SB3PolicyController needs stable-baselines3 (and torch): {_TRAIN_EXTRA}") from e
    return stable_baselines3


def _algo_class(name: str):
    """The algorithm class for a (case-insensitive) name, or ``ValueError`` naming the choices."""
    choices = {a.lower(): a for a in _SB3_ALGOS + _CONTRIB_ALGOS}
    key = str(name).lower()
    if key not in choices:
        raise ValueError(f"unknown SB3 algorithm {name!r}; choose one of {sorted(_SB3_ALGOS + _CONTRIB_ALGOS)}")
    algo = choices[key]
    if algo in _SB3_ALGOS:
        return getattr(_require_sb3(), algo)
    try:
        import sb3_contrib
    except ImportError as e:
        raise ImportError(f"a {algo} policy needs sb3-contrib: pip install sb3-contrib") from e
    return getattr(sb3_contrib, algo)


def _saved_data(path: Path) -> dict:
    """The ``data`` JSON of an SB3 ``.zip`` (hyperparameters, ``policy_class``, spaces)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            return json.loads(z.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError) as e:
        raise ValueError(f"{path} is not a Stable-Baselines3 save (a .zip holding 'data'): {e}") from None


def _infer_algo(path: Path) -> str:
    """The algorithm that saved ``path``, from the module of its ``policy_class`` (and, where
    algorithms share a policy, from the hyperparameters only one of them saves); then, for the
    ``rvas_gym/agents/<env id>/<algo>/model.zip`` layout, the folder's name. ``ValueError`` if neither tells."""
    data = _saved_data(path)
    pc = data.get("policy_class")
    module = pc.get("__module__", "") if isinstance(pc, dict) else ""
    algo = _POLICY_MODULE_ALGO.get(module)
    if module == "stable_baselines3.td3.policies":
        # DDPG is TD3 without its tricks: one policy update per critic update and no target noise
        algo = "DDPG" if data.get("policy_delay") == 1 and data.get("target_noise_clip") == 0.0 else "TD3"
    elif module in ("stable_baselines3.common.policies", "rvas_gym.policies"):  # on-policy actor-critics
        algo = "PPO" if "clip_range" in data else ("TRPO" if "cg_max_steps" in data else "A2C")
    if algo is None:
        folder = {a.lower(): a for a in _SB3_ALGOS + _CONTRIB_ALGOS}.get(path.parent.name.lower())
        if folder is None:
            raise ValueError(f"cannot tell which SB3 algorithm saved {path} "
                             f"(policy class from {module or 'nowhere'!r}); "
                             f"pass algo=, one of {sorted(_SB3_ALGOS + _CONTRIB_ALGOS)}")
        algo = folder
    return algo


def _describe(space) -> str:
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        return "Dict(" + ", ".join(f"{k}={_describe(v)}" for k, v in space.spaces.items()) + ")"
    if isinstance(space, spaces.Box):
        return f"Box{tuple(space.shape)}"
    return repr(space)


def _observation_difference(space, obs) -> str | None:
    """How ``obs`` (one observation or a batch) does not fit ``space`` (``None`` if it does): a
    Dict's keys, each Box's shape."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        if not isinstance(obs, Mapping):
            return f"an array of shape {np.shape(obs)}, not a dict"
        if set(obs) != set(space.spaces):
            return f"a dict with keys {sorted(obs)}"
        for k, sub in space.spaces.items():
            d = _observation_difference(sub, obs[k])
            if d is not None:
                return f"at key {k!r} {d}"
        return None
    if isinstance(obs, Mapping):
        return f"a dict with keys {sorted(obs)}"
    if isinstance(space, spaces.Box):
        shape = np.shape(obs)
        if shape[len(shape) - len(space.shape):] != space.shape or len(shape) - len(space.shape) not in (0, 1):
            return f"an array of shape {shape}"
    return None


def _space_difference(saved, env_space, bounds: bool = False) -> str | None:
    """How ``env_space`` differs from the policy's ``saved`` space (``None`` if it does not):
    the kind of space, a Dict's keys, each Box's shape (and bounds, if ``bounds``)."""
    from gymnasium import spaces

    if isinstance(saved, spaces.Dict) or isinstance(env_space, spaces.Dict):
        if not (isinstance(saved, spaces.Dict) and isinstance(env_space, spaces.Dict)):
            return f"the policy's is {_describe(saved)}, the env's {_describe(env_space)}"
        if set(saved.spaces) != set(env_space.spaces):
            return (f"the policy's Dict has keys {sorted(saved.spaces)}, the env's {sorted(env_space.spaces)}")
        for k in saved.spaces:
            d = _space_difference(saved.spaces[k], env_space.spaces[k], bounds)
            if d is not None:
                return f"key {k!r}: {d}"
        return None
    if type(saved) is not type(env_space):
        return f"the policy's is {_describe(saved)}, the env's {_describe(env_space)}"
    if isinstance(saved, spaces.Box):
        if saved.shape != env_space.shape:
            return f"the policy's has shape {tuple(saved.shape)}, the env's {tuple(env_space.shape)}"
        if bounds and not (np.array_equal(saved.low, env_space.low) and np.array_equal(saved.high, env_space.high)):
            return (f"the policy's bounds are [{np.min(saved.low):g}, {np.max(saved.high):g}], "
                    f"the env's [{np.min(env_space.low):g}, {np.max(env_space.high):g}]")
        return None
    return None if saved == env_space else f"the policy's is {saved}, the env's {env_space}"


class SB3PolicyController(Controller):
    """A saved Stable-Baselines3 policy, acting deterministically.

    ``make_controller("sb3:PATH", env)`` (or ``SB3PolicyController.for_env(env, path=PATH)``)
    loads it. The policy sees exactly the env's observation (whatever ``obs_mode`` and
    ``privileged``) and its output is the env's action (a torque command, or with
    ``action_mode="residual"`` the residual on the friction-circle heuristic): nothing is decoded.

    **What it loads.**

    * ``PATH``: the ``.zip`` that ``model.save`` wrote. ``PATH`` may omit the ``.zip``, or be a
      folder holding ``model.zip`` (the ``rvas_gym/agents/<env id>/<algo>/`` layout).
    * The algorithm: PPO, A2C, SAC, TD3, DDPG, and, if ``sb3-contrib`` is installed, TQC,
      RecurrentPPO and TRPO. By default it is read from the zip: the ``data`` JSON's
      ``policy_class`` names its module (``stable_baselines3.sac.policies`` is SAC, ...); where
      algorithms share a policy the saved hyperparameters decide (PPO saves ``clip_range``, A2C does
      not; DDPG is TD3 saved with ``policy_delay=1`` and ``target_noise_clip=0``, and acts the same);
      failing that, a parent folder named after an algorithm. ``algo="sac"`` (any case) overrides
      the inference. An unknown name, or a zip that tells nothing (a custom policy class), is a
      ``ValueError`` listing the choices.
    * The observation normaliser: a pickled ``VecNormalize`` saved with the policy, the first of
      ``<stem>_vecnormalize.pkl`` beside the zip, ``<stem>/vecnormalize.pkl`` (rl-baselines3-zoo's
      place), a checkpoint's ``<prefix>_vecnormalize_<n>_steps.pkl`` beside its
      ``<prefix>_<n>_steps.zip`` (SB3's ``CheckpointCallback``, ``rvas-train``'s ``checkpoints/``)
      and ``vecnormalize.pkl`` in the zip's folder; or ``normalizer=PATH`` (which must exist);
      ``normalizer=False`` uses none. It is used frozen (``training=False``, ``norm_reward=False``):
      each observation goes through its ``normalize_obs`` (Box or Dict) before ``predict``. No VecEnv
      is needed, so ``.venv`` stays unset.

    **What it checks** (``ValueError``, saying which differs):

    * the saved model's ``observation_space`` against the env's (the outermost wrapper's): the kind
      of space, the keys of a Dict (``privileged=True``) and each Box's shape; a normaliser's against
      the policy's in the same way;
    * the ``action_space``: shape and bounds.

    The spaces cannot tell ``obs_mode="estimated"`` from ``"ground_truth"``, nor ``action_mode``
    ``"torque"`` from ``"residual"``: for a policy that ``rvas-train`` saved, the run's
    ``config.json`` does (:meth:`check_modes`, naming every mode that differs and the
    ``gym.make(id, **controller.env_kwargs)`` that makes the policy's env); for another, a policy
    trained on one loads in the other.

    **When it checks.** :meth:`for_env` (and ``make_controller``, ``load_agent(env)``) checks the
    spaces and the modes before anything acts. A controller built without its env (``load_agent(env_id)``)
    checks on ``act``: the modes on each reset's ``info["modes"]``, and the observation's shape
    against the policy's space on an episode's first ``act`` (:meth:`check_observation`), so that
    neither a residual policy driven as torques nor another mode's observation goes through.

    ``oracle=True`` is refused: a policy reads its observation, never ``info["truth"]`` (train it
    with ``obs_mode="ground_truth"`` instead). Without ``stable_baselines3`` it raises
    ``ImportError`` (``pip install "rvas-gym[train]"``); a missing file is a ``ValueError`` naming it.
    Zips and pickles run code when loaded: load only files you trust.

    :param params: the env's vehicle (unused by the policy; kept for the common interface).
    :param dt: the env's control period.
    :param path: the saved policy.
    :param algo: the SB3 algorithm's name, overriding the inference.
    :param normalizer: a ``VecNormalize`` pickle; ``None`` to look beside the policy (none found:
        none used), ``True`` to look and require one, ``False`` for none.
    :param device: torch device for the policy (``"cpu"``).
    """

    name = "sb3"

    def __init__(self, params, dt, path: str | Path, oracle: bool = False, algo: str | None = None,
                 normalizer: str | Path | bool | None = None, device: str = "cpu"):
        if oracle:
            raise ValueError("SB3PolicyController does not take oracle=True: a policy acts on its observation, "
                             "never on info['truth'] (train one with obs_mode='ground_truth' instead)")
        super().__init__(params, dt, oracle=False)
        self.path = self._resolve(Path(path))
        self.normalizer_path = self._find_normalizer(normalizer)
        _require_sb3()
        self.algo = _algo_class(algo).__name__ if algo is not None else _infer_algo(self.path)
        self.model = _algo_class(self.algo).load(str(self.path), device=device)
        self.normalizer = self._load_normalizer(self.normalizer_path) if self.normalizer_path else None
        self._config = self.training_config()
        # the agents layout stores every policy as <env id>/<algo>/model.zip: name it by its folders
        self.name = (f"sb3:{self.path.parent.parent.name}/{self.path.parent.name}" if self.path.stem == "model"
                     else f"sb3:{self.path.stem}")
        self.reset()

    @classmethod
    def for_env(cls, env, **kwargs) -> "SB3PolicyController":
        """The policy at ``path=`` for ``env``, any ``obs_mode``, ``action_mode`` and ``privileged``:
        ``ValueError`` if the saved observation or action space is not the env's."""
        if kwargs.get("oracle", False):
            raise ValueError("SB3PolicyController does not take oracle=True: a policy acts on its observation, "
                             "never on info['truth'] (train one with obs_mode='ground_truth' instead)")
        u = env.unwrapped
        ctrl = cls(u.params, u.dt, **kwargs)
        ctrl.check_spaces(env.observation_space, env.action_space)
        ctrl.check_modes(u)
        return ctrl

    def training_config(self) -> dict | None:
        """The ``config.json`` that ``rvas-train`` wrote beside the policy (in its folder, or the
        run folder above ``best/``), or ``None``."""

        for folder in (self.path.parent, self.path.parent.parent):
            p = folder / "config.json"
            if p.is_file():
                try:
                    return json.loads(p.read_text())
                except ValueError:
                    return None
        return None

    @property
    def env_kwargs(self) -> dict:
        """The env modes this policy was trained in (``obs_mode``, ``action_mode``, ``privileged``,
        from its run's ``config.json``): ``gym.make(id, **policy.env_kwargs)`` makes its env."""
        trained = (self._config or {}).get("env_kwargs", {})
        return {k: trained[k] for k in MODE_KEYS if k in trained}

    def check_modes(self, env) -> None:
        """``ValueError`` when the training run's ``config.json`` says the policy was trained with
        another ``obs_mode``, ``action_mode``, ``privileged`` or (a residual policy) ``residual_scale``
        than ``env`` (an env, or a reset's
        ``info["modes"]``) has: what the spaces cannot tell (estimated and ground-truth
        observations, torque and residual actions share theirs). The message names every mode that
        differs and the ``gym.make`` call that makes the policy's env. Without a ``config.json``
        there is nothing to check."""
        if not self._config:
            return
        trained, have = env_modes(self._config.get("env_kwargs", {})), env_modes(env)
        # the residual's scale binds only a residual policy (a torque policy never reads it)
        keys = [k for k in MODE_KEYS if k != "residual_scale" or trained["action_mode"] == "residual"]
        differ = [k for k in keys if trained[k] != have[k]]
        if not differ:
            return
        raise ValueError(f"{self.path} was trained with {', '.join(f'{k}={trained[k]!r}' for k in differ)}, "
                         f"the env has {', '.join(f'{k}={have[k]!r}' for k in differ)}: a policy acts only in "
                         f"the modes it was trained in. {self._make_hint()}")

    def check_observation(self, obs) -> None:
        """``ValueError`` unless ``obs`` (one observation, or a batch of them) fits the policy's
        observation space: a Dict's keys, each array's shape; what another ``obs_mode``,
        ``privileged`` or ``terrain_preview`` than the policy's training gives otherwise fails deep
        inside NumPy or torch."""
        d = _observation_difference(self.model.observation_space, obs)
        if d is not None:
            raise ValueError(f"{self.path} observes {_describe(self.model.observation_space)}, got {d}: the env's "
                             f"obs_mode, privileged or terrain_preview differ from the policy's training. "
                             f"{self._make_hint()}")

    def _make_hint(self) -> str:
        """How to make the env this policy acts in: ``gym.make(id, **agent.env_kwargs)``, spelt out."""
        if not self._config:  # no training record: the modes are the user's to know
            return "Make its env with gym.make(id, ...) in the modes the policy was trained in"
        env_id = repr(self._config.get("env_id", "<env id>"))
        kwargs = "".join(f", {k}={v!r}" for k, v in self.env_kwargs.items())
        return (f"Make its env with gym.make({env_id}, **agent.env_kwargs) (agent: this controller; here "
                f"gym.make({env_id}{kwargs}))")

    def check_spaces(self, observation_space, action_space) -> None:
        """``ValueError`` unless the policy was trained on these spaces (see the class docstring)."""
        d = _space_difference(self.model.observation_space, observation_space)
        if d is not None:
            raise ValueError(f"{self.path} was trained on another observation space: {d} "
                             f"(check the env's obs_mode and privileged)")
        d = _space_difference(self.model.action_space, action_space, bounds=True)
        if d is not None:
            raise ValueError(f"{self.path} was trained on another action space: {d}")

    @staticmethod
    def _resolve(path: Path) -> Path:
        if path.is_dir():
            path = path / "model.zip"
        elif not path.exists() and path.suffix != ".zip" and path.with_name(path.name + ".zip").is_file():
            path = path.with_name(path.name + ".zip")
        if not path.is_file():
            raise ValueError(f"no saved policy at {path}")
        return path

    def _find_normalizer(self, normalizer) -> Path | None:
        if normalizer is False:
            return None
        if normalizer is not None and normalizer is not True:
            p = Path(normalizer)
            if not p.is_file():
                raise ValueError(f"no VecNormalize statistics at {p}")
            return p
        stem, folder = self.path.stem, self.path.parent
        candidates = [folder / f"{stem}_vecnormalize.pkl", folder / stem / "vecnormalize.pkl"]
        m = re.fullmatch(r"(.*)_(\d+)_steps", stem)
        if m:  # SB3's CheckpointCallback: rl_model_<n>_steps.zip beside rl_model_vecnormalize_<n>_steps.pkl
            candidates.append(folder / f"{m.group(1)}_vecnormalize_{m.group(2)}_steps.pkl")
        candidates.append(folder / "vecnormalize.pkl")
        for p in candidates:
            if p.is_file():
                return p
        if normalizer is True:
            raise ValueError(f"no VecNormalize statistics beside {self.path}")
        return None

    def _load_normalizer(self, path: Path):
        import pickle

        from stable_baselines3.common.vec_env import VecNormalize

        with open(path, "rb") as f:
            vn = pickle.load(f)  # VecNormalize.load without set_venv: normalize_obs needs no VecEnv
        if not isinstance(vn, VecNormalize):
            raise ValueError(f"{path} holds a {type(vn).__name__}, not a VecNormalize")
        vn.training = False
        vn.norm_reward = False
        d = _space_difference(self.model.observation_space, vn.observation_space)
        if d is not None:
            raise ValueError(f"the VecNormalize statistics {path} are for another observation space "
                             f"than the policy's: {d}")
        return vn

    def reset(self) -> None:
        self._hidden = None  # recurrent policies' state
        self._episode_start = np.ones((1,), dtype=bool)

    def normalize(self, obs):
        """The observation as the policy was trained on it (through the normaliser, if any)."""
        return obs if self.normalizer is None else self.normalizer.normalize_obs(obs)

    def act(self, obs, info) -> np.ndarray:
        modes = info.get("modes") if isinstance(info, Mapping) else None
        if modes is not None:  # a reset's info: the env's modes
            self.check_modes(modes)
        if modes is not None or self._episode_start[0]:
            self.check_observation(obs)
        action, self._hidden = self.model.predict(self.normalize(obs), state=self._hidden,
                                                  episode_start=self._episode_start, deterministic=True)
        self._episode_start = np.zeros((1,), dtype=bool)
        return np.asarray(action, dtype=np.float32)


CONTROLLERS = {c.name: c for c in (FrictionCircleController, EqualTorqueController, SlipPIController,
                                    ConstantTorqueController)}


AGENTS_DIR = Path(__file__).resolve().parent.parent / "agents"
"""The shipped agents: ``rvas_gym/agents/<env id>/<algo>/model.zip`` with its ``vecnormalize.pkl``
and ``config.json``, package data installed with ``rvas_gym`` (``rvas_gym/agents/README.md``)."""


def agent_path(env_id: str, algo: str = "ppo") -> Path:
    """Where the shipped ``algo`` agent of ``env_id`` lies; ``ValueError`` naming the agents there
    are when there is none."""
    p = AGENTS_DIR / env_id / algo.lower() / "model.zip"
    if not p.is_file():
        have = sorted(f"{q.parent.parent.name}/{q.parent.name}" for q in AGENTS_DIR.glob("*/*/model.zip"))
        raise ValueError(f"no shipped {algo} agent for {env_id!r} (looked for {p}); shipped: {have or 'none'}")
    return p


def load_agent(env, algo: str = "ppo") -> SB3PolicyController:
    """The shipped ``algo`` agent as a controller, with its normaliser.

    ``env`` is an env made with ``gym.make(id, ...)``: the agent of its id, checked against its
    spaces and modes (:class:`SB3PolicyController`). Or an env id: the agent alone, whose
    :attr:`SB3PolicyController.env_kwargs` are the modes to make its env in::

        agent = load_agent("RVAS-Traction-v0")
        env = gym.make("RVAS-Traction-v0", **agent.env_kwargs)

    An agent loaded by id and driven in an env of other modes (``gym.make("RVAS-Traction-v0")``
    alone commands torques; the agent was trained as a residual) refuses on its first ``act``,
    from the reset's ``info["modes"]``, with a ``ValueError`` naming the modes that differ.
    """
    if isinstance(env, str):
        path = agent_path(env, algo)
        cfg = json.loads((path.parent / "config.json").read_text()) if (path.parent / "config.json").is_file() else {}
        kw = cfg.get("env_kwargs", {})
        params = get_vehicle(kw.get("vehicle", "rvas"))
        return SB3PolicyController(params, 1.0 / float(kw.get("control_hz", 50.0)), path=path)
    spec = getattr(env, "spec", None) or getattr(env.unwrapped, "spec", None)
    if spec is None:
        raise ValueError("load_agent needs an env made with gym.make(id), or an env id (it picks the agent by the id)")
    return SB3PolicyController.for_env(env, path=agent_path(spec.id, algo))


def controller_modes(name: str, env_id: str) -> dict:
    """The env modes (``obs_mode``, ``action_mode``, ``privileged``) that controller ``name`` needs
    on ``env_id``: those of its training run's ``config.json`` for ``sb3:PATH`` and ``agent[:ALGO]``,
    none for a hand-written controller (which reads any observation). ``rvas-evaluate`` and
    ``rvas-study`` build each controller's env with them."""

    if name.startswith("sb3:"):
        path = SB3PolicyController._resolve(Path(name[4:]))
    elif name == "agent" or name.startswith("agent:"):
        path = agent_path(env_id, name[6:] or "ppo")
    else:
        return {}
    for folder in (path.parent, path.parent.parent):
        cfg = folder / "config.json"
        if cfg.is_file():
            try:
                trained = json.loads(cfg.read_text()).get("env_kwargs", {})
            except ValueError:
                return {}
            return {k: trained[k] for k in MODE_KEYS if k in trained}
    return {}


def make_controller(name: str, env, **kwargs) -> Controller:
    """A controller by name (``friction_circle``, ``equal_torque``, ``slip_pi``, ``constant:LEVEL``, ``sb3:PATH``, or
    ``agent`` / ``agent:ALGO`` for the shipped agent of the env's id; ``<name>:truth`` for a
    heuristic fed the ground truth, ``oracle=True``; ``<name>:truth=loads+slip`` for one fed the
    truth of some quantities only (:data:`TRUTH_GROUPS`); ``oracle`` for the sampling-MPC upper bound,
    :class:`~rvas_gym.controllers.oracle.SamplingMPCOracle`, ``oracle:tail=N`` with an N-step tail
    of the truth-fed heuristic after its horizon); ``kwargs`` go to its constructor
    (for ``sb3:``: ``algo=``, ``normalizer=``, see :class:`SB3PolicyController`)."""
    if name.startswith("sb3:"):
        return SB3PolicyController.for_env(env, path=name[4:], **kwargs)
    if name == "agent" or name.startswith("agent:"):
        return load_agent(env, name[6:] or "ppo")
    if name == "oracle" or name.startswith("oracle:tail="):
        from rvas_gym.controllers.oracle import SamplingMPCOracle

        if name != "oracle":
            try:
                kwargs["tail"] = int(name.split("=", 1)[1])
            except ValueError:
                raise ValueError(f"controller {name!r}: the tail is a whole number of steps (oracle:tail=50)") from None
        ctrl = SamplingMPCOracle(env, **kwargs)
        ctrl.name = name
        return ctrl
    if name.startswith("constant:"):
        try:
            level = float(name.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"controller {name!r}: the level is a number in [-1, 1] (constant:0.4)") from None
        ctrl = ConstantTorqueController.for_env(env, level=level, **kwargs)
        ctrl.name = name
        return ctrl
    if ":truth=" in name and name.split(":truth=")[0] in CONTROLLERS:
        base, groups = name.split(":truth=", 1)
        ctrl = CONTROLLERS[base].for_env(env, oracle=tuple(g for g in groups.split("+") if g), **kwargs)
        ctrl.name = name
        return ctrl
    if name.endswith(":truth") and name[:-6] in CONTROLLERS:
        ctrl = CONTROLLERS[name[:-6]].for_env(env, oracle=True, **kwargs)
        ctrl.name = name
        return ctrl
    try:
        return CONTROLLERS[name].for_env(env, **kwargs)
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose one of {sorted(CONTROLLERS)}, <name>:truth, oracle, "
                         "agent or sb3:PATH") from None
