"""Optuna search over PPO hyperparameters, the teacher's gains and the training reward weights.

The objective is always the mean return under the env's *default* reward on validation roads
(seeds ``VALIDATION_SEED`` …, disjoint from training seeds' use and from the evaluation seeds),
so trials that train with other reward weights are still compared on one scale.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from .evaluate import EVAL_SEED, evaluate
from .training import resolve_config, train

__all__ = ["VALIDATION_SEED", "sample_overrides", "tune"]

VALIDATION_SEED = 2_000
assert VALIDATION_SEED + 1_000 < EVAL_SEED


def sample_overrides(trial) -> tuple[dict[str, Any], dict[str, Any]]:
    """(hyperparameter overrides, env kwargs) for one Optuna trial."""
    hp = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-4, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.9, 0.95, 0.98, 0.99]),
        "n_epochs": trial.suggest_int("n_epochs", 3, 10),
        "clip_range": trial.suggest_float("clip_range", 0.05, 0.3),
        "gae_lambda": trial.suggest_float("gae_lambda", 0.5, 0.99),
        "policy_kwargs": {
            "net_arch": [64, 64],
            "log_std_init": trial.suggest_float("log_std_init", -5.0, -1.0),
        },
        "pretrain": {
            "teacher": "clipped_lqr",
            "teacher_kwargs": {
                "q_susp_defl": trial.suggest_float("teacher_q_susp_defl", 1.0, 4.0),
                "r_force": trial.suggest_float("teacher_r_force", 0.5, 5.0, log=True),
            },
            "samples": 160_000,
            "epochs": 10,
            "critic_warmup": 50_000,
        },
    }
    env_kwargs = {
        "reward_weights": {
            "comfort": 1.0,
            "road_holding": trial.suggest_float("w_road_holding", 0.5, 2.0),
            "travel": trial.suggest_float("w_travel", 0.5, 3.0),
        }
    }
    return hp, env_kwargs


def _objective(trial, timesteps: int, seed: int, n_roads: int) -> float:
    hp, env_kwargs = sample_overrides(trial)
    config = resolve_config("ppo", seed=seed, timesteps=timesteps, env_kwargs=env_kwargs,
                            overrides=hp)  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        policy, _ = train(config, Path(tmp), progress_bar=False, tensorboard=False)
        # default reward, validation roads: the same yardstick for every trial
        score = evaluate(policy, n_roads=n_roads, seed=VALIDATION_SEED)
    for key in ("rms_body_acc", "rms_tire_load", "rms_susp_defl"):
        trial.set_user_attr(key, score[key])
    return score["mean_return"]


def tune(
    n_trials: int,
    storage: str | None,
    study_name: str = "mrquartercar-ppo",
    trial_timesteps: int = 300_000,
    seed: int = 0,
    n_roads: int = 20,
):
    """Run (or join) the study ``study_name`` in ``storage`` (any SQLAlchemy URL; ``None`` for
    in memory) for ``n_trials`` trials; returns the study."""
    import optuna

    if storage and storage.startswith("sqlite:///"):
        Path(storage.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    study = optuna.create_study(
        study_name=study_name,
        storage=storage,
        direction="maximize",
        load_if_exists=True,
        sampler=optuna.samplers.TPESampler(seed=seed),
    )
    study.optimize(lambda t: _objective(t, trial_timesteps, seed, n_roads), n_trials=n_trials)
    best = study.best_trial
    print(f"best trial {best.number}: mean return {best.value:.1f} (validation roads)")
    for k, v in best.params.items():
        print(f"  {k}: {v}")
    return study
