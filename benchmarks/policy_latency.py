"""Decision time of the shipped policies for one car, in the three forms a control unit could
run: SB3's ``predict`` (torch), the exported ONNX graph in onnxruntime (batch 1) and the numpy
form of the export module (:class:`agents.export.graph.NumpyPolicy`,
:class:`agents.export.sensors.NumpySensorPolicy`).

    python -m benchmarks.policy_latency [n_decisions]   # default 10000 per policy and form; ~2 min

Per shipped policy (``agents/pretrained``: generalist, preview, sensors, specialist) it records
the observations of the policy's own episodes on validation roads (seed ``VALIDATION_SEED``,
5 cars, consecutive periods of one episode each, 2000 periods = 10 s per car), then replays them
one car and one period at a time through each form, which carries its own memory from period
to period (the running RMS of the generalist, the preview and the sensor policy; the Kalman
filter's memory of the sensor policy) and starts it afresh at each car's first period, as a
control unit would. The sensor policy's decision is the whole path from the four sensor
readings to the command: the Kalman filter, the network and the fallback check
(``Estimated.predict``, the graph with the filter inside, ``NumpySensorPolicy``).

Prints, per policy and form, the median, 99th and 99.9th percentiles and the maximum wall time
of one decision in microseconds, after 200 warm-up decisions, with torch, onnxruntime and BLAS
on one thread; the process's garbage collector stays on (what a Python control loop meets).
Also prints the largest force difference of each form from ``predict`` on the replayed
decisions, so that the three forms timed are the same computation. Pin the process to one core
for numbers to compare (``taskset -c 1``).
"""

from __future__ import annotations

import os

# one core: the networks are 2 x 64 units; threads would only time the machine
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

POLICIES = ("generalist", "preview", "sensors", "specialist")
N_CARS = 5
WARM_UP = 200


def episodes(policy, n_cars: int, steps: int) -> np.ndarray:
    """(n_cars, steps, n) observations of ``policy``'s own episodes on validation roads."""
    import gymnasium as gym

    from agents.seeds import VALIDATION_SEED
    from mr_suspension_env import ENV_ID

    env = gym.make_vec(ENV_ID, num_envs=n_cars, **(getattr(policy, "env_kwargs", None) or {}))
    obs, _ = env.reset(seed=VALIDATION_SEED)
    seen, state = [], None
    for k in range(steps):
        seen.append(obs.copy())
        force, state = policy.predict(obs, state=state)
        obs, _, terminated, truncated, _ = env.step(force)
        if k < steps - 1 and np.any(terminated | truncated):
            raise RuntimeError("an episode ended before the recorded periods did")
    env.close()
    return np.stack(seen, axis=1)


def _session(path: Path):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = opts.inter_op_num_threads = 1  # one decision at a time
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def forms(name: str, policy, folder: Path) -> dict:
    """Per form, ``(start, decide)``: ``start()`` gives the memory at an episode's start and
    ``decide(obs (n,), memory) -> (force in N, next memory)`` is one decision."""
    from agents.controllers.estimators import Estimated
    from agents.export.graph import NumpyPolicy, memory_input
    from agents.export.onnx import export_onnx
    from agents.export.sensors import NumpySensorPolicy
    from agents.training.policy import memory_step

    sess = _session(export_onnx(policy, folder / f"{name}.onnx"))
    if isinstance(policy, Estimated):
        width = policy.controller.observation.memory_width
        numpy_policy = NumpySensorPolicy(policy)

        def onnx_start():
            return policy.estimator.initial(1), np.zeros((1, width), np.float32)

        def onnx_decide(obs, memory):
            feeds = {"sensors": obs[None].astype(np.float32), "filter_memory": memory[0],
                     "rms_memory": memory[1]}  # fmt: skip
            force, filter_memory, rms_memory = sess.run(None, feeds)
            return float(force[0, 0]), (filter_memory, rms_memory)

        def numpy_decide(obs, memory):
            force, filter_memory, rms_memory = numpy_policy(obs[None], *memory)
            return float(force[0, 0]), (filter_memory, rms_memory)

        numpy_start = onnx_start
    else:
        numpy_policy = NumpyPolicy(policy)
        name_width = memory_input(policy)
        if name_width is not None and name_width[0] != "rms_memory":
            raise NotImplementedError(f"{name}: a graph input {name_width[0]!r}")
        width = name_width[1] if name_width else 0

        def onnx_start():
            return np.zeros((1, width), np.float32) if width else None

        def onnx_decide(obs, memory):
            feeds = {"obs": obs[None].astype(np.float32)}
            if memory is None:
                return float(sess.run(None, feeds)[0][0, 0]), None
            force, memory = sess.run(None, {**feeds, "rms_memory": memory})
            return float(force[0, 0]), memory

        def numpy_start():
            return np.zeros((1, width)) if width else None

        def numpy_decide(obs, memory):
            force = float(numpy_policy(obs[None], memory)[0, 0])
            if memory is None:
                return force, None
            memory = memory_step(obs[None], memory)
            if width == 3:  # running_rms_command: the force just commanded
                memory[:, 2] = force
            return force, memory

    def predict_decide(obs, state):
        force, state = policy.predict(obs, state=state)
        return float(force[0]), state

    return {
        "SB3 predict (torch)": (lambda: None, predict_decide),
        "onnxruntime, batch 1": (onnx_start, onnx_decide),
        "numpy": (numpy_start, numpy_decide),
    }


def replay(start, decide, observations: np.ndarray, n: int):
    """Times (s) and forces (N) of the first ``n`` decisions, car after car, after
    ``WARM_UP`` untimed ones on the first car."""
    memory = start()
    for o in observations[0, :WARM_UP]:
        memory = decide(o, memory)[1]
    times, forces, k = np.empty(n), np.empty(n), 0
    clock = time.perf_counter
    for car in observations:
        memory = start()
        for o in car:
            if k == n:
                return times, forces
            t = clock()
            force, memory = decide(o, memory)
            times[k] = clock() - t
            forces[k], k = force, k + 1
    return times[:k], forces[:k]


def main(n: int = 10_000) -> None:
    from agents.training.policy import one_torch_thread
    from agents.training.runs import load_pretrained

    one_torch_thread()
    steps = -(-n // N_CARS)
    print(f"{n} single-car decisions per policy and form ({N_CARS} cars x {steps} periods)\n")
    print(
        "| policy | form | median (µs) | p99 (µs) | p99.9 (µs) | max (µs) "
        "| max diff from predict (N) |"
    )
    print("|---|---|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as folder:
        for name in POLICIES:
            policy = load_pretrained(name)
            observations = episodes(policy, N_CARS, steps)
            reference = None
            for form, (start, decide) in forms(name, policy, Path(folder)).items():
                times, forces = replay(start, decide, observations, n)
                if reference is None:
                    reference = forces
                us = 1e6 * np.percentile(times, [50, 99, 99.9, 100])
                diff = float(np.max(np.abs(forces - reference)))
                cells = [*(f"{t:.1f}" for t in us), f"{diff:.4f}"]
                print(f"| {name} | {form} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:2]))
