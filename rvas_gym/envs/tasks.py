"""Tasks: command schedules, terrains, reward terms and terminations, as small pure functions
(after IsaacLab's manager-based terms). :class:`~rvas_gym.envs.rvas_env.RVASEnv` composes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rvas_gym.sim.terrain import SLIP_SINKAGE_RESOLUTION, TerrainSpec
from rvas_gym.state import BatchTruth, TruthState
from rvas_gym.vehicle import VehicleParams


@dataclass(frozen=True)
class Task:
    """What an environment id asks of the vehicle.

    :param name: task name.
    :param episode_seconds: episode length (the registered ``max_episode_steps`` at 50 Hz).
    :param segment_s: range of the duration of each constant command, s.
    :param speed_range: range of commanded speeds as fractions of the top speed.
    :param yaw_range: range of commanded yaw rates, rad/s (symmetric about 0).
    :param turn_in_place: probability that a segment is a turn in place (speed 0).
    :param terrains: the terrains drawn per episode, one of ``(kind, {parameter: choices})`` with
        equal probability, each parameter then drawn from its choices; an entry may add a third
        element, fields of the :class:`TerrainSpec` as given (``{"soil": "dry_sand", "sinkage":
        "slip"}``).
    :param stop_s: with a range, every moving segment follows a stop (speed and yaw rate 0) of
        that many seconds, the episode starting with one: each segment is a launch from standstill
        (a hill start on a slope), and each stop asks the vehicle to hold still.
    :param stresses: what the task stresses, in words (``help(RVASEnv)`` lists it).
    :param reward_weights: the task's own weights, ``((term, weight), ...)``, replacing those of
        :data:`REWARD_WEIGHTS` for its environments (a user's ``reward_weights`` still override
        them): what the task's name asks for must pay more than declining it.
    :param width: the terrain's width, m (times the vehicle's scale).
    :param length: the terrain's length, m (times the vehicle's scale).
    :param keep_course: each turning segment's direction is chosen when it begins, toward the
        course along the terrain's ``+x`` axis (:func:`course_sign`), instead of kept as drawn: a
        vehicle that makes the commanded turns stays on the terrain.
    """

    name: str
    episode_seconds: float
    segment_s: tuple[float, float]
    speed_range: tuple[float, float]
    yaw_range: tuple[float, float]
    turn_in_place: float
    terrains: tuple[tuple[str, dict], ...]
    stop_s: tuple[float, float] | None = None
    stresses: str = ""
    reward_weights: tuple[tuple[str, float], ...] = ()
    width: float = 40.0
    keep_course: bool = False
    length: float = 210.0


PROGRESS_WEIGHTS = (("progress", 1.0), ("speed", 0.0), ("yaw_rate", 0.0), ("slip", 0.0), ("energy", 0.2),
                    ("action_rate", 0.05))
"""The reward weights of the tasks that pay for getting there (``climb``, ``soft_soil``): progress
along +x pays 1 a step at the commanded speed (no more for going faster, and driving back costs),
energy is charged as elsewhere, slip only through the two."""


TASKS = {
    "general": Task(
        "general", 20.0, (3.0, 6.0), (0.1, 0.75), (0.0, 0.4), 0.2, (("offroad", {}),),
        stresses="speed and yaw-rate tracking on rough ground with mixed-friction patches (pavement, gravel, mud, "
                 "wet grass), turns in place included; each turn's direction steers back toward the course, so "
                 "the vehicle that makes them stays on the terrain",
        # Tracking the turns must pay more than declining them. With the default weights (yaw 0.5,
        # slip 2.0), on a 40 m wide terrain with every turn's direction drawn at random, the
        # heuristic told to drive straight scored 1,100.0 on the ten test episodes against the
        # heuristic's 928.3: three of its ten episodes left the terrain sideways (a point vehicle
        # following the commands exactly left it in 107 of 200 episodes), and a turn's slip cost
        # more than its yaw rate earned. Now: a 120 m wide terrain, turns steered toward the course
        # (a point vehicle following the commands exactly stays on in 400 of 400) and skid
        # steering's weights. On the ten test episodes: heuristic 2,651.8, equal torque 2,549.9,
        # slip PI 2,527.3, the heuristic driving straight 2,053.1, standing 1,353.7; no episode of
        # any of them leaves the terrain.
        reward_weights=(("yaw_rate", 2.0), ("slip", 1.0)), width=120.0, keep_course=True),
    "traction": Task(
        "traction", 20.0, (3.0, 5.0), (0.6, 1.0), (0.0, 0.0), 0.0,
        (("flat", {"mu": (0.2, 0.3, 0.4)}),
         ("split_mu", {"mu_left": (0.8,), "mu_right": (0.1, 0.2, 0.3)}),
         ("slope", {"grade": (0.1, 0.15, 0.2), "mu": (0.4, 0.5, 0.6)}),
         ("offroad", {})),
        stop_s=(1.0, 2.5),
        stresses="launches from standstill to 60-100% of top speed, every 4-7 s, near the friction limit: low "
                 "friction (mu 0.2-0.4), split friction (0.8 left, 0.1-0.3 right), hill starts and holds on grades "
                 "of 10-20% at mu 0.4-0.6, and rough ground with mud patches; the stops ask the vehicle to hold "
                 "still (on a slope, against gravity)"),
    "skid_steer": Task(
        "skid_steer", 15.0, (2.0, 4.0), (0.0, 0.15), (0.3, 1.2), 0.5, (("flat", {"mu": (0.8, 0.5, 0.3)}),),
        stresses="skid-steer turns, half of them in place, at yaw rates of 0.3-1.2 rad/s whose yaw moment needs "
                 "most of the friction the tires have (the front and rear wheels scrub sideways, so their "
                 "friction circles leave less for drive than the middle wheels'), on friction 0.3-0.8",
        # The turn is the task: yaw-rate tracking weighs twice the speed's, and slip half of its
        # default, since a skid-steer turn needs the wheels to slip (the yaw moment that overcomes
        # the front and rear wheels' scrub comes from longitudinal slip). With the default weights
        # (yaw 0.5, slip 2.0) a turn cost more in slip than it paid in yaw rate: on the six test
        # episodes 10000-10005 the heuristic made 575, the same heuristic told to drive straight
        # 750, and a plain PPO policy learned to decline every turn (735). With these weights:
        # heuristic 1,414, equal torque 1,360, slip PI 1,297, driving straight 798, standing 638,
        # that PPO policy 792 (when the weights were chosen, on an earlier heuristic; now, on the
        # ten test episodes, heuristic 1,744.2, equal torque 1,695.5, slip PI 1,452.3, driving
        # straight 807.3; ``tests/test_tasks.py`` holds turning above declining).
        reward_weights=(("yaw_rate", 2.0), ("slip", 1.0))),
    "climb": Task(
        "climb", 15.0, (30.0, 30.0), (0.15, 0.35), (0.0, 0.0), 0.0,
        (("course", {"height": tuple(round(f * 0.31, 4) for f in (0.1, 0.25, 0.5, 0.75, 1.0)),
                     "mu": (0.3, 0.5, 0.8)}),),
        stresses="a course of blocks, ledges, ditches and one-sided rocks of 0.1 to 1.0 wheel radius (0.03-0.31 m), "
                 "every 5 m, at friction 0.3-0.8, at a low speed command (15-35% of top speed) held for the whole "
                 "episode: a wheel at a step needs more torque than one on the flat, the others less; the "
                 "suspension's articulation and the torque distribution decide whether the vehicle gets over. "
                 "Paid for progress along the course and charged for energy",
        reward_weights=PROGRESS_WEIGHTS,
        width=16.0, length=120.0),
    "soft_soil": Task(
        "soft_soil", 15.0, (30.0, 30.0), (0.15, 0.35), (0.0, 0.0), 0.0,
        tuple(("slope", {"grade": grades, "mu": (0.8,)}, {"soil": soil, "sinkage": "slip"})
              for soil, grades in (("dry_sand", (0.0, 0.05, 0.1)), ("sandy_loam", (0.0, 0.1, 0.2, 0.3)),
                                   ("clayey_soil", (0.0, 0.1, 0.2, 0.3)))),
        stresses="grades of 0-30% of soft soil (dry sand up to 10%, sandy loam and clayey soil up to 30%; Wong's "
                 "Bekker values) whose sinkage grows with slip (Lyasko) and whose ruts the middle and rear wheels "
                 "run in (multi-pass), at a low speed command (15-35% of top speed) held for the whole episode: "
                 "drawbar pull peaks at a slip well above zero, a wheel pushed past it digs itself in, and the "
                 "front wheels, which compact fresh soil, need less slip than those behind them. Paid for "
                 "progress along the grade and charged for energy",
        reward_weights=PROGRESS_WEIGHTS,
        width=16.0, length=120.0),
}


EASY_MU = 0.8
"""The friction an easy terrain eases toward (the nominal tire-road value)."""


def ease_terrain(kind: str, params: dict[str, float], difficulty: float) -> dict[str, float]:
    """A terrain's parameters at ``difficulty`` in ``[0, 1]`` (1: as given; 0: the easiest): every
    friction coefficient moves toward :data:`EASY_MU` (``mu_eff = 0.8 + d (mu - 0.8)``, so a split
    loses its contrast), a grade and an obstacle's height (``height``, ``step_height``) scale by
    ``d``, and off-road ground's roughness and mud-patch share scale by ``d``. A terrain curriculum (``rvas-train --curriculum``) raises ``d`` as the policy
    succeeds. Milder ground is not easier for every task: the heuristic earns 2.315 per step on
    skid steering's terrain at ``d`` 0 against 2.322 at 1 (higher friction resists the turn), while
    on traction it earns 1.18 against 1.01."""
    d = float(difficulty)
    if d >= 1.0:
        return dict(params)
    out = {}
    for k, v in params.items():
        out[k] = EASY_MU + d * (v - EASY_MU) if k.startswith("mu") else (
            d * v if k in ("grade", "height", "step_height") else v)
    if kind == "offroad":
        from rvas_gym.sim.terrain import default_params

        base = default_params("offroad")
        out.setdefault("amplitude", d * base["amplitude"])
        out.setdefault("patch_fraction", d * base["patch_fraction"])
    return out


def terrain_for(task: Task, rng: np.random.Generator, scale: float, difficulty: float = 1.0) -> TerrainSpec:
    """The episode's terrain: a kind drawn from the task's, its parameters from their choices
    (eased by :func:`ease_terrain` below ``difficulty`` 1), on a shared grid so that the PyBullet
    heightfield can be refilled in place between episodes of the same kind."""
    from rvas_gym.sim.terrain import PARAM_BOUNDS

    kind, choices, *extra = task.terrains[int(rng.integers(len(task.terrains)))]
    fields = dict(extra[0]) if extra else {}
    size = (task.length * scale, task.width * scale)
    res = {"offroad": 0.2, "rough": 0.2, "course": 0.05, "steps": 0.05}.get(kind, 1.0) * scale
    if fields.get("sinkage") == "slip":
        res = SLIP_SINKAGE_RESOLUTION * scale  # the ruts live on the terrain's grid
    # the choices' lengths and heights are the full-size vehicle's: a given parameter is taken as
    # it is (TerrainSpec.param), so they are scaled here, as the kinds' defaults are there
    drawn = {k: float(rng.choice(v)) * (scale if PARAM_BOUNDS[k][3] else 1.0) for k, v in sorted(choices.items())}
    params = ease_terrain(kind, drawn, difficulty)
    return TerrainSpec(kind, size=size, resolution=res, params=params, scale=scale, **fields)



def command_schedule(task: Task, rng: np.random.Generator, v_top: float, seconds: float | None = None):
    """Piecewise-constant ``(time, speed, yaw_rate)`` segments covering the episode (with
    ``task.stop_s``, each moving segment after a stop)."""
    total = task.episode_seconds if seconds is None else seconds
    t, out = 0.0, []
    while t < total + 1e-9:
        if task.stop_s is not None:
            out.append((t, 0.0, 0.0))
            t += float(rng.uniform(*task.stop_s))
        dur = float(rng.uniform(*task.segment_s))
        if rng.random() < task.turn_in_place:
            v = 0.0
            r = float(rng.uniform(max(task.yaw_range[0], 0.3), max(task.yaw_range[1], 0.3))) * rng.choice([-1, 1])
        else:
            v = float(rng.uniform(*task.speed_range)) * v_top
            r = float(rng.uniform(*task.yaw_range)) * rng.choice([-1, 1]) if task.yaw_range[1] > 0 else 0.0
        out.append((t, v, float(r)))
        t += dur
    return out


COURSE_LOOKAHEAD = 20.0
"""m (times the vehicle's scale): :func:`course_sign` aims at the centre line this far ahead."""

COURSE_DEADBAND = 0.3
"""rad: within this of the course's heading a turn keeps the direction it was drawn with."""


def course_sign(heading: float, y: float, drawn: float, lookahead: float = COURSE_LOOKAHEAD,
                deadband: float = COURSE_DEADBAND) -> float:
    """The direction (+1: counter-clockwise, yaw rate > 0) of a turn that begins with the vehicle
    at lateral offset ``y`` (m) and heading ``heading`` (rad, 0 along ``+x``): toward the course's
    heading ``-atan(y / lookahead)`` (back to the centre line, ``lookahead`` ahead along ``+x``), the
    shorter way round; within ``deadband`` of it, the sign of ``drawn`` (the turn keeps its random
    direction while on course)."""
    err = math.remainder(-math.atan2(y, lookahead) - heading, 2.0 * math.pi)
    if not math.isfinite(err) or abs(err) <= deadband:
        return 1.0 if drawn >= 0 else -1.0
    return 1.0 if err > 0 else -1.0


def segment_index(schedule, t: float) -> int:
    """The index of the segment of ``schedule`` in force at time ``t``."""
    i = 0
    for j, seg in enumerate(schedule):
        if seg[0] <= t:
            i = j
        else:
            break
    return i


def command_at(schedule, t: float) -> tuple[float, float]:
    """The command in force at time ``t``."""
    _, v, r = schedule[segment_index(schedule, t)]
    return v, r


# ------------------------------------------------------------------ reward terms (each a function)
@dataclass(frozen=True)
class RewardInputs:
    """What a reward term sees after a control step: the ground truth at its end, the command it
    was judged by, the action, and the constants a term needs.

    :param truth: the simulator's state at the end of the step (:class:`~rvas_gym.state.TruthState`).
    :param command: ``(v_cmd, r_cmd)`` in force during the step, m/s and rad/s.
    :param action: the action as applied, clipped to ``[-1, 1]``, shape (6,).
    :param previous_action: the previous step's action (zeros after a reset), shape (6,).
    :param params: the nominal vehicle (for its scales).
    :param speed_sigma: width of the speed-tracking kernel, m/s.
    :param terminated_by: ``"rollover"``, ``"off_terrain"`` or ``None``.
    :param displacement: the c.g.'s move over the step in the world's ``(x, y)``, m (``None``
        where the caller has none: :func:`reward_progress` then pays nothing).
    :param dt: the control step, s.

    A vector environment evaluates the built-in terms once for all its vehicles: then ``truth`` is
    a :class:`~rvas_gym.state.BatchTruth`, ``command`` ``(N, 2)``, the actions ``(N, 6)`` and
    ``terminated_by`` an object array of ``N`` (:meth:`row` is vehicle ``i``'s inputs). Every
    built-in term is written over the last axis, so that it gives the same number per vehicle
    either way (a test holds them equal); a term of ``reward_terms`` is called per vehicle.
    """

    truth: TruthState
    command: tuple[float, float]
    action: np.ndarray
    previous_action: np.ndarray
    params: VehicleParams
    speed_sigma: float
    terminated_by: str | None = None
    displacement: np.ndarray | None = None
    dt: float = 0.02

    @classmethod
    def stack(cls, rows) -> "RewardInputs":
        """``N`` vehicles' inputs (each of one vehicle, the same ``params``, ``speed_sigma`` and
        ``dt``) as one batch."""
        rows = list(rows)
        if not rows:
            raise ValueError("RewardInputs.stack needs at least one vehicle's inputs")
        first = rows[0]
        disp = None if any(r.displacement is None for r in rows) else np.stack([np.asarray(r.displacement) for r in rows])
        return cls(BatchTruth.stack([r.truth for r in rows]), np.array([r.command for r in rows], dtype=float),
                   np.stack([np.asarray(r.action, float) for r in rows]),
                   np.stack([np.asarray(r.previous_action, float) for r in rows]), first.params, first.speed_sigma,
                   np.array([r.terminated_by for r in rows], dtype=object), disp, first.dt)

    def row(self, i: int) -> "RewardInputs":
        """Vehicle ``i``'s inputs, from a batch (see the class docstring)."""
        return RewardInputs(self.truth.row(i), tuple(np.asarray(self.command)[i].tolist()), self.action[i],
                            self.previous_action[i], self.params, self.speed_sigma, self.terminated_by[i],
                            None if self.displacement is None else np.asarray(self.displacement)[i], self.dt)


SPEED_SIGMA, YAW_SIGMA = 0.5, 0.3  # m/s (times the vehicle's scale), rad/s


def drive_power(motor_torque, wheel_rate):
    """Electrical drive power drawn by the six motors, W: the positive part of each motor's
    mechanical power ``T_i omega_i`` (joint rate relative to the arm: the motor's own shaft speed),
    summed over the last axis (a ``float`` for one vehicle's ``(6,)``, an ``(N,)`` array for
    ``(N, 6)``); regeneration is not credited. The energy reward and the evaluation's energy
    metrics both integrate this."""
    p = np.sum(np.maximum(np.asarray(motor_torque) * np.asarray(wheel_rate), 0.0), axis=-1)
    return float(p) if p.ndim == 0 else p


def reward_speed(s: RewardInputs) -> float:
    """Speed tracking, in (0, 1]: ``exp(-((v_x - v_cmd) / sigma)^2)``, ``sigma`` 0.5 m/s times the
    vehicle's scale (:attr:`RewardInputs.speed_sigma`)."""
    return np.exp(-((s.truth.velocity[..., 0] - np.asarray(s.command)[..., 0]) / s.speed_sigma) ** 2)


def reward_yaw_rate(s: RewardInputs) -> float:
    """Yaw-rate tracking, in (0, 1]: ``exp(-((r - r_cmd) / 0.3)^2)``."""
    return np.exp(-((s.truth.angular_velocity[..., 2] - np.asarray(s.command)[..., 1]) / YAW_SIGMA) ** 2)


def reward_slip(s: RewardInputs) -> float:
    """Slip penalty, <= 0: minus the mean squared slip ratio (eq. 2) of the six wheels."""
    return -np.mean(np.square(s.truth.slip_ratio), axis=-1)


def reward_energy(s: RewardInputs) -> float:
    """Energy penalty, in [-1, 0]: :func:`drive_power` over the six motors' peak power
    (:attr:`VehicleParams.peak_drive_power`)."""
    return -np.minimum(drive_power(s.truth.motor_torque, s.truth.wheel_rate) / s.params.peak_drive_power, 1.0)


def reward_action_rate(s: RewardInputs) -> float:
    """Action-rate penalty, <= 0: minus the mean squared change of the action."""
    return -np.mean(np.square(np.asarray(s.action) - np.asarray(s.previous_action)), axis=-1)


PROGRESS_FLOOR = 0.1
"""The smallest reference speed of :func:`reward_progress`, as a fraction of the top speed."""


def reward_progress(s: RewardInputs) -> float:
    """Progress along the course (the world's ``+x``), in [-1, 1]: the step's ``dx`` over what the
    commanded speed covers in the step, ``dx / (max(v_cmd, 0.1 v_top) dt)``, clipped (going faster
    than commanded earns no more; backing off costs as much)."""
    if s.displacement is None:
        return np.zeros(np.shape(s.truth.rpy)[:-1])
    dx = np.asarray(s.displacement)[..., 0]
    ref = np.maximum(np.asarray(s.command)[..., 0], PROGRESS_FLOOR * s.params.top_ground_speed) * s.dt
    return np.clip(dx / ref, -1.0, 1.0)


def reward_rollover(s: RewardInputs) -> float:
    """-1 on the step the vehicle rolls over, else 0 (a termination term)."""
    return np.where(np.asarray(s.terminated_by, dtype=object) == "rollover", -1.0, 0.0)


def reward_off_terrain(s: RewardInputs) -> float:
    """-1 on the step the vehicle leaves the terrain, else 0 (a termination term)."""
    return np.where(np.asarray(s.terminated_by, dtype=object) == "off_terrain", -1.0, 0.0)


REWARD_TERMS = {
    "speed": reward_speed, "yaw_rate": reward_yaw_rate, "slip": reward_slip, "energy": reward_energy,
    "action_rate": reward_action_rate, "rollover": reward_rollover, "off_terrain": reward_off_terrain,
    "progress": reward_progress,
}
"""The reward's terms by name (see :func:`compute_rewards` for how they combine)."""

TERMINATION_TERMS = frozenset({"rollover", "off_terrain"})
"""Terms paid only on the step an episode terminates; :func:`compute_rewards` keeps them out of the
non-negative clip, so ending an episode can only cost."""

REWARD_WEIGHTS = {
    "speed": 1.0, "yaw_rate": 0.5, "slip": 2.0, "energy": 0.2, "action_rate": 0.1, "rollover": 10.0,
    "off_terrain": 10.0, "progress": 0.0,
}
"""Default weights (``gym.make(id, reward_weights={...})`` overrides some or all)."""


def reward_weights(overrides=None, terms=None, task: Task | None = None) -> dict[str, float]:
    """The weights in force: :data:`REWARD_WEIGHTS` (and 1.0 for each extra term of ``terms``),
    updated by ``task``'s own :attr:`Task.reward_weights`, then by ``overrides``; ``ValueError`` on
    an unknown name or a weight that is not a finite number."""
    names = dict(REWARD_TERMS, **(terms or {}))
    weights = {k: REWARD_WEIGHTS.get(k, 1.0) for k in names}
    if task is not None:
        weights.update(dict(task.reward_weights))
    if overrides is None:
        return weights
    if not isinstance(overrides, dict):
        raise ValueError(f"reward_weights must be a dict of term name -> weight, got {overrides!r}")
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise ValueError(f"unknown reward term(s) {unknown}; terms: {sorted(names)}")
    for k, w in overrides.items():
        if isinstance(w, bool) or not isinstance(w, (int, float, np.integer, np.floating)) or not np.isfinite(w):
            raise ValueError(f"reward_weights[{k!r}] must be a finite number, got {w!r}")
        weights[k] = float(w)
    return weights


def reward_terms(terms=None) -> dict:
    """The term functions in force: :data:`REWARD_TERMS` plus a user's ``{name: fn}``, each ``fn``
    a callable of :class:`RewardInputs` returning a float."""
    if terms is None:
        return dict(REWARD_TERMS)
    if not isinstance(terms, dict) or not all(isinstance(k, str) and callable(f) for k, f in terms.items()):
        raise ValueError(f"reward_terms must be a dict of name -> callable(RewardInputs) -> float, got {terms!r}")
    clash = sorted(set(terms) & set(REWARD_TERMS))
    if clash:
        raise ValueError(f"reward_terms {clash} would replace built-in terms; give them other names")
    return dict(REWARD_TERMS, **terms)


class RewardTermError(ValueError):
    """A user's reward term (``reward_terms=``) raised or returned a value that is not one finite
    number. The env raises it before the step changes any state (the physics of the step is undone)."""


def user_terms(terms: dict, weights: dict[str, float]) -> dict:
    """The user's terms of ``terms`` (those not in :data:`REWARD_TERMS`) that carry a non-zero weight."""
    return {k: f for k, f in terms.items() if REWARD_TERMS.get(k) is not f and weights[k] != 0.0}


def user_term_values(inputs: RewardInputs, weights: dict[str, float], terms: dict, where: str = "") -> dict[str, float]:
    """``{name: weight * term}`` of the user's terms (:func:`user_terms`) on one vehicle's ``inputs``,
    each checked: a term that raises, or returns anything but one finite real number, raises
    :class:`RewardTermError` naming the term, what it did and ``where`` (the step, the
    sub-environment)."""
    out = {}
    for name, fn in user_terms(terms, weights).items():
        try:
            value = fn(inputs)
        except Exception as e:  # noqa: BLE001 - any failure of a user's function is reported as its own
            raise RewardTermError(f"reward term {name!r} raised {type(e).__name__}: {e}{where}") from e
        arr = np.asarray(value) if isinstance(value, (int, float, np.number, np.ndarray)) else None
        if arr is None or arr.size != 1 or arr.dtype.kind not in "iuf":  # a bool, also in an array, is no number
            raise RewardTermError(f"reward term {name!r} returned {value!r}{where}; it must return one finite number")
        v = float(arr.reshape(()))
        if not math.isfinite(v):
            raise RewardTermError(f"reward term {name!r} returned {v!r}{where}; it must return one finite number")
        if not math.isfinite(weights[name] * v):
            raise RewardTermError(f"reward term {name!r} returned {v!r}{where}: times its weight {weights[name]!r} it "
                                  "is not a finite number")
        out[name] = weights[name] * v
    return out


def compute_rewards(inputs: RewardInputs, weights: dict[str, float], terms: dict,
                    only_positive: bool = True,
                    user: dict[str, np.ndarray] | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``((N,) rewards, {name: (N,) weight * term})`` of ``N`` vehicles' ``inputs`` (batched, see
    :class:`RewardInputs`; one vehicle is ``RewardInputs.stack([inputs])``); a term with weight 0 is
    not evaluated. Built-in terms run once over the batch, a user's term once per vehicle
    (``user``: those already evaluated, ``{name: (N,)}``, as the env does before the rest of a step;
    else evaluated here, guarded by :func:`user_term_values`).

    The reward is ``max(sum of the running terms, 0) + sum of the termination terms`` with
    ``only_positive`` (the default; legged_gym's ``only_positive_rewards``), else the plain sum. Every
    running step then earns at least 0 and terminating earns at most 0 (with non-negative
    weights on :data:`TERMINATION_TERMS`), so an episode's return can never rise by ending it
    early: whatever a policy earns before quitting, it would have kept and added to by going on.
    Without the clip, the penalties (slip, energy, action rate) outweigh the tracking terms on a
    bad step, and a policy learns to end episodes to stop paying them.
    """
    n = len(inputs.truth)
    if user is None:
        user = user_values_batch(inputs, weights, terms)
    out = {}
    for name, fn in terms.items():
        w = weights[name]
        if name in user:
            out[name] = np.asarray(user[name], dtype=float)
        elif w == 0.0:
            out[name] = np.zeros(n)
        else:
            out[name] = w * np.asarray(fn(inputs), dtype=float).reshape(n)
    running = sum((v for k, v in out.items() if k not in TERMINATION_TERMS), np.zeros(n))
    ending = sum((v for k, v in out.items() if k in TERMINATION_TERMS), np.zeros(n))
    if only_positive:
        running = np.maximum(running, 0.0)
    return running + ending, out


def user_values_batch(inputs: RewardInputs, weights: dict[str, float], terms: dict,
                      where: str = "") -> dict[str, np.ndarray]:
    """:func:`user_term_values` for each vehicle of a batch: ``{name: (N,) weight * term}``
    (a failure names the sub-environment)."""
    names = user_terms(terms, weights)
    if not names:
        return {}
    n = len(inputs.truth)
    rows = [user_term_values(inputs.row(i), weights, terms, f" in sub-environment {i}{where}") for i in range(n)]
    return {k: np.array([r[k] for r in rows]) for k in names}


def terminations(truth, terrains, margin: float) -> np.ndarray:
    """Each of ``N`` vehicles' ``"rollover"``, ``"off_terrain"`` (its c.g. within ``margin`` of its
    terrain's edge) or ``None``, an object array of ``N``, from a batch of truths (a
    :class:`~rvas_gym.state.BatchTruth`) and each vehicle's terrain."""
    xy = truth.position[:, :2].tolist()
    off = np.array([not t.contains(x, y, margin=margin) for t, (x, y) in zip(terrains, xy)])
    out = np.full(len(xy), None, dtype=object)
    out[off] = "off_terrain"
    out[rolled_over(truth.rpy)] = "rollover"
    return out


def rolled_over(rpy, limit: float = 1.0):
    """Roll or pitch beyond ``limit`` rad (over the last axis: a ``bool`` for one vehicle's
    ``(3,)``, an ``(N,)`` array for ``(N, 3)``)."""
    r = np.any(np.abs(np.asarray(rpy)[..., :2]) > limit, axis=-1)
    return bool(r) if r.ndim == 0 else r
