"""`make bench`: every figure of issue 6 in one run, each in its own process, side by side.

Figures: batch (benchmarks.batch); graph (benchmarks.graph: jobs=1, the sweep's default
executor, the per-tick cost compared with the floor) with its peak memory; graph_jobs (the
same trials with jobs=2 worker processes: wall time, µs per tick, real-time factor, peak RSS
summed over the parent and its workers), repeated JOBS_REPETITIONS times as graph_jobs_spread
(min / median / max wall: the 60 s and 45 s targets are judged on the median); analyze
(benchmarks.analyze: `analyze` and `analyze --report` of the bags graph_jobs wrote); identify
(benchmarks.identify: `identify` of the same bags); bag_writer
(benchmarks.bag_writer: the first of those bags written again by the rig's encoders and writer
and by the mcap package's mcap_ros2 / mcap writers, µs per message and the ratios);
graph_spread (SPREAD_REPETITIONS repetitions of the quick graph figure, the first
QUICK_GRAPH_TRIALS trials: min / median / max µs per tick, so a target is judged on the
median; with --quick the graph figure is the first of them); graph_paired (each of those
repetitions followed at once by a raw floor run on each of rclpy's two executors, and the
repetition's ratio to the lower of that pair: the host here has slow phases of tens of
seconds that no guest counter shows, which move a graph run and a floor run minutes apart
by different factors; a pair shares its phase); graph_executors (the first
EXECUTOR_TRIALS trials through the same graph on each executor: DrainingExecutor,
EventsExecutor, SingleThreadedExecutor); the transport floor on each executor
(benchmarks.floor), FLOOR_REPETITIONS times each: ``floor`` holds the run with the median raw
figure, floor_spread the min / median / max (the SingleThreadedExecutor's floor alone moved
between 63 and 107 µs per tick in six runs of one quiet hour, so a ratio to one run of it
says little); and the real-time timer error on each (benchmarks.realtime). The graph's
ratio to the lowest (median) raw floor of rclpy's own two executors (issue 16) is printed
beside the others. Printed as figures and ratios; written to benchmarks/results/<UTC timestamp>.json
and benchmarks/results/latest.json.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from benchmarks._common import EXECUTOR_KINDS, ROS_FLOOR_KINDS, BenchmarkError
from benchmarks.bag_writer import REPETITIONS

RESULTS_DIR = Path(__file__).resolve().parent / "results"
QUICK_GRAPH_TRIALS = 6
SPREAD_REPETITIONS = 3
"""graph_spread: repetitions of the quick graph figure (min / median / max)."""
EXECUTOR_TRIALS = 8
"""graph_executors: the first 8 trials (both arms' first M1 trials), or fewer if the graph
figures run a smaller subset."""
JOBS = 2
"""graph_jobs: one worker per core of the 2-core development machine."""
JOBS_REPETITIONS = 3
"""graph_jobs: runs of the jobs=2 figure; the wall-time targets are judged on their median
(issue 16: one run's spread on this machine is several seconds)."""
FLOOR_REPETITIONS = 3
"""floor: runs on each executor; the ratios use the run with the median raw figure."""
TOP_KEYS = ("created_utc", "machine", "options", "batch", "graph", "graph_spread",
            "graph_paired", "graph_jobs",
            "graph_jobs_spread", "analyze", "identify", "bag_writer", "graph_executors", "floor",
            "floor_spread", "realtime", "ratios", "targets")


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


def median_run(runs: list[dict[str, Any]], key: str) -> dict[str, Any]:
    """The run whose ``key`` is the median of the runs' (the lower middle one of an even
    count): a whole run, so its other figures stay those of one run."""
    if not runs:
        raise BenchmarkError("the median run of no runs")
    return sorted(runs, key=lambda run: run[key])[(len(runs) - 1) // 2]


def spread(values: list[float]) -> dict[str, float]:
    """min, median and max of the values (one or more)."""
    if not values:
        raise BenchmarkError("a spread of no values")
    return {"min": min(values), "median": statistics.median(values), "max": max(values)}


def paired_ratios(graphs: list[dict[str, Any]], floors: list[dict[str, float]], *,
                  key: str) -> list[float]:
    """Each graph run's ``key`` over the lowest raw floor measured right after it (floors[i]:
    µs per tick by executor kind, rclpy's own two), one ratio per pair."""
    if len(graphs) != len(floors) or not graphs:
        raise BenchmarkError(f"{len(graphs)} graph runs and {len(floors)} floor pairs: need "
                             "one pair per run")
    return [graph[key] / min(floor[k] for k in ROS_FLOOR_KINDS)
            for graph, floor in zip(graphs, floors, strict=True)]


def lowest_floor(floor: dict[str, dict[str, Any]]) -> tuple[str, float]:
    """The executor of rclpy's own two (ROS_FLOOR_KINDS) with the lowest raw floor, and that
    floor in µs per tick: what issue 16's ≤ 1.3× target compares the graph with."""
    kind = min(ROS_FLOOR_KINDS, key=lambda k: floor[k]["us_per_tick"])
    return kind, floor[kind]["us_per_tick"]


def collect(args: argparse.Namespace) -> dict[str, Any]:
    d: list[str] = []  # every figure on private contexts, like the sweep (no domain)
    graph_trials = args.graph_trials if args.graph_trials is not None else (
        QUICK_GRAPH_TRIALS if args.quick else 0)
    executor_trials = args.executor_trials if args.executor_trials is not None else (
        min(EXECUTOR_TRIALS, graph_trials) if graph_trials else EXECUTOR_TRIALS)
    spread_trials = min(QUICK_GRAPH_TRIALS, graph_trials) if graph_trials else \
        QUICK_GRAPH_TRIALS
    out: dict[str, Any] = {
        "created_utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "platform": platform.platform()},
        "options": {"quick": args.quick, "graph_trials": graph_trials or "all",
                    "graph_jobs": JOBS, "executor_trials": executor_trials,
                    "spread_trials": spread_trials,
                    "spread_repetitions": args.spread_repetitions,
                    "jobs_repetitions": args.jobs_repetitions,
                    "batch_trials": args.batch_trials or "all", "floor_ticks": args.floor_ticks,
                    "floor_repetitions": args.floor_repetitions,
                    "rt_seconds": args.rt_seconds,
                    "bag_writer_repetitions": args.bag_writer_repetitions,
                    "bag_writer_messages": args.bag_writer_messages or "all"},
    }
    print("batch ...", file=sys.stderr, flush=True)
    out["batch"] = _module("batch", "--trials", str(args.batch_trials), timeout_s=600)
    print("graph ...", file=sys.stderr, flush=True)
    out["graph"] = _module("graph", "--trials", str(graph_trials), *d, timeout_s=3600)
    # the quick figure repeated (the graph figure is the first when it is the quick one)
    runs = [out["graph"]] if graph_trials == spread_trials else []
    pair_floors: list[dict[str, float]] = []

    def pair_floor() -> None:
        print(f"floor pair ({', '.join(ROS_FLOOR_KINDS)}, raw) ...", file=sys.stderr,
              flush=True)
        pair_floors.append({kind: _module("floor", "--ticks", str(args.floor_ticks),
                                          "--executor", kind, "--raw-only", *d,
                                          timeout_s=600)["us_per_tick"]
                            for kind in ROS_FLOOR_KINDS})
    if runs:
        pair_floor()
    while len(runs) < args.spread_repetitions:
        print(f"graph spread ({len(runs) + 1} of {args.spread_repetitions}) ...",
              file=sys.stderr, flush=True)
        runs.append(_module("graph", "--trials", str(spread_trials), *d, timeout_s=3600))
        pair_floor()
    paired = {key: paired_ratios(runs, pair_floors, key=key)
              for key in ("us_per_tick", "trials_us_per_tick")}
    out["graph_paired"] = {
        "repetitions": len(runs), "floors_us_per_tick_runs": pair_floors,
        "over_lowest_runs": paired["us_per_tick"],
        "trials_over_lowest_runs": paired["trials_us_per_tick"],
        "over_lowest": spread(paired["us_per_tick"]),
        "trials_over_lowest": spread(paired["trials_us_per_tick"])}
    out["graph_spread"] = {
        "trials": spread_trials, "repetitions": len(runs), "executor": runs[0]["executor"],
        "us_per_tick_runs": [r["us_per_tick"] for r in runs],
        "cpu_us_per_tick_runs": [r["cpu_us_per_tick"] for r in runs],
        "us_per_tick": spread([r["us_per_tick"] for r in runs]),
        "cpu_us_per_tick": spread([r["cpu_us_per_tick"] for r in runs]),
        "setup_s": spread([r["setup_s"] for r in runs]),
        "trials_us_per_tick_runs": [r["trials_us_per_tick"] for r in runs],
        "trials_us_per_tick": spread([r["trials_us_per_tick"] for r in runs])}
    with tempfile.TemporaryDirectory(prefix="mbc-bench-sweep-") as sweep_dir:
        print(f"graph (jobs={JOBS}, 1 of {args.jobs_repetitions}) ...", file=sys.stderr,
              flush=True)
        out["graph_jobs"] = _module("graph", "--trials", str(graph_trials), "--jobs",
                                    str(JOBS), "--keep-bags", sweep_dir, *d, timeout_s=3600)
        jobs_runs = [out["graph_jobs"]]
        while len(jobs_runs) < args.jobs_repetitions:
            print(f"graph (jobs={JOBS}, {len(jobs_runs) + 1} of {args.jobs_repetitions}) ...",
                  file=sys.stderr, flush=True)
            jobs_runs.append(_module("graph", "--trials", str(graph_trials), "--jobs",
                                     str(JOBS), *d, timeout_s=3600))
        out["graph_jobs_spread"] = {
            "trials": out["graph_jobs"]["trials"], "repetitions": len(jobs_runs),
            "wall_s_runs": [r["wall_s"] for r in jobs_runs],
            "wall_s": spread([r["wall_s"] for r in jobs_runs]),
            "us_per_tick": spread([r["us_per_tick"] for r in jobs_runs])}
        print("analyze (the graph_jobs sweep's bags) ...", file=sys.stderr, flush=True)
        out["analyze"] = _module("analyze", "--sweep-dir", sweep_dir, timeout_s=3600)
        print("identify (the same bags) ...", file=sys.stderr, flush=True)
        out["identify"] = _module("identify", "--sweep-dir", sweep_dir, timeout_s=3600)
        print("bag writer (the first of those bags, both ways) ...", file=sys.stderr, flush=True)
        out["bag_writer"] = _module("bag_writer", "--bag", sweep_dir, "--repetitions",
                                    str(args.bag_writer_repetitions), "--messages",
                                    str(args.bag_writer_messages), timeout_s=1800)
    out["graph_executors"] = {}
    for kind in EXECUTOR_KINDS:
        print(f"graph executors ({kind}) ...", file=sys.stderr, flush=True)
        out["graph_executors"][kind] = _module("graph", "--trials", str(executor_trials),
                                               "--executor", kind, *d, timeout_s=3600)
    out["floor"], out["floor_spread"] = {}, {}
    out["realtime"] = {}
    for kind in EXECUTOR_KINDS:
        floor_runs = []
        for k in range(args.floor_repetitions):
            print(f"floor ({kind}, {k + 1} of {args.floor_repetitions}) ...", file=sys.stderr,
                  flush=True)
            floor_runs.append(_module("floor", "--ticks", str(args.floor_ticks),
                                      "--executor", kind, *d, timeout_s=600))
        out["floor"][kind] = median_run(floor_runs, "us_per_tick")
        out["floor_spread"][kind] = {
            "repetitions": len(floor_runs),
            "us_per_tick": spread([run["us_per_tick"] for run in floor_runs]),
            "cpu_us_per_tick": spread([run["cpu_us_per_tick"] for run in floor_runs])}
        print(f"realtime ({kind}) ...", file=sys.stderr, flush=True)
        out["realtime"][kind] = _module("realtime", "--seconds", str(args.rt_seconds),
                                        "--executor", kind, *d, timeout_s=600 + args.rt_seconds)
    graph, batch, floor, bags = out["graph"], out["batch"], out["floor"], out["bag_writer"]
    jobs, execs = out["graph_jobs"], out["graph_executors"]
    jobs_median_s = out["graph_jobs_spread"]["wall_s"]["median"]
    graph_floor = floor[graph["executor"]]["us_per_tick"]
    low_kind, low_floor = lowest_floor(floor)
    median_us = out["graph_spread"]["us_per_tick"]["median"]
    batch_us = batch["wall_s"] / (batch["simulated_s"] * 1000.0) * 1e6 if batch[
        "simulated_s"] else None
    out["ratios"] = {
        "lowest_floor_executor": low_kind,
        "lowest_floor_us_per_tick": low_floor,
        # issue 16: the quick graph figure's median over the lowest of rclpy's two raw floors
        "graph_median_over_lowest_floor": _ratio(median_us, low_floor),
        "graph_median_over_floor": _ratio(median_us, floor[out["graph_spread"]["executor"]][
            "us_per_tick"]),
        # the same over the trials' span (the graph composed, as the floor is timed)
        "graph_trials_median_over_lowest_floor": _ratio(
            out["graph_spread"]["trials_us_per_tick"]["median"], low_floor),
        # the same as the median of each repetition over the floors run right after it
        "graph_paired_median_over_lowest_floor":
            out["graph_paired"]["over_lowest"]["median"],
        "graph_trials_paired_median_over_lowest_floor":
            out["graph_paired"]["trials_over_lowest"]["median"],
        "graph_over_lowest_floor": _ratio(graph["us_per_tick"], low_floor),
        "graph_trials_over_lowest_floor": _ratio(graph["trials_us_per_tick"], low_floor),
        "graph_over_floor": _ratio(graph["us_per_tick"], graph_floor),
        "graph_over_floor_cpu": _ratio(graph["cpu_us_per_tick"],
                                       floor[graph["executor"]]["cpu_us_per_tick"]),
        "graph_over_floor_typed": _ratio(graph["us_per_tick"],
                                         floor[graph["executor"]]["typed_us_per_tick"]),
        "graph_over_batch_per_tick": _ratio(graph["us_per_tick"], batch_us),
        "floor_single_over_events": _ratio(floor["single"]["us_per_tick"],
                                           floor["events"]["us_per_tick"]),
        "batch_sim_rate_over_graph": _ratio(batch["sim_s_per_wall_s"],
                                            graph["real_time_factor"]),
        "batch_us_per_tick": batch_us,
        "graph_jobs_speedup": _ratio(graph["wall_s"], jobs["wall_s"]),
        "graph_jobs_over_floor": _ratio(jobs["us_per_tick"], graph_floor),
        "graph_single_over_events": _ratio(execs["single"]["us_per_tick"],
                                           execs["events"]["us_per_tick"]),
        "graph_drain_over_events": _ratio(execs["drain"]["us_per_tick"],
                                          execs["events"]["us_per_tick"]),
        "floor_drain_over_lowest": _ratio(floor["drain"]["us_per_tick"], low_floor),
        "mcap_ros2_over_rig_encode_write": bags["encode_write_ratio"],
        "mcap_over_rig_write": bags["write_ratio"],
    }
    full_graph = not graph_trials
    rt_graph = out["realtime"][graph["executor"]]
    out["targets"] = {
        "batch_full_le_2s": (batch["wall_s"] <= 2.0) if not args.batch_trials else None,
        # judged on the median of the graph_jobs repetitions
        "graph_full_le_60s": (jobs_median_s <= 60.0) if full_graph else None,
        # issue 16: the full design with jobs=2 in ≤ 45 s (median); the quick graph figure's
        # median ≤ 1.3 × the lowest of rclpy's two raw floors, same run
        "graph_full_le_45s": (jobs_median_s <= 45.0) if full_graph else None,
        "graph_median_over_lowest_floor_le_1_3":
            (out["ratios"]["graph_median_over_lowest_floor"] or 1e9) <= 1.3,
        "graph_trials_median_over_lowest_floor_le_1_3":
            (out["ratios"]["graph_trials_median_over_lowest_floor"] or 1e9) <= 1.3,
        "graph_paired_median_over_lowest_floor_le_1_3":
            out["ratios"]["graph_paired_median_over_lowest_floor"] <= 1.3,
        "graph_trials_paired_median_over_lowest_floor_le_1_3":
            out["ratios"]["graph_trials_paired_median_over_lowest_floor"] <= 1.3,
        "graph_over_floor_le_1_3": (out["ratios"]["graph_over_floor"] or 1e9) <= 1.3,
        "graph_peak_rss_le_400mb": graph["peak_rss_mb"] <= 400.0,
        # jobs > 1: the memory the process tree takes (Σ PSS: shared library pages once)
        "graph_jobs_peak_pss_le_400mb": jobs["peak_pss_tree_sampled_mb"] <= 400.0,
        "realtime_p99_le_0_5ms": rt_graph["error_p99_ms"] <= 0.5,
        # issue 14: the full design's bags (180) analysed in ≤ 20 s, with --report in ≤ 40 s
        "analyze_full_le_20s": (out["analyze"]["wall_s"] <= 20.0) if full_graph else None,
        "analyze_report_full_le_40s": (out["analyze"]["report_wall_s"] <= 40.0)
        if full_graph else None,
        # issue 13: identify of the full design's bags (180) in ≤ 20 s
        "identify_full_le_20s": (out["identify"]["wall_s"] <= 20.0) if full_graph else None,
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
    nan = float("nan")
    lines.append(f"graph   {g['trials']} trials ({g['ok_trials']} ok{subset}), jobs 1, "
                 f"executor {g['executor']}: wall "
                 f"{g['wall_s']:.1f} s, {g['us_per_tick'] or nan:.1f} µs per tick "
                 f"(CPU {g['cpu_us_per_tick'] or nan:.1f}), "
                 f"real-time factor {g['real_time_factor'] or nan:.2f}, "
                 f"peak RSS {g['peak_rss_mb']:.0f} MB")
    s = res["graph_spread"]
    lines.append(f"graph   spread: first {s['trials']} trials × {s['repetitions']}, executor "
                 f"{s['executor']}: µs per tick min {s['us_per_tick']['min']:.1f} / median "
                 f"{s['us_per_tick']['median']:.1f} / max {s['us_per_tick']['max']:.1f} "
                 f"(CPU median {s['cpu_us_per_tick']['median']:.1f}); median / lowest floor "
                 f"({q['lowest_floor_executor']}, {q['lowest_floor_us_per_tick']:.1f} µs) "
                 f"{q['graph_median_over_lowest_floor']:.2f}×, median / {s['executor']} floor "
                 f"{q['graph_median_over_floor']:.2f}×")
    lines.append(f"graph   spread over the trials' span (the graph composed once first, "
                 f"setup median {s['setup_s']['median']:.2f} s): µs per tick min "
                 f"{s['trials_us_per_tick']['min']:.1f} / median "
                 f"{s['trials_us_per_tick']['median']:.1f} / max "
                 f"{s['trials_us_per_tick']['max']:.1f}; median / lowest floor "
                 f"{q['graph_trials_median_over_lowest_floor']:.2f}×")
    pr = res["graph_paired"]
    lines.append(f"graph   paired: each of the {pr['repetitions']} followed by rclpy's raw "
                 "floors (lowest of each pair: " + ", ".join(
                     f"{min(pair.values()):.1f}" for pair in pr["floors_us_per_tick_runs"])
                 + f" µs per tick): over its pair's lowest, whole call min "
                 f"{pr['over_lowest']['min']:.2f} / median {pr['over_lowest']['median']:.2f} "
                 f"/ max {pr['over_lowest']['max']:.2f}×, trials' span min "
                 f"{pr['trials_over_lowest']['min']:.2f} / median "
                 f"{pr['trials_over_lowest']['median']:.2f} / max "
                 f"{pr['trials_over_lowest']['max']:.2f}×")
    j = res["graph_jobs"]
    lines.append(f"graph   {j['trials']} trials ({j['ok_trials']} ok{subset}), jobs "
                 f"{j['jobs']}, executor {j['executor']}: wall {j['wall_s']:.1f} s, "
                 f"{j['us_per_tick'] or nan:.1f} µs per tick (wall / ticks), real-time factor "
                 f"{j['real_time_factor'] or nan:.2f}, peak RSS {j['peak_rss_mb']:.0f} MB "
                 f"summed over parent + workers (sampled; Σ PSS "
                 f"{j['peak_pss_tree_sampled_mb']:.0f} MB; parent "
                 f"{j['peak_rss_parent_mb']:.0f} MB, largest worker "
                 f"{j['peak_rss_largest_worker_mb'] or nan:.0f} MB)")
    js = res["graph_jobs_spread"]
    lines.append(f"graph   jobs {j['jobs']} spread: {js['trials']} trials × {js['repetitions']}: "
                 f"wall min {js['wall_s']['min']:.1f} / median {js['wall_s']['median']:.1f} / "
                 f"max {js['wall_s']['max']:.1f} s (the 45 s and 60 s targets are judged on "
                 "the median)")
    a = res["analyze"]
    lines.append(f"analyze {a['bags']} bags of the graph_jobs sweep{subset}: "
                 f"{a['wall_s']:.1f} s wall (CPU {a['cpu_s']:.1f} s) with --jobs {a['jobs']}, "
                 f"{a['jobs1_wall_s']:.1f} s (CPU {a['jobs1_cpu_s']:.1f} s, "
                 f"{a['ms_per_bag_jobs1']:.0f} ms per bag) with --jobs 1; --report "
                 f"{a['report_wall_s']:.1f} s (CPU {a['report_cpu_s']:.1f} s)")
    i = res["identify"]
    lines.append(f"identify {i['bags']} bags of the graph_jobs sweep{subset}: "
                 f"{i['wall_s']:.1f} s wall (CPU {i['cpu_s']:.1f} s) with --jobs {i['jobs']}, "
                 f"{i['jobs1_wall_s']:.1f} s (CPU {i['jobs1_cpu_s']:.1f} s, "
                 f"{i['ms_per_bag_jobs1']:.0f} ms per bag) with --jobs 1")
    w = res["bag_writer"]
    us = {way: w[way]["us_per_message"] for way in
          ("rig_encode_write", "mcap_ros2_encode_write", "rig_write", "mcap_write")}
    lines.append(f"bag     {w['messages']} messages of one trial's bag, median of "
                 f"{w['repetitions']}: encode + write: rig {us['rig_encode_write']:.2f} µs per "
                 f"message, mcap_ros2 {us['mcap_ros2_encode_write']:.2f} µs "
                 f"({q['mcap_ros2_over_rig_encode_write']:.2f}×, CPU "
                 f"{w['encode_write_cpu_ratio']:.2f}×); write CDR bytes: rig "
                 f"{us['rig_write']:.2f} µs, mcap.writer {us['mcap_write']:.2f} µs "
                 f"({q['mcap_over_rig_write']:.2f}×, CPU {w['write_cpu_ratio']:.2f}×)")
    for kind in EXECUTOR_KINDS:
        e = res["graph_executors"][kind]
        lines.append(f"graph   executor {kind:6s} first {e['trials']} trials "
                     f"({e['ok_trials']} ok), jobs 1: wall {e['wall_s']:.1f} s, "
                     f"{e['us_per_tick'] or nan:.1f} µs per tick")
    for kind in EXECUTOR_KINDS:
        fs = res["floor_spread"][kind]
        lines.append(f"floor   {kind:6s} {f[kind]['ticks']} ticks × {fs['repetitions']}: raw "
                     f"(the graph's I/O) min {fs['us_per_tick']['min']:.1f} / median "
                     f"{f[kind]['us_per_tick']:.1f} / max {fs['us_per_tick']['max']:.1f} µs "
                     f"per tick (the median run: CPU "
                     f"{f[kind]['cpu_us_per_tick']:.1f}), typed messages "
                     f"{f[kind]['typed_us_per_tick']:.1f} µs (typed/raw "
                     f"{f[kind]['typed_over_raw']:.2f}×)")
    for kind in EXECUTOR_KINDS:
        lines.append(f"rt 1kHz {kind:6s} {r[kind]['seconds']:g} s, {r[kind]['callbacks']}/"
                     f"{r[kind]['expected_callbacks']} callbacks: period error median "
                     f"{r[kind]['error_median_ms']:.3f} ms, p99 {r[kind]['error_p99_ms']:.3f} "
                     f"ms, max {r[kind]['error_max_ms']:.3f} ms")

    def fmt(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.2f}×"
    lines.append(f"ratios  graph/lowest floor({q['lowest_floor_executor']}) "
                 f"{fmt(q['graph_over_lowest_floor'])}, quick-graph median/lowest floor "
                 f"{fmt(q['graph_median_over_lowest_floor'])}, floor drain/lowest "
                 f"{fmt(q['floor_drain_over_lowest'])}")
    lines.append(f"ratios  graph/floor({g['executor']}) {fmt(q['graph_over_floor'])} (CPU "
                 f"{fmt(q['graph_over_floor_cpu'])}), graph/typed floor "
                 f"{fmt(q['graph_over_floor_typed'])}, "
                 f"graph/batch per tick {fmt(q['graph_over_batch_per_tick'])}, "
                 f"batch/graph simulated rate {fmt(q['batch_sim_rate_over_graph'])}, "
                 f"floor single/events {fmt(q['floor_single_over_events'])}")
    lines.append(f"ratios  graph jobs 1/jobs {j['jobs']} wall (speed-up) "
                 f"{fmt(q['graph_jobs_speedup'])}, graph jobs {j['jobs']} (wall/tick)/floor "
                 f"{fmt(q['graph_jobs_over_floor'])}, graph single/events per tick "
                 f"{fmt(q['graph_single_over_events'])}, drain/events "
                 f"{fmt(q['graph_drain_over_events'])}")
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
    parser.add_argument("--executor-trials", type=int, default=None,
                        help=f"graph_executors: the first N trials (default {EXECUTOR_TRIALS}, "
                        "or fewer with a smaller graph subset)")
    parser.add_argument("--batch-trials", type=int, default=0,
                        help="batch: the first N trials (0: all, the default)")
    parser.add_argument("--spread-repetitions", type=int, default=SPREAD_REPETITIONS,
                        help="graph_spread: repetitions of the quick graph figure (default "
                        f"{SPREAD_REPETITIONS}; with --quick the graph figure is the first)")
    parser.add_argument("--jobs-repetitions", type=int, default=JOBS_REPETITIONS,
                        help="graph_jobs: repetitions of the jobs=2 figure (default "
                        f"{JOBS_REPETITIONS}; its targets are judged on the median wall time)")
    parser.add_argument("--floor-ticks", type=int, default=20_000)
    parser.add_argument("--floor-repetitions", type=int, default=FLOOR_REPETITIONS,
                        help="floor: runs on each executor (default "
                        f"{FLOOR_REPETITIONS}; the ratios use the median run)")
    parser.add_argument("--rt-seconds", type=float, default=10.0)
    parser.add_argument("--bag-writer-repetitions", type=int, default=REPETITIONS,
                        help=f"bag_writer: repetitions of each way (default {REPETITIONS})")
    parser.add_argument("--bag-writer-messages", type=int, default=0,
                        help="bag_writer: the bag's first N messages only (0: all)")
    parser.add_argument("--output-dir", type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    for option in ("spread_repetitions", "jobs_repetitions", "floor_repetitions"):
        if getattr(args, option) < 1:
            parser.error(f"--{option.replace('_', '-')} {getattr(args, option)}: need at "
                         "least 1")
    res = collect(args)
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
