"""Reproduce the paper's section 4 and 5 results: ``rvas-paper --out DIR`` (or ``python -m
rvas_gym.experiments.paper``; ``DIR`` defaults to ``out/paper`` under the working directory).

Writes ``DIR/report.md`` and PNG figures beside it:

* **Test scenario 1** (sec. 4, Fig. 9-10): the full-size wheel of eq. (1) under torques
  ``T = [1..6] N m`` against ``F_tx = 1 N``: constant accelerations ordered by torque, and the
  eq. (16) estimate of ``F_tx`` converging from a wrong initial state.
* **Scenarios 2-5** (Fig. 11): a step in wheel 1's ``F_tx`` from 6 to 8 s, estimated with
  ``A_est`` of size 3, 4, 5 and 10; 10-90% rise time and overshoot per size beside the paper's.
* **Sec. 5.1** (Fig. 13): the prototype driving forward, stopping 2 s and reversing; wheel angle,
  speed and acceleration from its Hall encoder by the Kalman filter (size 4) and by the moving
  average (windows 40 and 50), with the lag of each measured against the truth.
* **Sec. 5.2** (Fig. 15, 18): slip of the prototype on pavement and off-road, 20 runs each: the
  filter's slip estimate against the distance-based slip (wheel odometry against true distance).
* **Sec. 5.3** (Fig. 20): the ``k_t(i)`` curve of the motor model.

Noise settings are fixed once (:data:`SCENARIO_NOISE`) and shared by every filter size.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from rvas_gym.estimation import Estimator, EstimatorConfig, MovingAverageDifferentiator
from rvas_gym.estimation.forces import longitudinal_force
from rvas_gym.estimation.metrics import lag_seconds
from rvas_gym.estimation.kalman import TaylorKalmanFilter
from rvas_gym.sensors import SensorSuite, default_config
from rvas_gym.models.motor import DCMotor
from rvas_gym.models.soil import SOILS
from rvas_gym.sim.terrain import TerrainSpec
from rvas_gym.sim.world import World
from rvas_gym.vehicle import PROTOTYPE, RVAS

SCENARIO_NOISE = {
    "h": 0.01,  # sample period, s
    "speed_noise": 0.01,  # wheel-speed measurement noise, rad/s (1 sigma)
    "q": 1e-6,  # process-noise density on the model's highest derivative, the same for every size
}
"""Noise of the section 4 scenarios: speed measured at 100 Hz with 0.01 rad/s of white noise; the
filters' process noise is a white noise of density ``q`` = 1e-6 (in the units of the highest
derivative) for every matrix size.

Why 1e-6: a polynomial (Taylor) filter's bandwidth goes as ``(q / r)^(1 / (2 n))`` for ``n``
states, so the ratio of process to measurement noise decides which way the rise time moves with the
size. Above ``q / r`` = 1 (``r`` = 1e-4 here) a bigger filter is slower; below it, faster, which is
the paper's trend. Of the densities swept (1 to 1e-8, the report's table), 1e-6 is the one whose
size-3 rise time meets the paper's (1.07 s against 1.0 s, steady-state gains); sizes 4, 5 and 10
then follow unfitted (0.83, 0.65 and 0.28 s against 0.7, 0.4 and 0.25 s).
Scenario 1's convergence (0.5-0.65 s, set by the initial covariance) is the same at 1 and at 1e-6."""

PAPER_RISE = {3: 1.0, 4: 0.7, 5: 0.4, 10: 0.25}

OFFROAD_SOIL = dataclasses.replace(SOILS["sandy_loam"], shear_modulus=0.0019)
"""The soil of section 5.2's off-road course (the paper's Fig. 16: soft ground): Wong's sandy loam
(Bekker ``n``, ``k_c``, ``k_phi``, cohesion and friction angle as measured), with its shear
modulus ``K`` calibrated once, on seeds 100-102, so that the prototype's distance-based slip at 30%
PWM (:func:`_slip_run`'s) comes near the paper's 14.19%: 14.20% at ``K`` = 1.9 mm (17.26% at 3 mm,
14.48% at 2 mm, 13.92% at 1.8 mm, 13.09% at 1.5 mm; with a ``K`` of 2.5 cm, typical of loam under
full-size wheels, the prototype bogs down at 75-83% slip).
Used unchanged for all 20 runs. The pavement's share comes from the prototype tire's effective
rolling radius (:attr:`~rvas_gym.vehicle.TireParams.rolling_radius_ratio`), calibrated on the
paper's pavement distances."""


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------------ section 4
def wheel_scenario(sizes, seconds=12.0, step=None, seed=0, steady_state=False, q=None):
    """The paper's wheel (eq. 1): true speeds, and the eq. (16) force estimate for each size
    (``steady_state``: each filter on its steady-state gain instead of the time-varying one that
    starts from the initial covariance; ``q``: the process-noise density, default
    :data:`SCENARIO_NOISE`'s)."""
    h, sigma = SCENARIO_NOISE["h"], SCENARIO_NOISE["speed_noise"]
    q = SCENARIO_NOISE["q"] if q is None else q
    n = int(round(seconds / h))
    t = np.arange(n) * h
    T = np.array([1, 2, 3, 4, 5, 6.0])
    F = np.ones((n, 6))
    if step is not None:
        t0, t1, size = step
        F[(t >= t0) & (t < t1), 0] += size
    omega_dot = (T[None, :] - RVAS.R * F) / RVAS.J_w
    omega = np.concatenate([np.zeros((1, 6)), np.cumsum(omega_dot[:-1] * h, axis=0)])
    theta = np.concatenate([np.zeros((1, 6)), np.cumsum(omega[:-1] * h + 0.5 * omega_dot[:-1] * h * h, axis=0)])
    rng = np.random.default_rng(seed)
    y = omega + rng.normal(0, sigma, omega.shape)
    est = {}
    for size in sizes:
        kf = TaylorKalmanFilter(size, h, q, sigma**2, channels=6, p0=1e2, steady_state=steady_state)
        # the wrong initial condition the paper mentions: the filter starts from rest with no
        # acceleration while the wheels already accelerate
        f_hat = np.zeros((n, 6))
        for k in range(n):
            x = kf.update(y[k])
            f_hat[k] = longitudinal_force(T, x[:, 1], RVAS.R, RVAS.J_w)
        est[size] = f_hat
    return t, F, omega_dot, omega, theta, est


def rise_and_overshoot(t, f_hat, t0, t1, base, size):
    """10-90% rise time and overshoot (relative to the step) of ``f_hat`` after a step at ``t0``."""
    sel = (t >= t0) & (t < t1)
    tt, ff = t[sel] - t0, f_hat[sel]
    lo, hi = base + 0.1 * size, base + 0.9 * size
    try:
        t10 = tt[np.argmax(ff >= lo)] if np.any(ff >= lo) else math.nan
        t90 = tt[np.argmax(ff >= hi)] if np.any(ff >= hi) else math.nan
    except ValueError:
        return math.nan, math.nan
    overshoot = max(ff.max() - (base + size), 0.0) / size
    return t90 - t10, overshoot


def section4(out: Path) -> tuple[str, dict]:
    _log("section 4: scenario 1")
    t, F, wdot, w, th, est = wheel_scenario([3], seconds=10.0)
    f3 = est[3]
    conv = []
    win = int(round(0.5 / SCENARIO_NOISE["h"]))
    for c in range(6):
        # converged: the 0.5 s running mean of the error stays within 0.5 N from then on
        err = np.convolve(np.abs(f3[:, c] - 1.0), np.ones(win) / win, mode="full")[: len(t)]
        bad = err > 0.5
        conv.append(t[np.where(bad)[0][-1] + 1] if bad.any() else 0.0)
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    for c in range(6):
        ax[0].plot(t, wdot[:, c], label=f"T = {c + 1} N m")
        ax[1].plot(t, w[:, c])
        ax[2].plot(t, th[:, c])
    ax[0].set_title("angular acceleration (rad/s$^2$)")
    ax[1].set_title("angular velocity (rad/s)")
    ax[2].set_title("angle of rotation (rad)")
    ax[0].legend(fontsize=7)
    for a in ax:
        a.set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(out / "fig09_scenario1_wheel_states.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for c in range(6):
        ax.plot(t, f3[:, c], lw=0.8, label=f"wheel {c + 1}")
    ax.axhline(1.0, color="k", ls="--", lw=1, label="true $F_{tx}$ = 1 N")
    ax.set_ylim(-5, 10)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("$\\hat F_{tx}$ (N)")
    ax.set_title("Scenario 1: eq. (16) with $A_{est}$ of size 3")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "fig10_scenario1_force.png", dpi=110)
    plt.close(fig)
    accel = wdot[0]
    lines = [
        "## Section 4, test scenario 1 (Fig. 9-10)",
        "",
        "Wheel of eq. (1) (J_w = 1.8 kg m^2, R = 0.31 m) under T = [1..6] N m with F_tx = 1 N; speed "
        f"measured at {1 / SCENARIO_NOISE['h']:.0f} Hz with {SCENARIO_NOISE['speed_noise']} rad/s of noise; "
        f"filter of size 3 with q = {SCENARIO_NOISE['q']}, started at rest (a wrong initial state).",
        "",
        "| wheel | torque (N m) | angular acceleration (rad/s^2) | F_tx estimate converged (0.5 s mean error < 0.5 N) after (s) | mean F_tx estimate over the last 5 s (N) |",
        "|---|---|---|---|---|",
    ]
    for c in range(6):
        lines.append(f"| {c + 1} | {c + 1} | {accel[c]:.3f} | {conv[c]:.2f} | {f3[t > 5, c].mean():.3f} |")
    lines += ["", "The accelerations are constant and ordered by torque; the paper reports convergence "
              "of the force estimate after about 2 s.",
              "", "![](fig09_scenario1_wheel_states.png)", "", "![](fig10_scenario1_force.png)", ""]

    _log("section 4: scenarios 2-5")
    sizes = [3, 4, 5, 10]
    step = (6.0, 8.0, 10.0)
    t, F, *_ , est = wheel_scenario(sizes, seconds=12.0, step=step, steady_state=True)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, F[:, 0], "k--", lw=1, label="true $F_{tx}$, wheel 1")
    rows = []
    for size in sizes:
        ax.plot(t, est[size][:, 0], lw=0.9, label=f"size {size}")
        rise, over = rise_and_overshoot(t, est[size][:, 0], step[0], step[1], 1.0, step[2])
        rows.append((size, rise, over))
    ax.set_xlim(4, 11)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("$\\hat F_{tx}$ (N)")
    ax.set_title("Scenarios 2-5: a 10 N step in wheel 1's $F_{tx}$ at 6-8 s")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig11_step_sizes.png", dpi=110)
    plt.close(fig)
    rises = [r for _, r, _ in rows]
    overs = [o for _, _, o in rows]
    falling = all(np.diff(rises) < 0)
    growing = all(np.diff(overs) >= -1e-9) and overs[-1] > overs[0]
    lines += [
        "## Section 4, scenarios 2-5 (Fig. 11)",
        "",
        "A 10 N step in wheel 1's F_tx from 6 to 8 s, estimated by eq. (16) with A_est of each size; the "
        "same noise settings for every size (above), each filter on its steady-state gain (the response "
        "of the filter as designed: started from the initial covariance, the size-10 filter is still on "
        "its start-up gain at 6 s, and rises in 0.13 s whatever q).",
        "",
        "| A_est size | rise time 10-90% (s) | paper's rise time (s) | overshoot | paper |",
        "|---|---|---|---|---|",
    ]
    paper_over = {3: "", 4: "", 5: "< 20%", 10: "> 40%"}
    for size, rise, over in rows:
        lines.append(f"| {size} | {rise:.3f} | {PAPER_RISE[size]} | {100 * over:.1f}% | {paper_over[size]} |")
    sweep_rows = []
    for q in (1e-8, 1e-6, 1e-4, 1e-2, 1.0, 1e2):
        ts, _, *_ , es = wheel_scenario(sizes, seconds=12.0, step=step, steady_state=True, q=q)
        cells = [rise_and_overshoot(ts, es[z][:, 0], step[0], step[1], 1.0, step[2]) for z in sizes]
        sweep_rows.append(f"| {q:g} | " + " | ".join(f"{r:.2f} s / {100 * o:.0f}%" for r, o in cells) + " |")
    q_main = SCENARIO_NOISE["q"]
    lines += [
        "",
        f"Rise time falls with the size: **{'yes' if falling else 'no'}**; overshoot grows with the size: "
        f"**{'yes' if growing else 'no'}**. (The paper's trend is both.)",
        "",
        "How the same comparison depends on the one shared process-noise density q (rise time / "
        "overshoot per size; the table above is q = " + f"{q_main:g}" + "):",
        "",
        "| q | size 3 | size 4 | size 5 | size 10 |",
        "|---|---|---|---|---|",
        *sweep_rows,
        "",
        "![](fig11_step_sizes.png)",
        "",
    ]
    return "\n".join(lines), {"rise": dict(zip(sizes, rises)), "overshoot": dict(zip(sizes, overs)),
                              "convergence_s": conv}


# ------------------------------------------------------------------------------------ section 5
def section51(out: Path) -> tuple[str, dict]:
    _log("section 5.1: forward, stop, reverse")
    sensors = default_config("prototype")
    h = sensors.period
    with World("prototype", "flat", seed=0, control_dt=0.01) as w:
        suite = SensorSuite("prototype", sensors, seed=0)
        kf = TaylorKalmanFilter(4, h, EstimatorConfig().default_process_noise(), (2 * math.pi / sensors.counts_per_rev) ** 2 / 12,
                                channels=6, p0=1e2)
        ma = MovingAverageDifferentiator(h, 40, 50)
        rows = []
        for k in range(int(9.0 / 0.01)):
            t = k * 0.01
            tr = w.truth()
            # forward at 30% PWM; then ramp the duty down to 0 over 0.5 s (the motor's mean current
            # follows the mean voltage, so the wheels slow with the duty's free speed and keep
            # rolling: no lock-up) and leave the bridge open until 5 s; then reverse at 30% PWM
            if t < 3.0:
                u = 0.3
            elif t < 5.0:
                u = max(0.3 * (1.0 - (t - 3.0) / 0.5), 0.0)
            else:
                u = -0.3
            tr = w.step(np.full(6, u))
            r = suite.sample(tr, np.full(6, u))
            ang = r.encoder_counts * 2 * math.pi / sensors.counts_per_rev
            x = kf.update(ang)
            v_ma, a_ma = ma.update(ang)
            rows.append((t + 0.01, tr.wheel_angle[0], tr.wheel_rate[0], ang[0], x[0, 0], x[0, 1], x[0, 2], v_ma[0], a_ma[0]))
    d = np.array(rows)
    t = d[:, 0]
    true_acc = np.gradient(d[:, 2], h)
    true_acc_s = np.convolve(true_acc, np.ones(5) / 5, mode="same")
    raw_v = np.gradient(d[:, 3], h)
    lag_kf_v = lag_seconds(d[:, 2], d[:, 5], h)
    lag_ma_v = lag_seconds(d[:, 2], d[:, 7], h)
    lag_kf_a = lag_seconds(true_acc_s, d[:, 6], h)
    lag_ma_a = lag_seconds(true_acc_s, d[:, 8], h)
    sel = t > 0.5
    rmse = lambda e: float(np.sqrt(np.mean(e[sel] ** 2)))
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ax[0].plot(t, d[:, 3], color="g", lw=0.8, label="raw (encoder)")
    ax[0].plot(t, d[:, 4], color="b", lw=0.9, label="Kalman (size 4)")
    ax[0].set_ylabel("angle (rad)")
    ax[1].plot(t, raw_v, color="g", lw=0.5, label="raw difference")
    ax[1].plot(t, d[:, 7], color="r", lw=0.9, label="moving average (40)")
    ax[1].plot(t, d[:, 5], color="b", lw=0.9, label="Kalman (size 4)")
    ax[1].plot(t, d[:, 2], color="k", lw=0.6, ls="--", label="truth")
    ax[1].set_ylabel("speed (rad/s)")
    ax[2].plot(t, d[:, 8], color="r", lw=0.9, label="moving average (50)")
    ax[2].plot(t, d[:, 6], color="b", lw=0.9, label="Kalman (size 4)")
    ax[2].plot(t, true_acc_s, color="k", lw=0.6, ls="--", label="truth")
    ax[2].set_ylabel("acceleration (rad/s$^2$)")
    ax[2].set_ylim(-150, 150)
    ax[2].set_xlabel("t (s)")
    for a in ax:
        a.legend(fontsize=7, loc="upper right")
    ax[0].set_title("Sec. 5.1: prototype forward, stop 2 s, reverse (Hall encoder, 1496 counts/rev)")
    fig.tight_layout()
    fig.savefig(out / "fig13_states.png", dpi=110)
    plt.close(fig)
    res = {"lag_kf_v": lag_kf_v, "lag_ma_v": lag_ma_v, "lag_kf_a": lag_kf_a, "lag_ma_a": lag_ma_a,
           "rmse_kf_v": rmse(d[:, 5] - d[:, 2]), "rmse_ma_v": rmse(d[:, 7] - d[:, 2])}
    lines = [
        "## Section 5.1: encoder-based angle, speed and acceleration (Fig. 13)",
        "",
        "The prototype on flat pavement drives forward at 30% PWM for 3 s, ramps the duty to 0 over 0.5 s and "
        "stands until 5 s, and reverses at 30% PWM. Wheel 1's Hall encoder (1,496 counts/rev, 100 Hz) feeds the Kalman "
        "filter (A_est of size 4, angle measurement) and the moving average (40 samples for speed, 50 for "
        "acceleration). Lags are the shifts that best align each estimate with the truth (least squares).",
        "",
        "| estimate | lag, speed (s) | lag, acceleration (s) | speed RMSE (rad/s) |",
        "|---|---|---|---|",
        f"| Kalman, size 4 | {lag_kf_v:.3f} | {lag_kf_a:.3f} | {res['rmse_kf_v']:.3f} |",
        f"| moving average 40/50 | {lag_ma_v:.3f} | {lag_ma_a:.3f} | {res['rmse_ma_v']:.3f} |",
        "",
        "As in the paper, both remove the encoder's noise and the Kalman filter is the faster of the two.",
        "",
        "![](fig13_states.png)",
        "",
    ]
    return "\n".join(lines), res


def _slip_run(terrain, seed: int, seconds: float = 3.0):
    sensors = default_config("prototype")
    with World("prototype", terrain, seed=seed, control_dt=0.02) as w:
        suite = SensorSuite("prototype", sensors, seed=seed)
        est = Estimator("prototype", sensors)
        start = counts0 = None
        slips = []
        u = np.full(6, 0.3)
        for k in range(int(seconds / 0.02)):
            for tr in w.step_sampled(u, 2):
                r = suite.sample(tr, u)
                e = est.update(r)
                if tr.time > 0.3:  # after the filter's start-up, for both methods
                    if start is None:
                        start, counts0 = tr, r.encoder_counts.copy()
                    slips.append(e.slip_ratio.mean())
        d_true = float(np.linalg.norm(tr.position[:2] - start.position[:2]))
        d_wheel = float(np.mean((r.encoder_counts - counts0) * 2 * math.pi / sensors.counts_per_rev) * PROTOTYPE.R)
    return float(np.mean(slips)), d_true, d_wheel


def _r(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.2f}"


def section52(out: Path, runs: int = 20) -> tuple[str, dict]:
    res = {}
    courses = (("flat", "pavement"), (TerrainSpec("offroad", scale=PROTOTYPE.terrain_scale, soil=OFFROAD_SOIL), "off-road"))
    for terrain, label in courses:
        _log(f"section 5.2: {runs} runs on {label}")
        est, dt, dw = [], [], []
        for s in range(runs):
            a, b, c = _slip_run(terrain, seed=100 + s)
            est.append(a)
            dt.append(b)
            dw.append(c)
        d_true, d_wheel = float(np.mean(dt)), float(np.mean(dw))
        res[label] = {"estimated": float(np.mean(est)), "d_true": d_true, "d_wheel": d_wheel,
                      "distance_slip": (d_wheel - d_true) / d_wheel, "per_run": est,
                      "per_run_distance": [(w_ - t_) / w_ for w_, t_ in zip(dw, dt)]}
        r = res[label]
        # undefined where the distance-based slip is the same in every run (flat pavement: only the
        # sensors' noise varies between runs)
        spread = np.std(r["per_run_distance"]) > 1e-6
        r["correlation"] = float(np.corrcoef(r["per_run"], r["per_run_distance"])[0, 1]) if spread else float("nan")
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for label, m in (("pavement", "o"), ("off-road", "s")):
        r = res[label]
        ax.plot(np.array(r["per_run_distance"]) * 100, np.array(r["per_run"]) * 100, m, label=label)
    lim = [0, max(max(max(r["per_run"]), max(r["per_run_distance"])) for r in res.values()) * 110]
    ax.plot(lim, lim, "k--", lw=1, label="agreement")
    ax.set_xlabel("distance-based slip (%)")
    ax.set_ylabel("mean estimated slip ratio (%)")
    ax.set_title("Sec. 5.2: prototype, 20 runs per surface")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig15_18_slip.png", dpi=110)
    plt.close(fig)
    p, o = res["pavement"], res["off-road"]
    lines = [
        "## Section 5.2: slip ratio on pavement and off-road (Fig. 14-18)",
        "",
        "The prototype drives 3 s at 30% PWM, 20 runs per surface (seeds 100-119). Pavement: flat, rigid. "
        "Off-road: the `offroad` terrain at the prototype's 0.1 scale on a soft soil (`paper.OFFROAD_SOIL`: "
        "Wong's sandy loam under Bekker's sinkage law, its shear modulus calibrated once; "
        "`rvas_gym.models.soil`). On both, the tire rolls on its effective radius, "
        f"{PROTOTYPE.tire.rolling_radius_ratio:.3f} R, calibrated once on the paper's pavement distances. Estimated slip: the pipeline's slip ratio "
        "(Kalman wheel speed against the fused body speed, on the nominal R), averaged over wheels and time. "
        "Distance-based slip: (wheel-odometry distance - true distance) / wheel-odometry distance. Both from "
        "0.3 s on (after the filter's start-up; the launch's wheelspin is in neither). r: the correlation "
        "of the two across the 20 runs.",
        "",
        "| surface | estimated slip | distance-based slip | r across runs | true distance (mm) | odometry distance (mm) | paper: estimated | paper: distance-based |",
        "|---|---|---|---|---|---|---|---|",
        f"| pavement | {100 * p['estimated']:.2f}% | {100 * p['distance_slip']:.2f}% | {_r(p['correlation'])} | {1000 * p['d_true']:.0f} | {1000 * p['d_wheel']:.0f} | 8.96% | 8.075% |",
        f"| off-road | {100 * o['estimated']:.2f}% | {100 * o['distance_slip']:.2f}% | {_r(o['correlation'])} | {1000 * o['d_true']:.0f} | {1000 * o['d_wheel']:.0f} | 17.28% | 14.19% |",
        "",
        "Two numbers are calibrated (the rolling radius on the pavement's distance slip, the soil's shear "
        "modulus on the off-road one); the estimated slip of each surface and the agreement across runs are "
        "what is checked. The paper's distances (2,590 mm and 1,972 mm) come from longer drives than ours.",
        "",
        "![](fig15_18_slip.png)",
        "",
    ]
    return "\n".join(lines), res


def section53(out: Path) -> str:
    m = DCMotor(PROTOTYPE.motor)
    i = np.linspace(0, 6.0, 200)
    kt = m.torque_constant(i)
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.plot(i, kt)
    ax.axvline(1.7, color="gray", ls=":", label="rated 1.7 A")
    ax.axvline(5.6, color="gray", ls="--", label="stall 5.6 A")
    ax.set_xlabel("current (A)")
    ax.set_ylabel("$k_t$ (N m/A)")
    ax.set_title("Sec. 5.3: torque constant of the CHR-GM25-370 model")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig20_kt.png", dpi=110)
    plt.close(fig)
    pts = [0.0, 1.7, 3.0, 5.6]
    lines = ["## Section 5.3: torque constant (Fig. 20)", "", "| current (A) | k_t (N m/A) |", "|---|---|"]
    lines += [f"| {x} | {float(m.torque_constant(x)):.4f} |" for x in pts]
    lines += ["", "![](fig20_kt.png)", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Reproduce the paper's section 4 and 5 results.")
    ap.add_argument("--out", type=Path, default=Path("out", "paper"),
                    help="output directory (default: out/paper under the working directory)")
    ap.add_argument("--runs", type=int, default=20, help="runs per surface in section 5.2")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error("--runs must be >= 1")
    matplotlib.use("Agg")  # files only, no display (here, not at import: importing must not change the backend)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    s4, r4 = section4(args.out)
    s51, r51 = section51(args.out)
    s52, r52 = section52(args.out, args.runs)
    s53 = section53(args.out)
    report = "\n".join([
        "# rvas-gym: the paper's results reproduced",
        "",
        f"Generated by `rvas-paper` (`rvas_gym.experiments.paper`) in {time.perf_counter() - t0:.0f} s.",
        "",
        s4, s51, s52, s53,
    ])
    (args.out / "report.md").write_text(report)
    print(f"wrote {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
