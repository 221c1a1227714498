"""Road preview (a look-ahead sensor): the observation's extra entries are the road the tire
meets later, from the same road the car drives, in the scalar and the vector env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mr_suspension_env  # noqa: F401
from mr_suspension_env.env import OBSERVATION_NAMES

# 2 m ahead in 2 points at 20 m/s: 1 m and 2 m are 10 and 20 control periods of 5 ms
PREVIEW = dict(preview_distance=2.0, preview_points=2, episode_seconds=1.5)


def _rollout(env, seed, n, options=None):
    obs, info = env.reset(seed=seed, options=options)
    observations, roads = [obs], [info["road"]]
    for _ in range(n):
        obs, *_, info = env.step(np.array([400.0]))
        observations.append(obs)
        roads.append(info["road"])
    return np.array(observations), np.array(roads)


def test_preview_is_the_road_the_tire_meets_later():
    env = gym.make("MRQuarterCar-v0", **PREVIEW)
    assert env.observation_space.shape == (len(OBSERVATION_NAMES) + 2,)
    assert env.unwrapped.observation_names[-2:] == ("road_ahead_1", "road_ahead_2")
    obs, road = _rollout(env, 5, 299)
    t = np.arange(len(road) - 20)
    for p, periods in ((0, 10), (1, 20)):
        ahead = road[t + periods] - road[t]  # relative to the road under the tire
        np.testing.assert_allclose(obs[t, 9 + p], ahead, rtol=1e-6, atol=1e-8)
    assert np.abs(obs[:, 9:]).max() > 1e-3  # a real road, not zeros


def test_preview_of_a_replayed_profile_and_between_samples():
    """A ramp y = 0.01 x: a point d ahead reads 0.01 d exactly, whatever the sample grid."""
    env = gym.make("MRQuarterCar-v0", preview_distance=1.0, preview_points=3, episode_seconds=0.5)
    x = np.arange(0.0, 15.0, 0.05)
    obs, _ = _rollout(env, 0, 50, {"road_profile": 0.01 * x, "road_spacing": 0.05})
    np.testing.assert_allclose(obs[:, 9:], np.tile([0.01 / 3, 0.02 / 3, 0.01], (51, 1)), rtol=1e-5)


def test_vector_cars_preview_like_the_scalar_env():
    venv = gym.make_vec("MRQuarterCar-v0", num_envs=3, **PREVIEW)
    env = gym.make("MRQuarterCar-v0", **PREVIEW)
    obs_v, _ = venv.reset(seed=40)
    obs_s, _ = env.reset(seed=41)
    np.testing.assert_array_equal(obs_v[1], obs_s)
    for _ in range(30):
        obs_v, *_ = venv.step(np.full((3, 1), 400.0))
        obs_s, *_ = env.step(np.array([400.0]))
        np.testing.assert_array_equal(obs_v[1], obs_s)


def test_without_preview_the_observation_is_unchanged():
    env = gym.make("MRQuarterCar-v0")
    assert env.observation_space.shape == (len(OBSERVATION_NAMES),)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(preview_distance=-1.0), "preview_distance"),
        (dict(preview_distance=1e3), "preview_distance"),
        (dict(preview_distance=1.0, preview_points=0), "preview_points"),
        (dict(preview_distance=1.0, preview_points=2.5), "preview_points"),
    ],
)
def test_bad_preview_settings_are_refused_by_name(kwargs, name):
    with pytest.raises((ValueError, TypeError), match=name):
        gym.make("MRQuarterCar-v0", **kwargs)


def test_a_reset_slower_than_the_preview_ring_allows_is_refused():
    env = gym.make("MRQuarterCar-v0", preview_distance=2.0)
    with pytest.raises(ValueError, match="speed"):
        env.reset(seed=0, options={"speed": 2.0})
