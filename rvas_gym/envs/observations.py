"""Observation builders, one class per ``obs_mode`` (after HighwayEnv's observation types).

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

from rvas_gym.control import peak_torque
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


def top_speed(params: VehicleParams) -> float:
    """The vehicle's top wheel speed, rad/s (the motor's speed limit, or V / k_e)."""
    m = params.motor
    if isinstance(m, DCMotorParams):
        return m.supply_v / m.back_emf_v_s_rad
    return m.max_speed_rad_s


def scales(params: VehicleParams) -> dict[str, float]:
    """The divisor of each observation entry (per name)."""
    w_top = top_speed(params)
    v_top = w_top * params.R
    load = float(params.static_wheel_loads().mean())
    m = params.motor
    i_scale = m.i_stall_a if isinstance(m, DCMotorParams) else peak_torque(params) * w_top / 400.0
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
    return np.array([top_speed(params) * params.R, 1.0])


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


class StateObservation:
    """``estimated`` / ``ground_truth``: per wheel spin rate, its derivative, slip ratio, slip angle,
    ``F_x``, ``F_y``, ``F_z``; body velocity ``(v_x, v_y)``, rates, roll and pitch; the friction
    coefficient per wheel (the online estimate, or the truth); the command; the previous action."""

    size = STATE_SIZE
    layout = STATE_LAYOUT

    def __init__(self, params: VehicleParams):
        self.params = params
        self.div = _divisors(params, STATE_SLICES, STATE_SIZE)

    def build(self, state, command, previous_action, friction) -> np.ndarray:
        v = np.empty(STATE_SIZE)
        for name in ("omega", "omega_dot", "slip_ratio", "slip_angle", "longitudinal_force", "lateral_force",
                     "vertical_force"):
            v[STATE_SLICES[name]] = getattr(state, name)
        v[STATE_SLICES["velocity"]] = state.velocity[:2]
        v[STATE_SLICES["angular_velocity"]] = state.angular_velocity
        v[STATE_SLICES["attitude"]] = state.rpy[:2]
        v[STATE_SLICES["friction_estimate"]] = friction
        v[STATE_SLICES["command"]] = command
        v[STATE_SLICES["previous_action"]] = previous_action
        return np.clip(np.nan_to_num(v / self.div), -OBS_CLIP, OBS_CLIP).astype(np.float32)


class RawSensorObservation:
    """``raw_sensors``: encoder speed (count difference over the control step), motor current,
    arm deflection from the static angle, accelerometer, gyro, the latest ground-speed sample, the
    command, the previous action."""

    size = RAW_SIZE
    layout = RAW_LAYOUT

    def __init__(self, params: VehicleParams, counts_per_rev: int, control_dt: float):
        self.params = params
        self.rad_per_count = 2 * math.pi / counts_per_rev
        self.control_dt = control_dt
        self.div = _divisors(params, RAW_SLICES, RAW_SIZE)
        self.reset()

    def reset(self) -> None:
        self._counts = None
        self._ground_speed = np.zeros(2)
        self._last = {"motor_current": np.zeros(6), "arm_angle": self.params.theta_static.copy(),
                      "accel": np.array([0.0, 0.0, GRAVITY]), "gyro": np.zeros(3)}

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


def decode(obs, params: VehicleParams, raw: bool = False) -> dict[str, np.ndarray]:
    """Named, unscaled entries of a ``estimated``/``ground_truth`` (or ``raw_sensors``) observation.
    (Entries clipped at ``+-10`` scales stay clipped.)"""
    o = np.asarray(obs, float)
    layout, slices = (RAW_LAYOUT, RAW_SLICES) if raw else (STATE_LAYOUT, STATE_SLICES)
    sc = scales(params)
    out = {}
    for name, _ in layout:
        div = command_scale(params) if name == "command" else sc[name]
        out[name] = o[slices[name]] * div
    return out
