"""The env in its ecosystem, driven by the real clients: rl-baselines3-zoo trains on
hyperparams/ppo.yml and sac.yml unchanged and enjoys the result; SB3's SubprocVecEnv finds
the env by its namespaced id; Gymnasium's RecordVideo writes a video that plays at the
control rate."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

from mr_suspension_env import ENV_ID

ROOT = Path(__file__).resolve().parent.parent
ZOO = ["--env", ENV_ID, "--gym-packages", "mr_suspension_env", "--num-threads", "1",
       "--device", "cpu"]  # fmt: skip
TINY = {
    "ppo": {"n_envs": 4, "n_steps": 128, "batch_size": 256},
    "sac": {"n_envs": 2, "learning_starts": 200, "buffer_size": 5000, "batch_size": 64},
}
STEPS = {"ppo": 2048, "sac": 1000}


def _zoo(module: str, args: list[str], cwd: Path) -> str:
    res = subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, capture_output=True,
                         text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    return res.stdout


@pytest.mark.slow  # two zoo trainings in subprocesses
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_zoo_trains_on_the_yaml_unchanged_and_enjoys_the_result(tmp_path, algo):
    pytest.importorskip("rl_zoo3", reason="the zoo extra is not installed")
    conf = ROOT / "hyperparams" / f"{algo}.yml"
    entry = yaml.safe_load(conf.read_text())[ENV_ID]
    # the zoo's --env-kwargs replaces the file's env_kwargs (train.py merges them): repeat them
    env_kwargs = [f"{k}:{v!r}" for k, v in (entry.get("env_kwargs") or {}).items()]
    _zoo("rl_zoo3.train", ["--algo", algo, *ZOO, "--conf-file", str(conf), "-n",
                           str(STEPS[algo]), "--eval-freq", "-1", "-f", "logs", "--seed", "0",
                           "--log-interval", "-1", "--env-kwargs", "episode_seconds:0.5",
                           *env_kwargs,
                           "--hyperparams", *(f"{k}:{v}" for k, v in TINY[algo].items())],
        tmp_path)  # fmt: skip
    exp = tmp_path / "logs" / algo / f"{ENV_ID}_1"
    assert (exp / f"{ENV_ID}.zip").is_file() and (exp / ENV_ID / "vecnormalize.pkl").is_file()
    saved = yaml.unsafe_load((exp / ENV_ID / "config.yml").read_text())  # zoo's OrderedDict
    assert dict(saved)["env_wrapper"] == entry["env_wrapper"]  # the package's action map
    from stable_baselines3 import PPO, SAC

    model = {"ppo": PPO, "sac": SAC}[algo].load(exp / f"{ENV_ID}.zip", device="cpu")
    assert model.num_timesteps >= STEPS[algo]
    assert model.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)  # the map's space
    # train.py on the same file and seed trains the same policy, to the last bit
    from agents.training.config import resolve_config
    from agents.training.trainer import train

    cfg = resolve_config(algo, seed=0, timesteps=STEPS[algo], env_kwargs={"episode_seconds": 0.5},
                         overrides=dict(TINY[algo]))  # fmt: skip
    train(cfg, tmp_path / "ours", progress_bar=False, tensorboard=False)
    ours = type(model).load(tmp_path / "ours" / "model.zip", device="cpu")
    assert ours.num_timesteps == model.num_timesteps
    theirs = model.policy.state_dict()
    for key, value in ours.policy.state_dict().items():
        assert torch.equal(value, theirs[key]), key
    out = _zoo("rl_zoo3.enjoy", ["--algo", algo, *ZOO, "-f", "logs", "--exp-id", "1", "-n",
                                 "250", "--no-render"], tmp_path)  # fmt: skip
    lengths = [int(x) for x in re.findall(r"Episode Length (\d+)", out)]
    assert lengths and all(n == 100 for n in lengths)  # 0.5 s episodes at 5 ms (args.yml)
    mean = float(re.search(r"Mean reward: (-?[\d.]+)", out).group(1))
    assert math.isfinite(mean) and mean < 0


def test_yaml_env_entries_hold_only_what_the_zoo_and_the_algorithm_take():
    import inspect

    from stable_baselines3 import PPO, SAC

    zoo_keys = {"n_timesteps", "n_envs", "normalize", "env_wrapper", "policy", "callback",
                "frame_stack", "vec_env_wrapper", "normalize_kwargs", "env_kwargs"}  # fmt: skip
    for algo, cls in (("ppo", PPO), ("sac", SAC)):
        table = yaml.safe_load((ROOT / "hyperparams" / f"{algo}.yml").read_text())
        accepted = zoo_keys | set(inspect.signature(cls.__init__).parameters)
        assert set(table[ENV_ID]) <= accepted, set(table[ENV_ID]) - accepted
        assert set(table) == {ENV_ID, "project"}


def test_subproc_vec_env_finds_the_namespaced_id():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from mr_suspension_env.wrappers import ForceMapAction

    # spawned workers start from a bare interpreter: the "module:" prefix imports the package
    # one worker is enough to show it, and each costs a fresh interpreter
    venv = make_vec_env(
        "mr_suspension_env:MRQuarterCar-v0",
        n_envs=1,
        seed=0,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": "spawn"},
        env_kwargs={"episode_seconds": 0.1},
        wrapper_class=ForceMapAction,
    )
    try:
        obs = venv.reset()
        assert obs.shape == (1, 9)
        for _ in range(25):
            obs, rew, done, info = venv.step(np.zeros((1, 1), np.float32))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
    finally:
        venv.close()


def test_record_video_plays_at_the_control_rate(tmp_path):
    pytest.importorskip("moviepy", reason="the video extra is not installed")
    from gymnasium.wrappers import RecordVideo
    from moviepy import VideoFileClip

    control_dt = 0.005
    control_hz = 1.0 / control_dt
    env = gym.make(ENV_ID, render_mode="rgb_array", episode_seconds=0.25, control_dt=control_dt)
    # one frame per control step: the env's render_fps is the control rate (real time)
    folder = tmp_path / "videos"
    env = RecordVideo(env, str(folder), episode_trigger=lambda _: True, disable_logger=True)
    env.reset(seed=0)
    done, frames = False, 1  # the reset frame, then one per step
    while not done:
        *_, terminated, truncated, _ = env.step(np.array([300.0], np.float32))
        done, frames = terminated or truncated, frames + 1
    env.close()
    assert frames == 51
    (video,) = folder.glob("*.mp4")
    clip = VideoFileClip(str(video))
    try:
        assert clip.fps == pytest.approx(control_hz)
        # 51 frames at 200 fps: 0.255 s of video for 0.25 s of driving (moviepy rounds to 10 ms)
        assert clip.duration == pytest.approx(frames / control_hz, abs=0.0051)
    finally:
        clip.close()


@pytest.mark.parametrize(("control_dt", "fps"), [(0.005, 200.0), (0.02, 50.0)])
def test_env_render_fps_is_the_control_rate(control_dt, fps):
    env = gym.make(ENV_ID, control_dt=control_dt, physics_dt=0.001)
    assert env.metadata["render_fps"] == pytest.approx(fps)


def test_the_env_installs_and_steps_without_the_training_stack():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    required = {re.split(r"[<>=\[ ;]", d)[0].lower() for d in project["dependencies"]}
    assert required == {"numpy", "scipy", "numba", "llvmlite", "gymnasium", "pillow", "matplotlib"}
    extras = project["optional-dependencies"]
    assert {"train", "tune", "export", "video", "zoo", "dev"} <= set(extras)
    # the env, its wrappers, the baselines and the benchmark import none of the heavy stack
    script = (
        "import sys\n"
        "HEAVY = ('torch', 'stable_baselines3', 'optuna', 'onnxruntime', 'moviepy')\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in HEAVY:\n"
        "            raise ImportError(f'{name} is not installed')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import gymnasium as gym, numpy as np\n"
        "import mr_suspension_env\n"
        "from mr_suspension_env.wrappers import DampingMapAction\n"
        "from agents import Skyhook, evaluate\n"
        "env = DampingMapAction(gym.make('MRQuarterCar-v0', episode_seconds=0.1))\n"
        "env.reset(seed=0)\n"
        "for _ in range(20):\n"
        "    r = env.step(np.array([0.5]))[1]\n"
        "assert np.isfinite(r)\n"
        "assert np.isfinite(evaluate(Skyhook(), n_roads=1, episode_seconds=0.1)['mean_return'])\n"
        "assert not [m for m in sys.modules if m.split('.')[0] in HEAVY]\n"
    )
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
