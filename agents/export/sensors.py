"""ONNX export of a sensor policy (an :class:`agents.controllers.estimators.Estimated` learned
policy): the Kalman filter inside the graph, its memory an explicit input and output, then the
network of :mod:`agents.export.onnx` and the fallback force. :class:`NumpySensorPolicy` is the
same in numpy; :func:`check_sensor_export` compares both with ``predict`` on faulty sensor
episodes. ``train.py export --model sensors`` calls these through
:func:`agents.export.onnx.export_onnx`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.export.graph import N_OBS, NumpyPolicy, graph_module, policy_observation, write_onnx
from agents.training.policy import memory_step
from mr_suspension_env.layout import observation_of_relative

__all__ = ["NumpySensorPolicy", "check_sensor_export", "export_sensor_policy"]

SENSOR_INPUTS = ("sensors", "filter_memory", "rms_memory")
SENSOR_OUTPUTS = ("yield_force", "next_filter_memory", "next_rms_memory")


def _kalman_module(estimator, freeze_samples: int):
    """:meth:`agents.controllers.estimators.KalmanEstimator.step` as a torch module in float64:
    ``(memory, sensed) -> (estimate (N, 9), every reading valid (N,), next memory)``."""
    import torch
    import torch.nn as nn

    est = estimator
    d, K = est.delay, len(est.gains)
    std = max(float(est.vrel_std[-1]), 1e-9) * np.sqrt(2.0)

    def f64(a):
        return torch.tensor(np.asarray(a, dtype=np.float64))

    class Kalman(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            for name, value in {
                "A1": est.A[1],
                "A10": est.A[[1, 0]],
                "B10": est.B[[1, 0]],
                "Phi": est.Phi,
                "Gamma": est.Gamma,
                "H": est.H,
                "weights": est.momentum_weights,
                "gains": est.gains,
                "ranges": est.ranges,
                "Phi_model": est.Phi_model,
                "Gamma_model": est.Gamma_model,
                # the repeats that mark a sensor frozen (detection.repeat_validity)
                "freeze": [2.0, 2.0, freeze_samples - 1.0],
            }.items():
                self.register_buffer(name, f64(value))

        def _force(self, x, fy):
            # onnxruntime's Erf is float32 only: the sign's expectation to 1e-7
            sign = torch.erf(((x[:, 1] - x[:, 0]) / std).to(torch.float32))
            return fy * sign.to(torch.float64)

        def forward(self, mem, sensed):
            i = est.n_states
            s, fy, cmds = mem[:, :i], mem[:, i], mem[:, i + 1 : i + 2 + d]
            count = mem[:, i + 2 + d]
            frozen, last = mem[:, i + 3 + d : i + 6 + d], mem[:, i + 6 + d :]
            readings = sensed[:, :3]
            finite = torch.isfinite(readings)
            r0 = torch.where(finite, readings, 0.0)
            repeat = (readings == last) & (torch.abs(r0) < self.ranges)
            frozen = torch.where(repeat, frozen + 1.0, 0.0)
            valid = finite & (torch.abs(r0) <= self.ranges) & (frozen < self.freeze)
            usable = valid & (torch.abs(r0) < self.ranges)
            cmds = torch.cat([cmds[:, 1:], sensed[:, 3:4]], dim=1)
            started = count > 0
            c0 = cmds[:, 0]
            fy_now = torch.where(started, c0 + (fy - c0) * est.lag, 0.0)
            z = s[:, :6]
            model_acc = z @ self.A10.T + self._force(z, fy_now)[:, None] * self.B10
            a_new = torch.where(usable[:, :2], readings[:, :2], model_acc + s[:, 7:9])
            prior = torch.where(started[:, None], s @ self.Phi.T + a_new @ self.Gamma.T, s)
            measured = torch.stack([readings[:, 2], a_new @ self.weights], dim=1)
            innovation = measured - prior @ self.H.T
            innovation = torch.stack(
                [
                    torch.where(usable[:, 2], innovation[:, 0], 0.0),
                    torch.where(usable[:, 0] & usable[:, 1], innovation[:, 1], 0.0),
                ],
                dim=1,
            )
            k = torch.clamp(count, max=K - 1).to(torch.int64)
            post = prior + torch.matmul(self.gains[k], innovation[:, :, None])[:, :, 0]
            body_acc = a_new[:, 0] - post[:, 7]
            x, f = post[:, :7], fy_now
            for j in range(1, d + 1):  # the delay, predicted through
                c = cmds[:, j]
                mean_f, f = c + (f - c) * est.lag_mean, c + (f - c) * est.lag
                x = x @ self.Phi_model.T + self._force(x, mean_f)[:, None] * self.Gamma_model
                body_acc = x[:, :6] @ self.A1 + est.B[1] * self._force(x, f)
            mr_force = (body_acc - x[:, :6] @ self.A1) / est.B[1]
            entries = observation_of_relative(x[:, :6], body_acc, mr_force)
            estimate = torch.stack([entries[j] for j in range(N_OBS)], dim=1)
            nxt = torch.cat(
                [post, fy_now[:, None], cmds, (count + 1.0)[:, None], frozen, readings], dim=1
            )
            return estimate, valid.all(dim=1), nxt

    return Kalman().eval()


def _sensor_graph_module(policy):
    """The graph of an :class:`agents.controllers.estimators.Estimated` learned policy: sensor
    readings, the filter's memory and the network's running-RMS memory in; the force and both
    memories out. The filter runs in float64 (its memory is float64), the network in float32."""
    import torch
    import torch.nn as nn

    from agents.controllers.baselines import float32_cap

    if getattr(policy, "detector", None) is not None:
        raise ValueError(
            "policy.detector must be None for the ONNX export (the graph holds the Kalman "
            "filter and its repeat test, not the FaultDetector)"
        )
    kalman = _kalman_module(policy.estimator, policy.freeze_samples)
    inner = graph_module(policy.controller)
    cap = float(float32_cap(policy.max_yield_force))
    fallback = float(policy.fallback_force)

    class SensorGraph(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.kalman, self.inner = kalman, inner

        def forward(self, sensed, filter_memory, rms_memory):
            estimate, valid, nxt = self.kalman(filter_memory, sensed.to(torch.float64))
            estimate = torch.where(torch.isfinite(estimate), estimate, 0.0)
            force, memory = self.inner(estimate.to(torch.float32), rms_memory)
            ok = valid[:, None] & torch.isfinite(force)
            force = torch.where(ok, torch.clamp(force, 0.0, cap), fallback)
            return force, nxt, memory

    return SensorGraph().eval()


def export_sensor_policy(policy, path: Path, opset: int = 18) -> Path:
    """:func:`agents.export.onnx.export_onnx` of an :class:`agents.controllers.estimators.Estimated`
    learned policy: inputs ``sensors``, ``filter_memory``, ``rms_memory``; outputs ``yield_force``,
    ``next_filter_memory``, ``next_rms_memory``."""
    import torch

    if not policy_observation(policy.controller).running_rms:
        raise NotImplementedError("export of a sensor policy needs a running_rms network")
    module = _sensor_graph_module(policy)
    width = policy_observation(policy.controller).memory_width
    example = (
        torch.zeros((1, 4), dtype=torch.float32),
        torch.tensor(policy.estimator.initial(1)),
        torch.zeros((1, width), dtype=torch.float32),
    )
    batch = torch.export.Dim("batch", min=1)
    shapes = {"sensed": {0: batch}, "filter_memory": {0: batch}, "rms_memory": {0: batch}}
    write_onnx(module, example, path, list(SENSOR_INPUTS), list(SENSOR_OUTPUTS), shapes, opset)
    return path


class NumpySensorPolicy:
    """The sensor policy's graph in numpy: the Kalman filter's own numpy step
    (:meth:`agents.controllers.estimators.KalmanEstimator.step`) and :class:`NumpyPolicy`.
    ``(sensed (N, 4), filter memory, rms memory) -> (force (N, 1), next filter memory,
    next rms memory)``; the memories start as ``policy.estimator.initial(N)`` and zeros."""

    def __init__(self, policy) -> None:
        self.policy = policy
        self.inner = NumpyPolicy(policy.controller)

    def __call__(self, sensed, filter_memory, rms_memory):
        p = self.policy
        mem = np.array(filter_memory, dtype=np.float64)
        estimate, valid = p.estimator.step(mem, np.asarray(sensed, np.float64), p.freeze_samples)
        estimate = np.nan_to_num(estimate)
        width = self.inner.observation.memory_width
        memory = memory_step(estimate, np.reshape(rms_memory, (-1, width)))
        force = self.inner(estimate, rms_memory)[:, 0]
        ok = valid.all(axis=1) & np.isfinite(force)
        cap = float(np.float32(p._cap))
        force = np.where(ok, np.clip(force, 0.0, cap), p.fallback_force)
        return force[:, None], mem, memory


def check_sensor_export(policy, path: str | Path, n_envs: int = 8, steps: int = 400) -> dict:
    """Run ``policy`` (an :class:`agents.controllers.estimators.Estimated` learned policy) on sensor
    episodes of validation roads (with seeded sensor faults, so that the fallback is
    exercised) and feed onnxruntime the same readings and memories: the largest force
    differences of the graph and of :class:`NumpySensorPolicy` from ``predict``."""
    import gymnasium as gym
    import onnxruntime as ort

    from agents.controllers.estimators import Estimated
    from agents.seeds import VALIDATION_SEED
    from mr_suspension_env import ENV_ID
    from mr_suspension_env.sensors import Sensors

    sensors = Sensors(**policy.env_kwargs["sensors"])
    faulty = Sensors(**{**sensors.as_dict(), "fault_rate": 1.0, "fault_duration": 0.2})
    kwargs = {**policy.env_kwargs, "sensors": faulty.as_dict()}
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    numpy_policy = NumpySensorPolicy(policy)
    ref = Estimated(policy.controller, policy.estimator, fallback_force=policy.fallback_force,
                    freeze_samples=policy.freeze_samples)  # fmt: skip
    env = gym.make_vec(ENV_ID, num_envs=n_envs, **kwargs)
    obs, _ = env.reset(seed=VALIDATION_SEED)
    width = policy_observation(policy.controller).memory_width
    mem, rms = policy.estimator.initial(n_envs), np.zeros((n_envs, width), np.float32)
    state = None
    worst = {"max_abs_diff_n": 0.0, "numpy_max_abs_diff_n": 0.0, "filter_memory_max_diff": 0.0}
    fallback_periods = 0
    for _ in range(steps):
        expected, state = ref.predict(obs, state=state)
        got, mem_next, rms_next = sess.run(None, {"sensors": obs, "filter_memory": mem,
                                                  "rms_memory": rms})  # fmt: skip
        np_force, np_mem, _ = numpy_policy(obs, mem, rms)
        e = expected.astype(np.float64)
        worst["max_abs_diff_n"] = max(worst["max_abs_diff_n"], float(np.abs(got - e).max()))
        worst["numpy_max_abs_diff_n"] = max(
            worst["numpy_max_abs_diff_n"], float(np.abs(np_force - e).max())
        )
        worst["filter_memory_max_diff"] = max(
            worst["filter_memory_max_diff"],
            float(np.nanmax(np.abs(mem_next - state[0]))),
        )
        fallback_periods += int(np.sum(e[:, 0] == policy.fallback_force))
        # the graph's own memories feed the next period, as on a control unit
        mem, rms = mem_next, rms_next
        obs = env.step(expected)[0]
    env.close()
    worst["n_obs"] = n_envs * steps
    worst["fallback_periods"] = fallback_periods
    return worst
