"""State records shared by the simulator (ground truth) and the estimator.

Field names are the package's vocabulary: an estimate and the truth of the same quantity carry the
same name and unit, so ``estimate.slip_ratio - truth.slip_ratio`` is the estimation error.
Per-wheel arrays have shape ``(6,)`` in the order ``FL, FR, ML, MR, RL, RR``
(:data:`rvas_gym.vehicle.WHEEL_NAMES`). No PyBullet here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


@dataclass
class VehicleState:
    """The fields every state record of the vehicle has, SI units throughout: what the simulator
    knows (:class:`TruthState`) and what the estimator makes of the sensors (:class:`EstimatedState`)
    both carry them, with the same names, units and signs, so ``estimate.x - truth.x`` is the
    estimation error of ``x``. Per-wheel arrays have shape ``(6,)``.

    :ivar time: simulated time (of the truth, or of the sensor sample an estimate is from), s.
    :ivar slip_ratio: eq. (2), ``(R omega - v_tx) / max(|R omega|, |v_tx|, v_eps)``.
    :ivar slip_angle: eq. (2), ``-atan(v_ty / max(|v_tx|, v_eps))``, rad.
    :ivar longitudinal_force: tire force along the wheel heading ``F_tx``, N (estimate: eq. 16 / 26).
    :ivar lateral_force: tire force along the wheel axis (left) ``F_ty``, N (estimate: eq. 20).
    :ivar vertical_force: tire force along the ground normal ``F_tz``, N, >= 0 (estimate: eq. 19 or 17-18).
    :ivar omega: wheel spin rate about its axis in the inertial frame, rad/s (the rate in eq. 1).
    :ivar omega_dot: its time derivative, rad/s^2.
    :ivar wheel_angle: wheel joint angle relative to its arm (what an encoder measures), rad.
    :ivar wheel_rate: wheel joint rate relative to its arm, rad/s (``omega`` minus the body's
        pitch rate and the arm's rate).
    :ivar wheel_velocity_x: wheel-centre velocity along the heading ``v_tx`` (eq. 3), m/s.
    :ivar wheel_velocity_y: wheel-centre velocity along the axis ``v_ty`` (eq. 3), m/s.
    :ivar arm_angle: ``theta_arm``, rad (the vehicle module's docstring gives the convention).
    :ivar arm_rate: ``theta_arm_dot``, rad/s.
    :ivar motor_torque: the drive torque on the wheel, N m (estimate: eq. 24-25 for the DC motor).
    :ivar rpy: roll, pitch, yaw, rad.
    :ivar velocity: c.g. velocity in the body frame ``(v_x, v_y, v_z)``, m/s (the estimate's
        ``v_z`` is 0).
    :ivar acceleration: c.g. acceleration in the body frame, m/s^2.
    :ivar angular_velocity: body rates ``(phi_dot, theta_dot, psi_dot)`` about the body axes, rad/s.
    :ivar contact: whether the tire touches the ground, per wheel, bool (the estimate's:
        ``EstimatorConfig.contact_load``). Off the ground the slip ratio, the slip angle and the
        lateral force are 0 in both.
    """

    time: float
    slip_ratio: np.ndarray
    slip_angle: np.ndarray
    longitudinal_force: np.ndarray
    lateral_force: np.ndarray
    vertical_force: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray
    wheel_angle: np.ndarray
    wheel_rate: np.ndarray
    wheel_velocity_x: np.ndarray
    wheel_velocity_y: np.ndarray
    arm_angle: np.ndarray
    arm_rate: np.ndarray
    motor_torque: np.ndarray
    rpy: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    angular_velocity: np.ndarray
    contact: np.ndarray

    def as_dict(self) -> dict:
        """The fields as a plain dict (copies)."""
        return {f.name: _copy(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _copy(value):
    return dict(value) if isinstance(value, dict) else np.copy(value)


COMMON_FIELDS = tuple(f.name for f in dataclasses.fields(VehicleState))
"""Names of the fields that the truth and the estimate share (:class:`VehicleState`)."""


@dataclass
class TruthState(VehicleState):
    """Ground truth of the simulated vehicle after a physics step: every :class:`VehicleState`
    field (``omega_dot`` and ``acceleration`` over the last physics step), and what only the
    simulator knows:

    :ivar aligning_torque: self-aligning torque ``T_self`` about the ground normal, N m, per wheel.
    :ivar rolling_resistance_torque: rolling-resistance moment about the spin axis, N m, per wheel.
    :ivar mu: friction coefficient of the terrain under the wheel (on a soft soil, the grip the tire
        gets: ``min(mu, F_max / F_z)``, the soil's shear strength, :mod:`rvas_gym.models.soil`).
    :ivar motor_current: current the motor's current sensor reads, A.
    :ivar sinkage: how deep the wheel has sunk into a soil with ``"slip"`` sinkage, m, per wheel
        (:func:`rvas_gym.models.soil.sinkage_step`; zero elsewhere and off the ground).
    :ivar position: c.g. position in the world, m, shape (3,).
    :ivar orientation: quaternion ``(x, y, z, w)``, world from body.
    """

    aligning_torque: np.ndarray
    rolling_resistance_torque: np.ndarray
    mu: np.ndarray
    motor_current: np.ndarray
    position: np.ndarray
    orientation: np.ndarray
    sinkage: np.ndarray


@dataclass
class BatchTruth(TruthState):
    """The ground truth of ``N`` vehicles after the same physics step: every :class:`TruthState`
    field with a leading axis of length ``N`` (per-wheel fields ``(N, 6)``, ``rpy``, ``velocity``,
    ``acceleration``, ``angular_velocity`` and ``position`` ``(N, 3)``, ``orientation`` ``(N, 4)``,
    ``time`` ``(N,)``). :meth:`row` is vehicle ``i``'s :class:`TruthState`. What a vector
    environment's batched sensors, rewards and observations read, all at once."""

    def __len__(self) -> int:
        return self.time.shape[0]

    @classmethod
    def stack(cls, truths) -> "BatchTruth":
        """``N`` :class:`TruthState` (vehicle ``i`` the ``i``-th) as one batch (copies)."""
        truths = list(truths)
        if not truths:
            raise ValueError("BatchTruth.stack needs at least one TruthState")
        return cls(**{name: np.stack([np.asarray(getattr(t, name)) for t in truths]) for name in TRUTH_FIELDS})

    def row(self, i: int) -> TruthState:
        """Vehicle ``i``'s truth (views into the batch's arrays, which nothing writes afterwards;
        ``time`` a Python ``float``)."""
        kw = {name: getattr(self, name)[i] for name in TRUTH_FIELDS}
        kw["time"] = float(self.time[i])
        return TruthState(**kw)


TRUTH_FIELDS = tuple(f.name for f in dataclasses.fields(TruthState))
"""Names of :class:`TruthState`'s fields."""


@dataclass
class EstimatedState(VehicleState):
    """What the estimator (:class:`rvas_gym.estimation.Estimator`) makes of the sensors: every
    :class:`VehicleState` field (``velocity`` is ``(v_x, v_y, 0)``; ``acceleration`` the IMU's
    specific force plus gravity; ``angular_velocity`` the gyro's), and the estimator's own:

    :ivar cornering_stiffness: online ``C_alpha``, N/rad (eq. 21-23).
    :ivar low_slip: whether the vehicle is in eq. (20)'s low-slip regime ``|a_y| < 3 m/s^2``.
    :ivar skipped: missing samples so far, per channel group (``wheel``, ``arm``, ``imu``).
    """

    cornering_stiffness: float
    low_slip: bool
    skipped: dict
