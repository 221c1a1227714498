"""Controllers for ``MRQuarterCar-v0`` behind one protocol (SB3's ``predict``) and the
standard benchmark that scores them all on the same roads."""

from agents.controllers.baselines import (
    ADD,
    SHADD,
    BaselineController,
    ClippedLQR,
    Groundhook,
    Hybrid,
    OnOffSkyhook,
    Passive,
    Skyhook,
)
from agents.controllers.estimators import Estimated, KalmanEstimator, integrated_skyhook
from agents.controllers.mpc import MPC
from agents.evaluation.episodes import all_baselines, compare, evaluate
from agents.evaluation.scenarios import bump_test, robustness
from agents.seeds import EVAL_SEED


def load_pretrained(name: str = "generalist"):
    """A shipped trained policy (``agents/pretrained/<name>``: ``"generalist"``, the
    default, or ``"specialist"``) behind the ``predict`` protocol: raw env observations in,
    yield forces in newtons out (normalisation inside); ``policy.env_kwargs`` holds the env
    settings it needs. See :func:`agents.training.runs.load_pretrained`; imported on call, as it
    pulls in torch."""
    from agents.training.runs import load_pretrained as _load

    return _load(name)


__all__ = [
    "ADD",
    "EVAL_SEED",
    "SHADD",
    "BaselineController",
    "ClippedLQR",
    "Estimated",
    "Groundhook",
    "Hybrid",
    "KalmanEstimator",
    "MPC",
    "OnOffSkyhook",
    "Passive",
    "Skyhook",
    "all_baselines",
    "bump_test",
    "compare",
    "evaluate",
    "integrated_skyhook",
    "load_pretrained",
    "robustness",
]
