"""The ``train.py`` command line, the project's only one: train / evaluate / baselines /
report / seeds / tune / export.

Safety rules: options are never matched by prefix (``--timestep`` is an error, not
``--timesteps``); training never writes into a run folder that exists unless ``--resume``
(continue it, from its own ``config.yml``) or ``--overwrite`` (replace it) is given, and without
``--run-dir`` each run gets a fresh numbered folder; a user mistake ends in one line on stderr
naming the culprit and the accepted choices, exit status 2, and no folder left behind.

Seed hygiene: training ends with a benchmark on validation roads; only ``evaluate``,
``seeds`` (after every training has ended) and ``report`` read the evaluation roads
(:mod:`agents.seeds`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import seeds
from .errors import UserError

__all__ = ["main", "parse_env_kwargs", "parse_set"]

PROG = "train.py"
EXIT_USAGE = 2
MODEL_HELP = (
    "run folder, or a shipped policy's name: generalist, specialist, preview (default: generalist)"
)


class _Parser(argparse.ArgumentParser):
    """argparse with prefix matching off and one-line errors."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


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
            raise UserError(f"--env-kwargs: invalid JSON ({e})") from e
        if not isinstance(value, dict):
            raise UserError("--env-kwargs: JSON must be an object")
        return value
    out: dict[str, Any] = {}
    for item in text.split(","):
        if "=" not in item:
            raise UserError(f"--env-kwargs: expected key=value, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            out[key.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            out[key.strip()] = raw.strip()
    return out


def parse_set(items: list[str] | None) -> list[tuple[list[str], Any]]:
    """``--set KEY=VALUE`` items as (dotted key split into its parts, value parsed as JSON
    when it parses)."""
    out = []
    for item in items or []:
        if "=" not in item:
            raise UserError(f"--set: expected KEY=VALUE, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        out.append((key.strip().split("."), value))
    return out


def _add_benchmark_flags(p: argparse.ArgumentParser, roads: str = "evaluation") -> None:
    p.add_argument(
        "--n-roads", type=int, default=20, help=f"{roads} roads of the benchmark (default: 20)"
    )
    p.add_argument(
        "--no-robustness", action="store_true", help="skip the robustness table (default: off)"
    )


def _add_mpc_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--mpc",
        action="store_true",
        help="add the model-predictive controllers (agents.mpc: causal and with the road "
        "preview) as rows; about a minute each on 20 roads, more with the robustness table "
        "(default: off)",
    )


def _mpc_rows(args) -> dict[str, Any]:
    if not args.mpc:
        return {}
    from .mpc import benchmark_policies

    return benchmark_policies()


def _add_train_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--algo",
        choices=("ppo", "sac"),
        default=None,
        help="algorithm, hyperparameters from hyperparams/<algo>.yml (default: ppo)",
    )
    p.add_argument(
        "--conf-file",
        default=None,
        metavar="YAML",
        help="hyperparameter file instead of hyperparams/<algo>.yml, same format (default: "
        "none), e.g. hyperparams/ppo_bc.yml",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help=f"training seed; car i trains on road seed + i, so seed + n_envs <= "
        f"{seeds.TRAINING_SEED_LIMIT} (default: 0)",
    )
    p.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="override n_timesteps; with --resume it may only extend the run "
        "(default: the YAML's n_timesteps)",
    )
    p.add_argument(
        "--env-kwargs",
        default=None,
        help="env constructor arguments, JSON or key=value,key=value (default: none)",
    )
    p.add_argument(
        "--run-dir",
        default=None,
        help="run folder (default: a fresh results/<algo>-seed<seed>_N, N one more than the "
        "highest there)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --run-dir (required) from its config.yml and newest valid "
        "checkpoint (default: off)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing run folder (only one that train.py wrote) (default: off)",
    )
    p.add_argument(
        "--randomize",
        action="store_true",
        help="domain randomisation: classes B-D, 10-30 m/s, +-20%% mass and "
        "stiffness (default: off)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: off)")
    p.add_argument(
        "--no-benchmark",
        action="store_true",
        help="train only, skip the validation-road benchmark afterwards (default: off)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help="override a hyperparameter (dotted keys, JSON values), e.g. "
        "pretrain.samples=2000; repeatable (default: none)",
    )
    _add_benchmark_flags(p, "validation")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description="MR damper control on MRQuarterCar-v0 with SB3. Without a command: train.",
    )
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    tr = sub.add_parser(
        "train", help="train a policy, then benchmark it on validation roads (default)"
    )
    _add_train_flags(parser)
    _add_train_flags(tr)

    ev = sub.add_parser("evaluate", help="standard benchmark of a saved or the shipped policy")
    ev.add_argument("--model", default=None, help=MODEL_HELP)
    ev.add_argument(
        "--out", default="results/evaluate", help="output folder (default: results/evaluate)"
    )
    _add_benchmark_flags(ev)
    ev.add_argument(
        "--bound",
        action="store_true",
        help="add the clairvoyant bound as a row and the share of the sky-hook -> bound gap "
        "closed as a column (minutes the first time; cached in results/oracle) (default: off)",
    )
    _add_mpc_flag(ev)

    bl = sub.add_parser("baselines", help="standard benchmark of the eight baselines alone")
    bl.add_argument(
        "--out", default="results/baselines", help="output folder (default: results/baselines)"
    )
    _add_benchmark_flags(bl)
    _add_mpc_flag(bl)
    bl.add_argument(
        "--bound",
        action="store_true",
        help="add the clairvoyant bound as a row and the share of the sky-hook -> bound gap "
        "closed as a column, as evaluate --bound (default: off)",
    )

    rp = sub.add_parser("report", help="figures and report (results/report/report.md)")
    rp.add_argument("--model", default=None, help=MODEL_HELP)
    rp.add_argument(
        "--out", default="results/report", help="output folder (default: results/report)"
    )
    rp.add_argument("--n-roads", type=int, default=20, help="evaluation roads (default: 20)")
    rp.add_argument(
        "--no-bound",
        action="store_true",
        help="leave out the clairvoyant bound (row, gap column, Pareto point); computing it "
        "takes minutes the first time, then it is read from results/oracle (default: off)",
    )
    rp.add_argument(
        "--curves",
        default="results/curves",
        metavar="DIR",
        help="folder of run folders whose learning_curve.csv the learning-curve figure plots "
        "(python -m benchmarks.learning_curves writes them) (default: results/curves)",
    )

    se = sub.add_parser(
        "seeds", help="train seeds 0..n-1 with one recipe, then benchmark every one of them"
    )
    se.add_argument("--n", type=int, default=10, help="number of seeds (default: 10)")
    se.add_argument("--first", type=int, default=0, help="first training seed (default: 0)")
    se.add_argument(
        "--jobs", type=int, default=None, help="trainings at once (default: one per CPU)"
    )
    se.add_argument(
        "--out",
        default=None,
        help="folder of the runs (default: a fresh results/seeds-<algo>_N)",
    )
    se.add_argument(
        "--validation",
        action="store_true",
        help="benchmark on the validation roads (seeds 2000+), to choose a recipe, instead of "
        "the evaluation roads (default: off)",
    )
    se.add_argument(
        "--no-train",
        action="store_true",
        help="benchmark the seed runs already in --out (required) instead of training "
        "(default: off)",
    )
    for flag in ("--algo", "--conf-file", "--timesteps", "--env-kwargs", "--set"):
        se._add_action(next(a for a in tr._actions if flag in a.option_strings))
    _add_benchmark_flags(se)

    tu = sub.add_parser("tune", help="Optuna search over PPO hyperparameters and reward weights")
    tu.add_argument("--trials", type=int, default=20, help="trials this worker runs (default: 20)")
    tu.add_argument(
        "--storage",
        default="sqlite:///results/optuna.db",
        help="SQLAlchemy URL; point several workers or machines at one "
        "postgresql://user:password@host/db to share the study "
        "(default: sqlite:///results/optuna.db)",
    )
    tu.add_argument(
        "--study-name",
        default="mrquartercar-ppo",
        help="study to create or join (default: mrquartercar-ppo)",
    )
    tu.add_argument(
        "--trial-timesteps",
        type=int,
        default=300_000,
        help="training steps per trial (default: 300000)",
    )
    tu.add_argument(
        "--seed",
        type=int,
        default=0,
        help="base training seed; trial k trains with seed + k, wrapped so that its cars stay "
        f"below {seeds.TRAINING_SEED_LIMIT} (default: 0)",
    )
    tu.add_argument(
        "--sampler-seed",
        type=int,
        default=None,
        help="TPE sampler seed of this worker, recorded in each trial (default: "
        "drawn at random, so that workers explore different points)",
    )
    tu.add_argument(
        "--n-roads",
        type=int,
        default=20,
        help=f"validation roads per trial, seeds {seeds.VALIDATION_SEED}+ (default: 20)",
    )
    tu.add_argument(
        "--env-kwargs", default=None, help="fixed env arguments for every trial (default: none)"
    )
    tu.add_argument(
        "--set",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help="fix a hyperparameter for every trial, over the sampled ones; "
        "repeatable (default: none)",
    )

    ex = sub.add_parser("export", help="ONNX graph: raw observations -> yield force (N)")
    ex.add_argument("--model", default=None, help=MODEL_HELP)
    ex.add_argument(
        "--out", default="policy.onnx", help="ONNX file to write (default: policy.onnx)"
    )
    ex.add_argument(
        "--horizon-ms",
        type=float,
        default=0.0,
        help="act on the observation predicted this far ahead, ms (agents.compensation."
        "StatePredictor; 6 for the shipped generalist on a damper that responds late; "
        "default: 0, none)",
    )
    ex.add_argument(
        "--no-check",
        action="store_true",
        help="skip the onnxruntime-vs-predict check and latency timing (default: off)",
    )
    return parser


def _teacher_of(run_dir: Path | None) -> dict[str, Any]:
    """The behaviour-cloning teacher of a run, as an extra benchmark row, so every table
    shows what the learned policy started from."""
    import yaml

    from .cloning import make_teacher
    from .runs import PRETRAINED_DIR

    cfg_path = (run_dir or PRETRAINED_DIR / "generalist") / "config.yml"
    if not cfg_path.exists():
        return {}
    pre = (yaml.safe_load(cfg_path.read_text()) or {}).get("pretrain") or {}
    if not pre:
        return {}
    return {"bc_teacher": make_teacher(pre["teacher"], dict(pre.get("teacher_kwargs") or {}))}


def _benchmark(policy, name: str, out_dir: Path, args, roads: str, extra, extend=None) -> None:
    """The benchmark tables of ``policy`` as ``name`` among the baselines and ``extra``."""
    from .evaluate import all_baselines, benchmark

    policies = {**all_baselines(), **extra, name: policy}
    benchmark(policies, name, out_dir, args.n_roads, not args.no_robustness, roads, extend)


def _positive(name: str, value: int | None) -> None:
    if value is not None and value < 1:
        raise UserError(f"{name} must be >= 1, got {value}")


def _overrides(algo: str, items: list[tuple[list[str], Any]], conf=None) -> dict[str, Any]:
    """Top-level hyperparameter overrides from ``--set a.b=value`` (nested keys merged into
    the YAML entry)."""
    from .config import load_hyperparams

    base = load_hyperparams(algo, path=conf)
    out: dict[str, Any] = {}
    for path, value in items:
        top = path[0]
        if top not in out:
            out[top] = base.get(top) if len(path) > 1 else None
        if len(path) == 1:
            out[top] = value
            continue
        if out[top] is not None and not isinstance(out[top], dict):
            raise UserError(f"--set {'.'.join(path)}: {top!r} is not a mapping")
        node = out[top] = dict(out[top] or {})
        for part in path[1:-1]:
            node[part] = dict(node.get(part) or {})
            node = node[part]
        node[path[-1]] = value
    return out


def _nested(items: list[tuple[list[str], Any]]) -> dict[str, Any]:
    """``--set`` items as a nested mapping of exactly the keys given (no YAML defaults), for
    values fixed over what a tuning trial samples."""
    out: dict[str, Any] = {}
    for path, value in items:
        node = out
        for part in path[:-1]:
            if not isinstance(node.get(part, {}), dict):
                raise UserError(f"--set {'.'.join(path)}: {part!r} is not a mapping")
            node = node.setdefault(part, {})
        node[path[-1]] = value
    return out


def _train(args) -> int:
    from .config import load_run_config, resolve_config
    from .runs import fresh_run_dir
    from .training import train

    sets = parse_set(args.set)
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    _positive("--timesteps", args.timesteps)
    _positive("--n-roads", args.n_roads)
    algo = args.algo or "ppo"
    seed = 0 if args.seed is None else args.seed
    if args.resume and args.overwrite:
        raise UserError("--resume and --overwrite exclude each other")
    if args.resume and args.run_dir is None:
        raise UserError("--resume needs --run-dir, the run folder to continue")
    if args.overwrite and args.run_dir is None:
        raise UserError("--overwrite needs --run-dir (without it each run gets a fresh folder)")
    if not args.no_benchmark:  # before training: a bad --n-roads must not cost a run
        seeds.check("validation", seeds.VALIDATION_SEED, args.n_roads, name="--n-roads")
    if args.resume:
        run_dir = Path(args.run_dir)
        given = [
            flag
            for flag, on in (
                ("--set", sets),
                ("--env-kwargs", env_kwargs),
                ("--randomize", args.randomize),
            )
            if on
        ]
        if given:
            raise UserError(
                f"--resume continues the run's own {run_dir}/config.yml; only --timesteps "
                f"(to extend n_timesteps) may change it, not {', '.join(given)}"
            )
        config = load_run_config(run_dir)
        for flag, mine, theirs in (
            ("--algo", args.algo, config["algo"]),
            ("--seed", args.seed, config["seed"]),
        ):
            if mine is not None and mine != theirs:
                raise UserError(f"{flag} {mine} differs from {run_dir}/config.yml ({theirs})")
        if args.timesteps is not None:
            if args.timesteps < config["n_timesteps"]:
                raise UserError(
                    f"--timesteps {args.timesteps} is below the run's n_timesteps "
                    f"{config['n_timesteps']}; with --resume it may only extend the run"
                )
            if args.timesteps > config["n_timesteps"]:
                print(
                    f"--timesteps extends n_timesteps {config['n_timesteps']} -> {args.timesteps}"
                )
                config["n_timesteps"] = args.timesteps
        print(
            f"resuming {run_dir} with its config.yml ({config['algo']}, seed "
            f"{config['seed']}, {config['n_timesteps']} steps)"
        )
    else:
        overrides = _overrides(algo, sets, args.conf_file)
        if args.randomize:
            overrides["randomize"] = True
        config = resolve_config(
            algo, seed, args.timesteps, env_kwargs, overrides, conf=args.conf_file
        )
        run_dir = Path(args.run_dir or fresh_run_dir(f"results/{algo}-seed{seed}"))
        print(f"training {algo} for {config['n_timesteps']} steps into {run_dir}")
    start = time.perf_counter()
    policy, seconds = train(
        config,
        run_dir,
        resume=args.resume,
        overwrite=args.overwrite,
        progress_bar=not args.no_progress,
    )
    print(f"trained in {seconds:.0f} s")
    kept = run_dir / "best" / "selected.json"
    if config.get("keep_best") and kept.is_file():
        from .runs import load_policy

        policy = load_policy(run_dir / "best")
        print(
            f"kept {run_dir}/best: the evaluation at {json.loads(kept.read_text())['timesteps']} "
            "steps (the best on the validation roads of the learning curve)"
        )
    if not args.no_benchmark:
        _benchmark(policy, config["algo"], run_dir, args, "validation", _teacher_of(run_dir))
    print(f"\nresults in {run_dir}/ (total {time.perf_counter() - start:.0f} s)")
    return 0


def _load(model: str | None):
    """``--model``: a run folder, a shipped policy's name, or (``None``) the generalist."""
    from .runs import SHIPPED, load_policy, load_pretrained
    from .training import one_torch_thread

    one_torch_thread()
    if model is None or model in SHIPPED:
        return load_pretrained(model or "generalist")
    return load_policy(model)


def _evaluate(args) -> int:
    _positive("--n-roads", args.n_roads)
    policy = _load(args.model)  # first: a bad --model leaves no output folder
    out = Path(args.out)
    model_dir = None if args.model is None else Path(args.model)
    extend = _bound_extend(args)
    extra = {**_teacher_of(model_dir), **_mpc_rows(args)}
    _benchmark(policy, "learned", out, args, "evaluation", extra, extend)
    print(f"\nresults in {out}/")
    return 0


def _bound_extend(args):
    """``benchmark``'s ``extend`` that adds the clairvoyant bound's row (``--bound``)."""
    if not args.bound:
        return None
    from .evaluate import BENCHMARK_METRICS
    from .oracle import GAP_COLUMN, bound, bound_rows

    def extend(rows):
        return bound_rows(rows, bound(args.n_roads)), {**BENCHMARK_METRICS, **GAP_COLUMN}

    return extend


def _baselines(args) -> int:
    from .evaluate import all_baselines, benchmark

    _positive("--n-roads", args.n_roads)
    start = time.perf_counter()
    policies = {**all_baselines(), **_mpc_rows(args)}
    robust = not args.no_robustness
    benchmark(policies, None, args.out, args.n_roads, robust, extend=_bound_extend(args))
    print(f"\nresults in {args.out}/ ({time.perf_counter() - start:.1f} s)")
    return 0


def _seeds(args) -> int:
    """Train ``--n`` seeds (subprocesses, ``--jobs`` at a time), then, with every training
    finished, benchmark each final policy on the evaluation roads."""
    from .config import resolve_config
    from .multiseed import run_seeds

    _positive("--n", args.n)
    _positive("--jobs", args.jobs)
    _positive("--timesteps", args.timesteps)
    _positive("--n-roads", args.n_roads)
    seed_list = list(range(args.first, args.first + args.n))
    seeds.check("training", args.first, args.n, name="--first")
    kind = "validation" if args.validation else "evaluation"
    seeds.check(kind, seeds.RANGES[kind][0], args.n_roads, name="--n-roads")
    algo = args.algo or "ppo"
    # the whole recipe checked here (the last seed has the highest cars), so that a mistake
    # costs no training and leaves no folder
    resolve_config(
        algo,
        seed_list[-1],
        args.timesteps,
        parse_env_kwargs(args.env_kwargs),
        _overrides(algo, parse_set(args.set), args.conf_file),
        conf=args.conf_file,
    )
    train_args = ["--algo", algo]
    if args.conf_file:
        train_args += ["--conf-file", args.conf_file]
    if args.timesteps:
        train_args += ["--timesteps", str(args.timesteps)]
    if args.env_kwargs:
        train_args += ["--env-kwargs", json.dumps(parse_env_kwargs(args.env_kwargs))]
    for item in args.set or []:
        train_args += ["--set", item]
    run_seeds(args.out, seed_list, algo, train_args, args.jobs, args.n_roads, kind, args.no_train)
    return 0


def _report(args) -> int:
    from .report import find_learning_curves, make_report

    _positive("--n-roads", args.n_roads)
    policy = _load(args.model)
    source = args.model or "shipped generalist (agents/pretrained/generalist)"
    curves = find_learning_curves(args.curves)
    if not curves:
        print(f"no learning_curve.csv under {args.curves}/: the report has no learning curve")
    # benchmarks.learning_curves leaves the bound on the curves' validation roads there
    summary = Path(args.curves) / "summary.json"
    bound = json.loads(summary.read_text()).get("bound_return") if summary.is_file() else None
    references = {} if bound is None else {"clairvoyant bound": bound}
    path = make_report(
        policy,
        args.out,
        n_roads=args.n_roads,
        source=source,
        bound=not args.no_bound,
        curves=curves,
        curve_references=references,
    )
    print(f"report written to {path}")
    return 0


def _tune(args) -> int:
    from .tuning import tune

    _positive("--trials", args.trials)
    _positive("--trial-timesteps", args.trial_timesteps)
    _positive("--n-roads", args.n_roads)
    fixed = _nested(parse_set(args.set))
    tune(
        args.trials,
        args.storage,
        args.study_name,
        args.trial_timesteps,
        args.seed,
        n_roads=args.n_roads,
        sampler_seed=args.sampler_seed,
        fixed=fixed,
        env_kwargs=parse_env_kwargs(args.env_kwargs),
    )
    return 0


def _export(args) -> int:
    from .export import check_export, export_onnx, n_obs, onnx_inputs

    out = Path(args.out)
    if out.suffix != ".onnx":
        raise UserError(f"--out must name a .onnx file, got {str(out)!r}")
    if not out.parent.is_dir():
        raise UserError(f"--out: folder {out.parent} does not exist")
    if not (math.isfinite(args.horizon_ms) and 0.0 <= args.horizon_ms <= 100.0):
        raise UserError(f"--horizon-ms must be in [0, 100], got {args.horizon_ms}")
    horizon = args.horizon_ms * 1e-3
    policy = _load(args.model)
    export_onnx(policy, out, horizon=horizon)
    import numpy as np

    inputs = onnx_inputs(policy, np.zeros((1, n_obs(policy))))
    shapes = ", ".join(f"{k} (batch x {v.shape[1]})" for k, v in inputs.items())
    ahead = f", acting {args.horizon_ms:g} ms ahead" if horizon else ""
    print(f"wrote {out}: {shapes}, float32 -> yield force (N){ahead}")
    if not args.no_check:
        report = check_export(policy, out, horizon=horizon)
        print(
            f"onnxruntime vs predict on {report['n_obs']} observations: max |diff| "
            f"{report['max_abs_diff_n']:.3g} N\n"
            f"latency per decision at batch 1 (median): onnxruntime "
            f"{report['onnxruntime_us']:.1f} us, numpy forward {report['numpy_us']:.1f} us, "
            f"SB3 predict {report['sb3_predict_us']:.1f} us; control period 5000 us"
        )
    return 0


def _check_options(parser: argparse.ArgumentParser, argv: Sequence[str]) -> None:
    """Name an unknown option before argparse does: with a value after it, argparse would
    otherwise report the value as an invalid command instead."""
    import difflib
    import re

    commands = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            commands = action.choices
    command = next((a for a in argv if a in commands), None)
    target = commands[command] if command else parser
    known = [s for action in target._actions for s in action.option_strings]
    for token in argv:
        if token == "--":
            break
        if not token.startswith("-") or re.fullmatch(r"-\d+(\.\d*)?(e-?\d+)?", token):
            continue
        name = token.split("=", 1)[0]
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            target.error(
                f"unrecognized option {name}{hint}; options are never abbreviated; "
                f"accepted: {' '.join(sorted(set(known)))}"
            )


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    _check_options(parser, argv)
    args = parser.parse_args(argv)
    command = args.command or "train"
    handler = {
        "train": _train,
        "evaluate": _evaluate,
        "baselines": _baselines,
        "report": _report,
        "seeds": _seeds,
        "tune": _tune,
        "export": _export,
    }[command]
    try:
        return handler(args)
    except UserError as e:
        message = str(e)
    print(f"{PROG} {command}: error: {' '.join(message.split())}", file=sys.stderr)
    return EXIT_USAGE
