"""Where a control tick's time goes in the composed graph: per subscription callback and in
publishing, by wrapping them (docs/ARCHITECTURE.md "Performance").

Runs the first N trials of the default design through ``run_graph_sweep`` (jobs=1) with every
subscription callback of the graph's nodes and every publish timed (``Publisher.publish`` and
the raw publishes of mbc_plant.ros_publish.raw_publishers, in every module that uses it). A
callback's time excludes the publishes it makes; publishing includes Fast DDS's delivery into
the subscribers' queues; what is left of the wall time is the executor's own work (waking,
dispatching, taking for the events whose message a queued run already took) and the sweep's
between trials. The wrappers add ≈ 0.3 µs per call, so the total runs a little slower than
``benchmarks.graph``.

    .venv/bin/python -m benchmarks.breakdown --trials 12
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import rclpy.publisher

from benchmarks._common import EXECUTOR_KINDS
from benchmarks.batch import subset_request
from mbc_plant import ros_publish
from mbc_profiles.sweep import runner
from mbc_profiles.sweep.executors import EXECUTOR_DEFAULT
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import GraphSweepOptions


def run(*, trials: int, executor: str = EXECUTOR_DEFAULT,
        domain_id: int | None = None) -> dict[str, Any]:
    clock = time.perf_counter
    callback_s: dict[str, float] = collections.defaultdict(float)
    calls: collections.Counter[str] = collections.Counter()
    publish_s = [0.0]
    publishes = [0]
    original_publish = rclpy.publisher.Publisher.publish
    original_init = runner.GraphRunner.__init__

    def publish(self: Any, msg: Any) -> None:
        start = clock()
        original_publish(self, msg)
        publish_s[0] += clock() - start
        publishes[0] += 1

    def timed_publish(raw: ros_publish.RawPublish) -> ros_publish.RawPublish:
        def publish(data: bytes) -> None:
            start = clock()
            raw(data)
            publish_s[0] += clock() - start
            publishes[0] += 1
        return publish

    @contextlib.contextmanager
    def timed_raw_publishers(*publishers: Any) -> Iterator[tuple[ros_publish.RawPublish, ...]]:
        with original_raw_publishers(*publishers) as raws:
            yield tuple(timed_publish(raw) for raw in raws)

    def init(self: runner.GraphRunner, *args: Any, **kwargs: Any) -> None:
        original_init(self, *args, **kwargs)
        for node in self._nodes:
            for sub in node.subscriptions:
                key = f"{node.get_name()} {sub.topic_name}"
                sub.callback = _timed(sub.callback, key)

    def _timed(callback: Any, key: str) -> Any:
        def timed(msg: Any) -> None:
            start, published = clock(), publish_s[0]
            try:
                callback(msg)
            finally:
                callback_s[key] += clock() - start - (publish_s[0] - published)
                calls[key] += 1
        return timed

    original_raw_publishers = ros_publish.raw_publishers
    users = [module for module in list(sys.modules.values())
             if getattr(module, "raw_publishers", None) is original_raw_publishers]
    rclpy.publisher.Publisher.publish = publish  # type: ignore[method-assign]
    runner.GraphRunner.__init__ = init  # type: ignore[method-assign]
    for module in users:
        module.raw_publishers = timed_raw_publishers  # type: ignore[attr-defined]
    try:
        with tempfile.TemporaryDirectory(prefix="mbc-bench-breakdown-") as out:
            start = clock()
            summary = run_graph_sweep(
                subset_request(trials), GraphSweepOptions(observe_domain=domain_id,
                                                          executor=executor),
                sweep_id="bench-breakdown", output_dir=Path(out))
            wall_s = clock() - start
    finally:
        rclpy.publisher.Publisher.publish = original_publish  # type: ignore[method-assign]
        runner.GraphRunner.__init__ = original_init  # type: ignore[method-assign]
        for module in users:
            module.raw_publishers = original_raw_publishers  # type: ignore[attr-defined]
    ticks = int(summary.extra.get("ticks_run") or 0)

    def per_tick(seconds: float) -> float:
        return seconds / ticks * 1e6 if ticks else float("nan")
    callbacks = {key: {"us_per_tick": per_tick(s), "calls": calls[key]}
                 for key, s in sorted(callback_s.items(), key=lambda kv: -kv[1])}
    rest_s = wall_s - sum(callback_s.values()) - publish_s[0]
    return {"trials": len(summary.trials), "ticks": ticks, "executor": executor,
            "wall_s": wall_s, "us_per_tick": per_tick(wall_s),
            "publish_us_per_tick": per_tick(publish_s[0]), "publishes": publishes[0],
            "callbacks_us_per_tick": per_tick(sum(callback_s.values())),
            "rest_us_per_tick": per_tick(rest_s), "callbacks": callbacks}


def render(res: dict[str, Any]) -> str:
    lines = [f"{res['trials']} trials, {res['ticks']} ticks, executor {res['executor']}: "
             f"{res['us_per_tick']:.1f} µs per tick",
             f"  publishing (rclpy + Fast DDS delivery)  {res['publish_us_per_tick']:6.1f} µs",
             f"  callbacks (without their publishing)  {res['callbacks_us_per_tick']:6.1f} µs:"]
    for key, figure in res["callbacks"].items():
        lines.append(f"    {key:42s} {figure['us_per_tick']:6.1f} µs  ({figure['calls']} calls)")
    lines.append(f"  the rest (executor, between trials)     {res['rest_us_per_tick']:6.1f} µs")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=12, help="first N trials (default 12)")
    parser.add_argument("--executor", choices=EXECUTOR_KINDS, default=EXECUTOR_DEFAULT)
    parser.add_argument("--json", action="store_true", help="print one JSON line instead")
    args = parser.parse_args()
    res = run(trials=args.trials, executor=args.executor)
    print(json.dumps(res) if args.json else render(res))


if __name__ == "__main__":
    main()
