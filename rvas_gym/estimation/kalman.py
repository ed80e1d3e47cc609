"""The wheel-state Kalman filter of the paper's section 3.1 (eq. 14-15), batched over wheels.

Process model: the Taylor expansion of eq. (14) to order ``n`` (the paper's ``A_est`` of size 3, 4,
5 and 10, section 4)::

    x = [y, y', y'', ..., y^(n-1)],    A_est[i, j] = h^(j - i) / (j - i)!  for j >= i

with ``y`` the measured quantity: the wheel speed ``omega`` (the paper's choice, ``C = [1 0 ... 0]``,
so the state is ``[omega, omega_dot, ...]``) or the wheel angle from the encoder counts (then the
state is ``[theta, omega, omega_dot, ...]``).

Process noise: the continuous white-noise model, a white noise of spectral density ``q`` driving
the highest derivative ``y^(n-1)``. Its discretisation over a step ``h`` is::

    Q[i, j] = q h^(2n - 1 - i - j) / ((n-1-i)! (n-1-j)! (2n - 1 - i - j))

(filterpy's ``Q_continuous_white_noise`` for ``n <= 4``; the general form follows from
``Q = int_0^h e^(A s) G q G^T e^(A^T s) ds``, ``G = [0 ... 0 1]^T``). The measurement noise is
``r`` (variance of ``y``).

Update (eq. 15): ``x(k) = A x(k-1) + L(k) (y(k) - C A x(k-1))``, with the time-varying Kalman gain
``L(k)``, or, with ``steady_state=True``, the constant gain of the discrete algebraic Riccati
equation (:func:`steady_state_gain`). The time-varying filter updates its covariance in the Joseph
form ``P = (I - L C) P (I - L C)^T + L R L^T`` (as filterpy's ``KalmanFilter.update`` does): equal
to ``P - L C P`` for the optimal gain, but a sum of positive semi-definite terms in which an error
of the gain (rounding) enters only to second order, the form more robust against rounding. A NaN
measurement is skipped: the filter predicts through it, counts it in
:attr:`TaylorKalmanFilter.skipped`, and recovers at the next finite sample.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg


def taylor_transition(n: int, h: float) -> np.ndarray:
    """``A_est`` of size ``n`` for sample period ``h`` (eq. 14 and section 4)."""
    _check(n, h)
    A = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            A[i, j] = h ** (j - i) / math.factorial(j - i)
    return A


def white_noise_q(n: int, h: float, q: float) -> np.ndarray:
    """Discrete process noise of a white noise of density ``q`` on the ``(n-1)``-th derivative."""
    _check(n, h)
    if not (math.isfinite(q) and q >= 0):
        raise ValueError(f"process noise density q must be >= 0, got {q!r}")
    Q = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            p = 2 * n - 1 - i - j
            Q[i, j] = q * h**p / (math.factorial(n - 1 - i) * math.factorial(n - 1 - j) * p)
    return Q


def steady_state_gain(A: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state Kalman gain ``L`` and prior covariance ``P`` from the discrete Riccati equation.

    ``P = solve_discrete_are(A^T, C^T, Q, R)`` is the a-priori covariance; ``L = P C^T (C P C^T + R)^-1``.
    """
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    S = C @ P @ C.T + R
    L = P @ C.T @ np.linalg.inv(S)
    return L, P


def _check(n: int, h: float) -> None:
    if not (isinstance(n, (int, np.integer)) and 2 <= n <= 12):
        raise ValueError(f"Taylor model order n must be an integer in [2, 12], got {n!r}")
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise ValueError(f"sample period h must be positive, got {h!r}")


class TaylorKalmanFilter:
    """Batched Taylor-expansion Kalman filter (eq. 14-15) for ``m`` independent channels.

    :param n: model order (size of ``A_est``), >= 2.
    :param h: sample period, s.
    :param q: process-noise density on the highest derivative.
    :param r: measurement-noise variance.
    :param channels: number of channels filtered at once (6 wheels).
    :param steady_state: use the constant Riccati gain instead of the time-varying one.
    :param x0: initial state, shape ``(channels, n)`` or ``(n,)`` (default zeros).
    :param p0: initial covariance, scalar (times identity) or ``(n, n)`` (default ``1e2 I``).
    :param adaptive_tau: if set (s), the process noise adapts per channel by covariance matching:
        ``Q`` is scaled by :attr:`noise_scale`, which integrates ``log`` of :attr:`nis_mean` (the
        running mean, time constant ``adaptive_tau``, of the normalised innovation squared) at rate
        ``1 / adaptive_tau``, held within ``adaptive_bounds``: innovations larger than the filter
        predicts raise ``Q``, smaller ones lower it, until their NIS averages 1. Not with
        ``steady_state``.

    After :meth:`update`, :attr:`x` holds the estimates: column 0 the measured quantity, column 1
    its rate, and so on.
    """

    def __init__(self, n: int, h: float, q: float, r: float, channels: int = 6, steady_state: bool = False,
                 x0=None, p0=100.0, adaptive_tau: float | None = None, adaptive_bounds=(0.1, 100.0)):
        self.A = taylor_transition(n, h)
        self.A_T = np.ascontiguousarray(self.A.T)
        self.Q = white_noise_q(n, h, q)
        if not (math.isfinite(r) and r > 0):
            raise ValueError(f"measurement-noise variance r must be positive, got {r!r}")
        if not (isinstance(channels, (int, np.integer)) and channels >= 1):
            raise ValueError(f"channels must be a positive integer, got {channels!r}")
        self.n, self.h, self.q, self.r, self.m = int(n), float(h), float(q), float(r), int(channels)
        self.C = np.zeros((1, n))
        self.C[0, 0] = 1.0
        self.R = np.array([[r]])
        self.steady_state = bool(steady_state)
        if adaptive_tau is not None and (self.steady_state or not (math.isfinite(adaptive_tau) and adaptive_tau > 0)):
            raise ValueError(f"adaptive_tau must be a positive time without steady_state, got {adaptive_tau!r}")
        self.adaptive_tau = None if adaptive_tau is None else float(adaptive_tau)
        self.adaptive_bounds = (float(adaptive_bounds[0]), float(adaptive_bounds[1]))
        if self.steady_state:
            self.L_ss, self.P_ss = steady_state_gain(self.A, self.C, self.Q, self.R)
        self.reset(x0, p0)

    def reset(self, x0=None, p0=100.0) -> None:
        n, m = self.n, self.m
        x = np.zeros((m, n)) if x0 is None else np.broadcast_to(np.asarray(x0, float), (m, n)).copy()
        if x.shape != (m, n):
            raise ValueError(f"x0 must broadcast to ({m}, {n})")
        self.x = x
        p = np.asarray(p0, float)
        P = p * np.eye(n) if p.ndim == 0 else p
        if P.shape != (n, n):
            raise ValueError(f"p0 must be a scalar or ({n}, {n})")
        self.P = np.broadcast_to(P, (m, n, n)).copy()
        if self.steady_state:
            self.P[:] = self.P_ss
        self.skipped = np.zeros(m, dtype=int)
        self.nis = np.full(m, np.nan)
        self.noise_scale = np.ones(m)   # Q's per-channel factor (adaptive_tau), 1 otherwise
        self.nis_mean = np.ones(m)      # the running mean of the NIS it follows

    def predict(self) -> None:
        self.x = self.x @ self.A_T
        if self.adaptive_tau is not None:
            self.P = self.A @ self.P @ self.A_T + self.noise_scale[:, None, None] * self.Q
        elif not self.steady_state:
            self.P = self.A @ self.P @ self.A_T + self.Q

    def update(self, y) -> np.ndarray:
        """One step of eq. (15) with measurements ``y`` (shape ``(channels,)``, NaN = missing)."""
        y = np.asarray(y, dtype=float).reshape(-1)
        if y.shape != (self.m,):
            raise ValueError(f"measurement must have shape ({self.m},), got {y.shape}")
        self.predict()
        ok = np.isfinite(y)
        full = bool(ok.all())
        if not full:
            self.skipped += ~ok
            innov = np.where(ok, y - self.x[:, 0], 0.0)
        else:
            innov = y - self.x[:, 0]
        if self.steady_state:
            nis = innov**2 / (self.P_ss[0, 0] + self.r)
            step = self.L_ss[:, 0][None, :] * innov[:, None]
            self.nis = nis if full else np.where(ok, nis, np.nan)
            self.x = self.x + (step if full else np.where(ok[:, None], step, 0.0))
            return self.x
        P = self.P
        S = P[:, 0, 0] + self.r
        L = P[:, :, 0] / S[:, None]
        nis = innov**2 / S
        # Joseph form P <- (I - L C) P (I - L C)^T + L R L^T, written out for C = [1 0 ... 0]:
        # M = (I - L C) P = P - L P[0, :];  M (I - L C)^T = M - M[:, 0] L^T;  L R L^T = r L L^T
        # (outer products per channel: O(n^2), no n x n matrix products)
        Lc = L[:, :, None]
        M = P - Lc * P[:, None, 0, :]
        P_new = M - (M[:, :, 0, None] - self.r * Lc) * L[:, None, :]
        step = L * innov[:, None]
        if full:  # the common case: every channel measured
            self.P = P_new
            self.nis = nis
            self.x = self.x + step
        else:
            self.P = np.where(ok[:, None, None], P_new, P)
            self.nis = np.where(ok, nis, np.nan)
            self.x = self.x + np.where(ok[:, None], step, 0.0)
        if self.adaptive_tau is not None:
            k = self.h / self.adaptive_tau
            self.nis_mean = self.nis_mean + k * (np.where(ok, nis, self.nis_mean) - self.nis_mean)
            # integral action on log(scale): it settles where the innovations match, NIS mean 1
            self.noise_scale = np.clip(self.noise_scale * self.nis_mean**k, *self.adaptive_bounds)
        return self.x

    @property
    def variance(self) -> np.ndarray:
        """Posterior variance of each state component, shape ``(channels, n)``."""
        if self.steady_state:
            L = self.L_ss
            P = (np.eye(self.n) - L @ self.C) @ self.P_ss
            return np.broadcast_to(np.diag(P), (self.m, self.n)).copy()
        return np.diagonal(self.P, axis1=1, axis2=2).copy()
