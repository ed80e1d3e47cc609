"""The end of a control step for N vehicles at once: what the single env (N = 1) and the vector env
share after the physics, the sensors and the estimator have run.

An RVAS environment's step is: check each action and turn it into motor commands
(:meth:`RVASEnv._begin_step <rvas_gym.envs.RVASEnv._begin_step>`), the physics of every vehicle of
one client (:func:`~rvas_gym.sim.shared.step_shared`), the user's reward terms
(:func:`user_rewards`), the sensors (:func:`~rvas_gym.sensors.sample_batch`) and the estimator
(:func:`~rvas_gym.estimation.factory.make_batch_estimator`'s) over all vehicles, then :func:`end_step`: the
friction estimate, termination, the reward (built-in terms once over the batch, a user's per
vehicle), each vehicle's record of the step, the observation (one call for a batched observation
type, else per vehicle) and ``info``. :class:`~rvas_gym.envs.RVASEnv` runs it at N = 1 and
:class:`~rvas_gym.envs.vector.RVASVectorEnv` at N; ``envs`` are the vehicles' per-episode records
(:class:`RVASEnv` objects), whose configuration the first one gives for all.
"""

from __future__ import annotations

import numpy as np

from rvas_gym.estimation.friction import wheel_speed
from rvas_gym.envs import observations as obs_mod
from rvas_gym.envs import tasks as task_mod


def batched_observation(env) -> bool:
    """Whether ``env``'s observation (and its critic's, if privileged) is one call for all vehicles."""
    return env._obs.batched and (not env.privileged or env._critic.batched)


def displacement(envs, truth) -> np.ndarray:
    """Each vehicle's c.g. move in the world's ``(x, y)`` over the step, ``(N, 2)`` (before the
    vehicles' records take the step's truth)."""
    return truth.position[:, :2] - np.array([e._truth.position[:2] for e in envs])


def termination(envs, truth) -> np.ndarray:
    """Each vehicle's ``"rollover"``, ``"off_terrain"`` or ``None`` (an object array of N)."""
    return task_mod.terminations(truth, [e.world.terrain for e in envs], envs[0].params.body_size[0])


def user_rewards(envs, truth, begun, guards, where: str = "no sub-environment was stepped", name_rows: bool = True):
    """The user's reward terms of every vehicle, right after the physics: a failing term undoes
    every vehicle's physics (``guards``, :meth:`RVASEnv._guard <rvas_gym.envs.RVASEnv._guard>`) and
    raises, naming the term, the step (``where`` says what became of it) and, with ``name_rows``, the
    sub-environment; ``None`` (nothing to evaluate) without guards."""
    if guards is None:
        return None
    first = envs[0]
    acts = np.array([ctx[0] for _, ctx in begun])
    applied = np.array([(ctx[2], ctx[3]) for _, ctx in begun], dtype=float)
    prev = np.array([e.prev_action for e in envs])
    inputs = task_mod.RewardInputs(truth, applied, acts, prev, first.params, first.speed_sigma,
                                   termination(envs, truth), displacement(envs, truth), first.dt)
    try:
        if not name_rows and len(envs) == 1:
            values = task_mod.user_term_values(inputs.row(0), first.reward_weights, first.reward_terms,
                                               f" at step {first.steps} ({where})")
            return {k: np.array([v]) for k, v in values.items()}
        return task_mod.user_values_batch(inputs, first.reward_weights, first.reward_terms,
                                          f" at step {first.steps} ({where})")
    except task_mod.RewardTermError:
        for env, guard in zip(envs, guards):
            env._undo(guard)
        raise


def end_step(envs, truth, readings, est, begun, user=None, batched_obs: bool = True):
    """The step's end for every vehicle at once (the module docstring): returns ``(obs, rewards,
    terminated, step_info)``, ``step_info`` a dict of ``(N, ...)`` arrays (and, with
    ``info_level="full"``, the per-vehicle truth and estimate dicts under ``"_per_env"``).

    :param truth: the step's last :class:`~rvas_gym.state.BatchTruth`.
    :param readings: the step's :class:`~rvas_gym.sensors.BatchReading` samples, oldest first.
    :param est: the estimate after the last of them (a :class:`~rvas_gym.estimation.batch.BatchEstimate`).
    :param begun: per vehicle, what :meth:`RVASEnv._begin_step <rvas_gym.envs.RVASEnv._begin_step>` returned.
    :param user: the user's reward terms already evaluated (:func:`user_rewards`).
    """
    n, first = len(envs), envs[0]
    acts = np.array([ctx[0] for _, ctx in begun])
    clipped = np.array([ctx[1] for _, ctx in begun], dtype=np.int64)
    applied = np.array([(ctx[2], ctx[3]) for _, ctx in begun], dtype=float)
    prev = np.array([e.prev_action for e in envs])
    mu = first.friction.advance(np.array([e.friction.mu for e in envs]), est.slip_ratio, est.longitudinal_force,
                                est.lateral_force, est.vertical_force,
                                wheel_speed(first.params, est.omega, est.wheel_velocity_x))
    terminated_by = termination(envs, truth)
    inputs = task_mod.RewardInputs(truth, applied, acts, prev, first.params, first.speed_sigma, terminated_by,
                                   displacement(envs, truth), first.dt)
    rewards, terms = task_mod.compute_rewards(inputs, first.reward_weights, first.reward_terms,
                                              first.only_positive_rewards, user=user or {})
    truth_rows = [truth.row(i) for i in range(n)]
    est_rows = est.rows()
    reading_rows = [[r.row(i) for r in readings] for i in range(n)] if not batched_obs else None
    commands = np.empty((n, 2))
    for i, e in enumerate(envs):
        e.clipped_total += int(clipped[i])
        e.friction.mu = mu[i]
        e.steps += 1
        e.prev_action = acts[i]
        e._truth, e._est = truth_rows[i], est_rows[i]
        if reading_rows is not None:
            e._readings = tuple(reading_rows[i])
            e._reading = e._readings[-1]
        commands[i] = e._next_command()
        if terminated_by[i] is not None:
            e._needs_reset = True
    if batched_obs:
        src = obs_mod.ObservationSources(truth, est, readings[-1], mu, commands, acts, tuple(readings))
        pol = first._obs.observe(src)
        if first.preview is not None:
            pol = np.concatenate([pol, np.stack([e._preview_obs(e._truth) for e in envs])], axis=1)
        obs = pol if not first.privileged else {"policy": pol, "critic": first._critic.observe(src)}
    else:
        per = [e._observation(commands[i]) for i, e in enumerate(envs)]
        obs = np.stack(per) if not first.privileged else {k: np.stack([o[k] for o in per]) for k in per[0]}
    info = {f"reward_{k}": v for k, v in terms.items()}
    info["drive_power"] = task_mod.drive_power(truth.motor_torque, truth.wheel_rate)
    info["command"] = commands
    info["clipped_actions"] = clipped
    info["step"] = np.array([e.steps for e in envs], dtype=np.int64)
    if first.sensor_faults is not None:
        info["sensor_faults"] = np.array([e.faulted_samples() for e in envs])
    info["command_applied"] = applied
    info["terminated_by"] = terminated_by
    if first.info_level == "full":
        info["_per_env"] = [{"truth": e._truth.as_dict(), "estimate": e._est.as_dict()} for e in envs]
    return obs, rewards, terminated_by != None, info  # noqa: E711 - elementwise on an object array
