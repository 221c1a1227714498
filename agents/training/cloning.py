"""Behaviour cloning: the warm start that regresses a PPO actor onto a hand-written
controller before reinforcement learning takes over."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.controllers import baselines
from mr_suspension_env.wrappers import YieldForceMap

__all__ = ["TEACHERS", "behaviour_clone", "make_teacher"]

# the controllers a run may clone, by their name in ``pretrain.teacher``
TEACHERS = {
    "clipped_lqr": baselines.ClippedLQR,
    "skyhook": baselines.Skyhook,
    "sh_add": baselines.SHADD,
    "hybrid": baselines.Hybrid,
}


def make_teacher(name: str, kwargs: dict[str, Any]):
    """The ``pretrain.teacher`` controller ``name`` built with ``kwargs``."""
    if name not in TEACHERS:
        raise ValueError(f"pretrain teacher must be one of {sorted(TEACHERS)}, got {name!r}")
    return TEACHERS[name](**kwargs)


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
    ``progress`` (an :class:`agents.training.progress.RunProgress`) follows all three phases.
    """
    import torch as th
    from stable_baselines3.common.vec_env import VecNormalize

    teacher_policy = make_teacher(teacher, dict(teacher_kwargs or {}))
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
        from agents.training.progress import ProgressCallback

        model.learn(
            critic_warmup,
            callback=None if progress is None else ProgressCallback(progress, "critic warm-up"),
            reset_num_timesteps=True,
            tb_log_name="critic_warmup",
        )
    for p in frozen:
        p.requires_grad_(True)
    return {"bc_loss": loss_value, "samples": len(X)}
