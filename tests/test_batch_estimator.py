"""BatchEstimator (rvas_gym.estimation.batch) against N independent Estimators on simulated drives.

The readings come from real World drives on rough terrain (recorded once per module): five RVAS
vehicles with different commands (straight, turning left, turning right, driving then braking, zero
command), one of them with 5% sensor dropout, each first standing for the 50 at-rest samples that
RVASEnv.reset feeds; and four prototypes (DC motors, eq. 24-25).

Tolerance. The batch runs the single estimator's arithmetic expression for expression (same
operand order); what can differ is the last bit of NumPy's vectorised sin/cos/atan2 against the
scalar ``math`` ones in the attitude filter and gravity, and the summation order of a BLAS product
stacked over N instead of one. Every float field is compared with ``rtol=1e-9`` and an ``atol`` of
``1e-9`` times the quantity's own scale (``_scale``: the size it takes in these drives, e.g. the
mean static wheel load for forces, 100 rad/s^2 for omega_dot), so that quantities crossing zero
are not judged relatively. Measured with the NumPy path alone: every field of every variant
bit-identical except ``rpy`` (worst 4e-18) and ``acceleration`` (6e-17, the gravity term),
relative to ``|value| + scale``. With the C path (the default where it applies; its own tests at
the end of this module), whose filters sum their matrix products in another order: worst 7e-13
(motor torque, longitudinal force, slip ratio); run
``test_rvas_batch_equals_independent_estimators`` with ``-s`` to print it. The filters are
contracting, so such last-bit differences do not grow, and 1e-9 is still far below what a real
disagreement (a branch taken differently, a wrong index, a skipped reset) produces. Booleans
(``low_slip``) and the skip counters must agree exactly.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from rvas_gym.estimation import Estimator, EstimatorConfig
from rvas_gym.models.motor import make_motor
from rvas_gym.estimation.batch import BatchEstimate, BatchEstimator, BatchReading
from rvas_gym.sensors import SensorReading, SensorSuite, default_config
from rvas_gym.sim.world import World
from rvas_gym.state import EstimatedState
from rvas_gym.vehicle import RVAS

RVAS_TERRAIN = {"kind": "rough", "size": (60.0, 16.0), "resolution": 0.2, "params": {"amplitude": 0.05}}
PROTO_TERRAIN = {"kind": "rough", "size": (6.0, 1.6), "resolution": 0.02, "params": {"amplitude": 0.05}, "scale": 0.1}
N_REST = 50      # RVASEnv.reset: 0.5 s of at-rest samples at 100 Hz
N_DRIVE = 300

LEFT, RIGHT = np.array([1, 0, 1, 0, 1, 0], bool), np.array([0, 1, 0, 1, 0, 1], bool)


def _commands(k: int) -> list[np.ndarray]:
    """The five vehicles' commands at driving sample ``k``: straight, turning left, turning right
    (with a sinusoid), driving then braking, zero."""
    t = k * 0.01
    return [
        np.full(6, 0.4),
        np.where(LEFT, 0.15, 0.6),
        np.where(RIGHT, 0.1, 0.5 + 0.2 * math.sin(4.0 * t)),
        np.full(6, 0.6 if k < 150 else -0.5),
        np.zeros(6),
    ]


def _record(vehicle, terrain, sensor_configs, commands, n_drive=N_DRIVE):
    """Per sample, the list of the vehicles' SensorReadings: N_REST readings of the settled vehicle
    standing (zero command, as RVASEnv.reset), then ``n_drive`` control steps of 0.01 s."""
    per_vehicle = []
    for i, cfg in enumerate(sensor_configs):
        with World(vehicle, terrain, seed=i, control_dt=0.01) as w:
            suite = SensorSuite(vehicle, cfg, seed=1000 + i)
            truth = w.truth()
            rs = [suite.sample(truth, np.zeros(6)) for _ in range(N_REST)]
            for k in range(n_drive):
                u = commands(k)[i]
                rs.append(suite.sample(w.step(u), u))
        per_vehicle.append(rs)
    return [list(s) for s in zip(*per_vehicle)]


@pytest.fixture(scope="module")
def rvas_readings():
    cfgs = [default_config()] * 5
    cfgs[3] = default_config(dropout=0.05)
    readings = _record("rvas", RVAS_TERRAIN, cfgs, _commands)
    assert any(np.isnan(r.encoder_counts).any() for s in readings for r in s), "dropout gave no NaN"
    return readings


@pytest.fixture(scope="module")
def proto_readings():
    cfgs = [default_config("prototype")] * 4
    cfgs[1] = default_config("prototype", dropout=0.05)
    return _record("prototype", PROTO_TERRAIN, cfgs, lambda k: _commands(k)[:4], n_drive=200)


def _at_rest(n_vehicles, n_samples):
    """at_rest per sample and vehicle: the first N_REST samples, as RVASEnv.reset."""
    rest = np.zeros((n_samples, n_vehicles), bool)
    rest[:N_REST] = True
    return rest


def _scale(params):
    """The size each quantity takes in these drives (the atol of a comparison is 1e-9 of it)."""
    load = float(params.static_wheel_loads().mean())
    return {
        "time": 1.0, "slip_ratio": 1.0, "slip_angle": 1.0, "longitudinal_force": load, "lateral_force": load,
        "vertical_force": load, "omega": 10.0, "omega_dot": 100.0, "wheel_angle": 10.0, "wheel_rate": 10.0,
        "wheel_velocity_x": 1.0, "wheel_velocity_y": 1.0, "arm_angle": 1.0, "arm_rate": 1.0,
        "motor_torque": float(make_motor(params.motor).max_torque),
        "rpy": 1.0, "velocity": 1.0, "acceleration": 10.0, "angular_velocity": 1.0,
        "cornering_stiffness": float(params.tire.cornering_stiffness_n_rad), "contact": 1.0,
    }


FLOAT_FIELDS = [f.name for f in dataclasses.fields(EstimatedState) if f.name not in ("low_slip", "skipped")]


def _check(name, a, b, scale, where):
    """Floats ``a`` (batch) and ``b`` (independent) of shape (T, N, ...) agree to rtol=1e-9,
    atol=1e-9 * scale (NaN where both are NaN); the message names the first sample and vehicle that
    does not."""
    bad = ~np.isclose(a, b, rtol=1e-9, atol=1e-9 * scale, equal_nan=True)
    if bad.any():
        k, i = np.argwhere(bad)[0][:2]
        raise AssertionError(f"{where}: field {name} differs first at sample {k}, vehicle {i}: "
                             f"batch {a[k, i]} vs independent {b[k, i]}")


class _Recorder:
    """Collects the batch's and the independent estimators' estimates sample by sample and compares
    every field at the end (floats to the module's tolerance, low_slip and skip counts exactly)."""

    def __init__(self, scale):
        self.scale, self.batch, self.single = scale, [], []

    def add(self, out: BatchEstimate, ref: list[EstimatedState]) -> None:
        self.batch.append(out)
        self.single.append(ref)

    def check(self, where: str, worst: dict | None = None) -> None:
        for name in FLOAT_FIELDS:
            a = np.array([np.asarray(getattr(o, name), float) for o in self.batch])
            b = np.array([[np.asarray(getattr(e, name), float) for e in ref] for ref in self.single])
            _check(name, a, b, self.scale[name], where)
            if worst is not None:
                fin = np.isfinite(b)
                d = np.abs(a[fin] - b[fin]) / (np.abs(b[fin]) + self.scale[name])
                worst[name] = max(worst.get(name, 0.0), float(d.max(initial=0.0)))
        for k, (o, ref) in enumerate(zip(self.batch, self.single)):
            assert o.low_slip.tolist() == [e.low_slip for e in ref], f"{where}: low_slip at sample {k}"
            for key in ("wheel", "arm", "imu"):
                assert o.skipped[key].tolist() == [e.skipped[key] for e in ref], f"{where}: skipped[{key}] at sample {k}"


def _run_both(readings, vehicle, sensors, config=None, at_rest=None, worst=None):
    """Feed the same readings to one BatchEstimator and to independent Estimators and compare every
    field of every sample; returns both at the end."""
    n = len(readings[0])
    rest = _at_rest(n, len(readings)) if at_rest is None else at_rest
    batch = BatchEstimator(n, vehicle, sensors, config)
    singles = [Estimator(vehicle, sensors, config) for _ in range(n)]
    rec = _Recorder(_scale(batch.params))
    for k, sample in enumerate(readings):
        rec.add(batch.update(BatchReading.stack(sample), at_rest=rest[k]),
                [e.update(r, at_rest=bool(rest[k, i])) for i, (e, r) in enumerate(zip(singles, sample))])
    rec.check(f"{vehicle if isinstance(vehicle, str) else vehicle.name}, {config}", worst)
    return batch, singles


def test_rvas_batch_equals_independent_estimators(rvas_readings):
    """Five RVAS vehicles (straight, turning both ways, braking, standing; one with 5% dropout),
    each after 50 at-rest samples: every field of every sample of BatchEstimator(5) equals that of
    five independent Estimators fed the same readings, to rounding."""
    worst = {}
    _run_both(rvas_readings, "rvas", default_config(), worst=worst)
    print("\nworst relative difference per field (|a - b| / (|b| + scale)):",
          {k: f"{v:.1e}" for k, v in sorted(worst.items())})


@pytest.mark.parametrize("changes", [
    {"measurement": "speed"},
    {"vertical_method": "averaged"},
    {"vertical_method": "averaged", "vertical_window": 3},
    {"steady_state": True},
    {"kalman_order": 3},
    {"kalman_order": 10},
    {"rolling_resistance": 0.0, "rls_forgetting": 0.98},
    {"cornering_method": "yaw"},
    {"adaptive_noise": True},
], ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()))
def test_config_variants_batch_equals_independent_estimators(rvas_readings, changes):
    """Each EstimatorConfig variant (speed measurements, the eq. 17-18 averaged vertical force with its
    per-vehicle window, the steady-state wheel gain, Kalman orders 3 and 10, no rolling resistance
    and a faster RLS forgetting): batch and independent estimators agree on every sample."""
    _run_both(rvas_readings, "rvas", default_config(), EstimatorConfig().replace(**changes))


def test_prototype_dc_motor_batch_equals_independent_estimators(proto_readings):
    """The prototype (DC motors: the torque from measured current and PWM duty, eq. 24-25, in eq. 16's
    T(k-1) as eq. 26), four vehicles, one with dropout: batch equals independent estimators."""
    _run_both(proto_readings, "prototype", default_config("prototype"))


def test_prototype_averaged_speed_variant(proto_readings):
    """The prototype with speed measurements and the averaged vertical force: batch equals independent."""
    _run_both(proto_readings, "prototype", default_config("prototype"),
              EstimatorConfig(measurement="speed", vertical_method="averaged"))


def test_drive_reaction_arm_vehicle(rvas_readings):
    """A vehicle whose drive torque reacts on the arm (eq. 19's extra -T term): batch equals independent."""
    _run_both(rvas_readings, RVAS.replace(drive_reaction="arm"), default_config())


def test_per_vehicle_at_rest_and_missing_samples(rvas_readings):
    """at_rest differs per vehicle (vehicle i stands for 10 (i + 1) samples), vehicle 1's first sample is
    entirely missing (its wheel filter then starts at 0), vehicle 2 loses every sensor for 0.2 s and
    vehicle 0 its ground speed for 1 s: the batch still equals the independent estimators, with
    the same skip counts."""
    readings = [[SensorReading(r.time, *(np.array(getattr(r, f)) for f in SensorReading.FIELDS)) for r in s]
                for s in rvas_readings]
    nan = lambda r: SensorReading(r.time, *(np.full_like(getattr(r, f), np.nan) for f in SensorReading.FIELDS))
    readings[0][1] = nan(readings[0][1])
    for k in range(120, 140):
        readings[k][2] = nan(readings[k][2])
    for k in range(60, 160):
        readings[k][0].ground_speed[:] = np.nan
    rest = np.zeros((len(readings), 5), bool)
    for i in range(5):
        rest[: 10 * (i + 1), i] = True
    for cfg in (EstimatorConfig(), EstimatorConfig(measurement="speed", vertical_method="averaged")):
        batch, singles = _run_both(readings, "rvas", default_config(), cfg, at_rest=rest)
        assert batch.imu_skipped[2] >= 20 and singles[2].imu_skipped == batch.imu_skipped[2]


def test_reset_mask_resets_only_the_masked_vehicles(rvas_readings):
    """reset(mask) mid-run resets vehicle 2 only: vehicles 0, 1, 3, 4 carry on equal to their
    independent estimators, vehicle 2 equals a fresh Estimator fed the readings from the reset on
    (standing 20 samples at rest, as after an env reset); estimates handed out before the reset
    keep their values. reset() with an index list does the same."""
    for cfg, mask in ((EstimatorConfig(), np.array([0, 0, 1, 0, 0], bool)),
                      (EstimatorConfig(vertical_method="averaged", measurement="speed"), [2]),
                      (EstimatorConfig(adaptive_noise=True, cornering_method="yaw"), [2])):
        batch = BatchEstimator(5, "rvas", default_config(), cfg)
        singles = [Estimator("rvas", default_config(), cfg) for _ in range(5)]
        scale = _scale(batch.params)
        rest = _at_rest(5, len(rvas_readings))
        k0 = 200
        for k in range(k0):
            out = batch.update(BatchReading.stack(rvas_readings[k]), at_rest=rest[k])
            for i, (e, r) in enumerate(zip(singles, rvas_readings[k])):
                e.update(r, at_rest=bool(rest[k, i]))
        before = {name: np.copy(getattr(out, name)) for name in FLOAT_FIELDS}
        batch.reset(mask)
        singles[2] = Estimator("rvas", default_config(), cfg)
        rest[k0:k0 + 20, 2] = True
        rec = _Recorder(scale)
        for k in range(k0, len(rvas_readings)):
            out2 = batch.update(BatchReading.stack(rvas_readings[k]), at_rest=rest[k])
            rec.add(out2, [e.update(r, at_rest=bool(rest[k, i])) for i, (e, r) in enumerate(zip(singles, rvas_readings[k]))])
        rec.check(f"after resetting {mask!r} at sample {k0}")
        for name in FLOAT_FIELDS:
            np.testing.assert_array_equal(getattr(out, name), before[name], err_msg=name)
        assert out2.skipped["imu"][2] == singles[2].imu_skipped


def test_row_is_the_independent_estimators_estimated_state(rvas_readings):
    """row(i) is an EstimatedState (Python float time and cornering stiffness, bool low_slip, a dict
    of int skip counts, (6,)/(3,) arrays) equal to vehicle i's independent Estimator's, and
    BatchReading.stack/row round-trip SensorReadings."""
    batch = BatchEstimator(5, "rvas", default_config())
    singles = [Estimator("rvas", default_config()) for _ in range(5)]
    scale = _scale(batch.params)
    for k, sample in enumerate(rvas_readings[:120]):
        br = BatchReading.stack(sample)
        out = batch.update(br, at_rest=k < N_REST)
        ref = [e.update(r, at_rest=k < N_REST) for e, r in zip(singles, sample)]
    for i in range(5):
        row = out.row(i)
        assert type(row) is EstimatedState
        assert type(row.time) is float and type(row.cornering_stiffness) is float and type(row.low_slip) is bool
        assert row.skipped == ref[i].skipped and all(type(v) is int for v in row.skipped.values())
        assert row.low_slip == ref[i].low_slip
        for name in FLOAT_FIELDS:
            a, b = getattr(row, name), getattr(ref[i], name)
            assert np.shape(a) == np.shape(b), name
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * scale[name], err_msg=name)
        back = br.row(i)
        assert back.time == sample[i].time
        for f in SensorReading.FIELDS:
            np.testing.assert_array_equal(getattr(back, f), getattr(sample[i], f))


def test_bad_inputs_raise():
    """A wrong vehicle count, a wrongly shaped channel or a non-positive n raise ValueError."""
    with pytest.raises(ValueError, match="n must be a positive integer, got 0"):
        BatchEstimator(0)
    est = BatchEstimator(2)
    r = SensorReading(0.0, *(np.zeros(k) for k in (6, 6, 3, 3, 6, 2, 6)))
    with pytest.raises(ValueError, match="readings hold 3 vehicles, the estimator 2"):
        est.update(BatchReading.stack([r, r, r]))
    with pytest.raises(ValueError, match=re.escape("BatchReading.accel must have shape (2, 3), got (2, 2)")):
        BatchReading(np.zeros(2), np.zeros((2, 6)), np.zeros((2, 6)), np.zeros((2, 2)), np.zeros((2, 3)),
                     np.zeros((2, 6)), np.zeros((2, 2)), np.zeros((2, 6)))


def test_copy_row_hands_over_a_warmed_up_estimator_state(rvas_readings):
    """A vehicle's estimator warmed up in an estimator of its own (as a vector env's reset does) and
    copied into row 2 of a running batch: row 2 then follows the independent estimator of that
    history, and the other rows carry on as before (the paper's configuration, and with the
    adaptive filters and the yaw-moment cornering stiffness, whose states must travel too)."""
    for cfg in (EstimatorConfig(), EstimatorConfig(adaptive_noise=True, cornering_method="yaw")):
        _check_copy_row(rvas_readings, cfg)


def _check_copy_row(rvas_readings, cfg):
    batch = BatchEstimator(5, "rvas", default_config(), cfg)
    singles = [Estimator("rvas", default_config(), cfg) for _ in range(5)]
    scale = _scale(batch.params)
    rest = _at_rest(5, len(rvas_readings))
    k0 = 150
    for k in range(k0):
        batch.update(BatchReading.stack(rvas_readings[k]), at_rest=rest[k])
        for i, (e, r) in enumerate(zip(singles, rvas_readings[k])):
            e.update(r, at_rest=bool(rest[k, i]))
    # vehicle 2 starts over: warmed up on its next 30 readings at rest, in an estimator of its own
    warm = BatchEstimator(1, "rvas", default_config(), cfg)
    singles[2] = Estimator("rvas", default_config(), cfg)
    # 30 readings or a few more: the last with a ground-speed sample, so that its gate's outcome shows
    m = next(m for m in range(30, 45) if np.isfinite(rvas_readings[k0 + m - 1][2].ground_speed).all())
    for k in range(k0, k0 + m):
        warm.update(BatchReading.stack([rvas_readings[k][2]]), at_rest=True)
        singles[2].update(rvas_readings[k][2], at_rest=True)
    assert np.isfinite(warm.ground_speed_accepted[0]).all() and not np.isfinite(batch.ground_speed_accepted[2]).all()
    batch.copy_row(2, warm)
    # the last sample's gate and odometry outcome travel with the row (what a UKF row reads next)
    np.testing.assert_array_equal(batch.ground_speed_accepted[2], warm.ground_speed_accepted[0])
    np.testing.assert_array_equal(batch.odometry_applied[2], warm.odometry_applied[0])
    rec = _Recorder(scale)
    for k in range(k0 + m, len(rvas_readings)):  # rows 0, 1, 3, 4 skip samples k0 .. k0+m-1, as theirs do
        out = batch.update(BatchReading.stack(rvas_readings[k]), at_rest=rest[k])
        rec.add(out, [e.update(r, at_rest=bool(rest[k, i])) for i, (e, r) in enumerate(zip(singles, rvas_readings[k]))])
    rec.check("after copy_row(2, warm)")


def test_ground_speed_faults_batch_equals_independent_estimators(rvas_readings):
    """Vehicle 0 with a 100 m/s ground-speed sample, vehicle 1 with a 1e6 one, vehicle 2 with a
    ground speed 2 m/s off from sample 150 on (rejected, then relocked), vehicle 4 with none at all
    (wheel odometry throughout): the gate's rejections, the relocks and the odometry updates happen
    in the batch exactly where they happen in the independent estimators, and every field agrees."""
    readings = [[SensorReading(r.time, *(np.array(getattr(r, f)) for f in SensorReading.FIELDS)) for r in s]
                for s in rvas_readings]
    due = [k for k, s in enumerate(readings) if np.isfinite(s[0].ground_speed[0])]
    readings[due[8]][0].ground_speed[0] = 100.0
    readings[due[12]][1].ground_speed[1] = 1e6
    for k in due[15:]:
        readings[k][2].ground_speed[0] += 2.0
    for s in readings:
        s[4].ground_speed[:] = np.nan
    batch, singles = _run_both(readings, "rvas", default_config())
    for i, e in enumerate(singles):
        assert (batch.ground_speed_rejected[i], batch.ground_speed_relocks[i], batch.odometry_updates[i]) == \
            (e.ground_speed_rejected, e.ground_speed_relocks, e.odometry_updates), f"vehicle {i}"
    assert singles[0].ground_speed_rejected == singles[1].ground_speed_rejected == 1
    assert singles[2].ground_speed_relocks >= 1 and singles[4].odometry_updates > 300


def test_held_imu_samples_and_refused_relocks_batch_equals_independent_estimators(rvas_readings):
    """Vehicle 0 losing 30% of its accelerometer samples, vehicle 1 30% of its gyro samples (each
    missing axis held, not zeroed), vehicle 2 a +5 m/s ground-speed burst of eight samples (the
    relock refused: the wheels disagree), vehicle 3 its ground speed stuck at 0 from sample 150 on:
    the holds, the refusals and every field agree between the batch and the independent
    estimators."""
    rng = np.random.default_rng(5)
    readings = [[SensorReading(r.time, *(np.array(getattr(r, f)) for f in SensorReading.FIELDS)) for r in s]
                for s in rvas_readings]
    due = [k for k, s in enumerate(readings) if np.isfinite(s[0].ground_speed[0])]
    for k, s in enumerate(readings):
        if rng.random() < 0.3:
            s[0].accel[:] = np.nan
        if rng.random() < 0.3:
            s[1].gyro[rng.integers(0, 3)] = np.nan
    for k in due[10:18]:
        readings[k][2].ground_speed[0] += 5.0
    for k in due[15:]:
        readings[k][3].ground_speed[:] = 0.0
    batch, singles = _run_both(readings, "rvas", default_config())
    for i, e in enumerate(singles):
        assert (batch.ground_speed_rejected[i], batch.ground_speed_relocks[i], batch.odometry_updates[i],
                batch.ground_speed_relocks_refused[i], batch.body_velocity_skipped[i]) == \
            (e.ground_speed_rejected, e.ground_speed_relocks, e.odometry_updates, e.ground_speed_relocks_refused,
             e.body_velocity_skipped), f"vehicle {i}"
    assert singles[0].body_velocity_skipped > 0.2 * len(readings) and singles[1].body_velocity_skipped > 0
    assert singles[2].ground_speed_relocks_refused >= 1 and singles[2].ground_speed_relocks == 0


# ---------------------------------------------------------------- the C path (rvas_gym.estimation._estimator)

needs_c = pytest.mark.skipif(BatchEstimator(1).compiled_unsupported() is not None,
                             reason="the C extension rvas_gym.estimation._estimator is not built")


def _run_paths(readings, vehicle="rvas", config=None, at_rest=None):
    """Feed the same readings to a BatchEstimator with its C path and to one without, compare every
    field of every sample (the module's tolerance) and return both."""
    n = len(readings[0])
    rest = _at_rest(n, len(readings)) if at_rest is None else at_rest
    c = BatchEstimator(n, vehicle, default_config(), config, compiled=True)
    ref = BatchEstimator(n, vehicle, default_config(), config, compiled=False)
    rec = _Recorder(_scale(c.params))
    for k, sample in enumerate(readings):
        r = BatchReading.stack(sample)
        rec.add(c.update(r, at_rest=rest[k]), ref.update(r, at_rest=rest[k]).rows())
    rec.check(f"C against NumPy, {config}")
    return c, ref


@needs_c
@pytest.mark.parametrize("changes", [{}, {"adaptive_noise": True}, {"force_balance": False}, {"kalman_order": 3},
                                     {"kalman_order": 10}, {"contact_load": 0.5}],
                         ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()) or "defaults")
def test_compiled_path_equals_numpy_path_on_complete_samples(rvas_readings, changes):
    """The four vehicles whose sensors never drop a sample: every sample after each vehicle's first
    (which starts its wheel filter, in NumPy) runs in C, and every field of every sample equals the
    NumPy path's to the module's tolerance (the two differ only in the summation order of the
    filters' matrix products). Measured worst, relative to each field's scale: 7e-13 (the motor
    torque, longitudinal force and slip ratio, through the wheel filter's acceleration)."""
    readings = [[s[i] for i in (0, 1, 2, 4)] for s in rvas_readings]
    c, ref = _run_paths(readings, config=EstimatorConfig().replace(**changes))
    assert c.compiled_samples == 4 * (len(readings) - 1) and ref.compiled_samples == 0


@needs_c
def test_compiled_path_leaves_uncommon_samples_to_numpy(rvas_readings):
    """With vehicle 3's 5% dropout, a wild ground-speed sample on vehicle 0, a ground speed 2 m/s
    off on vehicle 2 (rejected by the gate, in C, until a relock is due, in NumPy) and none at all
    on vehicle 4 from sample 200 on (wheel odometry, in NumPy): the samples with a dropout, a relock
    or odometry due run in NumPy, the others in C, and the result equals the NumPy path throughout,
    the gate's counters included (the two share the state, so a hand-over in either direction
    shows)."""
    readings = [[SensorReading(r.time, *(np.array(getattr(r, f)) for f in SensorReading.FIELDS)) for r in s]
                for s in rvas_readings]
    due = [k for k, s in enumerate(readings) if np.isfinite(s[0].ground_speed[0])]
    readings[due[8]][0].ground_speed[0] = 100.0
    for k in due[15:]:
        readings[k][2].ground_speed[0] += 2.0
    for s in readings[200:]:
        s[4].ground_speed[:] = np.nan
    c, ref = _run_paths(readings)
    total = 5 * len(readings)
    assert 0.1 * total < c.compiled_samples < 0.9 * total, c.compiled_samples
    assert (c.ground_speed_rejected.tolist(), c.ground_speed_relocks.tolist(), c.odometry_updates.tolist()) == \
        (ref.ground_speed_rejected.tolist(), ref.ground_speed_relocks.tolist(), ref.odometry_updates.tolist())
    assert c.ground_speed_relocks[2] >= 1 and c.odometry_updates[4] > 100


@pytest.mark.parametrize("compiled", [pytest.param(None, marks=needs_c), False], ids=["C", "NumPy"])
def test_estimates_keep_their_values(rvas_readings, compiled):
    """An estimate handed out keeps its values while the estimator goes on: the first sample's
    estimate (NumPy; its wheel angles are views of the filter state, its angular velocity the held
    gyro sample), the second's and the last's before a reset of two rows are unchanged after the
    reset and one more sample, with the C path writing the state in place and without it (a reset
    zeroed the held gyro sample in place, and with it the angular velocity of an estimate handed
    out)."""
    readings = [[s[i] for i in (0, 1, 2, 4)] for s in rvas_readings]  # complete samples
    b = BatchEstimator(4, "rvas", default_config(), compiled=compiled)
    first = b.update(BatchReading.stack(readings[0]), at_rest=True)
    second = b.update(BatchReading.stack(readings[1]), at_rest=True)
    assert b.compiled_samples == (4 if b.compiled else 0)
    copy = lambda e: {f: np.array(getattr(e, f)) for f in FLOAT_FIELDS}
    kept = [copy(first), copy(second)]
    for k in range(2, 52):
        last = b.update(BatchReading.stack(readings[k]), at_rest=True)
    assert b.compiled_samples == (4 * 51 if b.compiled else 0)
    kept.append(copy(last))
    b.reset([1, 3])
    b.update(BatchReading.stack(readings[52]), at_rest=True)
    for e, saved in zip((first, second, last), kept):
        for f in FLOAT_FIELDS:
            assert np.array_equal(np.asarray(getattr(e, f)), saved[f], equal_nan=True), f


@needs_c
def test_compiled_option():
    """compiled=True refuses a configuration the C path does not cover, naming it; None (the
    default) runs it in NumPy; anything but None, True or False is refused."""
    with pytest.raises(ValueError, match="cornering_method='yaw'"):
        BatchEstimator(2, config=EstimatorConfig(cornering_method="yaw"), compiled=True)
    with pytest.raises(ValueError, match="a DC motor"):
        BatchEstimator(2, "prototype", compiled=True)
    assert not BatchEstimator(2, config=EstimatorConfig(measurement="speed")).compiled
    assert BatchEstimator(2).compiled
    with pytest.raises(ValueError, match="compiled must be"):
        BatchEstimator(2, compiled="yes")
