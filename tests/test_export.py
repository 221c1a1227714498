"""ONNX export: one graph from raw observations to newtons that onnxruntime runs without SB3
or torch, equal to ``predict`` within 0.5 N or 0.1 %, for both action maps; a sensor policy's
graph, the Kalman filter inside, within 0.001 N (docs/sensors.md)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime", reason="the export extra is not installed")

from agents.export.graph import NumpyPolicy
from agents.export.onnx import check_export, export_onnx, onnx_inputs  # noqa: E402
from agents.training.config import resolve_config
from agents.training.runs import PRETRAINED_DIR, load_policy
from agents.training.trainer import train  # noqa: E402
from mr_suspension_env.env import OBSERVATION_NAMES  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _within_tolerance(got, expected):
    got, expected = np.asarray(got, np.float64), np.asarray(expected, np.float64)
    return np.all(np.abs(got - expected) <= np.maximum(0.5, 1e-3 * np.abs(expected)))


def _tiny_damping_ppo(tmp_path_factory, name, **extra):
    over = {"n_envs": 4, "n_steps": 64, "batch_size": 128, "pretrain": {},
            "eval_in_background": False,
            "force_map": {"cap": 4000.0, "exponent": 1.0, "mode": "damping"},
            "policy_kwargs": {"net_arch": [16, 16], "log_std_init": -1.0}, **extra}  # fmt: skip
    cfg = resolve_config("ppo", seed=4, timesteps=256, env_kwargs={"episode_seconds": 0.5},
                         overrides=over)  # fmt: skip
    run = tmp_path_factory.mktemp(name)
    policy, _ = train(cfg, run, progress_bar=False, tensorboard=False)
    return run, policy


@pytest.fixture(scope="module")
def damping_ppo(tmp_path_factory):
    """A small PPO with the damping map: the graph must carry |x2' - x1'| through."""
    return _tiny_damping_ppo(tmp_path_factory, "ppo_damping")


@pytest.fixture(scope="module")
def rms_command_ppo(tmp_path_factory):
    """One that reads its running-RMS observation and its previous command."""
    return _tiny_damping_ppo(tmp_path_factory, "ppo_rms_command", observation="running_rms_command")


@pytest.fixture(scope="module")
def clipped_ppo(tmp_path_factory):
    """One with the clipped desired-force map: the graph must give the force only where the
    damper can."""
    fm = {"cap": 2000.0, "exponent": 1.0, "mode": "clipped"}
    return _tiny_damping_ppo(tmp_path_factory, "ppo_clipped", force_map=fm)


def _policies(damping_ppo, rms_command_ppo, clipped_ppo):
    out = [("ppo_damping", damping_ppo[1]), ("ppo_rms_command", rms_command_ppo[1])]
    out.append(("ppo_clipped", clipped_ppo[1]))
    # the shipped policies are part of the package: a missing one fails here, never skips
    out += [(n, load_policy(PRETRAINED_DIR / n)) for n in ("generalist", "specialist", "preview")]
    return out


def test_onnx_equals_predict_on_real_episodes(tmp_path, damping_ppo, rms_command_ppo, clipped_ppo):
    import onnxruntime as ort

    for name, policy in _policies(damping_ppo, rms_command_ppo, clipped_ppo):
        path = export_onnx(policy, tmp_path / f"{name}.onnx")
        report = check_export(policy, path, repeats=20)
        assert report["n_obs"] == 2000
        assert report["max_rel_excess"] <= 1.0, (name, report)
        # an arbitrary batch size, and observations far from the training distribution
        rng = np.random.default_rng(7)
        obs = (rng.normal(size=(33, 9)) * [0.5, 1, 1, 0.05, 1, 0.02, 0.01, 10, 2000]).astype(
            np.float32
        )
        n_preview = (policy.env_kwargs or {}).get("preview_points", 0)
        if n_preview:  # road elevations ahead, m
            obs = np.hstack([obs, rng.normal(0, 0.01, (33, n_preview)).astype(np.float32)])
        # the memory of a stateful policy: its previous command (N), or the running mean
        # square and count of the observations (and the previous command)
        previous = rng.uniform(0.0, 3000.0, 33)
        if policy.observation.startswith("running_rms"):
            memory = [rng.uniform(0.2, 5.0, 33), rng.integers(0, 900, 33)]
            if policy.observation == "running_rms_command":
                memory.append(previous)
            previous = np.column_stack(memory)
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        feeds = onnx_inputs(policy, obs, previous)
        outputs = sess.run(None, feeds)
        got = outputs[0]
        assert got.shape == (33, 1) and got.dtype == np.float32
        state = None
        if len(feeds) == 2:
            state = next(v for k, v in feeds.items() if k != "obs").astype(np.float64)
        expected, next_state = policy.predict(obs, state=state)
        assert _within_tolerance(got, expected), name
        assert _within_tolerance(NumpyPolicy(policy)(obs, state), expected), name
        if policy.observation.startswith("running_rms"):  # the graph returns the new memory
            np.testing.assert_allclose(outputs[1], next_state, rtol=1e-5)


def test_a_graph_with_a_prediction_horizon_is_the_policy_behind_the_predictor(tmp_path):
    """``horizon``: the graph acts on the observation predicted that far ahead, equal to the
    policy behind ``StatePredictor`` (running-RMS memory included), and not to the plain
    policy; the same for the numpy forward."""
    import onnxruntime as ort

    from agents.controllers.compensation import StatePredictor

    policy = load_policy(PRETRAINED_DIR / "generalist")
    path = export_onnx(policy, tmp_path / "ahead.onnx", horizon=0.006)
    report = check_export(policy, path, repeats=5, horizon=0.006)
    assert report["max_rel_excess"] <= 1.0, report
    rng = np.random.default_rng(8)
    obs = (rng.normal(size=(20, 9)) * [0.2, 0.5, 0.5, 0.01, 0.5, 0.01, 0.003, 3, 1000]).astype(
        np.float32
    )
    memory = np.column_stack([rng.uniform(0.2, 5.0, 20), rng.integers(0, 900, 20)])
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got, next_memory = sess.run(None, onnx_inputs(policy, obs, memory))
    ahead, ahead_memory = StatePredictor(policy, 0.006).predict(obs, state=memory)
    plain, _ = policy.predict(obs, state=memory)
    assert _within_tolerance(got, ahead)
    assert not _within_tolerance(got, plain)  # the prediction is in the graph
    np.testing.assert_allclose(next_memory, ahead_memory, rtol=1e-5)
    assert _within_tolerance(NumpyPolicy(policy, 0.006)(obs, memory), ahead)
    with pytest.raises(ValueError, match="horizon"):
        export_onnx(policy, tmp_path / "bad.onnx", horizon=-0.001)


def test_the_prediction_is_a_linear_map_of_the_observation():
    from agents.controllers.baselines import Passive
    from agents.controllers.compensation import StatePredictor

    pred = StatePredictor(Passive(), 0.008)
    rng = np.random.default_rng(9)
    obs = rng.normal(size=(6, 9 + 4)) * 0.1
    np.testing.assert_allclose(
        pred.predicted(obs), (obs @ pred.matrix(13).T).astype(np.float32), rtol=1e-6, atol=1e-7
    )
    np.testing.assert_array_equal(pred.matrix(13)[9:, 9:], np.eye(4))
    np.testing.assert_array_equal(StatePredictor(Passive(), 0.0).matrix(), np.eye(9))
    with pytest.raises(ValueError, match="width"):
        pred.matrix(5)


def test_damping_graph_scales_with_relative_velocity(tmp_path, damping_ppo):
    """The graph's force is the network's damping coefficient times |x2' - x1'|: zero without
    relative motion, the same for either sign of it, and proportional to it."""
    import onnxruntime as ort

    policy = damping_ppo[1]
    path = export_onnx(policy, tmp_path / "p.onnx")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(3)
    obs = (rng.normal(size=(8, 9)) * [0.2, 0.5, 0.5, 0.01, 0.5, 0.01, 0.003, 3, 1000]).astype(
        np.float32
    )
    obs[:, OBSERVATION_NAMES.index("susp_vel")] = [0.0, 0.05, -0.05, 0.1, -0.2, 0.3, 0.4, -0.4]
    (force,) = sess.run(None, {"obs": obs})
    action, _ = policy.model.predict(policy.normalize(obs), deterministic=True)
    fm = policy.force_map
    coefficient = fm.cap * ((np.clip(action[:, 0], -1, 1) + 1) / 2) ** fm.exponent
    assert np.all(coefficient > 0)  # so the check below sees the velocity's own factor
    expected = coefficient * np.abs(obs[:, OBSERVATION_NAMES.index("susp_vel")])
    assert force[0, 0] == 0.0
    assert _within_tolerance(force[:, 0], expected), (force[:, 0], expected)


def test_onnx_runs_without_torch_or_sb3(tmp_path, damping_ppo):
    out = export_onnx(damping_ppo[1], tmp_path / "policy.onnx")
    assert not list(tmp_path.glob("*.data"))  # the weights are inside the one file
    obs = np.random.default_rng(0).normal(size=(4, 9)).astype(np.float32)
    expected = damping_ppo[1].predict(obs)[0]
    np.save(tmp_path / "obs.npy", obs)
    script = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('torch', 'stable_baselines3'):\n"
        "            raise ImportError(name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import numpy as np, onnxruntime as ort\n"
        f"s = ort.InferenceSession({str(out)!r}, providers=['CPUExecutionProvider'])\n"
        f"np.save({str(tmp_path / 'f.npy')!r}, "
        f"s.run(None, {{'obs': np.load({str(tmp_path / 'obs.npy')!r})}})[0])\n"
    )
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    assert _within_tolerance(np.load(tmp_path / "f.npy"), expected)


def test_cli_export_reports_check_and_latency(tmp_path, damping_ppo, capsys):
    from agents.cli.main import main

    out = tmp_path / "p.onnx"
    assert main(["export", "--model", str(damping_ppo[0]), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "latency per decision at batch 1" in text and "max |diff|" in text
    assert out.is_file()


@pytest.mark.parametrize(
    "args, culprit",
    [
        (["--out", "p.onnx", "--horizon-ms", "-1"], "--horizon-ms"),
        (["--out", "p.onnx", "--horizon-ms", "nan"], "--horizon-ms"),
        (["--out", "p.txt"], ".onnx"),
        (["--out", "no/such/folder/p.onnx"], "no/such/folder"),
        (["--model", "no_such_run", "--out", "p.onnx"], "no_such_run"),
    ],
)
def test_cli_export_refuses_bad_paths(tmp_path, monkeypatch, capsys, args, culprit):
    from agents.cli.main import main

    monkeypatch.chdir(tmp_path)
    assert main(["export", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and culprit in err
    assert list(tmp_path.iterdir()) == []


# docs/sensors.md: a sensor policy's graph reproduces predict on faulty sensor episodes within
# 0.001 N (measured 0.0006 N). The force leaves the graph in float32 (spacing 0.00012 N at
# 1-2 kN, 0.00049 N at 4-8 kN), so that is one or two roundings, and onnxruntime's and torch's
# float32 kernels differ by CPU: the test holds 1.5x the published figure, one more rounding at
# the largest forces, while a filter or a network that computes something else is off by far
# more (a 2 % error in the sign's spread: 0.13 N)
SENSOR_GRAPH_TOLERANCE_N = 1.5e-3


@pytest.fixture(scope="module")
def sensor_ppo(tmp_path_factory):
    """A small policy trained on the Kalman filter's estimate of the sensor observation."""
    env = {"episode_seconds": 0.5, "observation": "sensors"}
    over = {"n_envs": 4, "n_steps": 64, "batch_size": 128, "pretrain": {},
            "eval_in_background": False,
            "force_map": {"cap": 4000.0, "exponent": 1.0, "mode": "damping"},
            "observation": "running_rms", "estimator": "kalman",
            "policy_kwargs": {"net_arch": [16, 16], "log_std_init": -1.0}}  # fmt: skip
    cfg = resolve_config("ppo", seed=4, timesteps=256, env_kwargs=env, overrides=over)
    run = tmp_path_factory.mktemp("ppo_sensors")
    policy, _ = train(cfg, run, progress_bar=False, tensorboard=False)
    return run, policy


@pytest.mark.slow  # a training and a 1.5 MB graph: 45 s
def test_sensor_policy_graph_carries_the_kalman_filter(tmp_path, sensor_ppo):
    # one graph: readings and both memories in, force and both memories out; on faulty
    # sensor episodes (the fallback included) it equals predict, and NumpySensorPolicy too
    from agents.controllers.estimators import Estimated
    from agents.export.sensors import check_sensor_export

    _, policy = sensor_ppo
    assert isinstance(policy, Estimated)
    path = export_onnx(policy, tmp_path / "sensors.onnx")
    report = check_sensor_export(policy, path, n_envs=4, steps=200)
    assert report["fallback_periods"] > 50  # the faults were seen
    # measured 0.00049 N (graph) and 0.00018 N (numpy)
    assert report["max_abs_diff_n"] <= SENSOR_GRAPH_TOLERANCE_N, report
    assert report["numpy_max_abs_diff_n"] <= SENSOR_GRAPH_TOLERANCE_N, report
    assert report["filter_memory_max_diff"] < 1e-9


def test_the_shipped_sensor_policy_exports_within_the_published_tolerance(tmp_path):
    # the graph that `train.py export --model sensors` writes, checked as that command checks
    # it (check_sensor_export's defaults: 8 validation roads, 400 periods, seeded faults);
    # measured 0.00061 N for the graph and 0.00045 N for NumpySensorPolicy
    import agents
    from agents.controllers.estimators import Estimated
    from agents.export.sensors import check_sensor_export

    policy = agents.load_pretrained("sensors")
    assert isinstance(policy, Estimated)
    path = export_onnx(policy, tmp_path / "sensors.onnx")
    report = check_sensor_export(policy, path)
    assert report["n_obs"] == 3200
    assert report["fallback_periods"] > 500  # the fallback was exercised, not only the network
    assert report["max_abs_diff_n"] <= SENSOR_GRAPH_TOLERANCE_N, report
    assert report["numpy_max_abs_diff_n"] <= SENSOR_GRAPH_TOLERANCE_N, report
    assert report["filter_memory_max_diff"] < 1e-9, report
