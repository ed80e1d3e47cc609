"""The substep kernel: the C implementation is the Python reference's arithmetic, bit for bit, on
many randomised inputs; its layouts come from the Python definitions; nothing non-finite passes."""

import dataclasses
import math
import shutil
from array import array
from pathlib import Path

import numpy as np
import pytest

from rvas_gym.models.soil import SOILS
from rvas_gym.sim import kernel as pykernel
from rvas_gym.sim.terrain import TerrainSpec
from rvas_gym.sim.world import World
from rvas_gym.vehicle import PROTOTYPE, RVAS

try:
    from rvas_gym.sim import _kernel as _c
except ImportError:  # pragma: no cover - depends on the install
    _c = None
    if shutil.which("cc") or shutil.which("gcc"):
        raise ImportError("the C kernel rvas_gym.sim._kernel was not built although a C compiler is present: "
                          "run `make install` (or `pip install -e .`) and read the compiler's errors") from None

needs_c = pytest.mark.skipif(_c is None, reason="the C kernel was not built: no C compiler on this machine")

ROUGH = TerrainSpec("offroad", size=(40.0, 12.0), resolution=0.2)


def test_layout_header_is_generated_from_the_python_layout():
    path = Path(pykernel.__file__).with_name(pykernel.LAYOUT_HEADER)
    assert path.read_text() == pykernel.layout_header(), "run `python -m rvas_gym.sim.kernel` to regenerate it"


def _random_quaternion(rng, tilt):
    """A heading about z, then a tilt of up to ``tilt`` rad about a random horizontal axis."""
    yaw = rng.uniform(-math.pi, math.pi)
    ang = rng.uniform(0, tilt)
    axis = rng.normal(size=2)
    axis /= np.linalg.norm(axis)
    qz = np.array([0, 0, math.sin(yaw / 2), math.cos(yaw / 2)])
    qt = np.array([axis[0] * math.sin(ang / 2), axis[1] * math.sin(ang / 2), 0, math.cos(ang / 2)])
    x1, y1, z1, w1 = qt
    x2, y2, z2, w2 = qz
    return (w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2)


def _random_case(rng, params):
    """Link and joint states as PyBullet returns them (tuples), a random heightfield and command."""
    nx, ny, res = 40, 30, float(rng.choice([0.02, 0.05, 0.2]) * params.R / 0.31)
    heights = rng.normal(0, 0.3 * params.R, (ny, nx)) * rng.choice([0.0, 0.1, 1.0])
    if rng.random() < 0.3:  # a step across the grid
        heights[:, nx // 2:] += rng.uniform(0.1, 0.9) * params.R
    x0, y0 = -0.5 * (nx - 1) * res, -0.5 * (ny - 1) * res
    orn = _random_quaternion(rng, rng.choice([0.0, 0.3, 1.6]))
    states = []
    for _ in range(6):
        x, y = rng.uniform(x0, -x0), rng.uniform(y0, -y0)
        z = float(heights.mean()) + params.R * rng.uniform(0.5, 1.3)
        lin = tuple(rng.normal(0, 3, 3) * rng.choice([0.0, 1e-9, 1.0]))
        ang = tuple(rng.normal(0, 10, 3) * rng.choice([0.0, 1e-9, 1.0]))
        states.append(((x, y, z), orn, (0, 0, 0), (0, 0, 0, 1), (x, y, z), orn, lin, ang))
    joints = tuple((float(rng.normal(0, 0.2)), float(rng.normal(0, 2)), (0,) * 6, 0.0) for _ in range(12))
    cmd = [float(v) for v in rng.uniform(-1, 1, 6) * rng.choice([0.0, 1.0], 6)]
    P = pykernel.pack_params(params, 0.002)
    pykernel.set_grid(P, x0, y0, res, nx, ny)
    if rng.random() < 0.5:  # half the cases on a soil, its shear modulus from a tire's patch to a full-size one's
        soil = SOILS[str(rng.choice(sorted(SOILS)))]
        # half of those with slip-sinkage and ruts, the ruts up to a quarter radius deep
        pykernel.set_soil(P, dataclasses.replace(soil, shear_modulus=float(rng.uniform(0.001, 0.03))), params,
                          "slip" if rng.random() < 0.5 else "static")
    h = array("d", heights.ravel())
    mu = array("d", rng.uniform(0.1, 1.0, nx * ny))
    rr = array("d", rng.uniform(0.0, 0.05, nx * ny))
    S = array("d", rng.normal(0, 100, 6 * pykernel.S_STRIDE))
    for i in range(6):
        S[i * pykernel.S_STRIDE + pykernel.S_CONTACT] = float(rng.random() < 0.7)
        S[i * pykernel.S_STRIDE + pykernel.S_SINK] = float(rng.uniform(0.0, 0.2 * params.R) * rng.choice([0.0, 1.0]))
    rut = array("d", rng.uniform(0.0, 0.25 * params.R, nx * ny) * rng.choice([0.0, 1.0], nx * ny))
    return tuple(states), joints, cmd, P, S, h, mu, rr, rut


@needs_c
@pytest.mark.parametrize("params", [RVAS, PROTOTYPE, RVAS.replace(drive_reaction="arm")], ids=["rvas", "prototype", "arm"])
def test_c_kernel_is_the_python_kernel_on_random_inputs(params):
    rng = np.random.default_rng(7)
    contacts = on_soil = rutted = 0
    for _ in range(400):
        states, joints, cmd, P, S, h, mu, rr, rut = _random_case(rng, params)
        S_py, S_c = array("d", S), array("d", S)
        rut_py, rut_c = array("d", rut), array("d", rut)
        r_py = pykernel.contact_math(states, joints, cmd, P, S_py, h, mu, rr, rut_py)
        r_c = _c.contact_math(states, joints, cmd, P, S_c, h, mu, rr, rut_c)
        assert r_py == r_c
        assert S_py.tolist() == S_c.tolist()
        assert rut_py.tolist() == rut_c.tolist()
        wheels = len({entry[0] for entry in r_py[1]})
        contacts += wheels
        on_soil += len(r_py[1]) - wheels  # a wheel on a soil adds its compaction resistance's entry
        rutted += rut_py.tolist() != rut.tolist()
    assert 300 < contacts < 2300  # both branches (in contact, airborne) were exercised
    assert on_soil > 100  # and the soil's
    assert rutted > 20  # and the ruts'


@needs_c
@pytest.mark.parametrize("soil, sinkage", [(None, "static"), ("sandy_loam", "static"), ("dry_sand", "slip")])
@pytest.mark.parametrize("vehicle", ["rvas", "prototype"])
def test_c_and_python_kernels_give_bit_identical_trajectories(vehicle, soil, sinkage):
    terrain = ROUGH if vehicle == "rvas" else ROUGH.replace(size=(4.0, 1.2), resolution=0.02,
                                                            params={"amplitude": 0.005, "wavelength": 0.8,
                                                                    "patch_scale": 1.2})
    terrain = terrain.replace(soil=soil, sinkage=sinkage)
    runs, ruts = [], []
    for name in ("c", "python"):
        with World(vehicle, terrain, seed=2, kernel=name) as w:
            assert w.kernel == name
            rng = np.random.default_rng(9)
            rows = []
            for _ in range(25):
                tr = w.step(rng.uniform(-1.0, 1.0, 6))
                rows.append(np.concatenate([tr.position, tr.orientation, tr.omega, tr.longitudinal_force,
                                            tr.lateral_force, tr.vertical_force, tr.motor_torque, tr.slip_ratio]))
            runs.append(np.array(rows))
            ruts.append(np.frombuffer(w._rut).copy())
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(ruts[0], ruts[1])
    assert (ruts[0].max() > 0.0) == (sinkage == "slip")  # the slip-sinkage runs left ruts


@pytest.mark.parametrize("impl", ["python", "c"])
def test_non_finite_state_raises_instead_of_reaching_pybullet(impl):
    if impl == "c" and _c is None:
        pytest.skip("the C kernel was not built: no C compiler on this machine")
    fn = pykernel.contact_math if impl == "python" else _c.contact_math
    rng = np.random.default_rng(0)
    states, joints, cmd, P, S, h, mu, rr, rut = _random_case(rng, RVAS)
    bad = list(joints)
    bad[2] = (float("nan"),) + tuple(bad[2][1:])
    with pytest.raises(FloatingPointError, match="non-finite"):
        fn(states, tuple(bad), cmd, P, S, h, mu, rr, rut)
    # a NaN velocity on a wheel in contact
    st = list(states)
    for i in range(6):
        c = list(st[i])
        c[0] = (c[0][0], c[0][1], float(np.asarray(h).mean()) + 0.5 * RVAS.R)
        c[6] = (float("nan"), 0.0, 0.0)
        st[i] = tuple(c)
    with pytest.raises(FloatingPointError, match="non-finite"):
        fn(tuple(st), joints, cmd, P, S, h, mu, rr, rut)


@needs_c
def test_c_kernel_rejects_malformed_input():
    P = pykernel.pack_params(RVAS, 0.002)
    pykernel.set_grid(P, -1.0, -1.0, 1.0, 3, 3)
    grid = array("d", [0.0] * 9)
    with pytest.raises(TypeError, match="tuples PyBullet returns"):
        _c.contact_math([], (), [0.0] * 6, P, pykernel.new_record(), grid, grid, grid, grid)
    with pytest.raises(ValueError, match="too short"):
        _c.contact_math((), (), [0.0] * 6, P[:3], pykernel.new_record(), grid, grid, grid, grid)
    with pytest.raises(ValueError, match="smaller than the grid"):
        _c.contact_math((), (), [0.0] * 6, P, pykernel.new_record(), grid[:4], grid, grid, grid)
    pykernel.set_soil(P, SOILS["dry_sand"], RVAS, "slip")
    with pytest.raises(ValueError, match="rut map smaller than the grid"):
        _c.contact_math((), (), [0.0] * 6, P, pykernel.new_record(), grid, grid, grid, grid[:1])


@pytest.mark.parametrize("params", [RVAS, PROTOTYPE], ids=["rvas", "prototype"])
def test_kernel_suspension_is_the_shared_law_of_eq_10(params):
    """The substep's per-joint suspension torque is :func:`rvas_gym.models.suspension.suspension_torque`
    (which the estimator's eq. 19 uses) on the joint angle ``theta - theta_static``."""
    from rvas_gym.models.suspension import suspension_torque

    rng = np.random.default_rng(3)
    P = pykernel.pack_params(params, 0.002)
    for _ in range(200):
        q, qd = rng.uniform(-0.6, 0.6, 6), rng.normal(0, 3, 6)
        joints = [(q[i], qd[i]) for i in range(6)] + [(0.0, 0.0)] * 6
        law = suspension_torque(params, params.theta_static + q, qd)
        np.testing.assert_allclose(pykernel.suspension_torques(P, joints), law, rtol=1e-12, atol=1e-12 * params.k_s)


@pytest.mark.parametrize("params", [RVAS, PROTOTYPE], ids=["rvas", "prototype"])
def test_kernel_rolling_resistance_is_the_tires_law(params):
    """The substep's rolling-resistance moment is :func:`rvas_gym.models.tire.rolling_resistance_moment`
    (``-f_rr F_z R clip(omega / omega_eps, -1, 1)``, the law the estimator's eq. 16 uses), and its
    point-of-action shift ``e`` is ``-M_rr / F_z``: swept over the spin rate (through the fade and
    beyond it), the load and the coefficient in the Python kernel's :func:`rolling_resistance`; and
    in both kernels' per-wheel records (``S_MRR`` against ``S_FZ``, ``S_OMEGA``) after a substep on
    random states over ground of one coefficient."""
    from rvas_gym.models.tire import rolling_resistance_moment

    P = pykernel.pack_params(params, 0.002)
    R, weps = params.R, params.tire.omega_eps_rad_s
    omegas = np.concatenate([np.linspace(-3, 3, 61) * weps, [0.0, 1e-300, -1e-300, weps, -weps, 500.0, -500.0]])
    for f_rr in (0.0, 0.015, 0.05, 0.08):
        for fz in (0.0, 1e-3, 1.0, params.static_wheel_loads().mean(), 1e5):
            law = rolling_resistance_moment(fz, omegas, R, f_rr, weps)
            got = np.array([pykernel.rolling_resistance(P, f_rr, float(w), fz) for w in omegas])
            np.testing.assert_allclose(got[:, 1], law, rtol=1e-12, atol=1e-300, err_msg=f"f_rr={f_rr}, F_z={fz}")
            if fz > 0:
                np.testing.assert_allclose(got[:, 0] * fz, -law, rtol=1e-12, atol=1e-300)
    rng = np.random.default_rng(11)
    impls = [pykernel.contact_math] + ([_c.contact_math] if _c is not None else [])
    checked = 0
    for _ in range(100):
        states, joints, cmd, P, S, h, mu, rr, rut = _random_case(rng, params)
        f_rr = float(rng.uniform(0.0, 0.08))
        rr = array("d", [f_rr] * len(rr))
        for fn in impls:
            rec = array("d", S)
            fn(states, joints, cmd, P, rec, h, mu, rr, rut)
            r = np.asarray(rec).reshape(6, pykernel.S_STRIDE)
            on = r[:, pykernel.S_CONTACT] == 1.0
            law = rolling_resistance_moment(r[on, pykernel.S_FZ], r[on, pykernel.S_OMEGA], R, f_rr, weps)
            np.testing.assert_allclose(r[on, pykernel.S_MRR], law, rtol=1e-12, atol=1e-9, err_msg=fn.__module__)
            checked += int(np.count_nonzero(law))
    assert checked > 100  # wheels in contact with a resistance
