"""The command line protects work: no prefix matching, no writing into an existing run folder
without --resume/--overwrite, user mistakes end in one line naming the culprit and the
accepted choices, exit status 2, nothing left behind; every flag documents its default."""

from __future__ import annotations

import argparse

import pytest

from agents.cli import _parser, main

TINY = ["--set", "n_envs=4", "--set", "n_steps=64", "--set", "batch_size=128",
        "--set", "pretrain={}", "--env-kwargs", "episode_seconds=0.5",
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
    parser = _parser()
    parsers = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            parsers += list(action.choices.values())
    assert {p.prog.split()[-1] for p in parsers[1:]} == {
        "train", "evaluate", "report", "tune", "export"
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
        (["--timesteps", "0"], ["--timesteps"]),
        (["--algo", "dqn"], ["dqn", "ppo", "sac"]),
        (["--env-kwargs", "{bad json"], ["--env-kwargs"]),
        (["evaluate", "--model", "/nonexistent/run"], ["/nonexistent/run"]),
        (["report", "--model", "/nonexistent/run"], ["/nonexistent/run"]),
        (["--resume", "--run-dir", "missing_run"], ["missing_run", "does not exist"]),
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
    run = cwd / "results" / "ppo-seed0"  # the default run folder
    run.mkdir(parents=True)
    (run / "model.zip").write_bytes(b"precious")
    code, err = _run(["--timesteps", "64"], capsys)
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
