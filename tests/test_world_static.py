"""The vehicle at rest: loads, stillness, and the static stance."""

import numpy as np
import pytest

from conftest import SMALL_FLAT, run
from rvas_gym.sim.world import World
from rvas_gym.vehicle import GRAVITY


@pytest.mark.parametrize("vehicle", ["rvas", "prototype"])
def test_at_rest_on_flat(vehicle):
    terrain = SMALL_FLAT if vehicle == "rvas" else SMALL_FLAT.replace(size=(8.0, 3.0), resolution=0.1)
    with World(vehicle, terrain) as w:
        p = w.params
        start = w.truth()
        truths = run(w, np.zeros(6), 10.0)
        end = truths[-1]
        # sum of vertical tire forces carries the whole vehicle's weight within 1%
        for tr in (start, end):
            assert tr.vertical_force.sum() == pytest.approx(p.m_total * GRAVITY, rel=0.01)
            assert tr.contact.all()
        # still: body velocity below 1 mm/s at every control step over 10 s
        speeds = np.array([np.linalg.norm(t.velocity) for t in truths])
        assert speeds.max() < 1e-3
        # no creeping: under 1 mm of travel in 10 s
        assert np.linalg.norm(end.position - start.position) < 1e-3
        # arms at their static angles: a 1% error in a wheel's static load F would move its arm
        # by 0.01 F l_arm |cos theta| / k_s; the stance must be at least that close
        loads = p.static_wheel_loads()
        tol = 0.01 * loads * p.l_arm * np.abs(np.cos(p.theta_static)) / p.k_s
        assert np.all(np.abs(end.arm_angle - p.theta_static) < tol)
        # and each wheel carries its static load within 1%
        np.testing.assert_allclose(end.vertical_force, loads, rtol=0.01)


def test_rest_on_slope_with_wheels_free_rolls_downhill():
    """Motors off, wheels free: on a 10% grade the vehicle must roll down (no hidden static friction
    in the tire model holding it), while the body stays upright on the slope."""
    from rvas_gym.sim.terrain import TerrainSpec

    with World("rvas", TerrainSpec("slope", size=(60.0, 20.0), resolution=1.0, params={"grade": 0.1})) as w:
        x0 = w.truth().position[0]
        tr = run(w, np.zeros(6), 2.0)[-1]
        assert tr.position[0] < x0 - 0.5
        assert abs(tr.rpy[0]) < 1e-3
        assert tr.rpy[1] == pytest.approx(-np.arctan(0.1), abs=0.02)


def test_truth_acceleration_after_reset_is_that_of_a_vehicle_at_rest():
    """After settling, the body's acceleration over the last physics step is that of a vehicle at
    rest (well under 0.05 m/s^2), not a velocity divided by a stale reference."""
    with World("rvas", SMALL_FLAT) as w:
        tr = w.reset(seed=1)
        assert np.linalg.norm(tr.acceleration) < 0.05
