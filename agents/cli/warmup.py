"""Compile the physics kernels once, into numba's cache, before anything is timed.

    python -m agents.cli.warmup

The event-accurate core is numba code compiled on first use and cached beside its source
(``mr_suspension_env/__pycache__``). On a fresh clone that first use costs about a minute of
CPU, and it falls wherever the first step is taken: inside a training run's clock, or in each
pytest worker at once. ``make``'s install step runs this module, so that every later process
loads the cache. It steps each kind of env the project builds once: the scalar env and
Gymnasium's vector env for both dampers, and the SB3 training stacks of ``make run``'s
recipe and of the generalist's, which compile specialisations of their own; nothing is
trained or written but the cache.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["compile_kernels"]


def compile_kernels(training_stacks: bool = True) -> float:
    """Step every env kind once (each compiled kernel then cached); returns the seconds.
    ``training_stacks=False``: the env's own kinds only (no torch, no SB3 imported)."""
    import gymnasium as gym

    import mr_suspension_env

    start = time.perf_counter()
    for kwargs in ({}, {"damper": "bouc_wen"}):
        env = gym.make(mr_suspension_env.ENV_ID, **kwargs)
        env.reset(seed=0)
        env.step(np.array([100.0], np.float32))
        env.close()
        envs = gym.make_vec(mr_suspension_env.ENV_ID, num_envs=2, **kwargs)
        envs.reset(seed=0)
        envs.step(np.full((2, 1), 100.0, np.float32))
        envs.close()
    if not training_stacks:
        return time.perf_counter() - start
    from agents.training.config import repo_path, resolve_config
    from agents.training.trainer import make_env

    # the training stacks of make run's recipe and of the generalist's (randomised cars),
    # built as train() builds them, with their own number of cars (a large batch of cars
    # takes kernels of its own)
    for conf in (None, repo_path("hyperparams/ppo_generalist.yml")):
        config = resolve_config("ppo", conf=conf)
        venv = make_env(config)
        venv.reset()
        venv.step(np.zeros((config["n_envs"], 1), np.float32))
        venv.close()
    return time.perf_counter() - start


def main() -> None:
    print(f"physics kernels compiled (or loaded from numba's cache) in {compile_kernels():.0f} s")


if __name__ == "__main__":
    main()
