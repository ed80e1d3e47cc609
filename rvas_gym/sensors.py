"""Seeded models of the sensors a vehicle of this kind carries, sampled from the ground truth.

:class:`SensorSuite` turns a :class:`~rvas_gym.state.TruthState` into a :class:`SensorReading` at
the sensor rate (default 100 Hz, :attr:`SensorConfig.rate_hz`):

* **wheel encoders**: the wheel joint angle quantised to ``counts_per_rev`` counts (optical, 4096
  for the RVAS; for the prototype the Hall-sensor variant, :func:`hall_encoder`: 11 pulses a motor
  revolution through the 1:34 gearbox, quadrature-decoded, 1,496 counts a wheel revolution);
* **motor current**: the current the motor model reports, plus white noise, quantised to the ADC's
  least significant bit;
* **IMU**: a 3-axis accelerometer (specific force ``a - g`` in the body frame) and gyro, each with
  white noise, a constant turn-on bias and a bias random walk;
* **arm-angle sensors**: the arm angle plus white noise, quantised (a 12-bit absolute encoder);
* **ground-speed sensor**: the body's horizontal velocity in the body frame, noisy, at a low rate
  (GNSS or optical, default 10 Hz); between its samples the reading is NaN.

Options on every channel: ``dropout`` (probability that a sample is missing: NaN), ``latency``
(seconds; the reading reported at ``t`` is the one taken at ``t - latency``, rounded to whole
sensor periods), and ``noise_scale`` scales every noise, bias and bias walk at once
(0 = ideal sensors, still quantised).

Faults per channel (:class:`SensorFaults` of :class:`ChannelFault`, ``SensorConfig.faults``;
``gym.make(id, sensor_faults={"accel": {"dropout": 0.1}, "ground_speed": {"stuck_at": 0.0,
"start": 3.0, "duration": 3.0}})``): dropout, latency, bias, stuck-at (a value or the last
sample held) within a time window, or the channel absent; seeded, from a stream of their own.

Everything is drawn from one ``numpy.random.Generator`` seeded at construction or :meth:`reset`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from rvas_gym.state import BatchTruth, TruthState
from rvas_gym.vehicle import GRAVITY, N_WHEELS, VehicleParams, get_vehicle


@dataclass(frozen=True)
class SensorConfig:
    """Sensor parameters (SI units). Defaults suit the full-size RVAS; :func:`default_config`
    gives the prototype's.

    :param rate_hz: sample rate of the encoders, current, IMU and arm sensors.
    :param counts_per_rev: encoder counts per wheel revolution.
    :param current_noise_a: white noise on the current reading, A (1 sigma).
    :param current_lsb_a: current ADC resolution, A.
    :param accel_noise: accelerometer white noise, m/s^2 (1 sigma per sample).
    :param accel_bias: accelerometer turn-on bias, m/s^2 (1 sigma, per axis).
    :param accel_bias_walk: accelerometer bias random walk, m/s^2 per sqrt(s).
    :param gyro_noise: gyro white noise, rad/s (1 sigma per sample).
    :param gyro_bias: gyro turn-on bias, rad/s (1 sigma, per axis).
    :param gyro_bias_walk: gyro bias random walk, rad/s per sqrt(s).
    :param arm_noise_rad: arm-angle white noise, rad.
    :param arm_bits: arm-angle sensor resolution, bits per revolution.
    :param ground_speed_rate_hz: ground-speed sensor rate (must divide ``rate_hz``).
    :param ground_speed_noise: ground-speed white noise, m/s.
    :param has_ground_speed: whether the vehicle carries the ground-speed sensor at all (``False``:
        its reading is always NaN; the estimator then bounds its velocity drift by wheel odometry,
        :class:`~rvas_gym.estimation.kinematics.BodyVelocityParams`).
    :param dropout: probability that any one sample of any channel is missing.
    :param latency: delay of every reading, s.
    :param noise_scale: multiplies every noise, bias and bias walk.
    :param faults: per-channel faults (:class:`SensorFaults`; ``None``: none), applied after the
        noise and the options above. The estimator is never told of them.
    """

    rate_hz: float = 100.0
    counts_per_rev: int = 4096
    current_noise_a: float = 0.2
    current_lsb_a: float = 0.05
    accel_noise: float = 0.05
    accel_bias: float = 0.05
    accel_bias_walk: float = 0.002
    gyro_noise: float = 0.003
    gyro_bias: float = 0.002
    gyro_bias_walk: float = 0.0002
    arm_noise_rad: float = 0.001
    arm_bits: int = 12
    ground_speed_rate_hz: float = 10.0
    ground_speed_noise: float = 0.05
    has_ground_speed: bool = True
    dropout: float = 0.0
    latency: float = 0.0
    noise_scale: float = 1.0
    faults: SensorFaults | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "faults", as_faults(self.faults))
        if not isinstance(self.has_ground_speed, (bool, np.bool_)):
            raise ValueError(f"SensorConfig.has_ground_speed must be True or False, got {self.has_ground_speed!r}")
        object.__setattr__(self, "has_ground_speed", bool(self.has_ground_speed))
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in ("has_ground_speed", "faults"):
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"SensorConfig.{f.name} must be a finite number >= 0, got {v!r}")
        if self.rate_hz <= 0 or self.ground_speed_rate_hz <= 0:
            raise ValueError("SensorConfig rates must be positive")
        if self.counts_per_rev < 1 or self.arm_bits < 1:
            raise ValueError("SensorConfig.counts_per_rev and arm_bits must be >= 1")
        ratio = self.rate_hz / self.ground_speed_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"ground_speed_rate_hz={self.ground_speed_rate_hz} must divide rate_hz={self.rate_hz}")
        if self.dropout >= 1:
            raise ValueError(f"SensorConfig.dropout must be < 1, got {self.dropout}")

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def replace(self, **changes) -> "SensorConfig":
        return dataclasses.replace(self, **changes)


def hall_encoder(pulses_per_motor_rev: int = 11, gear_ratio: float = 34.0, quadrature: int = 4) -> int:
    """Counts per wheel revolution of a Hall encoder on the motor shaft (the prototype's)."""
    return int(round(pulses_per_motor_rev * gear_ratio * quadrature))


CHANNELS = ("encoder_counts", "motor_current", "accel", "gyro", "arm_angle", "ground_speed")
"""The measured channels of a :class:`SensorReading`, in the order of ``info["sensor_faults"]``."""

_PER_DEVICE = {"accel", "gyro", "ground_speed"}  # one device a channel: a dropout loses every axis at once


@dataclass(frozen=True)
class ChannelFault:
    """A fault of one sensor channel (:data:`CHANNELS`), in the channel's own units.

    Applied to each sample in this order: ``bias`` is added and ``stuck_at`` replaces the value
    (both only within the window ``start <= t < start + duration``, ``t`` the sample's time since
    the reset), then ``latency`` delays the channel, ``dropout`` loses samples and ``absent``
    loses them all. A channel that samples at a lower rate (the ground speed) is faulted only on
    the samples it takes.

    :param dropout: probability that a sample is missing (NaN): for the wheel-wise channels each
        wheel's sensor on its own, for the IMU's accelerometer and gyro and for the ground-speed
        sensor every axis of the device at once (a lost packet).
    :param latency: delay of this channel, s (rounded to whole sensor periods); NaN until the
        delay has filled.
    :param bias: added to every axis (a number) or per axis (a tuple of the channel's width).
    :param stuck_at: the value reported (a number, every axis) or ``"hold"`` (the last sample
        before ``start`` with every axis present, frozen; with no such sample, as with ``start``
        0, the channel reports nothing, NaN, within the window); ``None``: not stuck.
    :param start: when ``bias`` and ``stuck_at`` begin, s after the reset (the env's reset takes
        its estimator's warm-up samples at the reset's time, 0: a window from 0 covers them too).
    :param duration: how long they last, s (``inf``: to the episode's end).
    :param absent: the channel never reports (every sample NaN).
    """

    dropout: float = 0.0
    latency: float = 0.0
    bias: float | tuple = 0.0
    stuck_at: float | str | None = None
    start: float = 0.0
    duration: float = math.inf
    absent: bool = False

    def __post_init__(self) -> None:
        def number(v) -> bool:
            return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))

        if not (number(self.dropout) and 0.0 <= self.dropout < 1.0):
            raise ValueError(f"ChannelFault.dropout={self.dropout!r} must be a probability in [0, 1)")
        if not (number(self.latency) and 0.0 <= self.latency <= 10.0):
            raise ValueError(f"ChannelFault.latency={self.latency!r} must be a number of seconds in [0, 10]")
        bias = self.bias if isinstance(self.bias, (tuple, list, np.ndarray)) else (self.bias,)
        if not (len(bias) >= 1 and all(number(b) and math.isfinite(b) and abs(b) <= 1e6 for b in bias)):
            raise ValueError(f"ChannelFault.bias={self.bias!r} must be a finite number (or one per axis) within +-1e6")
        object.__setattr__(self, "bias", tuple(float(b) for b in bias) if len(bias) > 1 else float(bias[0]))
        if not (self.stuck_at is None or isinstance(self.stuck_at, str) and self.stuck_at == "hold"
                or number(self.stuck_at) and math.isfinite(self.stuck_at) and abs(self.stuck_at) <= 1e6):
            raise ValueError(f"ChannelFault.stuck_at={self.stuck_at!r} must be None, 'hold' or a finite number "
                             "within +-1e6")
        if not (number(self.start) and math.isfinite(self.start) and self.start >= 0):
            raise ValueError(f"ChannelFault.start={self.start!r} must be a finite number of seconds >= 0")
        if not (number(self.duration) and self.duration > 0 and not math.isnan(self.duration)):
            raise ValueError(f"ChannelFault.duration={self.duration!r} must be a positive number of seconds (or inf)")
        if not isinstance(self.absent, (bool, np.bool_)):
            raise ValueError(f"ChannelFault.absent={self.absent!r} must be True or False")

    def replace(self, **changes) -> "ChannelFault":
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class SensorFaults:
    """Faults of some channels: ``((channel, ChannelFault), ...)`` (:func:`as_faults` builds one
    from ``{channel: ChannelFault or dict of its fields}``, what ``gym.make(id, sensor_faults=...)``
    takes). The faults draw from a random stream of their own (seeded with the sensors), so the
    same seed gives the same sensor noise with and without them."""

    channels: tuple = ()

    def __post_init__(self) -> None:
        seen = set()
        for item in self.channels:
            if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[1], ChannelFault)):
                raise ValueError(f"SensorFaults.channels holds (channel, ChannelFault) pairs, got {item!r}")
            name = item[0]
            if name not in CHANNELS:
                raise ValueError(f"unknown sensor channel {name!r}; choose among {list(CHANNELS)}")
            if name in seen:
                raise ValueError(f"sensor channel {name!r} is given twice")
            seen.add(name)
            bias = item[1].bias
            if isinstance(bias, tuple) and len(bias) != _WIDTHS[name]:
                raise ValueError(f"the bias of channel {name!r} has {len(bias)} axes; the channel has {_WIDTHS[name]}")

    def __bool__(self) -> bool:
        return bool(self.channels)

    def as_dict(self) -> dict[str, ChannelFault]:
        return dict(self.channels)


def as_faults(faults) -> SensorFaults | None:
    """``None``, a :class:`SensorFaults` or ``{channel: ChannelFault or dict of its fields}`` as a
    :class:`SensorFaults` (``None`` for no fault), or ``ValueError`` naming what is wrong."""
    if faults is None or isinstance(faults, SensorFaults):
        return faults or None
    if not isinstance(faults, dict):
        raise ValueError(f"sensor_faults must be a dict {{channel: {{fault: value}}}} over {list(CHANNELS)}, "
                         f"got {faults!r}")
    items = []
    for name, f in faults.items():
        if name not in CHANNELS:
            raise ValueError(f"sensor_faults: unknown channel {name!r}; choose among {list(CHANNELS)}")
        if isinstance(f, dict):
            bad = sorted(set(f) - {x.name for x in dataclasses.fields(ChannelFault)})
            if bad:
                raise ValueError(f"sensor_faults[{name!r}]: unknown fault(s) {bad}; valid: "
                                 f"{[x.name for x in dataclasses.fields(ChannelFault)]}")
            try:
                f = ChannelFault(**f)
            except ValueError as e:
                raise ValueError(f"sensor_faults[{name!r}]: {e}") from None
        if not isinstance(f, ChannelFault):
            raise ValueError(f"sensor_faults[{name!r}] must be a ChannelFault or a dict of its fields, got {f!r}")
        items.append((name, f))
    return SensorFaults(tuple(items)) or None


class FaultInjector:
    """Applies a :class:`SensorFaults` to a vehicle's readings, one sample at a time, from a random
    stream of its own; :attr:`counts` holds, per channel (:data:`CHANNELS`), the sample values the
    faults changed (biased, stuck, delayed, lost) since the reset."""

    def __init__(self, faults: SensorFaults, rate_hz: float, seed):
        self.faults = faults.as_dict()
        self.rate_hz = rate_hz
        self.rng = np.random.default_rng(None if seed is None else [int(seed), 0xFA])
        self.counts = np.zeros(len(CHANNELS), dtype=np.int64)
        self._t0: float | None = None
        self._held: dict[str, np.ndarray] = {}
        self._queues = {name: deque() for name, f in self.faults.items() if f.latency > 0}

    def apply(self, reading: SensorReading) -> None:
        """Fault ``reading`` in place."""
        if self._t0 is None:
            self._t0 = float(reading.time)
        t = float(reading.time) - self._t0
        for k, name in enumerate(CHANNELS):
            f = self.faults.get(name)
            if f is None:
                continue
            arr = getattr(reading, name)
            before = arr.copy()
            taken = np.isfinite(arr)
            active = f.start <= t < f.start + f.duration
            if active and taken.any():
                if f.stuck_at is not None:
                    if f.stuck_at == "hold":
                        held = self._held.get(name)
                        arr[taken] = np.nan if held is None else held[taken]
                    else:
                        arr[taken] = f.stuck_at
                else:
                    arr[taken] = arr[taken] + np.broadcast_to(np.asarray(f.bias, float), arr.shape)[taken]
            elif t < f.start and taken.all():
                self._held[name] = arr.copy()  # what "hold" freezes
            if f.latency > 0:
                q = self._queues[name]
                q.append(arr.copy())
                delay = int(round(f.latency * self.rate_hz))
                arr[:] = q.popleft() if len(q) > delay else np.nan
            if f.dropout > 0:
                lost = (np.full(arr.shape, self.rng.random() < f.dropout) if name in _PER_DEVICE
                        else self.rng.random(arr.shape) < f.dropout)
                arr[lost] = np.nan
            if f.absent:
                arr[:] = np.nan
            changed = ~((arr == before) | (np.isnan(arr) & np.isnan(before)))
            self.counts[k] += int(np.count_nonzero(changed))


SENSOR_KITS: dict[str, SensorConfig] = {
    "rvas": SensorConfig(),
    "prototype": SensorConfig(
        counts_per_rev=hall_encoder(),
        current_noise_a=0.02,
        current_lsb_a=0.01,
        ground_speed_noise=0.01,
    ),
}
"""The sensor kits a vehicle can carry (:attr:`VehicleParams.sensor_kit`): ``"rvas"``, the
full-size vehicle's (4096-count optical encoders, 0.2 A current noise); ``"prototype"``, the small
prototype's (Hall encoders, a small-current ADC, a consumer IMU, a 10 Hz optical ground-speed
sensor). Add an entry to give a custom vehicle its own kit."""


def default_config(vehicle: str | VehicleParams = "rvas", **changes) -> SensorConfig:
    """The sensors of a vehicle's kit (:data:`SENSOR_KITS`, chosen by
    :attr:`VehicleParams.sensor_kit`), with ``changes`` applied to its fields."""
    p = get_vehicle(vehicle)
    try:
        base = SENSOR_KITS[p.sensor_kit]
    except KeyError:
        raise ValueError(f"vehicle {p.name!r} names an unknown sensor kit {p.sensor_kit!r}; "
                         f"known: {sorted(SENSOR_KITS)} (add one to rvas_gym.sensors.SENSOR_KITS)") from None
    return base.replace(**changes) if changes else base


@dataclass
class SensorReading:
    """One sample of every sensor (NaN where a sample is missing).

    :ivar time: the sample's time stamp (of the truth it was taken from, before latency), s.
    :ivar encoder_counts: wheel encoder counts, shape (6,) (float so that NaN marks a dropout).
    :ivar motor_current: motor current, A, shape (6,).
    :ivar accel: accelerometer specific force in the body frame, m/s^2, shape (3,).
    :ivar gyro: gyro rates about the body axes, rad/s, shape (3,).
    :ivar arm_angle: arm angles, rad, shape (6,).
    :ivar ground_speed: body velocity ``(v_x, v_y)`` in the body frame, m/s, NaN between samples.
    :ivar command: the motor commands in force (known to the controller, not measured), shape (6,).
    """

    time: float
    encoder_counts: np.ndarray
    motor_current: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    arm_angle: np.ndarray
    ground_speed: np.ndarray
    command: np.ndarray

    FIELDS = ("encoder_counts", "motor_current", "accel", "gyro", "arm_angle", "ground_speed", "command")


def rotation_matrices(q: np.ndarray) -> np.ndarray:
    """World-from-body rotation matrices ``(N, 3, 3)`` of quaternions ``(N, 4)`` in PyBullet's
    ``(x, y, z, w)`` order: Bullet's own arithmetic (``btMatrix3x3::setRotation``), operation for
    operation, so the result equals ``pybullet.getMatrixFromQuaternion``'s bit for bit (a test
    checks it) without the sensors needing PyBullet. A quaternion need not be normalised. In
    Python floats, row by row: for the few vehicles of an env, NumPy's per-call overhead would
    cost ten times the arithmetic."""
    out = []
    for x, y, z, w in np.asarray(q, dtype=float).reshape(-1, 4).tolist():
        d = x * x + y * y + z * z + w * w
        s = 2.0 / d if d != 0.0 else math.inf  # Bullet's 2 / 0: a zero quaternion gives NaN, as there
        xs, ys, zs = x * s, y * s, z * s
        wx, wy, wz = w * xs, w * ys, w * zs
        xx, xy, xz = x * xs, x * ys, x * zs
        yy, yz, zz = y * ys, y * zs, z * zs
        out.append((1.0 - (yy + zz), xy - wz, xz + wy, xy + wz, 1.0 - (xx + zz), yz - wx, xz - wy, yz + wx,
                    1.0 - (xx + yy)))
    return np.array(out).reshape(-1, 3, 3)


class SensorSuite:
    """All of a vehicle's sensors, seeded.

    :param vehicle: preset name or :class:`VehicleParams` (for the encoder geometry).
    :param config: a :class:`SensorConfig` (default :func:`default_config` for the vehicle).
    :param seed: seed of the noise generator.
    """

    def __init__(self, vehicle: str | VehicleParams = "rvas", config: SensorConfig | None = None,
                 seed: int | None = None):
        self.params = get_vehicle(vehicle)
        self.config = config if config is not None else default_config(self.params)
        if not isinstance(self.config, SensorConfig):
            raise ValueError(f"config must be a SensorConfig, got {type(self.config).__name__}")
        self._kit = self.config.replace(noise_scale=1.0)  # the configuration but its noise scale (sample_batch)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Restart the noise stream (new turn-on biases) and empty the latency queue."""
        c = self.config
        s = c.noise_scale
        self.rng = np.random.default_rng(seed)
        self.accel_bias = self.rng.normal(0.0, c.accel_bias * s, 3) if s > 0 else np.zeros(3)
        self.gyro_bias = self.rng.normal(0.0, c.gyro_bias * s, 3) if s > 0 else np.zeros(3)
        self._queue: deque[SensorReading] = deque()
        self._n = 0
        self._last_time: float | None = None
        self.dropouts = 0
        self.faults = FaultInjector(c.faults, c.rate_hz, seed) if c.faults else None

    def sample(self, truth: TruthState, command=None) -> SensorReading:
        """Sample every sensor from ``truth``; returns the reading due now (after latency):
        :func:`sample_batch` of this suite alone (one implementation for one vehicle and for N)."""
        return sample_batch([self], [truth], [command]).row(0)


_WIDTHS = {"encoder_counts": N_WHEELS, "motor_current": N_WHEELS, "accel": 3, "gyro": 3,
           "arm_angle": N_WHEELS, "ground_speed": 2, "command": N_WHEELS}


@dataclass
class BatchReading(SensorReading):
    """One sensor sample of ``N`` vehicles: the :class:`~rvas_gym.sensors.SensorReading` fields with
    a leading axis of length ``N`` (NaN where a sample is missing): ``time`` ``(N,)``,
    ``encoder_counts``, ``motor_current``, ``arm_angle`` and ``command`` ``(N, 6)``, ``accel`` and
    ``gyro`` ``(N, 3)``, ``ground_speed`` ``(N, 2)``.
    """

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, float).reshape(-1)
        n = self.time.shape[0]
        for name, k in _WIDTHS.items():
            a = np.asarray(getattr(self, name), float)
            if a.shape != (n, k):
                raise ValueError(f"BatchReading.{name} must have shape ({n}, {k}), got {a.shape}")
            setattr(self, name, a)

    def __len__(self) -> int:
        return self.time.shape[0]

    @classmethod
    def stack(cls, readings) -> "BatchReading":
        """Stack a sequence of ``N`` :class:`SensorReading` (vehicle ``i`` the ``i``-th) into one."""
        readings = list(readings)
        if not readings:
            raise ValueError("BatchReading.stack needs at least one SensorReading")
        return cls(np.array([float(r.time) for r in readings]),
                   *(np.stack([np.asarray(getattr(r, f), float) for r in readings]) for f in SensorReading.FIELDS))

    def row(self, i: int) -> SensorReading:
        """Vehicle ``i``'s sample as a :class:`SensorReading` (copies)."""
        return SensorReading(float(self.time[i]), *(getattr(self, f)[i].copy() for f in SensorReading.FIELDS))


def _empty_like(r: SensorReading) -> SensorReading:
    """A reading with every measurement missing (before the latency queue has filled)."""
    return SensorReading(r.time, *(np.full_like(getattr(r, f), np.nan) for f in SensorReading.FIELDS))


_SENSED = ("time", "wheel_angle", "motor_current", "orientation", "acceleration", "angular_velocity", "arm_angle",
           "velocity")
"""The truth's fields the sensors read."""


def sample_batch(suites: list[SensorSuite], truth, commands):
    """Every sensor of several suites at once (a vector environment's vehicles; one suite is
    :meth:`SensorSuite.sample`), as one :class:`~rvas_gym.estimation.batch.BatchReading` (row ``i``
    is suite ``i``'s reading): each suite draws its noise from its own stream, in the order and
    amounts it would alone, the arithmetic runs once over all vehicles, then each suite's dropout,
    faults and latency queue act on its row. Each suite's state (biases, sample count, clock, queue)
    advances as if it had sampled alone, so a row does not depend on the other suites (test checked,
    bit for bit). Suites may differ in their noise scale (domain randomisation); suites of other
    sensor kits sample one by one.

    Per sample and suite: encoder counts (the wheel angle quantised to ``counts_per_rev``), motor
    current (white noise, then the current sensor's LSB), the accelerometer's specific force and
    the gyro's rates in the body frame (white noise on a bias that random-walks over ``dt``), arm
    angles (white noise, then the sensor's bits), the ground speed every ``rate_hz /
    ground_speed_rate_hz`` samples (NaN between, and always on a kit without one); the command as
    given (NaN for ``None``).

    :param suites: ``N`` sensor suites.
    :param truth: the vehicles' truth, a :class:`~rvas_gym.state.BatchTruth` or ``N``
        :class:`~rvas_gym.state.TruthState`.
    :param commands: ``(N, 6)`` normalised motor commands (or ``N`` of them, ``None`` for unknown).
    """
    n = len(suites)
    if n == 0:
        raise ValueError("sample_batch needs at least one sensor suite")
    c = suites[0].config
    if n > 1 and any(s.config is not c and s._kit != suites[0]._kit for s in suites):
        rows = truth if not isinstance(truth, BatchTruth) else [truth.row(i) for i in range(n)]
        return BatchReading.stack([sample_batch([s], [t], [u]).row(0) for s, t, u in zip(suites, rows, commands)])
    if isinstance(truth, BatchTruth):
        tv = {f: getattr(truth, f) for f in _SENSED}
    else:
        rows = list(truth)
        tv = {f: np.array([getattr(t, f) for t in rows], dtype=float) for f in _SENSED}
    if tv["time"].shape[0] != n:
        raise ValueError(f"sample_batch got {n} suites and the truth of {tv['time'].shape[0]} vehicles")
    sc = np.array([s.config.noise_scale for s in suites]) if n > 1 else c.noise_scale
    sc_col = sc[:, None] if n > 1 else sc
    every = int(round(c.rate_hz / c.ground_speed_rate_hz))
    time_ = np.asarray(tv["time"], float)
    last = np.array([c.period if s._last_time is None else np.nan for s in suites])
    prev = np.array([np.nan if s._last_time is None else s._last_time for s in suites])
    dt = np.where(np.isnan(prev), last, np.maximum(time_ - np.nan_to_num(prev), 0.0))
    walk = (sc > 0) & (dt > 0)
    gs_due = np.array([s._n % every == 0 for s in suites])
    # each suite's draws in its own order: current (6), [accel walk (3), gyro walk (3)], accel (3),
    # gyro (3), arm (6), [ground speed (2)]; then the dropout uniforms
    z = np.zeros((n, 26))
    for i, s in enumerate(suites):
        k = 6 + (6 if walk[i] else 0) + 12 + (2 if gs_due[i] else 0)
        d = s.rng.standard_normal(k)
        z[i, :6] = d[:6]
        o = 6
        if walk[i]:
            z[i, 6:12] = d[6:12]
            o = 12
        z[i, 12:24] = d[o:o + 12]
        if gs_due[i]:
            z[i, 24:26] = d[o + 12:o + 14]
    counts = np.floor(tv["wheel_angle"] / (2 * np.pi) * c.counts_per_rev)
    cur = tv["motor_current"] + z[:, :6] * c.current_noise_a * sc_col
    if c.current_lsb_a > 0:
        cur = np.round(cur / c.current_lsb_a) * c.current_lsb_a
    rot = rotation_matrices(tv["orientation"])
    g_body = (np.transpose(rot, (0, 2, 1)) @ np.array([0.0, 0.0, -GRAVITY])[None, :, None])[:, :, 0]
    ab = np.array([s.accel_bias for s in suites])
    gb = np.array([s.gyro_bias for s in suites])
    sq = np.sqrt(np.where(walk, dt, 0.0))[:, None]
    ab = np.where(walk[:, None], ab + z[:, 6:9] * (c.accel_bias_walk * sc_col * sq), ab)
    gb = np.where(walk[:, None], gb + z[:, 9:12] * (c.gyro_bias_walk * sc_col * sq), gb)
    accel = tv["acceleration"] - g_body + ab + z[:, 12:15] * c.accel_noise * sc_col
    gyro = tv["angular_velocity"] + gb + z[:, 15:18] * c.gyro_noise * sc_col
    lsb = 2 * np.pi / 2**c.arm_bits
    arm = np.round((tv["arm_angle"] + z[:, 18:24] * c.arm_noise_rad * sc_col) / lsb) * lsb
    gs = np.where((gs_due & c.has_ground_speed)[:, None],
                  tv["velocity"][:, :2] + z[:, 24:26] * c.ground_speed_noise * sc_col, np.nan)
    cmd = np.array([np.full(N_WHEELS, np.nan) if u is None else np.asarray(u, float) for u in commands], float)
    out = BatchReading(time_.copy(), counts, cur, accel, gyro, arm, gs, cmd.reshape(n, N_WHEELS))
    delay = int(round(c.latency * c.rate_hz))
    for i, s in enumerate(suites):
        s.accel_bias, s.gyro_bias = ab[i], gb[i]
        s._last_time = float(time_[i])
        s._n += 1
        if c.dropout > 0:
            for name in CHANNELS:
                arr = getattr(out, name)[i]
                lost = s.rng.random(arr.shape) < c.dropout
                s.dropouts += int(np.count_nonzero(lost & ~np.isnan(arr)))
                arr[lost] = np.nan
        if s.faults is not None:  # in place, on views of the row
            s.faults.apply(SensorReading(float(out.time[i]), *(getattr(out, f)[i] for f in SensorReading.FIELDS)))
        if delay > 0:  # the latency queue: the reading due now, or none yet
            s._queue.append(out.row(i))
            r = _empty_like(s._queue[0]) if len(s._queue) <= delay else s._queue.popleft()
            out.time[i] = r.time
            for f in SensorReading.FIELDS:
                getattr(out, f)[i] = getattr(r, f)
    return out
