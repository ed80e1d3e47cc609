"""Controllers: the friction-circle heuristic against equal torque where distribution matters, and
the rule that none of them reads the ground truth unless asked."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rvas_gym  # noqa: F401
from rvas_gym.controllers import make_controller
from rvas_gym.allocation import allocate, allocation_matrix
from rvas_gym.experiments.harness import run_episode
from rvas_gym.vehicle import RVAS

SPLIT = {"kind": "split_mu", "size": (210.0, 40.0), "params": {"mu_left": 0.8, "mu_right": 0.2}}
LOW_MU = {"kind": "flat", "size": (60.0, 40.0), "params": {"mu": 0.3}}


def test_allocation_meets_both_targets_at_minimum_workload():
    fz = RVAS.static_wheel_loads()
    mu = np.full(6, 0.8)
    f, constrained = allocate(RVAS, 3000.0, 500.0, mu, fz, np.zeros(6))
    assert not constrained
    np.testing.assert_allclose(allocation_matrix(RVAS) @ f, [3000.0, 500.0], rtol=1e-9)
    # the weighted minimum-norm property: the gradient of the workload lies in the row space of A
    grad = f / (mu * fz) ** 2
    A = allocation_matrix(RVAS)
    coef, *_ = np.linalg.lstsq(A.T, grad, rcond=None)
    np.testing.assert_allclose(A.T @ coef, grad, rtol=1e-6, atol=1e-12)


def test_allocation_respects_the_friction_circle_when_a_bound_binds():
    fz = RVAS.static_wheel_loads()
    mu = np.array([0.8, 0.2] * 3)  # right wheels on ice
    f, constrained = allocate(RVAS, 6000.0, 0.0, mu, fz, np.zeros(6))
    assert constrained
    assert np.all(np.abs(f) <= mu * fz + 1e-6)
    # the icy side is held at its friction circle; the grippy side pushes harder, as far as the yaw
    # moment target lets it: more total force than six wheels each held to the icy side's grip
    np.testing.assert_allclose(f[1::2], (mu * fz)[1::2], rtol=1e-6)
    assert f.sum() > 6 * (0.2 * fz).mean() * 1.3


def _compare(env_id, terrain, steps=400, seeds=(10_000, 10_001)):
    env = gym.make(env_id, terrain=terrain)
    out = {}
    try:
        for name in ("friction_circle", "equal_torque"):
            ctrl = make_controller(name, env)
            runs = [run_episode(env, ctrl, s, max_steps=steps) for s in seeds]
            out[name] = {k: float(np.mean([r[k] for r in runs])) for k in ("return", "yaw_rmse", "mean_abs_slip")}
    finally:
        env.close()
    return out


def test_heuristic_beats_equal_torque_on_split_mu_straight_line():
    """Left wheels on mu 0.8, right on 0.2, straight-line speed commands: distributing the force by
    each wheel's estimated load must hold the heading at least 10% better, slip at least 10% less,
    and earn more return than equal torque."""
    r = _compare("RVAS-Traction-v0", SPLIT)
    fc, et = r["friction_circle"], r["equal_torque"]
    assert fc["yaw_rmse"] < 0.9 * et["yaw_rmse"], r
    assert fc["mean_abs_slip"] < 0.9 * et["mean_abs_slip"], r
    assert fc["return"] > et["return"], r


def test_heuristic_beats_equal_torque_turning_on_low_mu():
    """Turning on mu 0.3: more return than equal torque, with less wheel slip and no worse yaw-rate
    tracking (measured: 892 against 865, mean |slip| 0.492 against 0.525, yaw RMSE 0.225 against
    0.233; with ``turn_integral=False`` 789 against 780, 0.406 against 0.427, 0.268 against
    0.272). The margin is thin: in a skid-steer turn, slip is what frees the front and rear wheels
    from their scrub, so the heuristic sets its slip limiter aside in turns (with it, the heuristic
    won here by 5% on the old reward weights, but lost to equal torque by 15% on the task's
    yaw-weighted reward over six test episodes: 1,160 against 1,360)."""
    r = _compare("RVAS-SkidSteer-v0", LOW_MU)
    assert r["friction_circle"]["return"] > r["equal_torque"]["return"], r
    assert r["friction_circle"]["yaw_rmse"] <= r["equal_torque"]["yaw_rmse"], r
    assert r["friction_circle"]["mean_abs_slip"] < r["equal_torque"]["mean_abs_slip"], r


@pytest.mark.parametrize("name", ["friction_circle", "equal_torque", "slip_pi"])
def test_controllers_never_read_the_truth_unless_oracle(name):
    env = gym.make("RVAS-v0", terrain={"kind": "flat", "size": (60.0, 20.0)})
    try:
        ctrl = make_controller(name, env)
        obs, info = env.reset(seed=0)
        for _ in range(20):
            blind = {k: v for k, v in info.items() if k != "truth"}
            a = ctrl.act(obs, blind)
            assert a.shape == (6,) and np.all(np.abs(a) <= 1)
            obs, _, _, _, info = env.step(a)
        oracle = make_controller(name, env, oracle=True)
        with pytest.raises(KeyError, match="truth"):
            oracle.act(obs, {k: v for k, v in info.items() if k != "truth"})
        assert oracle.act(obs, info).shape == (6,)
    finally:
        env.close()


def test_a_heuristic_built_apart_from_its_env_refuses_other_modes_on_its_first_act():
    """Built from a vehicle and a period alone, the friction-circle controller refuses a residual
    env's reset (its torques would be read as residuals) and a raw-sensor observation (whose layout
    it would misread), naming the mode; in a torque env it acts."""
    from rvas_gym.controllers import FrictionCircleController

    ctrl = FrictionCircleController(RVAS, 0.02)
    for kw, message in (({"action_mode": "residual"}, "outputs torque commands.*action_mode='residual'"),
                        ({"obs_mode": "raw_sensors"}, "needs obs_mode 'estimated' or 'ground_truth'")):
        env = gym.make("RVAS-v0", terrain=FLAT, **kw)
        try:
            obs, info = env.reset(seed=0)
            with pytest.raises(ValueError, match=message):
                ctrl.act(obs, info)
            if "obs_mode" in kw:  # without the reset's info, the layout still does not fit
                with pytest.raises(ValueError, match=r"at least 63 entries, got one of shape \(34,\)"):
                    ctrl.act(obs, {"command": info["command"]})
        finally:
            env.close()
    env = gym.make("RVAS-v0", terrain=FLAT)
    try:
        obs, info = env.reset(seed=0)
        assert ctrl.act(obs, info).shape == (6,)
    finally:
        env.close()


def test_unknown_controller_and_bad_modes():
    env = gym.make("RVAS-v0", terrain={"kind": "flat", "size": (60.0, 20.0)}, obs_mode="raw_sensors")
    try:
        with pytest.raises(ValueError, match="unknown controller"):
            make_controller("magic", env)
        with pytest.raises(ValueError, match="FrictionCircleController needs obs_mode 'estimated' or 'ground_truth'"):
            make_controller("friction_circle", env)
    finally:
        env.close()


# --- saved Stable-Baselines3 policies (SB3PolicyController) -------------------------------------

FLAT = {"kind": "flat", "size": (60.0, 20.0)}


def tiny(on_policy=False):
    """Small networks and, on-policy, one 32-step rollout per update (a fresh dict each time: SB3
    writes into ``policy_kwargs``)."""
    kw = {"policy_kwargs": {"net_arch": [16]}, "seed": 0, "device": "cpu", "verbose": 0}
    return {"n_steps": 32, "batch_size": 32, "n_epochs": 1, **kw} if on_policy else kw


@pytest.fixture(scope="module")
def sb3():
    sb3 = pytest.importorskip("stable_baselines3", reason='the SB3 loader tests need stable-baselines3: '
                                                          'pip install "rvas-gym[train]"')
    import torch

    torch.set_num_threads(1)
    return sb3


@pytest.fixture(scope="module")
def make_env():
    """Small-terrain, 64-step envs, one per configuration, shared by the module's tests."""
    made = {}

    def make(**kw):
        key = tuple(sorted(kw.items()))
        if key not in made:
            made[key] = gym.make("RVAS-v0", terrain=FLAT, max_episode_steps=64, **kw)
        return made[key]

    yield make
    for env in made.values():
        env.close()


@pytest.fixture(scope="module")
def saved(sb3, make_env, tmp_path_factory):
    """A PPO and a SAC policy trained for 32 steps on the default (estimated, torque) env, saved
    as ppo.zip and sac.zip in a fresh folder."""
    env = make_env()
    d = tmp_path_factory.mktemp("agents")
    ppo = sb3.PPO("MlpPolicy", env, **tiny(True)).learn(32)
    ppo.save(d / "ppo.zip")
    sac = sb3.SAC("MlpPolicy", env, learning_starts=16, batch_size=16, buffer_size=64, **tiny()).learn(32)
    sac.save(d / "sac.zip")
    return d, {"PPO": ppo, "SAC": sac}


def _acts_as(ctrl, env, expected, steps=6):
    """Drive ``env`` with ``ctrl`` from seed 0; every action must equal ``expected(obs)``. Returns
    the observations seen."""
    obs, info = env.reset(seed=0)
    ctrl.reset()
    seen = []
    for _ in range(steps):
        a = ctrl.act(obs, info)
        assert a.shape == (6,) and a.dtype == np.float32
        np.testing.assert_allclose(a, expected(obs), rtol=0, atol=1e-6)
        seen.append(obs)
        obs, _, terminated, truncated, info = env.step(a)
        assert not (terminated or truncated)
    return seen


@pytest.mark.parametrize("algo", ["PPO", "SAC"])
def test_sb3_policy_loads_by_inference_and_acts_as_its_predict(saved, make_env, algo):
    """A PPO and a SAC zip load through ``sb3:PATH`` with no ``algo=`` (the algorithm is read from
    the zip) and act exactly as the trained model's ``predict(obs, deterministic=True)``."""
    d, models = saved
    env = make_env()
    ctrl = make_controller(f"sb3:{d / algo.lower()}.zip", env)
    assert type(ctrl.model).__name__ == algo and ctrl.algo == algo and ctrl.normalizer is None
    _acts_as(ctrl, env, lambda o: models[algo].predict(o, deterministic=True)[0])


@pytest.mark.parametrize("algo", ["A2C", "TD3", "DDPG"])
def test_sb3_algorithm_told_apart_from_the_zip(sb3, make_env, tmp_path, algo):
    """A2C (which shares PPO's policy class), TD3 and DDPG (which share TD3's) are each inferred
    from their own zip (untrained models: only the saved data matters here)."""
    env = make_env()
    kw = {} if algo == "A2C" else {"buffer_size": 16}
    getattr(sb3, algo)("MlpPolicy", env, **tiny(), **kw).save(tmp_path / "m.zip")
    assert type(make_controller(f"sb3:{tmp_path / 'm.zip'}", env).model).__name__ == algo


def test_sb3_algo_override_and_unknown_algorithms(sb3, make_env, tmp_path):
    """``algo=`` overrides the inference (a DDPG zip loaded as TD3); an unknown name, and a zip whose
    custom policy class names no algorithm, are ValueErrors listing the choices."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    env = make_env()
    sb3.DDPG("MlpPolicy", env, buffer_size=16, **tiny()).save(tmp_path / "ddpg.zip")
    assert type(make_controller(f"sb3:{tmp_path / 'ddpg.zip'}", env, algo="td3").model).__name__ == "TD3"
    with pytest.raises(ValueError, match=r"unknown SB3 algorithm 'magic'.*'PPO'.*'SAC'"):
        make_controller(f"sb3:{tmp_path / 'ddpg.zip'}", env, algo="magic")

    class CustomPolicy(ActorCriticPolicy):
        pass

    sb3.PPO(CustomPolicy, env, **tiny(True)).save(tmp_path / "custom.zip")
    with pytest.raises(ValueError, match=r"cannot tell which SB3 algorithm.*algo=.*'A2C'"):
        make_controller(f"sb3:{tmp_path / 'custom.zip'}", env)


def test_sb3_policy_normalises_with_the_saved_vecnormalize(sb3, make_env, tmp_path):
    """With ``vecnormalize.pkl`` beside the policy the controller acts as
    ``predict(vecnorm.normalize_obs(obs))``, which differs from ``predict(obs)``, and leaves the
    statistics frozen; ``<stem>_vecnormalize.pkl`` and a checkpoint's are found too, ``normalizer=False``
    uses none."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    env = make_env()
    venv = VecNormalize(DummyVecEnv([lambda: env]))
    model = sb3.PPO("MlpPolicy", venv, **tiny(True)).learn(32)
    assert np.abs(venv.obs_rms.mean).max() > 0.1 and np.abs(venv.obs_rms.var - 1).max() > 0.1  # non-trivial
    model.save(tmp_path / "model.zip")
    venv.save(tmp_path / "vecnormalize.pkl")
    ctrl = make_controller(f"sb3:{tmp_path}", env)  # the rvas_gym/agents/<env id>/<algo>/ folder layout
    assert ctrl.normalizer_path == tmp_path / "vecnormalize.pkl"
    assert not ctrl.normalizer.training and not ctrl.normalizer.norm_reward
    seen = _acts_as(ctrl, env, lambda o: model.predict(venv.normalize_obs(o), deterministic=True)[0])
    assert any(not np.allclose(ctrl.act(o, {}), model.predict(o, deterministic=True)[0], atol=1e-3) for o in seen)
    np.testing.assert_array_equal(ctrl.normalizer.obs_rms.mean, venv.obs_rms.mean)

    other = tmp_path / "other"
    other.mkdir()
    model.save(other / "agent.zip")
    venv.save(other / "agent_vecnormalize.pkl")
    assert make_controller(f"sb3:{other / 'agent.zip'}", env).normalizer_path == other / "agent_vecnormalize.pkl"
    assert make_controller(f"sb3:{other / 'agent.zip'}", env, normalizer=False).normalizer is None
    # a checkpoint of SB3's CheckpointCallback (rvas-train's checkpoints/) finds its own statistics,
    # not none: rl_model_<n>_steps.zip beside rl_model_vecnormalize_<n>_steps.pkl
    ckpt = tmp_path / "checkpoints"
    ckpt.mkdir()
    model.save(ckpt / "rl_model_4096_steps.zip")
    venv.save(ckpt / "rl_model_vecnormalize_4096_steps.pkl")
    venv.save(ckpt / "rl_model_vecnormalize_2048_steps.pkl")  # another checkpoint's: not this one's
    found = make_controller(f"sb3:{ckpt / 'rl_model_4096_steps.zip'}", env).normalizer_path
    assert found == ckpt / "rl_model_vecnormalize_4096_steps.pkl"


@pytest.mark.parametrize("mode", [{"obs_mode": "raw_sensors"}, {"action_mode": "residual"}, {"privileged": True}],
                         ids=["raw_sensors", "residual", "privileged"])
def test_sb3_policy_works_in_every_obs_and_action_mode(sb3, make_env, tmp_path, mode):
    """A policy trained in a raw_sensors or residual env (both refused by the hand-written
    controllers) or on the privileged Dict observation (here with a Dict VecNormalize) loads there
    and drives the env exactly as its own ``predict``."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    env = make_env(**mode)
    privileged = mode.get("privileged", False)
    venv = VecNormalize(DummyVecEnv([lambda: env])) if privileged else env
    model = sb3.PPO("MultiInputPolicy" if privileged else "MlpPolicy", venv, **tiny(True)).learn(32)
    model.save(tmp_path / "m.zip")
    if privileged:
        venv.save(tmp_path / "m_vecnormalize.pkl")
    else:
        refusal = {"obs_mode": "needs obs_mode 'estimated' or 'ground_truth'",
                   "action_mode": "outputs torque commands: use action_mode='torque'"}
        with pytest.raises(ValueError, match=refusal[next(iter(mode))]):
            make_controller("friction_circle", env)
    ctrl = make_controller(f"sb3:{tmp_path / 'm.zip'}", env)
    assert (ctrl.normalizer is not None) == privileged
    norm = venv.normalize_obs if privileged else (lambda o: o)
    _acts_as(ctrl, env, lambda o: model.predict(norm(o), deterministic=True)[0])


def test_sb3_policy_refused_where_the_spaces_differ(saved, make_env):
    """A policy trained on obs_mode='estimated' (Box of 63) is refused in a raw_sensors env (Box of
    34) and in a privileged one (Dict), and where the action bounds differ, each message naming the
    space that differs and how."""
    d, _ = saved
    path = f"sb3:{d / 'ppo.zip'}"
    with pytest.raises(ValueError, match=r"observation space: the policy's has shape \(63,\), the env's \(34,\)"):
        make_controller(path, make_env(obs_mode="raw_sensors"))
    with pytest.raises(ValueError, match=r"observation space: the policy's is Box\(63,\), the env's Dict\("):
        make_controller(path, make_env(privileged=True))
    rescaled = gym.wrappers.RescaleAction(make_env(), np.full(6, -2, np.float32), np.full(6, 2, np.float32))
    with pytest.raises(ValueError, match=r"action space: the policy's bounds are \[-1, 1\], the env's \[-2, 2\]"):
        make_controller(path, rescaled)


def test_sb3_refuses_oracle_and_names_the_install_without_sb3(saved, make_env, monkeypatch):
    """``oracle=True`` is refused for a policy; without stable_baselines3 importable the error tells
    the user to ``pip install "rvas-gym[train]"``."""
    import re
    import sys

    d, _ = saved
    with pytest.raises(ValueError, match="oracle=True"):
        make_controller(f"sb3:{d / 'ppo.zip'}", make_env(), oracle=True)
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(ImportError, match=re.escape('pip install "rvas-gym[train]"')):
        make_controller(f"sb3:{d / 'ppo.zip'}", make_env())


def test_sb3_missing_file_is_a_value_error_naming_it(make_env, tmp_path):
    """``sb3:`` with no file there (and a missing explicit normaliser) is a ValueError naming the path."""
    import re

    missing = tmp_path / "nowhere" / "policy.zip"
    with pytest.raises(ValueError, match=re.escape(str(missing))):
        make_controller(f"sb3:{missing}", make_env())
    (tmp_path / "p.zip").write_bytes(b"")
    with pytest.raises(ValueError, match=re.escape(str(tmp_path / "none.pkl"))):
        make_controller(f"sb3:{tmp_path / 'p.zip'}", make_env(), normalizer=tmp_path / "none.pkl")


# --- the heuristic's parts -----------------------------------------------------------------------

def test_friction_estimate_ignores_slip_at_standstill_and_reads_a_sliding_wheel():
    """A wheel sliding at 2 m/s while carrying 30% of its load reads mu = 0.3. Then 4 s at
    standstill, where eq. 2's slip ratio is noise and a wheel carries no force: the estimate does not
    take that for ice, it relaxes from 0.3 toward the nominal 0.8 with the time constant
    tau = 5 s, step by step ``mu += (dt / tau)(0.8 - mu)``: 0.8 - 0.5 (1 - 0.02/5)^200 = 0.576
    (0.8 - 0.5 exp(-4/5) = 0.575 in continuous time)."""
    from rvas_gym.estimation.friction import FrictionEstimator, wheel_speed

    f = FrictionEstimator(0.02)
    assert f.tau == 5.0 and f.mu_nominal == 0.8
    est = f.update(np.full(6, 0.5), np.full(6, 750.0), np.zeros(6), np.full(6, 2500.0),
                   wheel_speed(RVAS, np.full(6, 4.0 / RVAS.R), np.full(6, 2.0)))
    np.testing.assert_allclose(est, 0.3)
    rng = np.random.default_rng(0)
    for _ in range(200):  # 4 s standing: noisy slip of +-0.5, no force
        slip = rng.uniform(-0.5, 0.5, 6)
        est = f.update(slip, np.zeros(6), np.zeros(6), np.full(6, 2500.0), wheel_speed(RVAS, np.zeros(6), np.zeros(6)))
    np.testing.assert_allclose(est, 0.8 - 0.5 * (1 - 0.02 / 5.0) ** 200, rtol=1e-12)
    np.testing.assert_allclose(est, 0.8 - 0.5 * np.exp(-4.0 / 5.0), atol=2e-3)


def test_the_speed_integral_is_bounded_by_the_steepest_grade_and_holds_when_told():
    """The speed PI's integral stands for a grade's pull: it saturates at 35% of m g however long
    the error lasts, and keeps still while the allocation cannot deliver (hold=True)."""
    from rvas_gym.allocation import UpperLayer

    up = UpperLayer(RVAS, 0.02)
    for _ in range(5000):  # a small, lasting error: the output stays below saturation
        fx, _ = up(0.1, 0.0, 0.0, 0.0)
    assert abs(fx) < up.f_max
    assert up.fx_i == pytest.approx(0.35 * RVAS.m_total * 9.81, rel=1e-12)
    up.reset()
    for _ in range(50):
        up(0.1, 0.1, 0.0, 0.0, hold=True)
    assert up.fx_i == 0.0 and up.i_r == 0.0


def test_the_speed_loop_holds_still_with_the_hold_gains_and_hands_its_integral_over_bumplessly():
    """With the speed command zero and the speed within the 0.5 m/s band the proportional gain is
    ``m / tau_hold`` (0.5 s), elsewhere ``m / tau_v`` (0.15 s); when the command steps from zero to
    a small speed, the integral's force, ``fx_i``, is the same on both sides of the switch."""
    from rvas_gym.allocation import TAU_HOLD, TAU_V, UpperLayer

    up = UpperLayer(RVAS, 0.02)
    m = RVAS.m_total
    fx, _ = up(0.0, 0.0, 0.2, 0.0)  # holding: error -0.2 m/s, integral still zero before this step
    assert fx == pytest.approx(m / TAU_HOLD * -0.2, rel=1e-12)
    up.reset()
    fx, _ = up(0.3, 0.0, 0.1, 0.0)  # moving command, same kind of small error
    assert fx == pytest.approx(m / TAU_V * 0.2, rel=1e-12)
    up.reset()
    for _ in range(200):  # hold against a steady creep: the integral grows at the hold gain
        up(0.0, 0.0, -0.05, 0.0)
    force_before = up.fx_i
    assert force_before == pytest.approx(up.ki_hold * 0.05 * 0.02 * 200, rel=1e-9)
    fx, _ = up(0.05, 0.0, 0.05, 0.0)  # the command steps up to the speed: no error, only the integral
    assert fx == pytest.approx(force_before, rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0.0, 0.0, 0.2, 1.0, 4.0, -1.0]), st.floats(-6.0, 6.0)),
                min_size=1, max_size=400))
def test_the_speed_integral_force_stays_within_the_grade_bound_whatever_the_commands(steps):
    """Law: whatever sequence of speed commands and speeds the loop sees, switching between its
    hold and moving gains included, the integral's force never exceeds 35% of the weight."""
    from rvas_gym.allocation import UpperLayer

    up = UpperLayer(RVAS, 0.02)
    bound = 0.35 * RVAS.m_total * 9.81
    for v_cmd, v in steps:
        up(v_cmd, 0.0, v, 0.0)
        assert abs(up.fx_i) <= bound * (1 + 1e-12)


@pytest.mark.parametrize("kw", [{"tau_v": 0.0}, {"tau_r": -0.1}, {"tau_hold": float("nan")}, {"tau_v": "0.2"},
                                {"tau_r": True}])
def test_the_upper_layer_refuses_a_time_constant_that_is_not_a_positive_number(kw):
    from rvas_gym.allocation import UpperLayer

    name = next(iter(kw))
    with pytest.raises(ValueError, match=f"{name} must be a positive time constant"):
        UpperLayer(RVAS, 0.02, **kw)


def test_an_agent_loaded_by_id_refuses_an_env_of_other_modes_on_its_first_act(sb3):
    """The shipped traction agent (trained as a residual on estimated observations), loaded by id
    and handed the reset of ``gym.make("RVAS-Traction-v0")`` (torque commands), refuses before it
    acts, naming both action modes and the ``gym.make(id, **agent.env_kwargs)`` that makes its
    env; another observation mode is named too, and without the reset's info another observation's
    shape is refused in words, not deep in NumPy."""
    from rvas_gym.controllers import load_agent

    agent = load_agent("RVAS-Traction-v0")
    assert agent.env_kwargs == {"obs_mode": "estimated", "action_mode": "residual"}
    env = gym.make("RVAS-Traction-v0", terrain=FLAT)
    try:
        obs, info = env.reset(seed=0)
        with pytest.raises(ValueError, match=r"trained with action_mode='residual', the env has action_mode='torque'"
                                             r".*gym.make\('RVAS-Traction-v0', \*\*agent.env_kwargs\)"):
            agent.act(obs, info)
    finally:
        env.close()
    for kw, message in (({"obs_mode": "raw_sensors"}, r"trained with obs_mode='estimated', the env has "
                                                      r"obs_mode='raw_sensors'"),
                        ({"obs_mode": "ground_truth", "privileged": True},
                         r"trained with obs_mode='estimated', privileged=False, the env has "
                         r"obs_mode='ground_truth', privileged=True")):
        env = gym.make("RVAS-Traction-v0", terrain=FLAT, action_mode="residual", **kw)
        try:
            obs, info = env.reset(seed=0)
            with pytest.raises(ValueError, match=message):
                agent.act(obs, info)
            agent.reset()
            shape = r"an array of shape \(34,\)" if "privileged" not in kw else r"a dict with keys \['critic', 'policy'\]"
            with pytest.raises(ValueError, match=r"observes Box\(63,\), got " + shape + ".*obs_mode"):
                agent.act(obs, {})
        finally:
            env.close()


def test_an_agent_loaded_by_id_drives_the_env_of_its_modes_as_when_checked_against_it(sb3):
    """In ``gym.make(id, **agent.env_kwargs)`` the agent loaded by id acts, step after step, exactly
    as the one ``load_agent(env)`` checked against that env at load."""
    from rvas_gym.controllers import load_agent

    by_id = load_agent("RVAS-Traction-v0")
    env = gym.make("RVAS-Traction-v0", terrain=FLAT, **by_id.env_kwargs)
    try:
        checked = load_agent(env)
        obs, info = env.reset(seed=0)
        for _ in range(5):
            a = by_id.act(obs, info)
            assert a.shape == (6,) and a.dtype == np.float32 and np.all(np.isfinite(a))
            np.testing.assert_array_equal(a, checked.act(obs, info))
            obs, _, terminated, truncated, info = env.step(a)
            assert not (terminated or truncated)
    finally:
        env.close()


def test_load_agent_names_what_is_shipped_when_an_id_has_none():
    from rvas_gym.controllers import agent_path

    with pytest.raises(ValueError, match="no shipped sac agent for 'RVAS-v0'"):
        agent_path("RVAS-v0", "sac")


def test_the_upper_layer_feeds_the_grade_forward_and_integrates_only_near_the_command():
    """Standing on a pitch theta with nothing to correct, the force asked is the grade's pull,
    -m g sin(theta) (positive pitch nose down), exactly; a large speed error (a stop from 4 m/s)
    leaves the integral where it was, a small one moves it. An unknown pitch (NaN, or infinite) feeds
    nothing forward: the output and the integrals are exactly those of a level pitch (0) from the
    same state."""
    import copy

    from rvas_gym.allocation import UpperLayer

    up = UpperLayer(RVAS, 0.02)
    for theta in (-0.2, -0.1, 0.0, 0.05, 0.15):
        up.reset()
        fx, mz = up(0.0, 0.0, 0.0, 0.0, pitch=theta)
        assert fx == pytest.approx(-RVAS.m_total * 9.81 * np.sin(theta), rel=1e-12, abs=1e-9) and mz == 0.0
    up.reset()
    for _ in range(100):
        up(0.0, 0.0, 4.0, 0.0)  # braking: error -4 m/s, beyond the 0.5 m/s band
    assert up.fx_i == 0.0
    up(0.0, 0.0, 0.2, 0.0)  # holding (zero command, within the band): the hold's integral gain
    assert up.fx_i == pytest.approx(up.ki_hold * -0.2 * 0.02)
    for args in ((0.0, 0.0, 0.0, 0.0), (1.0, 0.3, 0.8, 0.1)):  # holding; tracking a speed and a turn
        for unknown in (float("nan"), float("inf"), -float("inf")):
            level = copy.deepcopy(up)
            got, want = up(*args, pitch=unknown), level(*args, pitch=0.0)
            assert got == want and (up.fx_i, up.i_r) == (level.fx_i, level.i_r), (args, unknown, got, want)
    up.reset()
    assert up(0.0, 0.0, 0.0, 0.0, pitch=float("nan")) == (0.0, 0.0)  # no grade term from nowhere


def _turn_against_scrub(up, r_cmd: float, scrub: float, seconds: float = 15.0, **kw) -> float:
    """The yaw rate a vehicle of the upper layer's own yaw inertia reaches after ``seconds`` of a
    turn command against a Coulomb scrub moment ``scrub`` (N m, opposing the rotation; holding the
    vehicle still while the moment is smaller), each step's moment from ``up``."""
    i_z = up.i_z
    r = 0.0
    for _ in range(int(round(seconds / up.dt))):
        _, mz = up(0.0, r_cmd, 0.0, r, **kw)
        net = mz - scrub * np.sign(r) if r != 0.0 else (mz - scrub * np.sign(mz) if abs(mz) > scrub else 0.0)
        r += net / i_z * up.dt
    return r


def test_the_turn_integral_overcomes_a_lasting_scrub_that_stalls_the_banded_integral():
    """A turn in place against a scrub moment the proportional term alone balances 0.7 rad/s short
    of a 0.9 rad/s command: with ``turn_integral=False`` the yaw integral, which then grows only
    within 0.5 rad/s of the command, never grows, and the turn stalls at 0.2 rad/s; with the
    default ``turn_integral`` a PI loop's integral cancels a constant disturbance, and the yaw rate
    reaches the command. Straight driving (a command under 0.25 rad/s) keeps the band and the hold
    either way; in a turn the default holds only on ``hold_yaw`` (the yaw moment undelivered)."""
    from rvas_gym.allocation import UpperLayer

    # tau_r 0.3 s: a proportional gain small enough that the drive's largest moment can bear the
    # scrub below (with the default 0.12 s, 0.7 rad/s of error asks more than it has)
    default = UpperLayer(RVAS, 0.02, tau_r=0.3, turn_integral=False)
    turning = UpperLayer(RVAS, 0.02, tau_r=0.3)
    assert turning.turn_integral
    scrub = 0.7 * default.kp_r
    assert scrub < default.m_max
    assert _turn_against_scrub(default, 0.9, scrub) == pytest.approx(0.2, abs=1e-6)
    assert default.i_r == 0.0
    assert _turn_against_scrub(turning, 0.9, scrub) == pytest.approx(0.9, abs=1e-3)
    for up in (default, turning):
        up.reset()
        up(0.0, 0.2, 0.0, -0.5)  # straight: an error beyond the band leaves the integral alone
        up(0.0, 0.2, 0.0, 0.1, hold=True)  # and the hold holds it
        assert up.i_r == 0.0
    turning.reset()
    turning(0.0, 0.9, 0.0, 0.0, hold=True, hold_yaw=False)
    assert turning.i_r == pytest.approx(0.9 * 0.02)
    turning(0.0, 0.9, 0.0, 0.0, hold=False, hold_yaw=True)
    assert turning.i_r == pytest.approx(0.9 * 0.02)


@pytest.mark.parametrize("name", ["friction_circle", "equal_torque", "slip_pi"])
def test_a_zero_speed_command_after_a_launch_holds_without_rolling_back(name):
    """RVAS-Traction-v0, held-out seed 10001 (a 10% grade at mu 0.6; launches, each followed by a
    stop), its first 12 s, run in full without a termination: once the speed command drops to zero
    the vehicle never rolls back, its true speed stays above -0.05 m/s through every stop (before
    the grade feed-forward and the integral's band it reached -0.2 to -1.1 m/s)."""
    env = gym.make("RVAS-Traction-v0")
    try:
        ctrl = make_controller(name, env)
        obs, info = env.reset(seed=10_001)
        assert env.unwrapped.world.terrain.spec.kind == "slope"
        ctrl.reset()
        stops, moved, steps = [], False, 0
        for _ in range(600):
            obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
            steps += 1
            v_cmd = info["command"][0]
            moved = moved or v_cmd > 0
            if v_cmd == 0.0 and moved:
                stops.append(info["truth"]["velocity"][0])
            if term or trunc:
                break
        assert steps == 600, f"ended after {steps} steps ({info['terminated_by']})"
        assert len(stops) > 50, "the stretch has stops after launches"
        assert min(stops) > -0.05, f"{name} rolled back at {min(stops):.2f} m/s"
    finally:
        env.close()
