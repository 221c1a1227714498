"""Optuna search over PPO hyperparameters, the teacher's gains and the training reward weights.

The objective is always the mean return under the env's *default* reward on validation roads
(seeds ``VALIDATION_SEED`` …, :mod:`agents.seeds`), so trials that train with other reward
weights are still compared on one scale.

Several workers (processes or machines) share one study by pointing at one storage URL. Each
worker draws its own sampler seed (recorded in its trials), and trial ``k`` trains with seed
``seed + k`` (wrapped to stay a training seed, :func:`trial_seed`), so N workers of k trials
add N·k distinct trials instead of repeating one worker's.
"""

from __future__ import annotations

import copy
import os
import random
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

from agents import seeds
from agents.errors import UserError
from agents.evaluation.episodes import evaluate
from agents.evaluation.tables import CORE_METRICS
from agents.seeds import VALIDATION_SEED
from agents.training.config import resolve_config
from agents.training.trainer import train

# VALIDATION_SEED is re-exported: selection scripts import it from agents.training.tuning
__all__ = [
    "VALIDATION_SEED",
    "open_study",
    "sample_overrides",
    "storage_url",
    "trial_seed",
    "tune",
]


def trial_seed(seed: int, trial: int, n_envs: int) -> int:
    """The training seed of trial ``trial``: ``seed + trial``, wrapped so that the trial's
    ``n_envs`` cars stay on training roads however many trials a shared study runs."""
    first = seeds.check("training", seed, n_envs)
    return seeds.check(
        "training", (first + trial) % (seeds.TRAINING_SEED_LIMIT - n_envs + 1), n_envs
    )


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


def _merge(base: dict[str, Any], fixed: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in fixed.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _objective(trial, timesteps, seed, n_roads, fixed, fixed_env) -> float:
    hp, env_kwargs = sample_overrides(trial)
    hp = _merge(hp, fixed)
    env_kwargs = _merge(env_kwargs, fixed_env)
    config = resolve_config(
        "ppo", seed=seed, timesteps=timesteps, env_kwargs=env_kwargs, overrides=hp
    )
    config["seed"] = trial_seed(seed, trial.number, config["n_envs"])
    # the trial is scored below on its final policy: no learning curve (nor best/) in a
    # folder that is thrown away, nor a scoring process started for one
    config.update(eval_freq=0, keep_best=False)
    trial.set_user_attr("train_seed", config["seed"])
    with tempfile.TemporaryDirectory() as tmp:
        policy, _ = train(config, Path(tmp), progress_bar=False, tensorboard=False)
        # default reward, validation roads: the same yardstick for every trial (fixed env
        # settings such as the episode length apply, fixed reward weights do not)
        scenario = {k: v for k, v in fixed_env.items() if k != "reward_weights"}
        score = evaluate(policy, n_roads=n_roads, seed=VALIDATION_SEED, **scenario)
    for key in CORE_METRICS:
        trial.set_user_attr(key, score[key])
    return score["mean_return"]


def storage_url(storage: str | None) -> str | None:
    """``storage`` with a driver SQLAlchemy can load: a bare ``postgresql://`` means
    psycopg2 to SQLAlchemy, and the tune extra ships psycopg (3)."""
    if storage and storage.startswith(("postgresql://", "postgres://")):
        try:
            import psycopg2  # noqa: F401
        except ImportError:
            return "postgresql+psycopg://" + storage.split("://", 1)[1]
    return storage


def open_study(storage: str | None, study_name: str, sampler, attempts: int = 20):
    """Create or join ``study_name``; safe when several workers start at once.

    Two workers on a fresh database race to create the schema and the study (on SQLite the
    loser saw ``table studies already exists``); every such failure is retried after a short
    random pause, by which time the winner has created what was missing.
    """
    import optuna
    import sqlalchemy.exc

    url = storage_url(storage)
    if url and url.startswith("sqlite:///"):
        Path(url.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    rng = random.Random()
    for attempt in range(attempts):
        try:
            if url is None:
                store = None
            else:
                # SQLite: wait for the other worker's write lock instead of failing at once
                engine_kwargs = (
                    {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}
                )
                store = optuna.storages.RDBStorage(url, engine_kwargs=engine_kwargs)
            return optuna.create_study(
                study_name=study_name,
                storage=store,
                direction="maximize",
                load_if_exists=True,
                sampler=sampler,
            )
        except (
            sqlalchemy.exc.OperationalError,
            sqlalchemy.exc.IntegrityError,
            sqlalchemy.exc.ProgrammingError,
            optuna.exceptions.DuplicatedStudyError,
        ) as e:
            if attempt == attempts - 1:
                raise
            if isinstance(e, sqlalchemy.exc.OperationalError) and "could not connect" in str(e):
                raise UserError(f"--storage {storage}: cannot connect ({e.orig})") from e
            time.sleep(0.05 + 0.2 * rng.random())
        except ImportError as e:
            raise UserError(
                f"--storage {storage}: {e}; PostgreSQL needs the tune extra "
                "(pip install 'mr_suspension_env[tune]')"
            ) from e
    raise AssertionError("unreachable")


def tune(
    n_trials: int,
    storage: str | None,
    study_name: str = "mrquartercar-ppo",
    trial_timesteps: int = 300_000,
    seed: int = 0,
    n_roads: int = 20,
    sampler_seed: int | None = None,
    fixed: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
):
    """Run (or join) the study ``study_name`` in ``storage`` (any SQLAlchemy URL; ``None`` for
    in memory) for ``n_trials`` trials of this worker; returns the study.

    ``sampler_seed`` seeds this worker's TPE sampler (``None``: drawn from the OS, so that
    workers differ); it is recorded in every trial as the user attribute ``sampler_seed``,
    with ``worker`` (host:pid). ``fixed`` hyperparameters and ``env_kwargs`` are applied over
    the sampled ones in every trial.
    """
    import optuna

    if sampler_seed is None:
        sampler_seed = int.from_bytes(os.urandom(4), "little") % (2**31)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    fixed, env_kwargs = dict(fixed or {}), dict(env_kwargs or {})
    # refuse unknown fixed keys and seeds outside their ranges before any trial is created in
    # a shared study
    seeds.check("validation", VALIDATION_SEED, n_roads, name="n_roads")
    resolve_config(
        "ppo", seed=seed, timesteps=trial_timesteps, env_kwargs=env_kwargs, overrides=fixed
    )
    study = open_study(storage, study_name, optuna.samplers.TPESampler(seed=sampler_seed))

    def objective(trial):
        trial.set_user_attr("sampler_seed", sampler_seed)
        trial.set_user_attr("worker", worker)
        return _objective(trial, trial_timesteps, seed, n_roads, fixed, env_kwargs)

    print(f"worker {worker}: study {study_name!r}, sampler seed {sampler_seed}")
    study.optimize(objective, n_trials=n_trials)
    best = study.best_trial
    print(f"best trial {best.number}: mean return {best.value:.1f} (validation roads)")
    for k, v in best.params.items():
        print(f"  {k}: {v}")
    return study
