"""The SB3 adapter: VecEnv contract, autoreset bookkeeping, force maps, normalisation."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from agents.training.policy import LearnedPolicy, Randomization
from agents.training.sb3 import MRQuarterCarSB3VecEnv, make_sb3_vec_env
from mr_suspension_env.env import OBSERVATION_NAMES, MRQuarterCarEnv
from mr_suspension_env.wrappers import YieldForceMap

SHORT = {"episode_seconds": 0.1}  # 20 control steps


def test_vecenv_matches_scalar_env_and_marks_truncation():
    fm = YieldForceMap(cap=1000.0, exponent=1.0, mode="force")
    venv = MRQuarterCarSB3VecEnv(3, SHORT, fm, seed=5)
    obs = venv.reset()
    scalar = MRQuarterCarEnv(**SHORT)
    o1, _ = scalar.reset(seed=6)  # car 1 of the batch has seed 5 + 1
    np.testing.assert_array_equal(obs[1], o1)
    actions = np.linspace(-1, 1, 3 * 20).reshape(20, 3, 1).astype(np.float32)
    for k in range(20):
        obs, rew, dones, infos = venv.step(actions[k])
        o1, r1, _, tr1, _ = scalar.step(fm.to_force(actions[k, 1], None))
        assert rew[1] == pytest.approx(r1, rel=1e-6)
        if k < 19:
            assert not dones.any() and infos[1] == {}
    assert dones.all() and tr1
    for info in infos:
        assert info["TimeLimit.truncated"] is True
    np.testing.assert_array_equal(infos[1]["terminal_observation"], o1)
    o1_next, _ = scalar.reset()
    np.testing.assert_array_equal(obs[1], o1_next)  # autoreset continues the car's stream


def test_force_maps_round_trip_and_validate():
    obs = np.zeros((4, len(OBSERVATION_NAMES)), np.float32)
    obs[:, OBSERVATION_NAMES.index("susp_vel")] = [0.1, -0.2, 0.3, 0.0]
    for mode in ("force", "damping"):
        fm = YieldForceMap(cap=2000.0, exponent=2.0, mode=mode)
        a = np.array([-1.0, -0.5, 0.3, 1.0])
        f = fm.to_force(a, obs)
        assert np.all(f >= 0)
        back = fm.to_force(fm.to_action(f, obs), obs)
        np.testing.assert_allclose(back, f, atol=1e-9)
    assert YieldForceMap(cap=3000.0, exponent=2.0, mode="force").to_force([0.0], None)[0] == 750
    # damping: F = c |x2' - x1'| with c = 2000 N s/m at a = 1
    f = YieldForceMap(2000.0, 1.0, "damping").to_force(np.ones(4), obs)
    np.testing.assert_allclose(f, [200.0, 400.0, 600.0, 0.0])
    with pytest.raises(ValueError, match="cap"):
        YieldForceMap(cap=0.0)
    with pytest.raises(ValueError, match="mode"):
        YieldForceMap(mode="torque")


def test_randomization_redraws_cars_and_is_seeded():
    r = Randomization(group_size=2)
    a = MRQuarterCarSB3VecEnv(4, SHORT, seed=3, randomize=r)
    b = MRQuarterCarSB3VecEnv(4, SHORT, seed=3, randomize=r)
    np.testing.assert_array_equal(a.reset(), b.reset())
    masses = {g.params.m2 for g in a.groups}
    assert len(a.groups) == 2 and len(masses) == 2
    assert all(120.0 <= m <= 180.0 for m in masses)
    for _ in range(20):
        oa, ra, da, _ = a.step(np.zeros((4, 1), np.float32))
        ob, rb, db, _ = b.step(np.zeros((4, 1), np.float32))
    np.testing.assert_array_equal(oa, ob)
    assert da.all()
    assert {g.params.m2 for g in a.groups} != masses  # redrawn for the next episode


def test_sensor_training_env_reads_the_kalman_estimate_and_is_seeded():
    # behind the sensors the network reads the filter's estimate of the 9 entries, one
    # filter per car that restarts with its episode; redrawn cars keep their sensor streams
    from agents.controllers.estimators import KalmanEstimator

    kw = {**SHORT, "observation": "sensors"}
    r = Randomization(group_size=2)
    a = MRQuarterCarSB3VecEnv(4, kw, seed=3, randomize=r, estimator="kalman")
    b = MRQuarterCarSB3VecEnv(4, kw, seed=3, randomize=r, estimator="kalman")
    oa = a.reset()
    np.testing.assert_array_equal(oa, b.reset())
    assert oa.shape == (4, 9)
    # the first estimate is the filter's update of its prior with the first readings
    kf = KalmanEstimator()
    readings = np.concatenate([g._sensed.copy() for g in a.groups]).astype(np.float64)
    est, _ = kf.step(kf.initial(4), readings)
    np.testing.assert_allclose(oa, est.astype(np.float32), rtol=1e-6, atol=1e-7)
    ends = 0
    for _ in range(120):  # six episodes of 0.1 s, the cars redrawn after each
        oa, _, da, ia = a.step(np.zeros((4, 1), np.float32))
        ob, *_ = b.step(np.zeros((4, 1), np.float32))
        np.testing.assert_array_equal(oa, ob)
        ends += int(da.sum())
        for info in ia:
            if "terminal_observation" in info:
                assert info["terminal_observation"].shape == (9,)
    assert ends == 24
    with pytest.raises(ValueError, match="go together"):
        MRQuarterCarSB3VecEnv(4, kw, seed=3)
    with pytest.raises(ValueError, match="estimator must be one of"):
        MRQuarterCarSB3VecEnv(4, kw, seed=3, estimator="luenberger")


def test_learned_policy_normalises_like_vecnormalize():
    torch.set_num_threads(1)
    venv = make_sb3_vec_env(4, seed=0, env_kwargs=SHORT)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256
    assert isinstance(venv, VecNormalize)
    pol = LearnedPolicy.from_vec_normalize(model, venv, YieldForceMap())
    raw = venv.get_original_obs()
    np.testing.assert_allclose(pol.normalize(raw), venv.normalize_obs(raw), rtol=1e-5, atol=1e-6)
    force, _ = pol.predict(raw)
    assert force.shape == (4, 1) and force.dtype == np.float32 and np.all(force >= 0)
    single, _ = pol.predict(raw[0])
    assert single.shape == (1,)
    np.testing.assert_allclose(single, force[0])


# --- the package's action maps as Gymnasium wrappers (what the SB3 glue and the zoo use) -----

from gymnasium.utils.env_checker import check_env  # noqa: E402

from mr_suspension_env.wrappers import (  # noqa: E402
    DampingMapAction,
    DampingMapVectorAction,
    ForceMapAction,
    ForceMapVectorAction,
)

_V = OBSERVATION_NAMES.index("susp_vel")


def _actions(n, seed=0):
    return np.random.default_rng(seed).uniform(-1.2, 1.2, size=(n, 1)).astype(np.float32)


def test_scalar_wrappers_apply_the_map_to_the_latest_observation():
    for wrapper, fm in ((ForceMapAction, YieldForceMap(3000.0, 2.0, "force")),
                        (DampingMapAction, YieldForceMap(4000.0, 1.0, "damping"))):  # fmt: skip
        env = wrapper(gym.make("MRQuarterCar-v0", **SHORT), cap=fm.cap, exponent=fm.exponent)
        assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        raw = gym.make("MRQuarterCar-v0", **SHORT)
        o, _ = env.reset(seed=11)
        r_obs, _ = raw.reset(seed=11)
        for a in _actions(20):
            force = fm.to_force(a, r_obs[None])  # the map on the observation being answered
            r_obs, r_rew, *_ = raw.step(force)
            o, rew, *_ = env.step(a)
            np.testing.assert_array_equal(o, r_obs)
            assert rew == r_rew
    # the damping map's force follows the relative velocity: none without relative motion
    env = DampingMapAction(gym.make("MRQuarterCar-v0", **SHORT), cap=2000.0)
    env.reset(seed=0)
    env._last_obs = np.zeros(9, np.float32)
    assert env.action(np.array([1.0]))[0] == 0.0
    env._last_obs[_V] = -0.25
    assert env.action(np.array([1.0]))[0] == pytest.approx(500.0)


def test_vector_wrappers_match_the_scalar_wrappers_car_by_car():
    n = 3
    for vec_wrapper, wrapper in ((ForceMapVectorAction, ForceMapAction),
                                 (DampingMapVectorAction, DampingMapAction)):  # fmt: skip
        venv = vec_wrapper(gym.make_vec("MRQuarterCar-v0", num_envs=n, **SHORT))
        assert venv.single_action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        assert venv.action_space.shape == (n, 1)
        envs = [wrapper(gym.make("MRQuarterCar-v0", **SHORT)) for _ in range(n)]
        obs, _ = venv.reset(seed=20)
        for i, e in enumerate(envs):
            np.testing.assert_array_equal(obs[i], e.reset(seed=20 + i)[0])
        acts = _actions(19 * n, seed=1).reshape(19, n, 1)
        for k in range(19):  # 20 steps end the episode; stay inside it
            obs, rew, *_ = venv.step(acts[k])
            for i, e in enumerate(envs):
                o, r, *_ = e.step(acts[k, i])
                np.testing.assert_array_equal(obs[i], o)
                assert rew[i] == pytest.approx(r, rel=1e-6)
        for _ in range(3):  # across the autoreset: the map keeps answering the latest obs
            obs, rew, *_ = venv.step(np.zeros((n, 1), np.float32))
            assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))


def test_wrapped_env_passes_gymnasium_checker_and_validates():
    for wrapper in (ForceMapAction, DampingMapAction):
        env = wrapper(gym.make("MRQuarterCar-v0", **SHORT), cap=1500.0)
        with warnings.catch_warnings():
            # the checker advises checking the unwrapped env and flags the unbounded
            # observation space; the wrapped env is the point here, and the bounds are the env's
            warnings.simplefilter("ignore", UserWarning)
            check_env(env, skip_render_check=True)
        again = gym.make(env.spec)  # the spec rebuilds the wrapped env, arguments included
        assert isinstance(again, wrapper) and again.force_map == env.force_map
    with pytest.raises(gym.error.ResetNeeded):
        DampingMapAction(gym.make("MRQuarterCar-v0", **SHORT)).step(np.zeros(1))
    with pytest.raises(TypeError, match="cap"):
        ForceMapAction(gym.make("MRQuarterCar-v0"), cap="3000")
    with pytest.raises(ValueError, match="exponent"):
        DampingMapVectorAction(gym.make_vec("MRQuarterCar-v0", num_envs=2), exponent=-1.0)


def test_sb3_glue_steps_through_the_package_wrapper():
    venv = MRQuarterCarSB3VecEnv(2, SHORT, YieldForceMap(2000.0, 1.0, "damping"), seed=0)
    assert all(type(m).__name__ == "YieldForceVectorAction" for m in venv._mapped)
    assert all(m.force_map == venv.force_map for m in venv._mapped)
