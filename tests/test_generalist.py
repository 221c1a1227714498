"""Scale-free observations, domain randomisation over cars and dampers, and the shipped
policies by name.

The homogeneity test is the physics behind the generalist: the car is linear plus a
Coulomb-type damper, so a policy that reads the scale-free observation and acts through the
damping map gives exactly ``alpha`` times the response on an ``alpha``-times rougher road.
ISO 8608 classes B and D differ by a factor 16 in ``G0`` (4 in amplitude); for one seed the
same normals draw both roads, so every RMS must scale by exactly 4 from B to D.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from agents.controllers.baselines import Skyhook
from agents.evaluation.episodes import evaluate
from agents.training.config import load_run_config, resolve_config
from agents.training.policy import LearnedPolicy, Randomization, network_input
from agents.training.runs import PRETRAINED_DIR, SHIPPED, load_pretrained
from agents.training.sb3 import MRQuarterCarSB3VecEnv, make_sb3_vec_env
from mr_suspension_env.sensors import Sensors
from mr_suspension_env.wrappers import (
    DampingMapAction,
    DampingMapVectorAction,
    ScaleFreeObservation,
    ScaleFreeVectorObservation,
    YieldForceMap,
    observation_scales,
    scale_free,
)

SHORT = {"episode_seconds": 0.1}
RMS_KEYS = ("rms_body_acc", "rms_tire_load", "rms_susp_defl", "rms_wheel_acc")


def test_scale_free_divides_out_the_size_and_keeps_zero():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(6, 13)) * observation_scales(13)
    z = scale_free(obs, observation_scales(13))
    np.testing.assert_allclose(np.sqrt(np.mean(z[:, :9] ** 2, axis=1)), 1.0, rtol=1e-6)
    for alpha in (1e-6, 0.25, 7.0, 3e4):
        np.testing.assert_allclose(scale_free(alpha * obs, observation_scales(13)), z, rtol=1e-5)
    # the sign is kept: the map is odd, not a magnitude
    np.testing.assert_allclose(scale_free(-obs, observation_scales(13)), -z, rtol=1e-6)
    assert np.array_equal(scale_free(np.zeros((2, 9)), observation_scales()), np.zeros((2, 9)))


def test_scale_free_wrappers_keep_the_raw_velocity_for_the_damping_map():
    env = ScaleFreeObservation(DampingMapAction(gym.make("MRQuarterCar-v0", **SHORT)))
    raw = DampingMapAction(gym.make("MRQuarterCar-v0", **SHORT))
    venv = ScaleFreeVectorObservation(
        DampingMapVectorAction(gym.make_vec("MRQuarterCar-v0", num_envs=2, **SHORT))
    )
    z, _ = env.reset(seed=5)
    o, _ = raw.reset(seed=5)
    zv, _ = venv.reset(seed=5)
    np.testing.assert_allclose(zv[0], z)
    for a in (0.3, -0.5, 1.0):
        z, *_ = env.step(np.array([a], np.float32))
        o, *_ = raw.step(np.array([a], np.float32))  # same forces: the map read raw obs
        np.testing.assert_allclose(z, scale_free(o, observation_scales()), rtol=1e-6)
        zv, *_ = venv.step(np.full((2, 1), a, np.float32))
        np.testing.assert_allclose(zv[0], z, rtol=1e-6)
    assert env.observation_space.shape == (9,)


def _untrained(observation: str) -> LearnedPolicy:
    """An untrained (random-weight) PPO: homogeneity must hold for any network, not only for
    a trained one."""
    torch.set_num_threads(1)
    venv = make_sb3_vec_env(2, seed=0, env_kwargs=SHORT, observation=observation)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, seed=1, device="cpu")
    return LearnedPolicy.from_vec_normalize(model, None, YieldForceMap(), observation)


@pytest.fixture(scope="module")
def scale_free_policy():
    return _untrained("scale_free")


@pytest.mark.parametrize("observation", ["scale_free", "running_rms", "skyhook"])
def test_a_scale_free_damping_policy_scales_exactly_with_the_road(observation):
    """Class B -> D (x4 amplitude) and 10 -> 40 m/s (x2: the road's noise gain is
    sqrt(G0 V), its corner frequency f0 does not depend on V)."""
    policy = Skyhook() if observation == "skyhook" else _untrained(observation)
    b = evaluate(policy, n_roads=3, seed=2000, road_class="B", episode_seconds=2.0)
    d = evaluate(policy, n_roads=3, seed=2000, road_class="D", episode_seconds=2.0)
    for k in RMS_KEYS:
        assert d[k] == pytest.approx(4.0 * b[k], rel=1e-6), k
    assert d["mean_return"] == pytest.approx(16.0 * b["mean_return"], rel=1e-6)
    slow = evaluate(policy, n_roads=3, seed=2000, speed=10.0, episode_seconds=2.0)
    fast = evaluate(policy, n_roads=3, seed=2000, speed=40.0, episode_seconds=2.0)
    for k in RMS_KEYS:
        assert fast[k] == pytest.approx(2.0 * slow[k], rel=1e-6), k


def test_the_homogeneity_check_can_fail(scale_free_policy):
    """The check above is not automatic: the same network setting a force instead of a
    damping coefficient (forces that do not grow with the road) breaks it."""
    force = LearnedPolicy(
        scale_free_policy.model,
        None,
        None,
        YieldForceMap(3000.0, 2.0, "force"),
        observation="scale_free",
    )
    b = evaluate(force, n_roads=3, seed=2000, road_class="B", episode_seconds=2.0)
    d = evaluate(force, n_roads=3, seed=2000, road_class="D", episode_seconds=2.0)
    assert abs(d["rms_body_acc"] / b["rms_body_acc"] - 4.0) > 0.1


def test_randomization_draws_dampers_and_lags():
    r = Randomization(lag=(0.005, 0.02), bouc_wen=0.5)
    rng = np.random.default_rng(0)
    draws = [r.sample(rng) for _ in range(400)]
    bw = [kw.get("damper") == "bouc_wen" for _, _, kw in draws]
    assert 0.4 < np.mean(bw) < 0.6
    lags = [p.mr_time_constant for (p, _, kw), b in zip(draws, bw, strict=True) if not b]
    assert min(lags) >= 0.005 and max(lags) <= 0.02 and np.std(lags) > 0.003
    assert all(p.mr_time_constant == 0 for (p, _, _), b in zip(draws, bw, strict=True) if b)
    venv = MRQuarterCarSB3VecEnv(4, SHORT, seed=1, randomize=r, observation="scale_free")
    venv.reset()
    for _ in range(21):  # past the first episode end: groups are rebuilt with their damper
        venv.step(np.zeros((4, 1), np.float32))
    dampers = {g.config.damper for g in venv.groups}
    assert dampers <= {"bingham", "bouc_wen"}
    with pytest.raises(ValueError, match="bouc_wen"):
        Randomization(bouc_wen=1.5)
    with pytest.raises(ValueError, match="lag"):
        Randomization(lag=(0.02, 0.01))


def test_hyperparameter_file_sets_observation_and_randomization():
    cfg = resolve_config("ppo", conf="hyperparams/ppo_generalist.yml")
    assert cfg["observation"] == "running_rms" and cfg["force_map"]["mode"] == "damping"
    assert Randomization.from_config(cfg["randomize"]).mass == (0.8, 1.5)
    with pytest.raises(ValueError, match="observation must be one of"):
        resolve_config("ppo", overrides={"observation": "bogus"})
    assert cfg["pretrain"] == {}
    assert resolve_config("ppo")["observation"] == "raw"
    preview = resolve_config("ppo", conf="hyperparams/ppo_preview.yml")
    assert preview["env_kwargs"]["preview_distance"] == 4.0 and preview["pretrain"] == {}
    assert preview["observation"] == "running_rms"


def test_the_shipped_generalist_was_trained_with_its_recipe_file():
    """The shipped run's resolved configuration is the recipe's, but for the seed and the
    checkpoint's step count: nothing else was changed by hand, and nothing was cloned."""
    recipe = resolve_config("ppo", conf="hyperparams/ppo_generalist.yml")
    shipped = load_run_config(PRETRAINED_DIR / "generalist")
    differ = {k for k in recipe.keys() | shipped.keys() if recipe.get(k) != shipped.get(k)}
    assert differ == {"seed", "n_timesteps"}
    assert shipped["pretrain"] == {} and shipped["n_timesteps"] > 0


def test_shipped_policies_by_name():
    assert all((PRETRAINED_DIR / n / "model.zip").exists() for n in SHIPPED)
    with pytest.raises(ValueError, match="name must be one of"):
        load_pretrained("nonsense")
    for name in SHIPPED:
        if (PRETRAINED_DIR / name / "model.zip").exists():
            pol = load_pretrained(name)
            if name == "preview":
                assert pol.env_kwargs["preview_distance"] > 0
            elif name == "sensors":  # behind its Kalman filter, on the default sensors
                assert pol.env_kwargs["observation"] == "sensors"
                assert pol.env_kwargs["sensors"] == Sensors().as_dict()
            else:
                assert pol.env_kwargs == {}


def _check_memory_glue(kw, fm):
    """running_rms: the glue's observations are network_input of the raw ones with the
    episode's running mean square, restarted at each episode."""
    from agents.training.policy import rms_update

    mine = MRQuarterCarSB3VecEnv(2, kw, fm, seed=5, observation="running_rms")
    raw = MRQuarterCarSB3VecEnv(2, kw, fm, seed=5)
    z, o = mine.reset(), raw.reset()
    memory = rms_update(o, None)
    np.testing.assert_allclose(z, network_input(o, "running_rms", memory), rtol=1e-6)
    ms = [np.mean((o[:, :9] / observation_scales()) ** 2, axis=1)]
    for _ in range(8):
        a = np.full((2, 1), 0.2, np.float32)
        z, _, done, _ = mine.step(a)
        o, *_ = raw.step(a)
        ms = [] if done.any() else ms
        memory = rms_update(o, None if done.any() else memory)
        ms.append(np.mean((o[:, :9] / observation_scales()) ** 2, axis=1))
        # within the first RMS_WINDOW periods the memory is the plain mean over the episode
        np.testing.assert_allclose(memory[:, 0], np.mean(ms, axis=0), rtol=1e-12)
        np.testing.assert_allclose(z, network_input(o, "running_rms", memory), rtol=1e-6)


def test_the_previous_command_is_the_force_commanded_one_period_earlier():
    fm = YieldForceMap()
    kw = {"episode_seconds": 0.03}  # 6 steps: an autoreset inside the loop
    _check_memory_glue(kw, fm)
    mine = MRQuarterCarSB3VecEnv(3, kw, fm, seed=4, observation="scale_free_command")
    raw = MRQuarterCarSB3VecEnv(3, kw, fm, seed=4)
    z, o = mine.reset(), raw.reset()
    assert z.shape == (3, 10) and mine.observation_space.shape == (10,)
    np.testing.assert_allclose(z, network_input(o, "scale_free_command", np.zeros(3)))
    rng = np.random.default_rng(0)
    for _ in range(9):
        a = rng.uniform(-1, 1, (3, 1)).astype(np.float32)
        force = fm.to_force(a, o)
        z, _, done, info = mine.step(a)
        o, _, done_raw, info_raw = raw.step(a)
        assert np.array_equal(done, done_raw)
        previous = np.where(done, 0.0, force)  # a new episode starts with no command
        np.testing.assert_allclose(z, network_input(o, "scale_free_command", previous), rtol=1e-6)
        for i in np.flatnonzero(done):  # the final observation keeps the last command
            final = info_raw[i]["terminal_observation"][None]
            expected = network_input(final, "scale_free_command", force[i : i + 1])[0]
            np.testing.assert_allclose(info[i]["terminal_observation"], expected, rtol=1e-6)
    assert mine.groups[0].config.n_steps == 6


def test_scalar_and_vector_command_wrappers_agree_with_the_sb3_glue():
    env = ScaleFreeObservation(DampingMapAction(gym.make("MRQuarterCar-v0", **SHORT)), True)
    venv = ScaleFreeVectorObservation(
        DampingMapVectorAction(gym.make_vec("MRQuarterCar-v0", num_envs=1, **SHORT)), True
    )
    glue = MRQuarterCarSB3VecEnv(
        1, SHORT, YieldForceMap(), seed=8, observation="scale_free_command"
    )
    z, _ = env.reset(seed=8)
    np.testing.assert_allclose(venv.reset(seed=8)[0][0], z)
    np.testing.assert_allclose(glue.reset()[0], z)
    assert z[-1] == 0.0
    for a in (0.4, 0.9, -0.2):
        act = np.array([[a]], np.float32)
        z, *_ = env.step(act[0])
        np.testing.assert_allclose(venv.step(act)[0][0], z, rtol=1e-6)
        np.testing.assert_allclose(glue.step(act)[0][0], z, rtol=1e-6)
    with pytest.raises(TypeError, match="action map"):
        ScaleFreeObservation(gym.make("MRQuarterCar-v0"), command=True)


def test_a_command_reading_policy_carries_its_command_as_state():
    torch.set_num_threads(1)
    venv = make_sb3_vec_env(2, seed=0, env_kwargs=SHORT, observation="scale_free_command")
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, seed=1, device="cpu")
    pol = LearnedPolicy.from_vec_normalize(model, None, YieldForceMap(), "scale_free_command")
    obs = np.random.default_rng(1).normal(size=(2, 9)) * observation_scales()
    f0, s0 = pol.predict(obs, state=None, episode_start=np.ones(2, bool))
    np.testing.assert_allclose(s0, f0[:, 0], rtol=1e-6)
    f1, s1 = pol.predict(obs, state=s0, episode_start=np.zeros(2, bool))
    f1b, _ = pol.predict(obs, state=s0, episode_start=np.array([True, False]))
    np.testing.assert_allclose(f1b[0], f0[0])  # a new episode forgets the old command
    np.testing.assert_allclose(f1b[1], f1[1])
    # homogeneous in (observation, previous command) jointly
    f2, _ = pol.predict(3.0 * obs, state=3.0 * s0, episode_start=np.zeros(2, bool))
    np.testing.assert_allclose(f2, 3.0 * f1, rtol=1e-5)


def test_the_skyhook_map_at_zero_is_the_papers_skyhook_and_scales_its_gain():
    from agents.controllers.baselines import Skyhook
    from mr_suspension_env.wrappers import SkyhookMapAction

    fm = YieldForceMap(2000.0, 2.0, "skyhook")
    obs = np.random.default_rng(3).normal(size=(64, 9)) * observation_scales()
    np.testing.assert_array_equal(fm.to_force(np.zeros(64), obs), Skyhook().yield_force(obs))
    np.testing.assert_allclose(fm.to_force(np.ones(64), obs), 4.0 * Skyhook().yield_force(obs))
    a = np.random.default_rng(4).uniform(-1, 1, 64)
    f = fm.to_force(a, obs)
    np.testing.assert_allclose(fm.to_force(fm.to_action(f, obs), obs), f, rtol=1e-12)
    # the same episode through the scalar wrapper at a = 0 and through Skyhook()
    env = SkyhookMapAction(gym.make("MRQuarterCar-v0", **SHORT))
    ref = gym.make("MRQuarterCar-v0", **SHORT)
    o, _ = env.reset(seed=2)
    r, _ = ref.reset(seed=2)
    for _ in range(20):
        o, *_ = env.step(np.zeros(1, np.float32))
        # float64 force, as the wrapper passes it (predict() rounds to float32)
        r, *_ = ref.step(Skyhook().yield_force(r[None].astype(np.float64)))
        np.testing.assert_array_equal(o, r)


def test_running_rms_command_glue_and_learned_policy_read_the_same_input():
    """The training glue's input and LearnedPolicy's (which evaluation and export use) agree
    step by step through autoresets, so the policy acts in evaluation as it was trained."""
    torch.set_num_threads(1)
    fm = YieldForceMap(cap=4000.0, mode="damping")
    kw = {"episode_seconds": 0.03}  # 6 steps: autoresets inside the loop
    mine = MRQuarterCarSB3VecEnv(3, kw, fm, seed=4, observation="running_rms_command")
    raw = MRQuarterCarSB3VecEnv(3, kw, fm, seed=4)
    # a model of its own env: seeding a model reseeds its env's next reset
    other = MRQuarterCarSB3VecEnv(3, kw, fm, observation="running_rms_command")
    model = PPO("MlpPolicy", other, n_steps=16, batch_size=48, seed=1, device="cpu")
    pol = LearnedPolicy.from_vec_normalize(model, None, fm, "running_rms_command")
    z, o = mine.reset(), raw.reset()
    assert z.shape == (3, 10) and z[0, -1] == 0.0
    state, start, ends = None, np.ones(3, bool), 0
    for _ in range(14):
        a, _ = model.predict(z, deterministic=True)
        force, state = pol.predict(o, state=state, episode_start=start)
        np.testing.assert_allclose(force[:, 0], fm.to_force(a, o), rtol=1e-5)
        np.testing.assert_allclose(state[:, 2], force[:, 0], rtol=1e-6)
        z, _, start, _ = mine.step(a)
        o, *_ = raw.step(a)
        ends += start.sum()
    assert ends == 6  # the loop crossed two episode ends of each car


def test_running_rms_command_input_is_homogeneous_of_degree_zero():
    rng = np.random.default_rng(3)
    o = rng.normal(size=(4, 9)) * observation_scales()
    memory = np.column_stack([rng.uniform(0.5, 2, 4), np.full(4, 7.0), rng.uniform(0, 900, 4)])
    alpha = 3.7
    scaled = memory * [alpha**2, 1.0, alpha]
    z = network_input(o, "running_rms_command", memory)
    again = network_input(alpha * o, "running_rms_command", scaled)
    np.testing.assert_allclose(again, z, rtol=1e-5)
    force_scale = observation_scales()[-1]  # the MR force's
    expected = memory[:, 2] / force_scale / np.sqrt(memory[:, 0])
    np.testing.assert_allclose(z[:, -1], expected, rtol=1e-6)


def test_the_clipped_map_of_a_linear_policy_is_clipped_lqr_and_round_trips():
    """u = cap a: with a = -K z / cap the map gives exactly ClippedLQR's yield force (the
    clipped-optimal rule, paper eq. 17), a = 0 is passive, and to_action inverts it."""
    from agents.controllers.baselines import ClippedLQR

    lqr = ClippedLQR()
    obs = np.random.default_rng(5).normal(size=(256, 9)) * observation_scales()
    fm = YieldForceMap(5000.0, 1.0, "clipped")
    a = lqr.desired_force(obs) / fm.cap
    assert np.all(np.abs(a) <= 1)  # the cap reaches every force of these states
    np.testing.assert_allclose(fm.to_force(a, obs), lqr.yield_force(obs), rtol=1e-12, atol=1e-9)
    assert np.all(fm.to_force(np.zeros(256), obs) == 0)
    f = fm.to_force(np.random.default_rng(6).uniform(-1, 1, 256), obs)
    assert np.mean(f > 0) == pytest.approx(0.5, abs=0.1)  # half the asks have the wrong sign
    np.testing.assert_allclose(fm.to_force(fm.to_action(f, obs), obs), f, rtol=1e-12)
    with pytest.raises(ValueError, match="mode"):
        YieldForceMap(1.0, 1.0, "clip")
