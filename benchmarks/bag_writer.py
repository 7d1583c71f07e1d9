"""Figure `bag_writer`: one trial's bag written by the rig's recorder and by the mcap package.

Two ways each, the same messages (every one of a real trial's bag, in its order):

* **encode + write** (values → bag): the rig's CDR encoders (mbc_plant.rig_cdr_encoders, what
  the nodes publish) into :class:`mbc_daq.bag.Rosbag2McapWriter` (metadata.yaml included), against
  ``mcap_ros2.writer.Writer`` (mcap-ros2-support: its own CDR serialiser, built from the same
  schema text, over ``mcap.writer.Writer``) given the messages as objects;
* **write** (CDR bytes → bag): Rosbag2McapWriter against ``mcap.writer.Writer`` configured as
  Rosbag2McapWriter used it before it packed its records itself (chunked, every index, CRCs,
  the same schemas, channels and channel metadata).

Both use zstd chunks of the same size, no fsync (the disk is not what is measured); the
constructions (encoders, schemas, channels) are inside the timed region on both sides. Each
way runs ``--repetitions`` times; printed per message: the median wall and CPU µs, and the
ratios of the medians (mcap's / ours; the CPU ratio is the steadier one on a shared machine).
Per message means per bag / its messages: the per-bag work (opening, schemas and channels,
Rosbag2McapWriter's metadata.yaml) is part of it. Before timing, the rig's encoders must give
the bag's bytes back; after it, the bags written both ways must decode (mcap + mcap_ros2) to
the same messages: sanity checks, never a timing assertion.

Input: ``--bag DIR`` (a bag, or a sweep directory: its first bag), else the default design's
first trial (the L363 reference, ≈ 27 500 messages) run through the graph into a temporary
directory first (not part of the figure). ``--messages N`` keeps the first N messages.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as McapRos2Writer
from rclpy.serialization import deserialize_message

from benchmarks._common import BenchmarkError
from benchmarks.batch import subset_request
from mbc_daq.analyzer_node import WRITE_EVERY_TICKS
from mbc_daq.bag import MessageDefinitionSource, Rosbag2McapWriter, iter_bag_messages
from mbc_daq.bag.metadata import dump_yaml
from mbc_daq.bag.qos import offered_profiles
from mbc_daq.bag.writer import DEFAULT_CHUNK_SIZE_BYTES
from mbc_daq.offline.sweep_analysis import find_bags
from mbc_plant import rig_cdr_encoders
from mbc_plant import rig_topics as rt
from mbc_profiles.sweep.graph import run_graph_sweep

REPETITIONS = 5
BATCH_MESSAGES = 7 * WRITE_EVERY_TICKS
"""Messages a write_batch call gets: about what the recorder hands over at each write
(the analyzer's WRITE_EVERY_TICKS × ≈ 7 recorded messages a tick)."""

Encode = Callable[..., bytes]


@dataclass(frozen=True)
class Recorded:
    """One message of the input bag: what each writer is given."""

    topic: str
    type_name: str
    log_time_ns: int
    cdr: bytes
    message: Any
    """The message as rclpy's object (what the rig's encoders take their values from)."""
    mcap_message: Any
    """The same message as mcap_ros2's object (what its serialiser takes)."""


def read_trial(bag_dir: Path, limit: int) -> list[Recorded]:
    """The bag's messages in file order (the recorder's), the first ``limit`` (0: all)."""
    types = {spec.type_name: spec.msg_type for spec in rt.RECORDED_TOPICS}
    [mcap_file] = bag_dir.glob("*.mcap")
    out: list[Recorded] = []
    for m, (topic, log_time_ns, obj) in zip(iter_bag_messages(bag_dir, log_time_order=False),
                                             decoded(mcap_file), strict=True):
        if (m.topic, m.log_time_ns) != (topic, log_time_ns):
            raise BenchmarkError(f"{mcap_file}: the readers disagree at message {len(out)}")
        out.append(Recorded(topic=m.topic, type_name=m.type_name, log_time_ns=m.log_time_ns,
                            cdr=m.cdr_bytes,
                            message=deserialize_message(m.cdr_bytes, types[m.type_name]),
                            mcap_message=obj))
        if len(out) == limit:
            break
    return out


def _stamp(stamp: Any) -> tuple[int, int]:
    return int(stamp.sec), int(stamp.nanosec)


def encoder_of(topic: str, first: Any) -> tuple[Encode, Callable[[Any], tuple[Any, ...]]]:
    """The rig's encoder of ``topic`` (as its node builds it, from the topic's first message)
    and the arguments it takes from a message."""
    if topic == rt.CLOCK:
        return rig_cdr_encoders.clock_encoder().encode, lambda m: _stamp(m.clock)
    if topic == rt.SPEED_COMMAND:
        return (rig_cdr_encoders.speed_command_encoder().encode,
                lambda m: (*_stamp(m.header.stamp), m.vector.x, m.vector.y, m.vector.z))
    if topic in (rt.REFERENCE, rt.JOINT_STATES):
        fields = tuple(f for f in ("position", "velocity", "effort") if len(getattr(first, f)))
        return (rig_cdr_encoders.joint_state_encoder(fields=fields).encode,
                lambda m: (*_stamp(m.header.stamp), *(getattr(m, f)[0] for f in fields)))
    if topic == rt.SENSOR_TRUTH:
        return (rig_cdr_encoders.sensor_truth_encoder().encode,
                lambda m: (*_stamp(m.header.stamp), m.accel.linear.x, m.accel.linear.y,
                           m.accel.linear.z, m.accel.angular.x, m.accel.angular.y,
                           m.accel.angular.z))
    if topic in (rt.GLINK_IMU, rt.GLINK_IMU_FILTERED):
        return (rig_cdr_encoders.imu_encoder(first).encode,
                lambda m: (*_stamp(m.header.stamp), m.linear_acceleration.x,
                           m.linear_acceleration.y, m.linear_acceleration.z))
    if topic == rt.GLINK_TIME_REFERENCE:
        return (rig_cdr_encoders.time_reference_encoder().encode,
                lambda m: (*_stamp(m.header.stamp), *_stamp(m.time_ref)))
    if rt.topic_spec(topic).type_name == "diagnostic_msgs/msg/DiagnosticStatus":
        return rig_cdr_encoders.diagnostic_status_cdr, lambda m: (m,)
    raise BenchmarkError(f"no rig encoder for {topic}")


def _topics(messages: Sequence[Recorded]) -> dict[str, Recorded]:
    """Each topic's first message, in the order topics first appear."""
    first: dict[str, Recorded] = {}
    for m in messages:
        first.setdefault(m.topic, m)
    return first


def write_rig(messages: Sequence[Recorded], bag_dir: Path, definitions: MessageDefinitionSource,
              *, encode: bool) -> None:
    """The rig's way: Rosbag2McapWriter, given the rig encoders' bytes (or the bag's)."""
    with Rosbag2McapWriter(bag_dir, definitions=definitions, overwrite=True,
                           fsync=False) as bag:
        for topic in _topics(messages):
            spec = rt.topic_spec(topic)
            bag.add_topic(topic, spec.type_name, qos=spec.qos())
        table = tuple(_topics(messages))
        rank = {topic: k for k, topic in enumerate(table)}
        encoders = {topic: encoder_of(topic, m.message)
                    for topic, m in _topics(messages).items()} if encode else {}
        for start in range(0, len(messages), BATCH_MESSAGES):
            batch = messages[start:start + BATCH_MESSAGES]
            data = [m.cdr for m in batch] if not encode else [
                encoders[m.topic][0](*encoders[m.topic][1](m.message)) for m in batch]
            bag.write_batch(table, np.array([rank[m.topic] for m in batch]),
                            np.array([m.log_time_ns for m in batch], dtype=np.int64), data)


def write_mcap_ros2(messages: Sequence[Recorded], path: Path,
                    definitions: MessageDefinitionSource) -> None:
    """mcap-ros2-support's way: mcap_ros2.writer.Writer serialising the message objects."""
    with open(path, "wb") as stream:
        writer = McapRos2Writer(stream, chunk_size=DEFAULT_CHUNK_SIZE_BYTES,
                                compression=CompressionType.ZSTD)
        schemas = {m.type_name: writer.register_msgdef(
            m.type_name, definitions.definition(m.type_name).text.decode())
            for m in _topics(messages).values()}
        for m in messages:
            writer.write_message(m.topic, schemas[m.type_name], m.mcap_message,
                                 log_time=m.log_time_ns, publish_time=m.log_time_ns)
        writer.finish()  # type: ignore[no-untyped-call,unused-ignore]


def write_mcap(messages: Sequence[Recorded], path: Path,
               definitions: MessageDefinitionSource) -> None:
    """mcap.writer.Writer as Rosbag2McapWriter used it before McapFileWriter, the bag's bytes."""
    with open(path, "wb") as stream:
        writer = McapWriter(stream, chunk_size=DEFAULT_CHUNK_SIZE_BYTES,
                            compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                            repeat_channels=True, repeat_schemas=True, use_chunking=True,
                            use_statistics=True, use_summary_offsets=True, enable_crcs=True)
        writer.start(profile="ros2", library="benchmarks.bag_writer")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, m in _topics(messages).items():
            definition = definitions.definition(m.type_name)
            if m.type_name not in schemas:
                schemas[m.type_name] = writer.register_schema(m.type_name, "ros2msg",
                                                              definition.text)
            qos = [q.to_v9_dict() for q in offered_profiles(rt.topic_spec(topic).qos())]
            channels[topic] = writer.register_channel(
                topic, "cdr", schemas[m.type_name],
                {"offered_qos_profiles": dump_yaml(qos), "topic_type_hash": definition.type_hash})
        sequences = dict.fromkeys(channels, 0)
        for m in messages:
            sequences[m.topic] += 1
            writer.add_message(channels[m.topic], m.log_time_ns, m.cdr, m.log_time_ns,
                               sequences[m.topic])
        writer.finish()  # type: ignore[no-untyped-call,unused-ignore]


def decoded(path: Path) -> Iterator[tuple[str, int, Any]]:
    """(topic, log time, mcap_ros2's decoded message) of an MCAP file, in file order."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, obj in reader.iter_decoded_messages(log_time_order=False):
            yield channel.topic, message.log_time, obj


def check_encoders(messages: Sequence[Recorded]) -> None:
    """The rig's encoders give every message's bytes as the bag holds them."""
    encoders = {topic: encoder_of(topic, m.message) for topic, m in _topics(messages).items()}
    for m in messages:
        encode, args = encoders[m.topic]
        if encode(*args(m.message)) != m.cdr:
            raise BenchmarkError(f"rig_cdr_encoders' encoder of {m.topic} does not give the bag's "
                                 f"bytes at log time {m.log_time_ns}")


def check_same_messages(a: Path, b: Path) -> bool:
    """Both files decode to the same messages (topic, log time, every field), in one order;
    whether their CDR bytes are the same too."""
    def fields(path: Path) -> Iterator[tuple[str, int, str]]:
        # each file's decoder builds its own message classes: compare the fields, which their
        # repr lists in full (floats as repr, so exactly)
        return ((topic, log_ns, repr(obj)) for topic, log_ns, obj in decoded(path))

    for k, (x, y) in enumerate(zip(fields(a), fields(b), strict=True)):
        if x != y:
            raise BenchmarkError(f"{a.name} and {b.name} decode differently at message {k}: "
                                 f"{x} vs {y}")
    return raw_messages(a) == raw_messages(b)


def raw_messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    """(topic, log time, publish time, CDR bytes) of every message of an MCAP file."""
    with open(path, "rb") as stream:
        return [(channel.topic, m.log_time, m.publish_time, m.data)
                for _, channel, m in make_reader(stream).iter_messages(log_time_order=False)]


def timed(run: Callable[[], None], repetitions: int, n: int) -> dict[str, float]:
    """Median and minimum wall / CPU µs per message of ``run`` over the repetitions."""
    wall, cpu = [], []
    for _ in range(repetitions):
        start, cpu_start = time.perf_counter(), time.process_time()
        run()
        wall.append((time.perf_counter() - start) / n * 1e6)
        cpu.append((time.process_time() - cpu_start) / n * 1e6)
    return {"us_per_message": statistics.median(wall), "min_us_per_message": min(wall),
            "cpu_us_per_message": statistics.median(cpu)}


def measure(bag_dir: Path, *, repetitions: int, limit: int) -> dict[str, Any]:
    messages = read_trial(bag_dir, limit)
    if not messages:
        raise BenchmarkError(f"{bag_dir} holds no messages")
    check_encoders(messages)
    definitions = MessageDefinitionSource()
    n = len(messages)
    with tempfile.TemporaryDirectory(prefix="mbc-bench-bag-writer-") as scratch:
        out = Path(scratch)
        rig_bag = out / "rig"
        ways = {
            "rig_encode_write": lambda: write_rig(messages, rig_bag, definitions, encode=True),
            "mcap_ros2_encode_write": lambda: write_mcap_ros2(messages, out / "mcap_ros2.mcap",
                                                              definitions),
            "rig_write": lambda: write_rig(messages, out / "rig_bytes", definitions,
                                           encode=False),
            "mcap_write": lambda: write_mcap(messages, out / "mcap.mcap", definitions),
        }
        res: dict[str, Any] = {name: timed(run, repetitions, n) for name, run in ways.items()}
        rig_mcap = rig_bag / f"{rig_bag.name}_0.mcap"
        res["encode_write_same_bytes"] = check_same_messages(rig_mcap, out / "mcap_ros2.mcap")
        res["write_same_bytes"] = check_same_messages(out / "rig_bytes" / "rig_bytes_0.mcap",
                                                      out / "mcap.mcap")
        res["mcap_file_bytes"] = rig_mcap.stat().st_size
    res.update(messages=n, repetitions=repetitions, bag=str(bag_dir),
               topics=len(_topics(messages)), same_messages=True,
               encode_write_ratio=res["mcap_ros2_encode_write"]["us_per_message"]
               / res["rig_encode_write"]["us_per_message"],
               write_ratio=res["mcap_write"]["us_per_message"]
               / res["rig_write"]["us_per_message"],
               encode_write_cpu_ratio=res["mcap_ros2_encode_write"]["cpu_us_per_message"]
               / res["rig_encode_write"]["cpu_us_per_message"],
               write_cpu_ratio=res["mcap_write"]["cpu_us_per_message"]
               / res["rig_write"]["cpu_us_per_message"])
    return res


def first_bag(path: Path) -> Path:
    bags = find_bags(path)
    if not bags:
        raise BenchmarkError(f"no bag under {path}")
    return bags[0]


def run(*, bag: Path | None = None, repetitions: int = REPETITIONS,
        messages: int = 0) -> dict[str, Any]:
    if bag is not None:
        return measure(first_bag(bag), repetitions=repetitions, limit=messages)
    with tempfile.TemporaryDirectory(prefix="mbc-bench-bag-trial-") as out:
        run_graph_sweep(subset_request(1), sweep_id="bench-bag-writer", output_dir=Path(out))
        return measure(first_bag(Path(out)), repetitions=repetitions, limit=messages)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bag", type=Path, default=None,
                        help="a bag or a sweep directory (its first bag); default: run the "
                        "design's first trial through the graph first")
    parser.add_argument("--repetitions", type=int, default=REPETITIONS)
    parser.add_argument("--messages", type=int, default=0,
                        help="the first N messages of the trial only (0: all)")
    args = parser.parse_args()
    if args.repetitions < 1 or args.messages < 0:
        parser.error("--repetitions must be ≥ 1 and --messages ≥ 0")
    print(json.dumps(run(bag=args.bag, repetitions=args.repetitions, messages=args.messages)))


if __name__ == "__main__":
    main()
