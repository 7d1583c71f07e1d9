"""Figure `identify`: `ros2 run mbc_daq identify <sweep dir>` of a graph sweep's bags, as a user
runs it (a fresh interpreter each time, imports included): with the default worker processes
(one per CPU) and in one process (``--jobs 1``). Target (issue #13): ≤ 20 s for the full
default design's 180 bags.

The sweep is ``--sweep-dir`` (e.g. ``bags/latest``, or the one `make bench`'s graph_jobs
figure just wrote), else the default design's first ``--trials`` trials (0: all) run through
the graph with 2 worker processes into a temporary folder first (not part of the figure).
``cpu_s`` is the CPU time of the identify process and its workers.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks._common import BenchmarkError
from benchmarks.batch import subset_request
from mbc_daq.offline.sweep_analysis import default_jobs, find_bags
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import GraphSweepOptions

SWEEP_JOBS = 2


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed_identify(*args: str) -> dict[str, float]:
    """Wall and CPU seconds of one `python -m mbc_daq.identify ARGS --quiet` (exit 0)."""
    cmd = [sys.executable, "-m", "mbc_daq.identify", *args, "--quiet"]
    cpu_start, start = _children_cpu_s(), time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=1800)
    wall_s = time.perf_counter() - start
    if done.returncode != 0:
        raise BenchmarkError(f"{' '.join(cmd)} exited {done.returncode}:\n"
                             f"{done.stderr[-3000:]}")
    return {"wall_s": wall_s, "cpu_s": _children_cpu_s() - cpu_start}


def measure(sweep_dir: Path) -> dict[str, Any]:
    bags = len(find_bags(sweep_dir))
    if bags == 0:
        raise BenchmarkError(f"no bags under {sweep_dir}: nothing to identify")
    jobs = default_jobs()
    default = timed_identify(str(sweep_dir))
    one = timed_identify(str(sweep_dir), "--jobs", "1")
    return {"bags": bags, "jobs": jobs, "sweep_dir": str(sweep_dir),
            "wall_s": default["wall_s"], "cpu_s": default["cpu_s"],
            "jobs1_wall_s": one["wall_s"], "jobs1_cpu_s": one["cpu_s"],
            "ms_per_bag_jobs1": one["wall_s"] / bags * 1e3}


def run(*, sweep_dir: Path | None = None, trials: int = 0) -> dict[str, Any]:
    if sweep_dir is not None:
        return measure(sweep_dir)
    # the workers' graphs are private: no ROS domain to claim (none could be observed)
    with tempfile.TemporaryDirectory(prefix="mbc-bench-identify-") as out:
        run_graph_sweep(subset_request(trials), GraphSweepOptions(jobs=SWEEP_JOBS),
                        sweep_id="bench-identify", output_dir=Path(out))
        return measure(Path(out))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sweep-dir", type=Path, default=None,
                        help="identify this sweep's bags (default: run a graph sweep first)")
    parser.add_argument("--trials", type=int, default=0,
                        help="without --sweep-dir: the first N trials only (0: all)")
    args = parser.parse_args()
    print(json.dumps(run(sweep_dir=args.sweep_dir, trials=args.trials)))


if __name__ == "__main__":
    main()
