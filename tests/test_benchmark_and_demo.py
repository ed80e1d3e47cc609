"""The benchmark script and the demo run end to end and report what they promise."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from conftest import SMALL_FLAT
from rvas_gym import demo
from rvas_gym.sim.world import World

ROOT = Path(__file__).resolve().parents[1]


def test_benchmark_physics_suite_writes_its_ratio(tmp_path):
    out = tmp_path / "bench.json"
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "benchmark.py"), "--suite", "physics", "--repeats", "1",
         "--substeps", "100", "--json", str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())["physics"]
    assert 0.0 < res["ratio_to_floor"] < 1.5
    assert res["substeps_per_s"] > 0 and res["floor_substeps_per_s"] > 0
    assert res["terrain_shape_reused"] == 3
    assert "ratio_to_floor" in r.stdout


def test_demo_drives_and_reports():
    s = demo.drive(seconds=2.0, speed=2.0, terrain="flat", progress=False)
    assert 1.0 < s["distance_m"] < 4.0
    assert s["real_time_factor"] > 0
    text = demo.format_summary(s)
    assert "distance covered" in text and "real-time factor" in text and "mean slip ratio" in text


def test_render_gives_an_rgb_frame_of_the_vehicle():
    with World("rvas", SMALL_FLAT) as w:
        img = w.render(160, 120)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    # the orange chassis is in the picture
    orange = (img[..., 0] > 180) & (img[..., 1] > 90) & (img[..., 1] < 170) & (img[..., 2] < 60)
    assert orange.sum() > 100
