"""What the selection tools share: the validation road set on the command line, the check
that keeps it below the evaluation seeds, the policy argument, and scores against sky-hook."""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping

from agents.evaluate import EVAL_SEED
from agents.tuning import VALIDATION_SEED

__all__ = ["add_policy_arg", "add_road_flags", "check_seeds", "check_roads", "pct_vs"]


def check_seeds(seed: int, n: int = 1, flag: str = "--seed") -> None:
    """Refuse (``SystemExit``) seeds ``seed ... seed + n - 1`` unless all lie in
    ``[0, EVAL_SEED)``: settings chosen on the evaluation roads would be scored on the roads
    they were fitted to."""
    if seed < 0 or seed + n > EVAL_SEED:
        used = f" with {n} roads (seeds {seed} to {seed + n - 1})" if n > 1 else ""
        raise SystemExit(
            f"{flag} {seed}{used}: a selection tool must keep to seeds 0 to {EVAL_SEED - 1} "
            f"(the evaluation roads start at {EVAL_SEED})"
        )


def add_road_flags(ap: argparse.ArgumentParser, n_roads: int) -> None:
    """``--seed`` (first road, default :data:`agents.tuning.VALIDATION_SEED`) and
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
