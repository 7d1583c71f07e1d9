"""What the benchmark modules share: executors, memory and percentiles. Domain ids come from
mbc_plant.ros_domain, the same claims the test harness makes."""

from __future__ import annotations

import resource
from typing import Any

EXECUTOR_KINDS = ("events", "single")
"""`events`: rclpy.experimental.EventsExecutor (what the graph uses); `single`:
SingleThreadedExecutor."""


class BenchmarkError(RuntimeError):
    """A benchmark could not run (no free domain, a stalled chain, a bad option)."""


def make_executor(kind: str, context: Any) -> Any:
    """An executor of the given kind on the context."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
    raise BenchmarkError(f"executor {kind!r} is not one of {', '.join(EXECUTOR_KINDS)}")


def peak_rss_mb() -> float:
    """Peak resident set size of this process (ru_maxrss, KiB on Linux) in MB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (0…100) by linear interpolation between order statistics."""
    if not values:
        raise BenchmarkError("percentile of no values")
    ordered = sorted(values)
    pos = (len(ordered) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)
