"""What the selection tools share: the validation road set on the command line, the check
that keeps it below the evaluation seeds, the policy argument, and scores against sky-hook."""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping

from agents import seeds
from agents.errors import UserError
from agents.seeds import VALIDATION_SEED

__all__ = ["add_policy_arg", "add_road_flags", "check_roads", "check_seeds", "pct_vs"]


def check_seeds(seed: int, n: int = 1, flag: str = "--seed", kind: str = "validation") -> None:
    """Refuse (``SystemExit``) seeds ``seed ... seed + n - 1`` unless all lie in the ``kind``
    range of :mod:`agents.seeds` (validation roads by default): settings chosen on the
    evaluation roads would be scored on the roads they were fitted to."""
    try:
        seeds.check(kind, seed, n, name=flag)
    except UserError as e:
        raise SystemExit(f"{e} (a selection tool never reads the evaluation roads)") from None


def add_road_flags(ap: argparse.ArgumentParser, n_roads: int) -> None:
    """``--seed`` (first road, default :data:`agents.seeds.VALIDATION_SEED`) and
    ``--n-roads`` (default ``n_roads``); :func:`check_roads` checks them."""
    ap.add_argument("--seed", type=int, default=VALIDATION_SEED, help="first road seed")
    ap.add_argument("--n-roads", type=int, default=n_roads,
                    help=f"roads (default {n_roads})")  # fmt: skip


def check_roads(args: argparse.Namespace) -> None:
    """Refuse (``SystemExit``) the flags of :func:`add_road_flags` when they name no road or
    reach the evaluation seeds."""
    if args.n_roads < 1:
        raise SystemExit(f"--n-roads must be >= 1, got {args.n_roads}")
    check_seeds(args.seed, args.n_roads)


def add_policy_arg(ap: argparse.ArgumentParser) -> None:
    """The optional ``policy`` of :func:`benchmarks.generalist.policies`, the shipped
    generalist by default."""
    ap.add_argument("policy", nargs="?", default="shipped",
                    help="shipped (default), skyhook, a run folder or RUN_DIR@STEPS")  # fmt: skip


def pct_vs(result: Mapping[str, float], reference: Mapping[str, float], keys: Iterable[str]):
    """``100 (result / reference - 1)`` per key, in %: against a reference on the same roads
    (negative: lower than the reference)."""
    return [100.0 * (result[k] / reference[k] - 1.0) for k in keys]
