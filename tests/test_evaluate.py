"""The standard benchmark: keys, determinism, common roads, bump test, tables and files."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from agents.cli.main import main
from agents.controllers.baselines import ADD, Passive, Skyhook
from agents.evaluation.episodes import compare, evaluate, run_episode
from agents.evaluation.scenarios import bump_test, robustness, sim_to_real
from agents.evaluation.tables import (
    BENCHMARK_METRICS,
    format_pivot,
    format_table,
    save_results,
    sim_to_real_table,
)
from agents.evaluation.verdict import pareto_dominates, verdict
from agents.seeds import EVAL_SEED

SHORT = {"episode_seconds": 1.0}


def test_evaluate_returns_all_metrics_finite():
    result = evaluate(Skyhook(), n_roads=2, **SHORT)
    for key in BENCHMARK_METRICS:
        assert math.isfinite(result[key]) and math.isfinite(result[f"{key}_std"])
    assert result["n_roads"] == 2
    assert result["rms_body_acc"] > 0 and result["mean_return"] < 0
    assert result["tire_load_ratio"] == pytest.approx(result["rms_tire_load"] / 1912.95)
    assert result["peak_susp_defl"] >= result["rms_susp_defl"]
    with pytest.raises(ValueError, match="n_roads"):
        evaluate(Passive(), n_roads=0)


def test_evaluate_is_deterministic():
    assert evaluate(ADD(), n_roads=2, **SHORT) == evaluate(ADD(), n_roads=2, **SHORT)


def test_every_policy_meets_the_same_roads():
    a = run_episode(Passive(), 2, EVAL_SEED, **SHORT)
    b = run_episode(Skyhook(), 2, EVAL_SEED, **SHORT)
    np.testing.assert_array_equal(a["road"], b["road"])
    assert not np.array_equal(a["body_acc"], b["body_acc"])
    assert not np.array_equal(a["road"][0], a["road"][1])  # car i gets seed + i


def test_road_class_only_scales_a_homogeneous_law():
    """Same seeds, class D vs C (G0 x 4): roads and settled starts scale by exactly 2, and so
    does every signal of a law that is positively homogeneous in the state (sky-hook)."""
    c = evaluate(Skyhook(), n_roads=2, road_class="C", **SHORT)
    d = evaluate(Skyhook(), n_roads=2, road_class="D", **SHORT)
    for key in ("rms_body_acc", "rms_tire_load", "rms_susp_defl"):
        assert d[key] / c[key] == pytest.approx(2.0, rel=1e-9)


def test_compare_is_relative_to_passive():
    rows = compare({"passive": Passive(), "skyhook": Skyhook()}, n_roads=2, **SHORT)
    assert [r["policy"] for r in rows] == ["passive", "skyhook"]
    for key in BENCHMARK_METRICS:
        assert rows[0][f"{key}_vs_passive_pct"] == 0.0
    sky = rows[1]
    expected = 100 * (sky["rms_susp_defl"] / rows[0]["rms_susp_defl"] - 1)
    assert sky["rms_susp_defl_vs_passive_pct"] == pytest.approx(expected)
    # without a "passive" entry a Passive run is the reference
    (alone,) = compare({"sky": Skyhook()}, n_roads=2, **SHORT)
    assert alone["rms_body_acc_vs_passive_pct"] == pytest.approx(sky["rms_body_acc_vs_passive_pct"])
    table = format_table(rows)
    assert table.count("\n") == 3 and "| skyhook |" in table and "%)" in table


def test_sim_to_real_runs_every_damper_on_the_same_roads():
    """Each damper's rows are :func:`compare` with its env settings; the passive car is the
    same car on the Bingham and the lagging damper (no yield force, nothing to lag), and the
    Bouc-Wen damper at zero command is the passive dashpot to well under 1 %."""
    pols = {"passive": Passive(), "skyhook": Skyhook()}
    res = sim_to_real(pols, n_roads=2, **SHORT)
    assert list(res) == ["bingham", "bingham_lag", "bouc_wen"]
    a, b, c = ({r["policy"]: r for r in res[k]} for k in res)
    assert a["passive"]["rms_body_acc"] == b["passive"]["rms_body_acc"]
    assert c["passive"]["rms_body_acc"] == pytest.approx(a["passive"]["rms_body_acc"], rel=5e-3)
    assert a["skyhook"]["rms_susp_defl"] != b["skyhook"]["rms_susp_defl"]  # the lag acts
    table = sim_to_real_table(res)
    assert table.count("\n") == 2 + 3 * 2 - 1
    assert "| (b) Bingham, 15 ms lag | skyhook |" in table
    with pytest.raises(ValueError, match="skyhook"):
        sim_to_real({"passive": Passive()}, n_roads=1, **SHORT)
    with pytest.raises(ValueError, match="damper"):
        sim_to_real(pols, n_roads=1, damper="bouc_wen", **SHORT)


def test_bump_test_passive():
    result = bump_test(Passive(), episode_seconds=3.0)
    assert 1.0 < result["peak_body_acc"] < 100.0
    assert 0.0 < result["peak_susp_defl"] < 0.1
    assert result["peak_tire_load"] > 0
    assert 0.0 < result["settling_time"] < 2.0  # the passive car settles (damping ratio ~0.4)
    # a bump twice as high: the passive car is linear
    double = bump_test(Passive(), height=0.1, episode_seconds=3.0)
    assert double["peak_body_acc"] == pytest.approx(2 * result["peak_body_acc"], rel=1e-9)


def test_robustness_rows_and_pivot():
    scenarios = {"class B": {"road_class": "B", **SHORT}, "mass x1.2": SHORT}
    rows = robustness({"passive": Passive(), "skyhook": Skyhook()}, 1, scenarios=scenarios)
    assert [(r["scenario"], r["policy"]) for r in rows] == [
        ("class B", "passive"),
        ("class B", "skyhook"),
        ("mass x1.2", "passive"),
        ("mass x1.2", "skyhook"),
    ]
    pivot = format_pivot(rows, "rms_body_acc")
    assert "| class B |" in pivot and "skyhook" in pivot and "passive |" not in pivot


def test_save_results_roundtrip(tmp_path):
    rows = [{"policy": "a", "x": 1.5, "settling_time": math.inf}, {"policy": "b", "x": 2.0}]
    save_results(rows, tmp_path / "out", "t")
    with open(tmp_path / "out" / "t.csv") as f:
        back = list(csv.DictReader(f))
    assert back[0]["policy"] == "a" and float(back[1]["x"]) == 2.0
    data = json.loads((tmp_path / "out" / "t.json").read_text())
    assert data[0]["settling_time"] is None and data[1]["x"] == 2.0


def test_baselines_command_line(tmp_path, capsys):
    assert main(["baselines", "--n-roads", "1", "--out", str(tmp_path), "--no-robustness"]) == 0
    printed = capsys.readouterr().out
    assert "| clipped_lqr |" in printed and "settling time" in printed
    assert {p.name for p in tmp_path.iterdir()} == {
        "benchmark.csv",
        "benchmark.json",
        "bump.csv",
        "bump.json",
    }


def test_prediction_benchmark_scores_sky_hook_against_itself_as_a_tie(capsys):
    """experiments.prediction: sky-hook behind a predictor of horizon 0 is sky-hook, so every
    margin is 0 and every score 0; a horizon moves them; bad flags are refused by name."""
    from experiments import prediction

    chosen = prediction.main(
        ["skyhook", "--n-roads", "3", "--draws", "5", "--subset", "2", "--horizons", "0", "4"]
    )
    out = capsys.readouterr().out
    assert out.count("| 0 | +0.00 ± 0.00 | +0.00 ± 0.00 | +0.00 ± 0.00 | 0.00") == 3
    assert "| 4 | +0.00 ± 0.00" not in out
    assert set(chosen) == {
        ("skyhook", cell) for cell in ("15 ms lag", "Bouc-Wen", "prompt damper", "late dampers")
    }
    sub = np.array([[0.0, 2.0], [0.0, 4.0], [0.0, 6.0]])  # sd 1, 2, 3
    z, metric = prediction.score(np.array([-1.0, -4.0, 0.3]), sub)
    assert metric == "travel" and z == pytest.approx(-0.1)
    z, metric = prediction.score(np.array([-1.0, -4.0, -9.0]), sub)
    assert metric == "body acc" and z == pytest.approx(1.0)
    for flags, name in (
        (["--n-roads", "0"], "--n-roads"),
        (["--seed", "9990"], "--seed"),
        (["--horizons", "-1"], "--horizons"),
        (["--lag-ms", "0"], "--lag-ms"),
        (["--subset", "4", "--n-roads", "3"], "--subset"),
    ):
        with pytest.raises(SystemExit, match=name):
            prediction.main(flags)


def test_road_sampling_margins_are_the_benchmarks_pooled_rms_ratios():
    """experiments.road_sampling: over all roads its margins are compare()'s pooled-RMS ratios;
    a set of roads is scored from those roads alone; the draws are sets without repeats."""
    from experiments.road_sampling import (
        block_margins,
        draws_of,
        margin,
        per_road_squares,
        subset_margins,
    )

    n = 6
    mine = per_road_squares(Passive(), n, 7, **SHORT)
    sky = per_road_squares(Skyhook(), n, 7, **SHORT)
    passive, skyhook = compare({"passive": Passive(), "skyhook": Skyhook()}, n_roads=n, seed=7,
                               **SHORT)  # fmt: skip
    keys = ("rms_body_acc", "rms_tire_load", "rms_susp_defl")
    expected = [100.0 * (passive[k] / skyhook[k] - 1.0) for k in keys]
    np.testing.assert_allclose(margin(mine, sky), expected, rtol=1e-9)
    assert expected[2] > 10.0  # passive travels more than sky-hook: the check can fail

    picks = draws_of(n, 3, 50)
    assert picks.shape == (50, 3) and all(len(set(row)) == 3 for row in picks)
    sub = subset_margins(mine, sky, picks)
    np.testing.assert_allclose(sub[:, 4], margin(mine[:, picks[4]], sky[:, picks[4]]))
    blocks = block_margins(mine, sky, 3)
    np.testing.assert_allclose(blocks[:, 1], margin(mine[:, 3:], sky[:, 3:]))
    with pytest.raises(ValueError, match="subset"):
        draws_of(n, n + 1, 5)
    from experiments.road_sampling import margin_in_sds

    assert margin_in_sds(-1.0, 2.0) == 0.5 and margin_in_sds(0.5, 0.25) == -2.0
    assert margin_in_sds(0.0, 0.0) == 0.0  # a tie: sky-hook against itself
    assert margin_in_sds(-1.0, 0.0) == math.inf and margin_in_sds(1.0, 0.0) == -math.inf


def test_pareto_dominates_needs_no_worse_on_all_three_and_better_on_one():
    sky = {"rms_body_acc": 1.0, "rms_tire_load": 100.0, "rms_susp_defl": 0.01}
    assert not pareto_dominates(sky, sky)  # a tie dominates nothing
    assert pareto_dominates({**sky, "rms_tire_load": 99.0}, sky)
    assert not pareto_dominates({**sky, "rms_body_acc": 0.9, "rms_susp_defl": 0.011}, sky)


def test_verdict_says_whether_the_policy_pareto_dominates_sky_hook():
    rows = compare(
        {"passive": Passive(), "skyhook": Skyhook(), "soft": Skyhook(1000.0)}, n_roads=1, **SHORT
    )
    text = verdict(rows, "soft")
    by = {r["policy"]: r for r in rows}
    said = "Pareto-dominates" in text and "NOT Pareto" not in text
    assert said == pareto_dominates(by["soft"], by["skyhook"])
    assert "best of the 2 baselines" in text
