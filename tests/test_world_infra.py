"""Determinism, isolation, resource hygiene and bad input of the PyBullet world."""

import gc
import math

import numpy as np
import pybullet as pb
import pytest

from conftest import SMALL_FLAT
from rvas_gym.sim.terrain import TerrainSpec
from rvas_gym.sim.patch import triangulated_heights
from rvas_gym.sim.world import World
from rvas_gym.vehicle import RVAS

ROUGH = TerrainSpec("rough", size=(40.0, 12.0), resolution=0.2)


def _trajectory(world, steps=60, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        tr = world.step(rng.uniform(-0.2, 0.8, 6))
        out.append(np.concatenate([tr.position, tr.orientation, tr.velocity, tr.omega, tr.vertical_force,
                                   tr.longitudinal_force, tr.slip_ratio]))
    return np.array(out)


def test_same_seed_gives_bit_identical_trajectories_and_worlds_do_not_interfere():
    a = World("rvas", ROUGH, seed=3)
    b = World("rvas", ROUGH, seed=3)
    c = World("rvas", ROUGH, seed=4)
    try:
        # interleave the three worlds' steps in one process
        ta, tb, tc = [], [], []
        rng = np.random.default_rng(0)
        for _ in range(60):
            u = rng.uniform(-0.2, 0.8, 6)
            ta.append(a.step(u).position.copy())
            tc.append(c.step(-u).position.copy())
            tb.append(b.step(u).position.copy())
        np.testing.assert_array_equal(np.array(ta), np.array(tb))
        assert not np.array_equal(a.terrain.heights, c.terrain.heights)
    finally:
        a.close(), b.close(), c.close()


def test_reset_with_the_same_seed_replays_the_episode_bit_for_bit():
    with World("rvas", ROUGH, seed=5) as w:
        first = _trajectory(w)
        w.reset(seed=6)
        other = _trajectory(w)
        w.reset(seed=5)
        again = _trajectory(w)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


def _connected_clients(limit=64):
    return [i for i in range(limit) if pb.isConnected(physicsClientId=i)]


def _rss_mib():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def test_creating_and_closing_200_worlds_leaks_no_clients_or_memory():
    tiny = TerrainSpec("flat", size=(14.0, 10.0), resolution=1.0)
    before = _connected_clients()
    for _ in range(20):  # warm up allocators and caches
        World("rvas", tiny, settle_time=0.0).close()
    gc.collect()
    rss0 = _rss_mib()
    for _ in range(200):
        w = World("rvas", tiny, settle_time=0.0)
        w.step(np.zeros(6))
        w.close()
    gc.collect()
    growth = _rss_mib() - rss0
    assert _connected_clients() == before
    # one world holds a few MiB (client, URDF, heightfield); 200 leaked ones would be hundreds
    assert growth < 20.0, f"resident memory grew by {growth:.1f} MiB over 200 worlds"


def test_closed_world_refuses_work():
    w = World("rvas", SMALL_FLAT, settle_time=0.0)
    w.close()
    w.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        w.step(np.zeros(6))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"physics_dt": 0.003}, "divide the control step"),
        ({"physics_dt": -0.001}, "physics_dt"),
        ({"control_dt": float("nan")}, "control_dt"),
        ({"terrain": "moon"}, "unknown terrain"),
        ({"terrain": {"kind": "rough", "params": {"roughness": 1}}}, "unknown parameter"),
        ({"vehicle": "tank"}, "unknown vehicle"),
        ({"physics_dt": 1e-7, "control_dt": 1e-7}, "finer than"),
        ({"control_dt": True}, "control_dt"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_bad_construction_arguments_raise_before_any_client(kwargs, match):
    before = _connected_clients()
    args = {"vehicle": "rvas", "terrain": SMALL_FLAT} | kwargs
    with pytest.raises(ValueError, match=match):
        World(**args)
    assert _connected_clients() == before


def test_negative_mass_is_rejected():
    # VehicleParams validates itself: a vehicle with a negative mass cannot even be built
    before = _connected_clients()
    with pytest.raises(ValueError, match="m_s must be a finite positive number"):
        World(RVAS.replace(m_s=-800.0), SMALL_FLAT)
    assert _connected_clients() == before


def test_failed_construction_leaks_no_client():
    """A terrain too small for the vehicle fails after the client exists (while placing the
    vehicle): the client must be disconnected."""
    before = _connected_clients()
    with pytest.raises(ValueError, match="edge of the terrain"):
        World("rvas", TerrainSpec("flat", size=(4.0, 4.0), resolution=0.5))
    gc.collect()
    assert _connected_clients() == before


@pytest.mark.parametrize("bad, message", [
    ([0.1] * 5, r"command must have shape \(6,\), got \(5,\)"),
    ([[0.1] * 6], r"command must have shape \(6,\), got \(1, 6\)"),
    ([0.1, 0.2, math.nan, 0, 0, 0], "command must be finite"),
    ([math.inf] * 6, "command must be finite"),
])
def test_bad_commands_raise_and_leave_the_world_untouched(bad, message):
    with World("rvas", SMALL_FLAT) as w:
        before = w.truth()
        with pytest.raises(ValueError, match=message):
            w.step(bad)
        after = w.truth()
        assert after.time == before.time
        np.testing.assert_array_equal(after.position, before.position)


def test_out_of_range_commands_are_clipped():
    with World("rvas", SMALL_FLAT) as w1, World("rvas", SMALL_FLAT) as w2:
        a = w1.step(np.full(6, 3.0))
        b = w2.step(np.full(6, 1.0))
        np.testing.assert_array_equal(a.motor_torque, b.motor_torque)


def _ray_heights(w, points):
    c = w.client
    return np.array([c.rayTest([x, y, 50.0], [x, y, -50.0])[0][3][2] for x, y in points])


@pytest.mark.parametrize("kinds", [("rough", "slope", "flat", "steps", "offroad")])
def test_the_collision_patch_is_the_terrain_under_the_chassis_whatever_the_kind(kinds):
    """One heightfield shape for the world's life; after each new terrain it holds that terrain's
    triangulated surface around the vehicle, the one the tires' kernel reads (at any point, to
    PyBullet's float32 storage), also once the vehicle has driven away from where it was filled."""
    with World("rvas", ROUGH, seed=1) as w:
        shape = w._patch_shape
        for k, kind in enumerate(kinds):
            spec = {"kind": kind, "size": (60.0, 16.0), "resolution": 0.2 if kind in ("rough", "offroad") else 1.0}
            w.reset(seed=10 + k, terrain=spec)
            t = w.terrain
            x, y = t.start_xy
            rng = np.random.default_rng(k)
            pts = np.column_stack([x + rng.uniform(-7.0, 7.0, 40), y + rng.uniform(-5.0, 5.0, 40)])
            want = triangulated_heights(t, pts[:, 0], pts[:, 1])
            np.testing.assert_allclose(_ray_heights(w, pts), want, atol=2e-5)
        assert w._patch_shape == shape
        # drive 12 m: the patch follows (it is 16 m a side, refilled a quarter side off centre)
        refills = w.patch_refills
        for _ in range(400):
            tr = w.step(np.full(6, 0.6))
            if tr.position[0] > x + 12.0:
                break
        assert tr.position[0] > x + 12.0 and w.patch_refills > refills
        px, py = tr.position[0] + 2.0, tr.position[1]
        want = float(triangulated_heights(w.terrain, px, py))
        np.testing.assert_allclose(_ray_heights(w, [(px, py)]), [want], atol=2e-5)


def test_memory_stays_flat_across_terrain_kinds():
    """PyBullet never frees a heightfield it built (110 MB a 210 m x 40 m round, once): with the
    collision patch nothing is built again, so 24 resets cycling the traction task's three kinds
    leave the resident memory within 30 MB of where the first six did."""
    import gymnasium as gym

    import rvas_gym  # noqa: F401

    def rss_mb():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 / 2**20

    env = gym.make("RVAS-Traction-v0")
    try:
        for seed in range(6):
            env.reset(seed=seed)
        before = rss_mb()
        kinds = set()
        for seed in range(6, 30):
            env.reset(seed=seed)
            kinds.add(env.unwrapped.world.terrain.spec.kind)
        from rvas_gym.envs.tasks import TASKS

        assert kinds == {kind for kind, _ in TASKS["traction"].terrains}  # every kind the task draws
        assert rss_mb() - before < 30.0
    finally:
        env.close()


def test_the_wheel_installs_only_the_rvas_gym_package_with_its_agents(tmp_path):
    """A top-level module such as ``agents`` would collide with other distributions (pip does not
    catch overlapping files); the built wheel holds ``rvas_gym`` and its metadata, nothing else, and
    inside ``rvas_gym`` every file of the shipped agents and hyperparameters (a non-editable
    install has no checkout to read them from). Built from a copy of the checkout without its build
    folders, whose files from an earlier build would otherwise go into the wheel."""
    import shutil
    import subprocess
    import sys
    import zipfile
    from pathlib import Path

    root = tmp_path / "src"
    shutil.copytree(Path(__file__).resolve().parents[1], root,
                    ignore=shutil.ignore_patterns(".git", ".venv", "build", "dist", "*.egg-info", "__pycache__",
                                                  ".pytest_cache", ".hypothesis", "runs", "out"))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(tmp_path), str(root)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    (wheel,) = tmp_path.glob("rvas_gym-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    tops = {name.split("/")[0] for name in names}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"rvas_gym"}
    from rvas_gym.controllers.library import AGENTS_DIR

    shipped = {f"rvas_gym/{p.relative_to(AGENTS_DIR.parent).as_posix()}" for p in AGENTS_DIR.rglob("*")
               if p.is_file() and "__pycache__" not in p.parts}
    assert {"rvas_gym/agents/RVAS-Traction-v0/ppo/model.zip", "rvas_gym/agents/hyperparams/ppo.yml"} <= shipped
    assert shipped <= names, sorted(shipped - names)


@pytest.mark.parametrize("slot", [0, 15])
def test_a_shared_client_world_is_its_own_world_in_every_slot(slot):
    """A world on a shared client, restored from a settled world of its own, follows that world
    to rounding while a second vehicle in another slot stands at the same place (they pass
    through each other); and its chassis lands on its own collision patch when dropped upside
    down (the slot's collision bits work, bit 31 included)."""
    from rvas_gym.sim.client import new_client
    from rvas_gym.sim.shared import step_shared

    with World("rvas", ROUGH, seed=1) as own:
        client = new_client(own.physics_dt)
        try:
            ours = World("rvas", ROUGH, seed=2, client=client, slot=slot)
            other = World("rvas", ROUGH, seed=2, client=client, slot=(slot + 1) % 16)
            ours.restore(own.snapshot())
            other.restore(own.snapshot())
            for _ in range(50):
                (bt,) = step_shared([ours, other], [[0.6] * 6, [-0.6] * 6], 1)
                a, b = bt.row(0), bt.row(1)
                ref = own.step([0.6] * 6)
            np.testing.assert_allclose(a.position, ref.position, rtol=0, atol=1e-12)
            assert b.position[0] < ref.position[0] - 1.0  # the other went its own way, through ours
            with pytest.raises(RuntimeError, match="shares its PyBullet client"):
                ours.step([0.0] * 6)
            x, y, z = a.position
            client.resetBasePositionAndOrientation(ours.body, [x, y, z + 0.4], client.getQuaternionFromEuler([math.pi, 0, 0]))
            client.resetBaseVelocity(ours.body, [0, 0, 0], [0, 0, 0])
            for _ in range(50):
                a = step_shared([ours, other], [[0.0] * 6, [0.0] * 6], 1)[-1].row(0)
            ground = float(triangulated_heights(ours.terrain, a.position[0], a.position[1]))
            assert a.position[2] > ground  # resting on its chassis, not fallen through the patch
            ours.close(), other.close()
        finally:
            client.disconnect()


def test_the_truth_of_several_worlds_in_one_pass_is_each_worlds_alone_bit_for_bit():
    import dataclasses

    from rvas_gym.sim.client import new_client
    from rvas_gym.sim.shared import batch_truth, step_shared

    with World("rvas", ROUGH, seed=1) as own:
        client = new_client(own.physics_dt)
        try:
            worlds = [World("rvas", ROUGH, seed=2, client=client, slot=k) for k in range(3)]
            for w in worlds:
                w.restore(own.snapshot())
            for _ in range(30):
                step_shared(worlds, [[0.5] * 6, [0.2, 0.8] * 3, [-0.4] * 6], 2)
                for w, b in zip(worlds, batch_truth(worlds)):
                    t = w.truth()
                    for f in dataclasses.fields(t):
                        np.testing.assert_array_equal(np.asarray(getattr(b, f.name)), np.asarray(getattr(t, f.name)),
                                                      err_msg=f.name)
            for w in worlds:
                w.close()
        finally:
            client.disconnect()


@pytest.mark.parametrize("vehicle", ["rvas", "prototype"])
def test_the_truths_arithmetic_in_c_equals_numpys(vehicle):
    """batch_truth_arrays' arithmetic in C (_kernel.truth) against its NumPy form on the same
    PyBullet reads, three vehicles of one client driven by random commands for 80 steps (the
    prototype's DC motors have their current filled in Python): every field equal, bit for bit,
    except the spin rate omega and its derivative, whose matrix-vector product NumPy sums in
    another order (measured: 2e-16 relative for omega, 2e-13 for omega_dot after the division by
    the physics step). Bounds: 1e-14 of omega's scale (10 rad/s) and 1e-11 of omega_dot's (100 rad/s^2)."""
    from rvas_gym.sim.client import new_client
    from rvas_gym.sim.shared import batch_truth_arrays, step_shared
    from rvas_gym.state import TRUTH_FIELDS

    pytest.importorskip("rvas_gym.sim._kernel", reason="the C kernel is not built")
    terrain = ROUGH if vehicle == "rvas" else {"kind": "rough", "size": (6.0, 1.6), "resolution": 0.02, "scale": 0.1}
    client = new_client(0.002)
    rng = np.random.default_rng(4)
    try:
        worlds = [World(vehicle, terrain, seed=k, client=client, slot=k) for k in range(3)]
        for _ in range(80):
            step_shared(worlds, rng.uniform(-1, 1, (3, 6)), 2)
            c, ref = batch_truth_arrays(worlds, compiled=True), batch_truth_arrays(worlds, compiled=False)
            for f in TRUTH_FIELDS:
                a, b = np.asarray(getattr(c, f)), np.asarray(getattr(ref, f))
                assert a.shape == b.shape and a.dtype == b.dtype, f
                if f == "omega":
                    np.testing.assert_allclose(a, b, rtol=0, atol=1e-14 * 10.0, err_msg=f)
                elif f == "omega_dot":
                    np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * 100.0, err_msg=f)
                else:
                    np.testing.assert_array_equal(a, b, err_msg=f)
        for w in worlds:
            w.close()
    finally:
        client.disconnect()


def test_the_c_substep_loop_makes_the_python_loops_calls():
    """World.step with the C kernel runs its substeps in C (_kernel.substeps); a twin world stepped
    by the Python loop (apply_substep, then stepSimulation) with the same kernel follows it bit for
    bit: the same PyBullet calls with the same arguments."""
    from rvas_gym.sim import shared

    pytest.importorskip("rvas_gym.sim._kernel", reason="the C kernel is not built")
    with World("rvas", ROUGH, seed=3, kernel="c") as a, World("rvas", ROUGH, seed=3, kernel="c") as b:
        b.kernel = "python-loop"  # any name but "c": substep_runner then loops in Python
        u = np.array([0.7, 0.2, -0.3, 0.9, 0.5, -0.1])
        for k in range(40):
            ta, tb = a.step(u * math.cos(0.1 * k)), b.step(u * math.cos(0.1 * k))
            for f in ("position", "orientation", "slip_ratio", "vertical_force", "wheel_rate", "arm_angle"):
                np.testing.assert_array_equal(getattr(ta, f), getattr(tb, f), err_msg=f)
        assert shared.substep_runner([a]).__name__ == "<lambda>" and shared.substep_runner([b]).__name__ == "run"
