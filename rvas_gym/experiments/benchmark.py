"""rvas-gym benchmark suite (``rvas-benchmark``, ``python -m rvas_gym.experiments.benchmark``).

Suites:

``estimator``
    Accuracy of the estimator against ground truth on ``flat``, ``rough`` and ``offroad`` drives of
    the RVAS with the default sensors: RMSE, bias and 95th-percentile error of slip ratio, slip angle,
    ``F_x``, ``F_y``, ``F_z`` and body speed; the wheel filter's consistency (share of normalised
    innovations squared inside the chi-square 95% band); the lag of the Kalman and moving-average
    wheel speeds behind the truth; and the estimator's cost against the physics of the same steps.

``faults``
    The body-velocity estimate under ground-speed faults, with the estimator's defenses on and off:
    the sensor absent (driving 20 s, standing 15 s), one 100 m/s and one 1e6 m/s sample, and the
    samples the innovation gate rejects on fault-free drives; then ``env_faults``, the closed-loop
    fault table (:data:`FAULT_CASES`: the heuristic driving on its estimate with
    ``sensor_faults``, the v_x and slip RMSE and the return per fault; ``docs/estimator.md``).

``oracle``
    The sampling-MPC oracle's cost (seconds per control step, simulated vehicle-steps per step)
    on one short ``RVAS-Climb-v0`` episode against the heuristic's, and that task's env step
    against ``RVAS-v0``'s.

``cornering``
    Part 6 in turns (flat, rough, offroad) with both cornering-stiffness methods: the stiffness's
    error against the tire's, ``F_y``'s RMSE against its RMS, the slip-angle sum's noise.

``env``
    Steps per second of ``RVAS-v0`` at default settings (estimator in the loop) and the real-time
    factor, with the physics floor of the same steps from the same run.

``physics``
    The physics substep rate of the full world (heightfield contact, brush tire forces, suspension,
    motors) on ``rough`` terrain, and in the same run the *bare floor*: the same PyBullet calls per
    substep (``getLinkStates`` with forward kinematics, ``getJointStates``, six
    ``applyExternalForce``, one ``applyExternalTorque``, ``setJointMotorControlArray``,
    ``stepSimulation``) with no Python arithmetic between them. Reports both rates and their ratio
    (``ratio_to_floor``: 1.0 would mean the model's Python costs nothing). The floor replays the
    exact calls (functions and arguments) recorded from the full model over the same stretch, from
    the same saved state, so both follow the same trajectory. Also the cost of
    regenerating the terrain at reset (new heights into the existing heightfield shape) against
    building the shape from scratch.

``render``
    Milliseconds per ``rgb_array`` frame (480 x 360) of each headless renderer that loads here
    (PyBullet's EGL plugin, its TinyRenderer), the vehicle driving on rough ground, and in the same
    run each renderer's floor: an empty scene at the same size (``ratio_to_floor``: 1 would mean
    the scene costs nothing).

``soak`` (not in the default run: about 20 minutes)
    Every registered id, both vehicles, zero / constant / random commands for ``--soak-seconds``
    (600) of simulated time each: the count of non-finite values, the worst energy gain with the
    motors off, the worst tire deflection, and memory (:mod:`rvas_gym.experiments.soak`).

Every suite runs the substep kernel ``--kernel`` asks for (``auto``: C when built) and reports the
one that ran as ``kernel``.

Usage::

    rvas-benchmark                            # every suite but soak
    rvas-benchmark --suite physics --json out.json
    python -m rvas_gym.experiments.benchmark --suite env --kernel python

Timings are best-of-``--repeats`` medians on a shared machine: compare ratios within one run, not
absolute numbers across runs.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import gc
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import pybullet as pb

from rvas_gym.experiments.drives import weave_command
from rvas_gym.sim.terrain import TerrainSpec, generate
from rvas_gym.sim import client as sim_client
from rvas_gym.sim.client import select_kernel
from rvas_gym.sim.shared import substep_runner
from rvas_gym.sim.world import World
from rvas_gym.vehicle import RVAS


_RECORDED = ("getLinkStates", "getJointStates", "applyExternalForce", "applyExternalTorque",
             "setJointMotorControlArray", "stepSimulation")


class _Recorder:
    """Stands in for the ``pybullet`` module as worlds' :attr:`~rvas_gym.sim.world.World.bullet`,
    logging the hot-loop calls (:func:`_recording`)."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def __getattr__(self, name):
        fn = getattr(pb, name)
        if name not in _RECORDED:
            return fn
        calls = self.calls

        def recorded(*args, **kwargs):
            calls.append((fn, args, dict(kwargs)))  # a snapshot: the C loop reuses its motors' kwargs dict
            return fn(*args, **kwargs)

        return recorded


@contextlib.contextmanager
def _recording(worlds):
    """A :class:`_Recorder` in every world's ``bullet`` for the block: the substep loops of the
    control steps begun inside it log their PyBullet calls to it."""
    rec = _Recorder()
    saved = [w.bullet for w in worlds]
    for w in worlds:
        w.bullet = rec
    try:
        yield rec
    finally:
        for w, b in zip(worlds, saved):
            w.bullet = b


def _record(world: World, n: int) -> list[tuple]:
    """The exact PyBullet calls (functions and arguments) of ``n`` full substeps."""
    with _recording([world]) as rec:
        substep_runner([world])(n)
    return rec.calls


def _replay(calls: list[tuple]) -> float:
    """Seconds to issue the recorded calls back to back: the bare floor."""
    t0 = time.perf_counter()
    for fn, args, kwargs in calls:
        fn(*args, **kwargs)
    return time.perf_counter() - t0


def _world_substeps(world: World, n: int) -> float:
    run = substep_runner([world])
    t0 = time.perf_counter()
    run(n)
    return time.perf_counter() - t0


def suite_physics(repeats: int = 5, substeps: int = 2000, seed: int = 0, kernel: str = "auto") -> dict:
    """Full substep rate against the bare floor on rough terrain, plus terrain regeneration cost."""
    world = World("rvas", "rough", seed=seed, kernel=kernel)
    kernel_name = world.kernel
    try:
        world._command = [0.4] * 6
        _world_substeps(world, 200)  # get moving
        c = world.client
        saved = c.saveState()
        calls = _record(world, substeps)
        calls_per_substep = len(calls) / substeps
        full, floor = [], []
        for _ in range(repeats):
            # both start from the same state and follow the same trajectory (the replay issues the
            # very calls the model made); interleaved so both see the same machine load
            c.restoreState(saved)
            floor.append(_replay(calls) / substeps)
            c.restoreState(saved)
            full.append(_world_substeps(world, substeps) / substeps)
        full_s, floor_s = float(np.median(full)), float(np.median(floor))
        regen = []
        for k in range(3):
            spec = world.terrain.spec
            t0 = time.perf_counter()
            terr = generate(spec, seed=seed + 1 + k)
            gen_s = time.perf_counter() - t0
            maps_s = world.set_terrain(terr)
            refills0, refill_s0 = world.patch_refills, world.patch_refill_s
            world.place(*terr.start_xy)
            regen.append((gen_s, maps_s, (world.patch_refill_s - refill_s0) / (world.patch_refills - refills0)))
        cells = int(np.prod(world.terrain.shape))
        patch_cells = world._patch_n**2
    finally:
        world.close()
    return {
        "terrain": "rough",
        "kernel": kernel_name,
        "physics_dt": 1 / 500,
        "contact": "heightfield profile (no rays)",
        "pybullet_calls_per_substep": calls_per_substep,
        "substep_us": full_s * 1e6,
        "floor_us": floor_s * 1e6,
        "substeps_per_s": 1.0 / full_s,
        "floor_substeps_per_s": 1.0 / floor_s,
        "ratio_to_floor": floor_s / full_s,
        "real_time_factor_physics_only": (1 / 500) / full_s,
        "terrain_cells": cells,
        "terrain_generate_s": float(np.median([g for g, _, _ in regen])),
        "terrain_maps_s": float(np.median([m for _, m, _ in regen])),
        "collision_patch_cells": patch_cells,
        "collision_patch_refill_s": float(np.median([r for _, _, r in regen])),
    }


def _estimator_drive(world: World, seconds: float, seed: int = 0, sensors=None, stand: bool = False):
    """Drive the RVAS in ``world`` with a varying torque and a weave (``stand``: no torque at all);
    yield (truth, reading, physics seconds per sample) at 100 Hz."""
    from rvas_gym.sensors import SensorSuite, default_config

    suite = SensorSuite("rvas", sensors or default_config(), seed=seed)
    for k in range(int(round(seconds / world.control_dt))):
        t = k * world.control_dt
        # torque varying between about 0 and 40% of peak (the speed stays below the top speed),
        # then braking
        base = 0.2 + 0.2 * np.sin(0.6 * t) if t < 0.7 * seconds else -0.15
        u = np.zeros(6) if stand else np.clip(base + np.array([-1, 1] * 3) * 0.08 * np.sin(0.4 * t), -1, 1)
        t0 = time.perf_counter()
        truths = world.step_sampled(u, 2)
        physics_s = time.perf_counter() - t0
        for tr in truths:
            yield tr, suite.sample(tr, u), physics_s / len(truths)
        if not world.on_terrain() or abs(truths[-1].rpy[0]) > 1.0:
            break  # off the edge or rolled over: the rest would not be a drive


def suite_estimator(repeats: int = 1, substeps: int = 0, kernel: str = "auto", seconds: float = 20.0) -> dict:
    """Estimation accuracy against ground truth on flat, rough and offroad drives, the wheel filter's
    consistency, its lag against the moving average, and the estimator's cost per control step; the
    same errors (``ukf``) and cost for the unscented Kalman filter (``EstimatorConfig(method="ukf")``),
    and for the peer without the force balance and the contact test
    (``without_force_balance_and_contact``: ``EstimatorConfig(force_balance=False, contact_load=0)``)."""
    from rvas_gym.estimation import Estimator, EstimatorConfig, MovingAverageDifferentiator, make_estimator
    from rvas_gym.estimation.metrics import error_stats, lag_seconds
    from rvas_gym.vehicle import RVAS

    out = {"kernel": None, "seconds_per_drive": seconds,
           "static_wheel_load_mean_n": float(RVAS.static_wheel_loads().mean())}
    quantities = ["slip_ratio", "slip_angle", "longitudinal_force", "lateral_force", "vertical_force"]
    est_time = phys_time = ukf_time = plain_time = 0.0
    n_samples = 0
    for terrain in ("flat", "rough", "offroad"):
        est = Estimator("rvas")
        # the other vertical-force form (eq. 17-18), for the choice of the default (eq. 19)
        est_avg = Estimator("rvas", config=EstimatorConfig(vertical_method="averaged"))
        fz_avg_err = []
        # the peer without the force balance and the contact test (eq. 19 alone, as the paper has it)
        est_plain = Estimator("rvas", config=EstimatorConfig(force_balance=False, contact_load=0.0))
        plain_errs = {q: [] for q in quantities}
        # the alternative: the unscented Kalman filter on the body and wheel states
        est_ukf = make_estimator("rvas", config=EstimatorConfig(method="ukf"))
        ukf_errs = {q: [] for q in quantities + ["velocity"]}
        ma = MovingAverageDifferentiator(est.h, 40, 50)
        errs = {q: [] for q in quantities + ["velocity", "slip_ratio_above_1m_s"]}
        nis, w_true, w_kf, w_ma = [], [], [], []
        with World("rvas", terrain, seed=0, kernel=kernel) as world:
            out["kernel"] = world.kernel
            for tr, reading, phys in _estimator_drive(world, seconds):
                # the default and its peer take turns at running first after the physics (the first
                # to run meets the colder caches, a bias larger than their difference)
                pair = {}
                for name in (("default", "plain") if n_samples % 2 == 0 else ("plain", "default")):
                    t0 = time.perf_counter()
                    pair[name] = (est if name == "default" else est_plain).update(reading)
                    pair[name + "_s"] = time.perf_counter() - t0
                e, e_plain = pair["default"], pair["plain"]
                est_time += pair["default_s"]
                plain_time += pair["plain_s"]
                phys_time += phys
                n_samples += 1
                v_ma, _ = ma.update(reading.encoder_counts * 2 * np.pi / est.sensors.counts_per_rev)
                e_avg = est_avg.update(reading)
                t0 = time.perf_counter()
                e_ukf = est_ukf.update(reading)
                ukf_time += time.perf_counter() - t0
                if tr.time < 1.0:
                    continue  # start-up
                for q in quantities:
                    ukf_errs[q].append(getattr(e_ukf, q) - getattr(tr, q))
                ukf_errs["velocity"].append(np.linalg.norm(e_ukf.velocity[:2] - tr.velocity[:2]))
                fz_avg_err.append(e_avg.vertical_force - tr.vertical_force)
                for q in quantities:
                    plain_errs[q].append(getattr(e_plain, q) - getattr(tr, q))
                for q in quantities:
                    errs[q].append(getattr(e, q) - getattr(tr, q))
                errs["velocity"].append(np.linalg.norm(e.velocity[:2] - tr.velocity[:2]))
                if abs(tr.velocity[0]) > 1.0:  # away from the regularised slip of near-standstill
                    errs["slip_ratio_above_1m_s"].append(e.slip_ratio - tr.slip_ratio)
                nis.append(est.wheel_kf.nis)
                w_true.append(tr.wheel_rate[0])
                w_kf.append(e.wheel_rate[0])
                w_ma.append(v_ma[0])
        res = {q: error_stats(v) for q, v in errs.items()}
        res["vertical_force_averaged_eq17"] = error_stats(fz_avg_err)
        res["ukf"] = {q: error_stats(v) for q, v in ukf_errs.items()}
        res["without_force_balance_and_contact"] = {q: error_stats(v) for q, v in plain_errs.items()}
        nis = np.asarray(nis).ravel()
        nis = nis[np.isfinite(nis)]
        # chi-square with one degree of freedom: 95% of the NIS should fall in [0.00098, 5.024]
        res["wheel_filter_nis_in_95_band"] = float(np.mean((nis > 0.00098) & (nis < 5.024)))
        res["wheel_filter_nis_mean"] = float(np.mean(nis))
        h = est.h
        res["lag_kalman_s"] = lag_seconds(np.array(w_true), np.array(w_kf), h)
        res["lag_moving_average_s"] = lag_seconds(np.array(w_true), np.array(w_ma), h)
        out[terrain] = res
    out["estimator_us_per_sample"] = est_time / n_samples * 1e6
    out["estimator_share_of_physics"] = est_time / phys_time
    out["ukf_us_per_sample"] = ukf_time / n_samples * 1e6
    out["without_force_balance_and_contact_us_per_sample"] = plain_time / n_samples * 1e6
    return out


def _fault_run(terrain: str, seconds: float, kernel: str, config=None, absent: bool = False,
               stand: bool = False, outlier: float | None = None, at: float = 5.0):
    """One drive (or ``stand``-still) with a ground-speed fault: the sensor ``absent``, or one
    ``outlier`` sample (m/s, on ``v_x``) at the first ground-speed sample after ``at`` seconds.
    Returns ``(times, v_x errors, estimator)``."""
    from rvas_gym.estimation import Estimator
    from rvas_gym.sensors import default_config

    sensors = default_config("rvas", has_ground_speed=not absent)
    est = Estimator("rvas", sensors, config)
    ts, errs, injected = [], [], False
    with World("rvas", terrain, seed=0, kernel=kernel) as world:
        for tr, reading, _ in _estimator_drive(world, seconds, sensors=sensors, stand=stand):
            if outlier is not None and not injected and tr.time >= at and np.isfinite(reading.ground_speed[0]):
                reading.ground_speed[0] = outlier
                injected = True
            e = est.update(reading)
            ts.append(tr.time)
            errs.append(e.velocity[0] - tr.velocity[0])
    return np.array(ts), np.array(errs), est


def suite_faults(repeats: int = 1, substeps: int = 0, kernel: str = "auto", seconds: float = 20.0) -> dict:
    """The body-velocity estimate under ground-speed faults, with the estimator's defenses on
    (innovation gate, wheel odometry) and off (``ground_speed_gate=inf``, ``odometry=False``):
    the sensor absent while driving (the ``v_x`` error at 5 s and at the end) and standing still
    15 s; one 100 m/s and one 1e6 m/s sample at 5 s (how far it moves the estimate from the same
    drive's without it, at most and 1 s later); and
    the samples the gate rejects on fault-free drives on each terrain (it should reject none)."""
    from rvas_gym.estimation import EstimatorConfig

    off = EstimatorConfig(ground_speed_gate=float("inf"), odometry=False)

    def at(ts, errs, t):
        return float(errs[min(np.searchsorted(ts, t - 1e-9), len(ts) - 1)])

    out: dict = {"kernel": kernel}
    for label, cfg in (("defended", None), ("undefended", off)):
        res = {}
        ts, e, _ = _fault_run("flat", seconds, kernel, cfg, absent=True)
        res["absent_drive_vx_error_5s"] = at(ts, e, 5.0)
        res["absent_drive_vx_error_end"] = float(e[-1])
        res["absent_drive_vx_error_max_abs"] = float(np.max(np.abs(e)))
        ts, e, _ = _fault_run("flat", 15.0, kernel, cfg, absent=True, stand=True)
        res["absent_standing_vx_error_15s"] = float(e[-1])
        _, clean, _ = _fault_run("flat", 7.0, kernel, cfg)
        for name, value in (("outlier_100", 100.0), ("outlier_1e6", 1e6)):
            ts, e, _ = _fault_run("flat", 7.0, kernel, cfg, outlier=value)
            d = e - clean  # what the one sample did to the estimate
            k = int(np.argmax(np.abs(d)))
            res[f"{name}_vx_shift_max"] = float(d[k])
            res[f"{name}_vx_shift_1s_later"] = at(ts, d, ts[k] + 1.0)
        out[label] = res
    for terrain in ("flat", "rough", "offroad"):
        _, e, est = _fault_run(terrain, seconds, kernel)
        out[f"nominal_{terrain}_rejected"] = est.ground_speed_rejected
        out[f"nominal_{terrain}_vx_rmse"] = float(np.sqrt(np.mean(e[100:] ** 2)))
    # sensor faults in the env, the heuristic driving on its estimate (docs/estimator.md's fault table)
    out["env_faults"] = fault_table(seeds=(10_000,) if seconds < 20.0 else (10_000, 10_001, 10_002))
    return out


def _all_channels(**fault) -> dict:
    from rvas_gym.sensors import CHANNELS

    return {c: dict(fault) for c in CHANNELS}


FAULT_CASES: dict[str, tuple[str, dict | None]] = {
    "none": ("RVAS-v0", None),
    "dropout 10%, every channel": ("RVAS-v0", _all_channels(dropout=0.1)),
    "dropout 30%, every channel": ("RVAS-v0", _all_channels(dropout=0.3)),
    "dropout 60%, every channel": ("RVAS-v0", _all_channels(dropout=0.6)),
    "latency 200 ms, every channel": ("RVAS-v0", _all_channels(latency=0.2)),
    "traction: none": ("RVAS-Traction-v0", None),
    "traction: accelerometer dropout 10%": ("RVAS-Traction-v0", {"accel": {"dropout": 0.1}}),
    "traction: ground-speed dropout 10%": ("RVAS-Traction-v0", {"ground_speed": {"dropout": 0.1}}),
    "traction: encoder dropout 10%": ("RVAS-Traction-v0", {"encoder_counts": {"dropout": 0.1}}),
    "traction: gyro dropout 10%": ("RVAS-Traction-v0", {"gyro": {"dropout": 0.1}}),
    "traction: ground speed +5 m/s for 0.6 s at 2 s": (
        "RVAS-Traction-v0", {"ground_speed": {"bias": (5.0, 0.0), "start": 2.0, "duration": 0.6}}),
    "traction: ground speed stuck at 0 for 3 s at 6 s": (
        "RVAS-Traction-v0", {"ground_speed": {"stuck_at": 0.0, "start": 6.0, "duration": 3.0}}),
    "traction: ground speed absent": ("RVAS-Traction-v0", {"ground_speed": {"absent": True}}),
}
"""The fault table's cases (``fault_table``): the env id the friction-circle heuristic drives and
the ``sensor_faults`` it is built with."""


def fault_case(env_id: str, faults: dict | None, seeds=(10_000, 10_001, 10_002), steps: int = 750,
               estimator: dict | None = None) -> dict:
    """The friction-circle heuristic on its estimate with ``faults`` (``gym.make(env_id,
    sensor_faults=faults)``), over held-out seeds: the RMSE of ``v_x`` and of the slip ratio (all
    wheels) against the truth, the largest ``|v_x|`` error, the worst 2 s after a windowed fault
    has ended, and the return."""
    import gymnasium as gym

    import rvas_gym  # noqa: F401 - registers the ids
    from rvas_gym.controllers import make_controller

    vx_err, slip_err, returns, after = [], [], [], []
    window = None
    for f in (faults or {}).values():
        if "start" in f and math.isfinite(f.get("duration", math.inf)):
            window = (f["start"], f["start"] + f["duration"])
    for seed in seeds:
        env = gym.make(env_id, sensor_faults=faults, estimator=estimator, max_episode_steps=steps)
        ctrl = make_controller("friction_circle", env)
        obs, info = env.reset(seed=seed)
        ctrl.reset()
        ret = 0.0
        for _ in range(steps):
            obs, r, term, trunc, info = env.step(ctrl.act(obs, info))
            ret += r
            tr, es = info["truth"], info["estimate"]
            e = float(es["velocity"][0] - tr["velocity"][0])
            vx_err.append(e)
            slip_err.append(np.asarray(es["slip_ratio"]) - np.asarray(tr["slip_ratio"]))
            t = info["step"] * env.unwrapped.dt
            if window is not None and window[1] <= t < window[1] + 2.0:
                after.append(abs(e))
            if term or trunc:
                break
        returns.append(ret)
        env.close()
    vx, slip = np.array(vx_err), np.concatenate(slip_err)
    out = {"vx_rmse": float(np.sqrt(np.mean(vx**2))), "slip_rmse": float(np.sqrt(np.mean(slip**2))),
           "vx_max_abs_error": float(np.max(np.abs(vx))), "return": float(np.mean(returns))}
    if after:
        out["vx_max_abs_error_2s_after"] = float(np.max(after))
    return out


def fault_table(cases: dict | None = None, **kw) -> dict:
    """:func:`fault_case` of every case of :data:`FAULT_CASES` (or ``cases``), keyed by its name."""
    rows = {}
    for name, (env_id, faults) in (cases or FAULT_CASES).items():
        rows[name] = {"env": env_id, **fault_case(env_id, faults, **kw)}
    return rows


def suite_cornering(repeats: int = 1, substeps: int = 0, kernel: str = "auto", seconds: float = 20.0) -> dict:
    """Part 6 in turns: 20 s drives weaving with a left-right torque difference of +-30% (yaw rates
    to about 0.15 rad/s) on flat, rough and offroad ground, for both ``cornering_method`` values
    and the UKF (``method="ukf"``, whose stiffness is the tire's nominal one):
    the cornering stiffness's mean relative error against the tire's after 5 s, ``F_y``'s RMSE as a
    share of its RMS, and the slip-angle sum's error std as a share of its own std."""
    from rvas_gym.estimation import Estimator, EstimatorConfig, make_estimator
    from rvas_gym.sensors import SensorSuite, default_config
    from rvas_gym.vehicle import RVAS

    c_tire = RVAS.tire.cornering_stiffness_n_rad
    out: dict = {"kernel": kernel, "tire_cornering_stiffness": c_tire}
    for terrain in ("flat", "rough", "offroad"):
        ests = {m: Estimator("rvas", default_config(), EstimatorConfig(cornering_method=m))
                for m in ("lateral", "yaw")}
        ests["ukf"] = make_estimator("rvas", default_config(), EstimatorConfig(method="ukf"))
        suite = SensorSuite("rvas", default_config(), seed=0)
        est_rows = {m: [] for m in ests}
        truth = []
        with World("rvas", terrain, seed=0, kernel=kernel) as w:
            out["kernel"] = w.kernel
            for k in range(int(round(seconds / w.control_dt))):
                t = k * w.control_dt
                u = weave_command(t)
                for tr in w.step_sampled(u, 2):
                    r = suite.sample(tr, u)
                    for m, e in ests.items():
                        o = e.update(r)
                        est_rows[m].append((o.cornering_stiffness, o.lateral_force, o.slip_angle.sum()))
                    truth.append((tr.time, tr.lateral_force, tr.slip_angle.sum()))
                if not w.on_terrain():
                    break
        late = np.array([t for t, _, _ in truth]) > min(5.0, 0.5 * seconds)  # after 5 s (half a short run)
        fy = np.array([f for _, f, _ in truth])[late]
        sa = np.array([a for _, _, a in truth])[late]
        res = {}
        for m, rows in est_rows.items():
            c = np.array([c for c, _, _ in rows])[late]
            efy = np.array([f for _, f, _ in rows])[late]
            esa = np.array([a for _, _, a in rows])[late]
            res[m] = {"c_alpha_mean_abs_error": float(np.mean(np.abs(c / c_tire - 1))),
                      "c_alpha_end": float(c[-1]),
                      "lateral_force_rmse_over_rms": float(np.sqrt(np.mean((efy - fy) ** 2) / np.mean(fy**2))),
                      "slip_angle_sum_noise_over_signal": float(np.std(esa - sa) / np.std(sa))}
        res["lateral_force_rms_n"] = float(np.sqrt(np.mean(fy**2)))
        res["slip_angle_sum_std"] = float(np.std(sa))
        out[terrain] = res
    return out


def suite_env(repeats: int = 3, substeps: int = 0, kernel: str = "auto", steps: int = 500) -> dict:
    """Environment steps per second at default settings (``RVAS-v0``, estimator in the loop), the
    real-time factor, and in the same run the bare physics floor of those steps' substeps."""
    import gymnasium as gym

    import rvas_gym  # noqa: F401

    env = gym.make("RVAS-v0", kernel=kernel)
    try:
        u = env.unwrapped
        env.reset(seed=0)
        action = np.full(6, 0.3, np.float32)
        for _ in range(50):
            env.step(action)
        world = u.world
        c = world.client
        rates, floors, phys = [], [], []
        for _ in range(repeats):
            saved = c.saveState()
            calls = _record(world, steps * world.n_substeps)
            c.restoreState(saved)
            floors.append(_replay(calls) / steps)
            c.restoreState(saved)
            phys.append(_world_substeps(world, steps * world.n_substeps) / steps)
            c.restoreState(saved)
            t0 = time.perf_counter()
            for _ in range(steps):
                _, _, term, trunc, _ = env.step(action)
                if term or trunc:
                    env.reset(seed=1)
            rates.append((time.perf_counter() - t0) / steps)
        step_s, floor_s, phys_s = float(np.median(rates)), float(np.median(floors)), float(np.median(phys))
        return {
            "env": "RVAS-v0", "kernel": world.kernel, "obs_mode": u.obs_mode, "control_dt": u.dt,
            "substeps_per_step": world.n_substeps,
            "steps_per_s": 1.0 / step_s,
            "real_time_factor": u.dt / step_s,
            "physics_only_steps_per_s": 1.0 / phys_s,
            "physics_floor_steps_per_s": 1.0 / floor_s,
            "physics_share_of_step": phys_s / step_s,
            "ratio_to_floor": floor_s / step_s,
        }
    finally:
        env.close()


def suite_oracle(repeats: int = 1, substeps: int = 0, kernel: str = "auto", steps: int = 50) -> dict:
    """The oracle's cost (:class:`~rvas_gym.controllers.oracle.SamplingMPCOracle` at its defaults)
    on one short ``RVAS-Climb-v0`` episode against the heuristic's on the same episode, and the
    new tasks' env steps (``RVAS-Climb-v0``, ``RVAS-SoftSoil-v0``) against ``RVAS-v0``'s in the same
    run (a new task must run no slower per step):
    seconds per control step of each, and their ratios."""
    import gymnasium as gym

    import rvas_gym  # noqa: F401
    from rvas_gym.controllers import make_controller

    def per_step(env_id: str, name: str | None) -> tuple[float, object]:
        env = gym.make(env_id, kernel=kernel)
        try:
            ctrl = make_controller(name, env) if name else None
            obs, info = env.reset(seed=10_001)
            action = np.full(6, 0.3)
            t0 = time.perf_counter()
            for _ in range(steps):
                obs, _, term, trunc, info = env.step(ctrl.act(obs, info) if ctrl else action)
                if term or trunc:
                    obs, info = env.reset(seed=10_002)
            dt = (time.perf_counter() - t0) / steps
            if hasattr(ctrl, "close"):
                ctrl.close()
            return dt, ctrl
        finally:
            env.close()

    out: dict = {"steps": steps}
    oracle_s, oracle = per_step("RVAS-Climb-v0", "oracle")
    heur_s, _ = per_step("RVAS-Climb-v0", "friction_circle")
    climb_s = min(per_step("RVAS-Climb-v0", None)[0] for _ in range(max(repeats, 1)))
    soil_s = min(per_step("RVAS-SoftSoil-v0", None)[0] for _ in range(max(repeats, 1)))
    base_s = min(per_step("RVAS-v0", None)[0] for _ in range(max(repeats, 1)))
    out.update({
        "oracle_s_per_step": oracle_s, "heuristic_s_per_step": heur_s, "oracle_over_heuristic": oracle_s / heur_s,
        "oracle_vehicle_steps_per_step": oracle.rollout_steps / steps,
        "oracle_s_per_750_step_episode": 750 * oracle_s,
        "climb_env_s_per_step": climb_s, "rvas_v0_env_s_per_step": base_s, "climb_over_rvas_v0": climb_s / base_s,
        "soft_soil_env_s_per_step": soil_s, "soft_soil_over_rvas_v0": soil_s / base_s,
    })
    return out


def suite_soak(seconds: float = 600.0, kernel: str = "auto", **_) -> dict:
    """Every registered id, both vehicles, zero / constant / random commands, ``seconds`` of
    simulated time each (:func:`rvas_gym.experiments.soak.soak`), on ``kernel``."""
    from rvas_gym.experiments import soak as soak_mod
    from rvas_gym import ENV_IDS

    rows = {"kernel": select_kernel(kernel)[1]}
    for env_id in ENV_IDS:
        for vehicle in ("rvas", "prototype"):
            for command in soak_mod.COMMANDS:
                t0 = time.perf_counter()
                r = soak_mod.soak(env_id, vehicle, command, seconds=seconds, kernel=kernel)
                r["wall_s"] = time.perf_counter() - t0
                rows[f"{env_id}/{vehicle}/{command}"] = {k: v for k, v in r.items() if k not in ("env", "vehicle", "command", "kernel")}
                print(f"  {env_id:20s} {vehicle:9s} {command:8s} non-finite {r['non_finite']:3d}  "
                      f"energy gain {r['worst_energy_gain_j']:9.3g} J  deflection {r['worst_tire_deflection_r']:.3f} R  "
                      f"RSS {r['rss_start_mb']:.0f} -> {r['rss_end_mb']:.0f} MB", flush=True)
    return rows


def suite_vector(repeats: int = 3, substeps: int = 0, kernel: str = "auto", steps: int = 100,
                 sizes: tuple[int, ...] = (1, 4, 16)) -> dict:
    """The vector env's time per environment step at N vehicles, against the bare PyBullet floor of
    the same steps (their recorded hot-loop calls replayed back to back), and the single env's, in
    one run, both with ``info_level="minimal"`` (what training uses). ``time_per_floor`` is what the
    training-grade goal bounds (1.3 at N = 16). Each repeat records a stretch of steps, replays its
    calls for the floor, restores the vehicles to the stretch's start and times the same stretch
    again (a replay moves the vehicles on, open loop, into states the timed run should not
    inherit)."""
    import gymnasium as gym

    import rvas_gym  # noqa: F401
    from rvas_gym.envs.vector import RVASVectorEnv

    out: dict = {}
    # the single env, measured the same way
    env = gym.make("RVAS-v0", kernel=kernel)
    try:
        env.reset(seed=0)
        a = np.full(6, 0.3, np.float32)
        def run(n):
            for _ in range(n):
                _, _, term, trunc, _ = env.step(a)
                if term or trunc:
                    env.reset()

        run(20)
        times, floors = [], []
        world = env.unwrapped.world
        for _ in range(repeats):
            snap, est = world.snapshot(), copy.deepcopy(env.unwrapped.estimator)
            with _recording([world]) as rec:
                run(steps)
            floors.append(_replay(rec.calls) / steps)
            # the replay moved the vehicle on: time the same stretch again, from the same state of the
            # vehicle and of its estimator (one that had seen the future would reject the ground speed)
            world.restore(snap)
            env.unwrapped.estimator = est
            del rec  # its recorded arguments would slow the collector's passes in the timed run
            gc.collect()
            t0 = time.perf_counter()
            run(steps)
            times.append((time.perf_counter() - t0) / steps)
        t, f = float(np.median(times)), float(np.median(floors))
        out["single"] = {"kernel": env.unwrapped.world.kernel, "ms_per_env_step": t * 1e3,
                         "floor_ms_per_env_step": f * 1e3, "time_per_floor": t / f, "env_steps_per_s": 1.0 / t}
    finally:
        env.close()
    for n in sizes:
        venv = RVASVectorEnv(num_envs=n, kernel=kernel, info_level="minimal")
        try:
            venv.reset(seed=0)
            a = np.full((n, 6), 0.3, np.float32)
            for _ in range(20):
                venv.step(a)
            times, floors = [], []
            for _ in range(repeats):
                snaps, est = [w.snapshot() for w in venv.worlds], copy.deepcopy(venv._batch)
                with _recording(venv.worlds + [venv._settler_env.world]) as rec:  # resets settle there
                    for _ in range(steps):
                        venv.step(a)
                floors.append(_replay(rec.calls) / (steps * n))
                for w, snap in zip(venv.worlds, snaps):
                    w.restore(snap)
                venv._batch = est  # the estimator as it was at the stretch's start, too
                del rec
                gc.collect()
                t0 = time.perf_counter()
                for _ in range(steps):
                    venv.step(a)
                times.append((time.perf_counter() - t0) / (steps * n))
            t, f = float(np.median(times)), float(np.median(floors))
            out[f"N={n}"] = {"ms_per_env_step": t * 1e3, "floor_ms_per_env_step": f * 1e3, "time_per_floor": t / f,
                             "env_steps_per_s": 1.0 / t}
        finally:
            venv.close()
    return out


def suite_resets(repeats: int = 1, substeps: int = 0, kernel: str = "auto", resets: int = 1000,
                 early: int = 50) -> dict:
    """Reset cost and memory: per id, the mean reset time against an episode's wall time (its
    steps at the measured step time); for RVAS-Traction-v0 (three terrain kinds drawn per episode)
    the resident memory after ``early`` and after ``resets`` resets."""
    import gymnasium as gym

    import rvas_gym  # noqa: F401
    from rvas_gym import ENV_IDS

    def rss_mb() -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 / 2**20

    out: dict = {}
    for env_id, (_, max_steps) in ENV_IDS.items():
        env = gym.make(env_id, kernel=kernel)
        try:
            env.reset(seed=0)
            t0 = time.perf_counter()
            for k in range(10):
                env.reset(seed=1 + k)
            reset_s = (time.perf_counter() - t0) / 10
            a = np.full(6, 0.3, np.float32)
            t0 = time.perf_counter()
            for _ in range(200):
                _, _, term, trunc, _ = env.step(a)
                if term or trunc:
                    env.reset()
            step_s = (time.perf_counter() - t0) / 200
            episode_s = max_steps * step_s
            out[env_id] = {"reset_s": reset_s, "episode_s": episode_s, "reset_share": reset_s / (reset_s + episode_s)}
        finally:
            env.close()
    env = gym.make("RVAS-Traction-v0", kernel=kernel)
    try:
        for k in range(early):
            env.reset(seed=k)
        after_early = rss_mb()
        kinds: dict[str, int] = {}
        for k in range(early, resets):
            env.reset(seed=k)
            kind = env.unwrapped.world.terrain.spec.kind
            kinds[kind] = kinds.get(kind, 0) + 1
        out["memory"] = {"resets": resets, "rss_after_early_mb": after_early, "rss_after_all_mb": rss_mb(),
                         "growth_mb": rss_mb() - after_early, "kinds": kinds}
    finally:
        env.close()
    return out


def suite_reliability(repeats: int = 1, substeps: int = 0, kernel: str = "auto", episodes: int = 1000,
                      steps: int = 100) -> dict:
    """:func:`rvas_gym.experiments.soak.reliability`: ``episodes`` random-action episodes of ``steps`` steps over
    every terrain kind and both vehicles, single and vector, with the counts of bad ones."""
    from rvas_gym.experiments.soak import reliability

    t0 = time.perf_counter()
    res = reliability(episodes=episodes, steps=steps)
    res["wall_s"] = time.perf_counter() - t0
    res["examples"] = [" ".join(map(str, e)) for e in res["examples"]]
    return res


def _rate_run(physics_hz: float, seconds: float, seed: int, nudge: float = 0.0, kernel: str = "auto"):
    """A 10 s drive on rough terrain at ``physics_hz`` (50 Hz control): a torque ramp with a weave,
    the same at every rate; returns per control step the position, slip ratios and F_z."""
    spec = TerrainSpec("rough", size=(120.0, 30.0), resolution=0.2)
    with World("rvas", spec, seed=seed, physics_dt=1.0 / physics_hz, control_dt=0.02, kernel=kernel) as w:
        if nudge:
            c = w.client
            pos, orn = c.getBasePositionAndOrientation(w.body)
            c.resetBasePositionAndOrientation(w.body, [pos[0] + nudge, pos[1], pos[2]], orn)
        rows = []
        for k in range(int(round(seconds / 0.02))):
            t = 0.02 * k
            base = min(0.6, 0.2 * t)
            weave = 0.25 * math.sin(0.8 * t)
            tr = w.step([base - weave, base + weave] * 3)
            rows.append((tr.position.copy(), tr.slip_ratio.copy(), tr.vertical_force.copy()))
    return [np.array(x) for x in zip(*rows)]


def suite_rates(repeats: int = 1, substeps: int = 0, kernel: str = "auto", seconds: float = 10.0,
                rates: tuple[float, ...] = (200.0, 250.0, 500.0, 1000.0), reference: float = 2000.0,
                seed: int = 3) -> dict:
    """How the physics rate trades accuracy for speed: the same 10 s drive on rough terrain at each
    rate against a ``reference`` rate, as position error (final and worst), slip-ratio and F_z RMSE,
    and wall time. The yardstick is the drive's own sensitivity: the reference run again with the
    chassis nudged 1 um at the start (on rough ground trajectories diverge from any difference)."""
    ref_t = time.perf_counter()
    ref = _rate_run(reference, seconds, seed, kernel=kernel)
    ref_wall = time.perf_counter() - ref_t
    load = RVAS.mean_static_load

    def compare(run):
        pos, slip, fz = run
        d = np.linalg.norm(pos - ref[0], axis=1)
        return {"position_error_final_m": float(d[-1]), "position_error_max_m": float(d.max()),
                "slip_rmse": float(np.sqrt(np.mean((slip - ref[1]) ** 2))),
                "fz_rmse_of_static_load": float(np.sqrt(np.mean((fz - ref[2]) ** 2)) / load)}

    out = {"reference_hz": reference, "reference_wall_s": ref_wall,
           "distance_m": float(np.linalg.norm(ref[0][-1] - ref[0][0])),
           "sensitivity (1 um nudge)": compare(_rate_run(reference, seconds, seed, nudge=1e-6, kernel=kernel))}
    for hz in rates:
        t0 = time.perf_counter()
        run = _rate_run(hz, seconds, seed, kernel=kernel)
        out[f"{hz:g} Hz"] = {**compare(run), "wall_s": time.perf_counter() - t0}
    return out


def suite_train(repeats: int = 1, substeps: int = 0, kernel: str = "auto", timesteps: int = 16384,
                num_envs: int | None = None, num_processes: int = 2, env_id: str = "RVAS-v0",
                env_kwargs: dict | None = None) -> dict:
    """SB3 PPO as ``rvas-train`` runs it (the hyperparameters of ``rvas_gym/agents/hyperparams/ppo.yml``,
    ``VecNormalize``, ``num_processes`` worker processes of the vector env, one torch thread in
    this process): environment steps per second including the policy updates, and the shares of
    the wall time spent collecting rollouts and updating. ``env_kwargs`` go to every
    sub-environment (``{"action_mode": "residual"}``, ``{"physics_hz": 200}``)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from rvas_gym.experiments import training
    from rvas_gym.envs import make_sb3_vec_env

    hp = training.load_hyperparams("ppo", env_id)
    if num_envs is not None:
        hp["n_envs"] = num_envs
    n_envs, _, norm, policy_kwargs, algo_kwargs, _ = training._split(hp, num_processes)
    torch.set_num_threads(max(1, (os.cpu_count() or 1) - num_processes))

    class Split(BaseCallback):
        def __init__(self):
            super().__init__()
            self.rollout_s, self.t = 0.0, None

        def _on_rollout_start(self) -> None:
            self.t = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.rollout_s += time.perf_counter() - self.t

        def _on_step(self) -> bool:
            return True

    venv = VecMonitor(make_sb3_vec_env(env_id, num_envs=n_envs, num_processes=num_processes, kernel=kernel,
                                       **(env_kwargs or {})))
    if norm is not None:
        venv = VecNormalize(venv, gamma=float(algo_kwargs.get("gamma", 0.99)), **norm)
    try:
        policy = algo_kwargs.pop("policy")
        model = PPO(policy, venv, device="cpu", verbose=0, policy_kwargs=policy_kwargs or None, **algo_kwargs)
        model.learn(model.n_steps * n_envs)  # warm-up: one rollout and update
        split = Split()
        t0 = time.perf_counter()
        model.learn(timesteps, reset_num_timesteps=False, callback=split)
        wall = time.perf_counter() - t0
    finally:
        venv.close()
    return {"algo": "PPO", "env_id": env_id, "env_kwargs": dict(env_kwargs or {}), "num_envs": n_envs, "num_processes": num_processes,
            "n_steps": model.n_steps, "batch_size": model.batch_size, "n_epochs": model.n_epochs,
            "timesteps": timesteps, "env_steps_per_s_with_updates": timesteps / wall, "wall_s": wall,
            "rollout_share": split.rollout_s / wall, "env_steps_per_s_rollouts_only": timesteps / split.rollout_s}


def _empty_scene_frame_s(renderer: str, width: int, height: int, frames: int) -> float | None:
    """Seconds per frame of PyBullet's renderer drawing nothing (a fresh client, no body): the floor
    every frame pays before the scene costs anything (the EGL plugin's fixed cost, the readback)."""
    from pybullet_utils import bullet_client

    c = bullet_client.BulletClient(connection_mode=pb.DIRECT)
    try:
        if renderer == "egl" and sim_client.load_egl_plugin(c) < 0:
            return None
        which = pb.ER_BULLET_HARDWARE_OPENGL if renderer == "egl" else pb.ER_TINY_RENDERER
        view = c.computeViewMatrixFromYawPitchRoll([0, 0, 0], 4.0, 35.0, -25.0, 0.0, 2)
        proj = c.computeProjectionMatrixFOV(50.0, width / height, 0.04, 400.0)
        times = []
        for _ in range(frames + 2):
            t0 = time.perf_counter()
            c.getCameraImage(width, height, view, proj, renderer=which, shadow=1, flags=pb.ER_NO_SEGMENTATION_MASK)
            times.append(time.perf_counter() - t0)
        return float(np.median(times[2:]))
    finally:
        c.disconnect()


def suite_render(repeats: int = 1, substeps: int = 0, kernel: str = "auto", frames: int = 40,
                 size: tuple[int, int] = (480, 360)) -> dict:
    """Milliseconds per ``rgb_array`` frame at the environments' default ``render_size``, for each
    headless renderer that loads here (EGL, the TinyRenderer): the vehicle driving on rough
    terrain, a control step between frames, camera and coarse ground as ``RVASEnv.render`` draws
    them. Beside each, in the same run, the renderer's floor (an empty scene at the same size) and
    ``ratio_to_floor`` (floor over frame: 1 would mean the scene costs nothing)."""
    width, height = size
    terrain = TerrainSpec("rough", size=(200.0, 40.0), resolution=0.2, params={"amplitude": 0.05})
    out: dict = {"size": f"{width}x{height}"}
    for renderer in ("egl", "tiny"):
        floor = _empty_scene_frame_s(renderer, width, height, frames)
        if floor is None:
            out[renderer] = "not available here (the EGL plugin did not load)"
            continue
        with World("rvas", terrain, seed=0, renderer=renderer, kernel=kernel) as w:
            for _ in range(3):
                w.step([20.0] * 6)
                w.render(width, height)
            times = []
            for _ in range(frames):
                w.step([20.0] * 6)
                t0 = time.perf_counter()
                w.render(width, height)
                times.append(time.perf_counter() - t0)
        frame = float(np.median(times))
        out[renderer] = {"frame_ms": 1e3 * frame, "empty_scene_ms": 1e3 * floor, "ratio_to_floor": floor / frame,
                         "frames_per_s": 1.0 / frame}
    return out


SUITES = {"physics": suite_physics, "estimator": suite_estimator, "faults": suite_faults, "cornering": suite_cornering, "env": suite_env, "soak": suite_soak,
          "oracle": suite_oracle,
          "vector": suite_vector, "resets": suite_resets, "reliability": suite_reliability, "rates": suite_rates,
          "train": suite_train, "render": suite_render}


def _print(res: dict, indent: str) -> None:
    for k, v in res.items():
        if isinstance(v, dict):
            print(f"{indent}{k}:")
            _print(v, indent + "  ")
        else:
            print(f"{indent}{k:32s} {v:.4g}" if isinstance(v, float) else f"{indent}{k:32s} {v}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(
        "rvas-gym benchmark suites: physics (substep rate against the bare PyBullet floor), estimator "
        "(accuracy against ground truth), faults (the body velocity under ground-speed faults, and the closed-loop "
        "fault table), oracle (the sampling-MPC oracle's cost per step of RVAS-Climb-v0 against the heuristic's, "
        "and that task's env steps against RVAS-v0's), cornering (part 6 in turns), env (RVAS-v0 steps per second), render (ms per rgb_array frame against the renderer's empty-scene floor), vector (the vector env against its "
        "floor at N = 1, 4, 16), resets (reset share of an episode, memory over 1,000 resets) and soak (long "
        "runs), reliability (1,000 random episodes), rates (physics rate against accuracy), train (SB3 PPO "
        "steps per second on the vector env); the last five are not in the default run. Timings are medians on a shared machine: compare ratios within one run."))
    ap.add_argument("--suite", choices=sorted(SUITES), action="append", help="suite to run (repeatable; default all)")
    ap.add_argument("--json", type=Path, help="write results to this JSON file")
    ap.add_argument("--repeats", type=int, default=5, help="timed repetitions (median reported)")
    ap.add_argument("--substeps", type=int, default=2000, help="physics substeps per repetition")
    ap.add_argument("--soak-seconds", type=float, default=600.0, help="simulated seconds per soak run")
    ap.add_argument("--kernel", choices=["auto", "c", "python"], default="auto",
                    help="substep kernel of every suite (default: C when built); each reports the one that ran")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.substeps < 10:
        ap.error("--repeats must be >= 1 and --substeps >= 10")
    suites = args.suite or sorted(set(SUITES) - {"soak", "resets", "reliability", "rates", "train"})
    results = {}
    for name in suites:
        print(f"== {name}", flush=True)
        if name == "soak":
            res = suite_soak(seconds=args.soak_seconds, kernel=args.kernel)
        else:
            res = SUITES[name](repeats=args.repeats, substeps=args.substeps, kernel=args.kernel)
        results[name] = res
        _print(res, "  ")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
