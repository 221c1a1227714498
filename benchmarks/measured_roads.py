"""Every quarter-car baseline (and the shipped generalist) on measured roads and events, with
the clairvoyant bound on each.

Scenarios (``mr_suspension_env.roads``): the Belgian block passage at 10, 15 and 20 m/s (2 s
lead-in, the 10 m surface, 3 s run-out: the episode is the passage), the looped Belgian block
at 20 m/s (10 s; measured after its 2 s lead-in), and the speed hump, pothole, kerb and level
crossing at 8 and 14 m/s (about 30 and 50 km/h). One car per scenario, seed 0 (the roads are
deterministic; the seed only feeds unused streams).

Per run: peak body acceleration (m/s^2), peak suspension travel ``|x2 - x1|`` (m), the
smallest wheel load relative to static (``1 + min(tire_load) / static``: the env's dynamic
``tire_load`` is negative where the tire unloads; 0 or below is lift-off, which the linear
tire model does not enforce (it pulls the wheel down), so the time spent there is
reported), ISO 2631-1 Wk-weighted RMS body acceleration (m/s^2) and the vibration dose value
(VDV, m/s^1.75).

The clairvoyant bound (``agents.evaluation.oracle``: L-BFGS-B on the differentiable car from
the baselines' own force sequences, the env's reward as the cost, the result replayed in the
env) is optimised over all scenarios in one batch: each is padded with level road to the
longest (padding at rest costs nothing) and its forces are cut back to its own length to be
replayed. Per scenario the cheapest replayed candidate is kept, a baseline's own among them.
It minimises the env's reward (comfort, road holding and travel, weighted 1 each), not the
peaks: a controller may beat it on one peak.

    python -m benchmarks.measured_roads [--no-bound] [--no-generalist] [--json PATH]
    python -m benchmarks.measured_roads --figure docs/figures/belgian_block.png   # figure only
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import torch

from agents import EVAL_SEED, all_baselines, evaluate, load_pretrained
from agents.evaluation.episodes import run_episode
from agents.evaluation.oracle import DEFAULT_SETTINGS, ReplayPolicy, TorchCar, _optimise
from mr_suspension_env import EnvConfig, metrics, roads
from mr_suspension_env.params import QuarterCarParams
from mr_suspension_env.simulator import Simulator

CONTROL_DT = 0.005
LOOP_SECONDS, LOOP_SKIP = 10.0, 2.0
EVENTS = ("speed_bump", "pothole", "kerb", "level_crossing")
EVENT_SPEEDS = (8.0, 14.0)
BLOCK_SPEEDS = (10.0, 15.0, 20.0)
COLUMNS = (
    ("peak_body_acc", "peak acc m/s2", "{:7.2f}"),
    ("peak_travel_mm", "peak travel mm", "{:6.1f}"),
    ("min_load", "min load /static", "{:6.3f}"),
    ("lift_off_ms", "lift-off ms", "{:5.0f}"),
    ("rms_wk", "a_w m/s2", "{:6.3f}"),
    ("vdv", "VDV m/s1.75", "{:6.3f}"),
)


def scenarios() -> list[dict]:
    """The scenarios, each ``{"name", "road", "speed", "env"}`` with the env keywords."""
    out = []
    for road, speed in [("belgian_block", v) for v in BLOCK_SPEEDS] + [
        (e, v) for e in EVENTS for v in EVENT_SPEEDS
    ]:
        length = roads.named_road(road, speed).length
        periods = math.floor(length / (speed * CONTROL_DT) + 1e-9)
        env = {"road": road, "speed": speed, "episode_seconds": periods * CONTROL_DT}
        out.append(
            {"name": f"{road} {speed:g}", "road": road, "speed": speed, "env": env, "skip": 0}
        )
    loop = {"road": "belgian_block_loop", "speed": 20.0, "episode_seconds": LOOP_SECONDS}
    skip = round(LOOP_SKIP / CONTROL_DT)
    out.insert(
        3,
        {
            "name": "belgian_block_loop 20",
            "road": loop["road"],
            "speed": 20.0,
            "env": loop,
            "skip": skip,
        },
    )
    return out


def measures(tr: dict, skip: int = 0, params: QuarterCarParams | None = None) -> dict:
    """The table's measures of a one-car :func:`run_episode` trace, from period ``skip`` on."""
    static = (params or QuarterCarParams()).static_tire_load
    acc, travel, load = (tr[k][0, skip:] for k in ("body_acc", "susp_defl", "tire_load"))
    fs = 1.0 / tr["control_dt"]
    wheel = 1.0 + load / static
    return {
        "peak_body_acc": float(np.max(np.abs(acc))),
        "peak_travel_mm": 1000.0 * float(np.max(np.abs(travel))),
        "min_load": float(wheel.min()),
        "lift_off_ms": 1000.0 * tr["control_dt"] * int(np.sum(wheel <= 0.0)),
        "rms_wk": float(metrics.wk_rms(acc, fs)),
        "vdv": float(metrics.vdv(acc, fs)),
        "cost": float(-tr["reward"][0].sum()),
    }


def policies(generalist: bool) -> dict:
    out = dict(all_baselines())
    if generalist:
        out["generalist"] = load_pretrained("generalist")
    return out


def clairvoyant(cases: list[dict], own: dict[str, list[np.ndarray]]) -> list[dict]:
    """The bound's trace of each scenario (see the module docstring); ``own[name]`` the
    baselines' force sequences, one per scenario."""
    config = EnvConfig(**cases[0]["env"])
    n_sub = config.n_sub
    steps = [EnvConfig(**c["env"]).n_steps for c in cases]
    longest = max(steps)
    roads_, x0 = [], []
    for c, n in zip(cases, steps, strict=True):
        sim = Simulator(1, EnvConfig(**c["env"]), ahead=n * n_sub)
        sim.reset(np.arange(1))
        road = sim.ring[: n * n_sub + 1, 0]
        roads_.append(np.r_[road, np.full((longest - n) * n_sub, road[-1])])
        x0.append(sim.state[0].copy())
    road, x0 = np.stack(roads_), np.stack(x0)

    def padded(forces):
        return np.stack([np.r_[f, np.zeros(longest - f.size)] for f in forces])

    starts = np.stack([padded(own[s]) for s in DEFAULT_SETTINGS["starts"]])
    torch.set_num_threads(1)
    stages, _ = _optimise(
        TorchCar(config), x0, road, starts, DEFAULT_SETTINGS, lambda f: np.zeros(len(cases))
    )
    fmax = config.params.max_yield_force
    traces = []
    for k, (c, n) in enumerate(zip(cases, steps, strict=True)):
        candidates = [f[k] for f in own.values()]
        candidates += [np.clip(s[j, k, :n], 0.0, fmax) for s in stages for j in range(len(s))]
        runs = [run_episode(ReplayPolicy(f[None, :]), 1, 0, **c["env"]) for f in candidates]
        traces.append(min(runs, key=lambda tr: -tr["reward"].sum()))
    return traces


def iso_ranking(pols: dict, n_roads: int) -> dict[str, dict[str, float]]:
    """Wk-weighted RMS body acceleration and cost (``-return``) of each policy on the standard
    ISO benchmark (class C, 20 m/s, ``n_roads`` roads from ``EVAL_SEED``)."""
    out = {}
    for name, p in pols.items():
        r = evaluate(p, n_roads, EVAL_SEED)
        out[name] = {"rms_wk": r["rms_body_acc_wk"], "cost": -r["mean_return"]}
    return out


def spearman(a: list[float], b: list[float]) -> float:
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def markdown_table(rows: dict[str, dict]) -> str:
    """One scenario's results as the Markdown table ``docs/roads.md`` prints."""
    head = "| policy | " + " | ".join(label for _, label, _ in COLUMNS) + " |"
    lines = [head, "|---" * (len(COLUMNS) + 1) + "|"]
    for name, row in rows.items():
        lines.append(
            f"| {name} | " + " | ".join(fmt.format(row[k]).strip() for k, _, fmt in COLUMNS) + " |"
        )
    return "\n".join(lines)


def figure(path: str) -> None:
    """The Belgian block's wheel tracks and their spatial PSD against the ISO 8608 classes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import scipy.signal

    from mr_suspension_env.road import iso8608_psd

    bb = roads.belgian_block()
    u = 730.0 + bb.distance
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8))
    for v, colour in zip(roads.registry.BELGIAN_BLOCK_TRACKS, ("C0", "C3"), strict=True):
        h = bb.track(v)
        ax1.plot(u, 1000 * h, colour, lw=0.8, label=f"v = {v:+.2f} m")
        n, g = scipy.signal.welch(h, fs=1.0 / bb.spacing, nperseg=256)
        ax2.loglog(n[1:], g[1:], colour, label=f"v = {v:+.2f} m")
    ax1.set(xlabel="u along the road (m)", ylabel="height, detrended (mm)")
    ax1.legend(loc="upper right", fontsize=8)
    n = np.logspace(-1, np.log10(50), 50)
    for cls in "ABCDEF":
        ax2.loglog(n, iso8608_psd(n, cls), "k", lw=0.6, alpha=0.5)
        ax2.text(0.105, iso8608_psd(0.1, cls) * 1.1, cls, fontsize=8)
    ax2.set(xlabel="spatial frequency n (cycles/m)", ylabel="Gd(n) (m^3)", xlim=(0.1, 50))
    ax2.legend(loc="lower left", fontsize=8)
    fig.suptitle("Belgian block (ASAM OpenCRG): wheel tracks and PSD against ISO 8608 classes")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--no-bound", action="store_true", help="skip the clairvoyant bound")
    parser.add_argument("--no-generalist", action="store_true")
    parser.add_argument("--iso-roads", type=int, default=20, help="ISO roads for the ranking")
    parser.add_argument("--json", help="write the results here")
    parser.add_argument("--figure", help="draw the Belgian block figure to this path and stop")
    parser.add_argument("--markdown", help="write the tables as Markdown here")
    args = parser.parse_args(argv)
    if args.figure:
        figure(args.figure)
        return
    t0 = time.perf_counter()
    torch.set_num_threads(1)
    pols = policies(not args.no_generalist)
    cases = scenarios()
    results: dict[str, dict[str, dict]] = {}
    own: dict[str, list[np.ndarray]] = {name: [] for name in all_baselines()}
    for c in cases:
        results[c["name"]] = {}
        for name, p in pols.items():
            tr = run_episode(p, 1, 0, **c["env"])
            results[c["name"]][name] = measures(tr, c["skip"])
            if name in own:
                own[name].append(tr["commanded_yield_force"][0])
    print(f"controllers: {time.perf_counter() - t0:.0f} s", flush=True)
    if not args.no_bound:
        t1 = time.perf_counter()
        for c, tr in zip(cases, clairvoyant(cases, own), strict=True):
            results[c["name"]]["bound"] = measures(tr, c["skip"])
        print(f"bound: {time.perf_counter() - t1:.0f} s", flush=True)
    iso = iso_ranking(pols, args.iso_roads)
    print(f"ISO benchmark: {time.perf_counter() - t0:.0f} s", flush=True)
    for c in cases:
        print(f"\n{c['name']} m/s ({c['env']['episode_seconds']:g} s)")
        print(f"  {'policy':14s}" + "".join(f"{label:>18s}" for _, label, _ in COLUMNS))
        for name, row in results[c["name"]].items():
            cells = "".join(f"{fmt.format(row[k]):>18s}" for k, _, fmt in COLUMNS)
            print(f"  {name:14s}{cells}")
    loop = results["belgian_block_loop 20"]
    names = list(pols)
    rho = {}
    for key, what in (("rms_wk", "Wk-weighted RMS body acceleration"), ("cost", "cost")):
        on_iso = sorted(names, key=lambda n, key=key: iso[n][key])
        on_loop = sorted(names, key=lambda n, key=key: loop[n][key])
        rho[key] = spearman([iso[n][key] for n in names], [loop[n][key] for n in names])
        print(f"\nranking by {what} (best first):")
        print("  ISO 8608 class C, 20 m/s:   ", ", ".join(on_iso))
        print("  Belgian block loop, 20 m/s: ", ", ".join(on_loop))
        print(f"  Spearman rank correlation {rho[key]:.2f}")
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    if args.markdown:
        with open(args.markdown, "w") as f:
            for c in cases:
                f.write(f"### {c['name']} m/s\n\n{markdown_table(results[c['name']])}\n\n")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"results": results, "iso": iso, "spearman": rho}, f, indent=1)


if __name__ == "__main__":
    main()
