"""The four-corner car's published numbers, recomputed (slow tier): the baseline table of
``docs/full_car.md`` cell by cell, to its printed digits."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "full_car.md"


def _published_table() -> tuple[list[str], dict[str, list[str]]]:
    text = DOC.read_text()
    block = text[text.index("## Baselines") :]
    lines = [ln for ln in block.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = {}
    for ln in lines[2:]:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    return header[1:], rows


@pytest.mark.slow
def test_full_car_baseline_table_is_reproduced():
    from agents.controllers.full_car import PerCorner
    from agents.evaluation.full_car import METRICS, full_car_baselines, full_car_benchmark
    from agents.training.runs import load_pretrained

    header, published = _published_table()
    controllers = full_car_baselines()
    controllers["generalist (per corner, zero-shot)"] = PerCorner(
        load_pretrained("generalist"), name="generalist"
    )
    rows = full_car_benchmark(controllers, n_roads=20)
    names = {label.replace("²", "^2"): key for key, label in METRICS.items()}
    assert set(published) == set(rows)
    for name, cells in published.items():
        for label, cell in zip(header, cells, strict=True):
            key = names[label.replace("²", "^2")]
            value = float(re.match(r"-?[\d.]+", cell).group())
            assert f"{rows[name][key]:.4g}" == f"{value:.4g}", (name, label)
