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


@pytest.mark.parametrize(("name", "args", "seed"), TOOLS)
def test_selection_tools_refuse_evaluation_seeds(name, args, seed):
    tool = importlib.import_module(f"experiments.{name}")
    with pytest.raises(SystemExit, match="--seed .*never reads the evaluation roads"):
        tool.main([*args, "--seed", str(seed)])
