"""Figure `graph`: the default design through the ROS 2 graph in one process (as it is:
mbc_profiles.sweep.graph.run_graph_sweep, whose executor is the EventsExecutor, not
selectable), with this process's peak memory. Run as its own process so the peak is the
graph sweep's alone."""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks._common import peak_rss_mb
from benchmarks.batch import simulated_seconds, subset_request
from mbc_plant.ros_domain import DomainClaim, claim_domain_id
from mbc_profiles.core.results import STATUS_OK
from mbc_profiles.sweep.graph import run_graph_sweep


def run(*, trials: int = 0, domain_id: int | None = None) -> dict[str, Any]:
    request = subset_request(trials)
    claim: DomainClaim | None = None
    if domain_id is None:
        claim = claim_domain_id()
        domain_id = claim.domain_id
    with tempfile.TemporaryDirectory(prefix="mbc-bench-graph-") as out:
        start = time.perf_counter()
        summary = run_graph_sweep(request, sweep_id="bench-graph", output_dir=Path(out),
                                  domain_id=domain_id)
        wall_s = time.perf_counter() - start
    ok = {r.trial_id for r in summary.trials if r.status == STATUS_OK}
    failed = [r.trial_id for r in summary.trials if r.status == "failed"]
    sim_s = simulated_seconds(request, ok)
    ticks = int(summary.extra.get("ticks_run") or 0)
    result = {"trials": len(summary.trials), "ok_trials": len(ok), "failed_trials": failed,
              "wall_s": wall_s, "simulated_s": sim_s,
              "real_time_factor": sim_s / wall_s if wall_s > 0 else None,
              "ticks": ticks, "us_per_tick": wall_s / ticks * 1e6 if ticks else None,
              "executor": "events", "executor_selectable": False,
              "peak_rss_mb": peak_rss_mb()}
    if claim is not None:
        claim.release()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=0, help="first N trials only (0: all)")
    parser.add_argument("--domain-id", type=int, default=None)
    args = parser.parse_args()
    print(json.dumps(run(trials=args.trials, domain_id=args.domain_id)))


if __name__ == "__main__":
    main()
