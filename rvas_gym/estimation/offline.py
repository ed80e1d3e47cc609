"""Offline estimation: the estimator run over recorded sensor samples, as arrays
(:func:`estimate_offline`) or from a CSV file of timestamped samples (:func:`read_csv`,
:func:`write_csv`): how the estimator runs on a real robot's logs."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np

from rvas_gym.estimation.config import EstimatorConfig
from rvas_gym.estimation.factory import make_estimator
from rvas_gym.sensors import SensorConfig, SensorReading, default_config
from rvas_gym.state import EstimatedState
from rvas_gym.vehicle import VehicleParams


_ARRAY_SHAPES = {"encoder_counts": 6, "motor_current": 6, "accel": 3, "gyro": 3, "arm_angle": 6,
                 "ground_speed": 2, "command": 6}

def estimate_offline(samples: dict, vehicle: str | VehicleParams = "rvas", sensors: SensorConfig | None = None,
                     config: EstimatorConfig | None = None) -> dict[str, np.ndarray]:
    """Run the estimator over recorded sensor samples.

    :param samples: ``time`` (shape ``(T,)``, seconds, evenly spaced at the sensor rate) and the
        :class:`~rvas_gym.sensors.SensorReading` channels as arrays of shape ``(T, k)``:
        ``encoder_counts`` (6), ``motor_current`` (6), ``accel`` (3), ``gyro`` (3), ``arm_angle``
        (6), ``ground_speed`` (2, NaN between its samples) and ``command`` (6). NaN marks a
        missing sample.
    :returns: the :class:`~rvas_gym.state.EstimatedState` fields stacked over time (``(T, ...)``).
    """
    if "time" not in samples:
        raise ValueError("samples need a 'time' array")
    t = np.asarray(samples["time"], float)
    if t.ndim != 1 or len(t) < 2:
        raise ValueError("samples['time'] must be a 1-D array of at least two time stamps")
    arrays = {}
    for name, k in _ARRAY_SHAPES.items():
        if name not in samples:
            raise ValueError(f"samples lack the channel {name!r} (need {sorted(_ARRAY_SHAPES)})")
        a = np.asarray(samples[name], float)
        if a.shape != (len(t), k):
            raise ValueError(f"samples[{name!r}] must have shape ({len(t)}, {k}), got {a.shape}")
        arrays[name] = a
    dt = np.diff(t)
    if sensors is None:
        sensors = default_config(vehicle, rate_hz=float(1.0 / np.median(dt)))
    if np.any(np.abs(dt - sensors.period) > 0.01 * sensors.period):
        raise ValueError(f"time stamps must be evenly spaced at the sensor period {sensors.period} s")
    est = make_estimator(vehicle, sensors, config)
    rows = []
    for k in range(len(t)):
        reading = SensorReading(float(t[k]), *(arrays[name][k] for name in SensorReading.FIELDS))
        rows.append(est.update(reading))
    out = {}
    for f in dataclasses.fields(EstimatedState):
        if f.name == "skipped":
            continue
        out[f.name] = np.array([getattr(r, f.name) for r in rows])
    return out

def _columns() -> list[str]:
    cols = ["time"]
    for name, k in _ARRAY_SHAPES.items():
        cols += [f"{name}_{j}" for j in range(k)]
    return cols

def write_csv(path: str | Path, readings: list[SensorReading]) -> None:
    """Write sensor readings as a CSV file (one row a sample, ``nan`` for missing values)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(_columns())
        for r in readings:
            row = [r.time]
            for name in _ARRAY_SHAPES:
                row += [float(v) for v in getattr(r, name)]
            w.writerow(row)

def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_csv` (or by a logger with the same columns)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty file")
    header, body = rows[0], rows[1:]
    missing = [c for c in _columns() if c not in header]
    if missing:
        raise ValueError(f"{path}: missing columns {missing[:5]}{'...' if len(missing) > 5 else ''}")
    data = np.array([[float(v) for v in r] for r in body]) if body else np.zeros((0, len(header)))
    idx = {c: i for i, c in enumerate(header)}
    out = {"time": data[:, idx["time"]]}
    for name, k in _ARRAY_SHAPES.items():
        out[name] = data[:, [idx[f"{name}_{j}"] for j in range(k)]]
    return out
