"""Parallel tuning adds information: two concurrent ``train.py tune`` workers on one study (a
fresh SQLite file, and a real PostgreSQL server) create it without a race and leave every
trial exactly once, N workers x k trials = N*k distinct trials, each worker with its own
recorded sampler seed."""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna", reason="the tune extra is not installed")

ROOT = Path(__file__).resolve().parent.parent
TRIALS = 2  # per worker
TINY = ["--trial-timesteps", "256", "--n-roads", "1", "--env-kwargs", "episode_seconds=0.5",
        "--set", "n_envs=4", "--set", "n_steps=32", "--set", "batch_size=128",
        "--set", "pretrain.samples=256", "--set", "pretrain.epochs=1",
        "--set", "pretrain.critic_warmup=128"]  # fmt: skip


def _two_workers(storage: str, study: str, cwd: Path) -> None:
    cmd = [sys.executable, str(ROOT / "train.py"), "tune", "--trials", str(TRIALS),
           "--storage", storage, "--study-name", study, *TINY]  # fmt: skip
    procs = [
        subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    for p in procs:
        out, err = p.communicate(timeout=400)
        assert p.returncode == 0, err[-3000:]
        assert "sampler seed" in out


def _check_study(storage: str, study: str) -> None:
    from agents.training.tuning import storage_url

    trials = optuna.load_study(study_name=study, storage=storage_url(storage)).trials
    assert len(trials) == 2 * TRIALS
    assert sorted(t.number for t in trials) == list(range(2 * TRIALS))  # each exactly once
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 2 * TRIALS  # distinct
    assert len({t.user_attrs["sampler_seed"] for t in trials}) == 2
    assert len({t.user_attrs["worker"] for t in trials}) == 2
    assert len({t.user_attrs["train_seed"] for t in trials}) == 2 * TRIALS


@pytest.mark.slow  # two tuning processes
def test_two_workers_share_a_fresh_sqlite_study(tmp_path):
    storage = f"sqlite:///{tmp_path}/db/optuna.db"  # neither the file nor its folder exist
    _two_workers(storage, "s", tmp_path)
    _check_study(storage, "s")


def _pg_bin(name: str) -> str | None:
    found = shutil.which(name)
    if found:
        return found
    hits = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return hits[-1] if hits else None


@pytest.fixture(scope="module")
def postgres_url():
    """A real PostgreSQL server: the one CI started (MR_TEST_POSTGRES_URL), or a private one
    started here, as a non-root user, on a Unix socket in a fresh folder (no TCP port)."""
    if os.environ.get("MR_TEST_POSTGRES_URL"):
        yield os.environ["MR_TEST_POSTGRES_URL"]
        return
    initdb, pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
    if not (initdb and pg_ctl):
        pytest.skip("PostgreSQL server binaries (initdb, pg_ctl) are not installed; "
                    "`apt-get install postgresql` (.ci/run does this)")  # fmt: skip
    prefix: list[str] = []
    home = Path(tempfile.mkdtemp(prefix="mr_pg_"))
    if os.geteuid() == 0:  # the server refuses to run as root
        if not shutil.which("runuser"):
            pytest.skip("running as root without runuser to start PostgreSQL as another user")
        import pwd

        user = pwd.getpwnam("postgres")
        os.chown(home, user.pw_uid, user.pw_gid)
        prefix = ["runuser", "-u", "postgres", "--"]
    data = home / "data"
    run = lambda *a: subprocess.run([*prefix, *a], check=True, capture_output=True, timeout=120)  # noqa: E731
    try:
        run(initdb, "-D", str(data), "-A", "trust", "-U", "postgres", "-E", "UTF8")
        opts = f"-k {home} -c listen_addresses='' -p 5432 -c fsync=off"
        run(pg_ctl, "-D", str(data), "-o", opts, "-l", str(home / "log"), "-w", "start")
        import psycopg

        with psycopg.connect(host=str(home), port=5432, user="postgres", dbname="postgres",
                             autocommit=True) as conn:  # fmt: skip
            conn.execute("CREATE DATABASE optuna")
        yield f"postgresql://postgres@/optuna?host={home}&port=5432"
    finally:
        subprocess.run([*prefix, pg_ctl, "-D", str(data), "-m", "immediate", "stop"],
                       capture_output=True, timeout=60)  # fmt: skip
        shutil.rmtree(home, ignore_errors=True)


@pytest.mark.slow  # a PostgreSQL server and two tuning processes
def test_two_workers_share_a_postgresql_study(tmp_path, postgres_url):
    study = f"pg-{uuid.uuid4().hex[:8]}"
    _two_workers(postgres_url, study, tmp_path)
    _check_study(postgres_url, study)


def test_storage_url_gives_bare_postgresql_a_driver():
    from agents.training.tuning import storage_url

    url = storage_url("postgresql://u:p@db.example/optuna")
    try:
        import psycopg2  # noqa: F401

        assert url == "postgresql://u:p@db.example/optuna"
    except ImportError:
        assert url == "postgresql+psycopg://u:p@db.example/optuna"
    assert storage_url("sqlite:///x.db") == "sqlite:///x.db"
