"""Observation types, one class per ``obs_mode`` behind one interface (after HighwayEnv's
observation types): :class:`ObservationType` has ``space()``, ``reset()`` and
``observe(sources)``, and :data:`OBSERVATION_TYPES` maps each ``obs_mode`` name to its class. A user
adds one by subclassing :class:`ObservationType` and passing the class as ``obs_mode`` (or
registering it with :func:`register_observation_type`); the environment does no branching on the
mode.

``estimated`` and ``ground_truth`` share one layout (:data:`STATE_LAYOUT`), filled from an
:class:`~rvas_gym.state.EstimatedState` or a :class:`~rvas_gym.state.TruthState`, so the two are
directly comparable; ``raw_sensors`` has its own (:data:`RAW_LAYOUT`). Every entry is divided by a
documented scale (:func:`scales`) so that it is of order one, then clipped to ``[-10, 10]``.
:func:`decode` undoes the scaling and returns named arrays: controllers read the observation
through it.
"""

from __future__ import annotations

import math

import numpy as np

from dataclasses import dataclass

from gymnasium import spaces

from rvas_gym.vehicle import DCMotorParams, GRAVITY, VehicleParams

OBS_CLIP = 10.0

# (name, size) in order
STATE_LAYOUT = [
    ("omega", 6), ("omega_dot", 6), ("slip_ratio", 6), ("slip_angle", 6),
    ("longitudinal_force", 6), ("lateral_force", 6), ("vertical_force", 6),
    ("velocity", 2), ("angular_velocity", 3), ("attitude", 2), ("friction_estimate", 6),
    ("command", 2), ("previous_action", 6),
]
RAW_LAYOUT = [
    ("encoder_speed", 6), ("motor_current", 6), ("arm_deflection", 6), ("accel", 3), ("gyro", 3),
    ("ground_speed", 2), ("command", 2), ("previous_action", 6),
]


def scales(params: VehicleParams) -> dict[str, float]:
    """The divisor of each observation entry (per name)."""
    w_top = params.top_speed
    v_top = params.top_ground_speed
    load = params.mean_static_load
    m = params.motor
    i_scale = m.i_stall_a if isinstance(m, DCMotorParams) else params.peak_torque * w_top / 400.0
    return {
        "omega": w_top, "omega_dot": 10.0 * w_top, "slip_ratio": 1.0, "slip_angle": 1.0,
        "longitudinal_force": load, "lateral_force": load, "vertical_force": load,
        "velocity": v_top, "angular_velocity": 1.0, "attitude": 0.5, "friction_estimate": 1.0,
        "command": 1.0, "previous_action": 1.0,
        "encoder_speed": w_top, "motor_current": i_scale, "arm_deflection": 0.1, "accel": GRAVITY,
        "gyro": 1.0, "ground_speed": v_top,
    }


def command_scale(params: VehicleParams) -> np.ndarray:
    """Scale of the (speed, yaw-rate) command entries: top speed and 1 rad/s."""
    return np.array([params.top_ground_speed, 1.0])


def _slices(layout):
    out, k = {}, 0
    for name, n in layout:
        out[name] = slice(k, k + n)
        k += n
    return out, k


STATE_SLICES, STATE_SIZE = _slices(STATE_LAYOUT)
RAW_SLICES, RAW_SIZE = _slices(RAW_LAYOUT)


def _divisors(params: VehicleParams, slices: dict, size: int) -> np.ndarray:
    """The per-entry scale vector of a layout."""
    sc = scales(params)
    div = np.ones(size)
    for name, sl in slices.items():
        div[sl] = sc[name]
    div[slices["command"]] = command_scale(params)
    return div


@dataclass
class ObservationSources:
    """Everything an observation may be built from after a step (or a reset).

    :param truth: the simulator's ground truth (:class:`~rvas_gym.state.TruthState`).
    :param estimate: the estimator's output (:class:`~rvas_gym.state.EstimatedState`).
    :param reading: the latest sensor sample (:class:`~rvas_gym.sensors.SensorReading`).
    :param friction_estimate: the online friction coefficient per wheel
        (:class:`~rvas_gym.estimation.friction.FrictionEstimator`).
    :param command: ``(v_cmd, r_cmd)`` the next step is judged by.
    :param previous_action: the last action taken (zeros after a reset), shape (6,).
    :param readings: every sensor sample of the step, oldest first.
    """

    truth: object
    estimate: object
    reading: object
    friction_estimate: np.ndarray
    command: np.ndarray
    previous_action: np.ndarray
    readings: tuple = ()


class ObservationType:
    """The interface of an observation type: ``space()``, ``reset()``, ``observe(sources)``.

    Built by the environment as ``cls(params, control_dt=..., sensor_config=...)`` for the nominal
    vehicle; :meth:`observe` returns a ``float32`` vector (or what :meth:`space` says) from an
    :class:`ObservationSources`. Subclass it, set :attr:`name`, and pass the class as ``obs_mode``.
    """

    name = "observation"
    layout: list = []
    batched = False
    """Whether :meth:`observe` also takes sources whose records carry a leading axis of ``N``
    vehicles (a :class:`~rvas_gym.state.BatchTruth`, a batched estimate, ``(N, k)`` arrays) and
    returns ``(N, size)`` rows equal to what it gives each vehicle alone; a vector environment
    then builds all its observations in one call, otherwise one per vehicle."""

    def __init__(self, params: VehicleParams, control_dt: float = 0.02, sensor_config=None):
        self.params = params
        self.control_dt = float(control_dt)
        self.sensor_config = sensor_config

    @property
    def size(self) -> int:
        return sum(n for _, n in self.layout)

    def space(self) -> spaces.Space:
        """The Gymnasium space of :meth:`observe`'s output (default: the layout's size, +-10)."""
        return spaces.Box(-OBS_CLIP, OBS_CLIP, (self.size,), np.float32)

    def reset(self) -> None:
        """Forget any state kept between steps (called at every environment reset)."""

    def observe(self, src: ObservationSources) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


class StateObservation(ObservationType):
    """Per wheel spin rate, its derivative, slip ratio, slip angle, ``F_x``, ``F_y``, ``F_z``; body
    velocity ``(v_x, v_y)``, rates, roll and pitch; the friction coefficient per wheel; the
    command; the previous action (:data:`STATE_LAYOUT`), from a state record with
    :class:`~rvas_gym.state.VehicleState`'s fields. Subclasses choose the record."""

    layout = STATE_LAYOUT
    batched = True

    def __init__(self, params: VehicleParams, control_dt: float = 0.02, sensor_config=None):
        super().__init__(params, control_dt, sensor_config)
        self.div = _divisors(params, STATE_SLICES, STATE_SIZE)

    def build(self, state, command, previous_action, friction) -> np.ndarray:
        """The scaled, clipped vector of ``state`` (any :class:`~rvas_gym.state.VehicleState`), or
        ``(N, size)`` rows of a batch of ``N`` (every input with a leading axis)."""
        v = np.empty(np.shape(state.omega)[:-1] + (STATE_SIZE,))
        for name in ("omega", "omega_dot", "slip_ratio", "slip_angle", "longitudinal_force", "lateral_force",
                     "vertical_force"):
            v[..., STATE_SLICES[name]] = getattr(state, name)
        v[..., STATE_SLICES["velocity"]] = state.velocity[..., :2]
        v[..., STATE_SLICES["angular_velocity"]] = state.angular_velocity
        v[..., STATE_SLICES["attitude"]] = state.rpy[..., :2]
        v[..., STATE_SLICES["friction_estimate"]] = friction
        v[..., STATE_SLICES["command"]] = command
        v[..., STATE_SLICES["previous_action"]] = previous_action
        return np.clip(np.nan_to_num(v / self.div), -OBS_CLIP, OBS_CLIP).astype(np.float32)


class EstimatedObservation(StateObservation):
    """``estimated`` (the default): :data:`STATE_LAYOUT` from the estimator's output, with the
    online friction estimate."""

    name = "estimated"

    def observe(self, src: ObservationSources) -> np.ndarray:
        return self.build(src.estimate, src.command, src.previous_action, src.friction_estimate)


class GroundTruthObservation(StateObservation):
    """``ground_truth``: :data:`STATE_LAYOUT` from the simulator's truth, with the true friction
    coefficients (an oracle's view; also the privileged critic's)."""

    name = "ground_truth"

    def observe(self, src: ObservationSources) -> np.ndarray:
        return self.build(src.truth, src.command, src.previous_action, src.truth.mu)


class RawSensorObservation(ObservationType):
    """``raw_sensors``: encoder speed (count difference over the control step), motor current,
    arm deflection from the static angle, accelerometer, gyro, the latest ground-speed sample, the
    command, the previous action (:data:`RAW_LAYOUT`). A missing sample (NaN) repeats the last
    one."""

    name = "raw_sensors"
    layout = RAW_LAYOUT

    def __init__(self, params: VehicleParams, control_dt: float = 0.02, sensor_config=None):
        super().__init__(params, control_dt, sensor_config)
        counts = 4096 if sensor_config is None else sensor_config.counts_per_rev
        self.rad_per_count = 2 * math.pi / counts
        self.div = _divisors(params, RAW_SLICES, RAW_SIZE)
        self.reset()

    def reset(self) -> None:
        self._counts = None
        self._ground_speed = np.zeros(2)
        self._last = {"motor_current": np.zeros(6), "arm_angle": self.params.theta_static.copy(),
                      "accel": np.array([0.0, 0.0, GRAVITY]), "gyro": np.zeros(3)}

    def observe(self, src: ObservationSources) -> np.ndarray:
        return self.build(src.reading, src.command, src.previous_action)

    def build(self, reading, command, previous_action) -> np.ndarray:
        v = np.zeros(RAW_SIZE)
        counts = reading.encoder_counts
        if self._counts is not None:
            ok = np.isfinite(counts)
            v[RAW_SLICES["encoder_speed"]] = np.where(ok, (counts - self._counts) * self.rad_per_count / self.control_dt, 0.0)
            self._counts = np.where(ok, counts, self._counts)
        else:
            self._counts = np.where(np.isfinite(counts), counts, 0.0)
        for name in ("motor_current", "arm_angle", "accel", "gyro"):
            x = np.asarray(getattr(reading, name), float)
            self._last[name] = np.where(np.isfinite(x), x, self._last[name])
        if np.all(np.isfinite(reading.ground_speed)):
            self._ground_speed = reading.ground_speed.copy()
        v[RAW_SLICES["motor_current"]] = self._last["motor_current"]
        v[RAW_SLICES["arm_deflection"]] = self._last["arm_angle"] - self.params.theta_static
        v[RAW_SLICES["accel"]] = self._last["accel"]
        v[RAW_SLICES["gyro"]] = self._last["gyro"]
        v[RAW_SLICES["ground_speed"]] = self._ground_speed
        v[RAW_SLICES["command"]] = command
        v[RAW_SLICES["previous_action"]] = previous_action
        return np.clip(np.nan_to_num(v / self.div), -OBS_CLIP, OBS_CLIP).astype(np.float32)


OBSERVATION_TYPES: dict[str, type[ObservationType]] = {
    c.name: c for c in (EstimatedObservation, GroundTruthObservation, RawSensorObservation)
}
"""``obs_mode`` name -> observation type."""


def register_observation_type(cls: type[ObservationType]) -> type[ObservationType]:
    """Make ``cls`` selectable as ``obs_mode=cls.name`` (usable as a class decorator)."""
    if not (isinstance(cls, type) and issubclass(cls, ObservationType)):
        raise ValueError(f"an observation type must subclass ObservationType, got {cls!r}")
    if cls.name in OBSERVATION_TYPES and OBSERVATION_TYPES[cls.name] is not cls:
        raise ValueError(f"obs_mode {cls.name!r} is already registered ({OBSERVATION_TYPES[cls.name].__name__})")
    OBSERVATION_TYPES[cls.name] = cls
    return cls


def observation_type(mode) -> type[ObservationType]:
    """The class for an ``obs_mode``: a registered name or an :class:`ObservationType` subclass."""
    if isinstance(mode, type) and issubclass(mode, ObservationType):
        return mode
    try:
        return OBSERVATION_TYPES[mode]
    except (KeyError, TypeError):
        raise ValueError(f"obs_mode must be one of {sorted(OBSERVATION_TYPES)} or an ObservationType "
                         f"subclass, got {mode!r}") from None


def decode(obs, params: VehicleParams, raw: bool = False) -> dict[str, np.ndarray]:
    """Named, unscaled entries of a ``estimated``/``ground_truth`` (or ``raw_sensors``) observation.
    (Entries clipped at ``+-10`` scales stay clipped.) ``ValueError`` for an observation shorter
    than its layout (another mode's, or a Dict's entry not picked)."""
    o = np.asarray(obs, float)
    layout, slices, size = (RAW_LAYOUT, RAW_SLICES, RAW_SIZE) if raw else (STATE_LAYOUT, STATE_SLICES, STATE_SIZE)
    if o.ndim == 0 or o.shape[-1] < size:
        raise ValueError(f"an observation of the {'raw_sensors' if raw else 'estimated and ground_truth'} layout "
                         f"has at least {size} entries, got one of shape {o.shape}")
    sc = scales(params)
    out = {}
    for name, _ in layout:
        div = command_scale(params) if name == "command" else sc[name]
        out[name] = o[slices[name]] * div
    return out
