"""URDF of the RVAS built from :class:`~rvas_gym.vehicle.VehicleParams`.

Structure (link names in brackets)::

    chassis (base: sprung mass m_s, inertia I_x, I_y, I_z; collision box)
      arm_<W>   revolute about body +y at the pivot (l_i, +-t_w, 0); zero joint angle = static arm
                angle, so theta = theta_static + q; mass m_arm at mid-length; collision capsule
        wheel_<W>  continuous about +y at the arm's end; mass m_w, inertia (I_w_x, J_w, I_w_z);
                   visual cylinder only: wheel-ground contact is the ray-cast tire model

for W in FL, FR, ML, MR, RL, RR. Body and arm links keep Bullet's native contact with the terrain
(bottoming out, roll-over). Inertias are given in body-aligned axes at the static stance.

``python -m rvas_gym.sim.urdf`` regenerates the committed files under ``assets/``.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from pathlib import Path

from rvas_gym.vehicle import PRESETS, WHEEL_NAMES, VehicleParams

ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"


def _f(x: float) -> str:
    return f"{x:.9g}"


def _inertial(mass: float, ixx: float, iyy: float, izz: float, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> str:
    return (
        f'    <inertial>\n'
        f'      <origin xyz="{" ".join(map(_f, xyz))}" rpy="{" ".join(map(_f, rpy))}"/>\n'
        f'      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>\n'
        f'    </inertial>\n'
    )


def build_urdf(params: VehicleParams) -> str:
    """The URDF text for a vehicle."""
    p = params
    lx, ly, lz = p.body_size
    body_colour = "0.85 0.55 0.1 1"
    arm_colour = "0.3 0.3 0.3 1"
    tire_colour = "0.08 0.08 0.08 1"
    hub_colour = "0.7 0.7 0.75 1"
    arm_radius = 0.12 * p.l_arm
    parts = [f'<?xml version="1.0"?>\n<robot name="{p.name}">\n']
    parts.append(
        '  <material name="body"><color rgba="' + body_colour + '"/></material>\n'
        '  <material name="arm"><color rgba="' + arm_colour + '"/></material>\n'
        '  <material name="tire"><color rgba="' + tire_colour + '"/></material>\n'
        '  <material name="hub"><color rgba="' + hub_colour + '"/></material>\n'
    )
    parts.append('  <link name="chassis">\n')
    parts.append(_inertial(p.m_s, p.I_x, p.I_y, p.I_z))
    box = f'<box size="{_f(lx)} {_f(ly)} {_f(lz)}"/>'
    parts.append(
        f'    <visual><origin xyz="0 0 0"/><geometry>{box}</geometry><material name="body"/></visual>\n'
        # a darker nose so the heading is visible in a rendered frame
        f'    <visual><origin xyz="{_f(0.45 * lx)} 0 {_f(0.3 * lz)}"/>'
        f'<geometry><box size="{_f(0.1 * lx)} {_f(0.8 * ly)} {_f(0.4 * lz)}"/></geometry>'
        f'<material name="arm"/></visual>\n'
        f'    <collision><origin xyz="0 0 0"/><geometry>{box}</geometry></collision>\n'
    )
    parts.append('  </link>\n')
    pivots = p.pivot_positions
    thetas = p.theta_static
    for i, w in enumerate(WHEEL_NAMES):
        th = float(thetas[i])
        px, py, pz = (float(v) for v in pivots[i])
        # arm frame: rotated by theta_static about +y, arm along its local +x
        parts.append(f'  <link name="arm_{w}">\n')
        parts.append(
            _inertial(p.m_arm, p.I_arm_x, p.I_arm_y, p.I_arm_z, xyz=(0.5 * p.l_arm, 0.0, 0.0), rpy=(0.0, -th, 0.0))
        )
        # capsule/cylinder axis is local z; rotate it onto the arm's x axis
        seg = f'<origin xyz="{_f(0.5 * p.l_arm)} 0 0" rpy="0 {_f(math.pi / 2)} 0"/>'
        parts.append(
            f'    <visual>{seg}<geometry><cylinder radius="{_f(arm_radius)}" length="{_f(p.l_arm)}"/></geometry>'
            f'<material name="arm"/></visual>\n'
            f'    <collision>{seg}<geometry><cylinder radius="{_f(arm_radius)}" length="{_f(0.75 * p.l_arm)}"/>'
            f'</geometry></collision>\n'
        )
        parts.append('  </link>\n')
        parts.append(
            f'  <joint name="arm_joint_{w}" type="revolute">\n'
            f'    <parent link="chassis"/><child link="arm_{w}"/>\n'
            f'    <origin xyz="{_f(px)} {_f(py)} {_f(pz)}" rpy="0 {_f(th)} 0"/>\n'
            f'    <axis xyz="0 1 0"/>\n'
            f'    <limit lower="{_f(-0.9)}" upper="{_f(0.9)}" effort="0" velocity="100"/>\n'
            f'  </joint>\n'
        )
        # wheel frame body-aligned at the static stance
        parts.append(f'  <link name="wheel_{w}">\n')
        parts.append(_inertial(p.m_w, p.I_w_x, p.J_w, p.I_w_z))
        cyl = f'<origin xyz="0 0 0" rpy="{_f(math.pi / 2)} 0 0"/>'
        parts.append(
            f'    <visual>{cyl}<geometry><cylinder radius="{_f(p.R)}" length="{_f(p.wheel_width)}"/></geometry>'
            f'<material name="tire"/></visual>\n'
            # a hub spoke so the wheel's spin is visible
            f'    <visual><origin xyz="0 0 0"/><geometry><box size="{_f(1.6 * p.R)} {_f(1.05 * p.wheel_width)} '
            f'{_f(0.15 * p.R)}"/></geometry><material name="hub"/></visual>\n'
        )
        parts.append('  </link>\n')
        parts.append(
            f'  <joint name="wheel_joint_{w}" type="continuous">\n'
            f'    <parent link="arm_{w}"/><child link="wheel_{w}"/>\n'
            f'    <origin xyz="{_f(p.l_arm)} 0 0" rpy="0 {_f(-th)} 0"/>\n'
            f'    <axis xyz="0 1 0"/>\n'
            f'  </joint>\n'
        )
    parts.append('</robot>\n')
    return "".join(parts)


def urdf_path(params: VehicleParams) -> str:
    """Path of a URDF file for ``params``, written once per distinct parameter set to a cache dir."""
    text = build_urdf(params)
    digest = hashlib.sha1(text.encode()).hexdigest()[:16]
    cache = Path(os.environ.get("RVAS_GYM_CACHE", Path(tempfile.gettempdir()) / "rvas_gym_urdf"))
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"{params.name}-{digest}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return str(path)


def write_assets(directory: Path = ASSETS_DIR) -> list[Path]:
    """Write the URDF of every preset to ``directory`` (the committed ``assets/`` by default)."""
    directory.mkdir(parents=True, exist_ok=True)
    out = []
    for name, params in PRESETS.items():
        path = directory / f"{name}.urdf"
        path.write_text(build_urdf(params))
        out.append(path)
    return out


if __name__ == "__main__":
    for written in write_assets():
        print(written)
