"""``experiments/``: every selection tool refuses road seeds outside the validation range
(those that reach the evaluation roads above all) before it runs anything."""

from __future__ import annotations

import importlib

import pytest

from agents.seeds import EVAL_SEED, VALIDATION_SEED

# (module, arguments before the seed flags); EVAL_SEED - 1: the first road of a road set that
# runs into the evaluation seeds; VALIDATION_SEED - 1: one that starts on a training road
# (ppo_sweep's --seed is one training seed, not a road set)
TOOLS = [
    *(
        (name, args, seed)
        for name, args in (
            ("prediction", ["skyhook"]),
            ("road_sampling", ["skyhook"]),
            ("lag_compensation", ["skyhook"]),
            ("validation", ["lqr-sweep"]),
            ("preview_gap", ["0=run"]),
            ("sensor_candidates", ["generalist"]),
        )
        for seed in (EVAL_SEED, EVAL_SEED - 1, VALIDATION_SEED - 1, -1)
    ),
    *(("ppo_sweep", ["--no-train"], seed) for seed in (EVAL_SEED, -1)),
]


def test_ppo_sweep_refuses_validation_roads_that_reach_the_evaluation_roads():
    from experiments import ppo_sweep

    n = EVAL_SEED - VALIDATION_SEED + 1  # the last one would be road EVAL_SEED
    with pytest.raises(SystemExit, match="--val-roads: .* seeds do not fit in the validation"):
        ppo_sweep.main(["--no-train", "--val-roads", str(n)])


@pytest.mark.parametrize(("name", "args", "seed"), TOOLS)
def test_selection_tools_refuse_evaluation_seeds(name, args, seed):
    tool = importlib.import_module(f"experiments.{name}")
    with pytest.raises(SystemExit, match="--seed .*never reads the evaluation roads"):
        tool.main([*args, "--seed", str(seed)])


def _curve_run(tmp_path, learning_rate):
    """A run folder with a config.yml and a learning curve, no training: rows every 250 k
    steps whose margins against sky-hook peak at 1.0 M (body) and 2.0 M (travel)."""
    import csv

    import yaml

    from agents.training.curves import CURVE_COLUMNS

    run = tmp_path / "seed0"
    run.mkdir(parents=True)
    config = {"algo": "ppo", "seed": 0, "n_timesteps": 3_000_000, "n_envs": 64,
              "force_map": {}, "best_by": "margin",
              "algo_kwargs": {"n_steps": 128, "learning_rate": learning_rate}}  # fmt: skip
    (run / "config.yml").write_text(yaml.safe_dump(config))
    steps = [0, 253952, 507904, 753664, 1007616, 1253376, 1507328, 1753088, 2007040]
    body = [5.0, 2.0, -0.5, -1.0, -3.0, -1.0, -1.0, -0.8, -1.5]
    travel = [5.0, 2.0, -0.1, -0.2, -0.3, -1.0, -1.5, -1.6, -2.5]
    with open(run / "learning_curve.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CURVE_COLUMNS, restval=0.0)
        writer.writeheader()
        for n, b, t in zip(steps, body, travel, strict=True):
            writer.writerow({"timesteps": n, "body_acc_vs_skyhook_pct": b,
                             "tire_load_vs_skyhook_pct": -1.0, "susp_defl_vs_skyhook_pct": t,
                             "mean_return": -5500.0, "best_baseline_return": -5600.0,
                             "n_roads": 50, "seed": 2000})  # fmt: skip
    return run


def test_shorter_budget_keeps_the_best_by_margin_row_up_to_the_budget(tmp_path):
    from experiments.shorter_budget import kept_at

    run = _curve_run(tmp_path, 3.0e-4)
    # smallest margins (the larger, the better): 0.1 at 0.5 M, 0.2, 0.3 at 1.0 M, 1.0 at
    # 1.25 M, 1.0, 0.8, 1.0 at 2.0 M (the tire load's); a tie keeps the first
    assert kept_at(run, 1_000_000)["timesteps"] == 1007616  # one rollout past the budget
    assert kept_at(run, 999_999 - 8192)["timesteps"] == 753664
    assert kept_at(run, 2_000_000)["timesteps"] == 1253376
    with pytest.raises(SystemExit, match="learning_rate follow a schedule"):
        kept_at(_curve_run(tmp_path / "lin", "lin_3.0e-4"), 2_000_000)
