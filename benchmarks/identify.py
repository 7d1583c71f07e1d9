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

from pathlib import Path
from typing import Any

from benchmarks._common import BenchmarkError
from benchmarks.bag_tools import main_on_sweep, timed_tool
from mbc_daq.offline.sweep_analysis import default_jobs, find_bags


def measure(sweep_dir: Path) -> dict[str, Any]:
    bags = len(find_bags(sweep_dir))
    if bags == 0:
        raise BenchmarkError(f"no bags under {sweep_dir}: nothing to identify")
    jobs = default_jobs()
    default = timed_tool("mbc_daq.identify", str(sweep_dir))
    one = timed_tool("mbc_daq.identify", str(sweep_dir), "--jobs", "1")
    return {"bags": bags, "jobs": jobs, "sweep_dir": str(sweep_dir),
            "wall_s": default["wall_s"], "cpu_s": default["cpu_s"],
            "jobs1_wall_s": one["wall_s"], "jobs1_cpu_s": one["cpu_s"],
            "ms_per_bag_jobs1": one["wall_s"] / bags * 1e3}


def main() -> None:
    main_on_sweep(measure, name="identify", doc=__doc__, verb="identify")


if __name__ == "__main__":
    main()
