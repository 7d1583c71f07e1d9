"""The rig's topics: names, message types, QoS, frames and who publishes/subscribes.

The single table of the node graph's protocol (docs/ARCHITECTURE.md documents it). It lives in
mbc_plant, the lowest package, so every node imports it from here and no package imports a
higher one.

QoS: every stream is reliable, KEEP_LAST with depth STREAM_DEPTH, volatile. The server never
runs more than ``window`` ticks ahead of the analyzer (at most MAX_WINDOW_TICKS), so no topic
ever has more than STREAM_DEPTH messages in flight and KEEP_LAST never drops one. The trial
descriptor is transient_local depth 1 (latched): a node that joins late still gets the current
trial. Ready reports, progress, results and faults are volatile (event_qos): a late joiner must
never see a report about an earlier trial; nodes report ready only once their ready publisher
is matched, and the server publishes a descriptor only once its ready subscription is.

Names. The constants below are the topics' *canonical* names: what they are called on the wire
in the default namespace ``/``, in bags, in messages and in the docs. Nodes create their
endpoints with :func:`relative` (the name without its leading slash), which ROS resolves
against the node's namespace: ``mbc/trial`` is ``/mbc/trial`` in ``/`` and ``/rig2/mbc/trial``
under ``-r __ns:=/rig2``, so every rig topic, the rig's clock and its ``diagnostics`` included,
belongs to its rig and two rigs share a ROS domain without seeing each other
(docs/ARCHITECTURE.md "Namespaces"). Bags record the canonical names whatever the namespace,
so a bag of ``/rig2`` equals the bag of the same trial in ``/``.
"""

from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, TimeReference

# Node names (defaults; the server's ready_nodes parameter follows remappings).
SERVER = "server"
PLANT = "plant"
GLINK = "glink"
ANALYZER = "analyzer"
SWEEP = "sweep"

# Topics: canonical names (see the module docstring; nodes use relative(name)).
TRIAL = "/mbc/trial"
READY = "/mbc/ready"
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"
SPEED_COMMAND = "/mbc/speed_command"
REFERENCE = "/mbc/reference"
JOINT_STATES = "/mbc/joint_states"
SENSOR_TRUTH = "/mbc/sensor_truth"
PLANT_STATUS = "/mbc/plant/status"
GLINK_IMU = "/glink/imu"
GLINK_IMU_FILTERED = "/glink/imu_filtered"
GLINK_TIME_REFERENCE = "/glink/time_reference"
GLINK_PROGRESS = "/glink/progress"
ANALYZER_PROGRESS = "/mbc/analyzer/progress"
TRIAL_RESULT = "/mbc/trial_result"

# Frames and names inside messages.
COMMAND_FRAME = "myrio_ao0"
GLINK_FRAME = "glink_link"
JOINT_NAME = "arm_joint"
TIME_REFERENCE_SOURCE = "glink"

STREAM_DEPTH = 1000
"""KEEP_LAST depth of every stream; ≥ the most messages a topic can have in flight."""
MAX_WINDOW_TICKS = 400
"""Largest flow-control window: with the progress period (≤ window/2) it keeps every topic's
in-flight count below STREAM_DEPTH."""
DEFAULT_WINDOW_TICKS = 200
DEFAULT_PROGRESS_EVERY_TICKS = 50


def stream_qos() -> QoSProfile:
    """Reliable, KEEP_LAST STREAM_DEPTH, volatile: the per-tick topics."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    """Reliable, KEEP_LAST 1, transient_local: the trial descriptor."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def event_qos() -> QoSProfile:
    """Reliable, KEEP_LAST 100, volatile: fault reports, progress and results."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the rig: what flows on it and between which nodes."""

    name: str
    msg_type: type
    type_name: str
    """``pkg/msg/Type``."""
    publisher: str
    subscribers: tuple[str, ...]
    qos_kind: str
    """'stream', 'latched' or 'event' (see the *_qos functions)."""
    per: str
    """How often: 'tick', 'sample', 'trial', 'progress' (every M ticks and the last)."""
    content: str

    @property
    def relative_name(self) -> str:
        """The name a node creates its endpoint with, resolved against its namespace."""
        return self.name.lstrip("/")

    def qos(self) -> QoSProfile:
        return {"stream": stream_qos, "latched": latched_qos, "event": event_qos}[
            self.qos_kind]()

    @property
    def recorded(self) -> bool:
        """The analyzer writes this topic into the trial's bag."""
        return ANALYZER in self.subscribers and self.name not in (READY, DIAGNOSTICS)


def _spec(name: str, msg_type: type, publisher: str, subscribers: tuple[str, ...],
          qos_kind: str, per: str, content: str) -> TopicSpec:
    pkg = msg_type.__module__.split(".")[0]
    return TopicSpec(name=name, msg_type=msg_type, type_name=f"{pkg}/msg/{msg_type.__name__}",
                     publisher=publisher, subscribers=subscribers, qos_kind=qos_kind, per=per,
                     content=content)


RIG_TOPICS: tuple[TopicSpec, ...] = (
    _spec(TRIAL, DiagnosticStatus, SERVER, (PLANT, GLINK, ANALYZER), "latched", "trial",
          "trial descriptor: name = trial_id, hardware_id = sweep id, values = settings "
          "(mbc_plant.trial_descriptor); level STALE = abort"),
    _spec(READY, DiagnosticStatus, "plant, glink, analyzer", (SERVER,), "event", "trial",
          "name = node, message = trial_id; level OK ready, WARN waiting, ERROR failed"),
    _spec(CLOCK, Clock, SERVER, (ANALYZER,), "stream", "tick", "simulated time t_k"),
    _spec(SPEED_COMMAND, Vector3Stamped, SERVER, (PLANT, ANALYZER), "stream", "tick",
          f"frame {COMMAND_FRAME}; x = quantised command V, y = DAC code, z = tick index k"),
    _spec(REFERENCE, JointState, SERVER, (ANALYZER,), "stream", "tick",
          f"name [{JOINT_NAME}]; position θ_ref rad, velocity ω_ref rad/s (ideal profile)"),
    _spec(JOINT_STATES, JointState, PLANT, (ANALYZER,), "stream", "tick",
          f"name [{JOINT_NAME}]; position φ rad, velocity φ̇ rad/s, effort = gearbox "
          "output torque N·m"),
    _spec(SENSOR_TRUTH, AccelStamped, PLANT, (GLINK, ANALYZER), "stream", "tick",
          f"frame {GLINK_FRAME}; linear = sensor specific force m/s² (x bending, y toward "
          "the joint, z up), angular.z = joint acceleration rad/s²"),
    _spec(PLANT_STATUS, DiagnosticStatus, PLANT, (ANALYZER,), "event", "trial",
          "after the last tick: peak motor / gearbox torque, torque-saturated ticks"),
    _spec(GLINK_IMU, Imu, GLINK, (ANALYZER,), "stream", "sample",
          f"frame {GLINK_FRAME}; stamp = aligned sample time; linear_acceleration = "
          "quantised reading m/s²; orientation and angular velocity unknown (cov[0] = −1)"),
    _spec(GLINK_IMU_FILTERED, Imu, GLINK, (ANALYZER,), "stream", "sample",
          "as /glink/imu after the causal 30 Hz Butterworth (steady-state start)"),
    _spec(GLINK_TIME_REFERENCE, TimeReference, GLINK, (ANALYZER,), "stream", "sample",
          f"stamp = aligned time, time_ref = sensor-clock time, source {TIME_REFERENCE_SOURCE}"),
    _spec(GLINK_PROGRESS, DiagnosticStatus, GLINK, (ANALYZER,), "event", "progress",
          "message = trial_id; values tick, n_samples, saturation counts, final"),
    _spec(ANALYZER_PROGRESS, DiagnosticStatus, ANALYZER, (SERVER,), "event", "progress",
          "message = trial_id; values tick (last fully recorded) and received counts"),
    _spec(TRIAL_RESULT, DiagnosticStatus, ANALYZER, (SERVER,), "event", "trial",
          "name = trial_id; values status, rms_mps2, reduction_pct, n_samples, "
          "saturation_count, bag"),
    _spec(DIAGNOSTICS, DiagnosticArray, "any node", (SERVER,), "event", "fault",
          "fault reports: level ERROR, name = node, hardware_id = trial_id"),
)
"""Every rig topic, in the order of the protocol (docs/ARCHITECTURE.md, README table)."""

RECORDED_TOPICS: tuple[TopicSpec, ...] = tuple(t for t in RIG_TOPICS if t.recorded)
"""What the analyzer records into each trial's bag, in bag order of ties (rank)."""


def topic_spec(name: str) -> TopicSpec:
    """The rig topic of a canonical name."""
    for spec in RIG_TOPICS:
        if spec.name == name:
            return spec
    raise KeyError(f"{name!r} is not a rig topic; rig topics: "
                   f"{', '.join(t.name for t in RIG_TOPICS)}")


def relative(name: str) -> str:
    """The relative name of the rig topic ``name`` (canonical): what nodes create their
    publishers and subscriptions with, so that the topic lives in the node's namespace."""
    return topic_spec(name).relative_name


CLOCK_REMAP = f"{CLOCK}:={relative(CLOCK)}"
"""Remap rule every rig node is created with: rclpy's TimeSource (``use_sim_time``) subscribes
the absolute ``/clock``; this makes it the rig's own clock, ``<namespace>/clock`` (the rule is
the identity in the default namespace)."""
