"""The paper's six-part state estimator (section 3), batched over wheels. No PyBullet here.

* :mod:`~rvas_gym.estimation.kalman`: the Taylor-expansion wheel Kalman filter (eq. 14-15).
* :mod:`~rvas_gym.estimation.forces`: longitudinal (eq. 16, 26), vertical (eq. 17-19) and lateral
  (eq. 20-23) tire forces.
* :mod:`~rvas_gym.estimation.kinematics`: body and wheel-centre velocities (eq. 3), slip (eq. 2).
* :mod:`~rvas_gym.estimation.friction`: the friction coefficient per wheel, online (the package's
  addition: the paper estimates none).
* :mod:`~rvas_gym.estimation.baseline`: the moving-average baseline of section 5.1.
* :mod:`~rvas_gym.estimation.pipeline`: all of it per sensor sample, live or on recorded data.
* :mod:`~rvas_gym.estimation.ukf`: an alternative, an unscented Kalman filter on the body and wheel
  states (``EstimatorConfig(method="ukf")``, :func:`make_estimator`).
"""

from rvas_gym.estimation.baseline import MovingAverageDifferentiator
from rvas_gym.estimation.kalman import TaylorKalmanFilter, steady_state_gain, taylor_transition, white_noise_q
from rvas_gym.estimation.pipeline import (Estimator, EstimatorConfig, estimate_offline, make_estimator, read_csv,
                                          write_csv)

__all__ = [
    "Estimator", "EstimatorConfig", "make_estimator", "estimate_offline", "read_csv", "write_csv", "TaylorKalmanFilter",
    "steady_state_gain", "taylor_transition", "white_noise_q", "MovingAverageDifferentiator",
]
