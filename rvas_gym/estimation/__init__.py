"""The paper's six-part state estimator (section 3), batched over wheels. No PyBullet here.

* :mod:`~rvas_gym.estimation.kalman`: the Taylor-expansion wheel Kalman filter (eq. 14-15).
* :mod:`~rvas_gym.estimation.forces`: longitudinal (eq. 16, 26), vertical (eq. 17-19) and lateral
  (eq. 20-23) tire forces.
* :mod:`~rvas_gym.estimation.kinematics`: body and wheel-centre velocities (eq. 3), slip (eq. 2).
* :mod:`~rvas_gym.estimation.friction`: the friction coefficient per wheel, online (the package's
  addition: the paper estimates none).
* :mod:`~rvas_gym.estimation.baseline`: the moving-average baseline of section 5.1.
* :mod:`~rvas_gym.estimation.config`: the settings (:class:`EstimatorConfig`) and shared constants.
* :mod:`~rvas_gym.estimation.batch`: all of it per sensor sample over N vehicles' rows, the one
  implementation (what the envs run), its common sample in C (``_estimator.c``).
* :mod:`~rvas_gym.estimation.pipeline`: :class:`Estimator`, the same for one vehicle (N = 1).
* :mod:`~rvas_gym.estimation.ukf`: an alternative, an unscented Kalman filter on the body and wheel
  states over the same rows (``EstimatorConfig(method="ukf")``).
* :mod:`~rvas_gym.estimation.factory`: :func:`make_batch_estimator` and :func:`make_estimator`,
  the one module that knows every method.
* :mod:`~rvas_gym.estimation.offline`: the estimator on recorded samples, arrays or CSV.

Imports run one way: ``config`` <- ``batch`` <- ``pipeline``, ``ukf`` <- ``factory`` <- ``offline``.
"""

from rvas_gym.estimation.baseline import MovingAverageDifferentiator
from rvas_gym.estimation.kalman import TaylorKalmanFilter, steady_state_gain, taylor_transition, white_noise_q
from rvas_gym.estimation.batch import BatchEstimator
from rvas_gym.estimation.config import EstimatorConfig
from rvas_gym.estimation.factory import make_batch_estimator, make_estimator
from rvas_gym.estimation.offline import estimate_offline, read_csv, write_csv
from rvas_gym.estimation.pipeline import Estimator

__all__ = [
    "Estimator", "BatchEstimator", "EstimatorConfig", "make_estimator", "make_batch_estimator", "estimate_offline", "read_csv", "write_csv", "TaylorKalmanFilter",
    "steady_state_gain", "taylor_transition", "white_noise_q", "MovingAverageDifferentiator",
]
