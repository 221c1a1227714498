"""The SB3 adapter: VecEnv contract, autoreset bookkeeping, force maps, normalisation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from agents.sb3 import (
    LearnedPolicy,
    MRQuarterCarSB3VecEnv,
    Randomization,
    YieldForceMap,
    make_sb3_vec_env,
)
from mr_suspension_env.env import OBSERVATION_NAMES, MRQuarterCarEnv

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
