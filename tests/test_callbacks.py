"""Watching a training run: one progress bar over every phase that ends at exactly 100 %, and
a learning curve whose rows are real validation-road evaluations of the policy trained."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

import agents.training.progress as progress
from agents.controllers.baselines import ClippedLQR, Passive, Skyhook
from agents.errors import UserError
from agents.evaluation.episodes import all_baselines, evaluate
from agents.evaluation.verdict import (
    dominates_skyhook,
    return_margin,
    selection_rank,
    smallest_margin,
)
from agents.seeds import VALIDATION_SEED
from agents.training.callbacks import BenchmarkCallback
from agents.training.config import resolve_config
from agents.training.curves import CURVE_COLUMNS, read_learning_curve
from agents.training.runs import load_policy
from agents.training.trainer import train
from mr_suspension_env.wrappers import YieldForceMap

SHORT = {"episode_seconds": 0.5}
# curves scored in process (make run's background scoring has a test of its own)
TINY = {"n_envs": 4, "n_steps": 64, "batch_size": 128, "checkpoint_freq": 512, "eval_roads": 4,
        "eval_in_background": False}  # fmt: skip
ROLLOUT = 4 * 64  # PPO steps per rollout of TINY
PRETRAIN = {"teacher": "clipped_lqr", "samples": 2000, "epochs": 2, "critic_warmup": 256}


@pytest.fixture
def bars(monkeypatch):
    """Every bar the training code opens, drawn into a string instead of the terminal."""
    opened = []

    class Recording(progress.tqdm):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, file=io.StringIO(), **kwargs)
            opened.append(self)

    monkeypatch.setattr(progress, "tqdm", Recording)
    return opened


def _config(timesteps, **overrides):
    return resolve_config(
        "ppo", seed=1, timesteps=timesteps, env_kwargs=SHORT, overrides={**TINY, **overrides}
    )


def _steps_of(run_dir) -> int:
    from stable_baselines3 import PPO

    return PPO.load(run_dir / "model.zip", device="cpu").num_timesteps


@pytest.mark.parametrize("pretrain", [{}, PRETRAIN], ids=["from scratch", "behaviour cloning"])
def test_one_bar_covers_every_phase_and_ends_at_100_percent(tmp_path, bars, pretrain):
    # 1000 steps is not a whole number of rollouts: PPO runs on to the next one (1024)
    train(_config(1000, pretrain=pretrain, eval_freq=0), tmp_path, tensorboard=False)
    assert len(bars) == 1
    bar = bars[0]
    assert _steps_of(tmp_path) == 1024
    # behaviour cloning: the teacher's 2000 transitions, then 2 epochs over those 2000 samples
    bc = 2000 * (1 + 2) if pretrain else 0
    assert bar.total == bc + 1024
    assert bar.n == bar.total
    assert "100%" in bar.fp.getvalue().rsplit("\r", 1)[-1]


def test_resumed_bar_starts_at_the_steps_done_and_the_curve_continues(tmp_path, bars):
    train(_config(1024, eval_freq=512), tmp_path, progress_bar=False, tensorboard=False)
    assert bars == []  # no bar when none is asked for
    (tmp_path / "model.zip").unlink()  # killed after its last checkpoint (1024 steps)
    train(_config(2048, eval_freq=512), tmp_path, resume=True, tensorboard=False)
    (bar,) = bars
    assert bar.initial == 1024
    assert bar.n == bar.total == 2048
    rows = read_learning_curve(tmp_path / "learning_curve.csv")
    assert [r["timesteps"] for r in rows] == [0, 512, 1024, 1536, 2048]


# scale_free_command: a stateful policy on transformed observations, which the callback must
# build as load_policy does
@pytest.mark.parametrize("observation", ["raw", "scale_free_command"])
def test_learning_curve_rows_are_validation_evaluations_of_the_policy(tmp_path, observation):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    config = _config(1024, eval_freq=512, observation=observation)
    train(config, tmp_path, progress_bar=False)
    rows = read_learning_curve(tmp_path / "learning_curve.csv")
    # the start, each multiple of eval_freq passed, the end
    assert [r["timesteps"] for r in rows] == [0, 512, 1024]
    assert {r["n_roads"] for r in rows} == {4} and {r["seed"] for r in rows} == {VALIDATION_SEED}
    # the last row is the saved policy, scored as a user would score it
    final = evaluate(load_policy(tmp_path), n_roads=4, seed=VALIDATION_SEED, **SHORT)
    for key in ("mean_return", "rms_body_acc", "rms_tire_load", "rms_susp_defl"):
        assert rows[-1][key] == pytest.approx(final[key], rel=1e-12), key
    sky = evaluate(Skyhook(2000.0), n_roads=4, seed=VALIDATION_SEED, **SHORT)
    passive = evaluate(Passive(), n_roads=4, seed=VALIDATION_SEED, **SHORT)
    best = max(
        evaluate(p, n_roads=4, seed=VALIDATION_SEED, **SHORT)["mean_return"]
        for p in all_baselines().values()
    )
    lqr = evaluate(ClippedLQR(), n_roads=4, seed=VALIDATION_SEED, **SHORT)["mean_return"]
    assert best >= lqr > sky["mean_return"]
    for r in rows:
        assert r["skyhook_return"] == sky["mean_return"]
        assert r["passive_return"] == passive["mean_return"]
        assert r["best_baseline_return"] == best  # the highest of the eight baselines
        # cost ratio: both returns are negative
        assert r["return_vs_skyhook_pct"] == pytest.approx(
            100 * (-r["mean_return"] / -sky["mean_return"] - 1), rel=1e-12
        )
        assert r["susp_defl_vs_skyhook_pct"] == pytest.approx(
            100 * (r["rms_susp_defl"] / sky["rms_susp_defl"] - 1), rel=1e-12
        )
    # training changed the policy, so the rows are not one evaluation repeated
    assert len({r["mean_return"] for r in rows}) == 3
    # TensorBoard holds the same numbers at the same steps
    (events,) = (tmp_path / "tb").rglob("events.out.tfevents.*")
    acc = EventAccumulator(str(events)).Reload()
    logged = acc.Scalars("benchmark/body_acc_vs_skyhook_pct")
    assert [e.step for e in logged] == [0, 512, 1024]
    np.testing.assert_allclose(
        [e.value for e in logged], [r["body_acc_vs_skyhook_pct"] for r in rows], rtol=1e-6
    )


def test_eval_freq_zero_writes_no_curve_and_bad_values_are_refused(tmp_path):
    train(_config(256, eval_freq=0), tmp_path, progress_bar=False, tensorboard=False)
    assert not (tmp_path / "learning_curve.csv").exists()
    assert _config(256)["eval_freq"] == 512  # default: the checkpoint frequency
    with pytest.raises(UserError, match="eval_freq"):
        _config(256, eval_freq=-1)
    with pytest.raises(UserError, match="eval_roads"):
        _config(256, eval_roads=0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"eval_freq": 0}, "eval_freq"),
        ({"n_roads": 0}, "n_roads"),
        ({"seed": 9_997}, "validation range"),  # roads 9997-10000 reach the evaluation roads
        ({"seed": 1_999}, "validation range"),  # road 1999 is a training road
        ({"seed": 2_000, "n_roads": 8_001}, "validation range"),
        ({"seed": -1}, "seed"),
        ({"observation": "pixels"}, "observation"),
    ],
)
def test_benchmark_callback_refuses_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BenchmarkCallback(**{"eval_freq": 10, "force_map": YieldForceMap(), **kwargs})


def test_read_learning_curve_names_a_file_that_is_not_one(tmp_path):
    path = tmp_path / "learning_curve.csv"
    path.write_text("timesteps,mean_return\n0,-1\n")
    with pytest.raises(ValueError, match="missing columns"):
        read_learning_curve(path)
    path.write_text(",".join(CURVE_COLUMNS) + "\n" + ",".join(["x"] * len(CURVE_COLUMNS)) + "\n")
    with pytest.raises(ValueError, match="line 2"):
        read_learning_curve(path)


def test_sac_bar_ends_at_100_percent(tmp_path, bars):
    over = {"n_envs": 2, "learning_starts": 100, "buffer_size": 1000, "batch_size": 32}
    cfg = resolve_config("sac", seed=2, timesteps=301, env_kwargs=SHORT, overrides=over)
    train(cfg, tmp_path, tensorboard=False)
    from stable_baselines3 import SAC

    steps = SAC.load(tmp_path / "model.zip", device="cpu").num_timesteps
    assert steps == 302  # 2 transitions per step: one past 301
    assert bars[0].n == bars[0].total == steps


@pytest.mark.parametrize("best_by", ["margin"])  # make run's; "return" ranks by the same path
def test_keep_best_keeps_the_best_evaluation_and_it_scores_as_its_row(tmp_path, best_by):
    """best/ holds the policy of the row that ranks first (dominating sky-hook before not,
    then by best_by), and that policy, loaded as a user loads a run, scores exactly its row;
    the train_seconds column grows and leaves the evaluations out."""
    import json

    config = _config(2048, eval_freq=256, keep_best=True, best_by=best_by)
    train(config, tmp_path, progress_bar=False, tensorboard=False)
    rows = read_learning_curve(tmp_path / "learning_curve.csv")
    assert len(rows) == 9

    # The expectation written out, not through selection_rank: a row's shortfall is the
    # worst of its three metrics against sky-hook (% above it) and its return against the best
    # baseline's (% of that baseline's cost). A row inside the region (all four below 0) comes
    # before every row outside it, and among either the smaller worst shortfall wins: both
    # amount to keeping the first row with the least worst shortfall. These rows are far
    # outside (body acceleration about 55 % above sky-hook's, the worst of the four in every
    # row in this run): the kept one is the least bad on body acceleration, the 512-step row.
    def worst_shortfall(r):
        metrics = [r[f"{k}_vs_skyhook_pct"] for k in ("body_acc", "tire_load", "susp_defl")]
        return max(*metrics, 100.0 * (r["mean_return"] / r["best_baseline_return"] - 1.0))

    least = min(worst_shortfall(r) for r in rows)
    best = next(r for r in rows if worst_shortfall(r) == least)
    # these rows tell the margin from the return: the best return is another row's
    assert best is not max(rows, key=lambda r: r["mean_return"])
    kept = json.loads((tmp_path / "best" / "selected.json").read_text())
    assert kept["timesteps"] == best["timesteps"]
    scored = evaluate(load_policy(tmp_path / "best"), n_roads=4, seed=VALIDATION_SEED, **SHORT)
    assert scored["mean_return"] == pytest.approx(best["mean_return"], rel=1e-12)
    seconds = [r["train_seconds"] for r in rows]
    assert seconds[0] < 0.1 and all(b > a for a, b in zip(seconds, seconds[1:], strict=False))


def test_dominating_sky_hook_outranks_a_higher_return():
    row = {f"{k}_vs_skyhook_pct": -1.0 for k in ("body_acc", "tire_load", "susp_defl")}
    better_return = {**row, "susp_defl_vs_skyhook_pct": 0.5, "mean_return": -100.0}
    dominating = {**row, "mean_return": -200.0}
    assert dominates_skyhook(dominating)
    assert not dominates_skyhook(better_return)
    for best_by in ("return", "margin"):
        assert selection_rank(dominating, best_by) > selection_rank(better_return, best_by)


def test_margin_ranks_rows_by_the_least_of_their_four_margins():
    """best_by margin: the row furthest inside the region where it beats sky-hook on all
    three metrics and the best baseline's return: the largest of the smallest of the four
    margins (%), whatever the returns."""

    def row(body, tire, travel, ret, best=-200.0):
        return {"body_acc_vs_skyhook_pct": body, "tire_load_vs_skyhook_pct": tire,
                "susp_defl_vs_skyhook_pct": travel, "mean_return": ret,
                "best_baseline_return": best}  # fmt: skip

    lopsided = row(-5.0, -3.0, -0.1, -100.0)  # least: travel, 0.1 %
    balanced = row(-1.0, -1.2, -0.9, -150.0)  # least: travel, 0.9 % (return 25 % above)
    assert smallest_margin(lopsided) == pytest.approx(0.1)
    assert return_margin(balanced) == pytest.approx(25.0)
    assert selection_rank(balanced, "margin") > selection_rank(lopsided, "margin")
    assert selection_rank(lopsided, "return") > selection_rank(balanced, "return")
    # barely above the best baseline's return: its return margin (0.5 %) is its least
    thin = row(-3.0, -3.0, -3.0, -199.0)
    assert selection_rank(thin, "margin") == (1, pytest.approx(0.5))
    assert selection_rank(balanced, "margin") > selection_rank(thin, "margin")
    # below it: outside the region, behind every row inside it however balanced
    below = row(-3.0, -3.0, -3.0, -201.0)
    assert selection_rank(below, "margin")[0] == 0
    assert selection_rank(lopsided, "margin") > selection_rank(below, "margin")
    # a curve without the baselines' column: the three metric margins alone
    old = {k: v for k, v in below.items() if k != "best_baseline_return"}
    assert selection_rank(old, "margin") == (1, pytest.approx(3.0))
    assert math.isnan(return_margin(old))
    # among rows outside, the nearer one first
    worse, better = row(-1.0, -1.0, 0.5, -150.0), row(-9.0, -9.0, 0.1, -150.0)
    assert selection_rank(better, "margin") > selection_rank(worse, "margin")
    with pytest.raises(ValueError, match="best_by must be one of"):
        selection_rank(balanced, "median")


def test_keep_best_needs_evaluations():
    assert _config(1024, eval_freq=0, keep_best=True)["keep_best"] is False
    assert _config(1024, eval_freq=256, keep_best=True)["keep_best"] is True
    with pytest.raises(UserError, match="keep_best must be"):
        _config(1024, keep_best="yes")
    assert _config(1024, eval_freq=256, keep_best=True)["best_by"] == "margin"  # ppo.yml's
    assert _config(1024, keep_best=True, best_by="return")["best_by"] == "return"
    assert resolve_config("sac", timesteps=8)["best_by"] == "return"  # the default
    with pytest.raises(UserError, match="best_by must be one of return, margin"):
        _config(1024, keep_best=True, best_by="min")


def test_init_from_starts_where_the_source_run_ended(tmp_path):
    """A run started from another (init_from) begins with the source's network, bit for bit,
    and its VecNormalize statistics (updated since only by the reset SB3's learn starts
    with: one observation per car)."""
    import pickle

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    class AtStart(BaseCallback):
        def _on_training_start(self):
            self.weights = {k: v.clone() for k, v in self.model.policy.state_dict().items()}
            self.obs_rms = self.model.get_vec_normalize_env().obs_rms.copy()

        def _on_step(self):
            return True

    first, fresh = tmp_path / "first", AtStart()
    train(_config(512, eval_freq=0), first, progress_bar=False, tensorboard=False,
          callbacks=[fresh])  # fmt: skip
    config = _config(256, eval_freq=0, init_from=str(first))
    assert config["init_from"] == str(first)
    seen = AtStart()
    train(config, tmp_path / "second", progress_bar=False, tensorboard=False, callbacks=[seen])
    source = PPO.load(first / "model.zip", device="cpu").policy.state_dict()
    assert source.keys() == seen.weights.keys()
    assert all(torch.equal(source[k], seen.weights[k]) for k in source)
    with open(first / "vecnormalize.pkl", "rb") as f:
        stats = pickle.load(f).obs_rms
    assert seen.obs_rms.count == stats.count + TINY["n_envs"]
    np.testing.assert_allclose(seen.obs_rms.mean, stats.mean, rtol=0.05, atol=1e-3)
    # the same seed without init_from started elsewhere
    assert not all(torch.equal(source[k], fresh.weights[k]) for k in source)


def test_init_from_is_checked_before_training(tmp_path):
    with pytest.raises(UserError, match="init_from must be a run folder with a model.zip"):
        _config(256, init_from=str(tmp_path / "nowhere"))
    with pytest.raises(UserError, match="holds a ppo run, not sac"):
        resolve_config("sac", timesteps=8, overrides={"init_from": "agents/pretrained/generalist"})
    with pytest.raises(UserError, match="init_from and pretrain"):
        _config(256, init_from="agents/pretrained/generalist", pretrain=PRETRAIN)
    # another architecture: refused when the model is built, before any folder is written
    config = _config(256, init_from="agents/pretrained/generalist")
    config["algo_kwargs"]["policy_kwargs"] = {"net_arch": [8]}
    with pytest.raises(UserError, match="its network does not fit"):
        train(config, tmp_path / "run", progress_bar=False, tensorboard=False)
    assert not (tmp_path / "run").exists()


def test_background_scoring_gives_the_in_process_curve_and_best(tmp_path):
    """eval_in_background scores in a second process while training goes on: the same rows
    (the same policies on the same roads, number for number), in step order, logged to
    TensorBoard at their own steps, and the same policy kept in best/."""
    import json

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    runs = {}
    for background in (False, True):
        run = tmp_path / f"background_{background}"
        config = _config(2048, eval_freq=256, keep_best=True, eval_in_background=background)
        assert config["eval_in_background"] is background
        train(config, run, progress_bar=False)
        runs[background] = run
    rows = {b: read_learning_curve(r / "learning_curve.csv") for b, r in runs.items()}
    assert [r["timesteps"] for r in rows[True]] == [256 * k for k in range(9)]
    for here, there in zip(rows[False], rows[True], strict=True):
        assert {k: v for k, v in here.items() if k != "train_seconds"} == {
            k: v for k, v in there.items() if k != "train_seconds"
        }
    assert len({r["mean_return"] for r in rows[True]}) == 9  # nine policies, not one
    kept = {b: json.loads((r / "best" / "selected.json").read_text()) for b, r in runs.items()}
    assert kept[True]["timesteps"] == kept[False]["timesteps"]
    # best/ holds the model of that step, not the one training had reached when it came back
    scored = evaluate(load_policy(runs[True] / "best"), n_roads=4, seed=VALIDATION_SEED, **SHORT)
    assert scored["mean_return"] == kept[False]["mean_return"]
    (events,) = (runs[True] / "tb").rglob("events.out.tfevents.*")
    logged = EventAccumulator(str(events)).Reload().Scalars("benchmark/mean_return")
    assert [e.step for e in logged] == [r["timesteps"] for r in rows[True]]
    np.testing.assert_allclose([e.value for e in logged], [r["mean_return"] for r in rows[True]])
    with pytest.raises(UserError, match="eval_in_background must be true or false"):
        _config(256, eval_in_background="yes")
