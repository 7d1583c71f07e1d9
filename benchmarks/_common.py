"""What the benchmark modules share: executors, a private (or, asked for, public) context,
memory and percentiles. Private contexts are mbc_plant.private_graph's, the sweep's own."""

from __future__ import annotations

import contextlib
import resource
from collections.abc import Iterator
from typing import Any

from mbc_plant.private_graph import init_context
from mbc_profiles.sweep import executors as sweep_executors
from mbc_profiles.sweep.executors import EXECUTOR_CHOICES, EXECUTOR_EVENTS, EXECUTOR_SINGLE

EXECUTOR_KINDS = EXECUTOR_CHOICES
"""`drain`: mbc_plant.drain_executor.DrainingExecutor (the graph's default); `events`:
rclpy.experimental.EventsExecutor; `single`: SingleThreadedExecutor
(mbc_profiles.sweep.executors)."""
ROS_FLOOR_KINDS = (EXECUTOR_EVENTS, EXECUTOR_SINGLE)
"""rclpy's own executors: the lowest raw floor of these two is what issue 16's ≤ 1.3× target
compares the graph with."""


class BenchmarkError(RuntimeError):
    """A benchmark could not run (a stalled chain, a bad option)."""


def make_executor(kind: str, context: Any) -> Any:
    """An executor of the given kind on the context (the sweep's own make_executor)."""
    if kind not in EXECUTOR_KINDS:
        raise BenchmarkError(f"executor {kind!r} is not one of {', '.join(EXECUTOR_KINDS)}")
    return sweep_executors.make_executor(kind, context)


@contextlib.contextmanager
def ros_context(domain_id: int | None) -> Iterator[Any]:
    """An initialised rclpy Context, shut down after the block: private (no discovery, like
    the sweep's composed graph) for None, else public on ``domain_id``; rclpy's signal
    handlers stay off (run.py owns the process)."""
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = init_context(private=domain_id is None, context=Context(), args=[],
                           domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        context.try_shutdown()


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
