"""`ros2 run mbc_daq analyzer`: records each trial into a rosbag2/MCAP bag and computes its RMS.

A thin adapter around mbc_daq.core.recorder.TrialRecorder (what goes to the bag when, in
which order, and when the trial is complete: see its docstring). It subscribes to every
recorded rig topic (mbc_plant.rig_topics.RECORDED_TOPICS) with ``raw=True`` and hands the
serialized bytes to the recorder as they arrive: tick and sample topics in runs (the messages
already waiting behind the one the executor hands over are taken in the same call,
ros_take.take_queued), G-Link progress and the plant status decoded with their codecs
(mbc_plant.rig_reports). What the recorder releases goes into the trial's bag
(mbc_daq.bag.Rosbag2McapWriter) at log time = the message's simulated stamp.

When the recorder has the whole trial the bag is closed (metadata.yaml only after a complete
MCAP; the trial descriptor and the live RMS in custom_data under the keys of mbc_daq.offline)
and ``/mbc/trial_result`` published (mbc_plant.rig_reports.TrialResult, built by
mbc_daq.analyzer_result). The live RMS is mbc_daq.core.analysis.residual_rms of the /glink/imu
bending axis with times converted by mbc_plant.sim_time.stamps_to_s: what ``ros2 run mbc_daq
analyze`` computes from the bag, bit for bit. A RecordingError (a misstamped message, a
missing sample, a failed write) is a fault of the trial, reported on /diagnostics, never an
exception that takes the node down.

Flow control: after each watermark advance of at least M ticks (and at the end) it publishes
``/mbc/analyzer/progress`` (rig_reports.AnalyzerProgress: the last fully recorded tick and
the received counts); a heartbeat with the same content every ``heartbeat_s`` lets the
server name the node that went silent if a trial stalls.
"""

from __future__ import annotations

import contextlib
import functools
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import Clock, ClockType

from mbc_daq.analyzer_result import LiveReductions, live_residual, trial_result
from mbc_daq.bag import MessageDefinitionSource, Rosbag2McapWriter
from mbc_daq.bag.qos import qos_description
from mbc_daq.bag.writer import COMPRESSIONS, WRITE_THREAD_CHOICES, uses_write_thread
from mbc_daq.core.recorder import ProgressMark, RecordingError, StreamLayout, TrialRecorder
from mbc_daq.offline.descriptor import live_custom_data
from mbc_plant import rig_topics as rt
from mbc_plant.rig_cdr import decode_imu_linear_acceleration_run
from mbc_plant.rig_node import (
    RIG_NODE_PARAMETERS,
    Endpoint,
    RigNode,
    TrialState,
    publisher_endpoint,
    subscription_endpoint,
)
from mbc_plant.rig_reports import (
    AnalyzerProgress,
    GLinkProgress,
    PlantStatus,
    ReportError,
    TrialResult,
)
from mbc_plant.ros_main import Executable, run_main, spin_until_shutdown
from mbc_plant.ros_params import ParamSpec
from mbc_plant.ros_take import take_queued
from mbc_plant.sim_time import cdr_run_stamps_ns, tick_ns_array
from mbc_plant.trial_descriptor import TrialDescriptor

TOPICS = tuple(spec.name for spec in rt.RECORDED_TOPICS)
LAYOUT = StreamLayout(
    topics=TOPICS, descriptor=rt.TRIAL,
    ticks=(rt.CLOCK, rt.SPEED_COMMAND, rt.REFERENCE, rt.JOINT_STATES, rt.SENSOR_TRUTH),
    samples=(rt.GLINK_IMU, rt.GLINK_IMU_FILTERED, rt.GLINK_TIME_REFERENCE),
    progress=rt.GLINK_PROGRESS, status=rt.PLANT_STATUS)
"""The rig's recorded topics in their recorder roles (the first sample topic: the RMS axis)."""
WRITE_EVERY_TICKS = 200
"""The recorder's write_every_ticks: it flushes to the bag at the first progress report 200
ticks past its last flush (and at the end), not at every report. The bag is the same for any
spacing; each flush has a fixed cost (the pool's sort, the batch's columns: ≈ 60 numpy calls,
docs/ARCHITECTURE.md "Performance")."""
_RUNNING = TrialState.RUNNING


def imu_bending_samples(messages: Sequence[bytes]
                        ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """(stamps ns, linear_acceleration.x) of a run of /glink/imu messages: the recorder's
    first-sample reader (rig_cdr.decode_imu_linear_acceleration_run: one array decode for a
    run of one layout, else message by message with the scalar decoder's first error)."""
    stamps, accel = decode_imu_linear_acceleration_run(messages)
    return stamps, accel[:, 0].copy()


def trial_recorder(descriptor: TrialDescriptor, cdr_bytes: bytes, writer: Rosbag2McapWriter,
                   *, report: Callable[[], None], complete: Callable[[], None]
                   ) -> TrialRecorder:
    """The recorder of a trial as the node wires it: the rig's layout and stamp readers, the
    trial's tick table and M, writing into ``writer`` every WRITE_EVERY_TICKS
    (benchmarks.recorder replays a bag through it)."""
    return TrialRecorder(
        layout=LAYOUT, tick_ns=tick_ns_array(descriptor.n_ticks, descriptor.control_rate_hz),
        progress_every_ticks=descriptor.progress_every_ticks, descriptor_cdr=cdr_bytes,
        stamps_ns=cdr_run_stamps_ns, first_samples=imu_bending_samples,
        write=functools.partial(writer.write_batch, TOPICS), report=report, complete=complete,
        write_every_ticks=WRITE_EVERY_TICKS)


COMPRESSION = ParamSpec(
    name="compression", default="zstd", choices=COMPRESSIONS, read_only=True,
    description="MCAP chunk compression of the bags (rosbag2's default is none).")
FSYNC = ParamSpec(
    name="fsync", default=True, read_only=True,
    description="fsync each bag before writing its metadata.yaml (crash safety).")
WRITE_THREAD = ParamSpec(
    name="write_thread", default="auto", choices=WRITE_THREAD_CHOICES, read_only=True,
    description="Compress and write each bag's closed chunks on a thread of the bag's own "
                "(the same bytes): on, off, or auto = on when the process may use more "
                "than one core.")
OVERWRITE = ParamSpec(
    name="overwrite", default=False, read_only=True,
    description="Replace an existing bag in a trial's bag_dir instead of failing.")
HEARTBEAT_S = ParamSpec(
    name="heartbeat_s", default=0.5, float_range=(0.01, 60.0), read_only=True,
    description="Wall-clock period of progress heartbeats during a trial (s, steady clock, "
                "also with use_sim_time); used only to diagnose a stalled trial, never for "
                "flow control.")

EXECUTABLE = Executable(
    package="mbc_daq", name="analyzer", node_name=rt.ANALYZER, params_file="daq.yaml",
    parameters=(*RIG_NODE_PARAMETERS, COMPRESSION, FSYNC, WRITE_THREAD, OVERWRITE,
                HEARTBEAT_S),
    example=("compression:=lz4", "overwrite:=true"),
    about=f"""The analyzer node alone: records every rig topic of a trial into a rosbag2 bag
    (MCAP storage) in the trial's bag_dir, knows the trial is complete by message counts,
    computes the residual RMS and publishes it on {rt.TRIAL_RESULT}; flow-control progress
    on {rt.ANALYZER_PROGRESS}. The bag directory and the analysis settings come from each
    trial descriptor ({rt.TRIAL}), not from parameters.

    It serves trials until Ctrl-C or SIGTERM (exit status 0). Run it with `ros2 run mbc_plant
    plant` and `ros2 run mbc_daq glink` on the same ROS_DOMAIN_ID, driven by `ros2 run
    mbc_profiles sweep --ros-args -p external_nodes:=true` or `ros2 run mbc_profiles
    server`. Offline re-analysis of bags is `ros2 run mbc_daq analyze`.""")


@dataclass(eq=False)
class _Trial:
    """The trial being recorded: its descriptor, bag, recorder and what the result needs."""

    descriptor: TrialDescriptor
    writer: Rosbag2McapWriter
    recorder: TrialRecorder
    final: GLinkProgress | None = None
    plant_status: PlantStatus | None = None


class AnalyzerNode(RigNode):
    """Records every rig topic of a trial and publishes its residual RMS."""

    ROLE = "analyzer (rosbag2/MCAP recorder, residual RMS)"

    def __init__(self, *, node_name: str = rt.ANALYZER, **node_kwargs: Any) -> None:
        super().__init__(node_name, parameters=EXECUTABLE.parameters, **node_kwargs)
        self._node_name = self.get_name()  # fixed at construction; rclpy asks rcl every time
        self._compression: str = self.params[COMPRESSION.name]
        self._fsync: bool = self.params[FSYNC.name]
        self._write_thread: str = self.params[WRITE_THREAD.name]
        self._background = uses_write_thread(self._write_thread)
        self._overwrite: bool = self.params[OVERWRITE.name]
        self._heartbeat_s = heartbeat_s = float(self.params[HEARTBEAT_S.name])
        self._definitions = MessageDefinitionSource()
        # every bag's topics with the profiles their publishers offer, described once
        self._bag_topics = tuple((spec.name, spec.type_name, qos_description(spec.qos()))
                                 for spec in rt.RECORDED_TOPICS)
        self._trial: _Trial | None = None
        self._reductions = LiveReductions()
        self.last_result: TrialResult | None = None

        self._progress_pub = self.create_publisher(
            DiagnosticStatus, rt.relative(rt.ANALYZER_PROGRESS), rt.event_qos())
        self._result_pub = self.create_publisher(
            DiagnosticStatus, rt.relative(rt.TRIAL_RESULT), rt.event_qos())
        self._subs: dict[str, Any] = {}
        for spec in rt.RECORDED_TOPICS:
            if spec.name == rt.TRIAL:
                continue  # recorded from the RigNode's own raw subscription
            self._subs[spec.name] = self.create_subscription(
                spec.msg_type, spec.relative_name, self._callback_for(spec.name), spec.qos(),
                raw=True)
        self._heartbeat = self.create_timer(
            heartbeat_s, self._on_heartbeat, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.finish_init()

    # -- RigNode -----------------------------------------------------------------------------

    def startup_parameters(self) -> dict[str, object]:
        return {**super().startup_parameters(), "compression": self._compression,
                "fsync": self._fsync, "write_thread": f"{self._write_thread} "
                f"({'on' if self._background else 'off'})", "overwrite": self._overwrite,
                "heartbeat_s": self._heartbeat_s}

    def prepare_trial(self, descriptor: TrialDescriptor, cdr_bytes: bytes) -> None:
        self._close_recording("superseded by a new trial")
        self._reductions.check(descriptor)  # a bad reference rule: ready ERROR, not a fault
        writer = Rosbag2McapWriter(
            Path(descriptor.bag_dir), compression=self._compression,  # type: ignore[arg-type]
            definitions=self._definitions, overwrite=self._overwrite, fsync=self._fsync,
            background=self._background)
        try:
            for name, type_name, offered in self._bag_topics:
                writer.add_topic(name, type_name, qos=offered)
        except BaseException:
            writer.abort()
            raise
        recorder = trial_recorder(descriptor, cdr_bytes, writer, report=self._publish_progress,
                                  complete=self._finish)
        self._trial = _Trial(descriptor=descriptor, writer=writer, recorder=recorder)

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
        trial, self._trial = self._trial, None
        if trial is not None and trial.writer.is_open:
            trial.writer.abort()  # no metadata.yaml: the bag stays recognisably incomplete
            if self.context.ok():  # after a shutdown the caller removes the bag anyway
                self.get_logger().warning(
                    f"trial {trial.descriptor.trial_id}: bag {trial.writer.bag_dir} left "
                    f"incomplete ({reason})")

    # -- receiving ---------------------------------------------------------------------------

    def _callback_for(self, topic: str) -> Callable[[bytes], None]:
        if topic in LAYOUT.ticks or topic in LAYOUT.samples:
            return self._stream_callback(topic)
        if topic == rt.GLINK_PROGRESS:
            return self._event_callback(topic, self._on_glink_progress)
        if topic == rt.PLANT_STATUS:
            return self._event_callback(topic, self._on_plant_status)
        raise KeyError(f"no recorder for {topic}")

    def _stream_callback(self, topic: str) -> Callable[[bytes], None]:
        """The callback of a tick or sample topic: this message and those already waiting
        behind it (a tick topic never takes more than the trial's ticks) to the recorder;
        those left once the trial is over (finished or faulted) are strays."""
        rank = LAYOUT.rank(topic)
        is_tick = topic in LAYOUT.ticks

        def on_message(first: bytes) -> None:
            trial = self._trial
            if trial is None or self.state is not _RUNNING:
                self.stray(topic)
                return
            recorder = trial.recorder
            receive = recorder.receive_ticks if is_tick else recorder.receive_samples
            messages = [first]
            limit = recorder.n_ticks - recorder.streams[rank].count - 1 if is_tick else \
                rt.STREAM_DEPTH
            try:
                if limit > 0:
                    messages += take_queued(self._subs[topic], limit=limit)
                handled = receive(rank, messages)
            except RecordingError as error:
                self.fault(error.reason)
                handled = error.handled
            except Exception as err:  # taking the queued messages failed: none was handled
                self.fault(f"{topic}: {type(err).__name__}: {err}")
                handled = 0
            if handled < len(messages):
                self.stray(topic)
        return on_message

    def _event_callback(self, topic: str, handle: Callable[[_Trial, bytes], None]
                        ) -> Callable[[bytes], None]:
        """The callback of a once-per-M-ticks topic: any error is a fault of the trial,
        reported on /diagnostics, not an exception that would take the node down."""
        def on_message(data: bytes) -> None:
            trial = self._trial
            if trial is None or self.state is not _RUNNING:
                self.stray(topic)
                return
            try:
                handle(trial, data)
            except RecordingError as error:
                self.fault(error.reason)
            except Exception as err:
                self.fault(f"{topic}: {type(err).__name__}: {err}")
        return on_message

    def _on_glink_progress(self, trial: _Trial, data: bytes) -> None:
        try:
            progress = GLinkProgress.from_cdr(data)
        except ReportError as err:
            raise RecordingError(f"{rt.GLINK_PROGRESS}: malformed progress ({err})") from None
        if progress.trial_id != trial.descriptor.trial_id:
            raise RecordingError(f"{rt.GLINK_PROGRESS}: progress of trial "
                                 f"{progress.trial_id!r} during trial "
                                 f"{trial.descriptor.trial_id!r}")
        if progress.final:
            trial.final = progress
        trial.recorder.receive_progress(
            ProgressMark(tick=progress.tick, n_samples=progress.n_samples,
                         final=progress.final), data)

    def _on_plant_status(self, trial: _Trial, data: bytes) -> None:
        try:
            status = PlantStatus.from_cdr(data)
        except ReportError as err:
            raise RecordingError(f"{rt.PLANT_STATUS}: malformed status ({err})") from None
        if status.trial_id != trial.descriptor.trial_id or trial.plant_status is not None:
            raise RecordingError(f"{rt.PLANT_STATUS}: unexpected status of trial "
                                 f"{status.trial_id!r}")
        trial.plant_status = status
        trial.recorder.receive_status(data)

    # -- reports -----------------------------------------------------------------------------

    def _progress(self, trial: _Trial) -> AnalyzerProgress:
        recorder, d = trial.recorder, trial.descriptor
        count = recorder.count
        return AnalyzerProgress(
            node=self._node_name, trial_id=d.trial_id, sweep_id=d.sweep_id,
            tick=recorder.reported_tick, n_ticks=recorder.n_ticks,
            glink_tick=recorder.glink_tick, written=recorder.written,
            clock=count(rt.CLOCK), commands=count(rt.SPEED_COMMAND),
            references=count(rt.REFERENCE), joint_states=count(rt.JOINT_STATES),
            truths=count(rt.SENSOR_TRUTH), imu=count(rt.GLINK_IMU),
            imu_filtered=count(rt.GLINK_IMU_FILTERED),
            time_references=count(rt.GLINK_TIME_REFERENCE),
            glink_progress=count(rt.GLINK_PROGRESS), plant_status=count(rt.PLANT_STATUS))

    def _publish_progress(self) -> None:
        if self._trial is not None:
            self._progress_pub.publish(self._progress(self._trial).to_cdr())

    def _on_heartbeat(self) -> None:
        if self._trial is not None and self.state is TrialState.RUNNING:
            self._publish_progress()

    def _finish(self) -> None:
        """The recorder has written every message: the RMS, the bag closed, the result."""
        trial = self._trial
        assert trial is not None and trial.final is not None and trial.plant_status is not None
        self.trial_finished()
        d, final, recorder = trial.descriptor, trial.final, trial.recorder
        # the last chunk compressed on the bag's thread while the RMS is worked out; a write
        # that failed there is raised again by close() below, which fails the trial with it
        with contextlib.suppress(Exception):
            trial.writer.seal()
        residual = live_residual(d, stamps_ns=recorder.first_sample_stamps_ns(),
                                 values=recorder.first_sample_values())
        ok, reason = not residual.error, residual.error
        try:
            trial.writer.update_custom_data(live_custom_data(
                d, rms_mps2=residual.rms_mps2, saturation_count=final.saturation_x))
            trial.writer.close()
        except Exception as err:
            trial.writer.abort()
            ok, reason = False, f"closing bag {d.bag_dir}: {type(err).__name__}: {err}"
        reduction, reference = self._reductions.add(d, rms_mps2=residual.rms_mps2,
                                                    saturation_count=final.saturation_x)
        result = trial_result(d, ok=ok, reason=reason, residual=residual,
                              reduction_pct=reduction, reference_trial_id=reference,
                              final=final, plant=trial.plant_status,
                              n_messages=recorder.written)
        self.last_result = result
        self._trial = None
        self._progress_pub.publish(self._progress(trial).to_cdr())
        self._result_pub.publish(result.to_cdr())


def main(args: Sequence[str] | None = None) -> int:
    """Run the analyzer node until shut down (``--help``: EXECUTABLE); args = the whole argv."""
    return run_main(EXECUTABLE, args=args, build=AnalyzerNode, run=spin_until_shutdown)


if __name__ == "__main__":
    sys.exit(main())
