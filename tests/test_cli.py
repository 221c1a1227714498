"""The command line protects work: no prefix matching, no writing into an existing run folder
without --resume/--overwrite (a run without --run-dir gets a fresh numbered folder), user
mistakes end in one line naming the culprit and the accepted choices, exit status 2, nothing
left behind; every flag documents its default; training reads validation roads only."""

from __future__ import annotations

import argparse
import importlib

import pytest

from agents import seeds
from agents.cli.args import build_parser
from agents.cli.main import main

TINY = ["--set", "n_envs=4", "--set", "n_steps=64", "--set", "batch_size=128",
        "--set", "pretrain={}", "--set", "eval_in_background=false",
        "--env-kwargs", "episode_seconds=0.5",
        "--no-progress", "--no-benchmark"]  # fmt: skip


def _run(argv, capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's own errors
        code = e.code
    return code, capsys.readouterr().err


@pytest.fixture
def cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_no_prefix_abbreviations(cwd, capsys):
    code, err = _run(["--timestep", "100"], capsys)
    assert code == 2 and "--timestep" in _one_line(err)
    code, err = _run(["tune", "--trial", "3"], capsys)
    assert code == 2 and "--trial" in _one_line(err)
    assert list(cwd.iterdir()) == []


def test_every_flag_has_help_with_its_default():
    parser = build_parser()
    parsers = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            parsers += list(action.choices.values())
    assert {p.prog.split()[-1] for p in parsers[1:]} == {
        "train", "evaluate", "baselines", "final-test", "report", "seeds", "tune", "export"
    }  # fmt: skip
    for p in parsers:
        assert p.allow_abbrev is False
        for action in p._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            assert action.help and "default" in action.help, (p.prog, action.option_strings)
        p.format_help()  # every help string formats


@pytest.mark.parametrize(
    "argv, culprits",
    [
        (["--env-kwargs", "road_clas=C"], ["road_clas", "road_class", "accepted"]),
        (["--env-kwargs", "speed=-5"], ["speed"]),
        (["--set", "n_epoch=3"], ["n_epoch", "n_epochs", "accepted"]),
        (["--set", "pretrain.sample=10"], ["pretrain.'sample'", "samples"]),
        (["--set", "force_map.mode=torque"], ["mode", "force", "damping"]),
        (["--seed", "10000"], ["seed", "10000"]),
        # cars 1990-2245 of a 256-car env would drive validation roads 2000-2245
        (["--seed", "1990"], ["seed", "1990", "[0, 1744]", "training"]),
        (["--seed", "9990"], ["seed", "9990", "training"]),  # and evaluation roads 10000+
        (["--n-roads", "8001"], ["--n-roads", "validation"]),
        (["tune", "--seed", "1990"], ["seed", "1990", "training"]),
        (["tune", "--n-roads", "8001"], ["n_roads", "validation"]),
        (["--resume"], ["--resume", "--run-dir"]),
        (["--timesteps", "0"], ["--timesteps"]),
        (["--algo", "dqn"], ["dqn", "ppo", "sac"]),
        (["--env-kwargs", "{bad json"], ["--env-kwargs"]),
        (["evaluate", "--model", "/nonexistent/run"], ["/nonexistent/run"]),
        (["report", "--model", "/nonexistent/run"], ["/nonexistent/run"]),
        (["--resume", "--run-dir", "missing_run"], ["missing_run", "does not exist"]),
        (["seeds", "--n", "0"], ["--n "]),
        (["seeds", "--first", "1995", "--n", "10"], ["--first", "training"]),
        (["seeds", "--validation", "--n-roads", "8001"], ["--n-roads", "validation"]),
        (["seeds", "--set", "n_epoch=3"], ["n_epoch"]),
    ],
)
def test_user_mistakes_give_one_line_exit_2_and_leave_nothing(cwd, capsys, argv, culprits):
    code, err = _run(argv, capsys)
    line = _one_line(err)
    assert code == 2
    for c in culprits:
        assert c in line, (c, line)
    assert "Traceback" not in err
    assert list(cwd.iterdir()) == [], "no folder left behind"


def test_existing_run_folder_is_refused_without_resume_or_overwrite(cwd, capsys):
    run = cwd / "results" / "ppo-seed0"
    run.mkdir(parents=True)
    (run / "model.zip").write_bytes(b"precious")
    code, err = _run(["--timesteps", "64", "--run-dir", "results/ppo-seed0"], capsys)
    line = _one_line(err)
    assert code == 2 and str(run.relative_to(cwd)) in line
    assert "--resume" in line and "--overwrite" in line
    assert (run / "model.zip").read_bytes() == b"precious"
    assert sorted(p.name for p in run.iterdir()) == ["model.zip"]


def test_overwrite_refuses_a_folder_train_py_did_not_write(cwd, capsys):
    other = cwd / "thesis"
    other.mkdir()
    (other / "chapter1.tex").write_text("work")
    code, err = _run(["--timesteps", "64", "--run-dir", "thesis", "--overwrite", *TINY], capsys)
    assert code == 2 and "refusing to overwrite" in _one_line(err)
    assert (other / "chapter1.tex").read_text() == "work"


def test_resume_refuses_config_changes_and_overwrite(cwd, capsys):
    run = cwd / "r"
    run.mkdir()
    (run / "config.yml").write_text("algo: ppo\n")
    code, err = _run(["--resume", "--run-dir", "r", "--set", "n_epochs=3"], capsys)
    assert code == 2 and "only --timesteps" in _one_line(err) and "--set" in err
    code, err = _run(["--resume", "--overwrite", "--run-dir", "r"], capsys)
    assert code == 2 and "exclude" in _one_line(err)
    code, err = _run(["--resume", "--run-dir", "r"], capsys)
    assert code == 2 and "config.yml" in _one_line(err) and "missing" in err


def test_overwrite_replaces_a_run_folder(cwd, capsys):
    run = cwd / "run"
    assert main(["--timesteps", "256", "--run-dir", "run", *TINY]) == 0
    stale = run / "checkpoints" / "model_999999_steps.zip"
    stale.write_bytes(b"old")
    code, err = _run(["--timesteps", "256", "--run-dir", "run", *TINY], capsys)
    assert code == 2
    assert main(["--timesteps", "256", "--run-dir", "run", "--overwrite", *TINY]) == 0
    assert not stale.exists() and (run / "model.zip").is_file()


def test_without_run_dir_each_run_gets_a_fresh_numbered_folder(cwd, capsys):
    earlier = cwd / "results" / "ppo-seed0_2"  # _1 deleted since: numbering goes on from _2
    earlier.mkdir(parents=True)
    (earlier / "model.zip").write_bytes(b"precious")
    (cwd / "results" / "ppo-seed0_best").mkdir()  # not a number: not counted
    for _ in range(2):  # make run, twice in one checkout
        assert main(["--timesteps", "256", *TINY]) == 0
    assert sorted(p.name for p in (cwd / "results").iterdir()) == [
        "ppo-seed0_2", "ppo-seed0_3", "ppo-seed0_4", "ppo-seed0_best"
    ]  # fmt: skip
    assert (cwd / "results" / "ppo-seed0_4" / "model.zip").is_file()
    assert (earlier / "model.zip").read_bytes() == b"precious"


def test_training_reads_validation_roads_and_evaluate_the_evaluation_roads(cwd, monkeypatch):
    seen = []
    evaluation = importlib.import_module("agents.evaluation.episodes")
    scenarios = importlib.import_module("agents.evaluation.scenarios")  # the bump's episode
    real = evaluation.run_episode

    def spy(policy, n_cars, seed, *args, **kwargs):
        seen.append((seed, n_cars))
        return real(policy, n_cars, seed, *args, **kwargs)

    monkeypatch.setattr(evaluation, "run_episode", spy)
    monkeypatch.setattr(scenarios, "run_episode", spy)
    argv = [*(a for a in TINY if a != "--no-benchmark"), "--set", "eval_freq=128"]
    argv += ["--set", "eval_roads=2"]
    assert main(["--timesteps", "256", "--run-dir", "run", "--n-roads", "2", *argv]) == 0
    roads = [s for s in seen if s[0] is not None]  # None: the bump, a replayed profile
    assert roads and all(seed >= seeds.VALIDATION_SEED for seed, _ in roads)
    assert all(seed + n <= seeds.EVAL_SEED for seed, n in roads)
    assert (cwd / "run" / "validation_benchmark.json").is_file()
    assert not (cwd / "run" / "benchmark.json").exists()
    seen.clear()
    common = ["--model", "run", "--out", "run", "--n-roads", "2", "--no-robustness"]
    assert main(["evaluate", *common]) == 0
    assert {seed for seed, _ in seen if seed is not None} == {seeds.EVAL_SEED}
    assert (cwd / "run" / "benchmark.json").is_file()


def test_seeds_trains_every_seed_then_tables_them(cwd, capsys):
    """Two tiny trainings side by side, then one row per seed, the IQM row and the files; a
    second call into the same folder is refused."""
    tiny = [a for a in TINY if a not in ("--no-progress", "--no-benchmark")]
    argv = ["seeds", "--n", "2", "--first", "3", "--timesteps", "256", *tiny]
    argv += ["--set", "eval_freq=128", "--validation", "--n-roads", "1", "--out", "many"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "validation roads (seeds 2000-2000)" in out
    for seed in (3, 4):
        assert f"| {seed} |" in out
        assert (cwd / "many" / f"seed{seed}" / "model.zip").is_file()
        assert (cwd / "many" / f"seed{seed}" / "learning_curve.csv").is_file()
    assert "IQM [95 % CI]" in out and "/2 |" in out
    files = {p.name for p in (cwd / "many").iterdir()}
    assert {"seeds_validation.md", "seeds_validation.json", "seeds_validation.csv"} <= files
    code, err = _run(argv, capsys)
    assert code == 2 and "already holds seed runs" in _one_line(err)
    # the same runs benchmarked again without training: the same table
    assert main([*argv, "--no-train"]) == 0
    again = capsys.readouterr().out

    def table(text):
        return [line for line in text.splitlines() if line.startswith("|")]

    assert table(out) == table(again) and len(table(out)) == 5
    code, err = _run(["seeds", "--no-train", "--n", "3", "--first", "3", "--out", "many"], capsys)
    assert code == 2 and "seed(s) [5]" in _one_line(err)
    # other validation roads (disjoint from the curves' first ones) get their own files
    assert main([*argv, "--no-train", "--first-road", "2100"]) == 0
    assert "validation roads (seeds 2100-2100)" in capsys.readouterr().out
    assert (cwd / "many" / "seeds_validation_2100.md").is_file()


@pytest.mark.parametrize(
    "flags",
    [
        ["--validation", "--first-road", "9990"],  # runs into the evaluation roads
        ["--first-road", "2000"],  # validation roads for the evaluation benchmark
    ],
)
def test_seeds_first_road_stays_inside_its_range_before_any_training(cwd, capsys, flags):
    code, err = _run(["seeds", "--n", "1", "--n-roads", "20", *flags, "--out", "x"], capsys)
    assert code == 2 and "--first-road and --n-roads" in _one_line(err)
    assert not (cwd / "x").exists()
