"""In-wheel motor models: pure, vectorised over wheels, with scalar fast paths for the substep.

* :class:`IdealMotor` (the :data:`~rvas_gym.vehicle.RVAS` preset): the commanded torque, limited by
  a peak torque, a power limit ``P / |omega|`` and a top speed.
* :class:`DCMotor` (the :data:`~rvas_gym.vehicle.PROTOTYPE` preset, the CHR-GM25-370 gear motor):
  armature resistance, back-EMF, PWM duty and the current-dependent torque constant of the paper's
  section 5.3 (:func:`torque_constant`); the armature's mean current follows the mean voltage
  ``u V`` (continuous conduction), so the free speed scales with the duty, and ``T = k_t(i) i``
  (eq. 24).

Both take a *normalised* command ``u`` in ``[-1, 1]`` per wheel (for the DC motor ``u = pwm/255``
with the sign choosing the H-bridge direction) and return the torque at the wheel and the current
a current sensor in series with the motor reads.
"""

from __future__ import annotations

import math

import numpy as np

from rvas_gym.vehicle import DCMotorParams, IdealMotorParams


def torque_constant(params: DCMotorParams, current):
    """``k_t(i)`` of the paper's section 5.3, N m/A, for the current ``i`` (A; its magnitude counts).

    ``kt_rated`` for ``|i| <= i_rated``, falling linearly to ``kt_stall`` at ``i_stall`` and held
    there beyond: the torque constant of eq. (24)-(25), ``T = k_t(|i|) i pwm/255``. Pure and
    vectorised; the one definition that :class:`DCMotor` and the estimator
    (:func:`rvas_gym.estimation.forces.dc_motor_torque`) use. (:meth:`DCMotor.torque_damping_scalar`
    keeps an inline scalar copy for the physics substep, tested against this one.)
    """
    i = np.abs(np.asarray(current, float))
    frac = np.clip((i - params.i_rated_a) / (params.i_stall_a - params.i_rated_a), 0.0, 1.0)
    return params.kt_rated_nm_a - frac * (params.kt_rated_nm_a - params.kt_stall_nm_a)


class IdealMotor:
    """Torque source with a peak torque, a power limit and a top speed.

    Available torque ``T_avail(omega) = min(T_max, P_max / |omega|)``; the commanded torque
    ``u T_max`` is clipped to ``+-T_avail``. Torque in the direction of rotation fades linearly to
    zero over the last 5% below ``max_speed_rad_s`` and is zero above it (braking torque is not
    limited by speed). The reported current is the electrical power
    over a nominal 400 V bus (``T omega / 400``), a stand-in for a phase-current sensor.
    """

    bus_voltage_v = 400.0

    def __init__(self, params: IdealMotorParams):
        self.params = params
        self.max_torque = params.max_torque_nm

    def torque(self, command, omega):
        """Torque at the wheel, N m, for commands ``u`` in [-1, 1] and wheel speeds ``omega`` (rad/s):
        :meth:`torque_damping_scalar`'s torque, vectorised."""
        p = self.params
        u = np.minimum(np.maximum(np.asarray(command, float), -1.0), 1.0)  # np.clip's value, without its overhead
        omega = np.asarray(omega, float)
        t = u * p.max_torque_nm
        a = np.abs(omega)
        lim = np.where(a * p.max_torque_nm > p.max_power_w, p.max_power_w / np.maximum(a, 1e-300), np.inf)
        t = np.minimum(np.maximum(t, -lim), lim)
        fade = (p.max_speed_rad_s - a) / (0.05 * p.max_speed_rad_s)
        return np.where((t * omega > 0.0) & (fade < 1.0), t * np.maximum(fade, 0.0), t)

    def torque_damping_scalar(self, u: float, omega: float) -> tuple[float, float]:
        """Torque and its damping ``b = -dT/domega >= 0`` (N m s/rad) for the physics substep.

        The simulator integrates the motor's speed dependence implicitly with ``b``
        (the physics substep, :mod:`rvas_gym.sim.world`), so the speed limits do not chatter.
        """
        p = self.params
        t = u * p.max_torque_nm
        a = abs(omega)
        b = 0.0
        if a * p.max_torque_nm > p.max_power_w:
            lim = p.max_power_w / a
            if t > lim or t < -lim:
                t = lim if t > 0 else -lim
                b = lim / a
        if t * omega > 0.0:
            # fade to zero over the last 5% below top speed (and none above)
            width = 0.05 * p.max_speed_rad_s
            fade = (p.max_speed_rad_s - a) / width
            if fade < 1.0:
                if fade <= 0.0:
                    return 0.0, 0.0
                b = b * fade + abs(t) / width
                t *= fade
        return t, b

    def current(self, command, omega):
        """Current reading, A: mechanical power over the bus voltage (negative when regenerating)."""
        return self.torque(command, omega) * np.asarray(omega, float) / self.bus_voltage_v


class DCMotor:
    """Brushed DC gear motor under PWM, with the torque constant ``k_t(i)`` of section 5.3.

    The H-bridge switches the supply at the PWM frequency and the armature current freewheels
    through the bridge in the off-time; with the armature's inductance filtering the switching
    (continuous conduction), the current follows the *mean* voltage ``u V`` (``u = pwm/255``, its
    sign the bridge's direction)::

        i = (u V - k_e omega) / R_a,    T = k_t(|i|) i   (eq. 24)

    with ``k_t(i) = kt_rated`` for ``|i| <= i_rated``, falling linearly to ``kt_stall`` at ``i_stall``
    and held there beyond. So the no-load speed is ``u V / k_e``: at 30% PWM the motor runs free at
    30% of its full-duty speed, and a wheel turning faster than that is braked (the current
    reverses). The current sensor, in series with the armature, reads ``i``. With ``u = 0`` the
    bridge is open: no current, no torque.

    The paper's eq. (25), ``T = k_t(i) i pwm/255``, is the estimator's torque law on the measured
    current (:func:`rvas_gym.estimation.forces.dc_motor_torque`; the paper's remedy for "the average
    voltage changes and the average current changes"); the simulator does not use it.
    """

    def __init__(self, params: DCMotorParams):
        self.params = params
        self.max_torque = params.kt_stall_nm_a * params.i_stall_a

    def torque_constant(self, current):
        """``k_t(i)`` of section 5.3 (eq. 24-25), N m/A, for current magnitude ``|i|`` (A): the
        module's :func:`torque_constant` with this motor's parameters."""
        return torque_constant(self.params, current)

    def current(self, command, omega):
        """Mean armature current, A (what the current sensor reads)."""
        p = self.params
        u = np.clip(np.asarray(command, float), -1.0, 1.0)
        i = (u * p.supply_v - p.back_emf_v_s_rad * np.asarray(omega, float)) / p.resistance_ohm
        return np.where(u == 0.0, 0.0, i)

    def torque(self, command, omega):
        """Mean torque at the wheel, N m (eq. 24 on the mean current)."""
        i = self.current(command, omega)
        return self.torque_constant(i) * i

    def torque_damping_scalar(self, u: float, omega: float) -> tuple[float, float]:
        """Torque and its damping ``b = -dT/domega >= 0`` (N m s/rad) for the physics substep.

        The torque is :meth:`torque` with :func:`torque_constant`'s ``k_t(i)`` written inline for
        scalars because this runs in the physics hot loop (tests check it against the vectorised
        law). ``b = (k_t + k_t'(|i|) |i|) k_e / R_a``: the back-EMF brakes the wheel, and with the
        prototype's ``J_w`` (1.6e-5 kg m^2) that damping has a time constant of 0.3 ms, far below
        the physics step; the simulator integrates it implicitly.
        """
        if u == 0.0:
            return 0.0, 0.0
        p = self.params
        i = (u * p.supply_v - p.back_emf_v_s_rad * omega) / p.resistance_ohm
        a = abs(i)
        if a <= p.i_rated_a:
            kt, slope = p.kt_rated_nm_a, 0.0
        elif a >= p.i_stall_a:
            kt, slope = p.kt_stall_nm_a, 0.0
        else:
            slope = -(p.kt_rated_nm_a - p.kt_stall_nm_a) / (p.i_stall_a - p.i_rated_a)
            kt = p.kt_rated_nm_a + slope * (a - p.i_rated_a)
        b = (kt + slope * a) * p.back_emf_v_s_rad / p.resistance_ohm
        return kt * i, (b if b > 0.0 else 0.0)


def make_motor(params: IdealMotorParams | DCMotorParams) -> IdealMotor | DCMotor:
    """The motor model for a vehicle's motor parameters."""
    if isinstance(params, IdealMotorParams):
        return IdealMotor(params)
    if isinstance(params, DCMotorParams):
        return DCMotor(params)
    raise ValueError(f"unknown motor parameters {params!r}")
