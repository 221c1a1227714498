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
:class:`agents.controllers.compensation.StatePredictor`'s prediction, a fixed linear map of the
observation, so the exported policy acts on the observation predicted that far ahead: the
shipped generalist with its horizon for late dampers (6 ms) is one graph for a damper that
responds late.

:class:`NumpyPolicy` is the same computation in a few lines of numpy, the reference for a
hand-written fixed-size implementation on an ECU.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from agents.export.graph import NumpyPolicy, graph_module, memory_input, n_obs, write_onnx
from agents.export.sensors import export_sensor_policy
from agents.training.policy import (
    LearnedPolicy,
)

__all__ = ["check_export", "export_onnx", "onnx_inputs"]


def export_onnx(
    policy: LearnedPolicy, path: str | Path, opset: int = 18, horizon: float = 0.0
) -> Path:
    """Write ``policy`` as one ONNX file: input ``obs`` (batch x 9, float32, raw SI
    observations) and, for a policy that reads its previous command,
    ``previous_yield_force`` (batch x 1, float32, N); output ``yield_force`` (batch x 1,
    float32, N). With ``horizon`` (s, > 0) the graph acts on the observation predicted that
    far ahead (:class:`agents.controllers.compensation.StatePredictor`)."""
    import torch

    from agents.controllers.estimators import Estimated
    from agents.training.policy import one_torch_thread

    one_torch_thread()
    path = Path(path)
    if isinstance(policy, Estimated):
        if horizon:
            raise ValueError("a sensor policy predicts through its delay itself: no horizon")
        return export_sensor_policy(policy, path, opset)
    module = graph_module(policy, horizon)
    example = (torch.zeros((1, n_obs(policy)), dtype=torch.float32),)
    names = ["obs"]
    batch = torch.export.Dim("batch", min=1)
    shapes = {"obs": {0: batch}}
    outputs = ["yield_force"]
    if memory_input(policy):
        name, width = memory_input(policy)
        example += (torch.zeros((1, width), dtype=torch.float32),)
        names.append(name)
        shapes["previous"] = {0: batch}
        if name == "rms_memory":
            outputs.append("next_rms_memory")
    write_onnx(module, example, path, names, outputs, shapes, opset)
    return path


def _observations(
    policy: LearnedPolicy, n_envs: int = 8, steps: int = 250, driver=None
) -> np.ndarray:
    """Raw observations the policy meets on class C roads (validation seeds), driven by
    ``driver`` (the policy behind a predictor, say; default: the policy itself), and the
    policy's memory before each."""
    import gymnasium as gym

    from agents.seeds import VALIDATION_SEED
    from mr_suspension_env import ENV_ID

    env = gym.make_vec(ENV_ID, num_envs=n_envs, **(getattr(policy, "env_kwargs", None) or {}))
    obs, _ = env.reset(seed=VALIDATION_SEED)
    seen, previous, state = [], [], None
    width = (memory_input(policy) or ("", 1))[1]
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
    if memory_input(policy):
        name, width = memory_input(policy)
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
    :class:`agents.controllers.compensation.StatePredictor` with ``horizon``, as exported) on
    observations of real episodes, and time one decision (batch 1) with onnxruntime,
    :class:`NumpyPolicy` and SB3's predict. Returns the largest differences and the median
    latencies (us)."""
    import onnxruntime as ort

    from agents.controllers.compensation import StatePredictor

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1  # one decision at a time, as on a control unit
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    reference = StatePredictor(policy, horizon)
    obs, previous = _observations(policy, driver=reference)
    feeds = onnx_inputs(policy, obs, previous)
    name = (memory_input(policy) or (None, 0))[0]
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
