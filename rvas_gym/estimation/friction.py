"""The friction coefficient per wheel, estimated online from the estimator's own output (slip
ratio, tire forces, wheel speed): the package's addition to the paper's six parts, which estimate no
friction coefficient. The environments give it to the policy in the observation
(``friction_estimate``) and the friction-circle heuristic sizes its circles with it."""

from __future__ import annotations

import numpy as np

from rvas_gym.vehicle import VehicleParams


class FrictionEstimator:
    """Online friction coefficient per wheel from the force utilisation of slipping wheels.

    While a wheel slips (``|slip ratio| > 0.08``) and rolls or slides (its speed, the larger of
    ``|omega R|`` and ``|v_tx|``, above ``v_min`` 0.3 m/s: at standstill eq. 2's slip ratio is
    noise over a regularised denominator, and a wheel carrying no force there says nothing of the
    friction) its tire is at or near its friction limit, so the utilisation ``|F_xy| / F_z`` is a
    lower bound on ``mu`` close to it; the estimate takes it and otherwise relaxes toward the
    nominal value with time constant ``tau`` (5 s). The paper estimates no friction coefficient;
    this is the package's addition, given to the policy in the observation
    (``friction_estimate``).
    """

    SLIP_THRESHOLD = 0.08

    def __init__(self, dt: float, mu_nominal: float = 0.8, tau: float = 5.0, v_min: float = 0.3):
        self.dt, self.mu_nominal, self.tau, self.v_min = float(dt), float(mu_nominal), float(tau), float(v_min)
        self.reset()

    def reset(self) -> None:
        self.mu = np.full(6, self.mu_nominal)

    def update(self, slip, f_x, f_y, f_z, speed=None) -> np.ndarray:
        """Advance one step with the wheels' slip ratio, tire forces and speed (``None``: taken
        as moving); returns the estimate."""
        self.mu = self.advance(self.mu, slip, f_x, f_y, f_z, speed)
        return self.mu.copy()

    def advance(self, mu, slip, f_x, f_y, f_z, speed=None) -> np.ndarray:
        """The law of :meth:`update` as a function: the estimate after ``mu``, elementwise, so
        that ``(N, 6)`` arrays advance ``N`` vehicles' estimates at once (a vector env's)."""
        util = np.hypot(f_x, f_y) / np.maximum(f_z, 1.0)
        slipping = np.abs(slip) > self.SLIP_THRESHOLD
        if speed is not None:
            slipping &= np.asarray(speed) > self.v_min
        mu = mu + (self.dt / self.tau) * (self.mu_nominal - mu)
        return np.where(slipping, np.clip(util, 0.05, self.mu_nominal), mu)

def wheel_speed(params: VehicleParams, omega, v_tx) -> np.ndarray:
    """``max(|omega R|, |v_tx|)`` per wheel, m/s: how fast a wheel rolls or slides (the
    friction estimate's test that its slip ratio means something)."""
    return np.maximum(np.abs(np.asarray(omega)) * params.R, np.abs(np.asarray(v_tx)))
