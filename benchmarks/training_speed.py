"""Where PPO's training time goes: rollout collection against gradient updates, for
``make run``'s recipe (``hyperparams/ppo.yml``) and the two recipes before it, side by side in
one process, alternating so that all see the same machine load.

    python -m benchmarks.training_speed                 # 3 repeats of 200 k steps each
    python -m benchmarks.training_speed --steps 500000 --repeats 5

Each repeat trains a fresh model for ``--steps`` environment steps with no evaluations and no
checkpoints (``eval_freq`` 0, ``checkpoint_freq`` past the budget); an SB3 callback stamps the
start and end of every rollout, so "rollout" is the time spent collecting (env steps, the
policy's forward pass, VecNormalize) and "update" the time between rollouts (PPO's epochs of
minibatch gradient steps). Prints the median over repeats of steps/s and of the two shares,
and the ratio of the recipes' training times for the same number of steps.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback

from agents.training.config import resolve_config
from agents.training.policy import one_torch_thread
from agents.training.trainer import train

# the earlier layouts of hyperparams/ppo.yml, everything else as now: 16 envs x 512 steps,
# minibatch 2048, 10 epochs (the first recipe); 64 envs x 128 steps with minibatch 1024 and 5
# epochs, Adam in separate operations (the one before the present 256 x 32, fused Adam)
_NET = {"net_arch": [64, 64], "log_std_init": -1.0}
BEFORE = {"n_envs": 16, "n_steps": 512, "batch_size": 2048, "n_epochs": 10, "policy_kwargs": _NET}
PREVIOUS = {"n_envs": 64, "n_steps": 128, "policy_kwargs": _NET}


class _Stopwatch(BaseCallback):
    def __init__(self) -> None:
        super().__init__(verbose=0)
        self.rollout = self.update = 0.0
        self._mark: float | None = None

    def _on_rollout_start(self) -> None:
        now = time.perf_counter()
        if self._mark is not None:
            self.update += now - self._mark
        self._mark = now

    def _on_rollout_end(self) -> None:
        now = time.perf_counter()
        self.rollout += now - self._mark
        self._mark = now

    def _on_training_end(self) -> None:
        self.update += time.perf_counter() - self._mark

    def _on_step(self) -> bool:
        return True


def measure(overrides: dict, steps: int) -> dict[str, float]:
    """One fresh training of ``steps`` with ``overrides``: seconds, steps/s, shares."""
    config = resolve_config(
        "ppo", 0, steps, overrides={**overrides, "eval_freq": 0, "checkpoint_freq": 10 * steps}
    )
    watch = _Stopwatch()
    with tempfile.TemporaryDirectory() as tmp:
        _, seconds = train(
            config, Path(tmp) / "run", progress_bar=False, tensorboard=False, callbacks=[watch]
        )
    return {
        "seconds": seconds,
        "steps_per_s": steps / seconds,
        "rollout_share": watch.rollout / seconds,
        "update_share": watch.update / seconds,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    parser.add_argument(
        "--steps", type=int, default=200_000, help="steps per run (default: 200000)"
    )
    parser.add_argument("--repeats", type=int, default=3, help="runs per recipe (default: 3)")
    args = parser.parse_args(argv)
    for name in ("steps", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    one_torch_thread()
    recipes = {
        "first (16 x 512, 10 epochs)": BEFORE,
        "previous (64 x 128, 5 epochs)": PREVIOUS,
        "make run (hyperparams/ppo.yml)": {},
    }
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in recipes}
    for _ in range(args.repeats):
        for name, overrides in recipes.items():
            runs[name].append(measure(overrides, args.steps))
    print(f"{args.steps} steps per run, median of {args.repeats} runs, one torch thread:")
    med = {}
    for name, rs in runs.items():
        med[name] = {k: statistics.median(r[k] for r in rs) for k in rs[0]}
        m = med[name]
        print(
            f"  {name}: {m['seconds']:.1f} s, {m['steps_per_s']:.0f} steps/s; rollout "
            f"{100 * m['rollout_share']:.0f} %, update {100 * m['update_share']:.0f} %"
        )
    *earlier, now = (med[n]["seconds"] for n in recipes)
    for name, seconds in zip(recipes, earlier, strict=False):
        print(f"  make run's recipe trains the same steps {seconds / now:.2f}x faster than {name}")


if __name__ == "__main__":
    main()
