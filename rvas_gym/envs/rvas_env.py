"""The RVAS Gymnasium environment: torque distribution over six skid-steered wheels."""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rvas_gym.allocation import FrictionCircleAllocator
from rvas_gym.estimation.friction import FrictionEstimator
from rvas_gym.envs import core
from rvas_gym.envs import observations as obs_mod
from rvas_gym.envs import tasks as task_mod
from rvas_gym.estimation import EstimatorConfig
from rvas_gym.estimation.factory import make_batch_estimator
from rvas_gym.sensors import CHANNELS, SensorConfig, SensorSuite, as_faults, default_config, sample_batch
from rvas_gym.sim.terrain import TerrainSpec, as_spec
from rvas_gym.sim.world import World
from rvas_gym.vehicle import DCMotorParams, IdealMotorParams, VehicleParams, get_vehicle

_DEFAULTS: dict[str, Any] = {
    "task": "general",
    "vehicle": "rvas",
    "terrain": None,
    "obs_mode": "estimated",
    "privileged": False,
    "action_mode": "torque",
    "residual_scale": 0.3,
    "sensor_noise": 1.0,
    "sensor_faults": None,
    "estimator": None,
    "domain_randomization": False,
    "control_hz": 50.0,
    "physics_hz": 500.0,
    "sensor_hz": 100.0,
    "render_mode": None,
    "render_size": (480, 360),
    "reward_weights": None,
    "reward_terms": None,
    "only_positive_rewards": True,
    "info_level": "full",
    "kernel": "auto",
    "difficulty": 1.0,
    "terrain_preview": False,
}

PREVIEW_DEFAULTS: dict[str, Any] = {"distances": (0.25, 0.5, 0.75, 1.0), "height_noise": 0.01, "mu_noise": 0.05}
"""``terrain_preview=True``'s sensor: heights and friction at these distances (m, times the
vehicle's scale) ahead of each wheel along the heading, with white noise of these deviations (m,
and of the friction coefficient) on every reading."""


_RATE_BOUNDS_HZ = {"control_hz": (1.0, 1000.0), "physics_hz": (100.0, 10000.0), "sensor_hz": (1.0, 10000.0)}
"""Accepted rates: the tire model needs at least 100 Hz of physics (World's 10 ms limit); above
10 kHz a step costs more than a real-time second is worth."""


DR_DEFAULTS: dict[str, tuple[float, float]] = {"mass": (0.9, 1.1), "mu": (0.8, 1.2), "motor": (0.9, 1.1),
                                               "sensor_noise": (0.5, 1.5)}
"""``domain_randomization=True``'s ranges: factors on the sprung mass and inertias, the terrain's
friction, the motors' torque and power (or torque constant), and every sensor noise."""

DR_BOUNDS: dict[str, tuple[float, float]] = {"mass": (0.5, 2.0), "mu": (0.05, 3.0), "motor": (0.5, 2.0),
                                             "sensor_noise": (0.0, 10.0)}
"""The accepted factors of each domain-randomisation range. Mass and motor from half to twice the
nominal (the suspension carries twice the sprung mass on its springs: static loads still sum to
``m g`` within 0.3%; a 100x mass settles the chassis through the ground); friction as the world's
friction scale allows (0.05-3); sensor noise from ideal sensors to ten times the nominal."""


MODE_KEYS = ("obs_mode", "action_mode", "privileged", "residual_scale")
"""The options a trained policy is bound to: what its observation means and what its action does
(its spaces cannot tell them all apart: estimated and ground-truth observations, torque and
residual actions share theirs, and a residual policy's corrections act at the scale it was
trained at). :attr:`RVASEnv.modes` holds the env's."""


def default_config_dict() -> dict[str, Any]:
    """Every constructor argument and its default, in one place (HighwayEnv's ``default_config``)."""
    return dict(_DEFAULTS)


def _as_action(action, step: int) -> np.ndarray:
    """The action as six floats, or ``ValueError`` saying what is wrong with it."""
    raw = np.asarray(action) if not isinstance(action, dict) else None
    if raw is None or raw.dtype.kind not in "biuf":
        raise ValueError(f"action must be 6 numbers (an array of shape (6,)), got {action!r} at step {step}")
    if raw.shape != (6,):
        raise ValueError(f"action must have shape (6,), got shape {raw.shape} at step {step}")
    return raw.astype(float)


_NO_COPY = ("an RVASEnv cannot be copied or pickled: it owns a PyBullet physics client, which a copy would "
            "share (stepping one would move the other). Build another with gym.make(env.spec.id, "
            "**env.spec.kwargs), or hand a function that makes one to a vector env (its workers build their own)")


class RVASEnv(gym.Env):
    """
    ## Description

    A six-wheeled robotic vehicle with articulated suspension and in-wheel motors (the paper's
    RVAS, Table 1) drives on seeded terrain in PyBullet, with Fiala tires. The agent distributes
    torque over the six wheels (skid steering: no steered wheel) to track a commanded body speed
    and yaw rate. It observes what a real vehicle could know: the output of the paper's six-part
    state estimator fed by noisy sensors, not the simulator's ground truth.

    Registered ids (``gym.make(id, **kwargs)``):

    | id | task | terrain | episode |
    |---|---|---|---|
    | ``RVAS-v0`` | speed and yaw-rate commands, turns in place included, each turn toward the course | ``offroad`` (rough, mixed friction), 120 m wide | 1,000 steps (20 s) |
    | ``RVAS-Traction-v0`` | launches from standstill and holds, straight ahead | flat at mu 0.2-0.4, ``split_mu`` (0.8 / 0.1-0.3), ``slope`` (10-20% at mu 0.4-0.6) or ``offroad``, drawn per episode | 1,000 steps (20 s) |
    | ``RVAS-SkidSteer-v0`` | yaw-rate commands of 0.3-1.2 rad/s at low speed, half in place | flat, mu 0.8, 0.5 or 0.3, drawn per episode | 750 steps (15 s) |
    | ``RVAS-Climb-v0`` | one low speed command (15-35% of top speed), straight ahead; paid for progress | a ``course`` of blocks, ledges, ditches and one-sided rocks of 0.1-1.0 wheel radius every 5 m, mu 0.3, 0.5 or 0.8, drawn per episode; 120 x 16 m | 750 steps (15 s) |
    | ``RVAS-SoftSoil-v0`` | one low speed command (15-35% of top speed), straight up the grade; paid for progress | a ``slope`` of soft soil with slip-sinkage and ruts: dry sand at 0-10%, sandy loam or clayey soil at 0-30%, drawn per episode; 120 x 16 m at 0.1 m | 750 steps (15 s) |

    What each task stresses (``rvas_gym.envs.tasks.TASKS[name].stresses``):

    * ``general``: speed and yaw-rate tracking on rough ground with mixed-friction patches
      (pavement, gravel, mud, wet grass), turns in place included. Each turn takes its direction
      when it begins, back toward the course along ``+x`` (``tasks.course_sign``; a turn within
      0.3 rad of the course keeps its random direction), on a terrain 120 m wide: the vehicle that
      makes the turns stays on the terrain (with turns drawn at random on a 40 m strip, 3 of the
      heuristic's 10 test episodes ended off the terrain, and declining every turn paid more).
    * ``traction``: launches from standstill to 60-100% of top speed every 4-7 s near the friction
      limit (low, split, a grade, mud patches); the stops between them ask the vehicle to hold
      still, on a slope against gravity. Equal torque spins the low-friction wheels; the
      allocation that keeps each wheel inside its friction circle, and knows the friction, wins.
    * ``skid_steer``: turns whose yaw moment needs most of the tires' friction: the front and rear
      wheels scrub sideways, so their friction circles leave less for drive than the middle
      wheels'; an allocation that puts the drive where the friction is turns faster with less slip.
    * ``climb``: getting over obstacles of 0.1 to 1.0 wheel radius at low speed and friction
      0.3-0.8. A wheel at a step pushes against its edge (the contact normal tilts toward the
      vehicle) and needs more torque than the friction circle of a flat contact allows it, the
      wheels behind must push it, and a one-sided rock loads one side: the suspension's
      articulation and the torque distribution decide whether the vehicle gets over. Its reward
      pays progress and charges energy, not tracking: the heuristic's assumptions (a Coulomb
      circle on a flat contact, quasi-static loads) break here, and what the controller knows
      matters (fed the truth, the heuristic climbs further).
    * ``soft_soil``: climbing grades of soft soil (Wong's dry sand, sandy loam, clayey soil) whose
      sinkage grows with slip (Lyasko's ``z = z_0 (1 + i) / (1 - 0.5 i)``) and in whose ruts the
      wheels behind the front pair run on compacted soil (:mod:`rvas_gym.models.soil`). Drawbar
      pull peaks at a slip well above zero: too little slip gives too little thrust, too much digs
      the wheel in, and a wheel that dug itself in climbs out only by rolling. The heuristic's
      friction circle of a Coulomb mu, and its slip limited toward zero, cannot express that curve.

    ## Action space

    ``Box(-1, 1, (6,), float32)``, one entry per wheel in the order FL, FR, ML, MR, RL, RR.

    | action_mode | meaning of a_i | unit |
    |---|---|---|
    | ``"torque"`` (default) | wheel torque as a fraction of the motor's peak torque (RVAS: 600 N m); for the prototype the signed PWM duty pwm/255 | - |
    | ``"residual"`` | a correction added to the friction-circle heuristic's command (``rvas_gym.allocation``), times ``residual_scale`` (0.3), then clipped to [-1, 1] | - |

    Values outside [-1, 1] are clipped (counted in ``info["clipped_actions"]``); NaN or infinite
    actions raise ``ValueError``.

    ## Observation space

    ``obs_mode="estimated"`` (default) and ``"ground_truth"``: ``Box(-10, 10, (63,), float32)``,
    the same vector from the estimator or from the simulator's truth. Each entry is divided by the
    scale given (``rvas_gym.envs.observations.scales``) and clipped to +-10:

    | index | observation | scale (RVAS) | unit |
    |---|---|---|---|
    | 0-5 | wheel spin rate omega | top wheel speed, 20 | rad/s |
    | 6-11 | wheel acceleration omega_dot | 200 | rad/s^2 |
    | 12-17 | slip ratio (eq. 2) | 1 | - |
    | 18-23 | slip angle (eq. 2) | 1 | rad |
    | 24-29 | longitudinal tire force F_x (eq. 16) | mean static wheel load, 2,403 | N |
    | 30-35 | lateral tire force F_y (eq. 20) | 2,403 | N |
    | 36-41 | vertical tire force F_z (eq. 19) | 2,403 | N |
    | 42-43 | body velocity v_x, v_y (body frame) | top speed, 6.2 | m/s |
    | 44-46 | body rates (roll, pitch, yaw) | 1 | rad/s |
    | 47-48 | roll, pitch | 0.5 | rad |
    | 49-54 | friction coefficient per wheel: the online estimate (``rvas_gym.estimation.friction.FrictionEstimator``; the truth in ``ground_truth`` mode) | 1 | - |
    | 55-56 | command: speed, yaw rate | 6.2, 1 | m/s, rad/s |
    | 57-62 | previous action | 1 | - |

    ``obs_mode="raw_sensors"``: ``Box(-10, 10, (34,), float32)``: encoder speed (6, count
    difference over the step), motor current (6), arm deflection from static (6, scale 0.1 rad),
    accelerometer (3, scale g), gyro (3), latest ground-speed sample (2), command (2), previous
    action (6).

    ``privileged=True`` makes the observation ``Dict(policy=<the above>, critic=Box(63))``: the
    critic part is the ground-truth vector, true friction coefficients included (an asymmetric
    actor-critic's privileged information).

    Each mode is an observation type (``rvas_gym.envs.observations``: ``space()``, ``reset()``,
    ``observe(sources)``); pass a subclass of ``ObservationType`` as ``obs_mode`` to add one (it is
    built from the nominal vehicle and sees the truth, the estimate, the sensor readings of the
    step, the friction estimate, the command and the previous action).

    ## Rewards

    The reward is ``sum_k weight_k * term_k``, each weighted term also in ``info`` as
    ``reward_<name>``. Each term is a pure function of the step's ground truth, command and action
    (``rvas_gym.envs.tasks.REWARD_TERMS``, inputs ``RewardInputs``); the default weights
    (``rvas_gym.envs.tasks.REWARD_WEIGHTS``) are the numbers below, and
    ``gym.make(id, reward_weights={"slip": 0.0, ...})`` overrides any of them (0 switches a term off):

    - ``speed``: ``1.0 * exp(-((v_x - v_cmd) / 0.5)^2)`` (0.5 m/s times the vehicle's scale);
    - ``yaw_rate``: ``0.5 * exp(-((r - r_cmd) / 0.3)^2)``;
    - ``slip``: ``-2.0 * mean(slip_ratio^2)``;
    - ``energy``: ``-0.2 * (drive power drawn) / (six motors' peak power)`` (``tasks.drive_power``:
      the positive part of each motor's ``T omega``; also in ``info["drive_power"]``, W);
    - ``action_rate``: ``-0.1 * mean((a - a_prev)^2)``;
    - ``rollover``: ``-10`` on the step the vehicle rolls over;
    - ``off_terrain``: ``-10`` on the step the vehicle leaves the terrain;
    - ``progress``: ``0.0 * clip(dx / (max(v_cmd, 0.1 v_top) dt), -1, 1)``: the c.g.'s advance along
      the world's ``+x`` over the step against what the commanded speed covers (off except on
      ``RVAS-Climb-v0``).

    ``RVAS-SkidSteer-v0`` and ``RVAS-v0`` weigh the turn: ``yaw_rate`` 2.0 and ``slip`` 1.0
    (``Task.reward_weights``; ``RVAS-Traction-v0`` keeps the defaults). ``RVAS-Climb-v0`` pays
    ``progress`` 1.0 and ``energy`` 0.2, ``action_rate`` 0.05, and nothing for speed or yaw-rate
    tracking or slip (slip costs there only as it costs energy or progress). A skid-steer turn needs its
    wheels to slip, and with the defaults the slip a turn costs outweighed the yaw rate it earned:
    the heuristic told to drive straight outscored the one that turned (skid steering: 750 against
    575 on six test episodes; RVAS-v0: 1,100.0 against 928.3 on ten), and plain PPO learned to
    decline every turn.

    With ``only_positive_rewards=True`` (default) the reward is ``max(sum of the running terms,
    0)`` plus the two termination terms: a step never earns less than 0 and ending an episode
    never earns more than 0, so no policy can raise its return by quitting (without the clip, a
    PPO policy learned to drive off the terrain to stop paying the slip and energy penalties).
    The ``reward_*`` entries in ``info`` are the weighted terms before the clip.

    ``reward_terms={"name": fn}`` adds terms of your own (``fn(RewardInputs) -> float``, weight 1
    unless ``reward_weights`` gives one). They run right after the step's physics, before anything
    else of the step: one that raises or returns anything but a finite number raises
    ``rvas_gym.envs.tasks.RewardTermError`` (a ``ValueError``) naming the term and the step, with
    the physics of the step undone, so the env is as it was before the call.

    ## Starting state

    The vehicle starts at rest on its suspension, 10 m in from the terrain's -x edge, heading +x,
    with the estimator converged on half a second of sensor samples of it standing; the terrain,
    the commands, the sensors' noise and (if enabled) the domain randomisation are drawn from
    ``reset(seed=...)``.

    ## Episode end

    Terminates when the vehicle rolls over (roll or pitch beyond 1 rad) or leaves the terrain (its
    c.g. within one body length of an edge). Truncates at ``max_episode_steps`` (the registration's
    ``TimeLimit``).

    ## Arguments

    ``gym.make(id, **kwargs)`` with:

    | argument | default | meaning |
    |---|---|---|
    | ``vehicle`` | ``"rvas"`` | ``"rvas"``, ``"prototype"`` or ``VehicleParams`` |
    | ``terrain`` | the task's | a kind name, ``TerrainSpec`` or dict, fixed for every episode |
    | ``obs_mode`` | ``"estimated"`` | ``"estimated"``, ``"ground_truth"``, ``"raw_sensors"`` |
    | ``privileged`` | ``False`` | add the critic's ground-truth vector (Dict observation) |
    | ``action_mode`` | ``"torque"`` | ``"torque"`` or ``"residual"`` |
    | ``residual_scale`` | 0.3 | size of the residual correction, in [0, 2] |
    | ``sensor_noise`` | 1.0 | scale of every sensor noise, in [0, 10] (0: ideal sensors) |
    | ``sensor_faults`` | ``None`` | per-channel faults the estimator is not told of: ``{channel: {fault: value}}`` over ``rvas_gym.sensors.CHANNELS`` (``encoder_counts``, ``motor_current``, ``accel``, ``gyro``, ``arm_angle``, ``ground_speed``) with the fields of ``ChannelFault``: ``dropout`` (probability), ``latency`` (s), ``bias``, ``stuck_at`` (a value or ``"hold"``), ``start`` and ``duration`` (s, the window of bias and stuck-at), ``absent``; seeded from ``reset(seed=...)`` on a stream of their own; ``info["sensor_faults"]`` counts the faulted values per channel and step |
    | ``estimator`` | ``None`` | ``EstimatorConfig`` fields as a dict (Kalman order, steady state, ``cornering_method``, ``method="ukf"`` for the unscented Kalman filter on the body and wheel states; the vector env runs either over its rows) |
    | ``domain_randomization`` | ``False`` | ``True`` or a dict of ``(low, high)`` factor ranges: ``mass`` (0.9-1.1), ``mu`` (0.8-1.2), ``motor`` (0.9-1.1), ``sensor_noise`` (0.5-1.5), each inside ``DR_BOUNDS`` (mass and motor 0.5-2, mu 0.05-3, sensor noise 0-10); the estimator and the heuristic keep the nominal vehicle and sensors |
    | ``control_hz`` | 50 | control rate (``env.unwrapped.dt = 1 / control_hz``) |
    | ``physics_hz`` | 500 | physics rate; must be a multiple of ``control_hz``; 200 halves the physics time for training at an error far below the estimator's (``rvas-benchmark --suite rates``) |
    | ``sensor_hz`` | 100 | sensor and estimator rate; must divide ``physics_hz`` and be a multiple of ``control_hz`` |
    | ``render_mode`` | ``None`` | ``"human"`` (PyBullet GUI) or ``"rgb_array"`` (``render_size`` frames, headless: PyBullet's EGL renderer where its plugin loads, else the TinyRenderer; ``env.unwrapped.world.renderer`` says which); ``metadata["render_fps"]`` is ``control_hz`` |
    | ``render_size`` | ``(480, 360)`` | width and height of ``rgb_array`` frames, pixels |
    | ``reward_weights`` | ``None`` | ``{term: weight}`` overriding ``REWARD_WEIGHTS`` (see Rewards) |
    | ``reward_terms`` | ``None`` | ``{name: fn}`` extra reward terms (see Rewards) |
    | ``only_positive_rewards`` | ``True`` | clip the running reward at 0 (see Rewards) |
    | ``info_level`` | ``"full"`` | ``"minimal"`` leaves ``truth`` and ``estimate`` out of ``info`` (what training needs, cheaper) |
    | ``kernel`` | ``"auto"`` | the physics substep's arithmetic: ``"c"``, ``"python"`` or ``"auto"`` (C if built, else Python with a warning) |
    | ``terrain_preview`` | ``False`` | ``True`` or a dict of ``PREVIEW_DEFAULTS``' fields: append a range sensor's view of the terrain ahead to the policy's observation (legged_gym's height scan): per wheel (FL, FR, ML, MR, RL, RR), the height at 0.25, 0.5, 0.75 and 1.0 m ahead of its centre along the heading, less the height under it, over the wheel radius (24 entries), then the friction coefficient at the same points (24), each with white noise (0.01 m, 0.05); off, no controller and no observation mode knows the terrain ahead |
    | ``difficulty`` | 1.0 | terrain difficulty in [0, 1] (``rvas_gym.envs.tasks.ease_terrain``: friction toward 0.8, grades and roughness scaled down); ``set_difficulty(d)`` changes it from the next reset (a terrain curriculum) |

    Unknown arguments raise ``TypeError`` listing the valid ones; a bad value raises ``ValueError``
    saying what is wrong, before anything is built.

    An env cannot be copied (``copy.deepcopy``) or pickled: it owns a PyBullet client that a copy
    would share. Make another with ``gym.make``; vector envs take a function that makes one.

    ## Info

    ``truth`` and ``estimate`` (dicts of arrays with the ``TruthState`` / ``EstimatedState`` field
    names), every ``reward_*`` term, ``drive_power`` (W), ``command`` (speed, yaw rate: the one the next step is judged by, as in the
    observation), ``command_applied`` (the one this step was judged by), ``clipped_actions``,
    ``terminated_by`` (``"rollover"``, ``"off_terrain"`` or ``None``), ``step``. A reset's info
    also holds ``modes`` (:attr:`RVASEnv.modes`), so that a controller handed only observations
    and infos can tell whether the env observes and acts as it was made for.

    ## Vector form

    ``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)`` gives
    :class:`~rvas_gym.envs.vector.RVASVectorEnv`: up to 16 of these in one PyBullet client, each
    the single env of its seed (to rounding), with ``SAME_STEP`` autoreset;
    :mod:`rvas_gym.envs.sb3` adapts it to Stable-Baselines3.

    ## Version history

    - v0: first version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(self, _shared: dict | None = None, **kwargs):
        # _shared (internal, for RVASVectorEnv): {"client", "slot", "settler"}: this env's world joins
        # a shared PyBullet client, and resets settle in the settler's own client
        _shared = _shared or {}
        unknown = sorted(set(kwargs) - set(_DEFAULTS))
        if unknown:
            raise TypeError(f"unknown argument(s) {unknown} for RVASEnv; valid: {sorted(_DEFAULTS)}")
        cfg = {**_DEFAULTS, **kwargs}
        if cfg["task"] not in task_mod.TASKS:
            raise ValueError(f"unknown task {cfg['task']!r}; choose one of {sorted(task_mod.TASKS)}")
        self.task = task_mod.TASKS[cfg["task"]]
        self.difficulty = self._check_difficulty(cfg["difficulty"])
        self.params: VehicleParams = get_vehicle(cfg["vehicle"])
        obs_cls = obs_mod.observation_type(cfg["obs_mode"])
        self.reward_terms = task_mod.reward_terms(cfg["reward_terms"])
        self.reward_weights = task_mod.reward_weights(cfg["reward_weights"], cfg["reward_terms"], self.task)
        self._user_terms = task_mod.user_terms(self.reward_terms, self.reward_weights)
        if not isinstance(cfg["only_positive_rewards"], (bool, np.bool_)):
            raise ValueError(f"only_positive_rewards must be True or False, got {cfg['only_positive_rewards']!r}")
        self.only_positive_rewards = bool(cfg["only_positive_rewards"])
        if cfg["info_level"] not in ("full", "minimal"):
            raise ValueError(f"info_level must be 'full' or 'minimal', got {cfg['info_level']!r}")
        self.info_level = cfg["info_level"]
        paid_to_quit = sorted(k for k in task_mod.TERMINATION_TERMS if self.reward_weights[k] < 0)
        if paid_to_quit:
            raise ValueError(f"negative weights on termination terms {paid_to_quit} would pay a policy for "
                             "ending its episodes; use weights >= 0")
        if cfg["action_mode"] not in ("torque", "residual"):
            raise ValueError(f"action_mode must be 'torque' or 'residual', got {cfg['action_mode']!r}")
        if cfg["render_mode"] not in (None, "human", "rgb_array"):
            raise ValueError(f"render_mode must be None, 'human' or 'rgb_array', got {cfg['render_mode']!r}")
        if isinstance(cfg["sensor_noise"], SensorConfig):
            raise ValueError("sensor_noise is one number, the scale of every sensor noise; for dropout, latency, "
                             "bias, stuck-at or absent channels pass sensor_faults={channel: {fault: value}} "
                             f"(channels {list(CHANNELS)}; rvas_gym.sensors.ChannelFault)")
        self.sensor_faults = as_faults(cfg["sensor_faults"])
        self.preview = self._parse_preview(cfg["terrain_preview"])
        for key in ("control_hz", "physics_hz", "sensor_hz", "sensor_noise", "residual_scale"):
            v = cfg[key]
            if isinstance(v, (bool, np.bool_)) or not (isinstance(v, (int, float, np.integer, np.floating))
                                                       and math.isfinite(v) and v >= 0):
                raise ValueError(f"{key} must be a finite number >= 0, got {v!r}")
        for key, hi in (("sensor_noise", DR_BOUNDS["sensor_noise"][1]), ("residual_scale", 2.0)):
            if cfg[key] > hi:
                raise ValueError(f"{key}={cfg[key]!r} is outside [0, {hi:g}]" + (
                    " (ten times the nominal sensor noise)" if key == "sensor_noise" else
                    " (at 2 a residual already spans the whole command range from any heuristic command)"))
        for key, (lo, hi) in _RATE_BOUNDS_HZ.items():
            if not lo <= cfg[key] <= hi:
                raise ValueError(f"{key}={cfg[key]!r} is outside [{lo:g}, {hi:g}] Hz")
        ctrl, phys, sens = float(cfg["control_hz"]), float(cfg["physics_hz"]), float(cfg["sensor_hz"])
        if not isinstance(cfg["privileged"], (bool, np.bool_)):
            raise ValueError(f"privileged must be True or False, got {cfg['privileged']!r}")
        rs = cfg["render_size"]
        if not (isinstance(rs, (tuple, list)) and len(rs) == 2
                and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 16 <= v <= 4096 for v in rs)):
            raise ValueError(f"render_size must be (width, height), two integers in [16, 4096], got {rs!r}")
        spp = sens / ctrl
        if abs(spp - round(spp)) > 1e-9 or round(spp) < 1 or abs(phys / sens - round(phys / sens)) > 1e-9:
            raise ValueError(f"sensor_hz={sens} must be a multiple of control_hz={ctrl} and divide physics_hz={phys}")
        self.samples_per_step = int(round(spp))
        self.obs_mode = obs_cls.name
        self.privileged = bool(cfg["privileged"])
        self.action_mode = cfg["action_mode"]
        self.residual_scale = float(cfg["residual_scale"])
        self.sensor_noise = float(cfg["sensor_noise"])
        self.render_mode = cfg["render_mode"]
        self.render_size = tuple(cfg["render_size"])
        est_opts = cfg["estimator"] or {}
        if not isinstance(est_opts, dict):
            raise ValueError("estimator must be a dict of EstimatorConfig fields")
        try:
            self.estimator_config = EstimatorConfig(**est_opts)
        except TypeError as e:
            raise ValueError(f"invalid estimator options {est_opts}: {e}") from None
        self.dr = self._parse_dr(cfg["domain_randomization"])
        self._fixed_terrain = None if cfg["terrain"] is None else (
            TerrainSpec(cfg["terrain"], scale=self.params.terrain_scale) if isinstance(cfg["terrain"], str)
            else as_spec(cfg["terrain"]))
        self.sensor_config = default_config(self.params, rate_hz=sens, noise_scale=self.sensor_noise,
                                            ground_speed_rate_hz=min(10.0, sens))
        # the sensors carry the faults; the estimator and the observations know the nominal sensors
        self._suite_config = self.sensor_config.replace(faults=self.sensor_faults)
        self._fault_counts = np.zeros(len(CHANNELS), dtype=np.int64)
        # spaces
        self._obs = obs_cls(self.params, control_dt=1.0 / ctrl, sensor_config=self.sensor_config)
        self._critic = obs_mod.GroundTruthObservation(self.params, control_dt=1.0 / ctrl,
                                                      sensor_config=self.sensor_config)
        self._batched_obs = core.batched_observation(self)
        policy_space = self._obs.space()
        if self.preview is not None:
            n = len(self.preview["distances"]) * 12
            policy_space = spaces.Box(np.concatenate([policy_space.low, np.full(n, -obs_mod.OBS_CLIP, np.float32)]),
                                      np.concatenate([policy_space.high, np.full(n, obs_mod.OBS_CLIP, np.float32)]),
                                      dtype=np.float32)
        if self.privileged:
            self.observation_space = spaces.Dict({"policy": policy_space, "critic": self._critic.space()})
        else:
            self.observation_space = policy_space
        self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)
        self.dt = 1.0 / ctrl
        self.metadata = {**type(self).metadata, "render_fps": int(ctrl) if float(ctrl).is_integer() else ctrl}
        self.v_top = self.params.top_ground_speed
        self.speed_sigma = task_mod.SPEED_SIGMA * self.params.terrain_scale
        # the world (built now so that errors surface at gym.make)
        rng = np.random.default_rng(0)
        terrain = self._fixed_terrain or task_mod.terrain_for(self.task, rng, self.params.terrain_scale)
        self._settler = _shared.get("settler")
        self.world = World(self.params, terrain, seed=0, physics_dt=1.0 / phys, control_dt=1.0 / ctrl,
                           gui=self.render_mode == "human", settle_time=0.5, kernel=cfg["kernel"],
                           client=_shared.get("client"), slot=_shared.get("slot", 0),
                           renderer="auto" if self.render_mode == "rgb_array" and not _shared else "tiny")
        self.sensors = SensorSuite(self.params, self._suite_config, seed=0)
        self._new_estimator()
        self.heuristic = FrictionCircleAllocator(self.params, self.dt)
        self.friction = FrictionEstimator(self.dt)
        self._wheel_xy = self.params.wheel_centres_static()[:, :2]
        self._preview_rng = np.random.default_rng(0)
        self._needs_reset = True
        self._closed = False

    @property
    def modes(self) -> dict[str, Any]:
        """The env's :data:`MODE_KEYS` (``obs_mode``, ``action_mode``, ``privileged``,
        ``residual_scale``): what a trained policy is bound to, as ``gym.make`` takes them (a fresh
        dict on each read; also in a reset's ``info["modes"]``)."""
        return {k: getattr(self, k) for k in MODE_KEYS}

    # ------------------------------------------------------------------ helpers
    def _parse_preview(self, preview) -> dict | None:
        """``terrain_preview``: ``False``, ``True`` (:data:`PREVIEW_DEFAULTS`) or a dict overriding
        some of its fields; ``ValueError`` naming what is wrong."""
        if preview is False or preview is None:
            return None
        if preview is True:
            preview = {}
        if not isinstance(preview, dict):
            raise ValueError(f"terrain_preview must be True, False or a dict of {sorted(PREVIEW_DEFAULTS)}, "
                             f"got {preview!r}")
        bad = sorted(set(preview) - set(PREVIEW_DEFAULTS))
        if bad:
            raise ValueError(f"unknown terrain_preview field(s) {bad}; valid: {sorted(PREVIEW_DEFAULTS)}")
        out = {**PREVIEW_DEFAULTS, **preview}
        d = out["distances"]
        if not (isinstance(d, (tuple, list)) and 1 <= len(d) <= 16 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and 0 < x <= 5.0 for x in d)):
            raise ValueError(f"terrain_preview['distances']={d!r} must be 1 to 16 distances in (0, 5] m")
        for k in ("height_noise", "mu_noise"):
            v = out[k]
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and 0 <= v <= 1.0):
                raise ValueError(f"terrain_preview[{k!r}]={v!r} must be a deviation in [0, 1]")
        out["distances"] = tuple(float(x) * self.params.terrain_scale for x in d)
        return out

    def _preview_obs(self, truth) -> np.ndarray:
        """The terrain preview (``terrain_preview``): per wheel (FL, FR, ML, MR, RL, RR) the terrain's
        height at each distance ahead of the wheel's static centre along the heading, less the
        height under that centre, over the wheel radius; then the friction coefficient at the same
        points; each with the sensor's white noise (a stream of its own, seeded at reset)."""
        cfg, p, t = self.preview, self.params, self.world.terrain
        yaw = float(truth.rpy[2])
        c, s_ = math.cos(yaw), math.sin(yaw)
        wc = self._wheel_xy
        x = truth.position[0] + c * wc[:, 0] - s_ * wc[:, 1]
        y = truth.position[1] + s_ * wc[:, 0] + c * wc[:, 1]
        d = np.asarray(cfg["distances"])
        px, py = x[:, None] + c * d[None, :], y[:, None] + s_ * d[None, :]
        h = (t.height_at(px, py) - t.height_at(x, y)[:, None]) / p.R
        mu = t.mu_at(px, py) * self.world.friction_scale
        rng = self._preview_rng
        h = h + rng.normal(0.0, cfg["height_noise"] / p.R, h.shape) if cfg["height_noise"] > 0 else h
        mu = mu + rng.normal(0.0, cfg["mu_noise"], mu.shape) if cfg["mu_noise"] > 0 else mu
        return np.clip(np.concatenate([h.ravel(), mu.ravel()]), -obs_mod.OBS_CLIP, obs_mod.OBS_CLIP).astype(np.float32)

    @staticmethod
    def _parse_dr(dr) -> dict[str, tuple[float, float]] | None:
        """The domain-randomisation ranges, each a finite ``(low, high)`` pair inside
        :data:`DR_BOUNDS`, or ``ValueError`` naming the key, its value and the allowed range."""
        if dr is False or dr is None:
            return None
        if dr is True:
            return dict(DR_DEFAULTS)
        if not isinstance(dr, dict):
            raise ValueError(f"domain_randomization must be True, False or a dict of (low, high) ranges, got {dr!r}")
        bad = set(dr) - set(DR_DEFAULTS)
        if bad:
            raise ValueError(f"unknown domain_randomization key(s) {sorted(bad)}; valid: {sorted(DR_DEFAULTS)}")
        out = dict(DR_DEFAULTS)
        for k, v in dr.items():
            lo_b, hi_b = DR_BOUNDS[k]
            allowed = f"a pair (low, high) with {lo_b:g} <= low <= high <= {hi_b:g}"
            pair = v if isinstance(v, (tuple, list, np.ndarray)) else None
            if pair is None or len(pair) != 2 or not all(
                    isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))
                    for x in pair):
                raise ValueError(f"domain_randomization[{k!r}]={v!r} must be {allowed}")
            lo, hi = float(pair[0]), float(pair[1])
            if not (math.isfinite(lo) and math.isfinite(hi) and lo_b <= lo <= hi <= hi_b):
                raise ValueError(f"domain_randomization[{k!r}]={v!r} must be {allowed}")
            out[k] = (lo, hi)
        return out

    def _randomise(self, rng: np.random.Generator, world: World) -> float | None:
        """Draw the true vehicle for this episode into ``world`` (the nominal one, ``self.params``,
        is what the estimator and the heuristic know); returns the friction scale, or ``None``."""
        base = self.params
        if self.dr is None:
            if world.params is not base:
                world.set_vehicle_params(base)
            return None
        m = rng.uniform(*self.dr["mass"])
        k = rng.uniform(*self.dr["motor"])
        motor = base.motor
        if isinstance(motor, IdealMotorParams):
            motor = dataclasses.replace(motor, max_torque_nm=motor.max_torque_nm * k, max_power_w=motor.max_power_w * k)
        elif isinstance(motor, DCMotorParams):
            motor = dataclasses.replace(motor, kt_rated_nm_a=motor.kt_rated_nm_a * k, kt_stall_nm_a=motor.kt_stall_nm_a * k)
        true = base.replace(m_s=base.m_s * m, I_x=base.I_x * m, I_y=base.I_y * m, I_z=base.I_z * m, motor=motor)
        world.set_vehicle_params(true)
        friction = float(rng.uniform(*self.dr["mu"]))
        self._noise_scale = self.sensor_noise * float(rng.uniform(*self.dr["sensor_noise"]))
        return friction

    @staticmethod
    def _check_difficulty(d) -> float:
        if isinstance(d, bool) or not isinstance(d, (int, float, np.floating, np.integer)) or not 0.0 <= float(d) <= 1.0:
            raise ValueError(f"difficulty must be a number in [0, 1], got {d!r}")
        return float(d)

    def _new_estimator(self) -> None:
        """The estimator of the env's vehicle, sensors and configuration, as a batch of one vehicle
        (:func:`~rvas_gym.estimation.factory.make_batch_estimator`: the implementation a vector env
        runs over its vehicles; the paper's common samples run in C); :meth:`_estimate` runs it."""
        self.estimator = make_batch_estimator(1, self.params, self.sensor_config, self.estimator_config)

    def _estimate(self, reading, at_rest: bool = False):
        """The estimator's update on one sensor sample (:meth:`_new_estimator`)."""
        return self.estimator.update_one(reading, at_rest)

    def set_difficulty(self, difficulty: float) -> None:
        """The terrain difficulty of the episodes from the next reset on (``difficulty`` option);
        a terrain passed as ``terrain=`` is used as given."""
        self.difficulty = self._check_difficulty(difficulty)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self._closed:
            raise RuntimeError("reset() called on a closed RVASEnv")
        super().reset(seed=seed)
        rng = self.np_random
        sub = rng.integers(0, 2**31 - 1, size=4)
        terrain = self._fixed_terrain or task_mod.terrain_for(self.task, np.random.default_rng(sub[0]),
                                                                self.params.terrain_scale, self.difficulty)
        self._noise_scale = self.sensor_noise
        # the true (randomised) vehicle goes into the world before it settles on the new terrain;
        # a world on a shared client (a vector env's) is settled in the settler's own client and
        # handed over in that state
        target = self.world if self._settler is None else self._settler
        friction = self._randomise(np.random.default_rng(sub[3]), target)
        target.reset(seed=int(sub[0]), terrain=terrain, friction_scale=friction)
        if self._settler is not None:
            self.world.restore(self._settler.snapshot())
        cfg = (self._suite_config if self._noise_scale == self.sensor_noise
               else self._suite_config.replace(noise_scale=self._noise_scale))
        self.sensors = SensorSuite(self.world.params, cfg, seed=int(sub[1]))
        self._fault_counts = np.zeros(len(CHANNELS), dtype=np.int64)
        # the estimator is tuned to the nominal sensors, as it would be on a real vehicle: the
        # randomised noise level is the truth's, like the randomised mass
        self.estimator.reset()
        self._obs.reset()
        self.heuristic = FrictionCircleAllocator(self.params, self.dt)
        self.friction.reset()
        self.schedule = task_mod.command_schedule(self.task, np.random.default_rng(sub[2]), self.v_top)
        self._preview_rng = np.random.default_rng([int(sub[1]), 0x9E])
        self._segment = 0
        self.prev_action = np.zeros(6)
        self.steps = 0
        self.clipped_total = 0
        truth = self.world.truth()
        # the estimator watches the vehicle standing for half a second of sensor samples (no physics
        # needed: it stands still), so that the first observation is already a converged estimate
        self._warmup_readings = []
        for _ in range(max(int(round(0.5 / self.sensor_config.period)), self.samples_per_step)):
            reading = self.sensors.sample(truth, np.zeros(6))
            self._warmup_readings.append(reading)
            est = self._estimate(reading, True)
        self._truth, self._est, self._reading = truth, est, reading
        self._readings = (reading,)
        self._needs_reset = False
        command = np.array(task_mod.command_at(self.schedule, 0.0))
        info = self._info(command, {}, 0)
        info["modes"] = self.modes
        return self._observation(command), info

    def step(self, action):
        # the vector env's stages at N = 1 (rvas_gym.envs.core): physics, the user's terms, sensors,
        # estimator, then the step's end
        guard = self._guard()
        begun = [self._begin_step(action)]
        cmd = begun[0][0]
        truths = self.world.step_batch(cmd, self.samples_per_step)
        user = core.user_rewards([self], truths[-1], begun, None if guard is None else [guard],
                                 "the step was undone", name_rows=False)
        readings = [sample_batch([self.sensors], bt, [cmd]) for bt in truths]
        est = self._estimate_all(readings)
        obs, rewards, terminated, info = core.end_step([self], truths[-1], readings, est, begun, user,
                                                       self._batched_obs)
        if self._batched_obs:  # the record of the step's sensor samples (the core keeps it for the others)
            self._readings = tuple(r.row(0) for r in readings)
            self._reading = self._readings[-1]
        obs = obs[0] if not isinstance(obs, dict) else {k: v[0] for k, v in obs.items()}
        return obs, float(rewards[0]), bool(terminated[0]), False, self._row_info(info)

    def _row_info(self, info: dict) -> dict:
        """The single env's ``info`` from :func:`~rvas_gym.envs.core.end_step`'s arrays of one row:
        numbers as Python scalars, the truth and estimate dicts (``info_level="full"``) after
        ``drive_power``, as :meth:`_info` orders a reset's."""
        out = {}
        for k, v in info.items():
            if k == "_per_env":
                continue
            out[k] = v[0].item() if v.ndim == 1 and v.dtype != object else v[0]
            if k == "drive_power" and "_per_env" in info:
                out.update(info["_per_env"][0])
        return out

    def _estimate_all(self, readings):
        """The estimate after a step's sensor samples (:class:`~rvas_gym.sensors.BatchReading` of
        this vehicle), as a :class:`~rvas_gym.estimation.batch.BatchEstimate` of one row."""
        for r in readings:
            est = self.estimator.update(r)
        return est

    def _guard(self):
        """What undoes a step whose user reward term fails (:func:`~rvas_gym.envs.core.user_rewards`): the world's
        snapshot and, in residual mode (where the step runs it), the heuristic's state before the
        step; ``None`` (nothing to undo, nothing paid) without user terms."""
        if not self._user_terms or self._closed or self._needs_reset:
            return None
        return self.world.snapshot(), copy.deepcopy(self.heuristic) if self.action_mode == "residual" else None

    def _undo(self, guard) -> None:
        """Put the world and the heuristic back as :meth:`_guard` found them."""
        snap, heuristic = guard
        self.world.restore(snap)
        if heuristic is not None:
            self.heuristic = heuristic

    def _begin_step(self, action) -> tuple[np.ndarray, tuple]:
        """Check the action and turn it into the six motor commands of this step (the residual on
        the heuristic, if so configured); the physics then runs, alone or batched."""
        if self._closed:
            raise RuntimeError("step() called on a closed RVASEnv")
        if self._needs_reset:
            raise RuntimeError("step() called before reset() (or after the episode ended): call reset() first")
        a = _as_action(action, self.steps)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action at step {self.steps} is not finite: {a.tolist()}")
        clipped = int(np.count_nonzero((a < -1.0) | (a > 1.0)))
        a = np.clip(a, -1.0, 1.0)
        v_cmd, r_cmd = task_mod.command_at(self.schedule, self.steps * self.dt)
        if self.action_mode == "residual":
            base = self._heuristic_command(v_cmd, r_cmd)
            cmd = np.clip(base + self.residual_scale * a, -1.0, 1.0)
        else:
            cmd = a
        return cmd, (a, clipped, v_cmd, r_cmd)

    def _next_command(self) -> np.ndarray:
        """The command of the coming step (``self.steps``); where a segment begins and the task
        keeps its course (:attr:`Task.keep_course`), the segment's turn takes its direction from the
        vehicle's true heading and lateral offset now (:func:`~rvas_gym.envs.tasks.course_sign`)."""
        i = task_mod.segment_index(self.schedule, self.steps * self.dt)
        if i != self._segment:
            self._segment = i
            t0, v, r = self.schedule[i]
            if self.task.keep_course and r != 0.0:
                sign = task_mod.course_sign(float(self._truth.rpy[2]), float(self._truth.position[1]), r,
                                            task_mod.COURSE_LOOKAHEAD * self.params.terrain_scale)
                self.schedule[i] = (t0, v, sign * abs(r))
        return np.array(self.schedule[i][1:], dtype=float)

    def _heuristic_command(self, v_cmd, r_cmd) -> np.ndarray:
        e = self._est
        return self.heuristic(v_cmd, r_cmd, v=e.velocity[0], r=e.angular_velocity[2], slip=e.slip_ratio,
                              f_x=e.longitudinal_force, f_y=e.lateral_force, f_z=e.vertical_force,
                              mu=self.friction.mu, pitch=e.rpy[1], omega=e.omega)

    def _observation(self, command):
        src = obs_mod.ObservationSources(self._truth, self._est, self._reading, self.friction.mu, command,
                                         self.prev_action, self._readings)
        pol = self._obs.observe(src)
        if self.preview is not None:
            pol = np.concatenate([pol, self._preview_obs(self._truth)])
        if not self.privileged:
            return pol
        return {"policy": pol, "critic": self._critic.observe(src)}

    def _info(self, command, terms, clipped) -> dict:
        info = {f"reward_{k}": v for k, v in terms.items()}
        info["drive_power"] = task_mod.drive_power(self._truth.motor_torque, self._truth.wheel_rate)
        if self.info_level == "full":
            info["truth"] = self._truth.as_dict()
            info["estimate"] = self._est.as_dict()
        info["command"] = command
        info["clipped_actions"] = clipped
        info["step"] = self.steps
        if self.sensor_faults is not None:
            info["sensor_faults"] = self.faulted_samples()
        return info

    def faulted_samples(self) -> np.ndarray:
        """Per channel (``rvas_gym.sensors.CHANNELS``), the sample values the sensor faults changed
        since the last call (``info["sensor_faults"]``: during the step; at reset, during the
        estimator's warm-up)."""
        now = self.sensors.faults.counts
        out = now - self._fault_counts
        self._fault_counts = now.copy()
        return out

    def render(self):
        if self.render_mode == "rgb_array":
            w, h = self.render_size
            return self.world.render(int(w), int(h))
        return None

    def __deepcopy__(self, memo):
        raise TypeError(_NO_COPY)

    def __reduce_ex__(self, protocol):
        raise TypeError(_NO_COPY)

    def close(self):
        if not self._closed:
            self.world.close()
            self._closed = True
