"""Average the policy parameters of several checkpoints of one ``train.py`` run (as in
stochastic weight averaging) into a run folder that every scoring tool reads.

    python -m experiments.average_checkpoints RUN_DIR OUT_DIR 3006464 4005888 5005312
    python -m benchmarks.generalist OUT_DIR

The network's parameters are the uniform mean over the checkpoints; the observation
normalisation is the last checkpoint's (``--norm-from STEPS`` for another). Used for row 20
of ``docs/generalist.md``. SB3 has no such tool, and ``torch.optim.swa_utils.AveragedModel``
averages during training, not over saved files, so this is written here.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import torch
import yaml

from agents.training.algorithms import algo_class


def average(run_dir: Path, out_dir: Path, steps: list[int], norm_from: int | None = None) -> Path:
    """Write ``model.zip``, ``vecnormalize.pkl`` and ``config.yml`` of the averaged policy."""
    if len(steps) < 2:
        raise ValueError(f"steps: give at least two checkpoints, got {steps}")
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    algo = algo_class(config["algo"])
    ckpt = run_dir / "checkpoints"
    models = [algo.load(ckpt / f"model_{s}_steps.zip", device="cpu") for s in steps]
    states = [m.policy.state_dict() for m in models]
    with torch.no_grad():
        mean = {k: sum(s[k] for s in states) / len(states) for k in states[0]}
    models[-1].policy.load_state_dict(mean)
    out_dir.mkdir(parents=True, exist_ok=False)
    models[-1].save(out_dir / "model.zip")
    norm = steps[-1] if norm_from is None else norm_from
    shutil.copy(ckpt / f"model_vecnormalize_{norm}_steps.pkl", out_dir / "vecnormalize.pkl")
    config["averaged_checkpoints"] = list(steps)
    (out_dir / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    return out_dir


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("out_dir", type=Path, help="new folder (must not exist)")
    ap.add_argument("steps", type=int, nargs="+", help="checkpoint step counts")
    ap.add_argument("--norm-from", type=int, default=None, help="VecNormalize of this checkpoint")
    args = ap.parse_args(argv)
    print(average(args.run_dir, args.out_dir, args.steps, args.norm_from))


if __name__ == "__main__":
    main()
