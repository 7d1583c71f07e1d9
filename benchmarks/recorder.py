"""Figure `recorder`: the analyzer's recording work per tick, without ROS and its transport.

A recorded trial's messages (a bag, or a sweep directory: its first bag) are replayed through
the recorder as the analyzer node wires it (``mbc_daq.analyzer_node.trial_recorder``: the
rig's layout and stamp readers, the trial's tick table, M and the write spacing) into a
``Rosbag2McapWriter`` (zstd, no fsync), in the arrival the composed graph gives the analyzer:
each tick topic in runs of ``--run-ticks`` ticks (the plant and the G-Link run ≈ 190 ticks a
callback), after each round of runs the samples those ticks complete, then the G-Link
progress reports they reach, one a call; the plant status last.

Timed: the calls from the first message to the trial's completion (this process's CPU: the
pool, its sorts and flushes, the MCAP packing, zstd and the chunk CRC, the progress
decoding), not the bag's close. Printed: min and median CPU µs per tick over
``--repetitions``. The bag written must hold the input's messages in the input's order (a
sanity check, never a timing assertion).

    .venv/bin/python -m benchmarks.recorder --bag <a sweep dir or a bag> [--repetitions 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks._common import BenchmarkError
from mbc_daq.analyzer_node import LAYOUT, trial_recorder
from mbc_daq.bag import MessageDefinitionSource, Rosbag2McapWriter
from mbc_daq.bag.mcap_file import McapFileReader
from mbc_daq.core.recorder import ProgressMark
from mbc_daq.offline.sweep_analysis import find_bags
from mbc_plant import rig_topics as rt
from mbc_plant.rig_node import decode_trial_message
from mbc_plant.rig_reports import GLinkProgress
from mbc_plant.trial_descriptor import TrialDescriptor

REPETITIONS = 5
RUN_TICKS = 190

Arrival = list[tuple[str, list[bytes]]]
"""(topic, a run of its messages) per recorder call, in order."""


def read_bag(bag_dir: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, bytes) of every message, in file order (the recorder's)."""
    [mcap] = bag_dir.glob("*.mcap")
    with McapFileReader(mcap) as reader:
        topic = {c.id: c.topic for c in reader.channels.values()}
        return [(topic[m.channel_id], m.log_time_ns, m.data)
                for m in reader.messages(topic, log_time_order=False)]


def graph_arrival(messages: list[tuple[str, int, bytes]], run_ticks: int) -> Arrival:
    """The messages in the graph's arrival (module doc); each topic's own order kept."""
    by_topic: dict[str, list[tuple[int, bytes]]] = {}
    for topic, log_time_ns, data in messages:
        by_topic.setdefault(topic, []).append((log_time_ns, data))
    ticks = by_topic[LAYOUT.ticks[0]]
    taken = dict.fromkeys(by_topic, 0)
    out: Arrival = []

    def upto(topic: str, end_ns: int, *, one: bool) -> None:
        stream, at = by_topic.get(topic, []), taken[topic]
        stop = at
        while stop < len(stream) and stream[stop][0] <= end_ns:
            stop += 1
        runs = [[d] for _, d in stream[at:stop]] if one else [[d for _, d in stream[at:stop]]]
        out.extend((topic, run) for run in runs if run)
        taken[topic] = stop

    for start in range(0, len(ticks), run_ticks):
        end_ns = ticks[min(start + run_ticks, len(ticks)) - 1][0]
        for topic in LAYOUT.ticks:
            out.append((topic, [d for _, d in by_topic[topic][start:start + run_ticks]]))
        for topic in LAYOUT.samples:
            upto(topic, end_ns, one=False)
        upto(LAYOUT.progress, end_ns, one=True)
    for topic in LAYOUT.samples:
        upto(topic, (1 << 63) - 1, one=False)  # the rest (none in the rig's bags)
    out.extend((LAYOUT.status, [d]) for _, d in by_topic[LAYOUT.status])
    return out


def replay(descriptor: TrialDescriptor, descriptor_cdr: bytes, arrival: Arrival,
           bag_dir: Path, definitions: MessageDefinitionSource) -> float:
    """Record the arrival into a new bag at bag_dir; the CPU seconds until completion."""
    writer = Rosbag2McapWriter(bag_dir, definitions=definitions, fsync=False)
    for spec in rt.RECORDED_TOPICS:
        writer.add_topic(spec.name, spec.type_name, qos=spec.qos())
    completed: list[float] = []
    recorder = trial_recorder(descriptor, descriptor_cdr, writer, report=lambda: None,
                              complete=lambda: completed.append(time.process_time()))
    start = time.process_time()
    for topic, run in arrival:
        rank = LAYOUT.rank(topic)
        if topic in LAYOUT.ticks:
            recorder.receive_ticks(rank, run)
        elif topic in LAYOUT.samples:
            recorder.receive_samples(rank, run)
        elif topic == LAYOUT.progress:
            progress = GLinkProgress.from_cdr(run[0])
            recorder.receive_progress(ProgressMark(
                tick=progress.tick, n_samples=progress.n_samples, final=progress.final), run[0])
        else:
            recorder.receive_status(run[0])
    if not completed:
        raise BenchmarkError(f"{bag_dir}: the replayed trial did not complete")
    writer.close()
    return completed[0] - start


def run(*, bag: Path, repetitions: int = REPETITIONS, run_ticks: int = RUN_TICKS
        ) -> dict[str, Any]:
    bags = find_bags(bag)
    if not bags:
        raise BenchmarkError(f"no bag in {bag}")
    source = bags[0]
    messages = read_bag(source)
    trial_cdr = next((d for t, _, d in messages if t == rt.TRIAL), None)
    decoded = None if trial_cdr is None else decode_trial_message(trial_cdr)[1]
    if trial_cdr is None or not isinstance(decoded, TrialDescriptor):
        raise BenchmarkError(f"{source}: no trial descriptor on {rt.TRIAL}")
    arrival = graph_arrival(messages, run_ticks)
    definitions = MessageDefinitionSource()
    cpu_s: list[float] = []
    with tempfile.TemporaryDirectory(prefix="mbc-bench-recorder-") as scratch:
        for k in range(repetitions):
            out = Path(scratch) / f"r{k}" / source.name
            cpu_s.append(replay(decoded, trial_cdr, arrival, out, definitions))
        same = read_bag(out) == messages
    if not same:
        raise BenchmarkError(f"{source}: the replayed bag does not hold the input's messages")
    n_ticks = decoded.n_ticks
    per_tick = [s / n_ticks * 1e6 for s in cpu_s]
    return {"bag": str(source), "messages": len(messages), "ticks": n_ticks,
            "calls": len(arrival), "run_ticks": run_ticks, "repetitions": repetitions,
            "cpu_us_per_tick_min": min(per_tick),
            "cpu_us_per_tick_median": statistics.median(per_tick),
            "cpu_ms_per_trial_min": min(cpu_s) * 1e3, "same_messages": same}


def render(res: dict[str, Any]) -> str:
    return (f"{res['bag']}: {res['messages']} messages, {res['ticks']} ticks, "
            f"{res['calls']} recorder calls (runs of {res['run_ticks']} ticks), "
            f"{res['repetitions']} repetitions: CPU µs per tick min "
            f"{res['cpu_us_per_tick_min']:.2f} / median {res['cpu_us_per_tick_median']:.2f} "
            f"({res['cpu_ms_per_trial_min']:.1f} ms a trial)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bag", type=Path, required=True,
                        help="a bag or a sweep directory (its first bag)")
    parser.add_argument("--repetitions", type=int, default=REPETITIONS)
    parser.add_argument("--run-ticks", type=int, default=RUN_TICKS,
                        help=f"ticks per run of a tick topic (default {RUN_TICKS})")
    parser.add_argument("--json", action="store_true", help="print one JSON line instead")
    args = parser.parse_args()
    res = run(bag=args.bag, repetitions=args.repetitions, run_ticks=args.run_ticks)
    print(json.dumps(res) if args.json else render(res))


if __name__ == "__main__":
    main()
