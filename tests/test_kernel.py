"""The C kernel and the pure-Python kernel are the same arithmetic, bit for bit."""

import numpy as np
import pytest

from rvas_gym.sim import kernel as pykernel
from rvas_gym.sim.terrain import TerrainSpec
from rvas_gym.sim.world import World

_c = pytest.importorskip("rvas_gym.sim._kernel", reason="the C kernel was not built (no C compiler at install)")

ROUGH = TerrainSpec("offroad", size=(40.0, 12.0), resolution=0.2)


def _states(world, kernel_name, steps, seed):
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(steps):
        tr = world.step(rng.uniform(-1.0, 1.0, 6))
        rows.append(np.concatenate([tr.position, tr.orientation, tr.omega, tr.longitudinal_force,
                                    tr.lateral_force, tr.vertical_force, tr.motor_torque, tr.slip_ratio]))
    return np.array(rows)


@pytest.mark.parametrize("vehicle", ["rvas", "prototype"])
def test_c_and_python_kernels_give_bit_identical_trajectories(vehicle):
    terrain = ROUGH if vehicle == "rvas" else ROUGH.replace(size=(4.0, 1.2), resolution=0.02,
                                                            params={"amplitude": 0.005, "wavelength": 0.8,
                                                                    "patch_scale": 1.2})
    runs = []
    for name in ("c", "python"):
        with World(vehicle, terrain, seed=2, kernel=name) as w:
            assert w.kernel == name
            runs.append(_states(w, name, 40, seed=9))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_kernels_agree_on_airborne_wheels_and_missing_hits():
    """Wheels in the air (no ray hits) take the same path in both kernels."""
    with World("rvas", ROUGH, seed=1, kernel="python") as w:
        c = w.client
        # lift the vehicle 1 m: every ray misses
        pos, orn = c.getBasePositionAndOrientation(w.body)
        c.resetBasePositionAndOrientation(w.body, [pos[0], pos[1], pos[2] + 1.0], orn)
        states = c.getLinkStates(w.body, w.wheel_joints, computeLinkVelocity=1)
        joints = c.getJointStates(w.body, w.arm_joints + w.wheel_joints)
        hits = c.rayTestBatch(w._ray_from, w._ray_to, parentObjectUniqueId=w.body, parentLinkIndex=-1)
        assert all(h[0] < 0 for h in hits)
        cmd = [0.5, -0.5, 1.0, 0.0, 0.2, -1.0]
        S1, S2 = pykernel.new_record(), pykernel.new_record()
        r1 = pykernel.contact_math(states, joints, hits, cmd, w._P, S1, w._mu_map, w._rr_map)
        r2 = _c.contact_math(states, joints, hits, cmd, w._P, S2, w._mu_map, w._rr_map)
    assert r1[0] == r2[0] and r1[1] == r2[1] == [] and r1[2] == r2[2]
    assert S1.tolist() == S2.tolist()


def test_c_kernel_rejects_malformed_input():
    P = pykernel.pack_params(__import__("rvas_gym.vehicle", fromlist=["RVAS"]).RVAS, 0.002, 5)
    with pytest.raises(TypeError):
        _c.contact_math([], (), (), [0.0] * 6, P, pykernel.new_record(), P, P)
    with pytest.raises(ValueError):
        _c.contact_math((), (), (), [0.0] * 6, P[:3], pykernel.new_record(), P, P)
