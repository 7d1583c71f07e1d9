"""Figure `analyze`: `ros2 run mbc_daq analyze <sweep dir>` of a graph sweep's bags, as a user
runs it (a fresh interpreter each time, imports included): in one process (``--jobs 1``), with
the default worker processes (one per CPU) and with ``--report``.

The sweep is ``--sweep-dir`` (e.g. ``bags/latest``, or the one `make bench`'s graph_jobs
figure just wrote), else the default design's first ``--trials`` trials (0: all) run through
the graph with 2 worker processes into a temporary folder first (minutes for the full
design; not part of the figure). ``cpu_s`` is the CPU time of the analysis process and its
workers (steadier than the wall time on a shared machine).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from benchmarks._common import BenchmarkError
from benchmarks.bag_tools import main_on_sweep, timed_tool
from mbc_daq.offline.sweep_analysis import default_jobs, find_bags


def measure(sweep_dir: Path) -> dict[str, Any]:
    bags = len(find_bags(sweep_dir))
    if bags == 0:
        raise BenchmarkError(f"no bags under {sweep_dir}: nothing to analyse")
    jobs = default_jobs()
    with tempfile.TemporaryDirectory(prefix="mbc-bench-report-") as report_dir:
        one = timed_tool("mbc_daq.analyze", str(sweep_dir), "--jobs", "1")
        default = timed_tool("mbc_daq.analyze", str(sweep_dir))
        report = timed_tool("mbc_daq.analyze", str(sweep_dir), "--report", "--report-dir",
                            report_dir)
    return {"bags": bags, "jobs": jobs, "sweep_dir": str(sweep_dir),
            "jobs1_wall_s": one["wall_s"], "jobs1_cpu_s": one["cpu_s"],
            "wall_s": default["wall_s"], "cpu_s": default["cpu_s"],
            "report_wall_s": report["wall_s"], "report_cpu_s": report["cpu_s"],
            "ms_per_bag_jobs1": one["wall_s"] / bags * 1e3}


def main() -> None:
    main_on_sweep(measure, name="analyze", doc=__doc__, verb="analyse")


if __name__ == "__main__":
    main()
