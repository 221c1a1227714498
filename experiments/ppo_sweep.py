"""Train one PPO-from-scratch configuration and score it against sky-hook on validation roads.

    python -m experiments.ppo_sweep                                  # hyperparams/ppo.yml
    python -m experiments.ppo_sweep --set gamma=0.98 --set env_kwargs.reward_weights.travel=1.5
    python -m experiments.ppo_sweep --seed 1 --timesteps 2000000 --checkpoints
    python -m experiments.ppo_sweep --run-dir results/sweep/x --no-train

Every row of docs/ppo_from_scratch.md is one such command. Scores use the env's *default*
reward (the benchmark's), whatever ``reward_weights`` the run trained with, on the validation
roads (seeds ``agents.seeds.VALIDATION_SEED`` ..., class C, 20 m/s). The evaluation roads
are for the reported numbers only: ``python train.py evaluate --model RUN_DIR``.
Body / tire / travel are RMS body acceleration, dynamic tire load and suspension deflection
relative to sky-hook (C_sky = 2000 N s/m) on the same roads, in % (negative = better).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import time
from pathlib import Path
from typing import Any

import yaml

from agents.cli.main import parse_set
from agents.evaluation.episodes import all_baselines, evaluate
from agents.evaluation.tables import CORE_METRICS as KEYS
from agents.training.config import REPO_ROOT, load_hyperparams, resolve_config
from agents.training.runs import load_policy
from agents.training.trainer import train
from agents.training.tuning import VALIDATION_SEED
from benchmarks.generalist import checkpoint_policies

from . import common

LABELS = ("body", "tire", "travel")
DEFAULT_CONF = REPO_ROOT / "hyperparams" / "ppo.yml"


def load_entry(path: Path, sets: list[str]) -> dict[str, Any]:
    """The ``MRQuarterCar-v0`` entry of ``path`` with ``--set a.b=value`` overrides merged in
    (values parsed as JSON when they parse)."""
    entry = load_hyperparams("ppo", path=path)
    for keys, value in parse_set(sets):  # the command line's own --set syntax
        *parents, leaf = keys
        node = entry
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return entry


def make_config(entry: dict[str, Any], seed: int, timesteps: int | None) -> dict[str, Any]:
    """A training config from a full hyperparameter entry: every key of ``hyperparams/ppo.yml``
    is overridden (``pretrain: {}`` included), so nothing of that file's run is inherited."""
    entry = copy.deepcopy(entry)
    entry.setdefault("pretrain", {})
    config = resolve_config("ppo", seed=seed, timesteps=timesteps, overrides=entry)
    if config["pretrain"]:
        raise ValueError("a from-scratch run must have an empty pretrain section")
    return config


class Scorer:
    """Scores on fixed roads, with the baselines on the same roads computed once."""

    def __init__(self, n_roads: int, seed: int) -> None:
        self.n_roads, self.seed = n_roads, seed
        self.baselines = {name: self(p) for name, p in all_baselines().items()}

    def __call__(self, policy) -> dict[str, float]:
        return evaluate(policy, n_roads=self.n_roads, seed=self.seed)

    def row(self, res: dict[str, float]) -> str:
        sky = self.baselines["skyhook"]
        rel = common.pct_vs(res, sky, KEYS)
        best_name, best = max(self.baselines.items(), key=lambda kv: kv[1]["mean_return"])
        dominates = all(r <= 0 for r in rel)
        return (
            " / ".join(f"{lab} {r:+.2f} %" for lab, r in zip(LABELS, rel, strict=True))
            + f" | return {res['mean_return']:.1f} (sky-hook {sky['mean_return']:.1f}, best"
            + f" baseline {best_name} {best['mean_return']:.1f})"
            + f" | {'DOMINATES' if dominates else 'no'}"
            + f"{'' if res['mean_return'] > best['mean_return'] else ' (return not best)'}"
            + f" | mean Fy {res['mean_yield_force']:.0f} N"
        )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conf", type=Path, default=DEFAULT_CONF)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--seed", type=int, default=0, help="training seed (training range)")
    ap.add_argument("--timesteps", type=int, default=None)
    ap.add_argument("--run-dir", type=Path, default=None)
    ap.add_argument("--val-roads", type=int, default=20, help="validation roads (20 or 40)")
    ap.add_argument("--checkpoints", action="store_true", help="also score every checkpoint")
    ap.add_argument("--no-train", action="store_true", help="score an existing --run-dir")
    args = ap.parse_args(argv)
    common.check_seeds(args.seed, kind="training")
    common.check_seeds(VALIDATION_SEED, args.val_roads, flag="--val-roads")

    import torch

    torch.set_num_threads(1)
    if args.run_dir is None:
        tag = "_".join(s.replace("=", "").replace(".", "-") for s in args.set) or "base"
        args.run_dir = Path("results/sweep") / f"{tag}_seed{args.seed}"
    if args.no_train:
        config = yaml.safe_load((args.run_dir / "config.yml").read_text())
        seconds = float("nan")
    else:
        config = make_config(load_entry(args.conf, args.set), args.seed, args.timesteps)
        print(f"training {config['n_timesteps']} steps into {args.run_dir} (pid {os.getpid()})")
        _, seconds = train(config, args.run_dir, progress_bar=False, tensorboard=False)
    policy = load_policy(args.run_dir)
    print(f"config: {json.dumps({k: config[k] for k in config if k != 'env_id'})}")
    print(f"train wall time {seconds:.0f} s")

    val = Scorer(args.val_roads, VALIDATION_SEED)
    print(f"validation seeds {VALIDATION_SEED}-{VALIDATION_SEED + args.val_roads - 1}:")
    if args.checkpoints:
        for steps, p in checkpoint_policies(args.run_dir):
            print(f"  {steps:>9} steps: {val.row(val(p))}")
    print(f"  final          : {val.row(val(policy))}")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"total {time.perf_counter() - t0:.0f} s")
