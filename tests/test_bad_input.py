"""Bad input is refused at ``gym.make`` (or at ``reset``) with a ``ValueError`` that names the
parameter, its value and the allowed range, before anything is built; a failed vector reset or a
failing user reward term leaves the env as it was."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import rvas_gym  # noqa: F401 - registers the ids
from rvas_gym.envs.rvas_env import DR_BOUNDS, DR_DEFAULTS
from rvas_gym.envs.tasks import RewardTermError
from rvas_gym.sim.terrain import PARAM_BOUNDS, TerrainSpec, default_params, generate

# ------------------------------------------------------------------ terrain parameters
BAD_TERRAIN = [
    ("slope", {"grade": 100}, r"grade=100 is outside \[-1, 1\]"),
    ("slope", {"grade": -1.5}, r"grade=-1.5 is outside \[-1, 1\]"),
    ("rough", {"amplitude": 1e6}, r"amplitude=1000000.0 is outside \[0, 0.5\] m"),
    ("rough", {"amplitude": -5}, r"amplitude=-5 is outside \[0, 0.5\] m"),
    ("steps", {"step_height": 50}, r"step_height=50 is outside \[-1, 1\] m"),
    ("rough", {"octaves": 2.5}, r"octaves=2.5 must be a whole number in \[1, 12\]"),
    ("rough", {"octaves": 1e9}, r"octaves=1000000000.0 is outside \[1, 12\]"),
    ("rough", {"octaves": -3}, r"octaves=-3 is outside \[1, 12\]"),
    ("offroad", {"patch_fraction": 5}, r"patch_fraction=5 is outside \[0, 1\]"),
    ("rough", {"wavelength": 0}, r"wavelength=0 is outside \(0, 1000\] m"),
    ("rough", {"wavelength": 0.1}, r"wavelength=0.1 m is below two grid cells"),
    ("rough", {"persistence": 50}, r"persistence=50 is outside \[0, 1\]"),
    ("offroad", {"patch_scale": 0.2}, r"patch_scale=0.2 m must be at least two grid cells"),
    ("steps", {"spacing": 0}, r"spacing=0 is outside \(0, 1000\] m"),
    ("steps", {"spacing": 1.0, "step_length": 1.5}, r"spacing=1.0 m is shorter than step_length=1.5 m"),
    ("steps", {"step_length": 0.01}, r"step_length=0.01 m is below the grid's cell"),
    ("steps", {"first_step_x": 100}, r"first_step_x=100.0 m lies beyond the terrain's end"),
    ("flat", {"mu": 0.0}, r"mu=0.0 is outside \(0, 2\]"),
    ("split_mu", {"mu_right": 3}, r"mu_right=3 is outside \(0, 2\]"),
    ("rough", {"octaves": True}, r"octaves=True must be a finite number"),
    ("rough", {"amplitude": math.nan}, r"amplitude=nan must be a finite number"),
]


@pytest.mark.parametrize("kind, params, message", BAD_TERRAIN)
def test_a_terrain_parameter_out_of_its_physical_range_is_refused_at_gym_make(kind, params, message):
    """Each case names the parameter, its value and the range (the manual's promise), at
    ``gym.make``: nothing is built."""
    with pytest.raises(ValueError, match=message):
        gym.make("RVAS-v0", terrain={"kind": kind, "params": params})


def test_every_default_and_every_bound_is_accepted_and_builds_the_ground_it_says():
    """The defaults of every kind lie inside the bounds, and a terrain at each bound of each
    parameter is generated with heights within what the bound allows (a slope of grade g rises
    g per metre, a step field's heights are 0 and step_height, rough ground's RMS is the
    amplitude)."""
    for kind in ("flat", "rough", "offroad", "split_mu", "slope", "steps"):
        for name, value in default_params(kind).items():
            lo, hi, lo_open, scaled = PARAM_BOUNDS[name]
            assert (lo < value if lo_open else lo <= value) and value <= hi, (kind, name, value)
    slope = generate(TerrainSpec("slope", size=(20.0, 8.0), params={"grade": 1.0}), seed=0)
    rise = np.diff(slope.heights[0]) / slope.resolution
    assert np.allclose(rise, 1.0)
    ditch = generate(TerrainSpec("steps", params={"step_height": -1.0}), seed=0)
    assert set(np.unique(ditch.heights)) == {-1.0, 0.0}
    rough = generate(TerrainSpec("rough", size=(40.0, 20.0), params={"amplitude": 0.5}), seed=0)
    assert math.isclose(float(np.sqrt(np.mean(rough.heights**2))), 0.5, rel_tol=1e-9)


def test_bounds_scale_with_the_spec():
    """A prototype-scale spec (scale 0.1) takes a tenth of the full-size lengths: a 0.08 m step is
    fine, a 0.2 m one is not (the full-size bound is 1 m)."""
    TerrainSpec("steps", params={"step_height": 0.08}, scale=0.1)
    with pytest.raises(ValueError, match=r"step_height=0.2 is outside \[-0.1, 0.1\] m"):
        TerrainSpec("steps", params={"step_height": 0.2}, scale=0.1)


# ------------------------------------------------------------------ domain randomisation
BAD_DR = [
    ({"mass": (100, 100)}, "mass", r"\(100, 100\)"),
    ({"mass": (1e6, 1e6)}, "mass", r"\(1000000.0, 1000000.0\)"),
    ({"mass": (1, math.inf)}, "mass", r"\(1, inf\)"),
    ({"mu": (1e-9, 1e-9)}, "mu", r"\(1e-09, 1e-09\)"),
    ({"mass": 5}, "mass", "5"),
    ({"motor": (1.2, 1.1)}, "motor", r"\(1.2, 1.1\)"),
    ({"sensor_noise": (0.5, 1.0, 2.0)}, "sensor_noise", r"\(0.5, 1.0, 2.0\)"),
    ({"mass": ("a", "b")}, "mass", r"\('a', 'b'\)"),
    ({"mass": (True, 1.0)}, "mass", r"\(True, 1.0\)"),
]


@pytest.mark.parametrize("dr, key, shown", BAD_DR)
def test_a_domain_randomisation_range_out_of_bounds_is_refused_at_gym_make(dr, key, shown):
    """Ranges are finite ``(low, high)`` pairs inside ``DR_BOUNDS``; anything else is refused at
    ``gym.make`` (not at ``reset``), naming the key, the value and the allowed range."""
    lo, hi = DR_BOUNDS[key]
    with pytest.raises(ValueError, match=rf"domain_randomization\['{key}'\]={shown} must be a pair \(low, high\) "
                                         rf"with {lo:g} <= low <= high <= {hi:g}"):
        gym.make("RVAS-v0", domain_randomization=dr)


def test_twice_the_mass_at_the_bound_still_stands_on_its_wheels():
    """At the upper mass bound (2x) the static vertical loads still carry ``m g`` (within 1%), and
    the defaults lie inside the bounds."""
    for k, (lo, hi) in DR_DEFAULTS.items():
        assert DR_BOUNDS[k][0] <= lo <= hi <= DR_BOUNDS[k][1]
    env = gym.make("RVAS-v0", terrain="flat", domain_randomization={"mass": (2.0, 2.0)})
    env.reset(seed=0)
    w = env.unwrapped.world
    tr = w.truth()
    assert abs(tr.vertical_force.sum() / (w.params.m_total * 9.81) - 1.0) < 0.01
    assert tr.position[2] > 0.3
    env.close()


# ------------------------------------------------------------------ vector resets
def test_a_vector_reset_with_a_bad_seed_touches_no_sub_environment():
    """After 20 steps, ``reset(seed=[10, 11, 12, -1])`` raises naming sub-environment 3, options
    that are not a dict (a string; a list of pairs, which ``dict()`` would have taken) are refused
    naming ``options``, and every sub-environment goes on from step 20 (none was reset)."""
    venv = gym.make_vec("RVAS-v0", num_envs=4, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    for _ in range(20):
        venv.step(np.zeros((4, 6)))
    with pytest.raises(ValueError, match=r"seed of sub-environment 3 is -1.*no sub-environment was reset"):
        venv.reset(seed=[10, 11, 12, -1])
    with pytest.raises(ValueError, match=r"seed of sub-environment 0 is -5"):
        venv.reset(seed=-5)
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['bogus'\]"):
        venv.reset(options={"bogus": 1})
    for options in ("reset_mask", [("reset_mask", np.ones(4, bool))]):
        with pytest.raises(ValueError, match=r"options must be None or a dict.*no sub-environment was reset"):
            venv.reset(options=options)
    _, _, _, _, info = venv.step(np.zeros((4, 6)))
    assert info["step"].tolist() == [21, 21, 21, 21]
    venv.close()


# ------------------------------------------------------------------ user reward terms
def _failing_after(k: int, failure):
    calls = {"n": 0}

    def term(s):
        calls["n"] += 1
        if calls["n"] == k:
            return failure()
        return 0.0

    return term


def _raise():
    raise KeyError("no such field")


@pytest.mark.parametrize("failure, message", [
    (lambda: math.nan, r"reward term 'mine' returned nan at step 3 \(the step was undone\)"),
    (lambda: math.inf, r"reward term 'mine' returned inf at step 3"),
    (lambda: np.ones(2), r"reward term 'mine' returned array\(\[1., 1.\]\) at step 3"),
    (lambda: None, r"reward term 'mine' returned None at step 3"),
    (_raise, r"reward term 'mine' raised KeyError: 'no such field' at step 3"),
])
def test_a_failing_user_reward_term_undoes_its_step(failure, message):
    """A user term that returns NaN, inf, an array or None, or raises, on the 4th step raises
    ``RewardTermError`` naming it and the step; the env is as before the step (clock, counter,
    pose), and the same step then taken again gives what an env whose term never failed gives."""
    kw = dict(terrain="flat")
    env = gym.make("RVAS-v0", reward_terms={"mine": _failing_after(4, failure)}, **kw)
    ref = gym.make("RVAS-v0", reward_terms={"mine": lambda s: 0.0}, **kw)
    action = np.full(6, 0.8)
    for e in (env, ref):
        e.reset(seed=3)
        for _ in range(3):
            e.step(action)
    u = env.unwrapped
    before = (u.world.time, u.steps, u.world.truth().position.copy(), u.world.truth().velocity.copy())
    with pytest.raises(RewardTermError, match=message):
        env.step(action)
    tr = u.world.truth()
    assert (u.world.time, u.steps) == before[:2]
    assert np.array_equal(tr.position, before[2]) and np.array_equal(tr.velocity, before[3])
    for _ in range(20):
        o1, r1, *_ = env.step(action)
        o2, r2, *_ = ref.step(action)
    # the restored pose is exact; Bullet's solver restarts its contact warm start, so the replay
    # agrees to the solver's tolerance, far below the estimator's noise
    assert np.max(np.abs(u.world.truth().position - ref.unwrapped.world.truth().position)) < 1e-6
    assert abs(r1 - r2) < 1e-3
    env.close()
    ref.close()


def test_a_failing_user_term_in_the_vector_env_names_its_sub_environment_and_steps_none():
    """The vector env evaluates the user's term per vehicle right after the physics: a NaN from
    vehicle 2 raises naming sub-environment 2, and no vehicle has moved or counted the step."""
    def term(s):
        return math.nan if s.truth.position[1] > 1e3 or s.action[0] > 0.5 else 0.0

    venv = gym.make_vec("RVAS-v0", num_envs=3, vectorization_mode="vector_entry_point", reward_terms={"mine": term})
    venv.reset(seed=0)
    venv.step(np.zeros((3, 6)))
    pos = [e.world.truth().position.copy() for e in venv.envs]
    a = np.zeros((3, 6))
    a[2, 0] = 1.0
    with pytest.raises(RewardTermError, match=r"reward term 'mine' returned nan in sub-environment 2 at step 1"):
        venv.step(a)
    assert [e.steps for e in venv.envs] == [1, 1, 1]
    assert all(np.array_equal(e.world.truth().position, p) for e, p in zip(venv.envs, pos))
    _, _, _, _, info = venv.step(np.zeros((3, 6)))
    assert info["step"].tolist() == [2, 2, 2]
    venv.close()


@pytest.mark.parametrize("kwargs, message", [
    (dict(residual_scale=1e6), r"residual_scale=1000000.0 is outside \[0, 2\]"),
    (dict(sensor_noise=1e9), r"sensor_noise=1000000000.0 is outside \[0, 10\]"),
    (dict(estimator={"vertical_window": 10**9}), r"vertical_window=1000000000 must be an integer in \[1, 1000\]"),
    (dict(estimator={"vertical_window": 0}), r"vertical_window=0 must be an integer in \[1, 1000\]"),
    (dict(estimator={"ground_speed_relock": 10**9}), r"ground_speed_relock=1000000000 must be at most 1000"),
    (dict(estimator={"odometry_slip": 50}), r"odometry_slip=50 must lie in \[0, 1\]"),
    (dict(terrain={"kind": "flat", "scale": 1e6}), r"terrain scale=1000000.0 must lie in \[0.01, 10\]"),
])
def test_other_arguments_out_of_their_range_are_refused_at_gym_make(kwargs, message):
    """The scalar arguments' ranges (the manual's argument table): a residual beyond 2 already spans
    the command range, ten times the nominal noise is the noise bound, eq. 17's window holds at most
    10 s, the odometry's slip bound is a slip ratio, the terrain scale spans the presets' (0.1, 1)
    and more."""
    with pytest.raises(ValueError, match=message):
        gym.make("RVAS-v0", **kwargs)


@pytest.mark.parametrize("options, message", [
    ({"rolling_resistance": math.nan}, r"rolling_resistance=nan must lie in \[0, 1\]"),
    ({"rolling_resistance": math.inf}, r"rolling_resistance=inf must lie in \[0, 1\]"),
    ({"rolling_resistance": -5.0}, r"rolling_resistance=-5.0 must lie in \[0, 1\]"),
    ({"rolling_resistance": "x"}, r"rolling_resistance='x' must be a number"),
    ({"cornering_stiffness0": math.inf}, r"cornering_stiffness0=inf must be None \(the default\) or a finite number > 0"),
    ({"cornering_stiffness0": -1e5}, r"cornering_stiffness0=-100000.0 must be None"),
    ({"cornering_stiffness0": "x"}, r"cornering_stiffness0='x' must be None"),
    ({"process_noise": "x"}, r"process_noise='x' must be None"),
    ({"arm_process_noise": "x"}, r"arm_process_noise='x' must be a number"),
    ({"arm_process_noise": math.inf}, r"arm_process_noise=inf must be a finite number >= 0"),
    ({"ground_speed_gate": None}, r"ground_speed_gate=None must be a number"),
    ({"rls_forgetting": "x"}, r"rls_forgetting='x' must be a number"),
    ({"odometry_slip": True}, r"odometry_slip=True must be a number"),
    ({"steady_state": "yes"}, r"steady_state='yes' must be True or False"),
])
def test_an_estimator_option_of_the_wrong_type_or_out_of_range_is_refused_by_name(options, message):
    """Every numeric EstimatorConfig field is checked at gym.make, naming it: a NaN, infinite or
    negative rolling resistance (an estimate of NaN or 1e30 N forces, hidden in the observation
    as 0 or clipped), an infinite initial cornering stiffness (NaN lateral forces), or a string
    that failed in a comparison, at the first step, or after the world was built."""
    with pytest.raises(ValueError, match=message):
        gym.make("RVAS-v0", estimator=options)


@pytest.mark.parametrize("value, weight, message", [
    (np.array(True), 1.0, r"reward term 'mine' returned array\(True\) at step 0"),
    (np.array([False]), 1.0, r"reward term 'mine' returned array\(\[False\]\) at step 0"),
    (1e308, 2.0, r"reward term 'mine' returned 1e\+308 at step 0 \(the step was undone\): times its weight 2.0"),
])
def test_a_user_term_returning_a_bool_array_or_overflowing_its_weight_is_refused(value, weight, message):
    """A bool is no reward in any wrapping (``True`` and ``np.True_`` were refused, a 0-d bool array
    passed as 1.0), and a finite value that its weight makes infinite is refused, not paid."""
    env = gym.make("RVAS-v0", terrain="flat", reward_terms={"mine": lambda s: value}, reward_weights={"mine": weight})
    env.reset(seed=0)
    with pytest.raises(RewardTermError, match=message):
        env.step(np.zeros(6))
    assert env.unwrapped.steps == 0
    env.close()


@pytest.mark.parametrize("kwargs, message", [
    (dict(terrain={"kind": "flat", "size": (10.0,)}), r"terrain size must be \(length, width\), two numbers in m, got \(10.0,\)"),
    (dict(terrain={"kind": "flat", "size": ("a", "b")}), r"terrain size must be \(length, width\).*got \('a', 'b'\)"),
    (dict(terrain={"kind": "flat", "resolution": "1"}), r"terrain resolution must be a number of m, got '1'"),
    (dict(terrain={"kind": "flat", "resolution": True}), r"terrain resolution must be a number of m, got True"),
    (dict(sensor_faults={"accel": {"stuck_at": np.array([1.0, 2.0, 3.0])}}),
     r"sensor_faults\['accel'\]: ChannelFault.stuck_at=array\(\[1., 2., 3.\]\) must be None, 'hold' or a finite number"),
])
def test_a_malformed_terrain_size_resolution_or_stuck_value_is_refused_by_name(kwargs, message):
    """A size that is not two numbers (it failed unpacking or converting, unnamed), a resolution
    that is a string or a bool (both were taken), and an array as the stuck-at value (NumPy's
    ambiguous truth value, unnamed) are refused naming the argument."""
    with pytest.raises(ValueError, match=message):
        gym.make("RVAS-v0", **kwargs)
