"""The clairvoyant bound: its roads, its model against the env, and its honesty (the metrics
are the env's for the returned forces), that the optimiser beats every baseline on every road,
evidence of local optimality that a controller's own sequence fails, and a cache that tells
one car, road, setting or source from another."""

from __future__ import annotations

import dataclasses
import inspect
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import mr_suspension_env
from agents import Skyhook, all_baselines, evaluate
from agents.evaluation import oracle
from agents.evaluation.episodes import compare, run_episode
from agents.evaluation.oracle import (
    ReplayPolicy,
    TorchCar,
    bound,
    bound_rows,
    episode_roads,
    local_optimality,
)
from mr_suspension_env import EnvConfig, QuarterCarParams

SHORT = {"episode_seconds": 0.5}  # 100 control periods
SEED = 2000  # validation seeds
FAST = {"starts": ("skyhook", "clipped_lqr"), "widths": (100.0, 0.0), "iterations": (15, 10)}


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _rollout(config, x0, road, forces, width=0.0):
    car = TorchCar(config)
    out = car.rollout(torch.tensor(x0), torch.tensor(road), torch.tensor(forces), width)
    return {k: v.detach().numpy() for k, v in out.items()}


def test_episode_roads_are_the_env_roads():
    cfg = EnvConfig(**SHORT)
    road, x0 = episode_roads(2, SEED, cfg)
    envs = gym.make_vec(mr_suspension_env.ENV_ID, num_envs=2, **SHORT)
    obs, info = envs.reset(seed=SEED)
    np.testing.assert_array_equal(info["road"], road[:, 0])
    # observation entries 0-2 are the velocities x2', x1', x3' (float32)
    np.testing.assert_allclose(obs[:, :3], x0[:, [1, 0, 2]], rtol=1e-6)
    seen = []
    for _ in range(cfg.n_steps):
        _, _, _, _, info = envs.step(np.full((2, 1), 3000.0))
        seen.append(info["road"])
    envs.close()
    np.testing.assert_array_equal(np.stack(seen, 1), road[:, cfg.n_sub :: cfg.n_sub])


def test_torch_model_is_exact_for_the_passive_car():
    cfg = EnvConfig(**SHORT)
    road, x0 = episode_roads(2, SEED, cfg)
    tr = run_episode(all_baselines()["passive"], 2, SEED, **SHORT)
    out = _rollout(cfg, x0, road, np.zeros((2, cfg.n_steps)))
    for key in ("body_acc", "susp_defl", "tire_load"):
        np.testing.assert_allclose(out[key], tr[key], rtol=1e-9, atol=1e-9 * np.abs(tr[key]).max())
    np.testing.assert_allclose(out["cost"].sum(1), -tr["reward"].sum(1), rtol=1e-12)


def _errors(physics_dt, width=0.0):
    """RMS model-minus-env error relative to the env's RMS, and relative cost error, with
    sky-hook's own forces (many stick/slip events)."""
    kw = dict(SHORT, physics_dt=physics_dt)
    cfg = EnvConfig(**kw)
    road, x0 = episode_roads(2, SEED, cfg)
    tr = run_episode(Skyhook(), 2, SEED, **kw)
    out = _rollout(cfg, x0, road, tr["commanded_yield_force"], width)
    rel = {
        k: float(np.sqrt(np.mean((out[k] - tr[k]) ** 2) / np.mean(tr[k] ** 2)))
        for k in ("body_acc", "susp_defl", "tire_load")
    }
    rel["cost"] = float(np.max(np.abs(out["cost"].sum(1) / -tr["reward"].sum(1) - 1)))
    return rel


def test_torch_model_follows_the_env_with_the_same_forces():
    # The implicit (time-stepping) damper places stick/slip events at substep ends, the env
    # within 1/128 of a substep. At the env's 1 ms substep (docs/oracle.md: RMS errors 0.58 %,
    # 1.09 %, 0.37 %, episode cost 0.03 %) the limits are about twice those, and the error
    # shrinks with the substep.
    coarse = _errors(0.001)
    for key, limit in (("body_acc", 0.012), ("susp_defl", 0.022), ("tire_load", 0.008)):
        assert coarse[key] < limit, (key, coarse)
    assert coarse["cost"] < 0.0007, coarse
    fine = _errors(0.00025)
    # first order in the substep (the cost error, a few 1e-4, is a sum of errors of both signs)
    for key in ("body_acc", "susp_defl", "tire_load"):
        assert fine[key] < 0.5 * coarse[key], (key, coarse, fine)


def test_smoothed_damper_tends_to_the_projection():
    cfg = EnvConfig(**SHORT)
    road, x0 = episode_roads(2, SEED, cfg)
    forces = run_episode(Skyhook(), 2, SEED, **SHORT)["commanded_yield_force"]
    exact = _rollout(cfg, x0, road, forces)["susp_defl"]
    err = [
        np.abs(_rollout(cfg, x0, road, forces, w)["susp_defl"] - exact).max()
        for w in (300.0, 30.0, 3.0, 0.3)
    ]
    assert all(b < a for a, b in zip(err, err[1:], strict=False)), err
    assert err[-1] < 1e-3 * np.abs(exact).max(), err


def test_gradient_of_the_smoothed_model():
    cfg = EnvConfig(episode_seconds=0.02)  # 4 periods
    road, x0 = episode_roads(2, SEED, cfg)
    car = TorchCar(cfg)
    cmd = torch.tensor(
        [[400.0, 0.0, 900.0, 200.0], [50.0, 700.0, 300.0, 0.0]],
        dtype=torch.float64,
        requires_grad=True,
    )
    torch.autograd.gradcheck(
        lambda c: car.rollout(torch.tensor(x0), torch.tensor(road), c, 50.0)["cost"],
        (cmd,),
        eps=1e-3,
        atol=1e-6,
        rtol=1e-4,
    )


@pytest.fixture(scope="module")
def short_bound(tmp_path_factory):
    cache = tmp_path_factory.mktemp("oracle")
    return bound(2, SEED, settings=FAST, cache_dir=cache, **SHORT), cache


def test_replay_equals_report(short_bound):
    b, _ = short_bound
    assert b["forces"].shape == (2, 100)
    fmax = EnvConfig(**SHORT).params.max_yield_force
    assert np.all((b["forces"] >= 0) & (b["forces"] <= fmax))
    # each road replayed in its own scalar env (not the vector env the bound was scored in)
    for i in range(2):
        env = gym.make(mr_suspension_env.ENV_ID, **SHORT)
        env.reset(seed=SEED + i)
        ret = sum(env.step([f])[1] for f in b["forces"][i])
        env.close()
        assert ret == pytest.approx(-b["road_cost"][i], rel=1e-12)
    assert b["mean_return"] == pytest.approx(-np.mean(b["road_cost"]), rel=1e-12)
    again = evaluate(ReplayPolicy(b["forces"]), n_roads=2, seed=SEED, **SHORT)
    for key, value in again.items():
        assert b[key] == value, key


def test_the_optimiser_beats_every_baseline_on_every_road(short_bound):
    # The bound keeps the cheapest of the baselines' own force sequences and the optimised
    # ones, so "at or below every baseline" holds by construction. What can fail is that
    # the optimiser's sequence is the one kept on every road, strictly cheaper than the
    # cheapest baseline there, and that each stage lowers the replayed cost.
    b, _ = short_bound
    assert b["source"] == ["optimised", "optimised"], b["source"]
    baseline = np.stack(
        [-run_episode(p, 2, SEED, **SHORT)["reward"].sum(1) for p in all_baselines().values()]
    )
    best = baseline.min(axis=0)
    assert np.all(b["road_cost"] < best), (b["road_cost"], best)
    replayed = [stage["replayed_cost"] for stage in b["log"]]
    assert replayed[-1] < replayed[0], replayed


def test_bound_is_cached_by_scenario(short_bound):
    b, cache = short_bound
    again = bound(2, SEED, settings=FAST, cache_dir=cache, **SHORT)
    assert again["seconds"] == 0.0
    np.testing.assert_array_equal(again["forces"], b["forces"])
    assert len(list(cache.iterdir())) == 1


def test_bound_rows_gap_closed(short_bound):
    b, _ = short_bound
    pair = {"passive": all_baselines()["passive"], "skyhook": Skyhook()}
    rows = bound_rows(compare(pair, n_roads=2, seed=SEED, **SHORT), b)
    by = {r["policy"]: r for r in rows}
    assert by["skyhook"]["gap_closed"] == 0.0
    assert by["bound"]["gap_closed"] == 1.0
    assert by["bound"]["mean_return_vs_passive_pct"] < 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_roads": 0}, "n_roads"),
        ({"settings": {"step": 1}}, "unknown settings"),
        ({"settings": {"starts": ("nobody",)}}, "starts"),
        ({"settings": {"widths": (1.0,), "iterations": (1, 2)}}, "same length"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        bound(**{"n_roads": 1, **kwargs}, cache_dir=None, **SHORT)


def test_local_optimality_tells_the_bound_from_a_controller(short_bound):
    # The gradient and a descent line search in the env: both must be much smaller at the
    # bound than at sky-hook's own sequence (a random-perturbation test cannot tell them
    # apart: it raises the cost of both).
    b, _ = short_bound
    sky = run_episode(Skyhook(), 2, SEED, **SHORT)["commanded_yield_force"]
    at_bound = local_optimality(b["forces"], SEED, **SHORT)
    at_sky = local_optimality(sky, SEED, **SHORT)
    assert np.all(at_bound["gradient_norm"] < 0.2 * at_sky["gradient_norm"]), (at_bound, at_sky)
    assert np.all(at_sky["descent_gain"] > 0.01), at_sky
    assert np.all(at_bound["descent_gain"] < 0.2 * at_sky["descent_gain"]), (at_bound, at_sky)


# The cache key and folder: no optimisation is run by these but the last.
KEYED = (2, SEED)


def _key(settings=FAST, **kwargs):
    return oracle.cache_key(*KEYED, EnvConfig(**{**SHORT, **kwargs}), settings)


def test_cache_key_is_the_same_for_the_same_scenario():
    assert _key() == _key()
    assert _key(params=QuarterCarParams()) == _key()  # the default car, given or not


@pytest.mark.parametrize(
    "change",
    [
        {"params": QuarterCarParams(m2=160.0)},  # the car
        {"params": QuarterCarParams(mr_time_constant=0.01)},  # the damper
        {"road_class": "D"},  # the road
        {"speed": 25.0},
        {"physics_dt": 0.0005},  # the timing
        {"control_dt": 0.01},
        {"episode_seconds": 1.0},
        {"reward_weights": {"travel": 2.0}},
    ],
    ids=lambda c: next(iter(c)),
)
def test_cache_key_changes_with_the_config(change):
    assert _key(**change) != _key()


def test_cache_key_changes_with_the_scenario_and_settings():
    cfg = EnvConfig(**SHORT)
    base = oracle.cache_key(2, SEED, cfg, FAST)
    assert oracle.cache_key(3, SEED, cfg, FAST) != base
    assert oracle.cache_key(2, SEED + 1, cfg, FAST) != base
    assert oracle.cache_key(2, SEED, cfg, {**FAST, "iterations": (15, 11)}) != base


def test_cache_key_serialises_every_config_field():
    data = oracle._canonical(EnvConfig(observation="sensors"))
    assert set(data["fields"]) == {f.name for f in dataclasses.fields(EnvConfig)}
    car = data["fields"]["params"]["fields"]
    assert set(car) == {f.name for f in dataclasses.fields(QuarterCarParams)}
    assert data["fields"]["sensors"]["type"] == "Sensors"
    with pytest.raises(TypeError, match="cache key"):
        oracle._canonical(object())


def test_cache_key_covers_the_package_and_the_oracle_sources():
    names = [name for name, _ in oracle._source_files()]
    assert names == sorted(names)
    package = Path(mr_suspension_env.__file__).resolve().parent
    assert {f"mr_suspension_env/{p.name}" for p in package.glob("*.py")} <= set(names)
    # the oracle, the episode runner and the baselines whose sequences start the optimiser,
    # but not the training stack (which agents/__init__.py reaches, the bound does not)
    for name in ("evaluation/oracle.py", "evaluation/episodes.py", "controllers/baselines.py"):
        assert f"agents/{name}" in names
    assert not [n for n in names if n.startswith("agents/training/")], names


def test_cache_key_sources_cover_every_agents_module_the_oracle_imports():
    code = (
        "import sys, agents.evaluation.oracle\n"
        "print('\\n'.join(m.__file__ for n, m in sys.modules.items() if n.startswith('agents')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    imported = {Path(f).resolve() for f in out.stdout.split()}
    assert imported <= {path.resolve() for _, path in oracle._source_files()}


def test_cache_key_changes_with_a_source_file(tmp_path, monkeypatch):
    copies = []
    for name, path in oracle._source_files():
        copy = tmp_path / name
        copy.parent.mkdir(parents=True, exist_ok=True)
        copy.write_bytes(path.read_bytes())
        copies.append((name, copy))
    before = _key()
    monkeypatch.setattr(oracle, "_source_files", lambda: copies)
    assert _key() == before  # the same contents: the same key
    linalg = dict(copies)["mr_suspension_env/linalg.py"]
    linalg.write_text(linalg.read_text() + "\n# an edit\n")
    assert _key() != before


def test_default_cache_folder_is_the_repository_results(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    repo = Path(__file__).resolve().parents[1]
    default = inspect.signature(bound).parameters["cache_dir"].default
    assert default == oracle.DEFAULT_CACHE_DIR == repo / "results" / "oracle"
    assert Path(default).is_absolute()


def test_cached_bound_is_recomputed_for_another_car(tmp_path, monkeypatch):
    calls = []
    compute = oracle._compute
    monkeypatch.setattr(oracle, "_compute", lambda *a: calls.append(a[2]) or compute(*a))
    tiny = {"starts": ("skyhook",), "widths": (100.0,), "iterations": (2,)}
    kw = {"episode_seconds": 0.05}
    first = bound(1, SEED, settings=tiny, cache_dir=tmp_path, **kw)
    heavier = QuarterCarParams(m2=170.0)
    second = bound(1, SEED, settings=tiny, cache_dir=tmp_path, params=heavier, **kw)
    assert [c.params for c in calls] == [QuarterCarParams(), heavier]
    assert second["seconds"] > 0.0
    assert len(list(tmp_path.glob("bound-*.npz"))) == 2
    again = bound(1, SEED, settings=tiny, cache_dir=tmp_path, **kw)
    assert len(calls) == 2 and again["seconds"] == 0.0  # read back, not recomputed
    np.testing.assert_array_equal(again["forces"], first["forces"])
