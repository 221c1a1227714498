"""The verdicts, each against its docstring: numbers worked out by hand from hand-made rows
(no simulation), so each test runs in milliseconds and a wrong sign, bound or percentage
fails it."""

from __future__ import annotations

import math
import re

import pytest

from agents.evaluation import verdict as v

KEYS = ("rms_body_acc", "rms_tire_load", "rms_susp_defl")


def _curve_row(body, tire, travel, ret=-100.0, best=None, **more):
    """A learning-curve row: the three ``*_vs_skyhook_pct`` margins and the mean return."""
    row = {
        "body_acc_vs_skyhook_pct": body,
        "tire_load_vs_skyhook_pct": tire,
        "susp_defl_vs_skyhook_pct": travel,
        "mean_return": ret,
        **more,
    }
    if best is not None:
        row["best_baseline_return"] = best
    return row


def test_best_by_is_return_then_margin_and_nothing_else_is_accepted():
    assert v.BEST_BY == ("return", "margin")
    for best_by in v.BEST_BY:
        assert v.check_best_by(best_by) is None
    for wrong in ("median", "Return", None):
        with pytest.raises(ValueError) as e:
            v.check_best_by(wrong)
        # the culprit and each accepted value as words of their own, and (the convention of
        # a refused value) the value it got last
        words = re.findall(r"[\w']+", str(e.value))
        assert words[0] == "best_by" and {"return", "margin"} <= set(words), str(e.value)
        assert str(e.value).endswith(f"got {wrong!r}")


def test_selection_rank_defaults_to_the_first_best_by():
    # the return and the margin rank this row differently: the default is BEST_BY[0]
    row = _curve_row(-1.0, -2.0, -3.0, ret=-150.0, best=-200.0)
    assert v.selection_rank(row) == v.selection_rank(row, v.BEST_BY[0]) == (1, -150.0)
    assert v.selection_rank(row) != v.selection_rank(row, "margin")


def test_the_short_names_drop_the_rms_prefix():
    assert v.SHORT == {
        "rms_body_acc": "body_acc",
        "rms_tire_load": "tire_load",
        "rms_susp_defl": "susp_defl",
    }


@pytest.mark.parametrize("which", range(3))
def test_dominating_sky_hook_needs_each_metric_strictly_below_it(which):
    assert v.dominates_skyhook(_curve_row(-1.0, -1.0, -1.0))
    for value in (0.0, 0.5):  # a tie with sky-hook is not better than sky-hook
        margins = [-1.0, -1.0, -1.0]
        margins[which] = value
        assert not v.dominates_skyhook(_curve_row(*margins))


@pytest.mark.parametrize("which", range(3))
def test_the_smallest_margin_is_the_least_improvement(which):
    margins = [-4.0, -3.0, -2.0]
    margins[which] = -0.5  # the metric it beats sky-hook on by the least: 0.5 %
    assert v.smallest_margin(_curve_row(*margins)) == pytest.approx(0.5)
    margins[which] = 2.0  # 2 % worse than sky-hook there: a negative margin
    assert v.smallest_margin(_curve_row(*margins)) == pytest.approx(-2.0)


def test_the_return_margin_is_in_percent_of_the_best_baselines_cost():
    # costs (-return): 150 against the best baseline's 200 -> 25 % cheaper
    assert v.return_margin(_curve_row(0, 0, 0, ret=-150.0, best=-200.0)) == pytest.approx(25.0)
    assert v.return_margin(_curve_row(0, 0, 0, ret=-250.0, best=-200.0)) == pytest.approx(-25.0)
    assert v.return_margin(_curve_row(0, 0, 0, ret=-200.0, best=-200.0)) == 0.0
    assert math.isnan(v.return_margin(_curve_row(0, 0, 0, ret=-150.0)))


def test_selection_rank_by_return_is_dominance_then_the_return():
    rank = v.selection_rank(_curve_row(-1.0, -1.0, -1.0, ret=-300.0), "return")
    assert rank == (1, -300.0) and type(rank[0]) is int
    assert v.selection_rank(_curve_row(-1.0, 0.0, -1.0, ret=-100.0), "return") == (0, -100.0)


def test_selection_rank_by_margin_is_the_least_of_the_four_margins():
    # metric margins 1, 2, 3 %, return margin 50 %: the least is the body's 1 %
    rank = v.selection_rank(_curve_row(-1.0, -2.0, -3.0, ret=-100.0, best=-200.0), "margin")
    assert rank == (1, pytest.approx(1.0)) and type(rank[0]) is int
    # metric margins 3 %, return margin 0.5 %: the return's
    assert v.selection_rank(_curve_row(-3.0, -3.0, -3.0, ret=-199.0, best=-200.0), "margin") == (
        1,
        pytest.approx(0.5),
    )
    # a margin of exactly 0 is not inside the region (sky-hook ties it on body acceleration)
    assert v.selection_rank(_curve_row(0.0, -3.0, -3.0, ret=-100.0, best=-200.0), "margin") == (
        0,
        0.0,
    )
    # the return level with the best baseline's: margin 0, outside too
    assert v.selection_rank(_curve_row(-3.0, -3.0, -3.0, ret=-200.0, best=-200.0), "margin") == (
        0,
        0.0,
    )


def test_first_dominance_is_the_first_dominating_row_as_timesteps_and_seconds():
    curve = [
        _curve_row(1.0, -1.0, -1.0, timesteps=1000, train_seconds=1),
        _curve_row(-1.0, -1.0, -1.0, timesteps=2000.0, train_seconds=2),
        _curve_row(-2.0, -2.0, -2.0, timesteps=3000, train_seconds=3),
    ]
    found = v.first_dominance(curve)
    assert found == (2000, 2.0)
    assert type(found[0]) is int and type(found[1]) is float
    assert v.first_dominance(curve[:1]) is None
    assert v.first_dominance([]) is None


@pytest.mark.parametrize("key", KEYS)
def test_pareto_dominance_metric_by_metric(key):
    other = {"rms_body_acc": 1.0, "rms_tire_load": 100.0, "rms_susp_defl": 0.01}
    better_on_it = {**other, key: other[key] * 0.9}
    worse_on_it = {k: (x * 1.1 if k == key else x * 0.5) for k, x in other.items()}
    assert v.pareto_dominates(better_on_it, other)
    assert not v.pareto_dominates(other, better_on_it)
    assert not v.pareto_dominates(worse_on_it, other)  # better on two, worse on one


def _policy_row(policy, body, tire, travel, ret, body_vs_passive=0.0, travel_vs_passive=0.0):
    return {
        "policy": policy,
        "rms_body_acc": body,
        "rms_tire_load": tire,
        "rms_susp_defl": travel,
        "mean_return": ret,
        "rms_body_acc_vs_passive_pct": body_vs_passive,
        "rms_susp_defl_vs_passive_pct": travel_vs_passive,
    }


SKY = _policy_row("skyhook", 1.0, 100.0, 0.02, -300.0, -20.0, 5.0)
PASSIVE = _policy_row("passive", 1.25, 110.0, 0.019, -400.0)
GROUND = _policy_row("groundhook", 1.2, 90.0, 0.021, -250.0)


def test_the_verdict_states_the_pareto_check_against_sky_hook_in_percent():
    me = _policy_row("mine", 0.9, 110.0, 0.02, -200.0, -28.0, 2.5)
    lines = v.verdict([PASSIVE, SKY, GROUND, me], "mine").splitlines()
    assert len(lines) == 3
    # 0.9 / 1.0 - 1 = -10 %, 110 / 100 - 1 = +10 %, 0.02 / 0.02 - 1 = 0 %: worse on tire load
    assert lines[0].startswith("mine vs skyhook: ")
    assert "rms_body_acc -10.00 %, rms_tire_load +10.00 %, rms_susp_defl +0.00 %" in lines[0]
    assert lines[0].endswith("does NOT Pareto-dominate")
    # the passive line: the row's own percentages and sky-hook's travel
    assert lines[2].startswith("mine vs passive: ")
    assert "body acc -28.00 %" in lines[2] and "susp. defl. +2.50 %" in lines[2]
    assert "(skyhook +5.00 %)" in lines[2]

    dominating = _policy_row("mine", 0.9, 95.0, 0.02, -200.0)
    first = v.verdict([PASSIVE, SKY, GROUND, dominating], "mine").splitlines()[0]
    assert "rms_tire_load -5.00 %" in first and first.endswith("-> Pareto-dominates")


def test_the_verdict_ranks_the_return_against_the_baselines_among_the_rows_only():
    # "other" is not a baseline: its higher return is no baseline's; groundhook is the best
    other = _policy_row("other", 1.0, 100.0, 0.02, -100.0)
    higher = _policy_row("mine", 0.9, 110.0, 0.02, -240.0)
    line = v.verdict([PASSIVE, SKY, GROUND, other, higher], "mine").splitlines()[1]
    assert line.startswith("mine mean return -240.0; ")
    assert "best of the 3 baselines groundhook -250.0" in line
    assert line.endswith("-> higher than every baseline")
    for ret in (-250.0, -260.0):  # level with the best baseline is not higher than it
        me = _policy_row("mine", 0.9, 110.0, 0.02, ret)
        line = v.verdict([PASSIVE, SKY, GROUND, me], "mine").splitlines()[1]
        assert line.endswith("-> NOT higher than every baseline")
    # with sky-hook the best baseline, sky-hook is named
    line = v.verdict([PASSIVE, SKY, higher], "mine").splitlines()[1]
    assert "best of the 2 baselines skyhook -300.0" in line


def test_a_behaviour_cloning_teacher_gets_its_own_last_line():
    me = _policy_row("mine", 0.9, 110.0, 0.02, -200.0)
    teacher = _policy_row("bc_teacher", 1.0, 100.0, 0.025, -250.0)
    lines = v.verdict([PASSIVE, SKY, GROUND, me, teacher], "mine").splitlines()
    assert len(lines) == 4
    # costs 200 against 250: -20 %; 0.9 / 1.0 - 1, 110 / 100 - 1, 0.02 / 0.025 - 1
    assert lines[3] == (
        "mine vs its behaviour-cloning teacher: cost (-return) -20.00 %, "
        "rms_body_acc -10.00 %, rms_tire_load +10.00 %, rms_susp_defl -20.00 %"
    )
    # the teacher is no baseline: the best baseline is still groundhook
    assert "best of the 3 baselines groundhook" in lines[1]
