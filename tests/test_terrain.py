"""Terrain generators: seeded, sized for an episode, and faithful once inside PyBullet."""

import numpy as np
import pytest

from rvas_gym.sim.terrain import SURFACES, TERRAIN_KINDS, TerrainSpec, generate
from rvas_gym.vehicle import RVAS


@pytest.mark.parametrize("kind", sorted(TERRAIN_KINDS))
def test_seeded_and_deterministic(kind):
    a, b = generate(kind, seed=7), generate(kind, seed=7)
    np.testing.assert_array_equal(a.heights, b.heights)
    np.testing.assert_array_equal(a.mu, b.mu)
    np.testing.assert_array_equal(a.rolling_resistance, b.rolling_resistance)
    assert np.all(np.isfinite(a.heights)) and np.all(a.mu > 0) and np.all(a.rolling_resistance > 0)


@pytest.mark.parametrize("kind", ["flat", "rough", "offroad", "split_mu", "slope"])
def test_long_enough_for_30_s_at_top_speed(kind):
    t = generate(kind, seed=0)
    top_speed = RVAS.motor.max_speed_rad_s * RVAS.R
    x_min, x_max, _, _ = t.extent
    assert x_max - t.start_xy[0] > 30.0 * top_speed + 5.0


def test_rough_amplitude_and_seed_dependence():
    a = generate(TerrainSpec("rough", params={"amplitude": 0.08}), seed=1)
    b = generate(TerrainSpec("rough", params={"amplitude": 0.08}), seed=2)
    assert a.heights.std() == pytest.approx(0.08, rel=1e-9)
    assert not np.array_equal(a.heights, b.heights)


def test_offroad_patches_are_slippery_and_draggy():
    t = generate("offroad", seed=0)
    mu, rr = t.mu.ravel(), t.rolling_resistance.ravel()
    kinds = {(round(m, 3), round(r, 3)) for m, r in zip(mu, rr)}
    assert kinds == {tuple(v) for v in SURFACES.values()}
    patch = mu < SURFACES["pavement"][0]
    assert 0.3 < patch.mean() < 0.6
    assert np.all(rr[patch] > SURFACES["pavement"][1])


def test_split_mu_sides_and_slope_grade():
    t = generate(TerrainSpec("split_mu", params={"mu_left": 0.9, "mu_right": 0.1}))
    assert t.mu_at(0.0, 1.0) == 0.9 and t.mu_at(0.0, -1.0) == 0.1
    s = generate(TerrainSpec("slope", params={"grade": 0.2}))
    assert s.height_at(10.0, 0.0) - s.height_at(0.0, 0.0) == pytest.approx(2.0)


def test_steps_are_discrete_obstacles():
    t = generate(TerrainSpec("steps", params={"step_height": 0.08}))
    assert set(np.unique(t.heights)) == {0.0, 0.08}


@pytest.mark.parametrize(
    "spec, match",
    [
        (dict(kind="lava"), "unknown terrain"),
        (dict(kind="rough", params={"amplitud": 0.1}), "unknown parameter"),
        (dict(kind="flat", size=(-1.0, 5.0)), "positive"),
        (dict(kind="flat", resolution=0.0), "resolution"),
        (dict(kind="flat", params={"mu": 3.0}), "mu"),
        (dict(kind="rough", size=(5000.0, 5000.0), resolution=0.1), "cells"),
    ],
)
def test_bad_specs_raise(spec, match):
    with pytest.raises(ValueError, match=match):
        TerrainSpec(**spec)
