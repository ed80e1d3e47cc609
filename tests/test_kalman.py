"""The wheel Kalman filter (eq. 14-15) against filterpy and scipy."""

import math
import re

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

from rvas_gym.estimation.kalman import TaylorKalmanFilter, steady_state_gain, taylor_transition, white_noise_q


def test_taylor_matrices_are_the_papers():
    h = 0.01
    np.testing.assert_allclose(taylor_transition(3, h), [[1, h, h * h / 2], [0, 1, h], [0, 0, 1]])
    A10 = taylor_transition(10, h)
    assert A10[0, 9] == pytest.approx(h**9 / math.factorial(9))
    assert np.all(np.tril(A10, -1) == 0)


@pytest.mark.parametrize("n", [2, 3, 4])
def test_process_noise_matches_filterpy(n):
    np.testing.assert_allclose(white_noise_q(n, 0.01, 3.0), Q_continuous_white_noise(n, 0.01, 3.0), rtol=1e-12)


def test_process_noise_is_the_integral_of_the_continuous_model():
    from scipy.integrate import quad_vec
    from scipy.linalg import expm

    n, h, q = 5, 0.02, 2.0
    A = np.diag(np.ones(n - 1), 1)
    G = np.zeros((n, 1))
    G[-1] = 1
    Q, _ = quad_vec(lambda s: expm(A * s) @ G @ G.T @ expm(A.T * s) * q, 0, h, epsabs=1e-18, epsrel=1e-12)
    np.testing.assert_allclose(white_noise_q(n, h, q), Q, rtol=1e-9)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 10])
def test_filter_agrees_with_filterpy(n):
    """Step by step, state and covariance equal filterpy's KalmanFilter (Joseph-form update).

    Both run the same recursion, so they differ only by rounding (operation order: our outer
    products against filterpy's dot products, ``/ S`` against ``* S^-1``). The tolerances are
    relative to each entry's scale, ``sqrt(P_ii P_jj)`` for ``P`` and ``max(|x_i|, sqrt(P_ii))``
    for ``x`` (``P``'s entries span seven decades at order 10, so a plain ``rtol`` would test the
    small off-diagonal entries' cancellation, not the filter): ``1e-13`` (~450 eps) for ``P`` and
    ``2e-12`` for ``x``. Measured over these 300 steps: at most 1.2e-14 (P) and 3.6e-13 (x), at
    order 10. The short-form update ``P - L C P`` differs from filterpy's Joseph form by about
    1.5e-12 in ``P`` on the same data, so the ``P`` check also tells the two forms apart.
    """
    h, q, r = 0.01, 50.0, 1e-3
    rng = np.random.default_rng(n)
    ys = np.cumsum(rng.normal(0, 0.1, (300, 6)), axis=0)
    ys[rng.random(ys.shape) < 0.05] = np.nan  # some dropouts
    ours = TaylorKalmanFilter(n, h, q, r, channels=6, p0=10.0)
    refs = []
    for _ in range(6):
        kf = KalmanFilter(dim_x=n, dim_z=1)
        kf.F = taylor_transition(n, h)
        kf.H = np.eye(1, n)
        kf.Q = white_noise_q(n, h, q)
        kf.R = np.array([[r]])
        kf.P = np.eye(n) * 10.0
        kf.x = np.zeros((n, 1))
        refs.append(kf)
    for y in ys:
        x = ours.update(y)
        for c, kf in enumerate(refs):
            kf.predict()
            if np.isfinite(y[c]):
                kf.update(np.array([[y[c]]]))
            sd = np.sqrt(np.diag(kf.P))
            assert np.all(np.abs(x[c] - kf.x[:, 0]) <= 2e-12 * np.maximum(np.abs(kf.x[:, 0]), sd))
            assert np.all(np.abs(ours.P[c] - kf.P) <= 1e-13 * np.outer(sd, sd))
    assert ours.skipped.sum() == np.isnan(ys).sum()


@pytest.mark.parametrize("n", [2, 3, 4, 5, 10])
def test_steady_state_covariance_is_a_fixed_point_of_the_recursion(n):
    """The returned prior covariance survives one update + predict step with the returned gain:
    ``P = A (P - L C P) A^T + Q``.

    The residual is the Riccati solver's accuracy, which worsens with the problem's conditioning:
    relative to ``sqrt(P_ii P_jj)`` it is about 16 eps at order 3, 100 eps at order 5 and 440 eps
    at order 10 (``cond(P)`` 5e9) with these parameters. ``1e-12`` (~4500 eps) bounds it with a
    factor 10 to spare at order 10, and is 9 orders of magnitude below the residual of a wrong
    answer (the posterior ``P - L C P`` in its place: 5e-3 to 0.14, checked last).
    """
    h, q, r = 0.01, 50.0, 1e-3
    A, Q, R = taylor_transition(n, h), white_noise_q(n, h, q), np.array([[r]])
    C = np.eye(1, n)
    L, P = steady_state_gain(A, C, Q, R)
    scale = np.sqrt(np.outer(np.diag(P), np.diag(P)))
    step = lambda P_: A @ (P_ - L @ C @ P_) @ A.T + Q  # noqa: E731
    assert np.all(np.abs(step(P) - P) <= 1e-12 * scale)
    np.testing.assert_array_equal(P, P.T)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    posterior = P - L @ C @ P
    assert np.max(np.abs(step(posterior) - posterior) / scale) > 1e-3


@pytest.mark.parametrize("n, steps", [(3, 2000), (5, 2000), (10, 8000)])
def test_time_varying_filter_converges_to_the_steady_state(n, steps):
    """From an arbitrary ``p0``, the time-varying filter's gain and prior covariance converge to
    :func:`steady_state_gain`'s.

    The covariance error contracts as ``rho^(2k)``, ``rho`` the spectral radius of the closed loop
    ``A (I - L C)``: 0.937, 0.986 and 0.9966 at orders 3, 5 and 10 with these parameters, so order
    10 needs 8000 steps where 2000 leave it at 1e-5 (the step counts are checked below to make the
    transient negligible against ``p0``'s up to 1e5-fold relative error). What is left is rounding,
    accumulated over the ``~1 / (1 - rho^2)`` steps the recursion remembers: measured 1.5e-14,
    3e-13 and 2e-12 (gain, relative) at orders 3, 5 and 10, under the tolerance
    ``10 n^2 eps / (1 - rho^2)`` (1.6e-13, 1.9e-12, 3.3e-11).
    """
    h, q, r = 0.01, 50.0, 1e-3
    A, Q, R = taylor_transition(n, h), white_noise_q(n, h, q), np.array([[r]])
    C = np.eye(1, n)
    L_ss, P_ss = steady_state_gain(A, C, Q, R)
    rho = np.max(np.abs(np.linalg.eigvals(A @ (np.eye(n) - L_ss @ C))))
    tol = 10 * n**2 * np.finfo(float).eps / (1 - rho**2)
    assert 1e5 * rho ** (2 * steps) < 1e-3 * tol
    B = np.random.default_rng(n).normal(size=(n, n))
    kf = TaylorKalmanFilter(n, h, q, r, channels=1, p0=10.0 * (B @ B.T + np.eye(n)))
    for _ in range(steps):
        kf.update([0.0])
    kf.predict()  # the prior covariance, from which the next update's gain is formed
    P = kf.P[0]
    L = P[:, 0] / (P[0, 0] + r)
    assert np.all(np.abs(L - L_ss[:, 0]) <= tol * np.abs(L_ss[:, 0]))
    assert np.all(np.abs(P - P_ss) <= tol * np.sqrt(np.outer(np.diag(P_ss), np.diag(P_ss))))


def test_tracks_a_constant_acceleration_without_bias():
    """Speed measurements of omega = 2 + 3 t: the filter's omega_dot converges to 3."""
    h = 0.01
    kf = TaylorKalmanFilter(3, h, 1.0, 1e-4, channels=1)
    for k in range(500):
        kf.update([2 + 3 * k * h])
    assert kf.x[0, 1] == pytest.approx(3.0, abs=1e-6)


def test_recovers_after_a_burst_of_dropouts_and_never_emits_nan():
    h = 0.01
    kf = TaylorKalmanFilter(4, h, 100.0, 1e-3, channels=2)
    t = np.arange(400) * h
    y = np.stack([np.sin(t), np.cos(t)], axis=1)
    y[100:180] = np.nan
    for k in range(400):
        x = kf.update(y[k])
        assert np.all(np.isfinite(x))
    assert kf.x[0, 0] == pytest.approx(np.sin(t[-1]), abs=1e-2)
    assert kf.skipped.tolist() == [80, 80]


@pytest.mark.parametrize("kwargs, message", [
    (dict(n=1), "Taylor model order n must be an integer in [2, 12], got 1"),
    (dict(n=3, h=0.0), "sample period h must be positive, got 0.0"),
    (dict(n=3, r=0.0), "measurement-noise variance r must be positive, got 0.0"),
    (dict(n=3, q=-1.0), "process noise density q must be >= 0, got -1.0"),
])
def test_bad_parameters_raise(kwargs, message):
    """Each bad parameter is refused by its own rule's message."""
    args = dict(n=3, h=0.01, q=1.0, r=1e-3) | kwargs
    with pytest.raises(ValueError, match=re.escape(message)):
        TaylorKalmanFilter(**args)


def test_wrong_measurement_shape_raises():
    kf = TaylorKalmanFilter(3, 0.01, 1.0, 1e-3, channels=6)
    with pytest.raises(ValueError, match="shape"):
        kf.update(np.zeros(5))


def test_adaptive_noise_raises_q_where_innovations_exceed_the_filters_prediction():
    """Covariance matching: a speed signal whose acceleration jumps far more than the filter's q
    allows drives that channel's noise_scale up (its NIS mean above 1), while a channel that follows
    the model keeps it at or below 1; and the adapted channel then lags the jumps less."""
    rng = np.random.default_rng(0)
    h, n = 0.01, 600
    t = np.arange(n) * h
    calm = 2.0 * t
    jumpy = np.cumsum(np.where((np.arange(n) // 50) % 2 == 0, 40.0, -40.0) * h)
    y = np.stack([calm, jumpy], 1) + rng.normal(0, 0.01, (n, 2))
    kfs = {a: TaylorKalmanFilter(3, h, 1.0, 0.01**2, channels=2, adaptive_tau=a) for a in (None, 0.3)}
    err = {a: [] for a in kfs}
    for k in range(n):
        for a, kf in kfs.items():
            err[a].append(kf.update(y[k])[:, 0] - np.stack([calm, jumpy], 1)[k])
    ad = kfs[0.3]
    assert ad.noise_scale[1] > 10 and ad.noise_scale[0] <= 1.0
    late = slice(100, None)
    rms = {a: np.sqrt(np.mean(np.square(np.array(e)[late, 1]))) for a, e in err.items()}
    assert rms[0.3] < rms[None]
    with pytest.raises(ValueError, match="adaptive_tau must be a positive time without steady_state, got 0.3"):
        TaylorKalmanFilter(3, h, 1.0, 1.0, steady_state=True, adaptive_tau=0.3)


def test_at_the_stated_noise_a_bigger_taylor_filter_rises_faster_as_in_the_paper():
    """Section 4's scenarios 2-5 at ``paper.SCENARIO_NOISE`` (q = 1e-6 for every size, steady-state
    gains): the 10-90% rise time of the F_x estimate after the 10 N step falls with the filter's size
    (3, 4, 5, 10), the paper's trend, and overshoot grows with it; at q = 1 (process noise above the measurement's) the
    rise time instead grows with the size: which way it goes is set by q / r, not by the model."""
    from rvas_gym.experiments import paper

    def rises(q):
        t, _, *_, est = paper.wheel_scenario([3, 4, 5, 10], seconds=9.0, step=(6.0, 8.0, 10.0), steady_state=True, q=q)
        return [paper.rise_and_overshoot(t, est[s][:, 0], 6.0, 8.0, 1.0, 10.0) for s in (3, 4, 5, 10)]

    stated = rises(paper.SCENARIO_NOISE["q"])
    assert stated[0][0] > stated[1][0] > stated[2][0] > stated[3][0], stated
    assert stated[0][1] < stated[1][1] < stated[2][1] < stated[3][1], stated
    loud = rises(1.0)
    assert loud[0][0] < loud[1][0] < loud[2][0], loud
