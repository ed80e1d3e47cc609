"""The prototype standing on flat ground with zero command: the ground truth's rates are the rates
of its own positions, and its tires do not slip.

Standing on flat ground, the vehicle is in static equilibrium: the rates the truth reports (and the
reward reads) must be what its angles do over the stand. The bounds are what the prototype's own
sensors (``SENSOR_KITS["prototype"]``) could resolve over the stand's ``T`` seconds, so a truth
within them is indistinguishable from one at rest:

* a wheel's mean rate: one encoder count over the stand, ``2 pi / (counts_per_rev T)``
  (7.0e-5 rad/s for the 1496-count Hall encoder over 60 s);
* the yaw rate: the gyro's white noise averaged over the stand's samples,
  ``gyro_noise / sqrt(rate_hz T)`` (3.9e-5 rad/s);
* the inertial spin ``omega``, the rate of pitch plus arm angle plus wheel angle: the sum of the
  gyro's, the arm sensor's (one of ``2^arm_bits`` steps over the stand) and the encoder's bounds;
* the slip ratio, ``(R_e omega - v_x) / v_eps`` at rest: a wheel surface turning at ``R_e`` times
  the encoder bound against a hub moving ``R`` times it the other way, over ``v_eps``
  (1.4e-4).
"""

import math

import numpy as np
import pytest

from rvas_gym.sensors import SENSOR_KITS
from rvas_gym.sim.world import World
from rvas_gym.vehicle import PROTOTYPE

STAND_S = 60.0
KIT = SENSOR_KITS[PROTOTYPE.sensor_kit]


@pytest.fixture(scope="module")
def stand():
    """The truth after reset and at every control step of a 60 s zero-command stand."""
    with World("prototype", "flat", seed=2) as w:
        start = w.truth()
        truths = [w.step(np.zeros(6)) for _ in range(int(round(STAND_S / w.control_dt)))]
    return start, truths


def _duration(stand):
    start, truths = stand
    return truths[-1].time - start.time


def test_mean_rates_are_the_rates_of_the_angles(stand):
    """Mean yaw rate, wheel rates and inertial wheel spins over the stand against the finite
    difference of their angles over it (end minus start over ``T``), within the sensors' bounds
    of the module docstring."""
    start, truths = stand
    T = _duration(stand)
    end = truths[-1]
    wheel_bound = 2.0 * math.pi / (KIT.counts_per_rev * T)
    gyro_bound = KIT.gyro_noise / math.sqrt(KIT.rate_hz * T)
    arm_bound = 2.0 * math.pi / (2 ** KIT.arm_bits * T)

    yaw_rate = np.mean([t.angular_velocity[2] for t in truths])
    yaw_fd = math.remainder(end.rpy[2] - start.rpy[2], 2.0 * math.pi) / T
    assert abs(yaw_rate - yaw_fd) <= gyro_bound, (yaw_rate, yaw_fd)

    wheel_rate = np.mean([t.wheel_rate for t in truths], axis=0)
    wheel_fd = (end.wheel_angle - start.wheel_angle) / T
    np.testing.assert_array_less(np.abs(wheel_rate - wheel_fd), wheel_bound)

    def spin_angle(t):
        return t.rpy[1] + t.arm_angle + t.wheel_angle

    omega = np.mean([t.omega for t in truths], axis=0)
    omega_fd = (spin_angle(end) - spin_angle(start)) / T
    np.testing.assert_array_less(np.abs(omega - omega_fd), wheel_bound + arm_bound + gyro_bound)


def test_tires_do_not_slip_at_rest(stand):
    """Every sampled slip ratio within the bound of the module docstring."""
    _, truths = stand
    p = PROTOTYPE
    wheel_bound = 2.0 * math.pi / (KIT.counts_per_rev * _duration(stand))
    slip_bound = (p.tire.rolling_radius_ratio * p.R + p.R) * wheel_bound / p.tire.v_eps_m_s
    slip = np.array([t.slip_ratio for t in truths])
    assert np.abs(slip).max() <= slip_bound, np.abs(slip).max(axis=0)
