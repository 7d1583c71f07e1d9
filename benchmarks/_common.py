"""What the benchmark modules share: a claimed ROS domain, executors and percentiles."""

from __future__ import annotations

import fcntl
import os
import resource
import tempfile
from pathlib import Path
from typing import Any

EXECUTOR_KINDS = ("events", "single")
"""`events`: rclpy.experimental.EventsExecutor (what the graph uses); `single`:
SingleThreadedExecutor."""

_LOCK_DIR = Path(os.environ.get("MBC_TEST_ROS_DOMAIN_LOCK_DIR",
                                Path(tempfile.gettempdir()) / "ros_domain_id_locks"))


class BenchmarkError(RuntimeError):
    """A benchmark could not run (no free domain, a stalled chain, a bad option)."""


def claim_domain_id() -> tuple[int, int]:
    """(domain id, lock fd): the first id in 1…101 free by the test harness's flock
    convention (tests/ros_harness.py), so a benchmark never shares a domain with a test run."""
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    for domain_id in range(1, 102):
        if str(domain_id) == os.environ.get("ROS_DOMAIN_ID"):
            continue
        fd = os.open(_LOCK_DIR / f"domain-{domain_id:03d}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return domain_id, fd
    raise BenchmarkError(f"no free ROS domain id in 1…101 (lock files in {_LOCK_DIR})")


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
