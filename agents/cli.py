"""The ``train.py`` command line: train / evaluate / report / tune."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["main", "parse_env_kwargs"]


def parse_env_kwargs(text: str | None) -> dict[str, Any]:
    """``--env-kwargs`` as JSON (``'{"road_class": "D"}'``) or ``key=value`` pairs separated
    by commas (``road_class=D,speed=25``; values parsed as JSON when they parse)."""
    if not text:
        return {}
    text = text.strip()
    if text.startswith("{"):
        try:
            value = json.loads(text)
        except json.JSONDecodeError as e:
            raise SystemExit(f"--env-kwargs: invalid JSON ({e})") from e
        if not isinstance(value, dict):
            raise SystemExit("--env-kwargs: JSON must be an object")
        return value
    out: dict[str, Any] = {}
    for item in text.split(","):
        if "=" not in item:
            raise SystemExit(f"--env-kwargs: expected key=value, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            out[key.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            out[key.strip()] = raw.strip()
    return out


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n-roads", type=int, default=20, help="evaluation roads (default 20)")
    p.add_argument("--no-robustness", action="store_true", help="skip the robustness table")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="train.py", description="MR damper control on MRQuarterCar-v0 with SB3."
    )
    sub = parser.add_subparsers(dest="command")
    tr = sub.add_parser("train", help="train a policy, then run the standard benchmark (default)")
    for p in (parser, tr):
        p.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
        p.add_argument("--seed", type=int, default=0, help="training seed, < 10000")
        p.add_argument("--timesteps", type=int, default=None, help="override n_timesteps")
        p.add_argument("--env-kwargs", default=None, help="JSON or key=value,key=value")
        p.add_argument("--run-dir", default=None, help="default results/<algo>-seed<seed>")
        p.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
        p.add_argument(
            "--randomize",
            action="store_true",
            help="domain randomisation: classes B-D, 10-30 m/s, +-20%% mass and stiffness",
        )
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="override a hyperparameter (dotted keys, JSON values), e.g. pretrain.samples=2000",
        )
        _add_common(p)
    ev = sub.add_parser("evaluate", help="standard benchmark of a saved or the shipped policy")
    ev.add_argument("--model", default=None, help="run directory (default: shipped policy)")
    ev.add_argument("--out", default="results/evaluate")
    _add_common(ev)
    rp = sub.add_parser("report", help="figures and report (results/report/report.md)")
    rp.add_argument("--model", default=None, help="run directory (default: shipped policy)")
    rp.add_argument("--out", default="results/report")
    rp.add_argument("--n-roads", type=int, default=20)
    tu = sub.add_parser("tune", help="Optuna search over PPO hyperparameters and reward weights")
    tu.add_argument("--trials", type=int, default=20)
    tu.add_argument("--storage", default="sqlite:///results/optuna.db",
                    help="any SQLAlchemy URL; share one to tune from several machines")  # fmt: skip
    tu.add_argument("--study-name", default="mrquartercar-ppo")
    tu.add_argument("--trial-timesteps", type=int, default=300_000)
    tu.add_argument("--seed", type=int, default=0)
    return parser


def _teacher_of(run_dir: Path | None) -> dict[str, Any]:
    """The behaviour-cloning teacher of a run, as an extra benchmark row, so every table
    shows what the learned policy started from."""
    import yaml

    from .training import PRETRAINED_DIR, _teacher

    cfg_path = (run_dir or PRETRAINED_DIR) / "config.yml"
    if not cfg_path.exists():
        return {}
    pre = (yaml.safe_load(cfg_path.read_text()) or {}).get("pretrain") or {}
    if not pre:
        return {}
    return {"bc_teacher": _teacher(pre["teacher"], dict(pre.get("teacher_kwargs") or {}))}


def _benchmark(
    policy,
    name: str,
    out_dir: Path,
    n_roads: int,
    robustness: bool,
    extra: dict[str, Any] | None = None,
) -> list[dict]:
    from .evaluate import (
        BUMP_METRICS,
        all_baselines,
        bump_table,
        compare,
        format_pivot,
        format_table,
        save_results,
    )
    from .evaluate import robustness as robustness_table

    policies = dict(all_baselines())
    policies.update(extra or {})
    policies[name] = policy
    rows = compare(policies, n_roads=n_roads)
    save_results(rows, out_dir, "benchmark")
    print("\n## Standard benchmark (ISO 8608 C, 20 m/s, 20 held-out roads)\n")
    print(format_table(rows))
    verdict = _verdict(rows, name)
    print("\n" + verdict)
    (out_dir / "verdict.txt").write_text(verdict + "\n")
    bumps = bump_table(policies)
    save_results(bumps, out_dir, "bump")
    print("\n## Bump (5 cm x 0.5 m, 1-cos)\n")
    print(format_table(bumps, BUMP_METRICS))
    if robustness:
        chosen = {k: policies[k] for k in ("passive", "skyhook", name)}
        rob = robustness_table(chosen, n_roads=n_roads)
        save_results(rob, out_dir, "robustness")
        print(f"\n## Robustness (relative to passive on the same {n_roads} roads, %)\n")
        for metric in ("rms_body_acc", "rms_tire_load", "rms_susp_defl"):
            print(f"\n### {metric}\n")
            print(format_pivot(rob, metric))
    return rows


def _verdict(rows: list[dict], name: str) -> str:
    """Pareto check against sky-hook and the return ranking against the eight baselines, as
    the issue defines them; a behaviour-cloning teacher is compared on its own line."""
    from .evaluate import all_baselines

    by = {r["policy"]: r for r in rows}
    me, sky = by[name], by["skyhook"]
    keys = ("rms_body_acc", "rms_tire_load", "rms_susp_defl")
    no_worse = all(me[k] <= sky[k] for k in keys)
    better = any(me[k] < sky[k] for k in keys)
    baselines = [by[b] for b in all_baselines() if b in by]
    best = max(baselines, key=lambda r: r["mean_return"])
    higher = me["mean_return"] > best["mean_return"]
    lines = [
        f"{name} vs skyhook: "
        + ", ".join(f"{k} {100 * (me[k] / sky[k] - 1):+.2f} %" for k in keys)
        + f" -> {'Pareto-dominates' if no_worse and better else 'does NOT Pareto-dominate'}",
        f"{name} mean return {me['mean_return']:.1f}; best of the {len(baselines)} baselines "
        f"{best['policy']} {best['mean_return']:.1f} -> "
        + ("higher than every baseline" if higher else "NOT higher than every baseline"),
        f"{name} vs passive: body acc {me['rms_body_acc_vs_passive_pct']:+.2f} %, "
        f"susp. defl. {me['rms_susp_defl_vs_passive_pct']:+.2f} % (skyhook "
        f"{sky['rms_susp_defl_vs_passive_pct']:+.2f} %)",
    ]
    if "bc_teacher" in by:
        t = by["bc_teacher"]
        lines.append(
            f"{name} vs its behaviour-cloning teacher: cost (-return) "
            f"{100 * (me['mean_return'] / t['mean_return'] - 1):+.2f} %, "
            + ", ".join(f"{k} {100 * (me[k] / t[k] - 1):+.2f} %" for k in keys)
        )
    return "\n".join(lines)


def _train(args) -> int:
    from .training import resolve_config, train

    env_kwargs = parse_env_kwargs(args.env_kwargs)
    overrides = _overrides(args.algo, args.set)
    if args.randomize:
        overrides["randomize"] = True
    config = resolve_config(args.algo, args.seed, args.timesteps, env_kwargs, overrides)
    run_dir = Path(args.run_dir or f"results/{args.algo}-seed{args.seed}")
    print(f"training {args.algo} for {config['n_timesteps']} steps into {run_dir}")
    start = time.perf_counter()
    policy, seconds = train(config, run_dir, resume=args.resume, progress_bar=not args.no_progress)
    print(f"trained in {seconds:.0f} s")
    _benchmark(
        policy, args.algo, run_dir, args.n_roads, not args.no_robustness, _teacher_of(run_dir)
    )
    print(f"\nresults in {run_dir}/ (total {time.perf_counter() - start:.0f} s)")
    return 0


def _overrides(algo: str, items: list[str]) -> dict[str, Any]:
    """Top-level hyperparameter overrides from ``--set a.b=value`` (nested keys merged into
    the YAML entry)."""
    from .training import load_hyperparams

    base = load_hyperparams(algo)
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--set: expected KEY=VALUE, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        path = key.strip().split(".")
        top = path[0]
        if top not in out:
            out[top] = base.get(top) if len(path) > 1 else None
        if len(path) == 1:
            out[top] = value
            continue
        node = out[top] = dict(out[top] or {})
        for part in path[1:-1]:
            node[part] = dict(node.get(part) or {})
            node = node[part]
        node[path[-1]] = value
    return out


def _load(model: str | None):
    from .training import load_policy, load_pretrained

    return load_pretrained() if model is None else load_policy(model)


def _evaluate(args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model_dir = None if args.model is None else Path(args.model)
    _benchmark(
        _load(args.model),
        "learned",
        out,
        args.n_roads,
        not args.no_robustness,
        _teacher_of(model_dir),
    )
    print(f"\nresults in {out}/")
    return 0


def _report(args) -> int:
    from .report import make_report

    source = args.model or "shipped policy (agents/pretrained)"
    path = make_report(_load(args.model), args.out, n_roads=args.n_roads, source=source)
    print(f"report written to {path}")
    return 0


def _tune(args) -> int:
    from .tuning import tune

    tune(args.trials, args.storage, args.study_name, args.trial_timesteps, args.seed)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    command = args.command or "train"
    return {"train": _train, "evaluate": _evaluate, "report": _report, "tune": _tune}[command](args)
