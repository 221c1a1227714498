"""The final-test ledger: the one place the final-test roads are read, and the record of
every time they were.

``train.py final-test`` scores finished artefacts (a shipped policy, a run folder, the
baselines) on the final-test block of :mod:`agents.seeds` (roads ``FINAL_TEST_SEED + i``,
which no training, tuning, selection, learning curve or report reads) and appends one row per
artefact to the committed ledger, ``docs/final_test_ledger.csv``. A row holds when and how it
was made (UTC date, the git commit and whether the tree had local changes, the command line),
what was scored (the artefact's name and the SHA-256 of its files) and the numbers (the
standard benchmark's metrics, and each one against sky-hook scored in the same command).
Scoring the same artefact again adds a row; no row is ever rewritten, so the ledger shows
how often a block was looked at as well as what it gave.
"""

from __future__ import annotations

import csv
import hashlib
import io
import subprocess
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from agents import seeds
from agents.controllers.baselines import Skyhook
from agents.evaluation.episodes import Policy, compare
from agents.files import REPO_ROOT

__all__ = [
    "COLUMNS",
    "LEDGER",
    "METRICS",
    "append",
    "artefact_hash",
    "read",
    "score",
    "table",
]

LEDGER = REPO_ROOT / "docs" / "final_test_ledger.csv"
# the benchmark's headline metrics (comfort, road holding, travel, the reward) and each one's
# change against sky-hook on the same roads, %
METRICS = ("rms_body_acc", "rms_tire_load", "rms_susp_defl", "mean_return")
COLUMNS = (
    "date",
    "artefact",
    "sha256",
    "commit",
    "command",
    "first_road",
    "n_roads",
    *METRICS,
    *(f"{m}_vs_skyhook_pct" for m in METRICS),
)


def artefact_hash(path: Path | None = None, text: str = "") -> str:
    """SHA-256 of an artefact: every file under ``path`` (a policy folder: its model,
    normalisation statistics and config), by relative name and content in sorted order, then
    ``text`` (what names an artefact without files, e.g. a controller's repr and source)."""
    digest = hashlib.sha256()
    if path is not None:
        path = Path(path)
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for f in files:
            name = f.relative_to(path if path.is_dir() else path.parent).as_posix()
            digest.update(name.encode())
            digest.update(b"\0")
            digest.update(f.read_bytes())
    digest.update(text.encode())
    return digest.hexdigest()


def _commit() -> str:
    """The repository's commit, ``+`` when its tracked files have local changes; ``unknown``
    outside a git checkout."""
    try:
        run = dict(cwd=REPO_ROOT, capture_output=True, text=True, check=True, timeout=10)
        head = subprocess.run(["git", "rev-parse", "HEAD"], **run).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "-uno"], **run).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+" if dirty else "")


def score(
    policies: Mapping[str, Policy],
    hashes: Mapping[str, str],
    n_roads: int = 20,
    command: str | None = None,
) -> list[dict[str, Any]]:
    """Score ``policies`` (name -> policy; sky-hook is added when absent, as the yardstick)
    on ``n_roads`` final-test roads; returns one ledger row per policy. ``hashes``: name ->
    :func:`artefact_hash` of each policy given (sky-hook's is filled in here)."""
    first = seeds.check("final_test", seeds.FINAL_TEST_SEED, n_roads, name="n_roads")
    policies = dict(policies)
    hashes = dict(hashes)
    if "skyhook" not in policies:
        policies["skyhook"] = Skyhook()
    hashes.setdefault("skyhook", controller_hash(policies["skyhook"]))
    missing = sorted(set(policies) - set(hashes))
    if missing:
        raise ValueError(f"hashes must name every policy; missing {missing}")
    rows = {r["policy"]: r for r in compare(policies, n_roads=n_roads, seed=first)}
    sky = rows["skyhook"]
    date = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    commit = _commit()
    command = " ".join(sys.argv) if command is None else command
    out = []
    for name, r in rows.items():
        row = {
            "date": date,
            "artefact": name,
            "sha256": hashes[name],
            "commit": commit,
            "command": command,
            "first_road": first,
            "n_roads": n_roads,
        }
        for m in METRICS:
            row[m] = r[m]
            # the return is negative: its change is the change of the cost, -return
            row[f"{m}_vs_skyhook_pct"] = 100.0 * (r[m] / sky[m] - 1.0)
        out.append(row)
    return out


def controller_hash(policy: Any) -> str:
    """The artefact hash of a hand-written controller: its repr (class and gains) and the
    source of the module that defines it."""
    source = Path(sys.modules[type(policy).__module__].__file__)
    return artefact_hash(source, text=repr(policy))


def append(rows: list[Mapping[str, Any]], ledger: Path = LEDGER) -> None:
    """Append ``rows`` to ``ledger`` (with its header when the file is new). Appended, never
    rewritten: an earlier row is never lost or changed."""
    ledger = Path(ledger)
    new = not ledger.exists() or ledger.stat().st_size == 0
    if not new:
        with open(ledger, newline="") as f:
            header = next(csv.reader(f), None)
        if header != list(COLUMNS):
            raise ValueError(f"{ledger} is not a final-test ledger (its header is {header})")
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    if new:
        writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(row[k]) for k in COLUMNS})
    ledger.parent.mkdir(parents=True, exist_ok=True)
    with open(ledger, "a", newline="") as f:
        f.write(buffer.getvalue())
        f.flush()


def _cell(value: Any) -> Any:
    return f"{value:.6g}" if isinstance(value, float) else value


def read(ledger: Path = LEDGER) -> list[dict[str, str]]:
    """The ledger's rows, oldest first (empty when it does not exist yet)."""
    if not Path(ledger).exists():
        return []
    with open(ledger, newline="") as f:
        return list(csv.DictReader(f))


def table(rows: list[Mapping[str, Any]]) -> str:
    """A Markdown table of ledger rows: artefact, hash prefix, date, and the metrics with their
    change against sky-hook."""
    head = (
        "| artefact | sha256 | date | body acc RMS (m/s²) | dyn. tire load RMS (N) "
        "| susp. defl. RMS (mm) | mean return (-) |"
    )
    lines = [head, "|---|---|---|---:|---:|---:|---:|"]
    for r in rows:
        cells = []
        for m, scale in zip(METRICS, (1.0, 1.0, 1e3, 1.0), strict=True):
            v, pct = float(r[m]) * scale, float(r[f"{m}_vs_skyhook_pct"])
            cells.append(f"{v:.4g} ({pct:+.1f} %)")
        date = str(r["date"])[:10]
        head = f"| {r['artefact']} | {str(r['sha256'])[:12]} | {date} | "
        lines.append(head + " | ".join(cells) + " |")
    return "\n".join(lines)
