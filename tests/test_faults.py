"""Sensor faults as an option (``sensor_faults=``, :class:`~rvas_gym.sensors.ChannelFault`) and the
estimator's defences against them: a missing IMU sample held, not zeroed; a ground-speed relock
only when the wheels and the IMU agree."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import rvas_gym  # noqa: F401 - registers the ids
from rvas_gym.estimation import Estimator, EstimatorConfig
from rvas_gym.sensors import CHANNELS, ChannelFault, SensorReading, SensorSuite, as_faults, default_config
from rvas_gym.sim.world import World

from conftest import SMALL_FLAT


def _truths(command, seconds, samples=2):
    with World("rvas", SMALL_FLAT, seed=0, control_dt=0.02) as w:
        return [tr for _ in range(int(round(seconds / 0.02))) for tr in w.step_sampled(np.asarray(command, float), samples)]


@pytest.fixture(scope="module")
def launch():
    """4 s of a 40%-torque launch on flat ground, the truth at 100 Hz."""
    return _truths(np.full(6, 0.4), 4.0)


def _sample(truths, faults=None, seed=7):
    suite = SensorSuite("rvas", default_config(faults=faults), seed=seed)
    return [suite.sample(tr, np.zeros(6)) for tr in truths], suite


# ------------------------------------------------------------------ the option
@pytest.mark.parametrize("faults, message", [
    ({"accelerometer": {"dropout": 0.1}}, r"unknown channel 'accelerometer'; choose among \['encoder_counts'"),
    ({"accel": {"drop": 0.1}}, r"sensor_faults\['accel'\]: unknown fault\(s\) \['drop'\]"),
    ({"accel": {"dropout": 1.0}}, r"sensor_faults\['accel'\]: ChannelFault.dropout=1.0 must be a probability in \[0, 1\)"),
    ({"gyro": {"latency": -0.1}}, r"ChannelFault.latency=-0.1 must be a number of seconds in \[0, 10\]"),
    ({"gyro": {"bias": math.nan}}, r"ChannelFault.bias=nan must be a finite number"),
    ({"gyro": {"bias": (1.0, 2.0)}}, r"the bias of channel 'gyro' has 2 axes; the channel has 3"),
    ({"ground_speed": {"stuck_at": "zero"}}, r"ChannelFault.stuck_at='zero' must be None, 'hold' or a finite number"),
    ({"ground_speed": {"duration": 0}}, r"ChannelFault.duration=0 must be a positive number of seconds"),
    ({"ground_speed": {"absent": 1}}, r"ChannelFault.absent=1 must be True or False"),
    ([("accel", {})], r"sensor_faults must be a dict \{channel: \{fault: value\}\}"),
])
def test_a_bad_fault_is_refused_at_gym_make_naming_it(faults, message):
    with pytest.raises(ValueError, match=message):
        gym.make("RVAS-v0", sensor_faults=faults)


def test_a_sensor_configuration_as_sensor_noise_points_to_sensor_faults():
    with pytest.raises(ValueError, match=r"sensor_noise is one number.*pass sensor_faults="):
        gym.make("RVAS-v0", sensor_noise=default_config(dropout=0.1))


# ------------------------------------------------------------------ what each fault does to the readings
def test_faults_draw_from_their_own_stream_and_leave_the_other_channels_bit_identical(launch):
    """With a dropout on the accelerometer, every other channel's samples are the fault-free
    suite's of the same seed, bit for bit: the faults do not shift the noise stream."""
    clean, _ = _sample(launch)
    faulty, suite = _sample(launch, {"accel": {"dropout": 0.3}})
    for a, b in zip(clean, faulty):
        for f in CHANNELS:
            if f != "accel":
                np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        assert np.all(np.isnan(b.accel)) or np.array_equal(a.accel, b.accel)
    lost = sum(bool(np.isnan(b.accel[0])) for b in faulty)
    n = len(faulty)
    # a binomial count: within 4 standard deviations of n p
    assert abs(lost - 0.3 * n) < 4 * math.sqrt(n * 0.3 * 0.7)
    assert suite.faults.counts[CHANNELS.index("accel")] == 3 * lost  # the device loses all three axes at once


def test_a_wheel_channel_loses_each_wheels_samples_on_their_own(launch):
    """Encoder dropout is per wheel (six sensors): the lost count of each wheel is binomial, and
    samples losing every wheel at once are as rare as independence says (p^6)."""
    faulty, _ = _sample(launch, {"encoder_counts": {"dropout": 0.5}})
    lost = np.array([np.isnan(r.encoder_counts) for r in faulty])
    n = len(faulty)
    assert np.all(np.abs(lost.sum(axis=0) - 0.5 * n) < 4 * math.sqrt(n * 0.25))
    assert lost.all(axis=1).sum() < 0.5**6 * n + 4 * math.sqrt(n * 0.5**6)


def test_bias_and_stuck_at_act_exactly_within_their_window(launch):
    """A gyro bias of (0.1, 0, -0.2) rad/s from 1 s for 0.5 s is added exactly, in the window only;
    an arm angle stuck at 0.7 rad reads 0.7 there; ``"hold"`` freezes the last sample before the
    window; outside it every sample is the clean one."""
    clean, _ = _sample(launch)
    window = {"start": 1.0, "duration": 0.5}
    biased, _ = _sample(launch, {"gyro": {"bias": (0.1, 0.0, -0.2), **window}})
    stuck, _ = _sample(launch, {"arm_angle": {"stuck_at": 0.7, **window}})
    held, _ = _sample(launch, {"motor_current": {"stuck_at": "hold", **window}})
    t0 = clean[0].time
    inside = [1.0 <= r.time - t0 < 1.5 for r in clean]
    assert sum(inside) == 50
    last = None
    for c, b, s, h, w in zip(clean, biased, stuck, held, inside):
        if w:
            np.testing.assert_allclose(b.gyro - c.gyro, [0.1, 0.0, -0.2], atol=1e-15)
            assert np.all(s.arm_angle == 0.7)
            np.testing.assert_array_equal(h.motor_current, last)
        else:
            np.testing.assert_array_equal(b.gyro, c.gyro)
            np.testing.assert_array_equal(s.arm_angle, c.arm_angle)
            np.testing.assert_array_equal(h.motor_current, c.motor_current)
            last = c.motor_current
    assert not np.array_equal(clean[80].motor_current, clean[149].motor_current)  # the hold is visible


def test_latency_delays_one_channel_by_whole_periods_and_absent_silences_it(launch):
    """0.05 s of accelerometer latency at 100 Hz: sample k reads the clean sample k - 5 (NaN for
    the first five); the ground speed absent reads NaN always; the other channels are untouched."""
    clean, _ = _sample(launch)
    faulty, suite = _sample(launch, {"accel": {"latency": 0.05}, "ground_speed": {"absent": True}})
    for k, r in enumerate(faulty):
        if k < 5:
            assert np.all(np.isnan(r.accel))
        else:
            np.testing.assert_array_equal(r.accel, clean[k - 5].accel)
        assert np.all(np.isnan(r.ground_speed))
        np.testing.assert_array_equal(r.gyro, clean[k].gyro)
    assert suite.faults.counts[CHANNELS.index("ground_speed")] == sum(
        int(np.isfinite(r.ground_speed).sum()) for r in clean)


def test_the_env_records_faults_in_info_is_seeded_and_the_vector_env_matches():
    """``info["sensor_faults"]`` counts each channel's faulted values per step (the accelerometer's
    30% dropout: about 0.3 x 2 samples x 3 axes a step); the same seed gives the same
    observations, and vector sub-environment i equals ``gym.make`` reset with its seed, bit for
    bit."""
    faults = {"accel": {"dropout": 0.3}, "ground_speed": {"bias": (1.0, 0.0), "start": 0.5}}
    kw = dict(sensor_faults=faults, terrain="flat")
    a, b = gym.make("RVAS-v0", **kw), gym.make("RVAS-v0", **kw)
    venv = gym.make_vec("RVAS-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    ov, _ = venv.reset(seed=4)
    counts = np.zeros(len(CHANNELS))
    steps = 200
    for _ in range(steps):
        oa, _, _, _, ia = a.step(np.full(6, 0.3))
        ob, _, _, _, _ = b.step(np.full(6, 0.3))
        ov, _, _, _, iv = venv.step(np.full((2, 6), 0.3))
        counts += ia["sensor_faults"]
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(oa, ov[0])
        np.testing.assert_array_equal(ia["sensor_faults"], iv["sensor_faults"][0])
    n = 2 * steps
    assert abs(counts[CHANNELS.index("accel")] / 3 - 0.3 * n) < 4 * math.sqrt(n * 0.21)
    # the ground speed samples at 10 Hz; from 0.5 s on each sample's v_x is biased (a zero bias
    # leaves v_y as it was, so it is not counted)
    assert counts[CHANNELS.index("ground_speed")] == pytest.approx((steps * 0.02 - 0.5) * 10, abs=1)
    for e in (a, b, venv):
        e.close()


def test_without_faults_info_has_no_fault_record_and_nothing_changes():
    env = gym.make("RVAS-v0")
    _, info = env.reset(seed=0)
    assert "sensor_faults" not in info and env.unwrapped.sensors.faults is None
    assert as_faults({}) is None and as_faults(None) is None
    env.close()


# ------------------------------------------------------------------ the estimator's defences
def _vx(readings, config=None):
    est = Estimator("rvas", default_config(), config)
    return np.array([est.update(r).velocity[0] for r in readings]), est


def test_a_missing_accelerometer_is_held_not_read_as_zero_acceleration(launch):
    """In the launch (about 1.5 m/s^2), the accelerometer and the ground speed both silent from 1.5 s
    to 2 s, and the odometry off so that only the IMU prediction runs: the held acceleration keeps
    the estimate rising, ending the gap within a quarter of the 0.5 s x a that reading the gap as
    zero acceleration would lose."""
    readings, _ = _sample(launch)
    t0 = readings[0].time
    gap = [1.5 <= r.time - t0 < 2.0 for r in readings]
    for r, g in zip(readings, gap):
        if g:
            r.accel[:] = np.nan
            r.ground_speed[:] = np.nan
    v, est = _vx(readings, EstimatorConfig(odometry=False))
    k0, k1 = gap.index(True), len(gap) - gap[::-1].index(True)
    a = (launch[k1].velocity[0] - launch[k0].velocity[0]) / (launch[k1].time - launch[k0].time)
    assert a > 1.0, f"the launch accelerates at {a:.2f} m/s^2"
    err = abs(v[k1 - 1] - launch[k1 - 1].velocity[0])
    assert err < 0.25 * a * 0.5, f"error {err:.3f} m/s after the gap, zeroing would lose {a * 0.5:.2f}"
    assert est.body_velocity_skipped == sum(gap)


def test_a_short_burst_of_wrong_ground_speed_is_not_relocked_onto():
    """Standing still, six ground-speed samples at truth + 5 m/s (below the plausibility bound):
    the gate rejects them and the relock is refused (the wheels stand still), so the estimate
    stays within 0.1 m/s (twice the sensor's noise) of the truth throughout."""
    truths = _truths(np.zeros(6), 6.0)
    readings, _ = _sample(truths, {"ground_speed": {"bias": (5.0, 0.0), "start": 3.0, "duration": 0.6}})
    v, est = _vx(readings)
    assert est.ground_speed_rejected == 6 and est.ground_speed_relocks == 0 and est.ground_speed_relocks_refused == 1
    err = np.abs(v - np.array([tr.velocity[0] for tr in truths]))
    assert err[100:].max() < 0.1, f"worst {err[100:].max():.3f} m/s"


def test_a_ground_speed_stuck_at_zero_is_not_followed(launch):
    """Driving at 1.3-4 m/s, the ground speed stuck at 0 from 1.5 s for 2 s: the wheels say
    otherwise, no relock is accepted, and the wheel odometry keeps the error within its own
    deviation model (0.02 m/s + 0.2 |v|, the slip bound)."""
    readings, _ = _sample(launch, {"ground_speed": {"stuck_at": 0.0, "start": 1.5, "duration": 2.0}})
    v, est = _vx(readings)
    truth = np.array([tr.velocity[0] for tr in launch])
    assert est.ground_speed_relocks == 0 and est.ground_speed_relocks_refused > 0
    t = np.array([r.time for r in readings]) - readings[0].time
    late = t > 1.0
    assert truth[t >= 1.5].min() > 1.0
    err = np.abs(v - truth)[late]
    assert np.all(err < 0.02 + 0.2 * np.abs(truth[late])), f"worst {err.max():.3f} m/s"


def test_a_real_filter_error_is_still_relocked_when_the_wheels_and_the_imu_agree(launch):
    """The filter's velocity knocked 2 m/s off at 2 s (a change the model missed): the sensor's
    samples are rejected 5 times, then, the wheels and the IMU agreeing with them, accepted; 1 s
    later the estimate is within 0.1 m/s of the truth."""
    readings, _ = _sample(launch)
    est = Estimator("rvas", default_config())
    t = np.array([r.time for r in readings]) - readings[0].time
    v = []
    for k, r in enumerate(readings):
        if k == int(np.searchsorted(t, 2.0)):
            est.batch._bv_x[0, 0] += 2.0
        v.append(est.update(r).velocity[0])
    assert est.ground_speed_relocks == 1 and est.ground_speed_rejected == 5 and est.ground_speed_relocks_refused == 0
    k = int(np.searchsorted(t, 3.0))
    assert abs(v[k] - launch[k].velocity[0]) < 0.1


def test_a_missing_gyro_axis_holds_its_last_rate():
    """A gyro sample with its yaw axis missing reports the previous sample's yaw rate as the body
    rate (not 0), and counts as a held IMU sample."""
    truths = _truths(np.array([0.5, -0.3] * 3), 2.0)  # turning in place
    readings, _ = _sample(truths)
    est = Estimator("rvas", default_config())
    for r in readings[:-1]:
        prev = est.update(r)
    last = readings[-1]
    last.gyro[2] = np.nan
    e = est.update(last)
    assert abs(prev.angular_velocity[2]) > 0.1
    assert e.angular_velocity[2] == readings[-2].gyro[2]
    assert e.skipped["imu"] == 1


def test_channel_fault_round_trips_through_as_faults():
    f = as_faults({"gyro": ChannelFault(bias=0.1), "accel": {"dropout": 0.2}})
    assert f.as_dict()["gyro"].bias == 0.1 and f.as_dict()["accel"].dropout == 0.2
    assert as_faults(f) is f
    assert isinstance(SensorReading.FIELDS, tuple) and set(CHANNELS) <= set(SensorReading.FIELDS)


@pytest.mark.parametrize("fault", [{"stuck_at": 1e3}, {"bias": -1e6, "start": 1.0}], ids=["stuck-1e3", "bias-1e6"])
def test_a_gyro_beyond_its_range_is_no_reading_and_the_estimate_stays_finite(launch, fault):
    """A gyro stuck at 1e3 rad/s or biased by 1e6 rad/s (faults within ChannelFault's range) is read
    as missing, each axis holding its last sample in range (GYRO_RANGE): the body velocity stays
    finite and near the truth, where predicting with such a rate diverged to NaN. BatchEstimator
    reads it the same way."""
    from rvas_gym.estimation.batch import BatchEstimator, BatchReading

    readings, _ = _sample(launch, {"gyro": fault})
    assert max(np.abs(r.gyro).max() for r in readings) >= 1e3
    est = Estimator("rvas", default_config())
    batch = BatchEstimator(1, "rvas", default_config())
    for r in readings:
        e = est.update(r)
        b = batch.update(BatchReading.stack([r]))
        assert np.all(np.isfinite(e.velocity)) and np.all(np.isfinite(e.slip_ratio))
        np.testing.assert_allclose(b.velocity[0], e.velocity, rtol=1e-9, atol=1e-9)
    assert abs(e.velocity[0] - launch[-1].velocity[0]) < 0.5
    assert np.all(np.abs(e.angular_velocity) < 1.0)  # a held rate of the launch, not the fault's
    assert e.skipped["imu"] > 0 and int(batch.imu_skipped[0]) == e.skipped["imu"]


def test_hold_without_an_earlier_sample_reports_nothing_in_its_window(launch):
    """``stuck_at="hold"`` from ``start`` 0 has no sample to hold: the channel reads NaN for the
    window (counted as faulted), then the clean samples again."""
    clean, _ = _sample(launch)
    held, suite = _sample(launch, {"motor_current": {"stuck_at": "hold", "start": 0.0, "duration": 0.5}})
    t0 = clean[0].time
    for c, h in zip(clean, held):
        if c.time - t0 < 0.5:
            assert np.all(np.isnan(h.motor_current))
        else:
            np.testing.assert_array_equal(h.motor_current, c.motor_current)
    assert suite.faults.counts[CHANNELS.index("motor_current")] == 6 * 50


def test_with_the_encoders_lost_a_relock_still_follows_once_an_imu_fault_ends():
    """Encoders absent (the wheels have no say: none has read for 0.1 s) and the accelerometer
    biased by 1 m/s^2 from 2 s to 6 s, in closed loop on RVAS-Traction-v0 under an alternating
    torque: the bias drives the filter off and its ground-speed samples are rejected; once the
    bias is over, the IMU agrees with the samples again, the relock follows them, and from 8 s to
    the end the v_x error stays within 0.25 m/s (it stayed 6.3 m/s off when the wheels, reading as
    standing, vetoed every relock and the IMU compared against the run's first sample)."""
    faults = {"encoder_counts": {"absent": True}, "accel": {"bias": (1.0, 0.0, 0.0), "start": 2.0, "duration": 4.0}}
    env = gym.make("RVAS-Traction-v0", sensor_faults=faults)
    try:
        env.reset(seed=10_000)
        errs = []
        for k in range(700):
            _, _, term, trunc, info = env.step(np.full(6, 0.35 if (k // 150) % 2 == 0 else 0.05))
            errs.append(abs(info["estimate"]["velocity"][0] - info["truth"]["velocity"][0]))
            assert not (term or trunc)
        assert env.unwrapped.estimator.ground_speed_relocks[0] >= 1
        assert max(errs[400:]) < 0.25, f"worst {max(errs[400:]):.2f} m/s after 8 s"
    finally:
        env.close()
