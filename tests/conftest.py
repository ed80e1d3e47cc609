import numpy as np
import pytest

from rvas_gym.sim.terrain import TerrainSpec

SMALL_FLAT = TerrainSpec("flat", size=(60.0, 20.0), resolution=1.0)


@pytest.fixture
def small_flat():
    return SMALL_FLAT


def run(world, command, seconds):
    """Step ``world`` with a constant command; returns the list of truths."""
    n = int(round(seconds / world.control_dt))
    u = np.asarray(command, dtype=float)
    return [world.step(u) for _ in range(n)]
