"""The native vector env against the scalar env: car ``i`` reset with seed ``s`` is the scalar
env reset with seed ``s + i``, step for step, through both of Gymnasium's autoreset modes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import mr_suspension_env  # noqa: F401  (registers the env)
from mr_suspension_env import QuarterCarParams
from mr_suspension_env.env import INFO_KEYS, MRQuarterCarEnv, MRQuarterCarVectorEnv

SHORT = dict(episode_seconds=0.5)  # 100 control periods of 5 ms
COMPONENTS = ("comfort", "road_holding", "travel")
FY_MAX = QuarterCarParams().max_yield_force
MODES = ("NextStep", "SameStep")


class ScalarMirror:
    """``n`` scalar envs driven the way the vector env's autoreset mode drives its cars.

    ``reset_info``: what a NextStep reset step reports in ``info`` for the car it resets: the
    native vector env's zero reward components (``"zero"``) or the scalar env's own reset info
    as it is (``"scalar"``, what Gymnasium's ``AsyncVectorEnv`` passes on)."""

    def __init__(self, n: int, mode: str, reset_info: str = "zero", **kwargs) -> None:
        self.envs = [MRQuarterCarEnv(**kwargs) for _ in range(n)]
        self.reset_info = reset_info
        self.mode = AutoresetMode(mode)
        self.pending = [False] * n
        self.obs = [None] * n

    def reset(self, seed=None, mask=None):
        infos = [None] * len(self.envs)
        for i, env in enumerate(self.envs):
            if mask is None or mask[i]:
                s = None if seed is None else seed + i
                self.obs[i], infos[i] = env.reset(seed=s)
                self.pending[i] = False
        return np.array(self.obs), infos

    def step(self, actions):
        n = len(self.envs)
        rewards, truncs = np.zeros(n), np.zeros(n, dtype=bool)
        final = [None] * n
        infos = [None] * n
        self.restarted = []
        for i, env in enumerate(self.envs):
            if self.pending[i]:  # NextStep: this step only resets car i
                self.restarted.append(i)
                self.obs[i], info = env.reset()
                if self.reset_info == "zero":
                    info = dict(info, reward_components=dict.fromkeys(COMPONENTS, 0.0))
                infos[i] = info
                self.pending[i] = False
                continue
            obs, rewards[i], term, truncs[i], infos[i] = env.step(actions[i])
            assert not term
            self.obs[i] = obs
            if truncs[i]:
                if self.mode == AutoresetMode.NEXT_STEP:
                    self.pending[i] = True
                else:
                    final[i] = obs
                    self.obs[i], _ = env.reset()
        return np.array(self.obs), rewards, truncs, final, infos


# At a reset instant the vector env computes the outputs of all reset cars in one matrix
# product, whose rounding differs from the scalar env's one-row product in the last bit
# (see test_reset_info_is_bit_identical_to_the_scalar_env); everywhere else: bit-identical.
RESET_RTOL = 1e-12


def _assert_info_matches(vinfo, sinfos, cars=None, reset_cars=()):
    cars = range(len(sinfos)) if cars is None else cars
    for i in cars:
        at_reset = i in reset_cars
        for key in INFO_KEYS:
            if at_reset:
                assert vinfo[key][i] == pytest.approx(sinfos[i][key], rel=RESET_RTOL), (i, key)
            else:
                assert vinfo[key][i] == sinfos[i][key], (i, key)
        for c in COMPONENTS:
            v, e = vinfo["reward_components"][c][i], sinfos[i]["reward_components"][c]
            if at_reset:
                assert v == pytest.approx(e, rel=1e-11), (i, c)
            else:
                assert v == e, (i, c)


def _actions(n_steps: int, n: int, seed: int = 0) -> np.ndarray:
    """Fixed, varied commands per car, N; some outside [0, Fy_max] (clipped)."""
    return np.random.default_rng(seed).uniform(-500.0, 1.05 * FY_MAX, size=(n_steps, n, 1))


def _compare_steps(venv, mirror, actions, mode, check_info_at_end=False):
    """Step both through ``actions``; assert exact agreement. Returns the number of
    episode ends seen."""
    ends = 0
    for a in actions:
        obs, rew, term, trunc, info = venv.step(a)
        e_obs, e_rew, e_trunc, e_final, e_infos = mirror.step(a)
        assert np.array_equal(obs, e_obs)
        assert np.array_equal(rew, e_rew)
        assert np.array_equal(trunc, e_trunc)
        assert not term.any()
        assert obs.shape == venv.observation_space.shape and obs.dtype == np.float32
        ended = [i for i, f in enumerate(e_final) if f is not None]
        if mode == "SameStep" and trunc.any():
            assert np.array_equal(info["_final_obs"], trunc)
            for i in ended:
                assert np.array_equal(info["final_obs"][i], e_final[i])
        else:
            assert not info.get("_final_obs", np.zeros(1, dtype=bool)).any()
        for i in mirror.restarted:  # NextStep's reset step: reward 0, no truncation
            assert rew[i] == 0.0 and not trunc[i]
        ends += len(ended) + int(mode == "NextStep") * int(trunc.sum())
        checked = [i for i in range(len(e_infos)) if check_info_at_end or i not in ended]
        _assert_info_matches(info, e_infos, checked, reset_cars=mirror.restarted)
    return ends


# -- construction ---------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 4])
def test_make_vec_uses_the_native_vector_env(n):
    venv = gym.make_vec("MRQuarterCar-v0", num_envs=n, **SHORT)
    assert isinstance(venv, MRQuarterCarVectorEnv)
    assert venv.num_envs == n
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    scalar = MRQuarterCarEnv()
    assert venv.single_observation_space == scalar.observation_space
    assert venv.single_action_space == scalar.action_space
    o, a = venv.observation_space, venv.action_space
    assert isinstance(o, gym.spaces.Box) and o.shape == (n, 9) and o.dtype == np.float32
    assert isinstance(a, gym.spaces.Box) and a.shape == (n, 1) and a.dtype == np.float32
    assert np.all(a.low == 0.0) and np.all(a.high == np.float32(FY_MAX))
    obs, info = venv.reset(seed=0)
    assert obs.shape == (n, 9) and obs.dtype == np.float32
    assert obs in o
    for key in INFO_KEYS:
        assert np.shape(info[key]) == (n,), key
    assert set(info["reward_components"]) == set(COMPONENTS)
    for c in COMPONENTS:
        assert np.shape(info["reward_components"][c]) == (n,)
    obs, rew, term, trunc, info = venv.step(venv.action_space.sample())
    assert rew.shape == term.shape == trunc.shape == (n,)
    for key in INFO_KEYS:
        assert np.shape(info[key]) == (n,), key
    for c in COMPONENTS:
        assert np.shape(info["reward_components"][c]) == (n,)
    venv.close()


@pytest.mark.parametrize(
    ("mode", "expected"),
    [
        ("SameStep", AutoresetMode.SAME_STEP),
        ("NextStep", AutoresetMode.NEXT_STEP),
        (AutoresetMode.SAME_STEP, AutoresetMode.SAME_STEP),
    ],
)
def test_make_vec_autoreset_mode(mode, expected):
    venv = gym.make_vec("MRQuarterCar-v0", num_envs=2, autoreset_mode=mode, **SHORT)
    assert venv.metadata["autoreset_mode"] == expected


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(num_envs=0), "num_envs"),
        (dict(num_envs=2.5), "num_envs"),
        (dict(num_envs=2, autoreset_mode="Disabled"), "autoreset_mode"),
        (dict(num_envs=2, speed=-1.0), "speed"),
        (dict(num_envs=2, observation_noise=-1.0), "observation_noise"),
        (dict(num_envs=2, road_class="Q"), "road_class"),
    ],
)
def test_bad_construction_is_rejected_by_name(kwargs, name):
    with pytest.raises((ValueError, TypeError), match=name):
        MRQuarterCarVectorEnv(**kwargs)


# -- car i == scalar env with seed s + i ------------------------------------------------------
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_each_car_is_the_scalar_env_with_seed_s_plus_i(mode, noise):
    """Over a full episode and 30 steps into the next (noise drawn from each car's own
    generator, so noisy observations match too)."""
    n, seed = 3, 40
    kw = dict(observation_noise=noise, **SHORT)
    venv = MRQuarterCarVectorEnv(num_envs=n, autoreset_mode=mode, **kw)
    mirror = ScalarMirror(n, mode, **kw)
    obs, info = venv.reset(seed=seed)
    e_obs, e_infos = mirror.reset(seed=seed)
    assert np.array_equal(obs, e_obs)
    _assert_info_matches(info, e_infos, reset_cars=range(n))
    extra = 1 if mode == "NextStep" else 0  # NextStep spends one step on the reset
    actions = _actions(130 + extra, n)
    ends = _compare_steps(venv, mirror, actions, mode)
    assert ends == n  # every car went through exactly one episode end


# -- processes: Gymnasium's AsyncVectorEnv -----------------------------------------------------
def test_async_make_vec_steps_scalar_envs_in_processes_bit_for_bit():
    """``vectorization_mode="async"`` ignores the native vector entry point: Gymnasium's
    ``AsyncVectorEnv`` steps one scalar env per worker process, each the scalar env with seed
    ``s + i`` bit for bit, through an episode end and its NextStep autoreset."""
    n, seed = 2, 50
    venv = gym.make_vec("MRQuarterCar-v0", num_envs=n, vectorization_mode="async", **SHORT)
    try:
        assert isinstance(venv, gym.vector.AsyncVectorEnv)
        assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        mirror = ScalarMirror(n, "NextStep", reset_info="scalar", **SHORT)
        obs, info = venv.reset(seed=seed)
        e_obs, e_infos = mirror.reset(seed=seed)
        assert np.array_equal(obs, e_obs)
        _assert_info_matches(info, e_infos)
        assert _compare_steps(venv, mirror, _actions(130, n, seed=5), "NextStep") == n
    finally:
        venv.close()


def test_same_step_end_returns_the_new_episode_and_the_final_obs():
    n, seed = 2, 3
    venv = MRQuarterCarVectorEnv(num_envs=n, autoreset_mode="SameStep", **SHORT)
    venv.reset(seed=seed)
    scalars = [MRQuarterCarEnv(**SHORT) for _ in range(n)]
    for i, env in enumerate(scalars):
        env.reset(seed=seed + i)
    a = np.full((n, 1), 1000.0)
    for _ in range(99):
        *_, trunc, info = venv.step(a)
        assert not trunc.any() and "final_obs" not in info
        for i, env in enumerate(scalars):
            env.step(a[i])
    obs, rew, term, trunc, info = venv.step(a)
    assert trunc.all() and not term.any()
    assert info["final_obs"].shape == (n, 9)
    assert info["_final_obs"].dtype == bool and info["_final_obs"].all()
    for i, env in enumerate(scalars):
        last, r, _, t, _ = env.step(a[i])
        assert t
        assert np.array_equal(info["final_obs"][i], last)
        assert rew[i] == r
        first, _ = env.reset()
        assert np.array_equal(obs[i], first)


def test_next_step_end_then_reset_step_with_reward_zero():
    n, seed = 2, 5
    venv = MRQuarterCarVectorEnv(num_envs=n, **SHORT)  # NextStep by default
    venv.reset(seed=seed)
    scalars = [MRQuarterCarEnv(**SHORT) for _ in range(n)]
    for i, env in enumerate(scalars):
        env.reset(seed=seed + i)
    a = np.full((n, 1), 1000.0)
    for k in range(100):
        obs, rew, _, trunc, info = venv.step(a)
        assert trunc.all() == (k == 99) and "final_obs" not in info
        for i, env in enumerate(scalars):
            last, r, _, t, _ = env.step(a[i])
            assert t == (k == 99) and np.array_equal(obs[i], last) and rew[i] == r
    obs, rew, term, trunc, info = venv.step(np.full((n, 1), 7000.0))  # action ignored
    assert np.all(rew == 0.0) and not trunc.any() and not term.any()
    for c in COMPONENTS:
        assert np.all(info["reward_components"][c] == 0.0)
    for i, env in enumerate(scalars):
        first, sinfo = env.reset()
        assert np.array_equal(obs[i], first)
        assert info["body_acc"][i] == pytest.approx(sinfo["body_acc"], rel=RESET_RTOL)
        assert info["commanded_yield_force"][i] == 0.0


def test_seed_list_seeds_each_car():
    venv = MRQuarterCarVectorEnv(num_envs=2, **SHORT)
    obs, _ = venv.reset(seed=[11, 4])
    assert np.array_equal(obs[0], MRQuarterCarEnv(**SHORT).reset(seed=11)[0])
    assert np.array_equal(obs[1], MRQuarterCarEnv(**SHORT).reset(seed=4)[0])
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2, 3])


# -- partial resets -------------------------------------------------------------------------
def test_reset_mask_resets_only_the_masked_cars():
    n, seed = 4, 60
    venv = MRQuarterCarVectorEnv(num_envs=n, **SHORT)
    mirror = ScalarMirror(n, "NextStep", **SHORT)
    venv.reset(seed=seed)
    mirror.reset(seed=seed)
    actions = _actions(40, n, seed=1)
    _compare_steps(venv, mirror, actions[:20], "NextStep")
    before = mirror.obs.copy()
    mask = np.array([True, False, True, False])
    obs, info = venv.reset(options={"reset_mask": mask})
    e_obs, e_infos = mirror.reset(mask=mask)
    assert np.array_equal(obs, e_obs)
    assert np.array_equal(obs[~mask], np.array(before)[~mask])  # untouched
    assert not np.array_equal(obs[mask], np.array(before)[mask])
    for key in INFO_KEYS:
        assert np.shape(info[key]) == (n,), key
    for c in COMPONENTS:
        assert np.shape(info["reward_components"][c]) == (n,)
    _assert_info_matches(info, e_infos, cars=np.flatnonzero(mask), reset_cars=np.flatnonzero(mask))
    # 20 more steps: nobody reaches the end yet, everyone still matches
    _compare_steps(venv, mirror, actions[20:], "NextStep")
    # an all-False mask changes nothing
    obs_now = np.array(mirror.obs)
    obs, _ = venv.reset(options={"reset_mask": np.zeros(n, dtype=bool)})
    assert np.array_equal(obs, obs_now)


def test_reset_mask_with_road_options_applies_to_the_masked_cars_only():
    n = 3
    venv = MRQuarterCarVectorEnv(num_envs=n, **SHORT)
    obs0, _ = venv.reset(seed=1)
    mask = np.array([False, True, False])
    obs, info = venv.reset(
        options={"reset_mask": mask, "road_profile": np.zeros(200), "road_spacing": 0.1}
    )
    assert np.all(obs[1] == 0.0) and info["road"][1] == 0.0
    assert np.array_equal(obs[[0, 2]], obs0[[0, 2]])
    for _ in range(20):
        obs, rew, *_ = venv.step(np.full((n, 1), 500.0))
        assert np.all(obs[1] == 0.0) and rew[1] == 0.0
        assert np.any(obs[[0, 2]] != 0.0)


@pytest.mark.parametrize(
    "mode",
    [
        "NextStep",
        "SameStep",
    ],
)
def test_desynchronised_episodes_still_match_the_scalar_env(mode):
    """After a partial reset the cars end their episodes at different steps; each must still
    follow its scalar twin, through its own episode end and autoreset."""
    n, seed = 3, 70
    venv = MRQuarterCarVectorEnv(num_envs=n, autoreset_mode=mode, **SHORT)
    mirror = ScalarMirror(n, mode, **SHORT)
    venv.reset(seed=seed)
    mirror.reset(seed=seed)
    actions = _actions(230, n, seed=2)
    _compare_steps(venv, mirror, actions[:10], mode)
    mask = np.array([False, True, False])  # car 1 restarts 10 steps after cars 0 and 2
    obs, _ = venv.reset(options={"reset_mask": mask})
    e_obs, _ = mirror.reset(mask=mask)
    assert np.array_equal(obs, e_obs)
    ends = _compare_steps(venv, mirror, actions[10:], mode)
    assert ends >= 2 * n - 1


def test_partial_reset_leaves_the_other_cars_noise_stream_alone():
    n, seed, kw = 2, 80, dict(observation_noise=0.05, **SHORT)
    venv = MRQuarterCarVectorEnv(num_envs=n, **kw)
    venv.reset(seed=seed)
    twin = MRQuarterCarEnv(**kw)  # car 1, never reset by the mask below
    twin.reset(seed=seed + 1)
    a = np.full((n, 1), 800.0)
    for _ in range(10):
        obs, *_ = venv.step(a)
        assert np.array_equal(obs[1], twin.step(a[1])[0])
    before = obs[1].copy()
    obs, _ = venv.reset(options={"reset_mask": np.array([True, False])})
    assert np.array_equal(obs[1], before)  # its last (noisy) observation, untouched
    for _ in range(10):
        obs, *_ = venv.step(a)
        assert np.array_equal(obs[1], twin.step(a[1])[0])


# -- info is a snapshot of its step -------------------------------------------------------
def test_info_arrays_are_not_overwritten_by_the_next_step():
    """Each step's info is a snapshot: its arrays do not alias the simulator's buffers."""
    venv = MRQuarterCarVectorEnv(num_envs=2, **SHORT)
    venv.reset(seed=0)
    *_, info = venv.step(np.full((2, 1), 300.0))
    snapshot = {k: np.array(info[k], copy=True) for k in INFO_KEYS}
    venv.step(np.full((2, 1), 9000.0))
    for k in INFO_KEYS:
        assert np.array_equal(info[k], snapshot[k]), k


def test_same_step_ending_info_is_that_of_the_last_step():
    """Documented: in SameStep the ending step's info values are those of the last step, not
    of the new episode's start (which only the observation reports)."""
    n, seed = 2, 40
    venv = MRQuarterCarVectorEnv(num_envs=n, autoreset_mode="SameStep", **SHORT)
    mirror = ScalarMirror(n, "SameStep", **SHORT)
    venv.reset(seed=seed)
    mirror.reset(seed=seed)
    _compare_steps(venv, mirror, _actions(101, n), "SameStep", check_info_at_end=True)


def test_reset_info_is_bit_identical_to_the_scalar_env():
    n, seed = 8, 0  # ~60 % of cars differ in the last bit today: all 8 agreeing is chance 1e-3
    venv = MRQuarterCarVectorEnv(num_envs=n, **SHORT)
    _, info = venv.reset(seed=seed)
    scalar = MRQuarterCarEnv(**SHORT)
    for i in range(n):
        _, sinfo = scalar.reset(seed=seed + i)
        for key in INFO_KEYS:
            assert info[key][i] == sinfo[key], (i, key)


# -- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_are_rejected(bad):
    venv = MRQuarterCarVectorEnv(num_envs=3, **SHORT)
    venv.reset(seed=0)
    a = np.full((3, 1), 100.0)
    a[1, 0] = bad
    with pytest.raises(ValueError, match="finite"):
        venv.step(a)


@pytest.mark.parametrize("shape", [(2, 1), (4, 1), (1,), (3, 2), (0,)])
def test_wrong_action_shapes_are_rejected(shape):
    venv = MRQuarterCarVectorEnv(num_envs=3, **SHORT)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        venv.step(np.full(shape, 100.0))


def test_clipping_matches_the_action_space():
    venv = MRQuarterCarVectorEnv(num_envs=3, **SHORT)
    venv.reset(seed=0)
    *_, info = venv.step(np.array([[-5.0], [1e6], [4000.0]]))
    np.testing.assert_allclose(info["commanded_yield_force"], [0.0, FY_MAX, 4000.0])
    assert np.all(np.abs(info["mr_force"]) <= info["commanded_yield_force"] * (1 + 1e-12) + 1e-12)
