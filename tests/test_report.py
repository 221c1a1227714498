"""``agents.report.make_report``: every figure is written and valid, the report links
them, and the data behind Fig. 3 are the paper's transfer functions."""

from __future__ import annotations

import csv
import importlib
import re

import numpy as np
import pytest
from PIL import Image
from test_analysis import _seed_laplace

from agents.controllers.baselines import Skyhook
from agents.controllers.compensation import StatePredictor
from agents.controllers.mpc import benchmark_policies
from agents.evaluation.episodes import all_baselines, compare
from agents.evaluation.oracle import bound
from agents.evaluation.partial_observability import partial_observability, sensor_controllers
from agents.evaluation.scenarios import (
    bump_table,
    out_of_distribution_scenarios,
    sim_to_real,
    versus_skyhook,
)
from agents.report import BUMP, C_SKY_BODE, find_learning_curves, make_report, simulate
from agents.seeds import EVAL_SEED
from agents.training.config import resolve_config
from agents.training.curves import read_learning_curve
from agents.training.runs import load_pretrained
from agents.training.trainer import train
from mr_suspension_env import QuarterCarParams
from mr_suspension_env.analysis import frequency_response

FIGURES = (
    "fig3_bode.png",
    "fig5_8_time.png",
    "psd_body_acc.png",
    "rms_bars.png",
    "pareto.png",
    "bump.png",
)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SHORT = {"episode_seconds": 0.5}


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    # A sky-hook of another gain stands in for the learned policy: cheap, and its curves
    # differ from the paper's sky-hook so a mix-up of the two would show.
    out = tmp_path_factory.mktemp("report")
    return make_report(Skyhook(1500.0), out, policy_name="learned", fast=True, command="pytest")


@pytest.fixture(scope="module")
def curve_run(tmp_path_factory):
    """A real (tiny) training run with its learning curve."""
    run = tmp_path_factory.mktemp("curves") / "ppo"
    overrides = {"n_envs": 4, "n_steps": 64, "batch_size": 128, "eval_freq": 256,
                 "eval_in_background": False}  # fmt: skip
    cfg = resolve_config("ppo", seed=1, timesteps=512, env_kwargs=SHORT, overrides=overrides)
    train(cfg, run, progress_bar=False, tensorboard=False)
    return run


@pytest.fixture(scope="module")
def tiny_bound(tmp_path_factory):
    # the fast report's roads (2 roads of 2 s from EVAL_SEED), a short optimisation
    settings = {"starts": ("skyhook",), "widths": (100.0,), "iterations": (5,)}
    cache = tmp_path_factory.mktemp("oracle")
    return bound(2, EVAL_SEED, settings=settings, cache_dir=cache, episode_seconds=2.0)


@pytest.fixture(scope="module")
def full_report(tmp_path_factory, curve_run, tiny_bound):
    out = tmp_path_factory.mktemp("full_report")
    curves = find_learning_curves(curve_run.parent)
    return make_report(
        Skyhook(1500.0), out, fast=True, command="pytest", bound=tiny_bound, curves=curves
    )


@pytest.fixture(scope="module")
def bode(report):
    with open(report.parent / "fig3_bode.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


@pytest.mark.parametrize("name", FIGURES)
def test_figure_is_a_valid_png(report, name):
    path = report.parent / name
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == "PNG"
        width, height = im.size
    assert 500 <= width <= 3000 and 300 <= height <= 3000


def test_animation_is_a_small_multi_frame_gif(report):
    path = report.parent / "animation.gif"
    assert path.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert path.stat().st_size < 3e6
    with Image.open(path) as im:
        assert im.n_frames > 1
        assert min(im.size) >= 64
        assert im.info.get("loop") == 0


def test_markdown_embeds_every_figure_and_both_tables(report):
    text = report.read_text()
    assert text.startswith("# ")
    for name in (*FIGURES, "animation.gif", "fig3_bode.csv"):
        assert f"]({name})" in text, name
    assert "## Compared with the paper" in text
    assert "`pytest`" in text  # the command line that produced it
    assert "**not** the standard benchmark" in text  # fast mode says so
    assert "| policy | body acc RMS (m/s²)" in text  # benchmark table
    assert "| policy | peak body acc (m/s²)" in text  # bump table
    for name in ("passive", "skyhook", "learned", "clipped_lqr"):
        assert f"| {name} |" in text
    assert not re.search(r"\bnan\b", text, re.IGNORECASE)  # no metric failed to compute


def test_the_sim_to_real_table_holds_three_dampers_and_the_predicted_policy(report):
    text = report.read_text()
    assert "## Sim-to-real: other dampers" in text
    for damper in ("(a) Bingham", "(b) Bingham, 15 ms lag", "(c) Bouc-Wen"):
        for name in ("passive", "skyhook", "clipped_lqr", "learned", "learned, 6 ms prediction"):
            assert f"| {damper} | {name} |" in text, (damper, name)
        row = next(line for line in text.splitlines() if line.startswith(f"| {damper} | skyhook |"))
        assert row.count("+0.0 %") >= 3  # sky-hook against itself, every metric


def test_bode_csv_matches_frequency_response(bode):
    f = bode["freq_hz"]
    assert f[0] == pytest.approx(0.1) and f[-1] == pytest.approx(50.0)
    assert np.all(np.diff(f) > 0)
    picks = [0, len(f) // 3, len(f) // 2, len(f) - 1]
    for c in C_SKY_BODE:
        H1, H2 = frequency_response(QuarterCarParams(), f[picks], c)
        np.testing.assert_allclose(bode[f"H1_abs_csky{c:g}"][picks], np.abs(H1), rtol=1e-12)
        np.testing.assert_allclose(bode[f"H2_abs_csky{c:g}"][picks], np.abs(H2), rtol=1e-12)


def test_bode_csv_matches_seed_laplace_system(bode):
    # Independent of the package: paper eqs. 11-13 solved by hand near the body resonance.
    i = int(np.argmin(np.abs(bode["freq_hz"] - 1.4)))
    s = 2j * np.pi * bode["freq_hz"][i]
    for c in C_SKY_BODE:
        x1, x2, _ = _seed_laplace(s, c)
        assert bode[f"H1_abs_csky{c:g}"][i] == pytest.approx(abs(x1), rel=1e-9)
        assert bode[f"H2_abs_csky{c:g}"][i] == pytest.approx(abs(x2), rel=1e-9)
    # and the curves say what the paper's Fig. 3 says of the body: more C_sky, lower |H2|
    at_body = [bode[f"H2_abs_csky{c:g}"][i] for c in C_SKY_BODE]
    assert np.all(np.diff(at_body) < 0)


def test_policy_name_must_not_shadow_a_baseline(tmp_path):
    with pytest.raises(ValueError, match="policy_name"):
        make_report(Skyhook(), tmp_path, policy_name="skyhook", fast=True)


def test_report_without_bound_or_curves_says_so(report):
    text = report.read_text()
    assert "No clairvoyant bound in this report" in text
    assert "| bound |" not in text and "gap closed" not in text
    assert "No learning curve was given to this report" in text
    assert "learning_curves.png" not in text
    assert not (report.parent / "learning_curves.png").exists()


@pytest.mark.slow  # a full report with a bound
def test_bound_is_a_table_row_with_the_gap_column_and_a_pareto_point(full_report, tiny_bound):
    text = full_report.read_text()
    header = next(line for line in text.splitlines() if line.startswith("| policy | body acc"))
    assert header.rstrip(" |").endswith("share of the sky-hook → bound gap closed (-)")
    rows = {
        line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
        for line in text.splitlines()
        if line.startswith("| ")
        and len(line.split("|")) == len(header.split("|"))
        and line != header
    }
    assert rows["bound"][-1] == "1" and rows["skyhook"][-1] == "0"
    # the bound's return, as the oracle reported it, in its row and the table note
    return_col = header.split("|")[2:-1].index(" mean return (-) ")
    assert rows["bound"][return_col].startswith(f"{tiny_bound['mean_return']:.4g}")
    # no controller beats the bound's cost, so none closes more than the whole gap
    assert all(float(cells[-1]) <= 1.0 for cells in rows.values())
    # the Pareto figure's caption describes the point it drew for the bound
    pareto = text.split("## Comfort vs suspension travel", 1)[1].split("## ", 1)[0]
    assert f"The cross is the clairvoyant bound: {tiny_bound['rms_body_acc']:.3f} m/s²" in pareto
    assert "Pareto-dominated by bound" not in pareto


@pytest.mark.slow  # a full report and a training run
def test_learning_curve_figure_from_a_run(full_report, curve_run):
    assert "![Learning curves](learning_curves.png)" in full_report.read_text()
    path = full_report.parent / "learning_curves.png"
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    with Image.open(path) as im:
        assert 500 <= im.size[0] <= 3000
    last = read_learning_curve(curve_run / "learning_curve.csv")[-1]
    text = full_report.read_text()
    assert f"PPO: 3 evaluations up to {last['timesteps']:,} steps" in text
    assert f"final return {last['mean_return']:.1f}" in text


def test_bound_of_other_roads_is_refused(tmp_path, tiny_bound):
    with pytest.raises(ValueError, match="bound must be computed on the report's 2 road"):
        make_report(Skyhook(), tmp_path, fast=True, seconds=1.0, bound=tiny_bound)
    with pytest.raises(ValueError, match="not a learning_curve.csv"):
        make_report(Skyhook(), tmp_path, fast=True, curves={"PPO": tmp_path})


@pytest.fixture(scope="module")
def counted():
    """The fast report's simulation, and every run_episode call it made (policy, roads,
    settings)."""
    # the module, not the function agents/__init__.py exports under the same name
    evaluate_module = importlib.import_module("agents.evaluation.episodes")
    calls = []
    real = evaluate_module.run_episode

    def counting(policy, n_cars, seed, options=None, **env_kwargs):
        scenario = sorted((k, repr(v)) for k, v in {**env_kwargs, **(options or {})}.items())
        calls.append((repr(policy), n_cars, seed, tuple(scenario)))
        return real(policy, n_cars, seed, options, **env_kwargs)

    with pytest.MonkeyPatch.context() as mp:
        # the report's own runs, the benchmark's and those of bump_trace
        mp.setattr(simulate, "run_episode", counting)
        mp.setattr(evaluate_module, "run_episode", counting)
        mp.setattr(importlib.import_module("agents.evaluation.scenarios"), "run_episode", counting)
        results = simulate.run(Skyhook(1500.0), "learned", simulate.budget(2, None, fast=True))
    return results, calls


def test_every_episode_runs_once(counted):
    _, calls = counted
    assert len(calls) == len(set(calls)), [c for c in calls if calls.count(c) > 1]
    n = len(all_baselines()) + 1  # the baselines and the policy
    # The time window (3 cars), the benchmark (n), the sweep less the baseline's gain (2), the
    # bump (n), and for sim-to-real the predictor on the benchmark's damper and all n + 1 on
    # the two others. The PSD, the sweep's 2000 N s/m and passive reference and sim-to-real's
    # damper (a) reuse the benchmark's traces: running them again would repeat a call above.
    # The out-of-distribution cells run the policy and sky-hook in each cell but the two
    # dampers, whose episodes are sim-to-real's.
    ood = len(out_of_distribution_scenarios()) - 2
    mpc = 2  # the benchmark table also runs the causal and the preview MPC
    # the sensor table: the shipped generalist on the full state and the sensor controllers
    sensors = 1 + len(sensor_controllers(load_pretrained))
    assert len(calls) == 3 + n + mpc + 2 + n + 1 + 2 * (n + 1) + 2 * ood + sensors


def test_scores_of_the_kept_traces_are_the_evaluate_functions(counted):
    """The rows from the kept traces are those compare, bump_table and sim_to_real compute by
    running the episodes themselves."""
    results, _ = counted
    policies = {**all_baselines(), "learned": Skyhook(1500.0)}
    table = {**all_baselines(), **benchmark_policies(), "learned": Skyhook(1500.0)}
    assert results.rows == compare(table, n_roads=2, episode_seconds=2.0)
    assert results.bump_rows == bump_table(policies, **BUMP)
    predicted = {**policies, results.predicted: StatePredictor(policies["learned"])}
    assert results.transfer == sim_to_real(predicted, n_roads=2, episode_seconds=2.0)
    ood = versus_skyhook(policies["learned"], out_of_distribution_scenarios(), 2, EVAL_SEED,
                         episode_seconds=2.0)  # fmt: skip
    assert results.ood == ood
    assert results.sensors == partial_observability(
        load_pretrained, 2, EVAL_SEED, episode_seconds=2.0
    )


def test_seed_groups_are_found_and_drawn_as_their_mean_with_a_band(tmp_path):
    """A folder of seed runs (train.py seeds, benchmarks.learning_curves) is one label whose
    curve is the mean over seeds, with the share of seeds dominating sky-hook."""
    import csv as csv_module

    from agents.report import plot_learning_curves
    from agents.training.curves import CURVE_COLUMNS

    group = tmp_path / "ppo"
    for seed, travel in ((0, -1.0), (1, 1.0)):
        run = group / f"seed{seed}"
        run.mkdir(parents=True)
        (run / "config.yml").write_text("algo: ppo\n")
        with open(run / "learning_curve.csv", "w", newline="") as f:
            w = csv_module.DictWriter(f, fieldnames=CURVE_COLUMNS)
            w.writeheader()
            for step in (0, 100):
                row = dict.fromkeys(CURVE_COLUMNS, -1.0)
                row.update(timesteps=step, mean_return=-5000.0 - 10 * seed - step, n_roads=4,
                           seed=2000, susp_defl_vs_skyhook_pct=travel, skyhook_return=-5600.0,
                           passive_return=-5800.0)  # fmt: skip
                w.writerow(row)
    found = find_learning_curves(tmp_path)
    assert list(found) == ["PPO"] and len(found["PPO"]) == 2
    facts = plot_learning_curves(found, tmp_path / "curves.png", {"bound": -4000.0})
    final = facts["PPO"]["final"]
    assert facts["PPO"]["seeds"] == 2
    assert final["mean_return"] == pytest.approx(-5105.0)  # mean of -5100 and -5110
    assert final["return_low"] <= final["mean_return"] <= final["return_high"]
    assert final["dominating_share"] == 0.5  # seed 1's travel is worse than sky-hook's
    assert (tmp_path / "curves.png").stat().st_size > 0


def test_a_reference_line_per_column_goes_to_its_own_column_only(tmp_path, monkeypatch):
    """Recipes score their curves on different roads, so a reference such as the clairvoyant
    bound may be given per column ({label: return}); one number goes to every column."""
    import csv as csv_module

    import matplotlib.axes

    from agents.report import plot_learning_curves
    from agents.training.curves import CURVE_COLUMNS

    curves = {}
    for label in ("PPO", "SAC"):
        path = tmp_path / f"{label}.csv"
        with open(path, "w", newline="") as f:
            w = csv_module.DictWriter(f, fieldnames=CURVE_COLUMNS)
            w.writeheader()
            for step in (0, 100):
                row = dict.fromkeys(CURVE_COLUMNS, -1.0)
                row.update(timesteps=step, mean_return=-5000.0, n_roads=4, seed=2000,
                           skyhook_return=-5600.0, passive_return=-5800.0)  # fmt: skip
                w.writerow(row)
        curves[label] = path
    drawn = []  # the labels of the horizontal lines, column by column (PPO's, then SAC's)
    axhline = matplotlib.axes.Axes.axhline

    def record(self, y=0, *args, **kwargs):
        drawn.append((kwargs.get("label"), y))
        return axhline(self, y, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "axhline", record)
    plot_learning_curves(curves, tmp_path / "a.png", {"bound": {"SAC": -4500.0}})
    top = [label for label, _ in drawn if label is not None]  # the bottom row's 0 % has none
    assert top == ["sky-hook", "passive", "sky-hook", "passive", "bound"]
    assert ("bound", -4500.0) in drawn
    drawn.clear()
    plot_learning_curves(curves, tmp_path / "b.png", {"bound": -4000.0})
    assert [y for label, y in drawn if label == "bound"] == [-4000.0, -4000.0]
