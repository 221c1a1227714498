"""What feed-forward lag compensation buys a controller on a lagging damper, and costs it on a
prompt one.

For each compensation time constant ``tau_c`` (0: none) the policy runs behind
:class:`agents.controllers.compensation.LagCompensated` on the nominal car with a 15 ms damper lag
and on the prompt Bingham damper, each against plain ``Skyhook()`` on the same damper and roads
(% vs sky-hook, negative: better; cost is the ratio of the returns' costs).

    python -m experiments.lag_compensation                       # the shipped generalist
    python -m experiments.lag_compensation skyhook --taus 0 5 15
    python -m experiments.lag_compensation RUN_DIR@STEPS --n-roads 40

Validation roads (seeds 2000 and up, 200 by default): a tool for choosing, not for reporting.
"""

from __future__ import annotations

import argparse

from agents.controllers.compensation import LagCompensated
from agents.training.policy import one_torch_thread
from benchmarks.generalist import DAMPER_CELLS, LABELS, cell_versus_skyhook, policies

from . import common

CELLS = {"15 ms lag": DAMPER_CELLS["15 ms lag"], "prompt damper": {}}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    common.add_policy_arg(ap)
    ap.add_argument("--taus", type=float, nargs="+", default=[0.0, 2.0, 4.0, 6.0, 10.0, 15.0],
                    help="compensation time constants, ms (0: none)")  # fmt: skip
    common.add_road_flags(ap, n_roads=200)
    args = ap.parse_args(argv)
    common.check_roads(args)
    if any(t < 0 for t in args.taus):
        raise SystemExit("--taus must be >= 0 (ms)")
    one_torch_thread()
    for name, base in policies(args.policy):
        print(f"\n{name}, {args.n_roads} roads (seeds {args.seed}+), % vs sky-hook on each damper")
        heads = [f"{cell}: {' / '.join((*LABELS, 'cost'))}" for cell in CELLS]
        print("| tau_c (ms) | " + " | ".join(heads) + " |")
        print("|---:|" + "---:|" * len(CELLS))
        for tau in args.taus:
            policy = base if tau == 0 else LagCompensated(base, tau * 1e-3)
            rows = [
                cell_versus_skyhook(policy, args.n_roads, args.seed, **kw) for kw in CELLS.values()
            ]
            parts = [" / ".join(f"{p:+.2f}" for p in row) for row in rows]
            print(f"| {tau:g} | " + " | ".join(parts) + " |", flush=True)


if __name__ == "__main__":
    main()
