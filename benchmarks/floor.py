"""Figure `floor`: the transport floor, a bare rclpy chain with the graph's per-tick pattern.

Same topics, message types, QoS (mbc_plant.rig_topics), rates and lock-step flow control as
the graph (docs/ARCHITECTURE.md), no physics and no recording. Four nodes, one executor:

- server: per tick /clock, /mbc/speed_command and /mbc/reference, never more than `window`
  ticks ahead of the analyzer's last reported tick; the newly allowed ticks are published from
  the progress callback;
- plant: per command /mbc/joint_states and /mbc/sensor_truth;
- glink: per truth tick k, the samples it completes at 617 Hz (617 of 1000 ticks) on
  /glink/imu, /glink/imu_filtered and /glink/time_reference, then /glink/progress after tick k
  when (k + 1) % M == 0 and after the last tick;
- analyzer: subscribes every recorded topic raw (as the analyzer does, to record bytes) and
  counts. It reports /mbc/analyzer/progress R whenever R, the last G-Link progress tick whose
  messages are all in (every tick topic through R, the progress of R and every sample it
  completes), advances: every M ticks and at the last tick, as the graph's analyzer does.

Three variants, each on a context and nodes of its own, run one after the other:

- `raw` (the figure, us_per_tick: what the graph's nodes do): the per-tick streams are
  published as CDR bytes made by mbc_plant.rig_cdr_encoders, each message on its own, a
  callback's run of them through the publishers' handles (mbc_plant.ros_publish.
  raw_publishers), and taken raw; the plant and the glink take every message already queued
  on their tick subscription in one callback (mbc_plant.ros_take.take_queued) and publish
  each tick's messages, samples and progress in the order tick-by-tick processing would; the
  analyzer takes the messages queued on each topic in one callback too, as
  mbc_daq.analyzer_node does. The bytes of the whole trial, every tick and sample with its
  own correct stamp, are encoded before timing starts: the timed loop encodes and decodes
  nothing (making the bytes is the graph's work, not transport).
- `publish`: `raw` with every message through rclpy's ``Publisher.publish(bytes)``
  (publish_us_per_tick, publish_over_raw): what the handles save.
- `typed`: the server, plant and glink publish and take Python message objects, one message
  per callback: what a plain rclpy chain with message objects costs.

The nodes are mbc_plant.rig_node.PrivateGraphNode, as the rig's: in the private context
(the default) their endpoints have no default QoS-event handlers either.

Progress reports (one per M ticks) are DiagnosticStatus objects in both. Left out, as
once-per-trial messages: the descriptor, ready reports, the plant status and the result.

µs per tick = wall time from the first published tick to the server's receipt of the last
progress report / ticks (cpu_us_per_tick: the process's CPU time, all threads, over the same
span; less inflated than wall time when other jobs share the cores). The analyzer's counts
must come out exact on every topic, else BenchmarkError (as for a stalled chain): a floor that
dropped messages would be a wrong floor.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from rclpy.context import Context
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, TimeReference

from benchmarks._common import EXECUTOR_KINDS, BenchmarkError, make_executor, ros_context
from mbc_plant import rig_topics as rt
from mbc_plant.rig_cdr_encoders import (
    clock_encoder,
    imu_encoder,
    joint_state_encoder,
    sensor_truth_encoder,
    speed_command_encoder,
    time_reference_encoder,
)
from mbc_plant.rig_node import PrivateGraphNode
from mbc_plant.ros_publish import RawPublish, raw_publishers
from mbc_plant.ros_take import take_queued
from mbc_plant.sim_time import NS_PER_S, split_ns, tick_ns_table
from mbc_plant.spin import spin_until

SAMPLE_RATE_HZ = 617
CONTROL_RATE_HZ = 1000
GRAVITY_MPS2 = 9.80665

VARIANTS = ("raw", "publish", "typed")
"""`raw`: CDR bytes, published through the handles and drained takes, as the graph's nodes;
`publish`: the same through ``Publisher.publish``; `typed`: message objects."""

TICK_TOPICS = (rt.CLOCK, rt.SPEED_COMMAND, rt.REFERENCE, rt.JOINT_STATES, rt.SENSOR_TRUTH)
SAMPLE_TOPICS = (rt.GLINK_IMU, rt.GLINK_IMU_FILTERED, rt.GLINK_TIME_REFERENCE)
COUNTED_TOPICS = (*TICK_TOPICS, *SAMPLE_TOPICS, rt.GLINK_PROGRESS)
"""What the analyzer role subscribes and counts."""

_TYPES: dict[str, Any] = {
    rt.CLOCK: Clock, rt.SPEED_COMMAND: Vector3Stamped, rt.REFERENCE: JointState,
    rt.JOINT_STATES: JointState, rt.SENSOR_TRUTH: AccelStamped, rt.GLINK_IMU: Imu,
    rt.GLINK_IMU_FILTERED: Imu, rt.GLINK_TIME_REFERENCE: TimeReference,
    rt.GLINK_PROGRESS: DiagnosticStatus}


def samples_through(k: int) -> int:
    """Samples the G-Link has completed once tick k has arrived: sample j (at j/f_s) needs
    tick floor(j·f_c/f_s) + 1 ≤ k, i.e. j < k·f_s/f_c."""
    return 0 if k < 1 else -(-k * SAMPLE_RATE_HZ // CONTROL_RATE_HZ)


def progress_ticks(n_ticks: int, progress_every: int) -> list[int]:
    """The ticks after which the glink reports progress: (k + 1) % M == 0, and the last."""
    ticks = list(range(progress_every - 1, n_ticks, progress_every))
    if not ticks or ticks[-1] != n_ticks - 1:
        ticks.append(n_ticks - 1)
    return ticks


def needed_counts(tick: int, n_progress: int) -> dict[str, int]:
    """Messages per topic the analyzer has once everything through `tick`, the n_progress-th
    G-Link progress tick, is in."""
    counts = dict.fromkeys(TICK_TOPICS, tick + 1)
    counts.update(dict.fromkeys(SAMPLE_TOPICS, samples_through(tick)))
    counts[rt.GLINK_PROGRESS] = n_progress
    return counts


def expected_counts(n_ticks: int, progress_every: int) -> dict[str, int]:
    """Messages per topic of a whole run."""
    return needed_counts(n_ticks - 1, len(progress_ticks(n_ticks, progress_every)))


def check_counts(counts: dict[str, int], *, n_ticks: int, progress_every: int,
                 variant: str) -> None:
    """Raise BenchmarkError unless the analyzer received exactly every message."""
    expected = expected_counts(n_ticks, progress_every)
    wrong = [f"{topic} {counts.get(topic, 0)} of {n}" for topic, n in expected.items()
             if counts.get(topic, 0) != n]
    if wrong:
        raise BenchmarkError(f"the {variant} floor chain delivered wrong message counts: "
                             + ", ".join(wrong))


def _stamp(msg_stamp: Any, k: int) -> None:
    ns = k * NS_PER_S // CONTROL_RATE_HZ
    msg_stamp.sec, msg_stamp.nanosec = divmod(ns, NS_PER_S)


def _status(name: str, tick: int) -> DiagnosticStatus:
    return DiagnosticStatus(name=name, values=[KeyValue(key="tick", value=str(tick))])


class _Chain:
    """The four bare nodes: what both variants share (progress, analyzer, flow control)."""

    def __init__(self, context: Context, *, n_ticks: int, window: int,
                 progress_every: int) -> None:
        self.n_ticks, self.window, self.progress_every = n_ticks, window, progress_every
        self.stream, event = rt.stream_qos(), rt.event_qos()
        # endpoints made as the rig's nodes make them (no default QoS-event handlers in a
        # private context): the floor's wait set is the graph's, less its services
        self.nodes = [PrivateGraphNode(name, context=context) for name in
                      ("bench_server", "bench_plant", "bench_glink", "bench_analyzer")]
        server, _plant, glink, analyzer = self.nodes
        # server: the analyzer's progress releases the next ticks
        server.create_subscription(DiagnosticStatus, rt.ANALYZER_PROGRESS, self._on_progress,
                                   event)
        self.next_tick, self.acked_tick = 0, -1
        self.done = False
        # glink
        self.glink_progress_pub = glink.create_publisher(DiagnosticStatus, rt.GLINK_PROGRESS,
                                                         event)
        self.samples_sent = 0
        # analyzer
        self.counts = dict.fromkeys(COUNTED_TOPICS, 0)
        self.analyzer_subs: dict[str, Any] = {}
        for name in COUNTED_TOPICS:
            qos = event if name == rt.GLINK_PROGRESS else self.stream
            self.analyzer_subs[name] = analyzer.create_subscription(
                _TYPES[name], name, self._counter(name), qos, raw=True)
        self.progress_pub = analyzer.create_publisher(DiagnosticStatus, rt.ANALYZER_PROGRESS,
                                                      event)
        self.report_ticks = progress_ticks(n_ticks, progress_every)
        self.next_report = 0
        self.need = needed_counts(self.report_ticks[0], 1)
        self.reports = 0
        self.publishers: list[Publisher] = [self.glink_progress_pub, self.progress_pub]

    def pump(self) -> None:
        """Publish the ticks the window allows."""
        raise NotImplementedError

    def extra(self) -> dict[str, Any]:
        """Variant-specific figures for the result."""
        return {}

    def _limit(self) -> int:
        return min(self.n_ticks, self.acked_tick + 1 + self.window)

    def _on_progress(self, msg: DiagnosticStatus) -> None:
        tick = int(msg.values[0].value)
        if tick > self.acked_tick:
            self.acked_tick = tick
            if tick == self.n_ticks - 1:
                self.done = True
            else:
                self.pump()

    def _glink_progress(self, k: int) -> None:
        self.glink_progress_pub.publish(_status("glink", k))

    # analyzer --------------------------------------------------------------------------
    drain_analyzer = False
    """Whether the analyzer role takes the messages queued behind the one it is handed, as
    mbc_daq.analyzer_node does (the raw variant) or counts one per callback (typed)."""

    def _counter(self, name: str) -> Any:
        counts = self.counts
        drain = self.drain_analyzer and name != rt.GLINK_PROGRESS

        def count(_data: bytes) -> None:
            before = counts[name]
            c = before + 1
            if drain:
                c += len(take_queued(self.analyzer_subs[name], limit=rt.STREAM_DEPTH))
            counts[name] = c
            if before < self.need[name] <= c:
                self._maybe_report()
        return count

    def _maybe_report(self) -> None:
        counts, ticks = self.counts, self.report_ticks
        j = self.next_report
        while j < len(ticks) and all(counts[t] >= n for t, n in self.need.items()):
            j += 1
            if j < len(ticks):
                self.need = needed_counts(ticks[j], j + 1)
        if j > self.next_report:
            self.next_report = j
            self.reports += 1
            self.progress_pub.publish(_status("analyzer", ticks[j - 1]))

    def matched(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in self.publishers)


class _TypedChain(_Chain):
    """Server, plant and glink publish and take Python message objects."""

    def __init__(self, context: Context, **kwargs: int) -> None:
        super().__init__(context, **kwargs)
        server, plant, glink, _ = self.nodes
        stream = self.stream
        self.clock_pub = server.create_publisher(Clock, rt.CLOCK, stream)
        self.command_pub = server.create_publisher(Vector3Stamped, rt.SPEED_COMMAND, stream)
        self.reference_pub = server.create_publisher(JointState, rt.REFERENCE, stream)
        self.clock, self.command, self.reference = Clock(), Vector3Stamped(), JointState()
        self.command.header.frame_id = rt.COMMAND_FRAME
        self.reference.name = [rt.JOINT_NAME]
        self.joint_pub = plant.create_publisher(JointState, rt.JOINT_STATES, stream)
        self.truth_pub = plant.create_publisher(AccelStamped, rt.SENSOR_TRUTH, stream)
        plant.create_subscription(Vector3Stamped, rt.SPEED_COMMAND, self._on_command, stream)
        self.joint, self.truth = JointState(), AccelStamped()
        self.joint.name = [rt.JOINT_NAME]
        self.truth.header.frame_id = rt.GLINK_FRAME
        self.imu_pub = glink.create_publisher(Imu, rt.GLINK_IMU, stream)
        self.filtered_pub = glink.create_publisher(Imu, rt.GLINK_IMU_FILTERED, stream)
        self.timeref_pub = glink.create_publisher(TimeReference, rt.GLINK_TIME_REFERENCE,
                                                  stream)
        glink.create_subscription(AccelStamped, rt.SENSOR_TRUTH, self._on_truth, stream)
        self.imu, self.timeref = Imu(), TimeReference()
        self.imu.header.frame_id = rt.GLINK_FRAME
        self.timeref.source = rt.TIME_REFERENCE_SOURCE
        self.publishers += [self.clock_pub, self.command_pub, self.reference_pub,
                            self.joint_pub, self.truth_pub, self.imu_pub, self.filtered_pub,
                            self.timeref_pub]

    def pump(self) -> None:
        limit = self._limit()
        clock_stamp, command_stamp = self.clock.clock, self.command.header.stamp
        reference_stamp = self.reference.header.stamp
        for k in range(self.next_tick, limit):
            ns = k * NS_PER_S // CONTROL_RATE_HZ
            sec, nanosec = divmod(ns, NS_PER_S)
            clock_stamp.sec = command_stamp.sec = reference_stamp.sec = sec
            clock_stamp.nanosec = command_stamp.nanosec = reference_stamp.nanosec = nanosec
            self.clock_pub.publish(self.clock)
            self.command.vector.x = 0.0
            self.command.vector.y = 2048.0
            self.command.vector.z = float(k)
            self.command_pub.publish(self.command)
            self.reference.position = [0.0]
            self.reference.velocity = [0.0]
            self.reference_pub.publish(self.reference)
        self.next_tick = max(self.next_tick, limit)

    def _on_command(self, msg: Vector3Stamped) -> None:
        self.joint.header.stamp = self.truth.header.stamp = msg.header.stamp
        self.joint.position = [0.0]
        self.joint.velocity = [0.0]
        self.joint.effort = [0.0]
        self.joint_pub.publish(self.joint)
        self.truth.accel.linear.z = GRAVITY_MPS2
        self.truth.accel.angular.z = msg.vector.z  # carries k to the glink
        self.truth_pub.publish(self.truth)

    def _on_truth(self, msg: AccelStamped) -> None:
        k = int(msg.accel.angular.z)
        for j in range(self.samples_sent, samples_through(k)):
            _stamp(self.imu.header.stamp, 0)
            self.imu.header.stamp.nanosec = j * NS_PER_S // SAMPLE_RATE_HZ % NS_PER_S
            self.imu.linear_acceleration.z = GRAVITY_MPS2
            self.imu_pub.publish(self.imu)
            self.filtered_pub.publish(self.imu)
            self.timeref.header.stamp = self.imu.header.stamp
            self.timeref_pub.publish(self.timeref)
        self.samples_sent = max(self.samples_sent, samples_through(k))
        if (k + 1) % self.progress_every == 0 or k == self.n_ticks - 1:
            self._glink_progress(k)


@dataclass(frozen=True)
class TrialBytes:
    """Every per-tick and per-sample message of a run, serialized by mbc_plant.rig_cdr_encoders."""

    clock: list[bytes]
    command: list[bytes]
    reference: list[bytes]
    joint: list[bytes]
    truth: list[bytes]
    imu: list[bytes]
    filtered: list[bytes]
    time_reference: list[bytes]
    samples_through: list[int]
    """samples_through(k) per tick k."""


def trial_bytes(n_ticks: int) -> TrialBytes:
    """The run's messages with their own stamps: tick k at t_k (mbc_plant.sim_time), sample
    j at round(j / f_s) ns; the command carries k (z), the truth and the readings 1 g up."""
    clock = clock_encoder().encode
    command = speed_command_encoder(frame_id=rt.COMMAND_FRAME).encode
    reference = joint_state_encoder(joint_name=rt.JOINT_NAME,
                                    fields=("position", "velocity")).encode
    joint = joint_state_encoder(joint_name=rt.JOINT_NAME).encode
    truth = sensor_truth_encoder(frame_id=rt.GLINK_FRAME).encode
    template = Imu()
    template.header.frame_id = rt.GLINK_FRAME
    template.orientation_covariance[0] = -1.0  # not measured, as the G-Link node marks it
    template.angular_velocity_covariance[0] = -1.0
    imu = imu_encoder(template).encode
    time_reference = time_reference_encoder(source=rt.TIME_REFERENCE_SOURCE).encode
    stamps = [split_ns(ns) for ns in tick_ns_table(n_ticks, CONTROL_RATE_HZ)]
    n_samples = samples_through(n_ticks - 1)
    sample_stamps = [split_ns((2 * j * NS_PER_S + SAMPLE_RATE_HZ) // (2 * SAMPLE_RATE_HZ))
                     for j in range(n_samples)]
    readings = [imu(sec, nanosec, 0.0, 0.0, GRAVITY_MPS2) for sec, nanosec in sample_stamps]
    return TrialBytes(
        clock=[clock(sec, nanosec) for sec, nanosec in stamps],
        command=[command(sec, nanosec, 0.0, 2048.0, float(k))
                 for k, (sec, nanosec) in enumerate(stamps)],
        reference=[reference(sec, nanosec, 0.0, 0.0) for sec, nanosec in stamps],
        joint=[joint(sec, nanosec, 0.0, 0.0, 0.0) for sec, nanosec in stamps],
        truth=[truth(sec, nanosec, 0.0, 0.0, GRAVITY_MPS2, 0.0, 0.0, 0.0)
               for sec, nanosec in stamps],
        imu=readings, filtered=list(readings),
        time_reference=[time_reference(sec, nanosec, sec, nanosec)
                        for sec, nanosec in sample_stamps],
        samples_through=[samples_through(k) for k in range(n_ticks)])


class _RawChain(_Chain):
    """The graph's nodes' I/O: pre-encoded CDR bytes published, raw takes, drained runs."""

    drain_analyzer = True

    def __init__(self, context: Context, **kwargs: int) -> None:
        super().__init__(context, **kwargs)
        self.bytes = trial_bytes(self.n_ticks)
        server, plant, glink, _ = self.nodes
        stream = self.stream
        self.clock_pub = server.create_publisher(Clock, rt.CLOCK, stream)
        self.command_pub = server.create_publisher(Vector3Stamped, rt.SPEED_COMMAND, stream)
        self.reference_pub = server.create_publisher(JointState, rt.REFERENCE, stream)
        self.joint_pub = plant.create_publisher(JointState, rt.JOINT_STATES, stream)
        self.truth_pub = plant.create_publisher(AccelStamped, rt.SENSOR_TRUTH, stream)
        self.command_sub = plant.create_subscription(
            Vector3Stamped, rt.SPEED_COMMAND, self._on_command, stream, raw=True)
        self.imu_pub = glink.create_publisher(Imu, rt.GLINK_IMU, stream)
        self.filtered_pub = glink.create_publisher(Imu, rt.GLINK_IMU_FILTERED, stream)
        self.timeref_pub = glink.create_publisher(TimeReference, rt.GLINK_TIME_REFERENCE,
                                                  stream)
        self.truth_sub = glink.create_subscription(
            AccelStamped, rt.SENSOR_TRUTH, self._on_truth, stream, raw=True)
        self.publishers += [self.clock_pub, self.command_pub, self.reference_pub,
                            self.joint_pub, self.truth_pub, self.imu_pub, self.filtered_pub,
                            self.timeref_pub]
        self.plant_tick = self.glink_tick = 0
        self.plant_callbacks = self.glink_callbacks = 0

    def _publishing(self, *publishers: Publisher
                    ) -> contextlib.AbstractContextManager[tuple[RawPublish, ...]]:
        """The graph's nodes' way of publishing a run of bytes (mbc_plant.ros_publish)."""
        return raw_publishers(*publishers)

    def pump(self) -> None:
        limit = self._limit()
        b = self.bytes
        clock, command, reference = b.clock, b.command, b.reference
        with self._publishing(self.clock_pub, self.command_pub, self.reference_pub) as (
                publish_clock, publish_command, publish_reference):
            for k in range(self.next_tick, limit):
                publish_clock(clock[k])
                publish_command(command[k])
                publish_reference(reference[k])
        self.next_tick = max(self.next_tick, limit)

    def _on_command(self, _data: bytes) -> None:
        k0 = self.plant_tick
        run = 1 + len(take_queued(self.command_sub, limit=max(self.n_ticks - k0 - 1, 0)))
        joint, truth = self.bytes.joint, self.bytes.truth
        with self._publishing(self.joint_pub, self.truth_pub) as (publish_joint,
                                                                 publish_truth):
            for k in range(k0, k0 + run):
                publish_joint(joint[k])
                publish_truth(truth[k])
        self.plant_tick = k0 + run
        self.plant_callbacks += 1

    def _on_truth(self, _data: bytes) -> None:
        k0 = self.glink_tick
        run = 1 + len(take_queued(self.truth_sub, limit=max(self.n_ticks - k0 - 1, 0)))
        b = self.bytes
        imu, filtered, timeref, through = b.imu, b.filtered, b.time_reference, b.samples_through
        every, last = self.progress_every, self.n_ticks - 1
        j = self.samples_sent
        with self._publishing(self.imu_pub, self.filtered_pub, self.timeref_pub) as (
                publish_imu, publish_filtered, publish_timeref):
            for k in range(k0, k0 + run):
                end = through[k]
                for i in range(j, end):
                    publish_imu(imu[i])
                    publish_filtered(filtered[i])
                    publish_timeref(timeref[i])
                j = end
                if (k + 1) % every == 0 or k == last:
                    self._glink_progress(k)
        self.samples_sent = j
        self.glink_tick = k0 + run
        self.glink_callbacks += 1

    def extra(self) -> dict[str, Any]:
        return {"plant_callbacks": self.plant_callbacks,
                "glink_callbacks": self.glink_callbacks}


class _PublishChain(_RawChain):
    """The raw chain publishing each message through ``Publisher.publish(bytes)``: what the
    graph's own way of publishing (mbc_plant.ros_publish) saves."""

    def _publishing(self, *publishers: Publisher
                    ) -> contextlib.AbstractContextManager[tuple[RawPublish, ...]]:
        return contextlib.nullcontext(tuple(publisher.publish for publisher in publishers))


_CHAINS: dict[str, type[_Chain]] = {"raw": _RawChain, "publish": _PublishChain,
                                    "typed": _TypedChain}


def _check_options(*, variant: str, n_ticks: int, executor: str, window: int,
                   progress_every: int) -> None:
    if variant not in VARIANTS:
        raise BenchmarkError(f"variant {variant!r} is not one of {', '.join(VARIANTS)}")
    if executor not in EXECUTOR_KINDS:
        raise BenchmarkError(f"executor {executor!r} is not one of {', '.join(EXECUTOR_KINDS)}")
    if n_ticks < 1:
        raise BenchmarkError(f"ticks = {n_ticks}: need at least 1")
    if not 2 <= window <= rt.MAX_WINDOW_TICKS or not 1 <= progress_every <= window // 2:
        raise BenchmarkError(f"window = {window}, progress_every = {progress_every}: need "
                             f"2 ≤ window ≤ {rt.MAX_WINDOW_TICKS} and 1 ≤ progress_every ≤ "
                             "window / 2 (as the server), so no stream exceeds its depth")


def run(*, variant: str = "raw", n_ticks: int = 20_000, executor: str = "events",
        window: int = rt.DEFAULT_WINDOW_TICKS,
        progress_every: int = rt.DEFAULT_PROGRESS_EVERY_TICKS, domain_id: int | None = None,
        match_timeout_s: float = 30.0, timeout_s: float = 120.0) -> dict[str, Any]:
    """µs per tick of one variant of the bare chain over n_ticks on the given executor.

    Waits up to match_timeout_s for discovery, then up to timeout_s for the run: a chain
    that loses a message stalls (the analyzer never reports its tick) and raises."""
    _check_options(variant=variant, n_ticks=n_ticks, executor=executor, window=window,
                   progress_every=progress_every)
    with ros_context(domain_id) as context:
        chain: _Chain | None = None
        ex: Any = None
        try:
            chain = _CHAINS[variant](context, n_ticks=n_ticks, window=window,
                                     progress_every=progress_every)
            ex = make_executor(executor, context)
            for node in chain.nodes:
                ex.add_node(node)
            if not spin_until(ex, chain.matched, timeout_s=match_timeout_s).done:
                raise BenchmarkError(f"the {variant} floor chain's publishers never matched")
            start, cpu_start = time.perf_counter(), time.process_time()
            chain.pump()
            if not spin_until(ex, lambda: chain.done, timeout_s=timeout_s, slice_s=0.1).done:
                raise BenchmarkError(
                    f"the {variant} floor chain stalled at tick {chain.acked_tick} of "
                    f"{n_ticks}; counts {chain.counts}")
            wall_s = time.perf_counter() - start
            cpu_s = time.process_time() - cpu_start
        finally:
            if ex is not None:
                ex.shutdown()
            for node in chain.nodes if chain is not None else ():
                node.destroy_node()
    assert chain is not None
    check_counts(chain.counts, n_ticks=n_ticks, progress_every=progress_every, variant=variant)
    return {"variant": variant, "executor": executor, "ticks": n_ticks, "wall_s": wall_s,
            "us_per_tick": wall_s / n_ticks * 1e6, "cpu_us_per_tick": cpu_s / n_ticks * 1e6,
            "samples": chain.samples_sent,
            "messages": sum(chain.counts.values()), "analyzer_reports": chain.reports,
            "window": window, "progress_every": progress_every, **chain.extra()}


def measure(*, n_ticks: int = 20_000, executor: str = "events",
            domain_id: int | None = None, **options: Any) -> dict[str, Any]:
    """Every variant, one after the other (VARIANTS' order), on one domain; the raw one is
    the figure."""
    variants = {v: run(variant=v, n_ticks=n_ticks, executor=executor, domain_id=domain_id,
                       **options) for v in VARIANTS}
    raw, publish, typed = variants["raw"], variants["publish"], variants["typed"]
    return {"executor": executor, "ticks": n_ticks, "variant": "raw",
            "us_per_tick": raw["us_per_tick"], "wall_s": raw["wall_s"],
            "cpu_us_per_tick": raw["cpu_us_per_tick"],
            "publish_us_per_tick": publish["us_per_tick"],
            "publish_over_raw": publish["us_per_tick"] / raw["us_per_tick"],
            "typed_us_per_tick": typed["us_per_tick"],
            "typed_cpu_us_per_tick": typed["cpu_us_per_tick"],
            "typed_over_raw": typed["us_per_tick"] / raw["us_per_tick"],
            "samples": raw["samples"], "window": raw["window"],
            "progress_every": raw["progress_every"], "variants": variants}


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ticks", type=int, default=20_000)
    parser.add_argument("--executor", choices=EXECUTOR_KINDS, default="events")
    parser.add_argument("--domain-id", type=int, default=None)
    parser.add_argument("--raw-only", action="store_true",
                        help="the raw variant alone (the figure; make bench pairs it with "
                        "each repetition of the quick graph)")
    args = parser.parse_args(argv)
    if args.raw_only:
        print(json.dumps(run(variant="raw", n_ticks=args.ticks, executor=args.executor,
                             domain_id=args.domain_id)))
        return
    print(json.dumps(measure(n_ticks=args.ticks, executor=args.executor,
                             domain_id=args.domain_id)))


if __name__ == "__main__":
    main()
