"""Physics checked against theory: a vehicle standing for half a minute, current wheel states at
speed, skid steering against Coulomb friction (Wong's turning resistance), a braked start on a
slope, a tire meeting step corners, and the environment's bounds on its input."""

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import rvas_gym  # noqa: F401  (registers the ids)
from rvas_gym.models import tire
from rvas_gym.sim import kernel
from rvas_gym.sim.terrain import TerrainSpec
from rvas_gym.sim.world import World
from rvas_gym.vehicle import GRAVITY, RVAS, get_vehicle

FLAT = TerrainSpec("flat", size=(60.0, 20.0), resolution=1.0)


def run(w, cmd, seconds):
    return [w.step(cmd) for _ in range(int(round(seconds / w.control_dt)))]


@pytest.mark.parametrize("terrain", [FLAT, TerrainSpec("steps", size=(30.0, 8.0))])
def test_standing_still_for_30_s_stays_finite_and_at_rest(terrain):
    """Zero command for 30 s: slips of ~1e-17 once made Fiala's trail 0/0 and the state NaN at
    18-20 s. The vehicle stays put and its loads sum to m g."""
    with World("rvas", terrain, seed=0) as w:
        x0 = w.truth().position.copy()
        for tr in run(w, np.zeros(6), 30.0):
            assert np.all(np.isfinite(tr.position)) and np.all(np.isfinite(tr.aligning_torque))
        assert np.linalg.norm(tr.position - x0) < 1e-3
        assert tr.vertical_force.sum() == pytest.approx(w.params.m_total * GRAVITY, rel=1e-4)


def test_env_standing_still_has_finite_rewards_past_the_old_failure():
    """RVAS-v0 with zero actions on flat ground runs its whole episode, 1000 steps (20 s, past the
    18-20 s where the state once went NaN), to the time limit without terminating, every reward,
    observation and aligning torque finite."""
    env = gym.make("RVAS-v0", terrain="flat")
    try:
        env.reset(seed=0)
        steps = 0
        for k in range(1000):
            obs, r, term, trunc, info = env.step(np.zeros(6, np.float32))
            steps += 1
            assert math.isfinite(r) and np.all(np.isfinite(obs)), f"step {k}"
            assert np.all(np.isfinite(info["truth"]["aligning_torque"]))
            if term or trunc:
                break
        assert steps == 1000 and trunc and not term, f"ended after {steps} steps ({info['terminated_by']})"
        assert env.unwrapped.world.time == pytest.approx(20.0)
    finally:
        env.close()


def test_ride_height_at_top_speed_equals_ride_height_at_rest():
    """On flat ground nothing but the load holds the tires down, so cruising at 6 m/s does not lower
    the chassis. Wheel states one step old gave a false vertical velocity of omega v dt at the hub
    (0.25 m/s), a tire damper force of ~ -500 N a wheel and a 2 mm drop."""
    with World("rvas", TerrainSpec("flat", size=(210.0, 20.0), resolution=1.0)) as w:
        z_rest = w.truth().position[2]
        truths = run(w, np.full(6, 1.0), 6.0)
        tr = truths[-1]
        assert tr.velocity[0] > 5.8
        assert abs(tr.position[2] - z_rest) < 3e-4
        # the slip the truth reports is eq. 2 of the wheel speed against the hub speed now (they
        # are read one physics step apart, in which the slip moves by ~1e-9 at cruise; stale
        # states were off by 8e-4)
        slip = tire.slip_ratio(tr.omega, w.params.R, tr.wheel_velocity_x, w.params.tire.v_eps_m_s)
        np.testing.assert_allclose(tr.slip_ratio, slip, rtol=0, atol=1e-6)


def _breakaway(params, mu):
    """Skid steering by opposite commands, Coulomb friction and the static loads (Wong, Theory of
    Ground Vehicles, ch. 7): every wheel sliding carries mu F_z; its longitudinal share is the drive
    force T/R, so its lateral share is sqrt((mu F_z)^2 - (T/R)^2). The turning centre sits at the
    middle axle (the loads' median: its wheels stick and balance the lateral forces), so the
    turning resistance is sum_i sqrt(...) |x_i - x_m| over the front and rear wheels, against a
    drive moment 6 (T/R) t_w. The command where the two meet is the breakaway command u*."""
    c = params.wheel_centres_static()
    fz = params.static_wheel_loads()
    x, xm = c[:, 0], c[2, 0]
    t_max = params.motor.max_torque_nm

    def margin(u):
        f = u * t_max / params.R
        return 6 * f * params.t_w - np.sum(np.sqrt(np.maximum((mu * fz) ** 2 - f**2, 0.0)) * np.abs(x - xm))

    resistance_free_rolling = np.sum(mu * fz * np.abs(x - xm))
    return brentq(margin, 1e-3, 1.0), resistance_free_rolling


def test_skid_steer_breakaway_agrees_with_coulomb_theory():
    """Below the breakaway command static friction holds the vehicle (theory: no yaw); the tire's
    regularisation lets it creep at most 3 mu F_z v_eps / (C_alpha |x_f - x_m|), the lateral slip
    speed of a front wheel at the edge of adhesion. Above it, it turns at many times that."""
    p = RVAS
    mu = 0.8
    u_star, m_r = _breakaway(p, mu)
    assert 0.6 < u_star < 0.75 and m_r == pytest.approx(6993, rel=1e-3)  # the figures in the note
    c = p.wheel_centres_static()
    creep = 3 * mu * p.static_wheel_loads()[0] * p.tire.v_eps_m_s / (p.tire.cornering_stiffness_n_rad * (c[0, 0] - c[2, 0]))
    rates = {}
    for frac in (0.45, 0.9, 1.2, 1.5):
        u = frac * u_star
        with World(p, FLAT) as w:
            truths = run(w, np.array([-u, u] * 3), 3.0)
        rates[frac] = abs(np.mean([t.angular_velocity[2] for t in truths[-10:]]))
    assert rates[0.45] < creep and rates[0.9] < creep
    assert rates[1.2] > 5 * creep and rates[1.5] > rates[1.2]


def _free_roll_speed(params, grade, f_rr, t):
    """The downhill speed after ``t`` s of rolling from rest, motors off, on a ``grade`` with
    rolling-resistance coefficient ``f_rr``, wheels rolling without slip.

    Per wheel, ``J_w omega_dot = -R F_x + M_rr`` with ``M_rr = -f_rr F_z R fade(omega)`` (``fade``
    ramps over ``|omega| <= omega_eps``, the tire's law); along the slope ``m a = m g sin(phi) +
    sum F_x``, and rolling ``a = R_e omega_dot``. With ``sum F_z = m g cos(phi)``::

        a = g (sin(phi) - f_rr cos(phi) fade) / (1 + 6 J_w / (m R R_e))

    While ``v < v_e = R_e omega_eps`` the fade is ``v / v_e``: ``v = (alpha / beta)(1 - exp(-beta t))``
    with ``alpha = g sin(phi) / k``, ``beta = g f_rr cos(phi) / (k v_e)``, until ``v = v_e`` at
    ``t_1 = -ln(1 - beta v_e / alpha) / beta``; then ``v = v_e + a (t - t_1)`` with the full
    resistance (``k`` the inertia factor above)."""
    phi = math.atan(grade)
    r_e = params.R * params.tire.rolling_radius_ratio
    k = 1 + 6 * params.J_w / (params.m_total * params.R * r_e)
    v_e = r_e * params.tire.omega_eps_rad_s
    alpha = GRAVITY * math.sin(phi) / k
    beta = GRAVITY * f_rr * math.cos(phi) / (k * v_e)
    t_1 = -math.log(1 - beta * v_e / alpha) / beta
    if t <= t_1:
        return alpha / beta * (1 - math.exp(-beta * t))
    return v_e + GRAVITY * (math.sin(phi) - f_rr * math.cos(phi)) / k * (t - t_1)


def test_slope_start_is_at_rest_and_braked_settle_holds():
    """After a reset the vehicle stands on a 10% grade (the brakes held it while it settled), and
    without torque it then rolls downhill (the brakes are released) at the free-rolling speed of
    :func:`_free_roll_speed`: the grade's ``g sin(phi)`` (0.976 m/s^2) less the rolling resistance
    (``f_rr = 0.015``: 0.146 m/s^2), over the wheels' inertia factor 1.076: 0.771 m/s^2, 0.783 m/s
    after 1 s. The simulator is within 1% of it (what the model leaves out: the tires' creep,
    slip ratios of 5e-4, and the chassis settling on its arms after the release); 1% of the speed
    is 6% of the rolling resistance's share, so a doubled resistance (0.66 m/s) fails."""
    spec = TerrainSpec("slope", size=(60.0, 20.0), resolution=1.0, params={"grade": 0.1})
    with World("rvas", spec) as w:
        tr = w.reset(seed=3)
        assert np.linalg.norm(tr.velocity) < 1e-9 and np.linalg.norm(tr.acceleration) < 1e-9
        assert tr.rpy[1] == pytest.approx(-np.arctan(0.1), abs=0.02)
        f_rr = float(np.unique(w.terrain.rolling_resistance)[0])
        assert np.all(w.terrain.rolling_resistance == f_rr) and f_rr == 0.015
        later = run(w, np.zeros(6), 1.0)[-1]
        theory = -_free_roll_speed(w.params, 0.1, f_rr, later.time)
        assert later.velocity[0] == pytest.approx(theory, rel=0.01), f"v_x {later.velocity[0]:.4f}, theory {theory:.4f}"
    env = gym.make("RVAS-Traction-v0", terrain={"kind": "slope", "size": (60.0, 20.0), "resolution": 1.0,
                                                 "params": {"grade": 0.1}})
    try:
        _, info = env.reset(seed=0)
        assert np.linalg.norm(info["truth"]["velocity"]) < 1e-9
    finally:
        env.close()


def _true_overlap(terrain, R, cx, cy, cz, n=2001):
    """The deepest intrusion of the true profile (the terrain's own interpolation) into the wheel's
    disc, sampled every 2R/(n-1) along x in the wheel's (vertical) plane: an oracle independent of
    the kernel's polyline."""
    xs = cx + np.linspace(-R, R, n)
    zs = terrain.height_at(xs, np.full_like(xs, cy))
    return R - np.sqrt((xs - cx) ** 2 + (zs - cz) ** 2).min()


@pytest.mark.parametrize("height", [0.1, 0.2, 0.3])
@pytest.mark.parametrize("command", [0.3, 1.0])
def test_tire_sees_step_corners(height, command):
    """Driving over steps, the contact the kernel computes is the true overlap of the tire with the
    profile, corners included (a +-30 degree ray fan missed the corner and let the tire sink
    49-148 mm into 0.1-0.3 m steps). Tolerance: the oracle's sample spacing R/1000 (0.31 mm)."""
    spec = TerrainSpec("steps", size=(30.0, 8.0), params={"step_height": height, "first_step_x": 2.0,
                                                          "spacing": 4.0, "step_length": 1.5})
    with World("rvas", spec, seed=0) as w:
        t, R, c = w.terrain, w.params.R, w.client
        P = w._P
        worst = 0.0
        in_contact_with_corner = 0
        for _ in range(150):
            tr = w.step(np.full(6, command))
            assert abs(tr.rpy[0]) < 0.01  # straight over the steps: the wheel planes stay vertical
            states = c.getLinkStates(w.body, w.wheel_joints, computeForwardKinematics=1)
            qx, qy, qz, qw = states[0][1]
            axis = (2 * (qx * qy - qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz + qw * qx))
            for st in states:
                cx, cy, cz = st[0]
                d2, *_ = kernel.profile_contact(cx, cy, cz, *axis, R, w._h_map, P[kernel.P_X0], P[kernel.P_Y0],
                                                P[kernel.P_INV_RES], int(P[kernel.P_GNX]), int(P[kernel.P_GNY]))
                pen = R - math.sqrt(d2)
                truth = _true_overlap(t, R, cx, cy, cz)
                if truth > 0 or pen > 0:
                    worst = max(worst, abs(max(pen, 0.0) - max(truth, 0.0)))
                    in_contact_with_corner += abs(t.height_at(cx + R, cy) - t.height_at(cx - R, cy)) > 0.5 * height
        assert in_contact_with_corner > 5  # the drive did meet the steps
        assert worst <= R / 1000


@pytest.mark.parametrize("kwargs, match", [
    ({"physics_hz": 1e9}, "physics_hz"),
    ({"control_hz": True}, "control_hz"),
    ({"privileged": "no"}, "privileged"),
    ({"render_size": (0, 0)}, "render_size"),
])
def test_env_rejects_bad_arguments_at_make(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("RVAS-v0", terrain="flat", **kwargs)


@pytest.mark.parametrize("action, match", [
    (np.zeros((2, 3)), r"shape \(6,\)"),
    (np.zeros((6, 1)), r"shape \(6,\)"),
    (["0.5"] * 6, "6 numbers"),
    ({"FL": 0.5}, "6 numbers"),
])
def test_env_rejects_malformed_actions(action, match):
    env = gym.make("RVAS-v0", terrain="flat").unwrapped
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match=match):
            env.step(action)
        env.step(np.zeros(6))  # and the env still works
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ["RVAS-v0", "RVAS-Traction-v0", "RVAS-SkidSteer-v0"])
@pytest.mark.parametrize("vehicle", ["rvas", "prototype"])
def test_soak_is_clean(env_id, vehicle):
    """A short soak (the benchmark runs 10 minutes each): nothing non-finite, no energy from
    nowhere with the motors off (the chassis's kinetic plus potential energy may only fall, up to
    1e-3 m g R, 4.5 J for the RVAS, of suspension settling), tires never pressed to half their radius."""
    from rvas_gym.experiments.soak import soak

    for command in ("zero", "random"):
        r = soak(env_id, vehicle, command, seconds=3.0, seed=1)
        assert r["non_finite"] == 0
        assert r["worst_tire_deflection_r"] < 0.5
        if command == "zero":
            scale = get_vehicle(vehicle).m_total * GRAVITY * get_vehicle(vehicle).R
            assert r["worst_energy_gain_j"] < 1e-3 * scale


def test_random_episodes_on_every_kind_and_vehicle_stay_finite_and_in_bounds():
    """A small run of the reliability benchmark (which runs 1,000): 24 random-action episodes of 30
    steps over the six terrain kinds and both vehicles, half single, half vector."""
    from rvas_gym.experiments.soak import reliability

    r = reliability(episodes=24, steps=30, num_envs=2)
    assert r["episodes"] == 24
    assert r["non_finite_episodes"] == 0 and r["out_of_bounds_episodes"] == 0, r["examples"]


def _wheel_at_a_step_edge(h_ratio, mu, command, params=None):
    """The kernel's forces on the front-left wheel of the full-size vehicle resting against the edge
    of a step ``h_ratio * R`` high, its centre ``R`` plus 1 mm above the lower ground (so only the
    edge touches), pressed 1 mm into the edge; the other wheels in the air. At rest: no speed, no
    spin, an empty record."""
    from array import array

    params = params or RVAS
    R = params.R
    h = h_ratio * R
    res, nx, ny = 0.01, 200, 60
    x0, y0 = -1.0, -0.3
    xs = x0 + res * np.arange(nx)
    heights = np.where(xs >= 0.0, h, 0.0)[None, :].repeat(ny, axis=0)  # the edge at x = 0
    cz = R + 1e-3
    cx = -math.sqrt((R - 1e-3) ** 2 - (cz - h) ** 2)  # 1 mm from the edge's corner
    up = (0.0, 0.0, 0.0, 1.0)
    far = ((0.0, 0.0, 5.0), up, (0, 0, 0), (0, 0, 0, 1), (0.0, 0.0, 5.0), up, (0, 0, 0), (0, 0, 0))
    wheel = ((cx, 0.0, cz), up, (0, 0, 0), (0, 0, 0, 1), (cx, 0.0, cz), up, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    states = (wheel,) + (far,) * 5
    joints = tuple((0.0, 0.0, (0,) * 6, 0.0) for _ in range(12))
    P = kernel.pack_params(params, 0.002)
    kernel.set_grid(P, x0, y0, res, nx, ny)
    grid = array("d", heights.ravel())
    mu_map = array("d", [mu] * (nx * ny))
    rr = array("d", [0.0] * (nx * ny))
    S = kernel.new_record()
    _, applies, _ = kernel.contact_math(states, joints, [command] + [0.0] * 5, P, S, grid, mu_map, rr,
                                        array("d", [0.0]))
    (i, force, _), = applies
    assert i == 0
    theta = math.acos((cz - h) / (R - 1e-3))  # the contact normal's tilt from vertical, edge to centre
    return np.array(force), theta, S


@settings(max_examples=60, deadline=None)
@given(h_ratio=st.floats(0.05, 0.95))
def test_a_wheel_pushed_against_a_step_needs_its_load_times_tan_theta(h_ratio):
    """Quasi-static climbing force of a wheel at a step of height h (Bekker; Wong, *Theory of Ground
    Vehicles*, the wheel-obstacle problem): the edge's reaction passes through the axle, tilted from
    vertical by theta, cos(theta) = (R - h) / R, so a wheel carrying W is held back by W tan(theta),
    the push it needs to be lifted onto the step. The kernel's force on an undriven wheel at rest
    against an edge points from the corner to the centre: its horizontal part over its vertical part
    is -tan(theta), to rounding."""
    force, theta, _ = _wheel_at_a_step_edge(h_ratio, 0.8, 0.0)
    assert force[2] > 0.0
    assert force[0] / force[2] == pytest.approx(-math.tan(theta), rel=1e-9)
    assert abs(force[1]) < 1e-9 * force[2]


@pytest.mark.parametrize("h_ratio", [0.1, 0.25, 0.5])
def test_a_driven_wheel_climbs_a_step_alone_only_where_mu_exceeds_tan_theta(h_ratio):
    """A driven wheel at a step edge with nothing pushing it: its tire force, tangent to the rim at
    the corner, must carry the whole horizontal balance, f_t cos(theta) >= N sin(theta), and the
    tire holds at most f_t = mu N: it can pull itself onto the step only if mu >= tan(theta). At
    full torque the kernel's resultant points forward (a net pull up the edge) for mu 5% above
    tan(theta) and backward for mu 5% below."""
    _, theta, _ = _wheel_at_a_step_edge(h_ratio, 0.8, 0.0)
    need = math.tan(theta)
    above, _, S = _wheel_at_a_step_edge(h_ratio, 1.05 * need, 1.0)
    below, _, _ = _wheel_at_a_step_edge(h_ratio, 0.95 * need, 1.0)
    assert abs(S[kernel.S_FX]) == pytest.approx(1.05 * need * S[kernel.S_FZ], rel=1e-9)  # at the friction cap
    assert above[0] > 0.0 > below[0]
