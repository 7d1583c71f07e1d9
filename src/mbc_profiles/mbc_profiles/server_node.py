"""`ros2 run mbc_profiles server`: the profile server, the myRIO's clock (docs/ARCHITECTURE.md).

A thin adapter around mbc_profiles.core.command.command_batch. For each trial it

1. waits until its /mbc/ready, progress and result subscriptions are matched to the nodes
   (``ready_nodes``), then publishes the trial descriptor on ``/mbc/trial``;
2. waits for ``/mbc/ready`` level OK from every ready node for this trial, and for its own
   tick publishers to be matched (plant and analyzer on the command, analyzer on the rest);
3. for k = 0 … n_ticks − 1 publishes ``/clock`` (t_k), ``/mbc/speed_command`` (Vector3Stamped,
   frame "myrio_ao0": x = quantised volts, y = DAC code, z = k) and ``/mbc/reference``
   (JointState: θ_ref, ω_ref of the ideal profile), stamped t_k = mbc_plant.sim_time.tick_ns —
   never more than ``window`` ticks ahead of the analyzer's last reported tick. Publishing is
   driven by the analyzer's progress callbacks, or with ``real_time`` by a wall-clock timer at
   the control period;
4. finishes with the analyzer's ``/mbc/trial_result``.

Failures end the trial with a reason and an abort on ``/mbc/trial``: a node's ready ERROR or
fault report on ``/diagnostics``, or ``trial_timeout_s`` of silence (no ready report, no
analyzer progress, no result), in which case the reason names the node or topic that went
silent. Nothing else depends on wall time.

Standalone (``ros2 run mbc_profiles server``, mbc_profiles.server_standalone) it runs the one
trial named by ``trial_id`` (any arm, task and parameters) against plant, glink and analyzer
nodes running elsewhere. The parameters are the tables of mbc_profiles.server_params
(SERVER_PARAMETERS, and STANDALONE_PARAMETERS when standalone), declared by the node and
printed by ``--help``. The tick messages are written by mbc_profiles.server_ticks, the
reasons of a silent trial by mbc_profiles.server_diagnosis.
"""

from __future__ import annotations

import dataclasses
import math
import time
from enum import Enum
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from mbc_plant import rig_topics as rt
from mbc_plant.rig_cdr import CdrCodecError, DiagnosticFields, decode_diagnostic_status
from mbc_plant.rig_cdr_encoders import diagnostic_status_cdr
from mbc_plant.rig_node import ShutdownSafeNode, rig_node_kwargs, startup_line
from mbc_plant.rig_reports import AnalyzerProgress, ReadyReport, ReportError, TrialResult
from mbc_plant.ros_params import (
    ParameterOverrideError,
    declare_all,
    reject_undeclared_overrides,
)
from mbc_plant.sim_time import tick_stamps
from mbc_plant.trial_descriptor import (
    LEVEL_ERROR,
    LEVEL_OK,
    abort_status,
    descriptor_to_cdr,
    status_level,
)
from mbc_profiles.core.command import command_batch
from mbc_profiles.server_diagnosis import (
    absent_nodes_text,
    ready_wait_diagnosis,
    stall_diagnosis,
)
from mbc_profiles.server_params import (
    ARM_FILE,
    NOISE_SEED,
    OUTPUT_DIR,
    PROGRESS_EVERY,
    READY_NODES,
    REAL_TIME,
    SERVER_PARAMETERS,
    STANDALONE_PARAMETERS,
    T_R_S,
    TASK_FILE,
    TRAJECTORY,
    TRAJECTORY_JOINT,
    TRAJECTORY_TOPIC,
    TRIAL_ID,
    TRIAL_TIMEOUT_S,
    WINDOW,
    StandaloneJob,
)
from mbc_profiles.server_ticks import TickPublisher
from mbc_profiles.sweep.plan import TrialJob, TrialOutcome
from mbc_profiles.trial_msg import trial_from_descriptor

POLL_S = 0.01

class ServerState(Enum):
    IDLE = "idle"
    WAIT_GRAPH = "waiting for the nodes' endpoints"
    WAIT_READY = "waiting for ready reports"
    WAIT_MATCH = "waiting for the tick topics to match"
    RUNNING = "running"
    WAIT_RESULT = "waiting for the trial result"


class ServerBusyError(RuntimeError):
    """start_trial was called while another trial is running."""


class ProfileServer(ShutdownSafeNode):
    """Publishes the speed command and the reference tick by tick, under flow control."""

    def __init__(self, *, node_name: str = rt.SERVER, standalone: bool = False,
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **rig_node_kwargs(node_kwargs))
        values = declare_all(self, SERVER_PARAMETERS + (STANDALONE_PARAMETERS if standalone
                                                        else ()))
        self.window: int = values[WINDOW.name]
        self.progress_every: int = values[PROGRESS_EVERY.name]
        self.trial_timeout_s: float = values[TRIAL_TIMEOUT_S.name]
        self.real_time: bool = values[REAL_TIME.name]
        self.ready_nodes: tuple[str, ...] = values[READY_NODES.name]
        if self.progress_every * 2 > self.window:
            raise ParameterOverrideError(
                f"node {self.get_name()}: progress_every = {self.progress_every} must be ≤ "
                f"window / 2 = {self.window // 2} (flow control would stall)")
        self.standalone: StandaloneJob | None = None
        if standalone:
            self.standalone = StandaloneJob(
                trial_id=values[TRIAL_ID.name], arm_file=values[ARM_FILE.name],
                task_file=values[TASK_FILE.name], output_dir=values[OUTPUT_DIR.name],
                t_r_s=values[T_R_S.name], noise_seed=values[NOISE_SEED.name],
                trajectory=values[TRAJECTORY.name],
                trajectory_joint=values[TRAJECTORY_JOINT.name],
                trajectory_topic=values[TRAJECTORY_TOPIC.name])
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

        stream, event = rt.stream_qos(), rt.event_qos()
        rel = rt.relative  # every rig topic in this node's namespace (mbc_plant.rig_topics)
        self._trial_pub = self.create_publisher(DiagnosticStatus, rel(rt.TRIAL),
                                                rt.latched_qos())
        self._clock_pub = self.create_publisher(ClockMsg, rel(rt.CLOCK), stream)
        self._command_pub = self.create_publisher(Vector3Stamped, rel(rt.SPEED_COMMAND), stream)
        self._reference_pub = self.create_publisher(JointState, rel(rt.REFERENCE), stream)
        # the reports as bytes, decoded by mbc_plant.rig_reports (no message objects)
        self._ready_sub = self.create_subscription(DiagnosticStatus, rel(rt.READY),
                                                   self._on_ready, event, raw=True)
        self._progress_sub = self.create_subscription(
            DiagnosticStatus, rel(rt.ANALYZER_PROGRESS), self._on_progress, event, raw=True)
        self._result_sub = self.create_subscription(DiagnosticStatus, rel(rt.TRIAL_RESULT),
                                                    self._on_result, event, raw=True)
        self._diag_sub = self.create_subscription(DiagnosticArray, rel(rt.DIAGNOSTICS),
                                                  self._on_diagnostics, event)
        self._reset_srv = self.create_service(Trigger, "~/reset", self._on_reset)

        self._ticks = TickPublisher(clock=self._clock_pub, command=self._command_pub,
                                    reference=self._reference_pub)

        self.state = ServerState.IDLE
        self._job: TrialJob | None = None
        self._future: Future | None = None
        self._timer: Any = None
        self._pace_timer: Any = None
        self._ready: dict[str, tuple[int, str]] = {}
        self._last_event = 0.0
        self._started = 0.0
        self._pace_start = 0.0
        self._next_tick = 0
        self._acked_tick = -1
        self._progress: AnalyzerProgress | None = None
        self.tick_wall_s = 0.0
        """Wall seconds spent inside tick publishing of the last trial (for measurements)."""
        reject_undeclared_overrides(self)
        self.get_logger().info(startup_line(
            self, "profile server (myRIO clock, speed command)" if not self.standalone else
            "profile server (standalone: one trial against external nodes)", {
                "window": self.window, "progress_every": self.progress_every,
                "trial_timeout_s": self.trial_timeout_s, "real_time": self.real_time,
                "ready_nodes": list(self.ready_nodes),
                **(dataclasses.asdict(self.standalone) if self.standalone else {})}))

    # -- API -----------------------------------------------------------------------------------

    @property
    def busy(self) -> bool:
        return self.state is not ServerState.IDLE

    def start_trial(self, job: TrialJob) -> Future:
        """Begin a trial; the Future completes with its TrialOutcome (never raises)."""
        if self.busy:
            raise ServerBusyError(f"trial {self._trial_id} is still running; wait for its "
                                  "outcome")
        self._job = job
        self._future = Future()
        # the move the descriptor describes, rebuilt (what every node and bag can rebuild)
        trial = trial_from_descriptor(job.descriptor)
        command = command_batch(trial.profile, rig=job.rig, t_r_s=job.t_r_s)
        if len(command) != job.descriptor.n_ticks:
            raise ValueError(f"descriptor n_ticks = {job.descriptor.n_ticks} but the command "
                             f"has {len(command)} ticks")
        self._ticks.load(command, tick_stamps(job.descriptor.n_ticks,
                                              job.descriptor.control_rate_hz))
        self._ready = {}
        self._progress = None
        self._next_tick = 0
        self._acked_tick = -1
        self.tick_wall_s = 0.0
        self._started = self._last_event = time.monotonic()
        self.state = ServerState.WAIT_GRAPH
        self._timer = self.create_timer(POLL_S, self._on_poll, clock=self._steady)
        self._on_poll()
        return self._future

    def abort(self, reason: str) -> None:
        """End the current trial as failed (no-op when idle)."""
        if self.busy:
            self._fail(reason)

    # -- state machine ---------------------------------------------------------------------------

    @property
    def _trial_id(self) -> str:
        return "" if self._job is None else self._job.descriptor.trial_id

    def _on_poll(self) -> None:
        if self._job is None:
            return
        now = time.monotonic()
        if self.state is ServerState.WAIT_GRAPH:
            missing = self._graph_missing()
            if not missing:
                self._trial_pub.publish(descriptor_to_cdr(self._job.descriptor))
                self.state = ServerState.WAIT_READY
                self._last_event = now
        elif self.state is ServerState.WAIT_MATCH and not self._ticks.unmatched():
            self.state = ServerState.RUNNING
            self._last_event = now
            if self.real_time:
                self._pace_start = now
                self._pace_timer = self.create_timer(
                    1.0 / self._job.descriptor.control_rate_hz, self._on_pace,
                    clock=self._steady)
            else:
                self._pump()
        if self.busy and now - self._last_event > self.trial_timeout_s:
            self._fail(f"timed out after {self.trial_timeout_s:g} s of silence while "
                       f"{self.state.value}: {self._silence_reason()}")

    def _graph_missing(self) -> list[str]:
        needs = [(self._ready_sub.get_publisher_count(), len(self.ready_nodes), rt.READY),
                 (self._progress_sub.get_publisher_count(), 1, rt.ANALYZER_PROGRESS),
                 (self._result_sub.get_publisher_count(), 1, rt.TRIAL_RESULT)]
        return [f"subscription {topic} has {have} of {need} matched publishers"
                for have, need, topic in needs if have < need]

    def _absent_nodes(self) -> list[str]:
        """ready_nodes not in the ROS graph in this server's namespace (a node of the same
        name in another rig's namespace does not count)."""
        namespace = self.get_namespace()
        present = {name for name, ns in self.get_node_names_and_namespaces() if ns == namespace}
        return [n for n in self.ready_nodes if n not in present]

    def _silence_reason(self) -> str:
        absent_text = absent_nodes_text(self._absent_nodes())
        if self.state is ServerState.WAIT_GRAPH:
            return absent_text + "; ".join(self._graph_missing())
        if self.state is ServerState.WAIT_READY:
            return absent_text + ready_wait_diagnosis(self.ready_nodes, self._ready)
        if self.state is ServerState.WAIT_MATCH:
            return absent_text + "; ".join(self._ticks.unmatched())
        return absent_text + stall_diagnosis(
            self._progress, published=self._next_tick, progress_every=self.progress_every,
            n_ticks=self._job.descriptor.n_ticks if self._job else 0)

    def _decoded(self, topic: str, data: bytes) -> DiagnosticFields | None:
        """A report's fields; None, the trial failed, when its bytes are not a
        DiagnosticStatus."""
        try:
            return decode_diagnostic_status(data)
        except CdrCodecError as err:
            self._fail(f"{topic}: {err}")
            return None

    def _on_ready(self, data: bytes) -> None:
        job = self._job
        if job is None:
            return
        status = self._decoded(rt.READY, data)
        if status is None or status.message != job.descriptor.trial_id or \
                status.name not in self.ready_nodes:
            return
        try:
            ready = ReadyReport.from_fields(status)
        except ReportError as err:
            self._fail(str(err))
            return
        self._ready[ready.node] = (ready.level, ready.detail)
        if self.state is not ServerState.WAIT_READY:
            return
        self._last_event = time.monotonic()
        if ready.level == LEVEL_ERROR:
            self._fail(f"{ready.node} not ready: {ready.detail}")
            return
        if all(self._ready.get(n, (None, ""))[0] == LEVEL_OK for n in self.ready_nodes):
            self.state = ServerState.WAIT_MATCH
            self._on_poll()

    def _on_progress(self, data: bytes) -> None:
        # raw: decoded from its bytes, every M ticks (no message object)
        job = self._job
        if job is None:
            return
        try:
            progress = AnalyzerProgress.from_cdr(data)
        except ReportError as err:
            self._fail(str(err))
            return
        if progress.trial_id != job.descriptor.trial_id or \
                progress.sweep_id != job.descriptor.sweep_id:
            return
        if progress != self._progress:
            self._last_event = time.monotonic()
            self._progress = progress
        if progress.tick > self._acked_tick:
            self._acked_tick = progress.tick
            if self.state is ServerState.RUNNING and not self.real_time:
                self._pump()

    def _on_result(self, data: bytes) -> None:
        job = self._job
        if job is None:
            return
        status = self._decoded(rt.TRIAL_RESULT, data)
        if status is None or status.name != job.descriptor.trial_id or \
                status.hardware_id != job.descriptor.sweep_id:
            return
        if self.state not in (ServerState.RUNNING, ServerState.WAIT_RESULT):
            return
        if self._next_tick < job.descriptor.n_ticks:
            self._fail(f"{rt.ANALYZER} reported a result after {self._next_tick} of "
                       f"{job.descriptor.n_ticks} ticks")
            return
        try:
            result = TrialResult.from_fields(status)
        except ReportError as err:
            self._fail(str(err))
            return
        reason = "" if result.ok else f"{rt.ANALYZER}: {status.message}"
        self._finish(TrialOutcome(trial_id=job.descriptor.trial_id, ok=result.ok,
                                  reason=reason, result=result,
                                  ticks_published=self._next_tick,
                                  wall_s=time.monotonic() - self._started))

    def _on_diagnostics(self, array: DiagnosticArray) -> None:
        job = self._job
        if job is None:
            return
        for status in array.status:
            if status_level(status) == LEVEL_ERROR and \
                    status.hardware_id == job.descriptor.trial_id:
                self._fail(f"{status.name} fault: {status.message}")
                return

    def _on_reset(self, request: Any, response: Any) -> Any:
        self.abort("reset by ~/reset")
        response.success = True
        response.message = f"{self.get_name()} idle"
        return response

    # -- ticks -----------------------------------------------------------------------------------

    def _pump(self, max_ticks: int | None = None) -> None:
        """Publish every tick the window allows (at most max_ticks)."""
        job = self._job
        assert job is not None
        n_ticks = job.descriptor.n_ticks
        limit = min(n_ticks, self._acked_tick + 1 + self.window)
        if max_ticks is not None:
            limit = min(limit, self._next_tick + max_ticks)
        count = limit - self._next_tick
        if count <= 0:
            return
        start = time.perf_counter()
        self._ticks.publish(self._next_tick, limit)
        self._next_tick = limit
        self.tick_wall_s += time.perf_counter() - start
        if self._next_tick == n_ticks:
            self.state = ServerState.WAIT_RESULT

    def _on_pace(self) -> None:
        """Real-time mode: publish the ticks whose time has come on the wall clock (tick k at
        k / f_c after the first), still within the window."""
        job = self._job
        if job is None or self.state is not ServerState.RUNNING:
            return
        due = math.floor((time.monotonic() - self._pace_start) * job.descriptor.control_rate_hz)
        self._pump(max_ticks=due + 1 - self._next_tick)

    # -- ending ----------------------------------------------------------------------------------

    def _fail(self, reason: str) -> None:
        job = self._job
        if job is None:
            return
        self._trial_pub.publish(diagnostic_status_cdr(abort_status(
            trial_id=job.descriptor.trial_id, sweep_id=job.descriptor.sweep_id,
            reason=reason)))
        self.get_logger().error(f"trial {job.descriptor.trial_id} failed: {reason}")
        self._finish(TrialOutcome(trial_id=job.descriptor.trial_id, ok=False, reason=reason,
                                  ticks_published=self._next_tick,
                                  wall_s=time.monotonic() - self._started))

    def _finish(self, outcome: TrialOutcome) -> None:
        for attr in ("_timer", "_pace_timer"):
            timer = getattr(self, attr)
            if timer is not None:
                self.destroy_timer(timer)
                setattr(self, attr, None)
        future = self._future
        self.state = ServerState.IDLE
        self._job = None
        self._future = None
        if future is not None and not future.done():
            future.set_result(outcome)
