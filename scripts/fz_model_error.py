"""The vertical-force model's own error on rough ground (eq. 19 with every input true), and how much
of it the unseen contact normal explains.

    python scripts/fz_model_error.py [terrain] [seed]

Drives the RVAS 8 s on ``terrain`` (default ``rough``) at a 35% command, samples the truth at
500 Hz, evaluates eq. 19 (``rvas_gym.estimation.forces.vertical_force_arm``) on the true arm angle,
rate and acceleration, F_x and specific force, and compares it with the true F_z; then corrects the
arm's moment balance for the ground's local slope under each wheel (along the heading, from the
terrain's heights, relative to the body's pitch), which tilts the tire's normal and tangential
forces against the body frame and which no sensor of the vehicle measures. Prints the RMSE of both.
"""

import sys

import numpy as np
import pybullet as pb
from scipy.spatial.transform import Rotation

from rvas_gym.estimation.forces import _arm_terms, vertical_force_arm
from rvas_gym.sim.world import World
from rvas_gym.vehicle import RVAS as P


def main(terrain: str = "rough", seed: int = 3) -> None:
    rows = []
    with World("rvas", terrain, seed=seed, physics_dt=1 / 500, control_dt=1 / 50) as w:
        t = w.terrain

        def height(x, y):
            i, j = (x - t.x0) / t.resolution, (y - t.y0) / t.resolution
            i0, j0 = int(i), int(j)
            fi, fj = i - i0, j - j0
            h = t.heights
            return (h[j0, i0] * (1 - fi) * (1 - fj) + h[j0, i0 + 1] * fi * (1 - fj) + h[j0 + 1, i0] * (1 - fi) * fj
                    + h[j0 + 1, i0 + 1] * fi * fj)

        for _ in range(400):
            for tr in w.step_sampled(np.full(6, 0.35), 10):
                states = pb.getLinkStates(w.body, w.wheel_joints, physicsClientId=w._cid)
                rot = Rotation.from_quat(tr.orientation)
                hd = rot.apply([1.0, 0.0, 0.0])
                hd[2] = 0.0
                hd /= np.linalg.norm(hd)
                d = 0.5 * P.R
                slope = [np.arctan2(height(x + d * hd[0], y + d * hd[1]) - height(x - d * hd[0], y - d * hd[1]), 2 * d)
                         for (x, y, _), *_ in states]
                rows.append((tr, np.array(slope), rot))
    dt = 1 / 500
    plain, corrected = [], []
    for k in range(1, len(rows) - 1):
        tr, slope, rot = rows[k]
        if tr.time < 2.0:
            continue
        th_dd = (rows[k + 1][0].arm_rate - rows[k - 1][0].arm_rate) / (2 * dt)
        f = tr.acceleration + rot.inv().apply([0.0, 0.0, 9.81])
        plain.append(vertical_force_arm(P, tr.arm_angle, tr.arm_rate, th_dd, tr.longitudinal_force, f) - tr.vertical_force)
        # the arm's balance lever * F_vertical + lever_v * F_horizontal = N, with the tire's forces
        # rotated by the ground's slope b relative to the body
        _, lever, lever_v, _ = _arm_terms(P, tr.arm_angle)
        n = vertical_force_arm(P, tr.arm_angle, tr.arm_rate, th_dd, np.zeros(6), f) * lever
        b = slope + tr.rpy[1]
        fz = (n - tr.longitudinal_force * (lever * np.sin(b) + lever_v * np.cos(b))) / (lever * np.cos(b) - lever_v * np.sin(b))
        corrected.append(fz - tr.vertical_force)
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))
    print(f"{terrain}, seed {seed}: eq. 19 with every input true: RMSE {rms(plain):.0f} N; "
          f"with the true ground slope under each wheel: {rms(corrected):.0f} N "
          f"(static load {P.static_wheel_loads().mean():.0f} N)")


if __name__ == "__main__":
    main(*(sys.argv[1:2] or ["rough"]), *[int(s) for s in sys.argv[2:3]])
