"""Learning curves: the columns of ``learning_curve.csv`` (:data:`CURVE_COLUMNS`), written
atomically and read back (:func:`read_learning_curve`). Plain files: no torch, no SB3."""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path

from agents.evaluation.verdict import SHORT
from agents.files import atomic_write

__all__ = ["CURVE_COLUMNS", "LOGGED", "TRACKED", "read_learning_curve", "write_rows"]

# The benchmark metrics the curve tracks, and the short names of their "% vs sky-hook" columns.
TRACKED = {"mean_return": "return", **SHORT}
# what goes to TensorBoard: the metrics and their % vs sky-hook
LOGGED = (*TRACKED, *(f"{short}_vs_skyhook_pct" for short in TRACKED.values()))
CURVE_COLUMNS = (
    "timesteps",
    *LOGGED,
    "passive_return",
    "skyhook_return",
    "best_baseline_return",
    "n_roads",
    "seed",
    "train_seconds",
)
"""Columns of ``learning_curve.csv``: environment steps; mean return (env's default reward)
and RMS body acceleration (m/s²), dynamic tire load (N), suspension deflection (m) of the
policy; each in % against sky-hook on the same roads (negative is better; for the return, the
ratio of the costs ``-return``); the passive and sky-hook returns on those roads and the
highest return of the eight baselines (:func:`agents.evaluation.episodes.all_baselines`); the number
of roads and the first road's seed; the training wall time so far in seconds, the
evaluations themselves left out (a resumed run counts from where it resumed)."""
# columns a curve written before they existed may lack (read as NaN)
_OPTIONAL = ("train_seconds", "best_baseline_return")


def write_rows(path: Path, rows: list[Mapping[str, float]]) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=CURVE_COLUMNS)
            writer.writeheader()
            writer.writerows(rows)

    atomic_write(path, write)  # a kill while writing leaves the previous curve


def read_learning_curve(path: str | Path) -> list[dict[str, float]]:
    """The rows of a ``learning_curve.csv`` (:data:`CURVE_COLUMNS`), numbers parsed.

    Raises ``ValueError`` naming the file when a column is missing or a value is not a
    number."""
    path = Path(path)
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        fields = reader.fieldnames or ()
        missing = [c for c in CURVE_COLUMNS if c not in fields and c not in _OPTIONAL]
        if missing:
            raise ValueError(f"{path} is not a learning curve: missing columns {missing}")
        rows = []
        for line, raw in enumerate(reader, start=2):
            try:
                row = {c: float(raw[c]) if c in raw else math.nan for c in CURVE_COLUMNS}
            except (TypeError, ValueError) as e:
                raise ValueError(f"{path}, line {line}: not a number ({e})") from e
            for c in ("timesteps", "n_roads", "seed"):
                row[c] = int(row[c])
            rows.append(row)
    return rows
