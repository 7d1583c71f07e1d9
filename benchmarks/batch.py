"""Figure `batch`: the default design of experiments through the batch engine.

Simulated seconds per wall second sums each feasible trial's duration t_m + t_r (its ticks
over the control rate). cpu_s is the process's CPU time over the same span: well below wall_s,
the machine was busy with something else.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from typing import Any

from mbc_daq.core.results import STATUS_OK
from mbc_profiles.core.command import trial_tick_count
from mbc_profiles.core.doe import Trial
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.request import SweepRequest


@dataclass(frozen=True)
class SubsetRequest(SweepRequest):
    """The default request, cut to its first `limit` trials (0: all)."""

    limit: int = 0

    def trials(self) -> list[Trial]:
        trials = super().trials()
        return trials[: self.limit] if self.limit > 0 else trials


def subset_request(limit: int) -> SweepRequest:
    return SubsetRequest(limit=limit) if limit > 0 else SweepRequest()


def simulated_seconds(request: SweepRequest, feasible_ids: set[str]) -> float:
    """Sum of t_m + t_r (as ticks / rate) over the feasible trials of the request."""
    rate = request.settings.rig.control_rate_hz
    return sum(trial_tick_count(t_m_s=t.profile.t_m_s, t_r_s=request.settings.t_r_s,
                                control_rate_hz=rate) / rate
               for t in request.trials() if t.trial_id in feasible_ids)


def run(*, trials: int = 0) -> dict[str, Any]:
    request = subset_request(trials)
    start = time.perf_counter()
    cpu_start = time.process_time()
    summary = run_batch_sweep(request, sweep_id="bench-batch")
    wall_s = time.perf_counter() - start
    cpu_s = time.process_time() - cpu_start
    feasible = {r.trial_id for r in summary.trials if r.status == STATUS_OK}
    sim_s = simulated_seconds(request, feasible)
    return {"trials": len(summary.trials), "feasible_trials": len(feasible),
            "wall_s": wall_s, "cpu_s": cpu_s, "simulated_s": sim_s,
            "sim_s_per_wall_s": sim_s / wall_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=0, help="first N trials only (0: all)")
    print(json.dumps(run(trials=parser.parse_args().trials)))


if __name__ == "__main__":
    main()
