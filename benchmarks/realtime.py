"""Figure `realtime`: tick-period error of a 1 kHz wall-clock timer on the graph's executor.

The real-time mode paces the server with such a timer (ProfileServer._on_pace). The error of
period i is |(t_i − t_{i−1}) − 1 ms| from time.monotonic() at each callback; the timer runs on
the steady clock, spun in bounded slices (mbc_plant.spin.spin_for).
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from benchmarks._common import (
    EXECUTOR_KINDS,
    BenchmarkError,
    make_executor,
    percentile,
    ros_context,
)
from mbc_plant.spin import spin_for
from mbc_profiles.sweep.executors import EXECUTOR_DEFAULT

RATE_HZ = 1000.0


def run(*, seconds: float = 10.0, executor: str = EXECUTOR_DEFAULT,
        domain_id: int | None = None) -> dict[str, Any]:
    if not 0.0 < seconds <= 600.0:
        raise BenchmarkError(f"seconds = {seconds!r} is outside (0, 600]")
    stamps: list[float] = []
    with ros_context(domain_id) as context:
        node = Node("bench_realtime", context=context)
        node.create_timer(1.0 / RATE_HZ, lambda: stamps.append(time.monotonic()),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        ex = make_executor(executor, context)
        ex.add_node(node)
        spin_for(ex, seconds, slice_s=0.1)
        ex.shutdown()
        node.destroy_node()
    period_ms = 1e3 / RATE_HZ
    errors = [abs((b - a) * 1e3 - period_ms) for a, b in itertools.pairwise(stamps)]
    if not errors:
        raise BenchmarkError(f"the timer fired {len(stamps)} times in {seconds} s")
    expected = int(seconds * RATE_HZ)
    return {"executor": executor, "seconds": seconds, "rate_hz": RATE_HZ,
            "callbacks": len(stamps), "expected_callbacks": expected,
            "error_median_ms": statistics.median(errors),
            "error_p99_ms": percentile(errors, 99.0), "error_max_ms": max(errors)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--executor", choices=EXECUTOR_KINDS, default=EXECUTOR_DEFAULT)
    parser.add_argument("--domain-id", type=int, default=None)
    args = parser.parse_args()
    print(json.dumps(run(seconds=args.seconds, executor=args.executor,
                         domain_id=args.domain_id)))


if __name__ == "__main__":
    main()
