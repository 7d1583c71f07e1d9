"""`ros2 run mbc_daq analyzer`: records each trial into a rosbag2/MCAP bag and computes its RMS.

Subscribes to every recorded rig topic (mbc_plant.rig_topics.RECORDED_TOPICS) with
``raw=True`` and writes the serialized bytes as they arrived into the trial's bag
(mbc_daq.bag.Rosbag2McapWriter) at log time = the message's simulated stamp: ticks at t_k,
G-Link samples at their aligned instant, the trial descriptor at 0, G-Link progress at its
tick, the plant status at the last tick.

Deterministic bags. Messages of different topics arrive in an order that depends on
scheduling, so the analyzer buffers them and writes in the total order (log time, topic rank
in RECORDED_TOPICS, index on the topic) up to a watermark below which nothing can still
arrive: the last tick every tick topic has delivered and the last G-Link progress whose
sample count has been received in full. Two runs, or one process and four, therefore write
the same messages in the same order.

Completion is decided by counts, never by time: n_ticks messages on each tick topic, the
plant status, and the G-Link's final progress with every sample it counts received on each
sample topic. Then the bag is closed (metadata.yaml only after a complete MCAP; the trial
descriptor and the live RMS in custom_data under the keys of mbc_daq.offline) and
``/mbc/trial_result`` published. The live RMS is mbc_daq.core.analysis.residual_rms of the
/glink/imu bending axis with times converted by mbc_daq.offline.stamps_to_s: what
``ros2 run mbc_daq analyze`` computes from the bag, bit for bit.

Flow control: after each watermark advance of at least M ticks (and at the end) it publishes
``/mbc/analyzer/progress`` (DiagnosticStatus, message = trial_id, values ``tick`` = last fully
recorded tick and the received counts); a heartbeat with the same content every
``heartbeat_s`` lets the server name the node that went silent if a trial stalls.
"""

from __future__ import annotations

import bisect
import json
import sys
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu

from mbc_daq.bag import MessageDefinitionSource, Rosbag2McapWriter
from mbc_daq.core.analysis import (
    AnalysisError,
    TrialMeasurement,
    reduction_table,
    residual_rms,
)
from mbc_daq.offline import DESCRIPTOR_KEY, LIVE_RMS_KEY, LIVE_SATURATION_KEY, stamps_to_s
from mbc_plant import rig_topics as rt
from mbc_plant.rig_node import (
    Endpoint,
    RigNode,
    TrialState,
    publisher_endpoint,
    run_node_main,
    subscription_endpoint,
)
from mbc_plant.ros_params import declare
from mbc_plant.sim_time import cdr_stamp_ns, tick_ns_table
from mbc_plant.trial_descriptor import (
    LEVEL_ERROR,
    LEVEL_OK,
    TrialDescriptor,
    key_values,
    values_dict,
)

STATUS_OK = "ok"
STATUS_FAILED = "failed"

RANK = {spec.name: i for i, spec in enumerate(rt.RECORDED_TOPICS)}
TICK_TOPICS = (rt.CLOCK, rt.SPEED_COMMAND, rt.REFERENCE, rt.JOINT_STATES, rt.SENSOR_TRUTH)
SAMPLE_TOPICS = (rt.GLINK_IMU, rt.GLINK_IMU_FILTERED, rt.GLINK_TIME_REFERENCE)
COUNT_KEYS = {rt.CLOCK: "clock", rt.SPEED_COMMAND: "commands", rt.REFERENCE: "references",
              rt.JOINT_STATES: "joint_states", rt.SENSOR_TRUTH: "truths",
              rt.GLINK_IMU: "imu", rt.GLINK_IMU_FILTERED: "imu_filtered",
              rt.GLINK_TIME_REFERENCE: "time_references", rt.GLINK_PROGRESS: "glink_progress",
              rt.PLANT_STATUS: "plant_status"}
WATERMARK_MARGIN_NS = 2
"""A sample completed by a later tick than G is stamped ≥ t_G − 1 ns (rounding)."""
COMPRESSIONS = ("zstd", "lz4", "none")


@dataclass
class _GLinkProgress:
    tick: int
    n_samples: int
    final: bool
    saturation: tuple[int, int, int]


@dataclass
class _Recording:
    """One trial being recorded."""

    descriptor: TrialDescriptor
    writer: Rosbag2McapWriter
    tick_ns: list[int]
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(RANK, 0))
    pending: list[tuple[int, int, int, bytes]] = field(default_factory=list)
    sample_ns: dict[str, list[int]] = field(
        default_factory=lambda: {name: [] for name in SAMPLE_TOPICS})
    imu_sec: list[int] = field(default_factory=list)
    imu_nanosec: list[int] = field(default_factory=list)
    imu_x: list[float] = field(default_factory=list)
    unconfirmed: deque[_GLinkProgress] = field(default_factory=deque)
    glink_tick: int = -1
    glink_final: _GLinkProgress | None = None
    plant_status: dict[str, str] | None = None
    reported_tick: int = -1
    written: int = 0

    @property
    def n_ticks(self) -> int:
        return self.descriptor.n_ticks


class AnalyzerNode(RigNode):
    """Records every rig topic of a trial and publishes its residual RMS."""

    def __init__(self, *, node_name: str = rt.ANALYZER, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self._compression = str(declare(
            self, "compression", "zstd", choices=COMPRESSIONS, read_only=True,
            description="MCAP chunk compression of the bags (rosbag2's default is none)."))
        self._fsync = bool(declare(
            self, "fsync", True, read_only=True,
            description="fsync each bag before writing its metadata.yaml (crash safety)."))
        self._overwrite = bool(declare(
            self, "overwrite", False, read_only=True,
            description="Replace an existing bag in a trial's bag_dir instead of failing."))
        heartbeat_s = float(declare(
            self, "heartbeat_s", 0.5, float_range=(0.01, 60.0), read_only=True,
            description="Wall-clock period of progress heartbeats during a trial (s); used "
                        "only to diagnose a stalled trial, never for flow control."))
        self._definitions = MessageDefinitionSource()
        self._rec: _Recording | None = None
        self._reduction_sweep: str | None = None
        self._measurements: dict[str, TrialMeasurement] = {}
        self.last_result: DiagnosticStatus | None = None

        self._progress_pub = self.create_publisher(DiagnosticStatus, rt.ANALYZER_PROGRESS,
                                                   rt.event_qos())
        self._result_pub = self.create_publisher(DiagnosticStatus, rt.TRIAL_RESULT,
                                                 rt.event_qos())
        self._subs: dict[str, Any] = {}
        for spec in rt.RECORDED_TOPICS:
            if spec.name == rt.TRIAL:
                continue  # recorded from the RigNode's own raw subscription
            self._subs[spec.name] = self.create_subscription(
                spec.msg_type, spec.name, self._guarded(spec.name, self._callback_for(spec.name)),
                spec.qos(), raw=True)
        self._heartbeat = self.create_timer(
            heartbeat_s, self._on_heartbeat, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.finish_init()

    # -- RigNode -----------------------------------------------------------------------------

    def prepare_trial(self, descriptor: TrialDescriptor, cdr_bytes: bytes) -> None:
        self._close_recording("superseded by a new trial")
        writer = Rosbag2McapWriter(
            Path(descriptor.bag_dir), compression=self._compression,  # type: ignore[arg-type]
            definitions=self._definitions, overwrite=self._overwrite, fsync=self._fsync)
        try:
            for spec in rt.RECORDED_TOPICS:
                writer.add_topic(spec.name, spec.type_name, qos=spec.qos())
        except BaseException:
            writer.abort()
            raise
        rec = _Recording(descriptor=descriptor, writer=writer,
                         tick_ns=tick_ns_table(descriptor.n_ticks, descriptor.control_rate_hz))
        rec.pending.append((0, RANK[rt.TRIAL], 0, bytes(cdr_bytes)))
        rec.counts[rt.TRIAL] = 1
        self._rec = rec

    def reset_to_rest(self) -> None:
        self._close_recording("reset")

    def stop_trial(self, reason: str) -> None:
        self._close_recording(reason)

    def required_endpoints(self) -> Sequence[Endpoint]:
        endpoints = [publisher_endpoint(self._progress_pub, rt.topic_spec(rt.ANALYZER_PROGRESS)),
                     publisher_endpoint(self._result_pub, rt.topic_spec(rt.TRIAL_RESULT))]
        endpoints += [subscription_endpoint(sub, rt.topic_spec(name))
                      for name, sub in self._subs.items()]
        return endpoints

    def _close_recording(self, reason: str) -> None:
        rec, self._rec = self._rec, None
        if rec is not None and rec.writer.is_open:
            rec.writer.abort()  # no metadata.yaml: the bag stays recognisably incomplete
            self.get_logger().warning(
                f"trial {rec.descriptor.trial_id}: bag {rec.writer.bag_dir} left incomplete "
                f"({reason})")

    # -- receiving ---------------------------------------------------------------------------

    def _guarded(self, topic: str, callback: Callable[[bytes], None]
                 ) -> Callable[[bytes], None]:
        """Any error while recording (e.g. the disk is full) is a fault of the trial, reported
        on /diagnostics, not an exception that would take the node down."""
        def guarded(data: bytes) -> None:
            try:
                callback(data)
            except Exception as err:
                self.fault(f"{topic}: {type(err).__name__}: {err}")
        return guarded

    def _callback_for(self, topic: str) -> Callable[[bytes], None]:
        rank = RANK[topic]
        if topic in TICK_TOPICS:
            def on_tick(data: bytes) -> None:
                rec = self._rec
                if rec is None or self.state is not TrialState.RUNNING:
                    self.stray(topic)
                    return
                i = rec.counts[topic]
                ns = cdr_stamp_ns(data)
                if i >= rec.n_ticks or ns != rec.tick_ns[i]:
                    self.fault(f"{topic}: message {i} stamped {ns} ns, expected tick {i} of "
                               f"{rec.n_ticks} at "
                               f"{rec.tick_ns[i] if i < rec.n_ticks else None} ns")
                    return
                rec.counts[topic] = i + 1
                rec.pending.append((ns, rank, i, data))
                self._advance(rec)
            return on_tick
        if topic == rt.GLINK_IMU:
            return self._on_imu
        if topic in SAMPLE_TOPICS:
            def on_sample(data: bytes) -> None:
                rec = self._rec
                if rec is None or self.state is not TrialState.RUNNING:
                    self.stray(topic)
                    return
                i = rec.counts[topic]
                ns = cdr_stamp_ns(data)
                rec.sample_ns[topic].append(ns)
                rec.counts[topic] = i + 1
                rec.pending.append((ns, rank, i, data))
                self._advance(rec)
            return on_sample
        if topic == rt.GLINK_PROGRESS:
            return self._on_glink_progress
        if topic == rt.PLANT_STATUS:
            return self._on_plant_status
        raise KeyError(f"no recorder for {topic}")

    def _on_imu(self, data: bytes) -> None:
        rec = self._rec
        if rec is None or self.state is not TrialState.RUNNING:
            self.stray(rt.GLINK_IMU)
            return
        msg = deserialize_message(data, Imu)
        stamp = msg.header.stamp
        sec, nanosec = int(stamp.sec), int(stamp.nanosec)
        ns = sec * 1_000_000_000 + nanosec
        times = rec.sample_ns[rt.GLINK_IMU]
        if times and ns <= times[-1]:
            self.fault(f"{rt.GLINK_IMU}: sample {len(times)} stamped {ns} ns is not after the "
                       f"previous one ({times[-1]} ns)")
            return
        i = rec.counts[rt.GLINK_IMU]
        times.append(ns)
        rec.imu_sec.append(sec)
        rec.imu_nanosec.append(nanosec)
        rec.imu_x.append(float(msg.linear_acceleration.x))
        rec.counts[rt.GLINK_IMU] = i + 1
        rec.pending.append((ns, RANK[rt.GLINK_IMU], i, data))
        self._advance(rec)

    def _on_glink_progress(self, data: bytes) -> None:
        rec = self._rec
        if rec is None or self.state is not TrialState.RUNNING:
            self.stray(rt.GLINK_PROGRESS)
            return
        status = deserialize_message(data, DiagnosticStatus)
        if status.message != rec.descriptor.trial_id:
            self.fault(f"{rt.GLINK_PROGRESS}: progress of trial {status.message!r} during "
                       f"trial {rec.descriptor.trial_id!r}")
            return
        try:
            values = values_dict(status)
            progress = _GLinkProgress(
                tick=int(values["tick"]), n_samples=int(values["n_samples"]),
                final=values["final"] == "1",
                saturation=(int(values["saturation_x"]), int(values["saturation_y"]),
                            int(values["saturation_z"])))
        except (KeyError, ValueError) as err:
            self.fault(f"{rt.GLINK_PROGRESS}: malformed progress ({err!r})")
            return
        if not 0 <= progress.tick < rec.n_ticks:
            self.fault(f"{rt.GLINK_PROGRESS}: tick {progress.tick} outside the trial's "
                       f"{rec.n_ticks} ticks")
            return
        i = rec.counts[rt.GLINK_PROGRESS]
        rec.counts[rt.GLINK_PROGRESS] = i + 1
        rec.unconfirmed.append(progress)
        rec.pending.append((rec.tick_ns[progress.tick], RANK[rt.GLINK_PROGRESS], i, data))
        self._advance(rec)

    def _on_plant_status(self, data: bytes) -> None:
        rec = self._rec
        if rec is None or self.state is not TrialState.RUNNING:
            self.stray(rt.PLANT_STATUS)
            return
        status = deserialize_message(data, DiagnosticStatus)
        if status.message != rec.descriptor.trial_id or rec.plant_status is not None:
            self.fault(f"{rt.PLANT_STATUS}: unexpected status of trial {status.message!r}")
            return
        rec.plant_status = values_dict(status)
        rec.counts[rt.PLANT_STATUS] = 1
        rec.pending.append((rec.tick_ns[-1], RANK[rt.PLANT_STATUS], 0, data))
        self._advance(rec)

    # -- watermark, flow control, completion ---------------------------------------------------

    def _advance(self, rec: _Recording) -> None:
        counts = rec.counts
        n_sample = min(counts[rt.GLINK_IMU], counts[rt.GLINK_IMU_FILTERED],
                       counts[rt.GLINK_TIME_REFERENCE])
        while rec.unconfirmed and rec.unconfirmed[0].n_samples <= n_sample:
            progress = rec.unconfirmed.popleft()
            rec.glink_tick = progress.tick
            if progress.final:
                rec.glink_final = progress
        last_tick = min(counts[rt.CLOCK], counts[rt.SPEED_COMMAND], counts[rt.REFERENCE],
                        counts[rt.JOINT_STATES], counts[rt.SENSOR_TRUTH]) - 1
        recorded = min(last_tick, rec.glink_tick)
        if rec.glink_final is not None and rec.plant_status is not None and \
                last_tick == rec.n_ticks - 1:
            self._finish(rec)
            return
        if rec.glink_tick < 0 or \
                recorded - rec.reported_tick < rec.descriptor.progress_every_ticks:
            return
        watermark = rec.tick_ns[rec.glink_tick] - WATERMARK_MARGIN_NS
        if last_tick + 1 < rec.n_ticks:
            watermark = min(watermark, rec.tick_ns[last_tick + 1])
        self._flush(rec, watermark)
        rec.reported_tick = recorded
        self._publish_progress(rec)

    def _flush(self, rec: _Recording, watermark_ns: int | None) -> None:
        """Write every pending message with log time < watermark (all if None), in order."""
        pending = rec.pending
        pending.sort()
        end = len(pending) if watermark_ns is None else bisect.bisect_left(
            pending, (watermark_ns,))
        writer = rec.writer
        topics = [spec.name for spec in rt.RECORDED_TOPICS]
        for ns, rank, _, data in pending[:end]:
            writer.write(topics[rank], data, ns)
        rec.written += end
        del pending[:end]

    def _progress_values(self, rec: _Recording) -> dict[str, str]:
        values = {"tick": str(rec.reported_tick), "n_ticks": str(rec.n_ticks),
                  "glink_tick": str(rec.glink_tick), "written": str(rec.written)}
        for topic, key in COUNT_KEYS.items():
            values[key] = str(rec.counts[topic])
        return values

    def _publish_progress(self, rec: _Recording) -> None:
        status = DiagnosticStatus(level=bytes([LEVEL_OK]), name=self.get_name(),
                                  message=rec.descriptor.trial_id,
                                  hardware_id=rec.descriptor.sweep_id,
                                  values=key_values(self._progress_values(rec)))
        self._progress_pub.publish(status)

    def _on_heartbeat(self) -> None:
        rec = self._rec
        if rec is not None and self.state is TrialState.RUNNING:
            self._publish_progress(rec)

    def _live_reduction(self, d: TrialDescriptor, rms: float | None, saturation: int
                        ) -> tuple[float | None, str | None]:
        """Reduction vs the arm's reference among this sweep's trials so far (SPEC §3, via
        mbc_daq.core.analysis.reduction_table). Provisional until every reference candidate
        has run; in the paper's order they are each arm's first trials. The sweep's
        summary.json holds the final figures."""
        if d.sweep_id != self._reduction_sweep:
            self._reduction_sweep = d.sweep_id
            self._measurements = {}
        self._measurements[d.trial_id] = TrialMeasurement(
            trial_id=d.trial_id, arm=d.arm, family=d.family, params=dict(d.params),
            rms_mps2=rms, saturation_count=saturation)
        report = reduction_table(self._measurements.values())
        row = next(r for r in report.rows if r.trial_id == d.trial_id)
        return row.reduction_pct, report.reference(d.arm).trial_id

    def _finish(self, rec: _Recording) -> None:
        assert rec.glink_final is not None and rec.plant_status is not None
        final = rec.glink_final
        n = final.n_samples
        problems = [f"{topic} has {rec.counts[topic]} samples, the G-Link emitted {n}"
                    for topic in SAMPLE_TOPICS if rec.counts[topic] != n]
        imu_ns = rec.sample_ns[rt.GLINK_IMU]
        problems += [f"{topic} stamps differ from {rt.GLINK_IMU}" for topic in SAMPLE_TOPICS[1:]
                     if rec.sample_ns[topic] != imu_ns]
        if problems:
            self.fault("; ".join(problems))
            return
        self._flush(rec, None)
        self.trial_finished()
        self._rec = None
        d = rec.descriptor
        status, reason, rms, n_window = STATUS_OK, "", None, 0
        try:
            t_s = stamps_to_s(np.asarray(rec.imu_sec, dtype=np.int64),
                              np.asarray(rec.imu_nanosec, dtype=np.int64))
            residual = residual_rms(t_s, np.asarray(rec.imu_x, dtype=np.float64),
                                    t_m_s=d.t_m_s, sample_rate_hz=d.daq_rate_hz,
                                    t_r_s=d.t_r_s, cutoff_hz=d.cutoff_hz, order=d.filter_order)
            rms, n_window = residual.rms_mps2, residual.n_window
        except AnalysisError as err:
            status, reason = STATUS_FAILED, f"residual RMS: {err}"
        saturation = final.saturation[0]
        try:
            rec.writer.update_custom_data(live_custom_data(d, rms_mps2=rms,
                                                           saturation_count=saturation))
            rec.writer.close()
        except Exception as err:
            rec.writer.abort()
            status, reason = STATUS_FAILED, f"closing bag {d.bag_dir}: {type(err).__name__}: " \
                                            f"{err}"
        reduction, reference = self._live_reduction(d, rms, saturation)
        values = {
            "status": status, "reason": reason,
            "rms_mps2": "none" if rms is None else repr(rms),
            "reduction_pct": "none" if reduction is None else repr(reduction),
            "reference_trial_id": reference or "none",
            "n_samples": str(n), "n_window": str(n_window),
            "saturation_count": str(saturation),
            "saturation_y": str(final.saturation[1]), "saturation_z": str(final.saturation[2]),
            "bag": str(Path(d.bag_dir)), "n_messages": str(rec.written),
            **{k: v for k, v in rec.plant_status.items() if k != "n_ticks"},
        }
        result = DiagnosticStatus(level=bytes([LEVEL_OK if status == STATUS_OK else LEVEL_ERROR]),
                                  name=d.trial_id, message=reason or "ok",
                                  hardware_id=d.sweep_id, values=key_values(values))
        self.last_result = result
        rec.reported_tick = rec.n_ticks - 1
        self._publish_progress(rec)
        self._result_pub.publish(result)


def live_custom_data(descriptor: TrialDescriptor, *, rms_mps2: float | None,
                     saturation_count: int) -> dict[str, str]:
    """The bag's custom_data: the descriptor as JSON (every key as a string) under
    mbc_daq.offline.DESCRIPTOR_KEY, the live RMS (repr) and the saturation count."""
    out = {DESCRIPTOR_KEY: json.dumps(descriptor.to_mapping(), allow_nan=False),
           LIVE_SATURATION_KEY: str(int(saturation_count))}
    if rms_mps2 is not None:
        out[LIVE_RMS_KEY] = repr(float(rms_mps2))
    return out


def main(args: Sequence[str] | None = None) -> int:
    """Run the analyzer node until shut down."""
    return run_node_main(lambda: AnalyzerNode(), args=args, program="analyzer")


if __name__ == "__main__":
    sys.exit(main())
