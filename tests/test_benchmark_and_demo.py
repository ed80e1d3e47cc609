"""The benchmark, the paper's reproduction, the evaluation and the demo run end to end and report
what they promise; their console commands are installed."""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import SMALL_FLAT, SMALL_ROUGH
from rvas_gym.experiments import benchmark, demo
from rvas_gym.sim import client as sim_client
from rvas_gym.sim.patch import triangulated_heights
from rvas_gym.sim.world import World

ROOT = Path(__file__).resolve().parents[1]


def test_benchmark_physics_suite_writes_its_ratio(tmp_path):
    out = tmp_path / "bench.json"
    r = subprocess.run(
        [sys.executable, "-m", "rvas_gym.experiments.benchmark", "--suite", "physics", "--repeats", "3",
         "--substeps", "100", "--json", str(out)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())["physics"]
    # a ratio of two timings: finite and positive (the benchmark reports it; tests assert no timings)
    assert np.isfinite(res["ratio_to_floor"]) and res["ratio_to_floor"] > 0.0
    assert res["substeps_per_s"] > 0 and res["floor_substeps_per_s"] > 0
    assert res["collision_patch_cells"] == 81 * 81 and res["collision_patch_refill_s"] > 0
    assert res["kernel"] in ("c", "python")
    assert "ratio_to_floor" in r.stdout and "kernel" in r.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench.json"]  # nothing written beside it


@pytest.mark.parametrize("command", ["rvas-benchmark", "rvas-paper", "rvas-evaluate"])
def test_console_commands_are_installed(command):
    bindir = Path(sys.executable).parent
    exe = shutil.which(command, path=str(bindir))
    assert exe is not None, (f"console command {command!r} not found in {bindir}: reinstall the package "
                             "(`pip install -e \".[train,dev]\"` or `make install`) to create it")
    r = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("usage:")


def test_demo_drives_and_reports():
    s = demo.drive(seconds=2.0, speed=2.0, terrain="flat", progress=False)
    assert 1.0 < s["distance_m"] < 4.0
    assert s["real_time_factor"] > 0
    text = demo.format_summary(s)
    assert "distance covered" in text and "real-time factor" in text and "mean slip ratio" in text


def _assert_a_frame_of_the_vehicle(img, renderer: str) -> None:
    """A 160 x 120 RGB frame with a picture in it (not one colour, not a few) and the orange
    chassis in view (more than 100 of its pixels)."""
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8, (renderer, img.shape, img.dtype)
    colours = len(np.unique(img.reshape(-1, 3), axis=0))
    assert colours > 10, f"{renderer}: a frame of {colours} colours"
    orange = (img[..., 0] > 180) & (img[..., 1] > 90) & (img[..., 1] < 170) & (img[..., 2] < 60)
    assert orange.sum() > 100, f"{renderer}: {orange.sum()} chassis pixels"


def test_render_gives_an_rgb_frame_of_the_vehicle():
    """The default renderer (the TinyRenderer) draws the vehicle."""
    with World("rvas", SMALL_FLAT) as w:
        assert w.renderer == "tiny"
        img = w.render(160, 120)
    _assert_a_frame_of_the_vehicle(img, "tiny")


def test_render_draws_a_coarse_ground_that_follows_the_patch_without_new_shapes():
    """Renders draw the terrain as coarse heightfield tiles over the collision patch (the patch's own
    is not drawn): the ground's colour fills the lower half of the frame, and after the vehicle is
    placed elsewhere the same bodies are refilled around the new patch centre (no new body or
    shape: PyBullet never frees one)."""
    with World("rvas", SMALL_ROUGH) as w:
        img = w.render(160, 120)
        ground = (np.abs(img[..., 0].astype(int) - img[..., 2]) > 10) & (img[..., 0] < 200)  # brownish, not sky
        assert ground[60:].mean() > 0.5
        first = w._visual_key[1]
        tiles, bodies = list(w._visual_bodies), w.client.getNumBodies()
        assert first == w._patch_centre
        w.place(w.terrain.x0 + 0.8 * (w.terrain.heights.shape[1] - 1) * w.terrain.resolution, w.terrain.y0 + 4.0)
        w.render(160, 120)
        assert w._visual_key[1] == w._patch_centre != first
        assert w._visual_bodies == tiles and w.client.getNumBodies() == bodies


def _drawn_ground_error(w: World) -> tuple[float, float]:
    """Largest gap between the rendered ground and the terrain's surface at the coarse mesh's
    nodes, m, found by ray casts against the tiles (made hittable, the collision patch moved aside,
    both put back), and the share of the patch's square the tiles cover."""
    c = w.client
    res = w.render_resolution * w.params.terrain_scale
    cx, cy = w._patch_centre
    half = 0.5 * w.collision_patch
    g = np.arange(-half, half + 1e-9, res)
    xs, ys = np.meshgrid(np.round((cx + g) / res) * res, np.round((cy + g) / res) * res)
    xs, ys = xs.ravel(), ys.ravel()
    inside = (np.abs(xs - cx) <= half - res) & (np.abs(ys - cy) <= half - res)
    xs, ys = xs[inside] + 1e-6, ys[inside] + 1e-6  # off the tiles' shared edges, which a ray can slip through
    tiles = [b for b, _ in w._visual_bodies]
    pos, orn = c.getBasePositionAndOrientation(w._terrain_body)
    c.resetBasePositionAndOrientation(w._terrain_body, [pos[0] + 1e4, pos[1], pos[2]], orn)
    for b in tiles:
        c.setCollisionFilterGroupMask(b, -1, -1, -1)
    try:
        hits = c.rayTestBatch([[x, y, 1e3] for x, y in zip(xs, ys)], [[x, y, -1e3] for x, y in zip(xs, ys)])
    finally:
        for b in tiles:
            c.setCollisionFilterGroupMask(b, -1, 0, 0)
        c.resetBasePositionAndOrientation(w._terrain_body, pos, orn)
    hit = np.array([h[0] in tiles for h in hits])
    z = np.array([h[3][2] for h in hits])
    truth = triangulated_heights(w.terrain, xs, ys)
    return float(np.max(np.abs(z[hit] - truth[hit]))), float(hit.mean())


@pytest.mark.parametrize("terrain", [SMALL_ROUGH, {"kind": "steps", "params": {"step_height": 0.2}},
                                     {"kind": "slope", "params": {"grade": 0.3}}])
def test_the_rendered_ground_lies_on_the_terrain_after_every_refill(terrain):
    """The drawn ground meets the terrain at its mesh nodes, to float precision, over the whole patch
    square, at the first fill and after refills elsewhere. Bullet draws a heightfield about the
    middle of its first fill's height bounds: a ground filled once with the terrain's own heights
    was drawn that middle off for the world's life (up to 4.4 cm on six of the traction task's test episodes)."""
    with World("rvas", terrain, seed=3) as w:
        t = w.terrain
        span_x = (t.heights.shape[1] - 1) * t.resolution
        for fx in (0.25, 0.5, 0.75):
            w.place(t.x0 + fx * span_x, t.y0 + 0.5 * (t.heights.shape[0] - 1) * t.resolution)
            w.render(32, 24)
            err, covered = _drawn_ground_error(w)
            assert covered == 1.0
            # float32 heights in Bullet's heightfield (1e-7 m here) and the rays' 1e-6 m nudge off the
            # nodes along the coarse mesh's slope (at most 0.5, across a step): 5e-7 m at the worst
            assert err < 2e-6


def test_headless_renders_have_no_collision_heightfield_to_draw():
    """Headless, the renderers must not draw the collision patch's fine heightfield under the coarse
    ground (hidden by alpha 0 it still cost EGL a full-screen pass): the patch body's only visual
    is a buried 1 mm sphere, so moving that body away leaves the frame pixel for pixel the same."""
    with World("rvas", SMALL_ROUGH) as w:
        shapes = w.client.getVisualShapeData(w._terrain_body)
        assert [s[2] for s in shapes] == [pb.GEOM_SPHERE] and shapes[0][3][0] == pytest.approx(1e-3)
        before = w.render(160, 120)
        pos, orn = w.client.getBasePositionAndOrientation(w._terrain_body)
        w.client.resetBasePositionAndOrientation(w._terrain_body, [pos[0] + 1e3, pos[1], pos[2]], orn)
        after = w.render(160, 120)
    np.testing.assert_array_equal(before, after)


def test_reproduce_paper_writes_its_report(tmp_path):
    r = subprocess.run([sys.executable, "-m", "rvas_gym.experiments.paper", "--out", str(tmp_path), "--runs", "1"],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    report = (tmp_path / "report.md").read_text()
    for heading in ("scenario 1", "scenarios 2-5", "Section 5.1", "Section 5.2", "Section 5.3"):
        assert heading in report
    for size, paper in ((3, "1.0"), (10, "0.25")):
        assert f"| {size} | " in report and paper in report
    for fig in ("fig09_scenario1_wheel_states.png", "fig10_scenario1_force.png", "fig11_step_sizes.png",
                "fig13_states.png", "fig15_18_slip.png", "fig20_kt.png"):
        assert (tmp_path / fig).stat().st_size > 10_000


def test_estimator_suite_reports_every_quantity():
    res = benchmark.suite_estimator(seconds=3.0)
    assert res["kernel"] in ("c", "python")
    for terrain in ("flat", "rough", "offroad"):
        for q in ("slip_ratio", "slip_angle", "longitudinal_force", "lateral_force", "vertical_force", "velocity"):
            assert np.isfinite(res[terrain][q]["rmse"])
        assert 0.0 <= res[terrain]["wheel_filter_nis_in_95_band"] <= 1.0
        # the paper's claim, at equal noise: the Kalman filter lags the moving average by far less
        assert res[terrain]["lag_kalman_s"] * 2 <= res[terrain]["lag_moving_average_s"]
    assert res["estimator_share_of_physics"] > 0


def test_env_suite_reports_rates():
    res = benchmark.suite_env(repeats=1, steps=30)
    assert res["steps_per_s"] > 0 and res["physics_floor_steps_per_s"] > 0
    assert res["control_dt"] == pytest.approx(0.02)  # defaults: 50 Hz control
    assert res["kernel"] in ("c", "python")


def test_render_suite_times_each_renderer_against_its_empty_scene():
    """The render suite reports, per renderer that loads, a frame time and its floor from the same
    run, with the ratio between them; the TinyRenderer is built into PyBullet and always reports.
    Each renderer the suite timed draws a real frame of the vehicle, and ``renderer="auto"`` draws
    one with EGL where it loads, else with the TinyRenderer (printed: which ran, and why)."""
    res = benchmark.suite_render(frames=3, size=(64, 48))
    assert res["size"] == "64x48"
    timed = []
    for name in ("egl", "tiny"):
        r = res[name]
        if name == "egl" and isinstance(r, str):
            assert "not available" in r
            print(f"render suite: EGL {r}")
            continue
        assert 0 < r["empty_scene_ms"] and 0 < r["frame_ms"] < 10_000
        assert r["ratio_to_floor"] == pytest.approx(r["empty_scene_ms"] / r["frame_ms"])
        assert r["frames_per_s"] == pytest.approx(1e3 / r["frame_ms"])
        timed.append(name)
    for name in timed:
        with World("rvas", SMALL_FLAT, renderer=name) as w:
            assert w.renderer == name
            _assert_a_frame_of_the_vehicle(w.render(160, 120), name)
    with World("rvas", SMALL_FLAT, renderer="auto") as w:
        print(f"renderer='auto' ran {w.renderer}" + ("" if w.renderer == "egl" else
                                                     ": PyBullet's EGL plugin did not load here"))
        assert w.renderer == ("egl" if "egl" in timed else "tiny")
        _assert_a_frame_of_the_vehicle(w.render(160, 120), w.renderer)


def test_without_egl_auto_falls_back_to_a_tinyrenderer_frame(monkeypatch):
    """Where the EGL plugin does not load (forced here, whatever this machine has):
    ``renderer="auto"`` falls back to the TinyRenderer and draws the vehicle with it,
    ``renderer="egl"`` is refused by name, and the render suite says EGL is not available."""
    monkeypatch.setattr(sim_client, "load_egl_plugin", lambda client: -1)
    with World("rvas", SMALL_FLAT, renderer="auto") as w:
        assert w.renderer == "tiny"
        _assert_a_frame_of_the_vehicle(w.render(160, 120), "tiny (the fallback)")
    with pytest.raises(ValueError, match="renderer='egl': PyBullet's EGL plugin did not load here"):
        World("rvas", SMALL_FLAT, renderer="egl")
    assert "not available" in benchmark.suite_render(frames=1, size=(32, 24))["egl"]


def test_env_suite_runs_and_reports_the_kernel_asked_for():
    res = benchmark.suite_env(repeats=1, steps=5, kernel="python")
    assert res["kernel"] == "python"
    assert res["steps_per_s"] > 0


def test_soak_runs_the_kernel_asked_for():
    from rvas_gym.experiments.soak import soak

    r = soak("RVAS-v0", "rvas", "zero", seconds=0.1, kernel="python")
    assert r["kernel"] == "python" and r["non_finite"] == 0


def test_evaluate_cli_writes_table_and_plots(tmp_path):
    r = subprocess.run([sys.executable, "-m", "rvas_gym.experiments.evaluate", "--controllers", "friction_circle", "equal_torque",
                        "--episodes", "2", "--max-steps", "40", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    table = (tmp_path / "evaluation.md").read_text()
    assert "| friction_circle |" in table and "| equal_torque |" in table and "95% bootstrap interval" in table
    assert re.search(r"\| friction_circle \| -?[0-9.]+ \[-?[0-9.]+, -?[0-9.]+\] \|", table), table
    assert "speed RMSE" in r.stdout
    assert (tmp_path / "metrics.png").stat().st_size > 5000
    assert (tmp_path / "trace_friction_circle.png").stat().st_size > 5000
    bad = subprocess.run([sys.executable, "-m", "rvas_gym.experiments.evaluate", "--controllers", "nope", "--episodes", "1"],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert bad.returncode != 0 and "unknown controller" in bad.stderr


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(0.0, 1e6, allow_subnormal=True), min_size=1, max_size=8), min_size=1, max_size=4))
def test_bootstrap_intervals_lie_inside_the_data_and_hold_the_mean_of_group_means(groups):
    """The interval of a non-negative metric never goes below zero (nor outside the data's range),
    and it holds the point estimate: the mean over groups of each group's mean."""
    from rvas_gym.experiments.harness import bootstrap_ci

    mean, lo, hi = bootstrap_ci(groups)
    flat = [v for g in groups for v in g]
    assert mean == pytest.approx(np.mean([np.mean(g) for g in groups]), rel=1e-12, abs=1e-300)
    if len(flat) < 2:
        assert np.isnan(lo) and np.isnan(hi)
    else:
        tol = 1e-9 * max(flat)
        assert min(flat) - tol <= lo <= hi <= max(flat) + tol


def test_evaluate_drives_a_trained_policy_in_the_modes_it_was_trained_in():
    """The shipped traction agent was trained with action_mode='residual': rvas-evaluate builds its
    env so (the default torque env would refuse it), the baselines keep the default env, and the
    policy's row gets a short label."""
    from rvas_gym.controllers import controller_modes
    from rvas_gym.experiments.evaluate import evaluate

    assert controller_modes("agent", "RVAS-Traction-v0")["action_mode"] == "residual"
    assert controller_modes("friction_circle", "RVAS-Traction-v0") == {}
    res = evaluate(["friction_circle", "agent"], "RVAS-Traction-v0", episodes=1, max_steps=20, progress=False)
    assert list(res) == ["friction_circle", "sb3:RVAS-Traction-v0/ppo"]
    assert all(np.isfinite(r["return"][0]) for r in res.values())


def test_make_demo_evaluates_every_shipped_agent_against_the_three_controllers(tmp_path):
    """What `make demo` runs (`rvas-evaluate --shipped`), cut to one 10-step episode: every agent in
    rvas_gym/agents/ gets a row beside the heuristic and the two baselines, on its own env id."""
    from rvas_gym.experiments.evaluate import evaluate_shipped, shipped_agents

    agents = shipped_agents()
    assert ("RVAS-Traction-v0", "ppo") in agents
    res = evaluate_shipped(episodes=1, max_steps=10, out=tmp_path, progress=False)
    assert sorted(res) == sorted({a[0] for a in agents})
    for env_id, rows in res.items():
        assert list(rows)[1:] == ["friction_circle", "equal_torque", "slip_pi"]
        assert list(rows)[0].startswith(f"sb3:{env_id}/")
        assert (tmp_path / env_id / "evaluation.md").is_file()


def test_evaluate_writes_one_video_per_controller(tmp_path):
    """--video: Gymnasium's RecordVideo writes each controller's first episode as an MP4 at the
    env's size, a frame per step (12 steps: 12 frames, or 13 with the reset's)."""
    pytest.importorskip("moviepy", reason="videos need moviepy (pip install 'rvas-gym[train]')")
    from rvas_gym.experiments.evaluate import evaluate

    evaluate(["friction_circle", "equal_torque"], "RVAS-v0", episodes=1, max_steps=12, progress=False, video=tmp_path)
    files = sorted(p.name for p in tmp_path.glob("*.mp4"))
    assert files == ["equal_torque-episode-0.mp4", "friction_circle-episode-0.mp4"]
    from moviepy import VideoFileClip

    with VideoFileClip(str(tmp_path / files[1])) as clip:
        assert clip.size == [480, 360]
        assert clip.fps == 50 and sum(1 for _ in clip.iter_frames()) in (12, 13)
    from rvas_gym.experiments.evaluate import side_by_side

    both = side_by_side([tmp_path / f for f in files], tmp_path / "both.mp4")
    with VideoFileClip(str(both)) as clip:
        assert clip.size == [960, 360]


def test_shipped_videos_put_the_agent_beside_the_heuristic(tmp_path):
    """``make videos`` (``--shipped-videos``): one side-by-side MP4 per shipped agent, twice the env's
    width, named by its env id; an env id without a shipped agent is refused."""
    pytest.importorskip("moviepy", reason="videos need moviepy (pip install 'rvas-gym[train]')")
    from moviepy import VideoFileClip

    from rvas_gym.experiments.evaluate import shipped_videos

    (path,) = shipped_videos(tmp_path, max_steps=10, env_ids=["RVAS-Traction-v0"])
    assert path == tmp_path / "RVAS-Traction-v0-agent-vs-heuristic.mp4"
    with VideoFileClip(str(path)) as clip:
        assert clip.size == [960, 360]
    with pytest.raises(ValueError, match="no shipped agent"):
        shipped_videos(tmp_path, max_steps=10, env_ids=["RVAS-Nope-v0"])


def test_cornering_suite_reports_both_methods():
    res = benchmark.suite_cornering(seconds=3.0)
    for terrain in ("flat", "rough", "offroad"):
        for method in ("lateral", "yaw", "ukf"):
            r = res[terrain][method]
            assert r["c_alpha_end"] > 0 and np.isfinite(r["lateral_force_rmse_over_rms"])


def test_estimator_report_writes_a_plot_per_quantity(tmp_path):
    from rvas_gym.experiments import estimator_report

    d = estimator_report.drive(seconds=2.0)
    res = estimator_report.figures(d)
    paths = estimator_report.plot(d, res, tmp_path)
    assert {p.stem for p in paths} == set(estimator_report.QUANTITIES)
    assert all(p.stat().st_size > 10_000 for p in paths)
    for name in ("default", "yaw"):
        assert all(np.isfinite(s["rmse"]) and s["truth_rms"] > 0 for s in res[name].values())


def test_the_task_error_budget_compares_what_the_controllers_read_with_the_truth(tmp_path):
    """estimator_report on a task: every quantity's error is estimate minus truth at the same step
    (the statistics recomputed from the recorded arrays), the truth's grip is the soil's, and a plot
    per quantity is written."""
    from rvas_gym.experiments import estimator_report
    from rvas_gym.estimation.metrics import error_stats

    d = estimator_report.task_drive("RVAS-SoftSoil-v0", episodes=1, max_steps=80)
    res = estimator_report.task_figures(d)
    late = d["time"] > 1.0
    assert late.sum() == 30
    for q in estimator_report.TASK_QUANTITIES:
        assert d["truth"][q].shape == d["estimate"][q].shape == (80, 6)
        assert res[q]["rmse"] == pytest.approx(error_stats((d["estimate"][q] - d["truth"][q])[late])["rmse"])
        assert res[q]["rmse"] > 0.0  # an estimate, not the truth copied
    assert res["vertical_force"]["rmse_over_static_load"] == pytest.approx(res["vertical_force"]["rmse"] / d["static_load"])
    assert np.all(d["truth"]["friction"] < 0.8)  # the soil's strength caps the grip below the surface's mu
    paths = estimator_report.task_plot(d, res, tmp_path)
    assert {p.stem for p in paths} == set(estimator_report.TASK_QUANTITIES) and all(p.stat().st_size > 0 for p in paths)


def test_oracle_suite_reports_the_oracles_cost_against_the_heuristic():
    """The oracle simulates ``samples x iterations x horizon / replan`` vehicle-steps per control
    step (160 at its defaults) and costs more per step than the heuristic; the climbing task's env
    step is reported against RVAS-v0's."""
    res = benchmark.suite_oracle(steps=5)
    assert res["oracle_vehicle_steps_per_step"] == pytest.approx(16 * 2 * 25 / 5)
    assert res["oracle_over_heuristic"] > 1.0
    assert res["climb_over_rvas_v0"] > 0 and res["oracle_s_per_750_step_episode"] == pytest.approx(
        750 * res["oracle_s_per_step"])


def test_a_fault_case_reports_the_errors_it_caused():
    """Ten seconds of RVAS-Traction-v0 under the heuristic: a ground speed stuck at 0 from 2 s for
    2 s is reported with the worst v_x error in the 2 s after it, and a fault-free run has none."""
    faulty = benchmark.fault_case("RVAS-Traction-v0", {"ground_speed": {"stuck_at": 0.0, "start": 2.0, "duration": 2.0}},
                                  seeds=(10_000,), steps=300)
    clean = benchmark.fault_case("RVAS-Traction-v0", None, seeds=(10_000,), steps=300)
    assert "vx_max_abs_error_2s_after" in faulty and "vx_max_abs_error_2s_after" not in clean
    assert clean["vx_rmse"] < 0.1 and faulty["vx_rmse"] < 0.2
    assert set(benchmark.FAULT_CASES) >= {"none", "traction: ground speed stuck at 0 for 3 s at 6 s"}
