"""What the figures of the offline bag tools share (benchmarks.analyze, benchmarks.identify):
one timed run of a tool as a user runs it, and the figure on a sweep's bags — a sweep the
user names, or one the graph records first into a temporary folder."""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarks._common import BenchmarkError
from benchmarks.batch import subset_request
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import GraphSweepOptions

SWEEP_JOBS = 2
"""Worker processes of the sweep recorded when no --sweep-dir is given."""

Measure = Callable[[Path], dict[str, Any]]


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed_tool(module: str, *args: str) -> dict[str, float]:
    """Wall and CPU seconds of one `python -m MODULE ARGS --quiet` in a fresh interpreter
    (imports included; it must exit 0)."""
    cmd = [sys.executable, "-m", module, *args, "--quiet"]
    cpu_start, start = _children_cpu_s(), time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=1800)
    wall_s = time.perf_counter() - start
    if done.returncode != 0:
        raise BenchmarkError(f"{' '.join(cmd)} exited {done.returncode}:\n"
                             f"{done.stderr[-3000:]}")
    return {"wall_s": wall_s, "cpu_s": _children_cpu_s() - cpu_start}


def run_on_sweep(measure: Measure, *, name: str, sweep_dir: Path | None = None,
                 trials: int = 0) -> dict[str, Any]:
    """``measure`` of ``sweep_dir``, or of the first ``trials`` (0: all) of the default
    design recorded first by the graph into a temporary folder."""
    if sweep_dir is not None:
        return measure(sweep_dir)
    # the workers' graphs are private: no ROS domain to claim (none could be observed)
    with tempfile.TemporaryDirectory(prefix=f"mbc-bench-{name}-") as out:
        run_graph_sweep(subset_request(trials), GraphSweepOptions(jobs=SWEEP_JOBS),
                        sweep_id=f"bench-{name}", output_dir=Path(out))
        return measure(Path(out))


def main_on_sweep(measure: Measure, *, name: str, doc: str | None, verb: str) -> None:
    """The figure's command line: --sweep-dir or --trials; its one JSON line."""
    parser = argparse.ArgumentParser(description=doc,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sweep-dir", type=Path, default=None,
                        help=f"{verb} this sweep's bags (default: run a graph sweep first)")
    parser.add_argument("--trials", type=int, default=0,
                        help="without --sweep-dir: the first N trials only (0: all)")
    args = parser.parse_args()
    print(json.dumps(run_on_sweep(measure, name=name, sweep_dir=args.sweep_dir,
                                  trials=args.trials)))


__all__ = ["SWEEP_JOBS", "main_on_sweep", "run_on_sweep", "timed_tool"]
