"""Runs survive faults: kill -9 then --resume completes the run to the same step count as an
uninterrupted one; resume reads the run's own config.yml and falls back past corrupt
checkpoints; corrupt or missing run files give one line naming the file."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from stable_baselines3 import PPO

from agents.cli.main import main
from agents.files import atomic_write
from agents.training.config import load_run_config, resolve_config
from agents.training.trainer import train

ROOT = Path(__file__).resolve().parent.parent
SHORT = {"episode_seconds": 0.5}
OVER = {"n_envs": 4, "n_steps": 32, "batch_size": 128, "pretrain": {}, "checkpoint_freq": 256}
FLAGS = ["--set", "n_envs=4", "--set", "n_steps=32", "--set", "batch_size=128",
         "--set", "pretrain={}", "--set", "checkpoint_freq=256",
         "--env-kwargs", "episode_seconds=0.5", "--no-progress", "--no-benchmark"]  # fmt: skip
STEPS = 3072  # 24 rollouts of 4 x 32 steps


def _steps(run: Path) -> int:
    return PPO.load(run / "model.zip", device="cpu").num_timesteps


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("faults") / "run"
    cfg = resolve_config("ppo", seed=5, timesteps=1024, env_kwargs=SHORT, overrides=OVER)
    train(cfg, run, progress_bar=False, tensorboard=False)
    return run


@pytest.mark.slow  # a training killed and resumed in subprocesses
def test_kill_9_then_resume_completes_the_run(tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "train.py"), "--timesteps", str(STEPS), "--seed", "3",
           "--run-dir", str(run), *FLAGS]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    try:
        while not list((run / "checkpoints").glob("model_*_steps.zip")):
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "no checkpoint within 120 s"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert not (run / "model.zip").exists(), "killed before the end of training"
    config_before = (run / "config.yml").read_text()
    res = subprocess.run([sys.executable, str(ROOT / "train.py"), "--resume", "--run-dir",
                          str(run), "--no-progress", "--no-benchmark"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    assert "resuming from" in res.stdout and "model_" in res.stdout
    assert (run / "config.yml").read_text() == config_before  # its own config, unchanged
    # an uninterrupted run of the same config ends on the same step count
    reference = tmp_path / "reference"
    train(load_run_config(run), reference, progress_bar=False, tensorboard=False)
    assert _steps(run) == _steps(reference) == STEPS


def test_resume_falls_back_past_corrupt_checkpoints(tmp_path, tiny_run):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    ckpts = sorted((run / "checkpoints").glob("model_*_steps.zip"),
                   key=lambda p: int(p.stem.split("_")[1]))  # fmt: skip
    assert len(ckpts) >= 3
    newest, second = ckpts[-1], ckpts[-2]
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])  # truncated
    stats = second.with_name(second.name.replace("model_", "model_vecnormalize_")).with_suffix(
        ".pkl"
    )
    stats.write_bytes(stats.read_bytes()[:20])  # the second newest lost its statistics
    (run / "model.zip").unlink()
    config = load_run_config(run)
    config["n_timesteps"] = 1536
    said: list[str] = []
    train(config, run, resume=True, progress_bar=False, tensorboard=False, log=said.append)
    assert said[0].startswith(f"skipping checkpoint {newest}")
    assert said[1].startswith(f"skipping checkpoint {second}")
    third = ckpts[-3].name
    assert said[2].startswith("resuming from") and third in said[2]
    assert _steps(run) == 1536


def test_resume_may_only_extend_n_timesteps(tmp_path, tiny_run, capsys):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    assert main(["--resume", "--run-dir", str(run), "--timesteps", "512"]) == 2
    assert "may only extend" in capsys.readouterr().err
    assert main(["--resume", "--run-dir", str(run), "--timesteps", "1280", "--no-progress",
                 "--no-benchmark"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "extends n_timesteps 1024 -> 1280" in out
    assert yaml.safe_load((run / "config.yml").read_text())["n_timesteps"] == 1280
    assert _steps(run) == 1280


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


@pytest.mark.parametrize(
    "damage, culprit",
    [
        (lambda r: _truncate(r / "model.zip"), "model.zip is corrupt"),
        (lambda r: (r / "model.zip").unlink(), "model.zip is missing"),
        (lambda r: _truncate(r / "vecnormalize.pkl"), "vecnormalize.pkl is corrupt"),
        (lambda r: (r / "config.yml").write_text("algo: [ppo\n"), "config.yml is corrupt"),
        (lambda r: (r / "config.yml").write_bytes(b"\xff\xfe\x00garbage"), "config.yml"),
        (lambda r: (r / "config.yml").unlink(), "config.yml is missing"),
    ],
)
def test_corrupt_run_files_give_one_line_naming_the_file(tmp_path, tiny_run, capsys, damage,
                                                         culprit):  # fmt: skip
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    damage(run)
    out = tmp_path / "eval"
    assert main(["evaluate", "--model", str(run), "--out", str(out), "--n-roads", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and culprit in err[0] and str(run) in err[0]
    assert not out.exists()


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path):
    target = tmp_path / "model.zip"
    target.write_bytes(b"old and complete")

    def fail(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(target, fail)
    assert target.read_bytes() == b"old and complete"
    assert [p.name for p in tmp_path.iterdir()] == ["model.zip"]  # no temp file left
    atomic_write(target, lambda tmp: tmp.write_bytes(b"new"))
    assert target.read_bytes() == b"new"


def _saved_steps(run: Path) -> list[int]:
    return sorted(
        int(p.stem.split("_")[1]) for p in (run / "checkpoints").glob("model_*_steps.zip")
    )


def test_checkpoints_count_steps_from_the_run_start_not_after_the_warm_start(tmp_path):
    # the warm start's critic phase already took 256 steps; a run of 768 with
    # checkpoint_freq 512 must still checkpoint when it passes 512, and at its end
    over = dict(OVER, n_steps=64, checkpoint_freq=512, checkpoint_seconds=1e9,
                pretrain={"samples": 256, "epochs": 1, "critic_warmup": 256})  # fmt: skip
    cfg = resolve_config("ppo", seed=6, timesteps=768, env_kwargs=SHORT, overrides=over)
    train(cfg, tmp_path / "run", progress_bar=False, tensorboard=False)
    assert _saved_steps(tmp_path / "run") == [512, 768]


def test_timed_checkpoints_are_written_and_pruned(tmp_path):
    # every rollout start is "due" with checkpoint_seconds=0; the step-multiple checkpoints
    # stay, the time-triggered ones are pruned down to the two newest checkpoints
    over = dict(OVER, checkpoint_freq=512, checkpoint_seconds=0.0)
    cfg = resolve_config("ppo", seed=7, timesteps=1280, env_kwargs=SHORT, overrides=over)
    train(cfg, tmp_path / "run", progress_bar=False, tensorboard=False)
    steps = _saved_steps(tmp_path / "run")
    assert steps[-1] == 1280 and {512, 1024} <= set(steps)
    timed = [s for s in steps if s % 512]
    assert set(timed) <= set(steps[-2:]), steps  # older timed checkpoints were pruned
    for s in steps:  # every kept checkpoint is complete
        assert (tmp_path / "run" / "checkpoints" / f"model_vecnormalize_{s}_steps.pkl").is_file()
