"""The environment's configuration and behaviour: each reward term in a constructed state, reward
weights and extra terms, each termination cause, residual actions, observation types, the prototype
in the env, sensor and estimator options, copies refused, and the vehicle quantities they all use."""

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from conftest import reward_alone
import rvas_gym  # noqa: F401
from rvas_gym.envs import observations as obs_mod
from rvas_gym.envs import tasks
from rvas_gym.models.motor import make_motor
from rvas_gym.sensors import default_config
from rvas_gym.state import COMMON_FIELDS, EstimatedState, TruthState
from rvas_gym.vehicle import PROTOTYPE, RVAS

SMALL = {"kind": "rough", "size": (40.0, 12.0), "resolution": 0.2, "params": {"amplitude": 0.03}}


def _truth(**fields) -> TruthState:
    """A truth record at rest with every array zero, some fields set."""
    base = {f: np.zeros(6) for f in COMMON_FIELDS}
    base.update(time=0.0, rpy=np.zeros(3), velocity=np.zeros(3), acceleration=np.zeros(3),
                angular_velocity=np.zeros(3), aligning_torque=np.zeros(6), rolling_resistance_torque=np.zeros(6),
                mu=np.full(6, 0.8), contact=np.ones(6, bool), motor_current=np.zeros(6), position=np.zeros(3),
                orientation=np.array([0.0, 0.0, 0.0, 1.0]), sinkage=np.zeros(6))
    base.update(fields)
    return TruthState(**base)


def _inputs(truth=None, command=(0.0, 0.0), action=np.zeros(6), previous=np.zeros(6), terminated_by=None):
    return tasks.RewardInputs(truth or _truth(), command, np.asarray(action, float), np.asarray(previous, float),
                              RVAS, 0.5, terminated_by)


# ------------------------------------------------------------------ reward terms, one by one
def test_speed_and_yaw_terms_are_gaussian_kernels_of_the_tracking_error():
    v = np.array([2.0, 0.0, 0.0])
    assert tasks.reward_speed(_inputs(_truth(velocity=v), (2.0, 0.0))) == 1.0
    assert tasks.reward_speed(_inputs(_truth(velocity=v), (2.5, 0.0))) == pytest.approx(math.exp(-1.0), rel=1e-12)
    r = np.array([0.0, 0.0, -0.3])
    assert tasks.reward_yaw_rate(_inputs(_truth(angular_velocity=r), (0.0, 0.0))) == pytest.approx(math.exp(-1.0))
    assert tasks.reward_yaw_rate(_inputs(_truth(angular_velocity=r), (0.0, -0.3))) == 1.0


def test_slip_term_is_minus_the_mean_squared_slip_ratio():
    slip = np.array([0.1, -0.1, 0.3, 0.0, 0.0, 0.0])
    assert tasks.reward_slip(_inputs(_truth(slip_ratio=slip))) == pytest.approx(-(0.01 + 0.01 + 0.09) / 6, rel=1e-12)


def test_energy_term_counts_drawn_power_only_relative_to_the_peak_and_saturates_at_minus_one():
    peak = RVAS.peak_drive_power  # 6 * 600 N m * 20 rad/s = 72 kW
    assert peak == pytest.approx(72e3)
    torque = np.array([600.0, 600.0, -600.0, 0.0, 0.0, 0.0])
    rate = np.array([5.0, 5.0, 5.0, 5.0, 0.0, 0.0])  # two wheels drive (3 kW each), one regenerates
    s = _inputs(_truth(motor_torque=torque, wheel_rate=rate))
    assert tasks.drive_power(torque, rate) == pytest.approx(6000.0)
    assert tasks.reward_energy(s) == pytest.approx(-6000.0 / peak)
    huge = _inputs(_truth(motor_torque=np.full(6, 1e6), wheel_rate=np.full(6, 1e3)))
    assert tasks.reward_energy(huge) == -1.0


def test_action_rate_and_rollover_terms():
    assert tasks.reward_action_rate(_inputs(action=np.full(6, 0.5), previous=np.full(6, 0.3))) == pytest.approx(-0.04)
    assert tasks.reward_rollover(_inputs(terminated_by="rollover")) == -1.0
    assert tasks.reward_rollover(_inputs(terminated_by="off_terrain")) == 0.0
    assert tasks.reward_rollover(_inputs()) == 0.0


def test_weights_scale_terms_a_zero_weight_skips_the_term_and_extra_terms_join():
    def exploding(_):
        raise AssertionError("a term with weight 0 must not be evaluated")

    terms = tasks.reward_terms({"bonus": lambda s: 2.0, "never": exploding})
    weights = tasks.reward_weights({"speed": 3.0, "never": 0.0}, {"bonus": None, "never": None})
    s = _inputs(_truth(velocity=np.array([1.0, 0.0, 0.0])), (1.0, 0.0))
    reward, parts = reward_alone(s, weights, terms)
    assert parts["speed"] == 3.0 and parts["bonus"] == 2.0 and parts["never"] == 0.0
    assert parts["yaw_rate"] == 0.5  # default weight, perfect tracking
    assert reward == pytest.approx(5.5)


def test_bad_reward_configuration_is_refused_with_the_valid_names():
    with pytest.raises(ValueError, match="unknown reward term.*terms:"):
        gym.make("RVAS-v0", reward_weights={"sped": 1.0})
    with pytest.raises(ValueError, match="finite"):
        gym.make("RVAS-v0", reward_weights={"speed": float("nan")})
    with pytest.raises(ValueError, match="built-in"):
        gym.make("RVAS-v0", reward_terms={"speed": lambda s: 0.0})


def test_reward_weights_reach_the_environment():
    """Only the speed term, weight 2: the env's reward is 2 exp(-((v_x - v_cmd)/0.5)^2), computed
    here from the truth and the command the step was judged by."""
    only_speed = {k: 0.0 for k in tasks.REWARD_WEIGHTS}
    only_speed["speed"] = 2.0
    env = gym.make("RVAS-v0", terrain=SMALL, reward_weights=only_speed)
    try:
        env.reset(seed=0)
        for _ in range(20):
            _, reward, _, _, info = env.step(np.full(6, 0.5, np.float32))
            v_cmd = info["command_applied"][0]
            assert reward == pytest.approx(2.0 * math.exp(-((info["truth"]["velocity"][0] - v_cmd) / 0.5) ** 2), rel=1e-12)
    finally:
        env.close()


# ------------------------------------------------------------------ terminations
def _teleport(env, xyz, rpy):
    w = env.unwrapped.world
    c = w._client
    c.resetBasePositionAndOrientation(w.body, list(xyz), c.getQuaternionFromEuler(list(rpy)))


def test_rolling_over_terminates_with_the_rollover_penalty():
    env = gym.make("RVAS-v0", terrain=SMALL)
    try:
        _, info = env.reset(seed=0)
        x, y, z = info["truth"]["position"]
        _teleport(env, (x, y, z + 0.5), (1.4, 0.0, 0.0))
        _, reward, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        assert terminated and not truncated and info["terminated_by"] == "rollover"
        assert info["reward_rollover"] == -10.0
        with pytest.raises(RuntimeError, match="reset"):
            env.step(np.zeros(6, np.float32))
    finally:
        env.close()


def test_leaving_the_terrain_terminates_without_the_rollover_penalty():
    env = gym.make("RVAS-v0", terrain=SMALL)
    try:
        _, info = env.reset(seed=0)
        x, y, z = info["truth"]["position"]
        _teleport(env, (x - 9.5, y, z + 0.3), (0.0, 0.0, 0.0))  # the start is 10 m in from the -x edge
        _, _, terminated, _, info = env.step(np.zeros(6, np.float32))
        assert terminated and info["terminated_by"] == "off_terrain" and info["reward_rollover"] == 0.0
    finally:
        env.close()


def test_an_episode_that_runs_its_course_is_truncated_not_terminated():
    env = gym.make("RVAS-SkidSteer-v0", max_episode_steps=30)
    try:
        env.reset(seed=0)
        for k in range(30):
            _, _, terminated, truncated, info = env.step(np.zeros(6, np.float32))
            assert not terminated and info["terminated_by"] is None
        assert truncated
    finally:
        env.close()


# ------------------------------------------------------------------ residual actions
def test_residual_action_is_added_to_the_heuristics_command_then_clipped():
    """At low wheel speed the ideal motor gives u * 600 N m exactly, so the truth's motor torque
    after one step reads the command applied: clip(heuristic + 0.3 a)."""
    env = gym.make("RVAS-Traction-v0", terrain=SMALL, action_mode="residual")
    try:
        env.reset(seed=0)
        u = env.unwrapped
        a = np.array([1.0, -1.0, 0.5, 0.0, 1.0, -0.2], np.float32)
        twin = copy.deepcopy(u.heuristic)  # the heuristic is plain arithmetic: a copy is a true copy
        v_cmd, r_cmd = tasks.command_at(u.schedule, 0.0)
        e = u._est
        base = twin(v_cmd, r_cmd, v=e.velocity[0], r=e.angular_velocity[2], slip=e.slip_ratio,
                    f_x=e.longitudinal_force, f_y=e.lateral_force, f_z=e.vertical_force, mu=u.friction.mu,
                    pitch=e.rpy[1], omega=e.omega)
        _, _, _, _, info = env.step(a)
        applied = info["truth"]["motor_torque"] / RVAS.peak_torque
        np.testing.assert_allclose(applied, np.clip(base + 0.3 * a.astype(float), -1, 1), atol=1e-12)
    finally:
        env.close()


# ------------------------------------------------------------------ observation types
class SpeedOnly(obs_mod.ObservationType):
    """A user's observation type: the estimated v_x and the commanded speed, nothing else."""

    name = "speed_only"
    layout = [("v", 1), ("v_cmd", 1)]

    def observe(self, src):
        return np.array([src.estimate.velocity[0], src.command[0]], np.float32)


def test_a_user_observation_type_plugs_in_without_touching_the_env():
    env = gym.make("RVAS-v0", terrain=SMALL, obs_mode=SpeedOnly)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        obs, _ = env.reset(seed=0)
        assert obs.shape == (2,) and env.unwrapped.obs_mode == "speed_only"
        for _ in range(25):
            obs, _, _, _, info = env.step(np.full(6, 0.6, np.float32))
        assert obs[0] == pytest.approx(np.float32(info["estimate"]["velocity"][0]))
    finally:
        env.close()
    with pytest.raises(ValueError, match="ObservationType"):
        obs_mod.register_observation_type(dict)


def test_estimated_and_ground_truth_modes_read_their_own_source():
    """The same step observed both ways: ``ground_truth`` decodes to the truth, ``estimated`` to the
    estimate (to float32 rounding of the scaled vector)."""
    env = gym.make("RVAS-v0", terrain=SMALL, privileged=True)
    try:
        env.reset(seed=0)
        for _ in range(30):
            obs, _, _, _, info = env.step(np.full(6, 0.7, np.float32))
        pol = obs_mod.decode(obs["policy"], RVAS)
        cri = obs_mod.decode(obs["critic"], RVAS)
        np.testing.assert_allclose(pol["vertical_force"], info["estimate"]["vertical_force"], rtol=1e-6, atol=1e-3)
        np.testing.assert_allclose(cri["vertical_force"], info["truth"]["vertical_force"], rtol=1e-6, atol=1e-3)
        np.testing.assert_allclose(cri["friction_estimate"], info["truth"]["mu"], rtol=1e-6)
    finally:
        env.close()


# ------------------------------------------------------------------ vehicles, sensors, estimator
def test_the_prototype_drives_in_the_env_with_its_own_sensors_and_scales():
    env = gym.make("RVAS-v0", vehicle="prototype")
    try:
        u = env.unwrapped
        assert u.sensor_config.counts_per_rev == 1496  # Hall encoders through the 1:34 gearbox
        assert u.v_top == pytest.approx(PROTOTYPE.top_ground_speed)
        obs, info = env.reset(seed=0)
        x0 = info["truth"]["position"][0]
        for _ in range(100):
            obs, _, terminated, _, info = env.step(np.full(6, 0.8, np.float32))
            assert np.all(np.isfinite(obs)) and not terminated
        # 80% duty: free speed near 0.8 * 1.17 m/s; after 2 s it has covered well over a metre
        assert info["truth"]["position"][0] - x0 > 1.0
        assert 0.5 * PROTOTYPE.top_ground_speed < info["truth"]["velocity"][0] <= PROTOTYPE.top_ground_speed
    finally:
        env.close()


@pytest.mark.parametrize("sensor_hz,per_step", [(50.0, 1), (250.0, 5)])
def test_sensor_hz_sets_the_samples_per_control_step(sensor_hz, per_step):
    env = gym.make("RVAS-v0", terrain=SMALL, sensor_hz=sensor_hz)
    try:
        env.reset(seed=0)
        t0 = env.unwrapped._est.time
        env.step(np.zeros(6, np.float32))
        u = env.unwrapped
        assert u.samples_per_step == per_step and len(u._readings) == per_step
        assert u._est.time - t0 == pytest.approx(0.02, abs=1e-9)
        assert np.diff([r.time for r in u._readings]) == pytest.approx(np.full(per_step - 1, 1 / sensor_hz))
    finally:
        env.close()


def test_the_estimator_keyword_configures_the_estimator():
    env = gym.make("RVAS-v0", terrain=SMALL, estimator={"kalman_order": 5, "vertical_method": "averaged"})
    try:
        env.reset(seed=0)
        cfg = env.unwrapped.estimator.config
        assert cfg.kalman_order == 5 and cfg.vertical_method == "averaged"
        assert env.unwrapped.estimator.wheel_kf.n == 5
    finally:
        env.close()
    with pytest.raises(ValueError, match="estimator options"):
        gym.make("RVAS-v0", estimator={"kalman_ordre": 5})


def test_render_fps_follows_the_control_rate():
    env = gym.make("RVAS-v0", terrain=SMALL, control_hz=25.0)
    try:
        assert env.unwrapped.metadata["render_fps"] == 25
        assert gym.make("RVAS-v0", terrain=SMALL).unwrapped.metadata["render_fps"] == 50
    finally:
        env.close()


def test_copies_and_pickles_are_refused_and_the_original_still_runs():
    env = gym.make("RVAS-v0", terrain=SMALL)
    try:
        env.reset(seed=0)
        # (copy.copy of a wrapper is a shallow copy by definition: it holds the same env object)
        for f, objects in ((copy.deepcopy, (env, env.unwrapped, env.unwrapped.world)),
                           (pickle.dumps, (env, env.unwrapped, env.unwrapped.world)),
                           (copy.copy, (env.unwrapped, env.unwrapped.world))):
            for obj in objects:
                with pytest.raises(TypeError, match="cannot be copied or pickled"):
                    f(obj)
        env.step(np.zeros(6, np.float32))
    finally:
        env.close()


def test_vehicle_quantities_agree_with_the_motor_laws():
    """``peak_torque`` is what a full command gives at standstill, ``top_speed`` where the drive
    torque of a full command vanishes, for both motor models."""
    for p in (RVAS, PROTOTYPE):
        motor = make_motor(p.motor)
        assert float(motor.torque(1.0, 0.0)) == pytest.approx(p.peak_torque, rel=1e-12)
        assert float(motor.torque(1.0, p.top_speed)) == pytest.approx(0.0, abs=1e-9 * p.peak_torque)
        assert float(motor.torque(1.0, 0.9 * p.top_speed)) > 0.0
        assert p.top_ground_speed == pytest.approx(p.R * p.top_speed)
        assert p.mean_static_load * 6 == pytest.approx(p.m_total * 9.81, rel=1e-12)
    loads = RVAS.static_wheel_loads()
    loads[:] = 0.0  # a copy: the vehicle's loads are unchanged
    assert RVAS.static_wheel_loads().sum() == pytest.approx(RVAS.m_total * 9.81)


def test_the_sensor_kit_is_a_field_of_the_vehicle_not_its_name():
    assert default_config(PROTOTYPE.replace(name="mini")).counts_per_rev == 1496
    assert default_config(RVAS.replace(sensor_kit="prototype")).counts_per_rev == 1496
    assert default_config(RVAS).counts_per_rev == 4096
    with pytest.raises(ValueError, match="unknown sensor kit.*known"):
        default_config(RVAS.replace(sensor_kit="lidar"))


def test_truth_and_estimate_share_their_common_fields_by_construction():
    truth_only = {"aligning_torque", "rolling_resistance_torque", "mu", "motor_current", "position",
                  "orientation", "sinkage"}
    est_only = {"cornering_stiffness", "low_slip", "skipped"}
    import dataclasses

    assert {f.name for f in dataclasses.fields(TruthState)} == set(COMMON_FIELDS) | truth_only
    assert {f.name for f in dataclasses.fields(EstimatedState)} == set(COMMON_FIELDS) | est_only


def test_minimal_info_leaves_out_the_state_dicts_and_nothing_else():
    full = gym.make("RVAS-v0", terrain=SMALL)
    lean = gym.make("RVAS-v0", terrain=SMALL, info_level="minimal")
    try:
        full.reset(seed=0), lean.reset(seed=0)
        a = np.full(6, 0.4, np.float32)
        _, r_full, _, _, i_full = full.step(a)
        _, r_lean, _, _, i_lean = lean.step(a)
        assert set(i_full) - set(i_lean) == {"truth", "estimate"} and r_full == r_lean
    finally:
        full.close(), lean.close()
    with pytest.raises(ValueError, match="info_level"):
        gym.make("RVAS-v0", info_level="some")


def test_the_env_says_its_modes_on_itself_and_in_the_reset_info():
    """``env.unwrapped.modes`` is what ``gym.make`` was given (defaults filled in); a reset's info
    carries the same (a step's does not); the vector env says its modes on itself, its infos stay
    without them."""
    from rvas_gym.envs import MODE_KEYS, RVASVectorEnv

    env = gym.make("RVAS-v0", terrain=SMALL, action_mode="residual", privileged=True, residual_scale=0.6)
    venv = RVASVectorEnv(num_envs=2, terrain=SMALL, obs_mode="ground_truth")
    try:
        want = {"obs_mode": "estimated", "action_mode": "residual", "privileged": True, "residual_scale": 0.6}
        assert tuple(want) == MODE_KEYS and env.unwrapped.modes == want
        _, info = env.reset(seed=0)
        assert info["modes"] == want
        _, _, _, _, info = env.step(np.zeros(6, np.float32))
        assert "modes" not in info
        assert venv.modes == {"obs_mode": "ground_truth", "action_mode": "torque", "privileged": False,
                              "residual_scale": 0.3}
        _, info = venv.reset(seed=0)
        assert "modes" not in info
    finally:
        env.close(), venv.close()


def test_terrain_difficulty_eases_friction_grade_and_roughness_and_leaves_the_full_task_unchanged():
    """ease_terrain at 1 is the identity (the registered tasks' terrains are the same draw as
    before); at 0 every friction is 0.8, a grade is level and off-road ground smooth and without
    mud; in between it interpolates. Bad difficulties are refused."""
    from rvas_gym.envs.tasks import EASY_MU, TASKS, ease_terrain, terrain_for

    assert ease_terrain("split_mu", {"mu_left": 0.8, "mu_right": 0.1}, 1.0) == {"mu_left": 0.8, "mu_right": 0.1}
    assert ease_terrain("split_mu", {"mu_left": 0.8, "mu_right": 0.1}, 0.0) == {"mu_left": EASY_MU, "mu_right": EASY_MU}
    half = ease_terrain("slope", {"grade": 0.2, "mu": 0.4}, 0.5)
    assert half["grade"] == pytest.approx(0.1) and half["mu"] == pytest.approx(0.6)
    easy = ease_terrain("offroad", {}, 0.0)
    assert easy["amplitude"] == 0.0 and easy["patch_fraction"] == 0.0
    for seed in range(20):
        a = terrain_for(TASKS["traction"], np.random.default_rng(seed), 1.0)
        b = terrain_for(TASKS["traction"], np.random.default_rng(seed), 1.0, difficulty=1.0)
        assert a == b
        e = terrain_for(TASKS["traction"], np.random.default_rng(seed), 1.0, difficulty=0.0)
        assert all(v == EASY_MU for k, v in e.params.items() if k.startswith("mu")) and e.params.get("grade", 0.0) == 0.0
    env = gym.make("RVAS-Traction-v0", difficulty=0.0)
    try:
        for seed in range(3):
            env.reset(seed=seed)
            spec = env.unwrapped.world.terrain.spec
            assert all(v == EASY_MU for k, v in spec.params.items() if k.startswith("mu")), spec
        for bad in (-0.1, 1.5, "hard", True, float("nan")):
            with pytest.raises(ValueError, match="difficulty"):
                env.unwrapped.set_difficulty(bad)
    finally:
        env.close()
    with pytest.raises(ValueError, match="difficulty"):
        gym.make("RVAS-Traction-v0", difficulty=2.0)
