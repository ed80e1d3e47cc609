"""The wheel Kalman filter (eq. 14-15) against filterpy and scipy."""

import math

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


@pytest.mark.parametrize("n", [3, 4, 5, 10])
def test_filter_agrees_with_filterpy(n):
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
            np.testing.assert_allclose(x[c], kf.x[:, 0], rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(ours.P[c], kf.P, rtol=1e-9, atol=1e-12)
    assert ours.skipped.sum() == np.isnan(ys).sum()


def test_steady_state_gain_is_the_riccati_solution():
    import scipy.linalg

    A, Q, R = taylor_transition(4, 0.01), white_noise_q(4, 0.01, 10.0), np.array([[1e-3]])
    C = np.eye(1, 4)
    L, P = steady_state_gain(A, C, Q, R)
    P_ref = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    np.testing.assert_allclose(P, P_ref)
    # the time-varying filter's gain converges to it
    kf = TaylorKalmanFilter(4, 0.01, 10.0, 1e-3, channels=1)
    for _ in range(5000):
        kf.update([0.0])
    kf.predict()
    S = kf.P[0, 0, 0] + 1e-3
    np.testing.assert_allclose(kf.P[0][:, 0] / S, L[:, 0], rtol=1e-6)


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


@pytest.mark.parametrize("kwargs", [dict(n=1), dict(n=3, h=0.0), dict(n=3, r=0.0), dict(n=3, q=-1.0)])
def test_bad_parameters_raise(kwargs):
    args = dict(n=3, h=0.01, q=1.0, r=1e-3) | kwargs
    with pytest.raises(ValueError):
        TaylorKalmanFilter(**args)


def test_wrong_measurement_shape_raises():
    kf = TaylorKalmanFilter(3, 0.01, 1.0, 1e-3, channels=6)
    with pytest.raises(ValueError, match="shape"):
        kf.update(np.zeros(5))
