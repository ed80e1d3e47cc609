"""The factory: the one module that knows every estimation method. :func:`make_batch_estimator`
builds the method a configuration names over N vehicles' rows (what the envs run, one vehicle or
N), :func:`make_estimator` its one-vehicle form (offline data, the paper); nothing else chooses
between them."""

from __future__ import annotations

from rvas_gym.estimation.config import EstimatorConfig
from rvas_gym.estimation.pipeline import Estimator
from rvas_gym.estimation.batch import BatchEstimator
from rvas_gym.estimation.ukf import BatchUKF, UKFEstimator
from rvas_gym.sensors import SensorConfig
from rvas_gym.vehicle import VehicleParams


def make_estimator(vehicle: str | VehicleParams = "rvas", sensors: SensorConfig | None = None,
                   config: EstimatorConfig | None = None):
    """The estimator ``config.method`` names: :class:`~rvas_gym.estimation.pipeline.Estimator` (``"paper"``, the default) or
    :class:`~rvas_gym.estimation.ukf.UKFEstimator` (``"ukf"``); both take these arguments and give
    :class:`~rvas_gym.state.EstimatedState` per sample."""
    if config is not None and not isinstance(config, EstimatorConfig):
        raise ValueError(f"config must be an EstimatorConfig, got {type(config).__name__}")
    if config is not None and config.method == "ukf":
        return UKFEstimator(vehicle, sensors, config)
    return Estimator(vehicle, sensors, config)


def make_batch_estimator(n: int, vehicle: str | VehicleParams = "rvas", sensors: SensorConfig | None = None,
                         config: EstimatorConfig | None = None):
    """The estimator ``config.method`` names over ``n`` vehicles' rows:
    :class:`~rvas_gym.estimation.batch.BatchEstimator` (``"paper"``, the default) or
    :class:`~rvas_gym.estimation.ukf.BatchUKF` (``"ukf"``); both take ``BatchReading`` samples
    (``update``), one vehicle's ``SensorReading`` at ``n = 1`` (``update_one``), ``reset(mask)`` and
    ``copy_row``."""
    if config is not None and not isinstance(config, EstimatorConfig):
        raise ValueError(f"config must be an EstimatorConfig, got {type(config).__name__}")
    if config is not None and config.method == "ukf":
        return BatchUKF(n, vehicle, sensors, config)
    return BatchEstimator(n, vehicle, sensors, config)
