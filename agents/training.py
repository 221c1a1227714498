"""Training pipeline: resolved configs, SB3 PPO/SAC on the batched env, checkpoints and resume,
saving and loading runs. ``train.py`` is the thin command line over this module."""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from mr_suspension_env import ENV_ID

from .sb3 import LearnedPolicy, Randomization, YieldForceMap, make_sb3_vec_env

__all__ = [
    "HYPERPARAMS_DIR",
    "PRETRAINED_DIR",
    "TRAINING_SEED_LIMIT",
    "load_hyperparams",
    "load_policy",
    "load_pretrained",
    "resolve_config",
    "train",
]

REPO_ROOT = Path(__file__).resolve().parent.parent
HYPERPARAMS_DIR = REPO_ROOT / "hyperparams"
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
# Training seeds stay below the evaluation seeds (agents.evaluate.EVAL_SEED = 10 000 and up).
TRAINING_SEED_LIMIT = 10_000
_ALGOS = ("ppo", "sac")


def _algo_class(algo: str):
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


def load_hyperparams(algo: str, env_id: str = ENV_ID) -> dict[str, Any]:
    """The rl-baselines3-zoo style entry ``hyperparams/<algo>.yml[env_id]``."""
    if algo not in _ALGOS:
        raise ValueError(f"algo must be one of {_ALGOS}, got {algo!r}")
    with open(HYPERPARAMS_DIR / f"{algo}.yml") as f:
        table = yaml.safe_load(f)
    if env_id not in table:
        raise ValueError(f"no hyperparameters for {env_id!r} in {algo}.yml")
    return copy.deepcopy(table[env_id])


def resolve_config(
    algo: str = "ppo",
    seed: int = 0,
    timesteps: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Everything a run needs, as plain data (saved beside the model as ``config.yml``)."""
    if not (0 <= int(seed) < TRAINING_SEED_LIMIT):
        raise ValueError(
            f"seed must be in [0, {TRAINING_SEED_LIMIT}) (evaluation seeds start at "
            f"{TRAINING_SEED_LIMIT}), got {seed!r}"
        )
    hp = load_hyperparams(algo)
    hp.update(overrides or {})
    if timesteps is not None:
        if int(timesteps) < 1:
            raise ValueError(f"timesteps must be >= 1, got {timesteps!r}")
        hp["n_timesteps"] = int(timesteps)
    env_kw = dict(hp.pop("env_kwargs", {}) or {})
    env_kw.update(env_kwargs or {})
    return {
        "env_id": ENV_ID,
        "algo": algo,
        "seed": int(seed),
        "n_timesteps": int(hp.pop("n_timesteps")),
        "n_envs": int(hp.pop("n_envs")),
        "normalize": bool(hp.pop("normalize", True)),
        "force_map": dict(hp.pop("force_map", {}) or {}),
        "checkpoint_freq": int(hp.pop("checkpoint_freq", 100_000)),
        "randomize": bool(hp.pop("randomize", False)),
        "pretrain": dict(hp.pop("pretrain", {}) or {}),
        "env_kwargs": env_kw,
        "algo_kwargs": hp,
    }


def _make_env(config: dict[str, Any]):
    gamma = config["algo_kwargs"].get("gamma", 0.99)
    return make_sb3_vec_env(
        config["n_envs"],
        seed=config["seed"],
        env_kwargs=config["env_kwargs"],
        force_map=YieldForceMap(**config["force_map"]),
        normalize=config["normalize"],
        gamma=gamma,
        randomize=Randomization() if config.get("randomize") else None,
    )


def _latest_checkpoint(run_dir: Path) -> tuple[Path, Path | None] | None:
    ckpts = sorted(
        (run_dir / "checkpoints").glob("model_*_steps.zip"),
        key=lambda p: int(p.stem.split("_")[-2]),
    )
    if not ckpts:
        return None
    last = ckpts[-1]
    steps = last.stem.split("_")[-2]
    stats = run_dir / "checkpoints" / f"model_vecnormalize_{steps}_steps.pkl"
    return last, (stats if stats.exists() else None)


def train(
    config: dict[str, Any],
    run_dir: str | Path,
    resume: bool = False,
    progress_bar: bool = True,
    tensorboard: bool = True,
):
    """Train ``config`` into ``run_dir`` (model.zip, vecnormalize.pkl, config.yml, TensorBoard
    logs, checkpoints). With ``resume``, continue from the newest checkpoint there.

    Returns ``(policy, seconds)``: a :class:`LearnedPolicy` and the training wall time.
    """
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)  # measured: 2 threads make SB3 20-90x slower on 2 cores
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / "config.yml", "w") as f:
        yaml.safe_dump(config, f, sort_keys=False)
    algo_cls = _algo_class(config["algo"])
    venv = _make_env(config)
    kwargs = dict(config["algo_kwargs"])
    policy = kwargs.pop("policy", "MlpPolicy")
    checkpoint = _latest_checkpoint(run_dir) if resume else None
    tb = str(run_dir / "tb") if tensorboard else None
    if checkpoint is not None:
        model_path, stats_path = checkpoint
        if stats_path is not None and isinstance(venv, VecNormalize):
            venv = VecNormalize.load(str(stats_path), venv.venv)
        model = algo_cls.load(str(model_path), env=venv, device="cpu", tensorboard_log=tb)
        steps = model_path.stem.split("_")[-2]
        buffer = run_dir / "checkpoints" / f"model_replay_buffer_{steps}_steps.pkl"
        if buffer.exists():
            model.load_replay_buffer(str(buffer))
    else:
        model = algo_cls(
            policy, venv, seed=config["seed"], device="cpu", verbose=0, tensorboard_log=tb,
            **kwargs,
        )  # fmt: skip
    if checkpoint is None and config.get("pretrain"):
        if config["algo"] != "ppo":
            raise ValueError("pretrain (behaviour cloning) is implemented for ppo only")
        behaviour_clone(model, venv, YieldForceMap(**config["force_map"]), **config["pretrain"])
    remaining = config["n_timesteps"] - model.num_timesteps
    callback = CheckpointCallback(
        save_freq=max(config["checkpoint_freq"] // config["n_envs"], 1),
        save_path=str(run_dir / "checkpoints"),
        name_prefix="model",
        save_vecnormalize=True,
        save_replay_buffer=config["algo"] == "sac",  # off-policy: resume needs the buffer
    )
    start = time.perf_counter()
    if remaining > 0:
        model.learn(
            remaining,
            callback=callback,
            progress_bar=progress_bar,
            reset_num_timesteps=checkpoint is None and not config.get("pretrain"),
            tb_log_name=config["algo"],
        )
    seconds = time.perf_counter() - start
    model.save(run_dir / "model.zip")
    if isinstance(venv, VecNormalize):
        venv.save(str(run_dir / "vecnormalize.pkl"))
    venv.close()
    return load_policy(run_dir), seconds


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
) -> dict[str, float]:
    """Warm-start a PPO actor by imitating a hand-written controller, then fit the critic.

    Why: PPO from scratch on this task collapses to "do nothing" (the exploration noise of
    a random yield force costs more comfort than any law gains; measured in the README), so
    the actor is first regressed onto the teacher's actions, mapped into the policy's output
    space by ``force_map.to_action``, on ``samples`` transitions of the teacher driving the
    training envs. Then ``critic_warmup`` PPO steps train the value function with the actor
    frozen, so the first policy updates see a sensible advantage. Returns the final BC loss.
    """
    import torch as th
    from stable_baselines3.common.vec_env import VecNormalize

    teacher_policy = _teacher(teacher, dict(teacher_kwargs or {}))
    normalized = isinstance(venv, VecNormalize)
    obs = venv.reset()
    raw_obs, targets = [], []
    for _ in range(max(1, samples // venv.num_envs)):
        raw = venv.get_original_obs() if normalized else obs  # the teacher needs raw obs
        force, _ = teacher_policy.predict(raw)
        action = force_map.to_action(np.asarray(force).reshape(-1), raw)
        raw_obs.append(raw.copy())
        targets.append(action)
        obs = venv.step(action[:, None].astype(np.float32))[0]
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
    for _ in range(epochs):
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
        loss_value = total / len(X)
    frozen = [*actor, pol.log_std]
    for p in frozen:
        p.requires_grad_(False)
    if critic_warmup > 0:
        model.learn(critic_warmup, reset_num_timesteps=True, tb_log_name="critic_warmup")
    for p in frozen:
        p.requires_grad_(True)
    return {"bc_loss": loss_value, "samples": len(X)}


def load_policy(run_dir: str | Path) -> LearnedPolicy:
    """The trained policy in ``run_dir`` (model.zip, config.yml, optional vecnormalize.pkl)
    behind the ``predict`` protocol, taking raw observations and returning newtons."""
    import pickle

    run_dir = Path(run_dir)
    with open(run_dir / "config.yml") as f:
        config = yaml.safe_load(f)
    model = _algo_class(config["algo"]).load(str(run_dir / "model.zip"), device="cpu")
    force_map = YieldForceMap(**config["force_map"])
    stats = run_dir / "vecnormalize.pkl"
    if not stats.exists():
        return LearnedPolicy.from_vec_normalize(model, None, force_map)
    # VecNormalize.load needs a live env; the statistics are all the policy needs.
    with open(stats, "rb") as f:
        return LearnedPolicy.from_vec_normalize(model, pickle.load(f), force_map)


def load_pretrained() -> LearnedPolicy:
    """The shipped policy (``agents/pretrained``): raw observations in, yield forces (N) out."""
    if not (PRETRAINED_DIR / "model.zip").exists():
        raise FileNotFoundError(
            f"no shipped policy in {PRETRAINED_DIR}; train one with `python train.py` and "
            "copy its run directory there (see README)"
        )
    return load_policy(PRETRAINED_DIR)
