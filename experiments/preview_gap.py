"""What road preview is worth: the share of the sky-hook -> clairvoyant-bound gap that a policy
trained with ``preview_distance = d`` closes, for each ``d``.

    python -m experiments.preview_gap 0=RUN_DIR 0.5=RUN_DIR 1=RUN_DIR 2=RUN_DIR 4=RUN_DIR

Each ``d=RUN_DIR`` is a ``train.py`` run trained with that preview (the run's config holds it;
``agents.training.runs.load_policy`` returns it in ``policy.env_kwargs``, and the evaluation runs
the env with it). Every policy, sky-hook and the bound (:func:`agents.evaluation.oracle.bound`,
cached in ``results/oracle/``) meet the same validation roads (``--seed``, default
``agents.training.tuning.VALIDATION_SEED``; ``--n-roads``, default 20): the preview does not change
the road. Cost = -mean return (the env's default weights); gap closed =
``(cost_skyhook - cost) / (cost_skyhook - cost_bound)``. Prints the table and writes
``docs/figures/preview_gap.png`` (``--figure``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.controllers.baselines import Skyhook
from agents.evaluation.episodes import evaluate
from agents.evaluation.oracle import bound
from agents.evaluation.tables import CORE_METRICS
from agents.training.runs import load_policy

from . import common


def gaps(runs: dict[float, Path], n_roads: int, seed: int) -> list[dict]:
    """One row per preview distance: cost, cost / sky-hook's, gap closed, RMS metrics."""
    sky = -evaluate(Skyhook(), n_roads=n_roads, seed=seed)["mean_return"]
    best = -bound(n_roads, seed)["mean_return"]
    rows = []
    for d, run in sorted(runs.items()):
        policy = load_policy(run)
        got = float(policy.env_kwargs.get("preview_distance", 0.0))
        if abs(got - d) > 1e-9:
            raise ValueError(f"{run} was trained with preview_distance={got}, not {d}")
        res = evaluate(policy, n_roads=n_roads, seed=seed)
        cost = -res["mean_return"]
        rows.append(
            {
                "preview_m": d,
                "run": str(run),
                "cost": cost,
                "cost_vs_skyhook": cost / sky,
                "gap_closed": (sky - cost) / (sky - best),
                **{k: res[k] for k in CORE_METRICS},
            }
        )
    for r in rows:
        r["skyhook_cost"], r["bound_cost"] = sky, best
    return rows


def figure(rows: list[dict], path: Path, n_roads: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    d = [r["preview_m"] for r in rows]
    ax.plot(d, [r["gap_closed"] for r in rows], "o-", label="PPO with road preview")
    ax.axhline(0.0, color="C1", ls="--", label="sky-hook (0)")
    ax.axhline(1.0, color="k", ls=":", label="clairvoyant bound (1)")
    ax.axhline(0.5, color="0.6", lw=0.8)
    ax.set_xlabel("preview distance (m), 20 m/s")
    ax.set_ylabel("share of the sky-hook → bound gap closed")
    ax.set_ylim(-0.1, 1.05)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"What a look-ahead sensor is worth ({n_roads} validation roads)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="d=RUN_DIR (d in m)")
    ap.add_argument("--figure", type=Path, default=Path("docs/figures/preview_gap.png"))
    common.add_road_flags(ap, n_roads=20)
    args = ap.parse_args(argv)
    common.check_roads(args)
    runs = {}
    for item in args.runs:
        d, _, run = item.partition("=")
        runs[float(d)] = Path(run)
    rows = gaps(runs, args.n_roads, args.seed)
    print(f"sky-hook cost {rows[0]['skyhook_cost']:.1f}, bound cost {rows[0]['bound_cost']:.1f}")
    print("| preview (m) | cost | cost / sky-hook | gap closed | body acc | tire load | travel |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['preview_m']:g} | {r['cost']:.1f} | {r['cost_vs_skyhook']:.3f} | "
              f"{r['gap_closed']:.2f} | {r['rms_body_acc']:.4g} | {r['rms_tire_load']:.4g} | "
              f"{1e3 * r['rms_susp_defl']:.4g} mm |")  # fmt: skip
    figure(rows, args.figure, args.n_roads)
    print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
