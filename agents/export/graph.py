"""The graph of an exported policy as a torch module (:func:`graph_module`: the observation
transform, the normalisation, the network and the action map), written to ONNX by
:func:`write_onnx`; :class:`NumpyPolicy` is the same computation in numpy. The exports of
:mod:`agents.export.onnx` (full state) and :mod:`agents.export.sensors` (the Kalman filter in
the graph) build on these."""

from __future__ import annotations

import logging
import warnings
from typing import Any

import numpy as np

from agents.training.policy import (
    RMS_WINDOW,
    LearnedPolicy,
    Observation,
    memory_step,
    network_input,
)
from mr_suspension_env.layout import OBS
from mr_suspension_env.wrappers import YieldForceMap, scale_free

__all__ = [
    "N_OBS",
    "NumpyPolicy",
    "graph_module",
    "memory_input",
    "n_obs",
    "policy_observation",
    "write_onnx",
]


N_OBS = OBS.size  # the env's own observation; a road preview adds entries after it


def n_obs(policy) -> int:
    """Width of the raw observation the policy reads (9, or 9 + preview points)."""
    from mr_suspension_env import EnvConfig

    kw = getattr(policy, "env_kwargs", None) or {}
    return N_OBS + EnvConfig.from_kwargs(None, dict(kw)).n_preview


def _mlp_layers(*modules) -> list[tuple[str, Any]]:
    """(kind, params) of a chain of SB3 MLP modules: ("linear", (W, b)) or ("tanh"/"relu")."""
    import torch.nn as nn

    layers: list[tuple[str, Any]] = []
    for module in modules:
        parts = list(module) if isinstance(module, nn.Sequential) else [module]
        for m in parts:
            if isinstance(m, nn.Linear):
                layers.append(("linear", m))
            elif isinstance(m, nn.Tanh):
                layers.append(("tanh", None))
            elif isinstance(m, nn.ReLU):
                layers.append(("relu", None))
            elif isinstance(m, (nn.Flatten, nn.Identity)):
                continue
            else:
                raise NotImplementedError(
                    f"export supports MLP policies (Linear, Tanh, ReLU), found {type(m).__name__}"
                )
    return layers


def _actor(policy: LearnedPolicy) -> tuple[list[tuple[str, Any]], bool]:
    """The deterministic actor as layers, and whether its output is tanh-squashed."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    sb3 = policy.model.policy
    if hasattr(sb3, "action_net"):  # PPO/A2C ActorCriticPolicy: the Gaussian's mean
        if not isinstance(sb3.pi_features_extractor, FlattenExtractor):
            raise NotImplementedError("export supports the flat MlpPolicy only")
        return _mlp_layers(sb3.mlp_extractor.policy_net, sb3.action_net), False
    actor = sb3.actor  # SAC/TD3: squashed by tanh
    if not isinstance(actor.features_extractor, FlattenExtractor):
        raise NotImplementedError("export supports the flat MlpPolicy only")
    return _mlp_layers(actor.latent_pi, actor.mu), True


def _normalisation(policy: LearnedPolicy) -> tuple[np.ndarray, np.ndarray, float]:
    if policy.obs_mean is None:
        n = n_obs(policy) + policy_observation(policy).reads_command
        return np.zeros(n), np.ones(n), np.inf
    return policy.obs_mean, np.sqrt(policy.obs_var + policy.epsilon), policy.clip_obs


def _prediction(policy, horizon: float) -> np.ndarray | None:
    """The transposed prediction matrix of :class:`agents.controllers.compensation.StatePredictor`,
    or None for no prediction."""
    from agents.controllers.compensation import StatePredictor

    predictor = StatePredictor(policy, horizon)  # validates the horizon
    return None if horizon == 0 else predictor.matrix(n_obs(policy)).T.copy()


def graph_module(policy: LearnedPolicy, horizon: float = 0.0):
    import torch
    import torch.nn as nn

    prediction = _prediction(policy, horizon)
    layers, squash = _actor(policy)
    mean, std, clip = _normalisation(policy)
    fm: YieldForceMap = policy.force_map
    observation = policy_observation(policy)
    free, rms = observation.scale_free, observation.running_rms
    command = free and observation.reads_command
    rms_command = rms and observation.reads_command
    n_in = n_obs(policy) + observation.reads_command

    class Graph(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            scales = observation.input_scales(n_in) if free or rms else np.ones(n_in)
            self.register_buffer("scales", torch.tensor(scales, dtype=torch.float32))
            self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32))
            self.register_buffer("std", torch.tensor(std, dtype=torch.float32))
            if prediction is not None:
                self.register_buffer("pred", torch.tensor(prediction, dtype=torch.float32))
            self.net = nn.Sequential(
                *(
                    m if kind == "linear" else (nn.Tanh() if kind == "tanh" else nn.ReLU())
                    for kind, m in layers
                )
            )

        def forward(self, obs: torch.Tensor, previous: torch.Tensor | None = None):
            if prediction is not None:  # agents.controllers.compensation.StatePredictor
                obs = obs @ self.pred
            z = torch.cat([obs, previous], dim=1) if command else obs
            if rms_command:
                z = torch.cat([obs, previous[:, 2:3]], dim=1)
            if rms:  # agents.training.sb3.rms_update, then network_input
                z = z / self.scales
                r = torch.mean(z[:, :N_OBS] * z[:, :N_OBS], dim=1, keepdim=True)
                ms, count = previous[:, :1], previous[:, 1:2]
                weight = torch.clamp(1.0 / (count + 1.0), min=1.0 / RMS_WINDOW)
                ms = ms + weight * (r - ms)
                memory = torch.cat([ms, count + 1.0], dim=1)
                size = torch.sqrt(ms)
                z = torch.where(size > 0, z / torch.clamp(size, min=1e-30), 0.0)
            if free:  # mr_suspension_env.wrappers.scale_free
                z = z / self.scales
                base = z[:, :N_OBS]
                size = torch.sqrt(torch.mean(base * base, dim=1, keepdim=True))
                z = torch.where(size > 0, z / torch.clamp(size, min=1e-30), 0.0)
            z = (z - self.mean) / self.std
            if np.isfinite(clip):
                z = torch.clamp(z, -clip, clip)
            a = self.net(z)
            if squash:
                a = torch.tanh(a)
            a = torch.clamp(a, -1.0, 1.0)  # what SB3's predict does to a Gaussian's mean
            dv = obs[:, OBS.susp_vel : OBS.susp_vel + 1]
            if fm.mode == "skyhook":
                v2 = obs[:, OBS.body_vel : OBS.body_vel + 1]
                gain = fm.cap * torch.exp2(fm.exponent * a)
                force = torch.where(v2 * dv >= 0.0, gain * torch.abs(v2), 0.0)
            elif fm.mode == "clipped":
                u = fm.cap * torch.sign(a) * torch.abs(a) ** fm.exponent
                force = torch.where(u * dv >= 0.0, torch.abs(u), 0.0)
            else:
                force = fm.cap * ((a + 1.0) * 0.5) ** fm.exponent
                if fm.mode == "damping":
                    force = force * torch.abs(dv)
            if rms_command:
                memory = torch.cat([memory, force], dim=1)
            return (force, memory) if rms else force

    return Graph().eval()


def policy_observation(policy) -> Observation:
    # a policy that does not say reads the raw observation (a baseline behind a predictor)
    return Observation.parse(getattr(policy, "observation", Observation.RAW))


def memory_input(policy) -> tuple[str, int] | None:
    """(input name, width) of the memory a stateful policy's graph reads, or None."""
    observation = policy_observation(policy)
    if observation.running_rms:
        return "rms_memory", observation.memory_width
    return ("previous_yield_force", 1) if observation.reads_command else None


def write_onnx(module, example, path, names, outputs, shapes, opset) -> None:
    import torch

    # the exporter logs one line per torchvision op it cannot register and warns about its
    # own pytree internals; neither concerns this graph
    registration = logging.getLogger("torch.onnx._internal.exporter._registration")
    level = registration.level
    registration.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            # inputs share the batch axis; the exporter says it keeps one name for them all
            warnings.filterwarnings("ignore", message="# The axis name", category=UserWarning)
            torch.onnx.export(
                module,
                example,
                str(path),
                input_names=names,
                output_names=outputs,
                dynamic_shapes=shapes,
                opset_version=opset,
                external_data=False,  # one self-contained file for the control unit
                dynamo=True,
                verbose=False,
            )
    finally:
        registration.setLevel(level)


class NumpyPolicy:
    """The exported computation in numpy only: raw observations (N, 9) (and the previous
    commands (N,), for a policy that reads them) -> yield force (N, 1) in N, float64
    throughout; with ``horizon`` (s), after the prediction of
    :class:`agents.controllers.compensation.StatePredictor`."""

    def __init__(self, policy: LearnedPolicy, horizon: float = 0.0) -> None:
        self.prediction = _prediction(policy, horizon)
        layers, self.squash = _actor(policy)
        self.layers = [
            (kind, None if m is None else (m.weight.detach().double().numpy().T.copy(),
                                           m.bias.detach().double().numpy().copy()))
            for kind, m in layers
        ]  # fmt: skip
        self.mean, self.std, self.clip = _normalisation(policy)
        self.force_map = policy.force_map
        self.observation = policy_observation(policy)

    def __call__(self, obs: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        if self.prediction is not None:
            obs = obs @ self.prediction
        z = obs
        if self.observation.running_rms:
            width = self.observation.memory_width
            memory = np.zeros((len(obs), width)) if previous is None else previous
            memory = memory_step(obs, np.reshape(memory, (-1, width)))
            z = network_input(obs, self.observation, memory).astype(np.float64)
        if self.observation.scale_free:
            if self.observation.reads_command:
                z = np.column_stack([obs, np.reshape(previous, len(obs))])
            z = scale_free(z, self.observation.input_scales(z.shape[-1]), np.float64)
        z = np.clip((z - self.mean) / self.std, -self.clip, self.clip)
        for kind, p in self.layers:
            if kind == "linear":
                z = z @ p[0] + p[1]
            elif kind == "tanh":
                z = np.tanh(z)
            else:
                z = np.maximum(z, 0.0)
        if self.squash:
            z = np.tanh(z)
        return self.force_map.to_force(z, obs)[:, None]
