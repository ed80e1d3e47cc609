"""The generated URDF: committed assets are current, and PyBullet loads the Table 1 values."""

import numpy as np
import pytest

from rvas_gym.sim.urdf import ASSETS_DIR, build_urdf
from rvas_gym.sim.world import World
from rvas_gym.vehicle import GRAVITY, PRESETS, WHEEL_NAMES
from conftest import SMALL_FLAT


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_committed_assets_are_up_to_date(name):
    path = ASSETS_DIR / f"{name}.urdf"
    assert path.read_text() == build_urdf(PRESETS[name]), "run `make assets` to regenerate"


def test_loaded_masses_and_inertias_are_the_parameters():
    with World("rvas", SMALL_FLAT, settle_time=0.0) as w:
        p = w.params
        c = w.client
        base = c.getDynamicsInfo(w.body, -1)
        assert base[0] == pytest.approx(p.m_s)
        np.testing.assert_allclose(base[2], [p.I_x, p.I_y, p.I_z])
        for i, name in enumerate(WHEEL_NAMES):
            wheel = c.getDynamicsInfo(w.body, w.wheel_joints[i])
            assert wheel[0] == pytest.approx(p.m_w)
            np.testing.assert_allclose(wheel[2], [p.I_w_x, p.J_w, p.I_w_z])
            arm = c.getDynamicsInfo(w.body, w.arm_joints[i])
            assert arm[0] == pytest.approx(p.m_arm)
            # arm inertia is given in body axes; Bullet diagonalises it, the principal values agree
            np.testing.assert_allclose(sorted(arm[2]), sorted([p.I_arm_x, p.I_arm_y, p.I_arm_z]), rtol=1e-6)
        # wheel centres where the parameters put them at the static stance
        st = c.getLinkStates(w.body, w.wheel_joints)
        pos, orn = c.getBasePositionAndOrientation(w.body)
        rot = np.array(c.getMatrixFromQuaternion(orn)).reshape(3, 3)
        local = np.array([rot.T @ (np.array(s[0]) - pos) for s in st])
        np.testing.assert_allclose(local, p.wheel_centres_static(), atol=2e-3)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_lateral_mobility_is_the_multibodys(name):
    """``VehicleParams.lateral_mobility`` is what PyBullet's multibody does: in zero gravity, from
    rest in the static stance, one step of a lateral force ``f`` at wheel i's contact point changes
    the wheel centres' lateral velocities by ``f dt`` times column i. From rest that change is
    ``dt M^-1 J^T f`` exactly, but it is read in the frame the step has turned by ``omega dt``,
    which grows with ``f``: at a ten-thousandth of the vehicle's weight the reading moves by under
    1e-7 of the largest entry (1 N on the prototype: 4e-5), so 1e-6 of it bounds the comparison.
    Locking the arms to the chassis would lower the largest eigenvalue by 4% (RVAS) and 11%
    (prototype)."""
    p = PRESETS[name]
    f = 1e-4 * p.m_total * GRAVITY
    with World(name, SMALL_FLAT, settle_time=0.0) as w:
        c = w.client
        c.setGravity(0.0, 0.0, 0.0)
        start = c.saveState()
        mob = np.empty((6, 6))
        for i in range(6):
            c.restoreState(start)
            before = np.array([s[6] for s in c.getLinkStates(w.body, w.wheel_joints, computeLinkVelocity=1)])
            centre = np.array(c.getLinkState(w.body, w.wheel_joints[i], computeForwardKinematics=1)[0])
            c.applyExternalForce(w.body, w.wheel_joints[i], [0.0, f, 0.0], (centre - [0.0, 0.0, p.R]).tolist(),
                                 w.client.WORLD_FRAME)
            c.stepSimulation()
            after = np.array([s[6] for s in c.getLinkStates(w.body, w.wheel_joints, computeLinkVelocity=1)])
            mob[:, i] = (after - before)[:, 1] / (f * w.physics_dt)
    np.testing.assert_allclose(mob, p.lateral_mobility(), rtol=0.0, atol=1e-6 * np.abs(mob).max())
