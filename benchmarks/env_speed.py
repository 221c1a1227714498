"""Speed of ``MRQuarterCar-v0`` next to CartPole's, and the accuracy of its physics substep.

Run ``python -m benchmarks.env_speed`` (``make bench``); ``--quick`` for a short run. Everything
is measured in one process, in one run, alternating our env and the reference repetition by
repetition so both see the same machine load; the table reports medians over repetitions.

1. Scalar env: steps/s of ``gym.make("MRQuarterCar-v0")`` and ``gym.make("CartPole-v1")``, a
   user loop with pre-sampled actions (``action_space.sample()``) that resets when an episode
   ends.
2. Vector env: steps/s (num_envs x vector steps) of ``gym.make_vec("MRQuarterCar-v0", N)``
   and of CartPole's ``vector_entry_point`` env, N = 1, 64, 1024, 4096, and N = 4096 with 2 s
   episodes. Each repetition spans whole
   episodes of our env, so every car's autoreset is included, as in training.
3. Memory: resident memory added by ``gym.make_vec(num_envs=1024, episode_seconds=60)`` and
   its reset, in a fresh process.
4. Accuracy of the default settings against an independent 10 us solution, sample by sample
   (:mod:`benchmarks.core_accuracy`).
5. PPO training throughput (SB3 PPO, MlpPolicy, ``torch.set_num_threads(1)``) on
   ``agents.training.sb3.make_sb3_vec_env(16, seed=0)``, and the share of its wall time spent in the
   env.

Writes ``results/bench/env_speed.md`` and ``env_speed.json`` and prints the targets, each
with whether it was met.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import mr_suspension_env  # noqa: F401  (registers MRQuarterCar-v0)
from mr_suspension_env import EnvConfig

OUT_DIR = Path("results/bench")
CARTPOLE = "CartPole-v1"
VECTOR_SIZES = (1, 64, 1024, 4096)


# -- machine ----------------------------------------------------------------------------------
def machine() -> dict:
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import numba
    import scipy

    info = {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "gymnasium": gym.__version__,
        "load_average_at_start": [round(x, 2) for x in os.getloadavg()],
    }
    try:
        import stable_baselines3
        import torch

        info["torch"], info["stable_baselines3"] = torch.__version__, stable_baselines3.__version__
    except ImportError:  # pragma: no cover - the training extras are optional here
        pass
    return info


# -- timing helpers ---------------------------------------------------------------------------
def alternate(runs: dict, reps: int) -> dict[str, list[float]]:
    """Call each ``runs[name]()`` (returning steps/s) ``reps`` times, alternating names."""
    out: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(reps):
        for name, run in runs.items():
            out[name].append(run())
    return out


def summary(samples: dict[str, list[float]], ours: str, ref: str) -> dict:
    med = {name: statistics.median(v) for name, v in samples.items()}
    return {
        "ours_steps_per_s": med[ours],
        "ref_steps_per_s": med[ref],
        "ratio": med[ours] / med[ref],
        "ours_us_per_call": 1e6 / med[ours],
        "ref_us_per_call": 1e6 / med[ref],
        "samples": samples,
    }


# -- 1. scalar env ----------------------------------------------------------------------------
def scalar_run(env_id: str, n_steps: int, seed: int, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    env.reset(seed=seed)
    for a in actions[:100]:  # warm-up: compiled code, the env checker's first-step checks
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()

    def run() -> float:
        env.reset()
        step, reset = env.step, env.reset
        t = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                reset()
        return n_steps / (time.perf_counter() - t)

    return run


def bench_scalar(n_steps: int, reps: int) -> dict:
    runs = {
        "MRQuarterCar-v0": scalar_run("MRQuarterCar-v0", n_steps, 0),
        CARTPOLE: scalar_run(CARTPOLE, n_steps, 0),
    }
    res = summary(alternate(runs, reps), "MRQuarterCar-v0", CARTPOLE)
    res["steps_per_rep"] = n_steps
    return res


# -- 2. vector env ----------------------------------------------------------------------------
def vector_run(
    env_id: str,
    n: int,
    n_steps: int,
    seed: int,
    zero_actions: bool = False,
    **kwargs,
):
    """A timed run of whole episodes; ``zero_actions``: every action 0 instead of
    ``action_space.sample()``."""
    env = gym.make_vec(env_id, num_envs=n, **kwargs)
    env.action_space.seed(seed)
    # a pool of pre-sampled actions, cycled (all n_steps of them would be GBs at N = 4096)
    pool = [env.action_space.sample() for _ in range(64)]
    if zero_actions:
        pool = [np.zeros_like(a) for a in pool]
    env.reset(seed=seed)
    for a in pool:  # warm-up
        env.step(a)

    def run() -> float:
        env.reset(seed=seed)
        step = env.step
        t = time.perf_counter()
        for k in range(n_steps):
            step(pool[k % 64])
        return n * n_steps / (time.perf_counter() - t)

    return run


def bench_vector(reps: int, sizes=VECTOR_SIZES, episode_seconds: float | None = None) -> list[dict]:
    kwargs = {} if episode_seconds is None else {"episode_seconds": episode_seconds}
    episode = EnvConfig(**kwargs).n_steps
    rows = []
    for n in sizes:
        # whole episodes (+1: the step on which next-step autoreset restarts the cars), and
        # enough of them that one repetition lasts long enough to time
        n_episodes = max(1, 10 // n)
        n_steps = n_episodes * episode + 1
        runs = {
            "MRQuarterCar-v0": vector_run("MRQuarterCar-v0", n, n_steps, 0, **kwargs),
            CARTPOLE: vector_run(CARTPOLE, n, n_steps, 0, vectorization_mode="vector_entry_point"),
        }
        res = summary(alternate(runs, reps), "MRQuarterCar-v0", CARTPOLE)
        res.update(num_envs=n, vector_steps_per_rep=n_steps, episode_seconds=episode * 0.005)
        res["ours_us_per_call"] *= n  # per vector step
        res["ref_us_per_call"] *= n
        rows.append(res)
        del runs
    return rows


# -- 3. memory ----------------------------------------------------------------------------------
_MEMORY_SCRIPT = """
import gymnasium as gym, mr_suspension_env
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * {page}
envs = gym.make_vec("MRQuarterCar-v0", num_envs=1, episode_seconds=60.0)  # compile, warm up
envs.reset(seed=0)
envs.step(envs.action_space.sample())
before = rss()
envs = gym.make_vec("MRQuarterCar-v0", num_envs=1024, episode_seconds=60.0)
envs.reset(seed=0)
print(rss() - before)
"""


def bench_memory() -> dict:
    """Resident memory added by 1024 cars with 60 s episodes, after reset (fresh process)."""
    import subprocess

    script = _MEMORY_SCRIPT.format(page=os.sysconf("SC_PAGE_SIZE"))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    if out.returncode:
        return {"error": out.stderr.strip().splitlines()[-1]}
    return {"num_envs": 1024, "episode_seconds": 60.0, "rss_bytes": int(out.stdout.split()[-1])}


# -- 4. accuracy ------------------------------------------------------------------------------
def bench_accuracy(seconds: float) -> dict:
    from benchmarks import core_accuracy

    return core_accuracy.run(seconds=seconds, policies=core_accuracy.shipped_policy())


# -- 4. PPO ---------------------------------------------------------------------------------
class _Timer:
    """Wraps a bound method; accumulates its wall time."""

    def __init__(self, fn):
        self.fn, self.seconds, self.calls = fn, 0.0, 0

    def __call__(self, *args, **kwargs):
        t = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t
            self.calls += 1


def bench_ppo(timesteps: int, n_steps: int) -> dict:
    import torch
    from stable_baselines3 import PPO

    from agents.training.sb3 import make_sb3_vec_env

    torch.set_num_threads(1)
    # compile (or load from numba's cache) the env's kernels for SB3's action types first, on
    # a separate instance, so that neither the timings nor VecNormalize's statistics see it
    warm = make_sb3_vec_env(16, seed=1)
    warm.reset()
    for _ in range(3):
        warm.step(np.zeros((16, 1), dtype=np.float32))
    warm.close()
    venv = make_sb3_vec_env(16, seed=0)
    adapter = venv.unwrapped  # agents.training.sb3.MRQuarterCarSB3VecEnv
    timers = {"env stack": _Timer(venv.step_wait), "SB3 adapter": _Timer(adapter.step_wait)}
    venv.step_wait, adapter.step_wait = timers["env stack"], timers["SB3 adapter"]
    native = []
    for group in adapter.groups:  # the native vector env(s) behind the adapter
        native.append(_Timer(group.step))
        group.step = native[-1]
    agent = PPO("MlpPolicy", venv, n_steps=n_steps, seed=0, device="cpu", verbose=0)
    t = time.perf_counter()
    agent.learn(total_timesteps=timesteps)
    wall = time.perf_counter() - t
    done = agent.num_timesteps
    env_native = sum(n.seconds for n in native)
    return {
        "timesteps": done,
        "n_envs": 16,
        "n_steps": n_steps,
        "wall_s": wall,
        "steps_per_s": done / wall,
        "share_native_env": env_native / wall,
        "share_sb3_adapter": timers["SB3 adapter"].seconds / wall,
        "share_env_stack": timers["env stack"].seconds / wall,
        "us_per_vector_step_native_env": 1e6 * env_native / max(1, native[0].calls),
    }


# -- report ---------------------------------------------------------------------------------
def _fmt(x: float) -> str:
    return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"


def to_markdown(res: dict) -> str:
    m = res["machine"]
    lines = [
        "# Environment speed and substep accuracy",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores; Python {m['python']}, numpy {m['numpy']}, "
        f"numba {m['numba']}, gymnasium {m['gymnasium']}"
        + (f", torch {m['torch']}, SB3 {m['stable_baselines3']}" if "torch" in m else "")
        + f". Load average at start: {m['load_average_at_start']} (other jobs may share the "
        "machine: both envs are timed alternately, medians over "
        f"{res['reps']} repetitions).",
        "",
        "## Steps per second, side by side in one process",
        "",
        "| benchmark | MRQuarterCar-v0 steps/s | CartPole-v1 steps/s | ratio | "
        "MRQuarterCar µs/call | CartPole µs/call |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    s = res["scalar"]
    lines.append(
        f"| `gym.make`, scalar ({s['steps_per_rep']} steps/rep) | {_fmt(s['ours_steps_per_s'])}"
        f" | {_fmt(s['ref_steps_per_s'])} | **{s['ratio']:.2f}x** | "
        f"{s['ours_us_per_call']:.2f} | {s['ref_us_per_call']:.2f} |"
    )
    for v in res["vector"]:
        lines.append(
            f"| `gym.make_vec`, N = {v['num_envs']}, {v['episode_seconds']:g} s episodes "
            f"({v['vector_steps_per_rep']} vector "
            f"steps/rep) | {_fmt(v['ours_steps_per_s'])} | {_fmt(v['ref_steps_per_s'])} | "
            f"**{v['ratio']:.2f}x** | {v['ours_us_per_call']:.1f} | {v['ref_us_per_call']:.1f} |"
        )
    lines += [
        "",
        "Scalar: one `env.step` per call, `reset()` when an episode ends. Vector: steps/s = "
        "N x vector steps/s, µs per vector step; CartPole's vector env is "
        '`vectorization_mode="vector_entry_point"`. Every repetition covers whole episodes, '
        "so each car's autoreset (a settled start on a new road) is included. Actions are "
        "sampled from the action space (uniform 0 to Fy_max: mostly a locked damper). "
        "Both vector envs step every car in the calling thread.",
        "",
        "## Memory",
        "",
        _memory_line(res["memory"]),
        "",
        "## Accuracy at the default settings, sample by sample (vs an independent 10 us solution)",
        "",
        f"`python -m benchmarks.core_accuracy`: {res['accuracy_seconds']:g} s of a class C road "
        "at 20 m/s; error = ||x - x_ref|| / ||x_ref|| over every 5 ms sample.",
        "",
        "| scenario | body acc | susp. defl. | tire load | MR force |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, r in res["accuracy"].items():
        cells = " | ".join(
            f"{100 * r[k]:.2f} %" for k in ("body_acc", "susp_defl", "tire_load", "mr_force")
        )
        lines.append(f"| {name} | {cells} |")
    ppo = res.get("ppo")
    lines += ["", "## PPO training throughput", ""]
    if isinstance(ppo, dict) and "steps_per_s" in ppo:
        lines += [
            "SB3 PPO (MlpPolicy, defaults but `n_steps`), `torch.set_num_threads(1)`, "
            "`agents.training.sb3.make_sb3_vec_env(16, seed=0)`.",
            "",
            "| timesteps | wall s | steps/s | native vector env | + SB3 adapter | "
            "whole env stack (+ VecMonitor, VecNormalize) | native env µs/vector step |",
            "|---:|---:|---:|---:|---:|---:|---:|",
            f"| {ppo['timesteps']} | {ppo['wall_s']:.1f} | {ppo['steps_per_s']:,.0f} | "
            f"{100 * ppo['share_native_env']:.2f} % | {100 * ppo['share_sb3_adapter']:.2f} % | "
            f"{100 * ppo['share_env_stack']:.2f} % | "
            f"{ppo['us_per_vector_step_native_env']:.1f} |",
        ]
    else:
        lines.append(f"Not run: {ppo}")
    lines += ["", "## Targets", "", "| target | measured | met |", "|---|---|---|"]
    for name, value, ok in targets(res):
        lines.append(f"| {name} | {value} | {'yes' if ok else '**no**'} |")
    return "\n".join(lines) + "\n"


def _memory_line(mem: dict) -> str:
    if "rss_bytes" not in mem:
        return f"Not measured: {mem.get('error')}"
    return (
        f"`gym.make_vec(num_envs=1024, episode_seconds=60)` and its reset add "
        f"{mem['rss_bytes'] / 2**20:.2f} MiB of resident memory (fresh process)."
    )


def targets(res: dict) -> list[tuple[str, str, bool]]:
    """(target, measured, met) for each target of the core."""
    scalar = res["scalar"]["ratio"]
    vrow = next(v for v in res["vector"] if v["num_envs"] == 1024 and v["episode_seconds"] == 10)
    one = vrow["ratio"]
    acc = res["accuracy"]
    worst_open = max(acc["open loop"][k] for k in ("body_acc", "susp_defl", "tire_load"))
    worst_sky = max(acc["sky-hook"][k] for k in ("body_acc", "susp_defl", "tire_load"))
    rss = res["memory"].get("rss_bytes", float("inf"))
    out = [
        ("scalar env >= 1.0x CartPole-v1", f"{scalar:.2f}x", scalar >= 1.0),
        (
            "vector env, N = 1024, >= 0.45x CartPole's vector env",
            f"{one:.2f}x",
            one >= 0.45,
        ),
        ("memory, 1024 cars x 60 s, <= 8 MB", f"{rss / 1e6:.2f} MB", rss <= 8e6),
        (
            "open loop: body acc, defl., tire load <= 2 %; MR force <= 2 %",
            f"{100 * worst_open:.2f} %, {100 * acc['open loop']['mr_force']:.2f} %",
            worst_open <= 0.02 and acc["open loop"]["mr_force"] <= 0.02,
        ),
        (
            "sky-hook: body acc, defl., tire load <= 2 %; MR force <= 5 %",
            f"{100 * worst_sky:.2f} %, {100 * acc['sky-hook']['mr_force']:.2f} %",
            worst_sky <= 0.02 and acc["sky-hook"]["mr_force"] <= 0.05,
        ),
    ]
    ppo = res.get("ppo")
    if isinstance(ppo, dict) and "share_env_stack" in ppo:
        share = ppo["share_env_stack"]
        out.append(
            ("env <= 10 % of PPO wall time (whole env stack)", f"{100 * share:.1f} %", share <= 0.1)
        )
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], allow_abbrev=False)
    ap.add_argument("--quick", action="store_true", help="a short run (fewer, shorter reps)")
    ap.add_argument("--out", type=Path, default=OUT_DIR, help="output folder")
    ap.add_argument("--no-ppo", action="store_true", help="skip the PPO benchmark")
    args = ap.parse_args(argv)
    quick = args.quick
    reps = 3 if quick else 7
    res: dict = {"machine": machine(), "quick": quick, "reps": reps}
    print(f"machine: {res['machine']}", flush=True)
    res["scalar"] = bench_scalar(5_000 if quick else 20_000, reps)
    print(f"scalar: {res['scalar']['ratio']:.2f}x CartPole", flush=True)
    res["vector"] = []
    for n, seconds in [(n, None) for n in VECTOR_SIZES] + [(4096, 2.0)]:
        res["vector"] += bench_vector(reps, (n,), seconds)
        print(f"vector N={n}: {res['vector'][-1]['ratio']:.2f}x CartPole", flush=True)
    res["memory"] = bench_memory()
    print(_memory_line(res["memory"]), flush=True)
    res["accuracy_seconds"] = 2.0 if quick else 10.0
    res["accuracy"] = bench_accuracy(res["accuracy_seconds"])
    print("accuracy: done", flush=True)
    if args.no_ppo:
        res["ppo"] = "skipped (--no-ppo)"
    else:
        try:
            res["ppo"] = bench_ppo(8_192 if quick else 49_152, 256 if quick else 1024)
        except ImportError as e:  # pragma: no cover - the training extras are optional here
            res["ppo"] = f"skipped ({e})"
    md = to_markdown(res)
    print(md)
    for name, value, ok in targets(res):
        print(f"{'PASS' if ok else 'FAIL'}  {name}: {value}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "env_speed.md").write_text(md)
    (args.out / "env_speed.json").write_text(json.dumps(res, indent=2, default=float) + "\n")
    return res


if __name__ == "__main__":
    main(sys.argv[1:])
