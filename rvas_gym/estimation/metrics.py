"""Figures of merit for estimates against ground truth."""

from __future__ import annotations

import numpy as np


def lag_seconds(truth, estimate, h: float, max_lag_s: float = 1.0) -> float:
    """Delay of ``estimate`` behind ``truth`` (1-D, sampled every ``h`` s): the shift in
    ``[0, max_lag_s]`` that minimises the mean squared difference ``estimate[k + shift] - truth[k]``.
    (A least-squares alignment, not a correlation peak: it stays right on signals that sit at one
    level most of the time and move only now and then.)"""
    a = np.asarray(truth, float)
    b = np.asarray(estimate, float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError("truth and estimate must be 1-D arrays of the same length")
    n = len(a)
    max_lag = min(int(round(max_lag_s / h)), n // 2)
    costs = [np.mean((b[k:] - a[: n - k]) ** 2) for k in range(max_lag + 1)]
    return float(np.argmin(costs) * h)


def error_stats(errors) -> dict[str, float]:
    """RMSE, bias (mean) and 95th percentile of the absolute error, over all elements."""
    e = np.asarray(errors, float).ravel()
    e = e[np.isfinite(e)]
    return {"rmse": float(np.sqrt(np.mean(e**2))), "bias": float(np.mean(e)),
            "p95_abs": float(np.percentile(np.abs(e), 95))}
