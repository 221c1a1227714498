"""The four road-seed ranges and the one check every consumer calls.

Car ``i`` of a batch seeded ``seed`` drives road ``seed + i``, so a run touches a *block* of
seeds ``[first, first + count)``, never one seed. The ranges are disjoint, and a block is
accepted only when it lies wholly inside its range, so no training car and no validation road
can ever be an evaluation road:

- training ``[0, 2000)``: the cars of a training env (``seed + n_envs`` included) and every
  tuning trial's training seed;
- validation ``[2000, 10000)``: the learning curve of a run, the benchmark that ends it, the
  tuning objective and every selection script (``VALIDATION_SEED`` is its first road);
- evaluation ``[10000, 20000)``: the reported numbers, read only by ``train.py evaluate``,
  ``train.py seeds`` (once every seed has finished training) and ``train.py report``
  (``EVAL_SEED`` is its first road);
- final test ``[20000, ...)``: read by one command only, ``train.py final-test``, which scores
  a finished artefact and appends the numbers to the committed ledger
  (:mod:`agents.evaluation.ledger`): no training, tuning, selection, learning curve or report
  reads these roads, so no choice can have been fitted to them (``FINAL_TEST_SEED``).

This module imports nothing beyond the standard library, so scripts can check seeds before
they load torch.
"""

from __future__ import annotations

from agents.errors import UserError

__all__ = [
    "EVAL_SEED",
    "FINAL_TEST_SEED",
    "RANGES",
    "TRAINING_SEED_LIMIT",
    "VALIDATION_SEED",
    "check",
]

TRAINING_SEED_LIMIT = 2_000
VALIDATION_SEED = 2_000
EVAL_SEED = 10_000
"""First evaluation seed; evaluation uses ``EVAL_SEED + i`` for road ``i``."""
FINAL_TEST_SEED = 20_000
"""First final-test seed: the ledger's roads (``train.py final-test`` only)."""

# kind -> [start, stop); None: no upper end
RANGES: dict[str, tuple[int, int | None]] = {
    "training": (0, TRAINING_SEED_LIMIT),
    "validation": (VALIDATION_SEED, EVAL_SEED),
    "evaluation": (EVAL_SEED, FINAL_TEST_SEED),
    "final_test": (FINAL_TEST_SEED, None),
}


def check(kind: str, first: int, count: int = 1, name: str = "seed") -> int:
    """``first`` as an int when the block ``[first, first + count)`` lies inside the ``kind``
    range (``"training"``, ``"validation"`` or ``"evaluation"``); else :class:`UserError` (a
    ``ValueError``) naming ``name``, the block and the range's allowed first seeds."""
    if kind not in RANGES:
        raise UserError(f"kind must be one of {sorted(RANGES)}, got {kind!r}")
    start, stop = RANGES[kind]
    for what, value in ((name, first), (f"the number of roads or cars of {name}", count)):
        if isinstance(value, bool) or int(value) != value:
            raise UserError(f"{what} must be an integer, got {value!r}")
    first, count = int(first), int(count)
    if count < 1:
        raise UserError(f"the block of {name} must hold at least one seed, got {count}")
    if stop is None:
        if first < start:
            raise UserError(f"{name} must be >= {start} ({kind} seeds), got {first}")
        return first
    if count > stop - start:
        raise UserError(
            f"{name}: {count} seeds do not fit in the {kind} range [{start}, {stop}) "
            f"({stop - start} seeds)"
        )
    if not start <= first <= stop - count:
        raise UserError(
            f"{name} must be in [{start}, {stop - count}] so that its {count} seeds "
            f"{first}..{first + count - 1} stay in the {kind} range [{start}, {stop}), "
            f"got {first}"
        )
    return first
