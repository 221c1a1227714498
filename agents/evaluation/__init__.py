"""Scoring controllers on the same roads: episodes and the standard benchmark
(:mod:`~agents.evaluation.episodes`), scenarios beyond it (:mod:`~agents.evaluation.scenarios`),
verdicts (:mod:`~agents.evaluation.verdict`), tables (:mod:`~agents.evaluation.tables`),
statistics over seeds (:mod:`~agents.evaluation.statistics`), the clairvoyant bound
(:mod:`~agents.evaluation.oracle`, which needs torch and is not imported here) and the price of
partial observability (:mod:`~agents.evaluation.partial_observability`). Importing this package
loads neither torch nor SB3."""

from agents.evaluation.episodes import all_baselines, compare, evaluate, run_episode
from agents.evaluation.scenarios import benchmark, bump_test, robustness
from agents.evaluation.verdict import pareto_dominates

__all__ = [
    "all_baselines",
    "benchmark",
    "bump_test",
    "compare",
    "evaluate",
    "pareto_dominates",
    "robustness",
    "run_episode",
]
