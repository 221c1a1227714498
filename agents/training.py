"""Training pipeline: resolved configs, SB3 PPO/SAC on the batched env, atomic checkpoints and
resume, saving and loading runs. ``train.py`` is the thin command line over this module.

Hyperparameters live in ``hyperparams/<algo>.yml`` in rl-baselines3-zoo's format (the zoo loads
the same file); the project's own settings, which the zoo does not know (checkpointing, the
validation learning curve, the behaviour-cloning warm start), sit under the file's
``project:`` key.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import inspect
import math
import os
import pickle
import shutil
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mr_suspension_env import ENV_ID

from .sb3 import OBSERVATIONS, LearnedPolicy, Randomization, YieldForceMap, make_sb3_vec_env

__all__ = [
    "HYPERPARAMS_DIR",
    "PRETRAINED_DIR",
    "SHIPPED",
    "TRAINING_SEED_LIMIT",
    "UserError",
    "check_env_kwargs",
    "load_hyperparams",
    "load_policy",
    "load_pretrained",
    "load_run_config",
    "resolve_config",
    "train",
]

REPO_ROOT = Path(__file__).resolve().parent.parent
HYPERPARAMS_DIR = REPO_ROOT / "hyperparams"
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
# Training seeds stay below the evaluation seeds (agents.evaluate.EVAL_SEED = 10 000 and up).
TRAINING_SEED_LIMIT = 10_000
ALGOS = ("ppo", "sac")
# The zoo's wrapper entries train.py understands, and the map each one means.
_WRAPPER_MODES = {
    "mr_suspension_env.wrappers.ForceMapAction": "force",
    "mr_suspension_env.wrappers.DampingMapAction": "damping",
    "mr_suspension_env.wrappers.SkyhookMapAction": "skyhook",
    "mr_suspension_env.wrappers.YieldForceAction": None,
}
_OBS_WRAPPERS = {"mr_suspension_env.wrappers.ScaleFreeObservation": "scale_free"}
# Keys of a hyperparameter entry that are not the algorithm's constructor arguments.
_PIPELINE_KEYS = (
    "policy",
    "n_timesteps",
    "n_envs",
    "normalize",
    "force_map",
    "checkpoint_freq",
    "checkpoint_seconds",
    "eval_freq",
    "eval_roads",
    "randomize",
    "observation",
    "pretrain",
    "env_kwargs",
)
# Wall-clock interval between checkpoints whatever checkpoint_freq says, so that a killed run
# loses at most this much work.
DEFAULT_CHECKPOINT_SECONDS = 120.0
# Validation roads of each learning-curve evaluation: few, so that an evaluation costs about a
# second (4 roads x 10 s) against minutes of training between two of them.
DEFAULT_EVAL_ROADS = 4
_RUN_FILES = ("config.yml", "model.zip", "vecnormalize.pkl", "checkpoints", "tb")


# Hyperparameters that may be rl-baselines3-zoo's ``lin_<value>`` string: a value annealed
# linearly from <value> at the start of the run to 0 at its end.
_SCHEDULES = ("learning_rate", "clip_range", "clip_range_vf")


def _schedule(key: str, value: Any):
    """``value``, or the :class:`LinearSchedule` that ``"lin_<value>"`` names (the zoo's
    spelling); :class:`UserError` naming ``key`` for any other string."""
    if not isinstance(value, str):
        return value
    from stable_baselines3.common.utils import LinearSchedule

    head, _, tail = value.partition("_")
    try:
        start = float(tail)
    except ValueError:
        start = float("nan")
    if head != "lin" or not (math.isfinite(start) and start > 0.0):
        try:
            float(value)
            hint = " (YAML reads 3e-4 as a string: write 3.0e-4)"
        except ValueError:
            hint = ""
        raise UserError(
            f"{key} must be a number or 'lin_<value>' with a finite value > 0 (linear "
            f"annealing to 0 over the run), got {value!r}{hint}"
        )
    return LinearSchedule(start, 0.0, 1.0)


class UserError(ValueError):
    """A mistake in what was asked for (unknown hyperparameter or env kwarg, a run folder that
    exists or does not, a corrupt run file). The message names the culprit and what is
    accepted; the command line prints it on one line and exits with status 2."""


def _algo_class(algo: str):
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


def _suggest(name: str, choices) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _from_wrappers(spec: Any, source: str) -> tuple[dict[str, Any], str]:
    """``(force_map, observation)`` of a zoo ``env_wrapper:`` entry: one of the package's
    action maps, optionally followed by its observation wrapper."""
    items = spec if isinstance(spec, list) else [spec]
    named = []
    for item in items:
        name, kwargs = next(iter(item.items())) if isinstance(item, dict) else (item, {})
        named.append((name, dict(kwargs or {})))
    actions = [(n, k) for n, k in named if n in _WRAPPER_MODES]
    observations = [(n, k) for n, k in named if n in _OBS_WRAPPERS]
    unknown = [n for n, _ in named if n not in _WRAPPER_MODES and n not in _OBS_WRAPPERS]
    if unknown:
        raise UserError(
            f"{source}: env_wrapper {unknown[0]!r} is not a wrapper train.py knows; "
            f"accepted: {sorted(_WRAPPER_MODES)} and then {sorted(_OBS_WRAPPERS)}"
        )
    if len(actions) != 1 or len(observations) > 1:
        raise UserError(
            f"{source}: env_wrapper must hold exactly one action-map wrapper and at most one "
            "observation wrapper"
        )
    if observations and named[0][0] in _OBS_WRAPPERS:
        raise UserError(
            f"{source}: env_wrapper: the observation wrapper must come after the action map "
            "(the map reads the raw relative velocity)"
        )
    name, fm = actions[0]
    if _WRAPPER_MODES[name] is not None:
        fm["mode"] = _WRAPPER_MODES[name]
    try:
        force_map = YieldForceMap(**fm).as_dict()
    except TypeError as e:
        raise UserError(f"{source}: env_wrapper {name}: {e}") from e
    if not observations:
        return force_map, "raw"
    name, kwargs = observations[0]
    unknown = sorted(set(kwargs) - {"command"})
    if unknown:
        raise UserError(f"{source}: env_wrapper {name}: unknown argument(s) {unknown}")
    observation = _OBS_WRAPPERS[name]
    return force_map, observation + "_command" if kwargs.get("command") else observation


def load_hyperparams(
    algo: str, env_id: str = ENV_ID, path: str | Path | None = None
) -> dict[str, Any]:
    """``hyperparams/<algo>.yml[env_id]`` (or ``path``'s) merged with its ``project:``
    settings; the zoo's ``env_wrapper`` entry becomes ``force_map`` (the pipeline applies the
    same map on its batched env)."""
    if algo not in ALGOS:
        raise UserError(f"algo must be one of {ALGOS}, got {algo!r}")
    path = HYPERPARAMS_DIR / f"{algo}.yml" if path is None else Path(path)
    try:
        with open(path) as f:
            table = yaml.safe_load(f)
    except OSError as e:
        raise UserError(f"hyperparameter file {path}: {e.strerror}") from e
    except yaml.YAMLError as e:
        raise UserError(f"hyperparameter file {path} is not valid YAML") from e
    if not isinstance(table, dict):
        raise UserError(f"hyperparameter file {path} must map env ids to settings")
    if env_id not in table:
        raise UserError(f"no hyperparameters for {env_id!r} in {path}")
    hp = copy.deepcopy(table[env_id])
    if "env_wrapper" in hp:
        hp["force_map"], hp["observation"] = _from_wrappers(hp.pop("env_wrapper"), str(path))
    hp.update(copy.deepcopy(((table.get("project") or {}).get(env_id)) or {}))
    return hp


def _algo_keys(algo: str) -> set[str]:
    params = inspect.signature(_algo_class(algo).__init__).parameters
    # the pipeline sets these itself (seed from --seed, cpu, quiet, its own log folder)
    own = (
        "self",
        "env",
        "policy",
        "_init_setup_model",
        "seed",
        "device",
        "verbose",
        "tensorboard_log",
    )
    return {k for k in params if k not in own}


def check_hyperparams(algo: str, hp: dict[str, Any]) -> None:
    """Refuse keys the pipeline and the algorithm do not know, naming the accepted ones."""
    accepted = _algo_keys(algo) | set(_PIPELINE_KEYS)
    for key in hp:
        if key not in accepted:
            raise UserError(
                f"unknown hyperparameter {key!r} for {algo}{_suggest(key, accepted)}; "
                f"accepted: {', '.join(sorted(accepted))}"
            )
    nested = {
        "pretrain": set(inspect.signature(behaviour_clone).parameters)
        - {"model", "venv", "force_map", "progress"},
        "force_map": {"cap", "exponent", "mode"},
        "randomize": {f.name for f in dataclasses.fields(Randomization)},
    }
    for top, keys in nested.items():
        value = hp.get(top) or {}
        if top == "randomize" and value is True:
            continue
        if not isinstance(value, dict):
            raise UserError(f"hyperparameter {top!r} must be a mapping, got {value!r}")
        for key in value:
            if key not in keys:
                raise UserError(
                    f"unknown hyperparameter {top}.{key!r}{_suggest(key, keys)}; "
                    f"accepted: {', '.join(sorted(keys))}"
                )


def check_env_kwargs(env_kwargs: dict[str, Any]) -> None:
    """Refuse unknown env kwargs (naming the accepted ones) and values the env refuses."""
    import gymnasium as gym

    from mr_suspension_env.env import EnvConfig

    accepted = {f.name for f in dataclasses.fields(EnvConfig)}
    for key in env_kwargs:
        if key not in accepted:
            raise UserError(
                f"unknown env kwarg {key!r}{_suggest(key, accepted)}; "
                f"accepted: {', '.join(sorted(accepted))}"
            )
    try:
        gym.make(ENV_ID, **env_kwargs).close()
    except (TypeError, ValueError) as e:
        raise UserError(f"env kwargs {env_kwargs}: {e}") from e


def resolve_config(
    algo: str = "ppo",
    seed: int = 0,
    timesteps: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    overrides: dict[str, Any] | None = None,
    conf: str | Path | None = None,
) -> dict[str, Any]:
    """Everything a run needs, as plain data (saved beside the model as ``config.yml``);
    hyperparameters from ``conf`` (default ``hyperparams/<algo>.yml``).

    Raises :class:`UserError` for unknown hyperparameters or env kwargs and bad values.
    """
    if not (0 <= int(seed) < TRAINING_SEED_LIMIT):
        raise UserError(
            f"seed must be in [0, {TRAINING_SEED_LIMIT}) (evaluation seeds start at "
            f"{TRAINING_SEED_LIMIT}), got {seed!r}"
        )
    hp = load_hyperparams(algo, path=conf)
    hp.update(overrides or {})
    check_hyperparams(algo, hp)
    for key in _SCHEDULES:
        if key in hp:
            _schedule(key, hp[key])
    if timesteps is not None:
        if int(timesteps) < 1:
            raise UserError(f"timesteps must be >= 1, got {timesteps!r}")
        hp["n_timesteps"] = int(timesteps)
    env_kw = dict(hp.pop("env_kwargs", {}) or {})
    env_kw.update(env_kwargs or {})
    check_env_kwargs(env_kw)
    force_map = dict(hp.pop("force_map", {}) or {})
    try:
        YieldForceMap(**force_map)
    except (TypeError, ValueError) as e:
        raise UserError(f"force_map {force_map}: {e}") from e
    checkpoint_freq = int(hp.pop("checkpoint_freq", 100_000))
    eval_freq = hp.pop("eval_freq", checkpoint_freq)
    eval_roads = hp.pop("eval_roads", DEFAULT_EVAL_ROADS)
    for key, value, low in (("eval_freq", eval_freq, 0), ("eval_roads", eval_roads, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise UserError(f"{key} must be an integer >= {low}, got {value!r}")
    observation = hp.pop("observation", "raw")
    if observation not in OBSERVATIONS:
        raise UserError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
    randomize = hp.pop("randomize", False)
    try:
        Randomization.from_config(randomize)
    except (TypeError, ValueError) as e:
        raise UserError(f"randomize {randomize}: {e}") from e
    return {
        "env_id": ENV_ID,
        "algo": algo,
        "seed": int(seed),
        "n_timesteps": int(hp.pop("n_timesteps")),
        "n_envs": int(hp.pop("n_envs")),
        "normalize": bool(hp.pop("normalize", True)),
        "force_map": force_map,
        "checkpoint_freq": checkpoint_freq,
        "checkpoint_seconds": float(hp.pop("checkpoint_seconds", DEFAULT_CHECKPOINT_SECONDS)),
        "eval_freq": eval_freq,
        "eval_roads": eval_roads,
        "randomize": randomize if isinstance(randomize, dict) else bool(randomize),
        "observation": observation,
        "pretrain": dict(hp.pop("pretrain", {}) or {}),
        "env_kwargs": env_kw,
        "algo_kwargs": hp,
    }


def load_run_config(run_dir: str | Path) -> dict[str, Any]:
    """A run's ``config.yml``, checked; :class:`UserError` naming the file if it is missing,
    truncated or not a run config."""
    path = Path(run_dir) / "config.yml"
    if not Path(run_dir).is_dir():
        raise UserError(f"run folder {run_dir} does not exist")
    if not path.is_file():
        raise UserError(f"{path} is missing: {run_dir} is not a run folder")
    try:
        config = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise UserError(f"{path} is corrupt: {type(e).__name__}: {_one_line(e)}") from e
    required = ("algo", "seed", "n_timesteps", "n_envs", "force_map", "algo_kwargs")
    missing = [k for k in required if not isinstance(config, dict) or k not in config]
    if missing:
        raise UserError(f"{path} is not a run config (missing {', '.join(missing)})")
    if config["algo"] not in ALGOS:
        raise UserError(f"{path}: algo must be one of {ALGOS}, got {config['algo']!r}")
    return config


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())[:300]


def _make_env(config: dict[str, Any]):
    gamma = config["algo_kwargs"].get("gamma", 0.99)
    return make_sb3_vec_env(
        config["n_envs"],
        seed=config["seed"],
        env_kwargs=config["env_kwargs"],
        force_map=YieldForceMap(**config["force_map"]),
        normalize=config["normalize"],
        gamma=gamma,
        randomize=Randomization.from_config(config.get("randomize")),
        observation=config.get("observation", "raw"),
    )


# --- files written so that a kill at any instant leaves either the old or the new file -------


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` then fsync and rename over ``path`` (POSIX rename is atomic)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def _save_model(model, path: Path) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:  # a file object: SB3 would append ".zip" to a bare name
            model.save(f)

    _atomic_write(path, write)


def _save_pickle(obj, path: Path) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            pickle.dump(obj, f)

    _atomic_write(path, write)


def _save_replay_buffer(model, path: Path) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            model.save_replay_buffer(f)

    _atomic_write(path, write)


def _write_config(config: dict[str, Any], run_dir: Path) -> None:
    text = yaml.safe_dump(config, sort_keys=False)
    _atomic_write(run_dir / "config.yml", lambda tmp: tmp.write_text(text))


def _checkpoint_paths(ck_dir: Path, steps: int) -> dict[str, Path]:
    # SB3 CheckpointCallback's names, so tools that read its checkpoints read these
    return {
        "model": ck_dir / f"model_{steps}_steps.zip",
        "vecnormalize": ck_dir / f"model_vecnormalize_{steps}_steps.pkl",
        "replay_buffer": ck_dir / f"model_replay_buffer_{steps}_steps.pkl",
    }


def _checkpoint_steps(ck_dir: Path) -> list[int]:
    steps = []
    for p in ck_dir.glob("model_*_steps.zip"):
        middle = p.stem.removeprefix("model_").removesuffix("_steps")
        if middle.isdigit():
            steps.append(int(middle))
    return sorted(steps)


def _checkpoint_callback(run_dir: Path, every_steps: int, every_seconds: float, buffer: bool):
    from stable_baselines3.common.callbacks import BaseCallback

    class AtomicCheckpoint(BaseCallback):
        """Checkpoint at the start of a rollout (the model has just been updated, so a resumed
        run continues on the same rollout grid and ends on the same step count) once
        ``every_steps`` env steps have passed a multiple, or ``every_seconds`` of wall time
        since the last one, and at the end. Each file is written atomically and the model
        zip last, so a checkpoint whose zip exists is complete. Time-triggered checkpoints
        are pruned once two newer ones exist; step-multiple ones are kept."""

        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.saved: list[int] = []
            self._timed: list[int] = []

        def _on_training_start(self) -> None:
            self._last_steps = self.model.num_timesteps
            self._last_time = time.monotonic()

        def _on_rollout_start(self) -> None:
            n = self.model.num_timesteps
            if n == self._last_steps:
                return
            crossed = n // every_steps > self._last_steps // every_steps
            if crossed or time.monotonic() - self._last_time >= every_seconds:
                self.save(timed=not crossed)

        def _on_step(self) -> bool:
            return True

        def _on_training_end(self) -> None:
            if self.model.num_timesteps != self._last_steps:
                self.save(timed=False)

        def save(self, timed: bool) -> None:
            n = self.model.num_timesteps
            ck_dir = run_dir / "checkpoints"
            ck_dir.mkdir(parents=True, exist_ok=True)
            paths = _checkpoint_paths(ck_dir, n)
            venv = self.model.get_vec_normalize_env()
            if venv is not None:
                _save_pickle(venv, paths["vecnormalize"])
            if buffer:
                _save_replay_buffer(self.model, paths["replay_buffer"])
            _save_model(self.model, paths["model"])
            self._last_steps, self._last_time = n, time.monotonic()
            self.saved.append(n)
            newest_two = set(_checkpoint_steps(ck_dir)[-2:])
            for old in [s for s in self._timed if s not in newest_two]:
                for p in _checkpoint_paths(ck_dir, old).values():
                    p.unlink(missing_ok=True)
                self._timed.remove(old)
            if timed:
                self._timed.append(n)

    return AtomicCheckpoint()


def _load_checkpoint(run_dir: Path, steps: int, config: dict[str, Any], venv, algo_cls, tb):
    """(model, venv) from one checkpoint; raises on any corrupt or missing part."""
    from stable_baselines3.common.vec_env import VecNormalize

    paths = _checkpoint_paths(run_dir / "checkpoints", steps)
    if isinstance(venv, VecNormalize):
        venv = VecNormalize.load(str(paths["vecnormalize"]), venv.venv)
    model = algo_cls.load(str(paths["model"]), env=venv, device="cpu", tensorboard_log=tb)
    if config["algo"] == "sac":  # off-policy: continuing needs the replay buffer
        model.load_replay_buffer(str(paths["replay_buffer"]))
    return model, venv


def _check_run_dir(run_dir: Path, resume: bool, overwrite: bool) -> None:
    if resume and overwrite:
        raise UserError("--resume and --overwrite exclude each other")
    if resume or not run_dir.exists():
        return
    if not run_dir.is_dir():
        raise UserError(f"run folder {run_dir} exists and is not a folder")
    content = sorted(p.name for p in run_dir.iterdir())
    if not content:
        return
    if not overwrite:
        raise UserError(
            f"run folder {run_dir} already exists (holds {', '.join(content[:5])}"
            f"{', ...' if len(content) > 5 else ''}); pass --resume to continue it, "
            "--overwrite to replace it, or another --run-dir"
        )
    foreign = [
        name
        for name in content
        if name not in _RUN_FILES and not name.endswith((".csv", ".json", ".txt", ".md", ".png"))
    ]
    if not (run_dir / "config.yml").is_file() or foreign:
        raise UserError(
            f"refusing to overwrite {run_dir}: it does not look like a run folder "
            f"(no config.yml, or files train.py does not write: {', '.join(foreign[:5])})"
        )


def train(
    config: dict[str, Any],
    run_dir: str | Path,
    resume: bool = False,
    progress_bar: bool = True,
    tensorboard: bool = True,
    overwrite: bool = False,
    log: Callable[[str], None] = print,
):
    """Train ``config`` into ``run_dir`` (model.zip, vecnormalize.pkl, config.yml, TensorBoard
    logs, checkpoints, learning_curve.csv).

    ``progress_bar`` shows one bar over the whole run, the behaviour-cloning phases included
    (:class:`agents.callbacks.RunProgress`). Unless ``config["eval_freq"]`` is 0, the policy
    is scored on ``config["eval_roads"]`` validation roads at the start, every ``eval_freq``
    steps and at the end, against sky-hook (:class:`agents.callbacks.BenchmarkCallback`):
    TensorBoard ``benchmark/*`` and ``run_dir/learning_curve.csv``.

    A run folder that exists and is not empty is refused unless ``resume`` (continue from its
    newest *valid* checkpoint, falling back past corrupt ones) or ``overwrite`` (replace it;
    only a folder that looks like a run folder is deleted). The environment and the model are
    built before anything is written, so a bad configuration leaves no folder behind.

    Returns ``(policy, seconds)``: a :class:`LearnedPolicy` and the training wall time.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    one_torch_thread()
    run_dir = Path(run_dir)
    _check_run_dir(run_dir, resume, overwrite)
    algo_cls = _algo_class(config["algo"])
    tb = str(run_dir / "tb") if tensorboard else None
    kwargs = dict(config["algo_kwargs"])
    policy = kwargs.pop("policy", "MlpPolicy")
    for key in _SCHEDULES:  # config.yml keeps the string; the model gets the schedule
        if key in kwargs:
            kwargs[key] = _schedule(key, kwargs[key])
    try:
        venv = _make_env(config)
    except (TypeError, ValueError) as e:
        raise UserError(f"cannot build the training env: {_one_line(e)}") from e
    model = None
    if resume:
        ck_dir = run_dir / "checkpoints"
        for steps in reversed(_checkpoint_steps(ck_dir)):
            try:
                model, venv = _load_checkpoint(run_dir, steps, config, venv, algo_cls, tb)
            except Exception as e:  # any unreadable part: fall back to the previous one
                log(
                    f"skipping checkpoint {ck_dir}/model_{steps}_steps.zip: "
                    f"{type(e).__name__}: {_one_line(e)}"
                )
                continue
            log(
                f"resuming from {ck_dir}/model_{steps}_steps.zip "
                f"({model.num_timesteps} of {config['n_timesteps']} steps done)"
            )
            break
        else:
            log(f"no valid checkpoint in {ck_dir}: starting from step 0")
    if model is None:
        try:
            model = algo_cls(
                policy,
                venv,
                seed=config["seed"],
                device="cpu",
                verbose=0,
                tensorboard_log=tb,
                **kwargs,
            )
        except (TypeError, ValueError, AssertionError) as e:
            venv.close()
            raise UserError(f"invalid {config['algo']} hyperparameters: {_one_line(e)}") from e
        if config.get("pretrain") and config["algo"] != "ppo":
            venv.close()
            raise UserError("pretrain (behaviour cloning) is implemented for ppo only")
    if overwrite and run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    _write_config(config, run_dir)
    fresh = model.num_timesteps == 0
    force_map = YieldForceMap(**config["force_map"])
    progress = _run_progress(model, config, fresh) if progress_bar else None
    try:
        if fresh and config.get("pretrain"):
            behaviour_clone(model, venv, force_map, **config["pretrain"], progress=progress)
        remaining = config["n_timesteps"] - model.num_timesteps
        start = time.perf_counter()
        if remaining > 0:
            model.learn(
                remaining,
                callback=_learn_callbacks(config, run_dir, force_map, progress),
                reset_num_timesteps=fresh and not config.get("pretrain"),
                tb_log_name=config["algo"],
            )
        seconds = time.perf_counter() - start
    finally:
        if progress is not None:
            progress.close()
    if isinstance(venv, VecNormalize):
        _save_pickle(venv, run_dir / "vecnormalize.pkl")
    _save_model(model, run_dir / "model.zip")
    venv.close()
    return load_policy(run_dir), seconds


def _learn_callbacks(config: dict[str, Any], run_dir: Path, force_map: YieldForceMap, progress):
    """Checkpoints, the validation learning curve (unless ``eval_freq`` is 0) and the
    progress bar, in that order: a checkpoint and an evaluation at the same step see the same
    model."""
    from stable_baselines3.common.callbacks import CallbackList

    from .callbacks import BenchmarkCallback, ProgressCallback

    callbacks = [
        _checkpoint_callback(
            run_dir,
            max(int(config["checkpoint_freq"]), 1),
            float(config.get("checkpoint_seconds", DEFAULT_CHECKPOINT_SECONDS)),
            buffer=config["algo"] == "sac",
        )
    ]
    eval_freq = int(config.get("eval_freq", config["checkpoint_freq"]))
    if eval_freq > 0:
        # the env's default reward (the benchmark's yardstick) in the training scenario
        scenario = {k: v for k, v in config["env_kwargs"].items() if k != "reward_weights"}
        callbacks.append(
            BenchmarkCallback(
                eval_freq,
                force_map,
                n_roads=int(config.get("eval_roads", DEFAULT_EVAL_ROADS)),
                env_kwargs=scenario,
                csv_path=run_dir / "learning_curve.csv",
                observation=config.get("observation", "raw"),
            )
        )
    if progress is not None:
        callbacks.append(ProgressCallback(progress, config["algo"]))
    return CallbackList(callbacks)


def _run_progress(model, config: dict[str, Any], fresh: bool):
    """The run's one progress bar: its total counts every phase still to come and those a
    resumed run has already done (its start)."""
    from .callbacks import RunProgress, planned_timesteps

    done = model.num_timesteps
    bc_steps = 0
    pretrain = config.get("pretrain") or {}
    if pretrain:
        defaults = {k: p.default for k, p in inspect.signature(behaviour_clone).parameters.items()}
        opts = {**defaults, **pretrain}
        rollout = max(1, int(opts["samples"]) // model.n_envs) * model.n_envs
        bc_steps = rollout * (1 + int(opts["epochs"]))  # the teacher's rollout, then the fits
        if fresh and int(opts["critic_warmup"]) > 0:
            done = planned_timesteps(model, 0, int(opts["critic_warmup"]))
    final = planned_timesteps(model, done, config["n_timesteps"])
    initial = 0 if fresh else bc_steps + model.num_timesteps
    return RunProgress(bc_steps + final, initial)


def _teacher(name: str, kwargs: dict[str, Any]):
    from . import baselines

    classes = {
        "clipped_lqr": baselines.ClippedLQR,
        "skyhook": baselines.Skyhook,
        "sh_add": baselines.SHADD,
        "hybrid": baselines.Hybrid,
    }
    if name not in classes:
        raise ValueError(f"pretrain teacher must be one of {sorted(classes)}, got {name!r}")
    return classes[name](**kwargs)


def behaviour_clone(
    model,
    venv,
    force_map: YieldForceMap,
    teacher: str = "clipped_lqr",
    teacher_kwargs: dict[str, Any] | None = None,
    samples: int = 320_000,
    epochs: int = 15,
    critic_warmup: int = 100_000,
    learning_rate: float = 1e-3,
    progress=None,
) -> dict[str, float]:
    """Warm-start a PPO actor by imitating a hand-written controller, then fit the critic.

    Why: PPO from scratch on this task collapses to "do nothing" (the exploration noise of
    a random yield force costs more comfort than any law gains; measured in the README), so
    the actor is first regressed onto the teacher's actions, mapped into the policy's output
    space by ``force_map.to_action``, on ``samples`` transitions of the teacher driving the
    training envs. Then ``critic_warmup`` PPO steps train the value function with the actor
    frozen, so the first policy updates see a sensible advantage. Returns the final BC loss.
    ``progress`` (an :class:`agents.callbacks.RunProgress`) follows all three phases.
    """
    import torch as th
    from stable_baselines3.common.vec_env import VecNormalize

    teacher_policy = _teacher(teacher, dict(teacher_kwargs or {}))
    normalized = isinstance(venv, VecNormalize)

    def advance(phase: str, steps: int) -> None:
        if progress is not None:
            progress.phase(phase)
            progress.advance(steps)

    obs = venv.reset()
    raw_obs, targets = [], []
    for _ in range(max(1, samples // venv.num_envs)):
        raw = venv.get_original_obs() if normalized else obs  # the teacher needs raw obs
        force, _ = teacher_policy.predict(raw)
        action = force_map.to_action(np.asarray(force).reshape(-1), raw)
        raw_obs.append(raw.copy())
        targets.append(action)
        obs = venv.step(action[:, None].astype(np.float32))[0]
        advance(f"{teacher} rollouts", venv.num_envs)
    raw_obs = np.concatenate(raw_obs)
    x = np.asarray(venv.normalize_obs(raw_obs) if normalized else raw_obs)
    X = th.as_tensor(x, dtype=th.float32)
    Y = th.as_tensor(np.concatenate(targets), dtype=th.float32)[:, None]
    pol = model.policy
    actor = [
        *pol.features_extractor.parameters(),
        *pol.mlp_extractor.policy_net.parameters(),
        *pol.action_net.parameters(),
    ]
    opt = th.optim.Adam(actor, lr=learning_rate)
    gen = th.Generator().manual_seed(int(model.seed or 0))
    loss_value = float("nan")
    for epoch in range(epochs):
        perm = th.randperm(len(X), generator=gen)
        total = 0.0
        for i in range(0, len(X), 1024):
            idx = perm[i : i + 1024]
            latent = pol.mlp_extractor.forward_actor(
                pol.extract_features(X[idx], pol.pi_features_extractor)
            )
            loss = ((pol.action_net(latent) - Y[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
            advance(f"behaviour cloning, epoch {epoch + 1}/{epochs}", len(idx))
        loss_value = total / len(X)
    frozen = [*actor, pol.log_std]
    for p in frozen:
        p.requires_grad_(False)
    if critic_warmup > 0:
        from .callbacks import ProgressCallback

        model.learn(
            critic_warmup,
            callback=None if progress is None else ProgressCallback(progress, "critic warm-up"),
            reset_num_timesteps=True,
            tb_log_name="critic_warmup",
        )
    for p in frozen:
        p.requires_grad_(True)
    return {"bc_loss": loss_value, "samples": len(X)}


def one_torch_thread() -> None:
    """Run torch on one thread (``torch.set_num_threads(1)``), as training and the command
    line do. The networks are tiny: two threads made SB3 training 20-90x slower on 2 cores,
    and two evaluations at once, each with torch's default two threads, took 311 s each
    against 23 s alone (``benchmarks.generalist``, one checkpoint)."""
    import torch

    torch.set_num_threads(1)


def load_policy(run_dir: str | Path) -> LearnedPolicy:
    """The trained policy in ``run_dir`` (model.zip, config.yml, optional vecnormalize.pkl)
    behind the ``predict`` protocol, taking raw observations and returning newtons.

    Raises :class:`UserError` naming the file when the folder, ``config.yml`` or
    ``model.zip`` is missing, or any of the three files is truncated or corrupt.
    """
    run_dir = Path(run_dir)
    config = load_run_config(run_dir)
    model_path = run_dir / "model.zip"
    if not model_path.is_file():
        raise UserError(f"{model_path} is missing (train it, or --resume the run)")
    try:
        if not zipfile.is_zipfile(model_path):
            raise ValueError("not a zip archive")
        model = _algo_class(config["algo"]).load(str(model_path), device="cpu")
    except Exception as e:  # SB3 raises AssertionError, KeyError, BadZipFile, ... on bad files
        raise UserError(
            f"{model_path} is corrupt or truncated: {type(e).__name__}: {_one_line(e)}"
        ) from e
    try:
        force_map = YieldForceMap(**config["force_map"])
    except (TypeError, ValueError) as e:
        raise UserError(f"{run_dir / 'config.yml'}: force_map: {e}") from e
    observation = config.get("observation", "raw")
    if observation not in OBSERVATIONS:
        raise UserError(f"{run_dir / 'config.yml'}: observation must be one of {OBSERVATIONS}")
    stats = run_dir / "vecnormalize.pkl"
    if not stats.exists():
        policy = LearnedPolicy.from_vec_normalize(model, None, force_map, observation)
        policy.env_kwargs = _run_kwargs(config)
        return policy
    # VecNormalize.load needs a live env; the statistics are all the policy needs.
    try:
        with open(stats, "rb") as f:
            venv = pickle.load(f)
        if not hasattr(venv, "obs_rms"):
            raise ValueError(f"holds a {type(venv).__name__}, not VecNormalize statistics")
    except Exception as e:  # truncated pickles raise EOFError, UnpicklingError, ...
        raise UserError(
            f"{stats} is corrupt or truncated: {type(e).__name__}: {_one_line(e)}"
        ) from e
    policy = LearnedPolicy.from_vec_normalize(model, venv, force_map, observation)
    policy.env_kwargs = _run_kwargs(config)
    return policy


# env settings that change what a policy observes or how often it acts: a policy trained with
# them must be run with them (reward weights and domain randomisation are training-only)
_RUN_KWARGS = ("preview_distance", "preview_points", "control_dt")


def _run_kwargs(config: dict[str, Any]) -> dict[str, Any]:
    env_kwargs = config.get("env_kwargs") or {}
    return {k: env_kwargs[k] for k in _RUN_KWARGS if k in env_kwargs}


SHIPPED = ("generalist", "specialist", "preview")


def load_pretrained(name: str = "generalist") -> LearnedPolicy:
    """A shipped policy (``agents/pretrained/<name>``): raw observations in, yield forces (N)
    out. ``policy.env_kwargs`` holds the env settings it must be run with (``{}`` unless it
    reads a road preview).

    ``"generalist"`` (the default): trained with domain randomisation, for any road class,
    speed, car and damper of the robustness and sim-to-real tables. ``"specialist"``: the
    earlier SAC policy, trained on class C at 20 m/s only.
    """
    if name not in SHIPPED:
        raise ValueError(f"name must be one of {SHIPPED}, got {name!r}")
    run_dir = PRETRAINED_DIR / name
    if not (run_dir / "model.zip").exists():
        raise FileNotFoundError(
            f"no shipped {name} policy in {run_dir}; train one with `python train.py` and "
            "copy its run directory there (see README)"
        )
    return load_policy(run_dir)
