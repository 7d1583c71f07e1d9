"""The graph's executor: rclpy's EventsExecutor (default) or SingleThreadedExecutor."""

from __future__ import annotations

from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor

from mbc_plant.drain_executor import DrainingExecutor

EXECUTOR_EVENTS = "events"
EXECUTOR_SINGLE = "single"
EXECUTOR_DRAIN = "drain"
EXECUTOR_CHOICES = (EXECUTOR_EVENTS, EXECUTOR_SINGLE, EXECUTOR_DRAIN)
"""The graph's executor: rclpy.experimental.EventsExecutor (default) or SingleThreadedExecutor.
Results and bags are the same on both; only the speed differs (benchmarks/graph.py)."""


def make_executor(kind: str, context: Context) -> Executor:
    """An executor of the given kind (EXECUTOR_CHOICES) on the context."""
    if kind == EXECUTOR_EVENTS:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == EXECUTOR_SINGLE:
        return SingleThreadedExecutor(context=context)
    if kind == EXECUTOR_DRAIN:
        return DrainingExecutor(context=context)
    raise ValueError(f"executor = {kind!r} is not allowed; allowed: "
                     + ", ".join(EXECUTOR_CHOICES))


__all__ = ["EXECUTOR_CHOICES", "EXECUTOR_EVENTS", "EXECUTOR_SINGLE", "make_executor"]
