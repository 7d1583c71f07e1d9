"""Figures `graph`, `graph_jobs`, `graph_executors`: the default design (or its first N trials)
through the ROS 2 graph (mbc_profiles.sweep.graph.run_graph_sweep) with ``--jobs`` worker
processes (1: the composed graph in this process) on ``--executor`` (drain, the default:
mbc_plant.drain_executor.DrainingExecutor; events: EventsExecutor; single:
SingleThreadedExecutor), with the peak memory. Run as its own process
so the peak is the graph sweep's alone.

Memory: ``peak_rss_mb`` is this process's ``ru_maxrss`` with jobs=1 (nothing is sampled: the
``*_sampled_mb`` fields are null); with jobs > 1 it is the largest sum of RSS over this
process and its workers, sampled every :data:`RSS_SAMPLE_S` from /proc/<pid>/statm. That
sum counts the pages the processes share (libraries) once per process;
``peak_pss_tree_sampled_mb`` (Σ PSS, shared pages split between their users, sampled every
:data:`PSS_EVERY` × RSS_SAMPLE_S from /proc/<pid>/smaps_rollup) is the memory the tree really
takes. Also reported: this process's own peak, the largest worker's
``ru_maxrss`` (RUSAGE_CHILDREN) and the bound parent + jobs × largest worker.

CPU: ``cpu_us_per_tick`` is the CPU time of this process and its workers per control tick, the
figure to compare with the floor's ``cpu_us_per_tick`` when the machine is shared.

Per tick: ``us_per_tick`` is the whole call's wall time over the ticks run: it includes what a
sweep does once, whatever its length — building the arms' plant models and, with jobs = 1,
composing the graph (a DDS participant, the nodes' type supports and loggers: ≈ 0.2–0.3 s, 8–12
µs per tick of the 6-trial quick figure, < 0.5 of the full design). With jobs = 1 the figure
also gives ``setup_s`` (from the call to the first trial's start, as the sweep's progress
callback sees it) and ``trials_us_per_tick`` / ``trials_cpu_us_per_tick``: from the first
trial's start to the last trial's end over the ticks, every trial's own start, finish, bag and
bookkeeping included — the span the transport floor (benchmarks.floor) is timed over too,
since the floor also excludes composing its nodes."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from benchmarks._common import EXECUTOR_KINDS, peak_rss_mb
from benchmarks.batch import simulated_seconds, subset_request
from mbc_daq.core.results import STATUS_OK
from mbc_profiles.core.doe import Trial
from mbc_profiles.sweep.errors import GraphSweepOptionsError
from mbc_profiles.sweep.executors import EXECUTOR_DEFAULT
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import MAX_JOBS, GraphSweepOptions

RSS_SAMPLE_S = 0.2
PSS_EVERY = 5
"""PSS is sampled with every PSS_EVERY-th RSS sample (every second): smaps_rollup walks every
page of a process (≈ 2–4 ms of kernel time for a worker), statm's RSS is a counter (0.03 ms)."""
PAGE_KIB = os.sysconf("SC_PAGE_SIZE") // 1024


def _cpu_s() -> float:
    """CPU seconds of this process (all its threads) and of its exited children: steadier than
    wall time on a shared machine, where other jobs take turns on the cores."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _rss_kib(pid: int) -> int:
    """RSS of a process in KiB (a counter of the kernel's, /proc/<pid>/statm); 0 if it is gone."""
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE_KIB
    except (OSError, ValueError, IndexError):
        return 0


def _pss_kib(pid: int) -> int:
    """PSS of a process in KiB (/proc/<pid>/smaps_rollup); 0 if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _descendants(root: int) -> list[int]:
    """Every live process below root, from each of its threads' /proc/<pid>/task/<tid>/children
    (the kernel's list): a pass reads only the tree's files, not every process's stat."""
    out: list[int] = []
    todo = [root]
    while todo:
        for children in Path(f"/proc/{todo.pop()}/task").glob("*/children"):
            try:
                pids = [int(pid) for pid in children.read_text().split()]
            except (OSError, ValueError):  # the thread or process ended meanwhile
                continue
            out.extend(pids)
            todo.extend(pids)
    return out


class TreeRssSampler:
    """Largest Σ RSS and Σ PSS of this process and its descendants, sampled in a thread (only
    with jobs > 1: its passes cost the graph CPU)."""

    def __init__(self, period_s: float = RSS_SAMPLE_S) -> None:
        self.peak_kib = 0
        self.peak_pss_kib = 0
        self.samples = 0
        self._period_s = period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        me = os.getpid()
        while not self._stop.is_set():
            tree = [me, *_descendants(me)]
            self.peak_kib = max(self.peak_kib, sum(_rss_kib(pid) for pid in tree))
            if self.samples % PSS_EVERY == 0:
                self.peak_pss_kib = max(self.peak_pss_kib, sum(_pss_kib(pid) for pid in tree))
            self.samples += 1
            self._stop.wait(self._period_s)

    def __enter__(self) -> TreeRssSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def _trial_span(marks: list[tuple[float, float]], *, start: float,
                ticks: int) -> dict[str, float | None]:
    """``setup_s`` and the per-tick cost from the first trial's start (the first progress
    call) to the last trial's end (the last one); all None without ticks (or jobs > 1, whose
    workers compose their graphs while trials already run)."""
    if not ticks or len(marks) < 2:
        return {"setup_s": None, "trials_us_per_tick": None, "trials_cpu_us_per_tick": None}
    (first_wall, first_cpu), (last_wall, last_cpu) = marks[0], marks[-1]
    return {"setup_s": first_wall - start,
            "trials_us_per_tick": (last_wall - first_wall) / ticks * 1e6,
            "trials_cpu_us_per_tick": (last_cpu - first_cpu) / ticks * 1e6}


def run(*, trials: int = 0, options: GraphSweepOptions,
        keep_bags: Path | None = None) -> dict[str, Any]:
    """``keep_bags``: write the sweep (bags, summary.json) there and keep it (the analyze
    figure re-analyses it) instead of into a temporary directory."""
    request = subset_request(trials)
    jobs = options.jobs
    # jobs=1 takes its peak from ru_maxrss: no sampler thread competing for the GIL then
    sampler = TreeRssSampler() if jobs > 1 else None
    with tempfile.TemporaryDirectory(prefix="mbc-bench-graph-") as scratch, \
            sampler if sampler is not None else contextlib.nullcontext():
        out = Path(scratch) if keep_bags is None else keep_bags
        marks: list[tuple[float, float]] = []  # (wall, CPU) at every progress call

        def mark(_done: int, _total: int, _trial: Trial) -> None:
            marks.append((time.perf_counter(), _cpu_s()))

        start, cpu_start = time.perf_counter(), _cpu_s()
        summary = run_graph_sweep(request, options, sweep_id="bench-graph", output_dir=out,
                                  progress=mark)
        wall_s = time.perf_counter() - start
    cpu_s = _cpu_s() - cpu_start  # workers count once they have exited (jobs > 1)
    ok = {r.trial_id for r in summary.trials if r.status == STATUS_OK}
    failed = [r.trial_id for r in summary.trials if r.status == "failed"]
    sim_s = simulated_seconds(request, ok)
    ticks = int(summary.extra.get("ticks_run") or 0)
    parent_mb = peak_rss_mb()
    worker_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    tree_mb = sampler.peak_kib / 1024.0 if sampler is not None else None
    result = {"trials": len(summary.trials), "ok_trials": len(ok), "failed_trials": failed,
              "wall_s": wall_s, "simulated_s": sim_s,
              "real_time_factor": sim_s / wall_s if wall_s > 0 else None,
              "ticks": ticks, "us_per_tick": wall_s / ticks * 1e6 if ticks else None,
              "cpu_s": cpu_s, "cpu_us_per_tick": cpu_s / ticks * 1e6 if ticks else None,
              **_trial_span(marks, start=start, ticks=ticks if jobs == 1 else 0),
              "executor": options.executor, "jobs": jobs,
              "peak_rss_mb": tree_mb if tree_mb is not None else parent_mb,
              "peak_rss_parent_mb": parent_mb,
              "peak_rss_tree_sampled_mb": tree_mb,
              "peak_pss_tree_sampled_mb": sampler.peak_pss_kib / 1024.0
              if sampler is not None else None,
              "rss_samples": sampler.samples if sampler is not None else 0,
              "peak_rss_largest_worker_mb": worker_mb if jobs > 1 else None,
              "peak_rss_bound_mb": parent_mb + jobs * worker_mb if jobs > 1 else parent_mb}
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=0, help="first N trials only (0: all)")
    parser.add_argument("--domain-id", type=int, default=None)
    parser.add_argument("--jobs", type=int, default=1, metavar=f"1..{MAX_JOBS}",
                        help="worker processes (1: in this process)")
    parser.add_argument("--executor", choices=EXECUTOR_KINDS, default=EXECUTOR_DEFAULT)
    parser.add_argument("--keep-bags", type=Path, default=None,
                        help="write the sweep here and keep it (default: a temporary folder)")
    args = parser.parse_args()
    try:  # the options say what is wrong (e.g. --jobs 2 with --domain-id)
        options = GraphSweepOptions(observe_domain=args.domain_id, jobs=args.jobs,
                                    executor=args.executor)
    except GraphSweepOptionsError as error:
        parser.error(str(error))
    print(json.dumps(run(trials=args.trials, options=options, keep_bags=args.keep_bags)))


if __name__ == "__main__":
    main()
