"""RVAS-SoftSoil-v0: the grades and soils it draws, the slip-sinkage it runs on, and what degenerate
controllers earn against the heuristic."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rvas_gym  # noqa: F401 - registers the ids
from rvas_gym.envs import tasks

TASK = tasks.TASKS["soft_soil"]


def test_the_task_draws_soft_soils_on_grades_of_up_to_30_percent_with_slip_sinkage():
    """Over 60 draws: every terrain is a slope of dry sand (grade <= 10%), sandy loam or clayey soil
    (<= 30%), with slip-sinkage on the 0.1 m grid the ruts need; all three soils and grades from 0
    to 30% come up."""
    rng = np.random.default_rng(0)
    soils, grades = set(), set()
    for _ in range(60):
        spec = tasks.terrain_for(TASK, rng, 1.0)
        assert spec.kind == "slope" and spec.sinkage == "slip" and spec.resolution == 0.1
        grade = spec.params["grade"]
        assert 0.0 <= grade <= (0.1 if spec.soil == "dry_sand" else 0.3)
        soils.add(spec.soil)
        grades.add(grade)
    assert soils == {"dry_sand", "sandy_loam", "clayey_soil"}
    assert min(grades) == 0.0 and max(grades) == 0.3


def test_the_env_runs_on_the_soil_and_the_wheels_sink():
    """After a second of the heuristic's drive every wheel on the ground has sunk at least Bekker's
    static sinkage at its load, and the truth's sinkage is what the kernel keeps."""
    from rvas_gym.controllers import make_controller
    from rvas_gym.models.soil import soil_constants, static_sinkage

    env = gym.make("RVAS-SoftSoil-v0")
    try:
        obs, info = env.reset(seed=10_001)
        ctrl = make_controller("friction_circle", env)
        for _ in range(50):
            obs, _, _, _, info = env.step(ctrl.act(obs, info))
        u = env.unwrapped
        soil = u.world.terrain.soil
        c = soil_constants(soil, u.params.wheel_width, u.params.R)
        tr = info["truth"]
        z0 = np.array([static_sinkage(c, f) for f in tr["vertical_force"]])
        assert np.all(np.asarray(tr["sinkage"]) >= z0 * (1 - 1e-12)) and np.all(z0 > 0.005)
    finally:
        env.close()


def _episode(env, policy, seed):
    from rvas_gym.controllers import make_controller

    ctrl = make_controller("friction_circle", env) if policy == "heuristic" else None
    obs, info = env.reset(seed=seed)
    x0 = info["truth"]["position"][0]
    ret = 0.0
    while True:
        a = ctrl.act(obs, info) if ctrl is not None else {
            "still": np.zeros(6),
            "spin": np.array([1.0, -1.0] * 3),  # left forward, right back: turning in place
            "dig": np.ones(6),                  # full torque everywhere: the wheels dig in
            "off": np.array([1.0, 0.3] * 3),    # a curve off the terrain's side
        }[policy]
        obs, r, term, trunc, info = env.step(a)
        ret += r
        if term or trunc:
            return ret, info["truth"]["position"][0] - x0


@pytest.mark.parametrize("seed", [10_000, 10_001])
def test_standing_spinning_or_driving_off_earn_less_than_the_heuristic(seed):
    """On two test episodes (level clayey soil and level sandy loam): standing still, spinning the
    wheels in place and curving off the terrain all earn less than the friction-circle heuristic,
    which makes progress (spinning makes none forward). On the clayey soil full torque on every wheel digs the wheels in (less
    than a third of the heuristic's progress, and less return); on the sandy loam it does not (it
    goes further than the heuristic: the headroom the oracle measures)."""
    env = gym.make("RVAS-SoftSoil-v0")
    try:
        h, h_dx = _episode(env, "heuristic", seed)
        others = {p: _episode(env, p, seed) for p in ("still", "spin", "off")}
        dig, dig_dx = _episode(env, "dig", seed) if seed == 10_000 else (None, None)
    finally:
        env.close()
    # turning on the spot makes no progress: on the level sandy loam the dug-in vehicle drifts back
    # 2.2 m while it turns, the same for either sense of the turn
    assert h_dx > 5.0 and others["spin"][1] < 1.0
    assert max(r for r, _ in others.values()) < h, (h, others)
    if dig is not None:
        assert dig_dx < h_dx / 3 and dig < h


# ---------------------------------------------------------------------------- slip-sinkage and ruts in the simulator
def _drive(resolution, seconds, command, physics_dt=0.002, size=(40.0, 10.0), pose=None, soil="dry_sand"):
    """The full-size vehicle on level soil with slip-sinkage at ``resolution``: its truth every
    control step under a constant ``command``, from the settled start on, and its wheels' centres
    (x, y) at the end."""
    from rvas_gym.sim.terrain import TerrainSpec
    from rvas_gym.sim.world import World

    spec = TerrainSpec("flat", size=size, resolution=resolution, soil=soil, sinkage="slip")
    with World("rvas", spec, seed=1, physics_dt=physics_dt) as w:
        if pose is not None:
            w.reset(pose=pose)
        rows = [w.truth()] + [w.step(np.asarray(command, float)) for _ in range(int(round(seconds / 0.02)))]
        centres = [s[0][:2] for s in w._client.getLinkStates(w.body, w.wheel_joints)]
        return rows, centres, w


@pytest.mark.xfail(strict=True, reason="known defect of the rut model: the first pass's length depends on the "
                   "grid (the ruts are read and written max(L/2, 1.5 cells) from the contact, so a coarser grid "
                   "lets the following wheels reach the front wheels' ruts sooner)")
def test_the_distance_driven_on_slip_sinkage_soil_does_not_depend_on_the_rut_grid():
    """Dry sand, 20% torque on every wheel for 8 s, from rest: on the task's 0.1 m grid the vehicle
    covers the distance it covers on a 0.05 m grid to 10%, twice what the next halving of the cell
    changes (2.46 m at 0.05 m, 2.35 m at 0.025 m): where the following wheels meet the front wheels'
    ruts, which ends the crawl of the first pass, is a matter of the wheelbase and the contact
    length, not of the cell size."""
    dx = {}
    for res in (0.05, 0.1):
        rows, _, _ = _drive(res, 8.0, [0.2] * 6)
        dx[res] = rows[-1].position[0] - rows[0].position[0]
    assert dx[0.1] == pytest.approx(dx[0.05], rel=0.1), dx


@pytest.mark.xfail(strict=True, reason="known defect of the rut model: a wheel writes only the cells at its "
                   "contact's rear each substep, so its rut has gaps where it crosses more than a cell per substep "
                   "(not on the task's grid and substep, 0.1 m and 2 ms)")
def test_the_ruts_hold_when_a_wheel_crosses_more_than_a_cell_per_substep():
    """Dry sand, 40% torque, on a 1 cm grid with 10 ms substeps (the vehicle at about 2 m/s goes two
    cells a substep): over the last 2 s of 6 s Newton along the heading still gives the
    multi-pass compaction resistance, each side paying only for its deepest wheel, to 0.5% (as on
    the task's grid; tests/test_soil.py), because every wheel's rut is continuous along its track."""
    from rvas_gym.models.soil import SOILS, soil_constants
    from rvas_gym.vehicle import RVAS

    rows, _, _ = _drive(0.01, 6.0, [0.4] * 6, physics_dt=0.01, size=(24.0, 8.0))
    rows = [tr for tr in rows if tr.time > 4.0]
    assert np.mean([tr.velocity[0] for tr in rows]) * 0.01 > 0.01  # more than a cell per substep
    c = soil_constants(SOILS["dry_sand"], RVAS.wheel_width, RVAS.R)
    z = np.array([tr.sinkage for tr in rows]).mean(0)
    resistance = np.mean([tr.longitudinal_force.sum() - RVAS.m_total * tr.acceleration[0] for tr in rows])
    multipass = sum(c[2] * z[[side, 2 + side, 4 + side]].max() ** c[3] for side in (0, 1))
    assert resistance == pytest.approx(multipass, rel=5e-3)


def test_a_vehicle_that_has_only_stood_still_left_no_rut_ahead_of_its_wheels():
    """After the settle at reset (1 s at rest, wheels braked) the soil ahead of every wheel is
    untouched: the rut node each wheel reads to start forward (kernel.rut_cells, the soil it is
    about to press) holds no rut, so a wheel never reads a rut of its own."""
    from rvas_gym.sim import kernel

    rows, centres, w = _drive(0.1, 0.0, [0.0] * 6)
    for i, centre in enumerate(centres):
        z = rows[-1].sinkage[i]
        length = kernel.contact_length(w.params.R, w.params.tire.contact_half_length_m, z)
        front, _ = kernel.rut_cells(w._P, centre, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), 1.0, length)
        assert w._rut[front] == 0.0, (i, w._rut[front], z)


def test_a_wheel_spinning_in_place_sinks_no_deeper_than_its_radius():
    """Turning in place on dry sand (left wheels full forward, right full back) for 6 s the left
    wheels dig in (slip about 1), but no wheel sinks past its own axle: the sinkage stays below the
    wheel's radius, where the contact-length law sqrt(2 R z) still describes an arc of the rim."""
    from rvas_gym.vehicle import RVAS

    rows, _, _ = _drive(0.1, 6.0, [1.0, -1.0] * 3, size=(40.0, 40.0), pose=(0.0, 0.0, 0.0))
    deepest = np.max([tr.sinkage for tr in rows], axis=0)
    assert deepest[[0, 2, 4]].min() > 3.0 * np.max([tr.sinkage for tr in rows[:2]])  # they dug in
    assert deepest.max() <= RVAS.R, deepest
