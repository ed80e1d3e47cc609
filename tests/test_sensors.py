"""Sensor models: seeded, quantised, delayed and dropped as configured."""

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import SMALL_FLAT, run
from rvas_gym.sensors import SensorConfig, SensorSuite, default_config, hall_encoder, rotation_matrices
from rvas_gym.sim.world import World
from rvas_gym.vehicle import GRAVITY


@pytest.fixture(scope="module")
def truths():
    with World("rvas", SMALL_FLAT, control_dt=0.01) as w:
        return run(w, np.full(6, 0.3), 2.0)


def _readings(truths, config, seed=0):
    s = SensorSuite("rvas", config, seed=seed)
    return [s.sample(t, np.full(6, 0.3)) for t in truths]


def test_same_seed_same_readings_and_different_seed_differs(truths):
    a = _readings(truths, default_config())
    b = _readings(truths, default_config())
    c = _readings(truths, default_config(), seed=1)
    np.testing.assert_array_equal([r.accel for r in a], [r.accel for r in b])
    assert not np.array_equal([r.accel for r in a], [r.accel for r in c])


def test_ideal_sensors_are_truth_up_to_quantisation(truths):
    rs = _readings(truths, default_config(noise_scale=0.0))
    cpr = 4096
    for t, r in zip(truths, rs):
        # an encoder reads the angle to within one count, never ahead of it
        lag = t.wheel_angle - r.encoder_counts * (2 * np.pi / cpr)
        assert np.all((lag >= 0.0) & (lag < 2 * np.pi / cpr))
        rot_g = r.accel - t.acceleration  # the reaction to gravity, in the body frame: up, on flat ground
        assert np.linalg.norm(rot_g) == pytest.approx(GRAVITY, rel=1e-9) and rot_g[2] > 0.999 * GRAVITY
        np.testing.assert_allclose(r.gyro, t.angular_velocity, atol=1e-12)
        assert np.all(np.abs(r.arm_angle - t.arm_angle) <= np.pi / 2**12 + 1e-12)
        # the current ADC's 0.05 A steps: rounding moves a reading by at most half a step
        assert np.all(np.abs(r.motor_current - t.motor_current) <= 0.025 + 1e-12)


def test_ground_speed_comes_at_its_own_rate(truths):
    rs = _readings(truths, default_config())
    have = np.array([np.all(np.isfinite(r.ground_speed)) for r in rs])
    assert have.sum() == pytest.approx(len(rs) / 10, abs=1)
    assert have[0] and have[10] and not have[1:10].any()


def test_noise_levels_match_the_configuration(truths):
    cfg = default_config(gyro_bias=0.0, gyro_bias_walk=0.0)
    rs = _readings(truths, cfg)
    err = np.array([r.gyro - t.angular_velocity for r, t in zip(rs, truths)])
    # n = 600 samples: the sample standard deviation is within 10% of sigma with overwhelming odds
    assert err.std() == pytest.approx(cfg.gyro_noise, rel=0.1)


def test_dropout_and_latency(truths):
    rs = _readings(truths, default_config(dropout=0.2))
    enc = np.array([r.encoder_counts for r in rs])
    assert np.isnan(enc).mean() == pytest.approx(0.2, abs=0.04)
    delayed = _readings(truths, default_config(latency=0.05, noise_scale=0.0))
    plain = _readings(truths, default_config(noise_scale=0.0))
    # five sensor periods of delay: the first five readings are empty, then the old ones arrive
    assert all(np.all(np.isnan(r.encoder_counts)) for r in delayed[:5])
    np.testing.assert_array_equal(delayed[5].encoder_counts, plain[0].encoder_counts)
    assert delayed[5].time == plain[0].time


def test_prototype_has_hall_encoders():
    assert hall_encoder() == 11 * 34 * 4
    assert default_config("prototype").counts_per_rev == 1496


@pytest.mark.parametrize("change, message", [
    ({"rate_hz": -1.0}, "SensorConfig.rate_hz must be a finite number >= 0, got -1.0"),
    ({"rate_hz": 0.0}, "SensorConfig rates must be positive"),
    ({"ground_speed_rate_hz": 30.0}, "ground_speed_rate_hz=30.0 must divide rate_hz=100.0"),
    ({"dropout": 1.0}, "SensorConfig.dropout must be < 1, got 1.0"),
    ({"counts_per_rev": 0}, "SensorConfig.counts_per_rev and arm_bits must be >= 1"),
    ({"accel_noise": float("nan")}, "SensorConfig.accel_noise must be a finite number >= 0, got nan"),
])
def test_bad_sensor_config_raises(change, message):
    """Each bad setting is refused by its own rule's message."""
    with pytest.raises(ValueError, match=re.escape(message)):
        SensorConfig(**change)


def test_accelerometer_sees_gravity_in_the_body_frame_of_any_orientation(truths):
    """The IMU's rotation of gravity into the body frame agrees with PyBullet's quaternion matrix."""
    import dataclasses

    import pybullet as pb

    rng = np.random.default_rng(3)
    suite = SensorSuite("rvas", default_config(noise_scale=0.0), seed=0)
    for k, q in enumerate(rng.normal(size=(20, 4))):
        q = q / np.linalg.norm(q)
        tr = dataclasses.replace(truths[k], orientation=q)
        r = suite.sample(tr, np.zeros(6))
        rot = np.array(pb.getMatrixFromQuaternion(q.tolist())).reshape(3, 3)  # world from body
        np.testing.assert_allclose(r.accel - tr.acceleration, -rot.T @ np.array([0.0, 0.0, -GRAVITY]), atol=1e-12)


FAULTS = {"encoder_counts": {"dropout": 0.2}, "accel": {"bias": (0.5, 0.0, 0.0), "start": 0.1, "duration": 0.2},
          "ground_speed": {"stuck_at": "hold", "start": 0.2}}


@pytest.mark.parametrize("change", [{}, {"dropout": 0.1}, {"noise_scale": 0.0}, {"latency": 0.03},
                                    {"faults": FAULTS}, {"faults": FAULTS, "latency": 0.02, "dropout": 0.05}],
                         ids=["nominal", "dropout", "ideal", "latency", "faults", "faults+latency+dropout"])
@pytest.mark.parametrize("scales", [(1.0, 1.0, 1.0), (0.5, 1.0, 3.0)], ids=["same-noise", "randomised-noise"])
def test_a_suites_row_of_a_batch_is_the_suite_sampled_alone_bit_for_bit(change, scales):
    """sample_batch over three suites (the vector env's sensors) gives each suite the reading it
    gets sampled alone (a batch of one, which SensorSuite.sample is), and leaves its noise stream,
    biases, dropout count, fault streams and latency queue where sampling alone would: rows do not
    leak into each other, with the suites' noise scales equal or each its own (domain
    randomisation), and with dropout, faults and latency acting per row."""
    from rvas_gym.sensors import sample_batch

    cfgs = [default_config(**change).replace(noise_scale=s) for s in scales]
    with World("rvas", SMALL_FLAT, control_dt=0.01) as w:
        truths = [w.step(np.full(6, 0.3 + 0.1 * (k % 3))) for k in range(60)]
    alone = [SensorSuite("rvas", cfg, seed=5 + i) for i, cfg in enumerate(cfgs)]
    batch = [SensorSuite("rvas", cfg, seed=5 + i) for i, cfg in enumerate(cfgs)]
    changed = False
    for k in range(0, 60, 3):
        trs = truths[k:k + 3]
        cmds = [np.full(6, 0.1 * i) for i in range(3)]
        batched = sample_batch(batch, trs, cmds)
        for i, a in enumerate([s.sample(t, u) for s, t, u in zip(alone, trs, cmds)]):
            b = batched.row(i)
            for f in ("time",) + a.FIELDS:
                np.testing.assert_array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), err_msg=f)
            changed |= bool(np.isnan(a.encoder_counts).any())
    assert changed == bool(change.get("dropout") or change.get("faults") or change.get("latency")), \
        "the case's dropout, faults or latency left no missing value"
    for a, b in zip(alone, batch):
        np.testing.assert_array_equal(a.accel_bias, b.accel_bias)
        assert len(a._queue) == len(b._queue)
        assert a.rng.random() == b.rng.random() and a.dropouts == b.dropouts


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=4, max_size=4).filter(
    lambda v: sum(x * x for x in v) > 1e-6), st.floats(0.5, 2.0))
def test_the_sensors_rotation_is_pybullets_bit_for_bit(v, scale):
    # the accelerometer's gravity in the body frame goes through this matrix: it is Bullet's own
    # (getMatrixFromQuaternion), unnormalised quaternions included, without importing PyBullet
    import pybullet as pb

    q = np.asarray(v) / np.linalg.norm(v) * scale
    ours = rotation_matrices(q[None])[0]
    theirs = np.asarray(pb.getMatrixFromQuaternion(tuple(q.tolist()))).reshape(3, 3)
    assert np.array_equal(ours, theirs)
    unit = rotation_matrices((q / scale)[None])[0]
    assert np.allclose(unit @ unit.T, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(unit), 1.0)
