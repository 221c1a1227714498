"""The training pipeline end to end on tiny budgets: CLI smoke run, save/load, resume, and the
shipped policy's contract."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.evaluation.episodes import evaluate
from agents.training.config import resolve_config
from agents.training.runs import PRETRAINED_DIR, load_policy, load_pretrained
from agents.training.trainer import train
from mr_suspension_env import QuarterCarParams
from mr_suspension_env.wrappers import observation_scales

ROOT = Path(__file__).resolve().parent.parent
TINY = {
    "n_envs": 4,
    "n_steps": 64,
    "batch_size": 128,
    "checkpoint_freq": 512,
    "eval_in_background": False,  # make run's background scoring: test_callbacks
    "pretrain": {
        "teacher": "clipped_lqr",
        "teacher_kwargs": {"q_susp_defl": 2.5, "r_force": 2.0},
        "samples": 2000,
        "epochs": 2,
        "critic_warmup": 256,
    },
}
SHORT = {"episode_seconds": 0.5}


def _tiny_config(timesteps=1024, seed=1):
    return resolve_config("ppo", seed=seed, timesteps=timesteps, env_kwargs=SHORT, overrides=TINY)


@pytest.mark.parametrize(
    "recipe",
    [
        pytest.param([], id="make-run"),  # PPO from scratch
        pytest.param(
            [
                "--conf-file",
                str(ROOT / "hyperparams" / "ppo_bc.yml"),
                "--set",
                "pretrain.samples=2000",
                "--set",
                "pretrain.epochs=2",
                "--set",
                "pretrain.critic_warmup=256",
            ],
            marks=pytest.mark.slow,
            id="behaviour-cloning",
        ),
    ],
)
def test_cli_smoke_run_writes_results(tmp_path, recipe):
    run = tmp_path / "run"
    cmd = [
        sys.executable, str(ROOT / "train.py"), "--timesteps", "1024", "--n-roads", "2",
        "--no-robustness", "--no-progress", "--run-dir", str(run),
        "--set", "n_envs=4", "--set", "n_steps=64", "--set", "batch_size=128",
        "--set", "eval_roads=2", "--env-kwargs", "episode_seconds=2", *recipe,
    ]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Standard benchmark" in out.stdout and "validation roads, seeds 2000+" in out.stdout
    assert "ppo vs skyhook" in out.stdout
    split = re.search(r"trained in (\d+) s \((\d+) s learning, (\d+) s scoring", out.stdout)
    assert split, out.stdout[:2000]  # where the time went, summing to the total (rounded)
    assert abs(int(split[2]) + int(split[3]) - int(split[1])) <= 1
    files = ("model.zip", "vecnormalize.pkl", "config.yml", "validation_benchmark.csv")
    for name in (*files, "validation_benchmark.json"):
        assert (run / name).exists(), name
    assert not (run / "benchmark.json").exists()  # the evaluation roads: train.py evaluate's
    rows = json.loads((run / "validation_benchmark.json").read_text())
    assert {r["policy"] for r in rows} >= {"passive", "skyhook", "clipped_lqr", "ppo"}
    assert any((run / "tb").rglob("events.out.tfevents.*"))


def test_save_load_round_trip_reproduces_evaluation_exactly(tmp_path):
    policy, _ = train(_tiny_config(), tmp_path, progress_bar=False, tensorboard=False)
    again = load_policy(tmp_path)
    a = evaluate(policy, n_roads=2, **SHORT)
    b = evaluate(again, n_roads=2, **SHORT)
    assert a == b


def test_resume_continues_from_the_last_checkpoint(tmp_path):
    train(_tiny_config(timesteps=1024), tmp_path, progress_bar=False, tensorboard=False)
    ckpts = sorted((tmp_path / "checkpoints").glob("model_*_steps.zip"))
    assert ckpts, "checkpoints are written during training"
    # "interrupted": the final model is lost, only checkpoints remain; resume to a larger budget
    (tmp_path / "model.zip").unlink()
    train(
        _tiny_config(timesteps=2048), tmp_path, resume=True, progress_bar=False, tensorboard=False
    )
    from stable_baselines3 import PPO

    model = PPO.load(tmp_path / "model.zip", device="cpu")
    assert 2048 <= model.num_timesteps < 2048 + 4 * 64  # continued, not restarted from zero


def test_zoo_linear_schedule_anneals_the_learning_rate_to_zero(tmp_path):
    over = {**TINY, "pretrain": {}, "learning_rate": "lin_1e-3", "clip_range": "lin_0.2"}
    cfg = resolve_config("ppo", seed=1, timesteps=1024, env_kwargs=SHORT, overrides=over)
    assert cfg["algo_kwargs"]["learning_rate"] == "lin_1e-3"  # config.yml stays plain data
    train(cfg, tmp_path, progress_bar=False, tensorboard=False)
    from stable_baselines3 import PPO

    model = PPO.load(tmp_path / "model.zip", device="cpu")
    assert model.lr_schedule(1.0) == pytest.approx(1e-3)
    assert model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    assert model.clip_range(0.5) == pytest.approx(0.1)
    # the last update ran at the end of the budget, where the schedule reaches 0
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-12)


def test_the_zoo_policy_kwargs_string_builds_the_named_activation(tmp_path):
    import torch.nn as nn
    from stable_baselines3 import PPO

    text = "dict(net_arch=[8, 8], log_std_init=-1.0, activation_fn=nn.ReLU)"
    over = {**TINY, "pretrain": {}, "policy_kwargs": text}
    cfg = resolve_config("ppo", seed=1, timesteps=256, env_kwargs=SHORT, overrides=over)
    assert cfg["algo_kwargs"]["policy_kwargs"] == text  # config.yml keeps the zoo's form
    train(cfg, tmp_path, progress_bar=False, tensorboard=False)
    net = PPO.load(tmp_path / "model.zip", device="cpu").policy.mlp_extractor.policy_net
    kinds = [type(m) for m in net]
    assert kinds == [nn.Linear, nn.ReLU, nn.Linear, nn.ReLU]
    assert net[0].out_features == 8


@pytest.mark.parametrize(
    "text, words",
    [
        ("dict(activation_fn=os.system)", "only nn.<activation>"),
        ("dict(activation_fn=nn.Sigmoidal)", "only nn.<activation>"),
        ("dict(net_arch=[64, x])", "not a literal"),
        ("list(net_arch=[64])", "must read dict"),
        ("dict(net_arch=[64]", "not a dict"),
    ],
)
def test_bad_policy_kwargs_strings_are_refused_without_evaluating_them(text, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        resolve_config("ppo", overrides={"policy_kwargs": text})


@pytest.mark.parametrize("value", ["exp_3e-4", "lin_", "lin_-1e-3", "lin_nan", "3e-4"])
def test_bad_schedule_strings_name_the_hyperparameter(value):
    with pytest.raises(ValueError, match="learning_rate must be a number or 'lin_<value>'"):
        resolve_config("ppo", overrides={"learning_rate": value})


def test_eval_roads_reaching_the_evaluation_roads_are_refused_by_name(tmp_path):
    """8001 validation roads from the first one (2000) would end on road 10000, an evaluation
    road: refused when the config is resolved, naming ``eval_roads``; and ``train`` refuses a
    hand-made config the same way before it writes anything into the run folder."""
    with pytest.raises(ValueError, match=r"eval_roads: 8001 seeds do not fit in the validation"):
        resolve_config("ppo", overrides={"eval_roads": 8001})
    config = _tiny_config()
    config["eval_roads"] = 8001
    run = tmp_path / "run"
    with pytest.raises(ValueError, match=r"eval_roads"):
        train(config, run, progress_bar=False, tensorboard=False)
    assert not run.exists()


def test_training_seeds_exclude_evaluation_seeds():
    with pytest.raises(ValueError, match="seed"):
        resolve_config("ppo", seed=10_000)


@pytest.mark.parametrize("name", ["generalist", "specialist"])
def test_load_pretrained_contract(name):
    if not (PRETRAINED_DIR / name / "model.zip").exists():
        pytest.fail(f"the shipped {name} policy is missing from {PRETRAINED_DIR / name}")
    pol = load_pretrained(name)
    fmax = QuarterCarParams().max_yield_force
    rng = np.random.default_rng(0)
    obs = (rng.normal(size=(5, 9)) * [0.2, 0.4, 0.3, 0.01, 0.3, 0.01, 0.003, 3, 100]).astype(
        np.float32
    )
    force, state = pol.predict(obs, deterministic=True)
    assert force.shape == (5, 1) and force.dtype == np.float32
    if name == "generalist":  # stateful: the running mean square and count of the episode
        np.testing.assert_allclose(state[:, 1], 1.0)
        z = obs[:, :9] / observation_scales()
        np.testing.assert_allclose(state[:, 0], np.mean(z.astype(np.float64) ** 2, axis=1))
        nxt, state2 = pol.predict(obs, state=state, episode_start=np.zeros(5, bool))
        np.testing.assert_allclose(state2[:, 1], 2.0)
    else:
        assert state is None
    assert np.all((force >= 0) & (force <= fmax))
    single, _ = pol.predict(obs[0])
    assert single.shape == (1,)
    # float32 matmuls round differently for a batch of 1 and of 5: ~1e-6 relative
    np.testing.assert_allclose(single, force[0], rtol=1e-5)
    np.testing.assert_array_equal(pol.predict(obs)[0], force)  # deterministic


def test_sac_runs_through_the_same_pipeline(tmp_path):
    cfg = resolve_config(
        "sac",
        seed=2,
        timesteps=600,
        env_kwargs=SHORT,
        overrides={"n_envs": 2, "learning_starts": 100, "buffer_size": 1000, "batch_size": 32},
    )
    policy, _ = train(cfg, tmp_path, progress_bar=False, tensorboard=False)
    force, _ = policy.predict(np.zeros((3, 9), np.float32))
    assert force.shape == (3, 1) and np.all(force >= 0)
    assert evaluate(load_policy(tmp_path), n_roads=1, **SHORT) == evaluate(
        policy, n_roads=1, **SHORT
    )


def test_tune_runs_a_trial_into_sqlite_storage(tmp_path, monkeypatch):
    import agents.training.tuning as tuning

    real = tuning.sample_overrides

    def tiny(trial):
        hp, env_kwargs = real(trial)
        hp.update(n_envs=4, n_steps=64, batch_size=128)
        hp["pretrain"].update(samples=1000, epochs=1, critic_warmup=256)
        return hp, dict(env_kwargs, **SHORT)

    monkeypatch.setattr(tuning, "sample_overrides", tiny)
    storage = f"sqlite:///{tmp_path}/optuna.db"
    study = tuning.tune(1, storage, "t", trial_timesteps=512, n_roads=1)
    assert len(study.trials) == 1 and np.isfinite(study.best_value)
    again = tuning.tune(1, storage, "t", trial_timesteps=512, n_roads=1)  # joins the study
    assert len(again.trials) == 2


def test_sac_checkpoints_keep_the_replay_buffer_and_resume_continues(tmp_path):
    over = {"n_envs": 2, "learning_starts": 100, "buffer_size": 2000, "batch_size": 32,
            "checkpoint_freq": 200}  # fmt: skip
    cfg = resolve_config("sac", seed=3, timesteps=400, env_kwargs=SHORT, overrides=over)
    train(cfg, tmp_path, progress_bar=False, tensorboard=False)
    assert sorted((tmp_path / "checkpoints").glob("model_replay_buffer_*_steps.pkl"))
    cfg2 = resolve_config("sac", seed=3, timesteps=600, env_kwargs=SHORT, overrides=over)
    train(cfg2, tmp_path, resume=True, progress_bar=False, tensorboard=False)
    from stable_baselines3 import SAC

    model = SAC.load(tmp_path / "model.zip", device="cpu")
    assert 600 <= model.num_timesteps < 600 + 2 * 2


def test_averaged_checkpoints_are_the_parameter_mean_and_load_as_a_run(tmp_path):
    """experiments.average_checkpoints: the averaged network is the uniform mean of the
    checkpoints' parameters, with the last one's normalisation, and loads as a run folder."""
    import torch
    from stable_baselines3 import PPO

    from experiments.average_checkpoints import average

    run = tmp_path / "run"
    train(_tiny_config(timesteps=2048), run, progress_bar=False, tensorboard=False)
    steps = sorted(int(p.stem.split("_")[1]) for p in (run / "checkpoints").glob("model_*.zip"))
    assert len(steps) >= 2
    steps = steps[-2:]
    out = average(run, tmp_path / "avg", steps)
    models = [PPO.load(run / "checkpoints" / f"model_{s}_steps.zip", device="cpu") for s in steps]
    mean = PPO.load(out / "model.zip", device="cpu").policy.state_dict()
    first, last = (m.policy.state_dict() for m in models)
    assert any(not torch.equal(first[k], last[k]) for k in first)  # training moved them
    for k in first:
        torch.testing.assert_close(mean[k], (first[k] + last[k]) / 2, rtol=0, atol=1e-7)
    norm = run / "checkpoints" / f"model_vecnormalize_{steps[-1]}_steps.pkl"
    assert (out / "vecnormalize.pkl").read_bytes() == norm.read_bytes()
    policy = load_policy(out)
    assert np.all(
        np.isfinite(evaluate(policy, n_roads=1, seed=2000, episode_seconds=0.5)["rms_body_acc"])
    )
    with pytest.raises(ValueError, match="steps"):
        average(run, tmp_path / "avg1", steps[:1])
