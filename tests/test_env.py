"""The scalar env ``MRQuarterCar-v0`` against its contract (the
``MRQuarterCarEnv`` docstring), with known answers: Newton's second law, the paper's damper
formula, the exact Lyapunov stationary RMS assembled by hand in ``test_stationary.py``,
linearity of the passive car in the road amplitude, and exact rest on a flat road."""

from __future__ import annotations

import doctest
import math
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
import scipy.stats
from test_stationary import _exact_output_rms

import mr_suspension_env
from mr_suspension_env import QuarterCarParams, RoadParams, model
from mr_suspension_env.env import INFO_KEYS, OBSERVATION_NAMES, MRQuarterCarEnv

OBS = {name: i for i, name in enumerate(OBSERVATION_NAMES)}
COMPONENTS = ("comfort", "road_holding", "travel")
SHORT = dict(episode_seconds=0.5)  # 100 control periods of 5 ms
# Paper eq. 2 at full field, from the paper's geometry: (3 L Ap / h + pi L D) tau_y.
FY_MAX = (3 * 0.084 * 15e-4 / 2e-3 + math.pi * 0.084 * 0.1) * 60e3

# The only warnings the checkers may raise: the action is in newtons (not normalised) and the
# observation is unbounded physics, both deliberate (see the env docstring).
ALLOWED_WARNINGS = (
    r"symmetric and normali[sz]ed",
    r"observation space minimum value is -infinity",
    r"observation space maximum value is infinity",
)


def _unexpected(records) -> list[str]:
    bad = []
    for w in records:
        text = str(w.message)
        if not (
            issubclass(w.category, UserWarning)
            and any(re.search(p, text) for p in ALLOWED_WARNINGS)
        ):
            bad.append(f"{w.category.__name__}: {text}")
    return bad


def _rollout(env, seed, actions, options=None):
    """Reset then step through ``actions``; everything returned, stacked."""
    obs, info = env.reset(seed=seed, options=options)
    observations, infos = [obs], [info]
    rewards, terms, truncs = [], [], []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        observations.append(obs)
        infos.append(info)
        rewards.append(r)
        terms.append(term)
        truncs.append(trunc)
    return np.array(observations), np.array(rewards), np.array(terms), np.array(truncs), infos


def _info_matrix(infos) -> np.ndarray:
    return np.array(
        [[i[k] for k in INFO_KEYS] + [i["reward_components"][c] for c in COMPONENTS] for i in infos]
    )


def _actions(n: int, seed: int = 0) -> np.ndarray:
    """A fixed, varied command sequence, N; includes values outside [0, Fy_max]."""
    return np.random.default_rng(seed).uniform(-500.0, 1.05 * FY_MAX, size=(n, 1))


# -- checkers and registration --------------------------------------------------------------
def test_gymnasium_check_env_passes_with_only_the_deliberate_warnings():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("MRQuarterCar-v0").unwrapped
    # check_env renders every declared render mode (through env.spec): the render check runs
    with warnings.catch_warnings(record=True) as records:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=False)
    assert _unexpected(records) == []


@pytest.mark.train
def test_sb3_check_env_passes_with_only_the_deliberate_warnings():
    from stable_baselines3.common.env_checker import check_env

    env = gym.make("MRQuarterCar-v0").unwrapped
    with warnings.catch_warnings(record=True) as records:
        warnings.simplefilter("always")
        check_env(env, warn=True)
    assert _unexpected(records) == []


@pytest.mark.parametrize("env_id", ["MRQuarterCar-v0", "mr_suspension_env:MRQuarterCar-v0"])
def test_registration_and_spaces(env_id):
    env = gym.make(env_id)
    assert isinstance(env.unwrapped, MRQuarterCarEnv)
    assert mr_suspension_env.ENV_ID == "MRQuarterCar-v0"
    a = env.action_space
    assert isinstance(a, gym.spaces.Box) and a.shape == (1,) and a.dtype == np.float32
    assert a.low[0] == 0.0
    assert a.high[0] == np.float32(QuarterCarParams().max_yield_force)
    assert a.high[0] == pytest.approx(FY_MAX, rel=1e-6)  # ~12.9 kN from the paper's geometry
    o = env.observation_space
    assert isinstance(o, gym.spaces.Box) and o.shape == (9,) and o.dtype == np.float32
    obs, info = env.reset(seed=0)
    assert obs.shape == (9,) and obs.dtype == np.float32
    assert set(INFO_KEYS) <= set(info)
    env.close()


# -- determinism and episode length ---------------------------------------------------------
def test_same_seed_same_trajectory_different_seed_differs():
    actions = _actions(100)
    a = _rollout(MRQuarterCarEnv(**SHORT), 123, actions)
    b = _rollout(MRQuarterCarEnv(**SHORT), 123, actions)
    for x, y in zip(a[:4], b[:4], strict=True):
        assert np.array_equal(x, y)
    assert np.array_equal(_info_matrix(a[4]), _info_matrix(b[4]))
    assert a[3][-1]  # the full episode was run
    c = _rollout(MRQuarterCarEnv(**SHORT), 124, actions)
    assert not np.array_equal(a[0][0], c[0][0])
    assert not np.array_equal(a[0], c[0])


def test_reseeding_the_same_env_replays_the_episode():
    env = MRQuarterCarEnv(**SHORT)
    actions = _actions(100, seed=1)
    first = _rollout(env, 5, actions)
    _rollout(env, 6, actions)
    again = _rollout(env, 5, actions)
    assert np.array_equal(first[0], again[0]) and np.array_equal(first[1], again[1])


@pytest.mark.parametrize(
    ("control_dt", "physics_dt", "n_steps"),
    [(0.005, 0.001, 100), (0.01, 0.002, 50), (0.005, 0.005, 100), (0.02, 0.0005, 25)],
)
def test_truncates_exactly_at_the_time_limit(control_dt, physics_dt, n_steps):
    env = MRQuarterCarEnv(control_dt=control_dt, physics_dt=physics_dt, episode_seconds=0.5)
    _, _, terms, truncs, _ = _rollout(env, 0, np.full((n_steps, 1), 200.0))
    assert not terms.any()
    assert not truncs[:-1].any() and truncs[-1]


def test_step_after_truncation_refuses_instead_of_reading_past_the_road():
    env = MRQuarterCarEnv(**SHORT)
    _rollout(env, 0, np.full((100, 1), 100.0))
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step([100.0])


@pytest.mark.parametrize(("control_dt", "physics_dt"), [(0.005, 0.001), (0.01, 0.0025)])
def test_control_and_physics_periods_set_the_road_timing(control_dt, physics_dt):
    """A ramp y = 0.001 x driven at 20 m/s: after k control periods the tire is at
    x = 20 k control_dt, so info["road"] = 0.02 k control_dt exactly."""
    env = MRQuarterCarEnv(control_dt=control_dt, physics_dt=physics_dt, episode_seconds=0.5)
    profile = 0.001 * 0.1 * np.arange(120)
    env.reset(seed=0, options={"road_profile": profile, "road_spacing": 0.1})
    n = round(0.5 / control_dt)
    for k in range(1, n + 1):
        *_, trunc, info = env.step([0.0])
        assert info["road"] == pytest.approx(0.02 * k * control_dt, rel=1e-9, abs=1e-15)
    assert trunc


def test_physics_converges_as_the_substep_shrinks():
    """The same replayed ISO road and MR command at shrinking physics_dt: the error against a
    much finer step falls monotonically and is small at the finest step."""
    rng = np.random.default_rng(3)
    profile = mr_suspension_env.road.iso8608_road(RoadParams(), 0.00025, 2100, rng)

    def run(physics_dt):
        env = MRQuarterCarEnv(physics_dt=physics_dt, **SHORT)
        obs, *_ = _rollout(
            env,
            0,
            np.full((100, 1), 300.0),
            options={"road_profile": profile, "road_spacing": 0.005},
        )
        return obs[:, :7].astype(float)

    ref = run(0.005 / 40)
    scale = np.sqrt(np.mean(ref**2, axis=0))
    errors = [
        np.max(np.sqrt(np.mean((run(dt) - ref) ** 2, axis=0)) / scale)
        for dt in (0.005, 0.001, 0.0005, 0.00025)
    ]
    assert all(e1 > e2 for e1, e2 in zip(errors, errors[1:], strict=False)), errors
    assert errors[-1] < 0.01, errors


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(control_dt=0.005, physics_dt=0.003), "physics_dt"),
        (dict(control_dt=0.005, physics_dt=0.01), "physics_dt"),
        (dict(control_dt=0.005, physics_dt=0.0), "physics_dt"),
        (dict(control_dt=-0.005), "control_dt"),
        (dict(episode_seconds=0.5025, control_dt=0.005, physics_dt=0.001), "episode_seconds"),
        (dict(episode_seconds=float("nan")), "episode_seconds"),
    ],
)
def test_bad_timing_is_rejected_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        MRQuarterCarEnv(**kwargs)


# -- info, physics and reward -----------------------------------------------------------------
def test_info_every_step_obeys_the_physics():
    p = QuarterCarParams()
    env = MRQuarterCarEnv(**SHORT)
    actions = _actions(100, seed=2)
    actions[:10] = 0.0  # passive stretch
    actions[10:20] = 1e6  # saturated: clipped to Fy_max
    obs_all, _, _, _, infos = _rollout(env, 11, actions)
    n_sticking = 0
    for k, (obs, info) in enumerate(zip(obs_all, infos, strict=True)):
        assert set(INFO_KEYS) <= set(info) and set(info["reward_components"]) == set(COMPONENTS)
        for key in INFO_KEYS:
            assert math.isfinite(info[key]), key
        # the observation reports the same instants, in float32
        for key in ("susp_defl", "susp_vel", "tire_defl", "body_acc", "mr_force"):
            assert obs[OBS[key]] == np.float32(info[key]), (k, key)
        # dynamic tire load of the tire spring
        assert info["tire_load"] == pytest.approx(p.k1 * info["tire_defl"], rel=1e-12, abs=1e-9)
        # the commanded yield force is the clipped action; no MR lag by default
        cmd = 0.0 if k == 0 else float(np.clip(actions[k - 1, 0], 0.0, p.max_yield_force))
        assert info["commanded_yield_force"] == pytest.approx(cmd, rel=1e-12, abs=1e-12)
        assert info["yield_force"] == pytest.approx(cmd, rel=1e-12, abs=1e-12)
        # the MR element only dissipates, and is bounded by the yield force
        F, v = info["mr_force"], info["susp_vel"]
        assert F * v >= -1e-12 * max(1.0, abs(F)), (k, F, v)
        assert abs(F) <= info["commanded_yield_force"] * (1 + 1e-12) + 1e-12
        n_sticking += abs(F) < info["commanded_yield_force"] * (1 - 1e-9)
        # Newton on the body (paper eq. 4): m2 x2'' = -c2 (x2'-x1') - k2 (x2-x1) - F
        terms = [-p.c2 * v, -p.k2 * info["susp_defl"], -F]
        assert p.m2 * info["body_acc"] == pytest.approx(
            sum(terms), abs=1e-9 * (1 + sum(map(abs, terms)))
        )
        # Newton on the wheel (paper eq. 3), motor quantities from the (float32) observation:
        # m1 x1'' = c2 (x2'-x1') + c3 (x3'-x1') + k2 (x2-x1) + k3 (x3-x1) - k1 (x1-y) + F
        rel_motor_vel = float(obs[OBS["motor_vel"]]) - float(obs[OBS["wheel_vel"]])
        terms = [
            p.c2 * v,
            p.c3 * rel_motor_vel,
            p.k2 * info["susp_defl"],
            p.k3 * float(obs[OBS["motor_defl"]]),
            -info["tire_load"],
            F,
        ]
        assert p.m1 * info["wheel_acc"] == pytest.approx(
            sum(terms), abs=1e-5 * (1 + sum(map(abs, terms)))
        )
    assert infos[0]["mr_force"] == 0.0 and infos[0]["commanded_yield_force"] == 0.0
    assert n_sticking > 0  # the test saw the set-valued (sticking / below-yield) regime too


@pytest.mark.parametrize(
    ("action", "expected"),
    [([1e6], FY_MAX), ([-5.0], 0.0), ([5000.0], 5000.0), ([0.0], 0.0), ([FY_MAX], FY_MAX)],
)
def test_yield_force_is_the_clipped_command(action, expected):
    env = MRQuarterCarEnv(**SHORT)
    env.reset(seed=0)
    *_, info = env.step(np.array(action))
    assert info["commanded_yield_force"] == pytest.approx(expected, rel=1e-6)
    assert abs(info["mr_force"]) <= info["commanded_yield_force"] * (1 + 1e-12) + 1e-12


def test_mr_lag_is_first_order_in_the_command():
    """With mr_time_constant tau, a held command c from rest gives c (1 - exp(-t/tau))."""
    tau, c = 0.012, 4000.0
    env = MRQuarterCarEnv(params=QuarterCarParams(mr_time_constant=tau), **SHORT)
    env.reset(seed=0)
    for k in range(1, 11):
        *_, info = env.step([c])
        assert info["commanded_yield_force"] == c
        assert info["yield_force"] == pytest.approx(c * (1 - math.exp(-k * 0.005 / tau)))
        assert abs(info["mr_force"]) <= info["yield_force"] * (1 + 1e-12) + 1e-12


def test_reward_is_minus_the_weighted_normalised_components():
    exact = _exact_output_rms()
    ref = {
        "comfort": exact["body_acc"],
        "road_holding": exact["tire_load"],
        "travel": exact["susp"],
    }
    weights = {"comfort": 2.0, "road_holding": 0.5, "travel": 0.0}
    actions = _actions(100, seed=4)
    _, r1, _, _, i1 = _rollout(MRQuarterCarEnv(**SHORT), 9, actions)
    _, r2, _, _, i2 = _rollout(MRQuarterCarEnv(reward_weights=weights, **SHORT), 9, actions)
    for k in range(100):
        info, c = i1[k + 1], i1[k + 1]["reward_components"]
        signal = {
            "comfort": info["body_acc"],
            "road_holding": info["tire_load"],
            "travel": info["susp_defl"],
        }
        for name in COMPONENTS:
            # normalised by the passive car's exact RMS on class C at 20 m/s (Lyapunov)
            assert c[name] == pytest.approx(signal[name] ** 2 / ref[name] ** 2, rel=1e-9)
        assert r1[k] == pytest.approx(-sum(c.values()), rel=1e-12, abs=1e-300)
        # weights change the reward, not the components (same seed, same trajectory)
        assert i2[k + 1]["reward_components"] == c
        expected = -sum(weights[n] * c[n] for n in COMPONENTS)
        assert r2[k] == pytest.approx(expected, rel=1e-12, abs=1e-300)
    assert not np.array_equal(r1, r2)


@pytest.mark.parametrize(
    ("weights", "name"),
    [({"bogus": 1.0}, "bogus"), ({"travel": -1.0}, "travel"), ({"comfort": np.nan}, "comfort")],
)
def test_bad_reward_weights_are_rejected_by_name(weights, name):
    with pytest.raises(ValueError, match=name):
        MRQuarterCarEnv(reward_weights=weights)


# -- the settled start and the normalisation ------------------------------------------------
def test_reset_state_has_the_passive_stationary_distribution():
    """Resets over many seeds are independent draws of the settled state: their RMS is the
    exact stationary RMS (Lyapunov, assembled by hand in test_stationary.py and the
    package's own passive_stationary_rms)."""
    n = 2000
    env = MRQuarterCarEnv(**SHORT)
    obs = np.array([env.reset(seed=s)[0] for s in range(n)], dtype=float)
    exact = _exact_output_rms()
    pkg = model.passive_stationary_rms(QuarterCarParams(), RoadParams())
    expected = {
        "susp_defl": exact["susp"],
        "tire_defl": exact["tire_load"] / 360e3,
        "body_acc": exact["body_acc"],
    }
    # n * s^2 / sigma^2 ~ chi2(n) for i.i.d. zero-mean normal draws: a two-sided band with
    # false-alarm probability 1e-6 (n = 2000: RMS within about -7 % / +8 %).
    lo, hi = (np.sqrt(scipy.stats.chi2.ppf(q, n) / n) for q in (0.5e-6, 1 - 0.5e-6))
    for name in OBSERVATION_NAMES[:-1]:
        sigma = expected.get(name, pkg[name])
        if name in expected:
            assert pkg[name] == pytest.approx(sigma, rel=1e-9)
        x = obs[:, OBS[name]]
        rms = np.sqrt(np.mean(x**2))
        assert lo < rms / sigma < hi, (name, rms / sigma, lo, hi)
        assert abs(np.mean(x)) < 5 * sigma / np.sqrt(n), name  # zero mean
    assert np.all(obs[:, OBS["mr_force"]] == 0.0)


def test_passive_car_scores_one_per_component_on_the_standard_road():
    """The normalisation: with 0 N the stationary mean of each component is exactly 1.

    Averaged over 4000 cars x one 0.5 s episode (the vector env, whose car i is the scalar
    env with seed s + i, see test_vector_env.py). The standard error from the per-car means
    is ~0.004 (comfort), ~0.003 (road holding), ~0.010 (travel, the slowest signal); the
    tolerance 0.05 is about 5 of the largest. Observed means: within 0.013 of 1.
    """
    from mr_suspension_env.env import MRQuarterCarVectorEnv

    n = 4000
    venv = MRQuarterCarVectorEnv(num_envs=n, **SHORT)
    venv.reset(seed=0)
    sums = {c: np.zeros(n) for c in COMPONENTS}
    for _ in range(100):
        _, _, _, trunc, info = venv.step(np.zeros((n, 1)))
        for c in COMPONENTS:
            sums[c] += info["reward_components"][c]
    assert trunc.all()
    for c in COMPONENTS:
        per_car = sums[c] / 100
        se = per_car.std(ddof=1) / np.sqrt(n)
        assert se < 0.0125, (c, se)
        assert per_car.mean() == pytest.approx(1.0, abs=0.05), (c, per_car.mean(), se)


# -- reset options ------------------------------------------------------------------------
def test_road_class_scales_the_passive_car_exactly():
    """The passive car is linear and the road amplitude goes as sqrt(G0): class E
    (G0 = 4096e-6) is exactly 16x class A (16e-6) for the same seed, rewards 256x."""
    env = MRQuarterCarEnv(**SHORT)
    zeros = np.zeros((100, 1))
    oa, ra, *_ = _rollout(env, 3, zeros, options={"road_class": "A"})
    oe, re_, *_ = _rollout(env, 3, zeros, options={"road_class": "E"})
    np.testing.assert_allclose(oe, 16 * oa, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(re_, 256 * ra, rtol=1e-9)
    assert np.sqrt(np.mean(oe[:, OBS["susp_defl"]] ** 2)) > np.sqrt(
        np.mean(oa[:, OBS["susp_defl"]] ** 2)
    )


def test_speed_option_scales_the_road_and_matches_the_constructor():
    """Road variance ~ V (paper eq. 1, time-domain pole independent of V): at 80 m/s the
    passive car moves exactly 2x as at 20 m/s for the same seed."""
    zeros = np.zeros((100, 1))
    o20, *_ = _rollout(MRQuarterCarEnv(**SHORT), 8, zeros)
    o80, *_ = _rollout(MRQuarterCarEnv(**SHORT), 8, zeros, options={"speed": 80.0})
    np.testing.assert_allclose(o80, 2 * o20, rtol=1e-5, atol=1e-12)
    o80c, *_ = _rollout(MRQuarterCarEnv(speed=80.0, **SHORT), 8, zeros)
    assert np.array_equal(o80, o80c)


@pytest.mark.parametrize("command", [0.0, 5000.0, 1e6])
def test_flat_road_keeps_the_car_at_rest_forever(command):
    env = MRQuarterCarEnv(**SHORT)
    options = {"road_profile": np.zeros(200), "road_spacing": 0.1}
    obs, rewards, _, truncs, infos = _rollout(env, 0, np.full((100, 1), command), options)
    assert truncs[-1]
    assert np.all(obs == 0.0)
    assert np.all(rewards == 0.0)
    m = _info_matrix(infos)
    yield_col = INFO_KEYS.index("commanded_yield_force"), INFO_KEYS.index("yield_force")
    others = [j for j in range(m.shape[1]) if j not in yield_col]
    assert np.all(m[:, others] == 0.0)


def test_constant_offset_profile_starts_in_equilibrium_on_it():
    env = MRQuarterCarEnv(**SHORT)
    options = {"road_profile": np.full(200, 0.1), "road_spacing": 0.1}
    obs, info = env.reset(seed=0, options=options)
    assert np.all(obs == 0.0)  # deflections and velocities are zero on the raised road
    assert info["road"] == pytest.approx(0.1)
    assert info["susp_defl"] == 0.0 and info["tire_defl"] == 0.0
    for _ in range(100):
        obs, reward, _, _, info = env.step([3000.0])
        assert np.all(np.abs(obs[:8]) < 1e-9)
        assert abs(info["tire_defl"]) < 1e-12 and abs(info["susp_defl"]) < 1e-12
        assert info["road"] == pytest.approx(0.1)
        assert -1e-12 < reward <= 0.0


def test_profile_length_and_pairing_are_checked():
    env = MRQuarterCarEnv(**SHORT)  # 0.5 s at 20 m/s: 10 m
    env.reset(options={"road_profile": np.zeros(101), "road_spacing": 0.1})  # exactly 10 m
    with pytest.raises(ValueError, match="road_profile"):
        env.reset(options={"road_profile": np.zeros(100), "road_spacing": 0.1})  # 9.9 m
    with pytest.raises(ValueError, match="road_profile"):
        env.reset(options={"road_profile": np.zeros(200), "road_spacing": 0.1, "speed": 60.0})
    with pytest.raises(ValueError, match="road_spacing"):
        env.reset(options={"road_profile": np.zeros(200)})
    with pytest.raises(ValueError, match="road_profile"):
        env.reset(options={"road_profile": np.array([0.0, np.nan] * 100), "road_spacing": 0.1})


def test_unknown_options_and_road_classes_are_rejected_by_name():
    env = MRQuarterCarEnv(**SHORT)
    with pytest.raises(ValueError, match="colour"):
        env.reset(options={"colour": "red"})
    with pytest.raises(ValueError, match="road_class"):
        env.reset(options={"road_class": "Z"})
    with pytest.raises(ValueError, match="road_class"):
        MRQuarterCarEnv(road_class="Z")
    with pytest.raises(ValueError, match="speed"):
        env.reset(options={"speed": 0.0})


def test_options_apply_to_that_episode_only():
    actions = np.full((100, 1), 700.0)
    env = MRQuarterCarEnv(**SHORT)
    ref = MRQuarterCarEnv(**SHORT)
    for options in (
        {"road_class": "E"},
        {"speed": 5.0},
        {"road_profile": np.zeros(200), "road_spacing": 0.1},
    ):
        _rollout(env, 21, actions, options)
        # the next episode (no options) is on the constructor's road: class C at 20 m/s
        o1, r1, *_ = _rollout(env, None, actions)
        if "road_profile" in options:
            # a replayed profile draws nothing from the generator: the next episode is the
            # first random one of seed 21
            o2, r2, *_ = _rollout(ref, 21, actions)
        else:
            _rollout(ref, 21, actions)  # a random road of any class/speed draws the same
            o2, r2, *_ = _rollout(ref, None, actions)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2), options
        assert np.any(o1 != 0.0)


# -- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_are_rejected(bad):
    for env in (MRQuarterCarEnv(**SHORT), gym.make("MRQuarterCar-v0", **SHORT)):
        env.reset(seed=0)
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array([bad], dtype=np.float32))


@pytest.mark.parametrize("bad", [[], [1.0, 2.0], np.zeros((2, 1))])
def test_wrong_action_size_is_rejected(bad):
    env = MRQuarterCarEnv(**SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.asarray(bad))


@pytest.mark.parametrize(
    ("field", "value"), [("m1", 0.0), ("m2", -150.0), ("k1", 0.0), ("k2", -1.0), ("c2", np.nan)]
)
def test_non_physical_params_are_rejected_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        MRQuarterCarEnv(params=QuarterCarParams(**{field: value}))


def test_params_must_be_quarter_car_params():
    with pytest.raises(TypeError, match="params"):
        MRQuarterCarEnv(params={"m1": 17.0})


@pytest.mark.parametrize("speed", [0.0, -20.0, np.nan, np.inf])
def test_bad_speed_is_rejected(speed):
    with pytest.raises(ValueError, match="speed"):
        MRQuarterCarEnv(speed=speed)


@pytest.mark.parametrize("noise", [-0.1, np.nan, np.inf])
def test_bad_observation_noise_is_rejected(noise):
    with pytest.raises(ValueError, match="observation_noise"):
        MRQuarterCarEnv(observation_noise=noise)


def test_bad_render_mode_is_rejected():
    with pytest.raises(ValueError, match="render_mode"):
        MRQuarterCarEnv(render_mode="ascii")


# -- observation noise ----------------------------------------------------------------------
def test_observation_noise_has_the_documented_std():
    """Noise std = observation_noise x the passive car's stationary RMS on the standard road
    (per entry); none on mr_force; the physics (info) is untouched."""
    s = 0.05
    exact = _exact_output_rms()
    pkg = model.passive_stationary_rms(QuarterCarParams(), RoadParams())
    scale = {name: pkg[name] for name in OBSERVATION_NAMES[:-1]}
    scale.update(
        susp_defl=exact["susp"], tire_defl=exact["tire_load"] / 360e3, body_acc=exact["body_acc"]
    )
    noisy_env = MRQuarterCarEnv(observation_noise=s, **SHORT)
    clean_env = MRQuarterCarEnv(**SHORT)
    actions = _actions(100, seed=6)
    diffs = []
    for seed in range(10):
        on, rn, _, _, i_n = _rollout(noisy_env, seed, actions)
        oc, rc, _, _, i_c = _rollout(clean_env, seed, actions)
        assert np.array_equal(rn, rc)  # rewards come from the true state
        assert np.array_equal(_info_matrix(i_n), _info_matrix(i_c))
        diffs.append(on.astype(float) - oc.astype(float))
    d = np.concatenate(diffs)  # 1010 samples per entry
    assert np.all(d[:, OBS["mr_force"]] == 0.0)
    n = d.shape[0]
    for name in OBSERVATION_NAMES[:-1]:
        z = d[:, OBS[name]] / (s * scale[name])
        # std of 1010 normal draws: standard error 2.2 %; band +-12 % is > 5 of them
        assert np.std(z) == pytest.approx(1.0, abs=0.12), name
        assert abs(np.mean(z)) < 5 / np.sqrt(n), name
    # independent across entries
    corr = np.corrcoef(d[:, :8].T)
    assert np.all(np.abs(corr - np.eye(8)) < 5 / np.sqrt(n))


# -- documentation ------------------------------------------------------------------------
def test_docstring_example_runs():
    finder = doctest.DocTestFinder(recurse=False)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    tests = finder.find(MRQuarterCarEnv, "MRQuarterCarEnv", globs={})
    assert tests and tests[0].examples
    for t in tests:
        runner.run(t)
    result = runner.summarize(verbose=False)
    assert result.attempted >= 5 and result.failed == 0
