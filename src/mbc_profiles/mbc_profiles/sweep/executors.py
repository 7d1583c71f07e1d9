"""The graph's executor: mbc_plant.drain_executor.DrainingExecutor (default), rclpy's
EventsExecutor or SingleThreadedExecutor."""

from __future__ import annotations

from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor

from mbc_plant.drain_executor import DrainingExecutor

EXECUTOR_DRAIN = "drain"
EXECUTOR_EVENTS = "events"
EXECUTOR_SINGLE = "single"
EXECUTOR_CHOICES = (EXECUTOR_DRAIN, EXECUTOR_EVENTS, EXECUTOR_SINGLE)
"""The graph's executor: mbc_plant.drain_executor.DrainingExecutor (default: a
SingleThreadedExecutor that takes every queued message in loops before it waits),
rclpy.experimental.EventsExecutor or rclpy's SingleThreadedExecutor. Results and bags are the
same on all three; only the speed differs (benchmarks/graph.py, docs/ARCHITECTURE.md
"Performance")."""
EXECUTOR_DEFAULT = EXECUTOR_DRAIN


def make_executor(kind: str, context: Context) -> Executor:
    """An executor of the given kind (EXECUTOR_CHOICES) on the context."""
    if kind == EXECUTOR_DRAIN:
        return DrainingExecutor(context=context)
    if kind == EXECUTOR_EVENTS:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == EXECUTOR_SINGLE:
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor = {kind!r} is not allowed; allowed: "
                     + ", ".join(EXECUTOR_CHOICES))


__all__ = ["EXECUTOR_CHOICES", "EXECUTOR_DEFAULT", "EXECUTOR_DRAIN", "EXECUTOR_EVENTS",
           "EXECUTOR_SINGLE", "make_executor"]
