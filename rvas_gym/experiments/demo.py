"""Headless demo drive: ``python -m rvas_gym.experiments.demo`` (what ``make demo`` runs).

Drives the vehicle over seeded terrain with a simple speed controller (a PI loop on the true body
speed giving equal torques to all six wheels, plus a gentle weave from a left-right torque
difference), then prints the distance covered, the speed held, the slip per wheel, the tire loads
and the real-time factor of the simulation.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from rvas_gym.sim.world import World
from rvas_gym.vehicle import WHEEL_NAMES


def drive(vehicle: str = "rvas", terrain: str = "rough", seconds: float = 20.0, speed: float = 3.0,
          seed: int = 0, progress: bool = True) -> dict:
    """Run the demo drive and return its summary (also printed by :func:`main`)."""
    if not (seconds > 0 and speed > 0):
        raise ValueError("seconds and speed must be positive")
    world = World(vehicle, terrain, seed=seed)
    try:
        start = world.truth()
        n = int(round(seconds / world.control_dt))
        kp, ki = 0.4, 0.2
        integral = 0.0
        slips, loads, speeds = [], [], []
        bar = _progress(n, progress)
        t0 = time.perf_counter()
        tr = start
        for k in range(n):
            err = speed - tr.velocity[0]
            integral = float(np.clip(integral + err * world.control_dt, -2.0, 2.0))
            u = kp * err + ki * integral
            weave = 0.15 * np.sin(2 * np.pi * k * world.control_dt / 8.0)
            cmd = np.clip(np.array([u - weave, u + weave] * 3), -1.0, 1.0)
            tr = world.step(cmd)
            slips.append(tr.slip_ratio)
            loads.append(tr.vertical_force)
            speeds.append(tr.velocity[0])
            bar(k)
        wall = time.perf_counter() - t0
        bar(None)
        slips, loads = np.array(slips), np.array(loads)
        return {
            "vehicle": world.params.name,
            "terrain": world.terrain.spec.kind,
            "seed": seed,
            "sim_seconds": n * world.control_dt,
            "distance_m": float(np.linalg.norm(tr.position[:2] - start.position[:2])),
            "mean_speed_m_s": float(np.mean(speeds)),
            "mean_abs_slip": np.abs(slips).mean(axis=0),
            "max_abs_slip": np.abs(slips).max(axis=0),
            "mean_fz_n": loads.mean(axis=0),
            "max_fz_n": loads.max(axis=0),
            "real_time_factor": n * world.control_dt / wall,
            "substeps_per_s": n * world.n_substeps / wall,
        }
    finally:
        world.close()


def _progress(total: int, enabled: bool):
    if not enabled or not sys.stderr.isatty():
        return lambda k: None
    try:
        from tqdm import tqdm
    except ImportError:
        return lambda k: None
    bar = tqdm(total=total, unit="step", desc="driving", leave=False)

    def update(k):
        if k is None:
            bar.close()
        else:
            bar.update(1)

    return update


def format_summary(s: dict) -> str:
    lines = [
        f"rvas-gym demo: {s['vehicle']} on '{s['terrain']}' terrain (seed {s['seed']}), "
        f"{s['sim_seconds']:.0f} s simulated",
        f"  distance covered      {s['distance_m']:8.2f} m",
        f"  mean forward speed    {s['mean_speed_m_s']:8.2f} m/s",
        f"  real-time factor      {s['real_time_factor']:8.1f} x   ({s['substeps_per_s']:,.0f} physics substeps/s)",
        "",
        "  wheel   mean|slip|  max|slip|   mean Fz [N]   max Fz [N]",
    ]
    for i, w in enumerate(WHEEL_NAMES):
        lines.append(
            f"  {w:5s}   {s['mean_abs_slip'][i]:9.4f}  {s['max_abs_slip'][i]:9.4f}   "
            f"{s['mean_fz_n'][i]:11.0f}  {s['max_fz_n'][i]:11.0f}"
        )
    lines.append(f"  mean slip ratio over all wheels: {np.mean(s['mean_abs_slip']):.4f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Headless demo drive of the RVAS simulator.")
    ap.add_argument("--vehicle", default="rvas", choices=["rvas", "prototype"])
    ap.add_argument("--terrain", default="rough", help="flat, rough, offroad, split_mu, slope or steps")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--speed", type=float, default=3.0, help="target speed, m/s")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        summary = drive(args.vehicle, args.terrain, args.seconds, args.speed, args.seed)
    except ValueError as e:
        ap.error(str(e))
    print(format_summary(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
