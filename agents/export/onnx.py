"""Export a trained policy for a control unit: one ONNX graph from raw observations
(batch x 9, float32, SI units, ``mr_suspension_env.env.OBSERVATION_NAMES``) to the commanded
yield force in N, with the observation transform (scale-free form where the policy was trained
on it, then the normalisation), the network and the action map inside.

    python train.py export [--model RUN_DIR] --out policy.onnx

The graph needs only an ONNX runtime (no SB3, no torch)::

    import onnxruntime as ort
    sess = ort.InferenceSession("policy.onnx")
    force = sess.run(None, {"obs": obs.astype(np.float32)})[0]   # (batch, 1), N

A policy that reads its own previous command (``observation: scale_free_command``) has a
second input, ``previous_yield_force`` (batch x 1, N: the force it commanded one period
earlier, 0 at the start), fed back by the caller. One that divides its observation by its
running RMS (``observation: running_rms``, e.g. the shipped generalist) has the input
``rms_memory`` (batch x 2: mean square and count of the episode's observations, zeros at
the start) and a second output ``next_rms_memory``, which the caller feeds back at the next
period. With
``observation: running_rms_command`` that memory has a third column, the yield force
commanded one period earlier (N), and ``next_rms_memory`` carries the force just commanded.

With ``horizon`` (s, ``train.py export --horizon-ms``), the graph first applies
:class:`agents.compensation.StatePredictor`'s prediction, a fixed linear map of the
observation, so the exported policy acts on the observation predicted that far ahead: the
shipped generalist with its horizon for late dampers (6 ms) is one graph for a damper that
responds late.

:class:`NumpyPolicy` is the same computation in a few lines of numpy, the reference for a
hand-written fixed-size implementation on an ECU.
"""

from __future__ import annotations

import logging
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from mr_suspension_env.wrappers import BODY_VEL_INDEX, SUSP_VEL_INDEX, YieldForceMap, scale_free

from .sb3 import (
    RMS_WINDOW,
    LearnedPolicy,
    Observation,
    memory_step,
    network_input,
)

__all__ = [
    "NumpyPolicy",
    "check_export",
    "export_onnx",
    "n_obs",
    "onnx_inputs",
]

N_OBS = 9  # the env's own observation; a road preview adds entries after it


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
    """The transposed prediction matrix of :class:`agents.compensation.StatePredictor`, or
    None for no prediction."""
    from .compensation import StatePredictor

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
            if prediction is not None:  # agents.compensation.StatePredictor
                obs = obs @ self.pred
            z = torch.cat([obs, previous], dim=1) if command else obs
            if rms_command:
                z = torch.cat([obs, previous[:, 2:3]], dim=1)
            if rms:  # agents.sb3.rms_update, then network_input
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
            dv = obs[:, SUSP_VEL_INDEX : SUSP_VEL_INDEX + 1]
            if fm.mode == "skyhook":
                v2 = obs[:, BODY_VEL_INDEX : BODY_VEL_INDEX + 1]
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


def _memory(policy) -> tuple[str, int] | None:
    """(input name, width) of the memory a stateful policy's graph reads, or None."""
    observation = policy_observation(policy)
    if observation.running_rms:
        return "rms_memory", observation.memory_width
    return ("previous_yield_force", 1) if observation.reads_command else None


def export_onnx(
    policy: LearnedPolicy, path: str | Path, opset: int = 18, horizon: float = 0.0
) -> Path:
    """Write ``policy`` as one ONNX file: input ``obs`` (batch x 9, float32, raw SI
    observations) and, for a policy that reads its previous command,
    ``previous_yield_force`` (batch x 1, float32, N); output ``yield_force`` (batch x 1,
    float32, N). With ``horizon`` (s, > 0) the graph acts on the observation predicted that
    far ahead (:class:`agents.compensation.StatePredictor`)."""
    import torch

    from .estimators import Estimated
    from .training import one_torch_thread

    one_torch_thread()
    path = Path(path)
    if isinstance(policy, Estimated):
        if horizon:
            raise ValueError("a sensor policy predicts through its delay itself: no horizon")
        from .export_sensors import export_sensor_policy

        return export_sensor_policy(policy, path, opset)
    module = graph_module(policy, horizon)
    example = (torch.zeros((1, n_obs(policy)), dtype=torch.float32),)
    names = ["obs"]
    batch = torch.export.Dim("batch", min=1)
    shapes = {"obs": {0: batch}}
    outputs = ["yield_force"]
    if _memory(policy):
        name, width = _memory(policy)
        example += (torch.zeros((1, width), dtype=torch.float32),)
        names.append(name)
        shapes["previous"] = {0: batch}
        if name == "rms_memory":
            outputs.append("next_rms_memory")
    write_onnx(module, example, path, names, outputs, shapes, opset)
    return path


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
    :class:`agents.compensation.StatePredictor`."""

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


def _observations(
    policy: LearnedPolicy, n_envs: int = 8, steps: int = 250, driver=None
) -> np.ndarray:
    """Raw observations the policy meets on class C roads (validation seeds), driven by
    ``driver`` (the policy behind a predictor, say; default: the policy itself), and the
    policy's memory before each."""
    import gymnasium as gym

    from mr_suspension_env import ENV_ID

    from .seeds import VALIDATION_SEED

    env = gym.make_vec(ENV_ID, num_envs=n_envs, **(getattr(policy, "env_kwargs", None) or {}))
    obs, _ = env.reset(seed=VALIDATION_SEED)
    seen, previous, state = [], [], None
    width = (_memory(policy) or ("", 1))[1]
    for _ in range(steps):
        seen.append(obs.copy())
        previous.append(
            np.zeros((n_envs, width)) if state is None else np.reshape(state, (n_envs, width))
        )
        force, state = (driver or policy).predict(obs, state=state)
        obs = env.step(force)[0]
    env.close()
    return np.concatenate(seen).astype(np.float32), np.concatenate(previous)


def onnx_inputs(policy, obs: np.ndarray, previous: np.ndarray | None = None) -> dict:
    """The ONNX graph's inputs for raw observations (N, 9) and, for a stateful policy, its
    memory (zeros when ``None``): the previous commands (N,) in N, or the running-RMS memory
    (N, 2)."""
    feeds = {"obs": np.asarray(obs, np.float32)}
    if _memory(policy):
        name, width = _memory(policy)
        prev = np.zeros((len(obs), width)) if previous is None else previous
        feeds[name] = np.asarray(prev, np.float32).reshape(-1, width)
    return feeds


def _median_us(fn, x, repeats: int = 2000) -> float:
    for _ in range(50):
        fn(x)
    times = np.empty(repeats)
    for i in range(repeats):
        t = time.perf_counter()
        fn(x)
        times[i] = time.perf_counter() - t
    return float(np.median(times) * 1e6)


def check_export(
    policy: LearnedPolicy, path: str | Path, repeats: int = 2000, horizon: float = 0.0
) -> dict[str, float]:
    """Compare onnxruntime on ``path`` with ``policy.predict`` (behind
    :class:`agents.compensation.StatePredictor` with ``horizon``, as exported) on
    observations of real episodes, and time one decision (batch 1) with onnxruntime,
    :class:`NumpyPolicy` and SB3's predict. Returns the largest differences and the median
    latencies (us)."""
    import onnxruntime as ort

    from .compensation import StatePredictor

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1  # one decision at a time, as on a control unit
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    reference = StatePredictor(policy, horizon)
    obs, previous = _observations(policy, driver=reference)
    feeds = onnx_inputs(policy, obs, previous)
    name = (_memory(policy) or (None, 0))[0]
    state = feeds[name].astype(np.float64) if name else None
    expected = reference.predict(obs, state=state)[0].astype(np.float64)
    got = sess.run(None, feeds)[0].astype(np.float64)
    numpy_policy = NumpyPolicy(policy, horizon)
    diff = np.abs(got - expected)
    one = {k: v[:1] for k, v in feeds.items()}
    return {
        "n_obs": len(obs),
        "max_abs_diff_n": float(diff.max()),
        "max_rel_excess": float(np.max(diff / np.maximum(0.5, 1e-3 * np.abs(expected)))),
        "numpy_max_abs_diff_n": float(np.abs(numpy_policy(obs, state) - expected).max()),
        "onnxruntime_us": _median_us(lambda x: sess.run(None, x), one, repeats),
        "numpy_us": _median_us(lambda x: numpy_policy(*x.values()), one, repeats),
        "sb3_predict_us": _median_us(
            lambda x: reference.predict(x["obs"], state=x.get(name)), one, repeats
        ),
    }
