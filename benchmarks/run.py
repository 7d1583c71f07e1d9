"""`make bench`: every figure of issue 6 in one run, each in its own process, side by side.

Figures: batch (benchmarks.batch), graph with its peak memory (benchmarks.graph), the
transport floor on both executors (benchmarks.floor) and the real-time timer error on both
(benchmarks.realtime). Printed as figures and ratios; written to
benchmarks/results/<UTC timestamp>.json and benchmarks/results/latest.json.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from benchmarks._common import EXECUTOR_KINDS, BenchmarkError
from mbc_plant.ros_domain import claim_domain_id

RESULTS_DIR = Path(__file__).resolve().parent / "results"
QUICK_GRAPH_TRIALS = 6
TOP_KEYS = ("created_utc", "machine", "options", "batch", "graph", "floor", "realtime",
            "ratios", "targets")


def _module(name: str, *args: str, timeout_s: float) -> dict[str, Any]:
    """Run `python -m benchmarks.<name> args` and parse its one JSON line."""
    cmd = [sys.executable, "-m", f"benchmarks.{name}", *args]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s,
                          cwd=Path(__file__).resolve().parent.parent, check=False)
    if done.returncode != 0:
        raise BenchmarkError(f"{' '.join(cmd)} exited {done.returncode}:\n{done.stderr[-3000:]}")
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else a / b


def collect(args: argparse.Namespace, domain_id: int) -> dict[str, Any]:
    d = ["--domain-id", str(domain_id)]
    graph_trials = args.graph_trials if args.graph_trials is not None else (
        QUICK_GRAPH_TRIALS if args.quick else 0)
    out: dict[str, Any] = {
        "created_utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "platform": platform.platform()},
        "options": {"quick": args.quick, "graph_trials": graph_trials or "all",
                    "batch_trials": args.batch_trials or "all", "floor_ticks": args.floor_ticks,
                    "rt_seconds": args.rt_seconds},
    }
    print("batch ...", file=sys.stderr, flush=True)
    out["batch"] = _module("batch", "--trials", str(args.batch_trials), timeout_s=600)
    print("graph ...", file=sys.stderr, flush=True)
    out["graph"] = _module("graph", "--trials", str(graph_trials), *d, timeout_s=3600)
    out["floor"] = {}
    out["realtime"] = {}
    for kind in EXECUTOR_KINDS:
        print(f"floor ({kind}) ...", file=sys.stderr, flush=True)
        out["floor"][kind] = _module("floor", "--ticks", str(args.floor_ticks),
                                     "--executor", kind, *d, timeout_s=600)
        print(f"realtime ({kind}) ...", file=sys.stderr, flush=True)
        out["realtime"][kind] = _module("realtime", "--seconds", str(args.rt_seconds),
                                        "--executor", kind, *d, timeout_s=600 + args.rt_seconds)
    graph, batch, floor = out["graph"], out["batch"], out["floor"]
    graph_floor = floor[graph["executor"]]["us_per_tick"]
    batch_us = batch["wall_s"] / (batch["simulated_s"] * 1000.0) * 1e6 if batch[
        "simulated_s"] else None
    out["ratios"] = {
        "graph_over_floor": _ratio(graph["us_per_tick"], graph_floor),
        "graph_over_batch_per_tick": _ratio(graph["us_per_tick"], batch_us),
        "floor_single_over_events": _ratio(floor["single"]["us_per_tick"],
                                           floor["events"]["us_per_tick"]),
        "batch_sim_rate_over_graph": _ratio(batch["sim_s_per_wall_s"],
                                            graph["real_time_factor"]),
        "batch_us_per_tick": batch_us,
    }
    full_graph = not graph_trials
    rt_events = out["realtime"]["events"]
    out["targets"] = {
        "batch_full_le_2s": (batch["wall_s"] <= 2.0) if not args.batch_trials else None,
        "graph_full_le_60s": (graph["wall_s"] <= 60.0) if full_graph else None,
        "graph_over_floor_le_1_3": (out["ratios"]["graph_over_floor"] or 1e9) <= 1.3,
        "graph_peak_rss_le_400mb": graph["peak_rss_mb"] <= 400.0,
        "realtime_p99_le_0_5ms": rt_events["error_p99_ms"] <= 0.5,
    }
    return out


def render(res: dict[str, Any]) -> str:
    b, g, f, r, q = res["batch"], res["graph"], res["floor"], res["realtime"], res["ratios"]
    opts = res["options"]
    lines = [f"mbc-rig benchmarks {res['created_utc']} ({res['machine']['cpus']} CPUs, "
             f"Python {res['machine']['python']})"]
    lines.append(f"batch   {b['trials']} trials ({b['feasible_trials']} feasible"
                 f"{'' if opts['batch_trials'] == 'all' else ', SUBSET'}): "
                 f"wall {b['wall_s']:.2f} s, {b['simulated_s']:.0f} simulated s, "
                 f"{b['sim_s_per_wall_s']:.0f} sim s / wall s, "
                 f"{q['batch_us_per_tick']:.2f} µs per tick")
    subset = "" if opts["graph_trials"] == "all" else (
        f", SUBSET: first {opts['graph_trials']} trials"
        f"{' (--quick)' if opts['quick'] else ''}")
    lines.append(f"graph   {g['trials']} trials ({g['ok_trials']} ok{subset}), executor "
                 f"{g['executor']} (run_graph_sweep has no executor choice): wall "
                 f"{g['wall_s']:.1f} s, {g['us_per_tick'] or float('nan'):.1f} µs per tick, "
                 f"real-time factor {g['real_time_factor'] or float('nan'):.2f}, "
                 f"peak RSS {g['peak_rss_mb']:.0f} MB")
    for kind in EXECUTOR_KINDS:
        lines.append(f"floor   {kind:6s} {f[kind]['ticks']} ticks: "
                     f"{f[kind]['us_per_tick']:.1f} µs per tick")
    for kind in EXECUTOR_KINDS:
        lines.append(f"rt 1kHz {kind:6s} {r[kind]['seconds']:g} s, {r[kind]['callbacks']}/"
                     f"{r[kind]['expected_callbacks']} callbacks: period error median "
                     f"{r[kind]['error_median_ms']:.3f} ms, p99 {r[kind]['error_p99_ms']:.3f} "
                     f"ms, max {r[kind]['error_max_ms']:.3f} ms")

    def fmt(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.2f}×"
    lines.append(f"ratios  graph/floor({g['executor']}) {fmt(q['graph_over_floor'])}, "
                 f"graph/batch per tick {fmt(q['graph_over_batch_per_tick'])}, "
                 f"batch/graph simulated rate {fmt(q['batch_sim_rate_over_graph'])}, "
                 f"floor single/events {fmt(q['floor_single_over_events'])}")
    lines.append("targets " + ", ".join(
        f"{k} {'n/a (subset)' if v is None else ('OK' if v else 'MISSED')}"
        for k, v in res["targets"].items()))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help=f"graph: the first {QUICK_GRAPH_TRIALS} trials only")
    parser.add_argument("--graph-trials", type=int, default=None,
                        help="graph: the first N trials (0: all; overrides --quick)")
    parser.add_argument("--batch-trials", type=int, default=0,
                        help="batch: the first N trials (0: all, the default)")
    parser.add_argument("--floor-ticks", type=int, default=20_000)
    parser.add_argument("--rt-seconds", type=float, default=10.0)
    parser.add_argument("--output-dir", type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    claim = claim_domain_id()
    try:
        res = collect(args, claim.domain_id)
    finally:
        claim.release()
    print(render(res))
    args.output_dir.mkdir(parents=True, exist_ok=True)
    stamp = res["created_utc"].replace("-", "").replace(":", "")
    text = json.dumps(res, indent=2, sort_keys=True) + "\n"
    (args.output_dir / f"{stamp}.json").write_text(text)
    (args.output_dir / "latest.json").write_text(text)
    print(f"results: {args.output_dir / f'{stamp}.json'} (and latest.json)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
