"""What the plant, G-Link and analyzer nodes share: the trial handshake, faults and reset.

Per trial (docs/ARCHITECTURE.md):

1. ``/mbc/trial`` delivers a descriptor. The node resets to the trial's defined state
   (:meth:`RigNode.prepare_trial`, the subclass's part) and checks that every endpoint it
   needs is matched by DDS (its publishers have the subscribers the protocol names, its
   subscriptions have a publisher), polling every MATCH_POLL_S until ``match_timeout_s``.
   Only then it publishes ``/mbc/ready`` level OK (message = trial_id); while waiting level
   WARN saying what it waits for; ERROR with the reason if the descriptor is bad, the reset
   fails or the endpoints never match. Matching on both sides before the first tick is what
   makes volatile reliable topics lossless from tick 0.
2. The subclass processes its tick messages. A wrong tick index, a failing step or anything
   else unexpected is a *fault*: an ERROR status on ``/diagnostics`` (name = node, message =
   reason, hardware_id = trial_id) and the node stops processing the trial. Never a silent
   skip.
3. An abort (``/mbc/trial`` level STALE) or a new descriptor ends the current trial.
   Messages that arrive with no trial running are dropped and reported once per trial (WARN
   on ``/diagnostics``).

``~/reset`` (std_srvs/Trigger) puts the node at rest without a trial, for manual use.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping, Sequence
from enum import Enum
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions, get_current_signal_handlers_options
from rclpy.timer import Timer
from std_srvs.srv import Trigger

from mbc_plant import rig_topics as rt
from mbc_plant.private_graph import is_private
from mbc_plant.rig_reports import ReadyReport
from mbc_plant.ros_params import ParamSpec, declare_all, reject_undeclared_overrides
from mbc_plant.trial_descriptor import (
    LEVEL_ERROR,
    LEVEL_OK,
    LEVEL_WARN,
    DescriptorError,
    TrialDescriptor,
    descriptor_from_status,
    is_abort,
)

MATCH_POLL_S = 0.01

MATCH_TIMEOUT_S = ParamSpec(
    name="match_timeout_s", default=10.0, float_range=(0.01, 3600.0),
    description="Longest wait, per trial, for DDS to match this node's endpoints before it "
                "reports ready ERROR (wall seconds, steady clock: a liveness bound, also with "
                "use_sim_time).")
RIG_NODE_PARAMETERS: tuple[ParamSpec, ...] = (MATCH_TIMEOUT_S,)
"""What every rig node declares; a subclass's table starts with these."""


class TrialState(Enum):
    IDLE = "idle"
    PREPARING = "preparing"
    RUNNING = "running"
    DONE = "done"
    FAULTED = "faulted"


class Endpoint:
    """A DDS endpoint the node needs matched before it reports ready."""

    def __init__(self, label: str, count: Callable[[], int], needed: int, who: str) -> None:
        self.label = label
        self.count = count
        self.needed = needed
        self.who = who

    def missing(self) -> str | None:
        have = self.count()
        if have >= self.needed:
            return None
        return f"{self.label} has {have} of {self.needed} matched ({self.who})"


@functools.lru_cache(maxsize=4)
def decode_trial_message(cdr_bytes: bytes
                         ) -> tuple[DiagnosticStatus, TrialDescriptor | DescriptorError | None]:
    """A /mbc/trial message's bytes deserialized, and its descriptor (None for an abort, the
    DescriptorError of a bad one). The message and the descriptor are only read, never
    changed, so the rig nodes of one process share one decoding of the same bytes (≈ 0.6 ms
    each otherwise); an undecodable message raises, every time."""
    status = deserialize_message(cdr_bytes, DiagnosticStatus)
    if is_abort(status):
        return status, None
    try:
        return status, descriptor_from_status(status)
    except DescriptorError as err:
        return status, err


def publisher_endpoint(publisher: Any, spec: rt.TopicSpec) -> Endpoint:
    """A publisher that needs one matched subscription per protocol subscriber."""
    return Endpoint(f"publisher {spec.name}", publisher.get_subscription_count,
                    len(spec.subscribers), "subscribers: " + ", ".join(spec.subscribers))


def subscription_endpoint(subscription: Any, spec: rt.TopicSpec) -> Endpoint:
    """A subscription that needs its protocol publisher matched."""
    return Endpoint(f"subscription {spec.name}", subscription.get_publisher_count, 1,
                    f"publisher: {spec.publisher}")


def rig_node_kwargs(node_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Node keyword arguments of a rig node: ``cli_args`` gain the rig's clock remap
    (rig_topics.CLOCK_REMAP), so that with ``use_sim_time`` the node's clock follows its own
    rig's ``<namespace>/clock``. Appended after the caller's own ``cli_args``."""
    cli_args = [*(node_kwargs.get("cli_args") or ()), "--ros-args", "-r", rt.CLOCK_REMAP]
    return {**node_kwargs, "cli_args": cli_args}


def startup_line(node: Node, role: str, parameters: Mapping[str, object]) -> str:
    """The one INFO line a node logs when it is up: what it is, its namespace, its key
    parameters (``use_sim_time`` always)."""
    values = {**parameters, "use_sim_time": node.get_parameter("use_sim_time").value}
    return (f"{role} {node.get_fully_qualified_name()} up, namespace {node.get_namespace()}: "
            + ", ".join(f"{name}={value!r}" for name, value in values.items()))


class PrivateGraphNode(Node):
    """A Node whose publishers and subscriptions in a private graph
    (mbc_plant.private_graph.is_private of the node's context) get no QoS-event handlers
    unless the caller passes ``event_callbacks``.

    rclpy's defaults (an incompatible-QoS and an incompatible-type warning per endpoint)
    would be two waitables per endpoint in every pass over the executor's wait set, and there
    no endpoint but the process's own can ever match (docs/ARCHITECTURE.md "Performance";
    tests/graph/test_graph_protocol.py checks that the rig's own endpoints are compatible).
    Public graphs keep them. The rig's nodes (:class:`ShutdownSafeNode`) and the transport
    floor's (benchmarks.floor) are made this way alike."""

    def create_publisher(self, msg_type: Any, topic: str, qos_profile: Any,
                         **kwargs: Any) -> Any:
        if kwargs.get("event_callbacks") is None and is_private(self.context):
            kwargs["event_callbacks"] = PublisherEventCallbacks(use_default_callbacks=False)
        return super().create_publisher(msg_type, topic, qos_profile, **kwargs)

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[[Any], None],
                            qos_profile: Any, **kwargs: Any) -> Any:
        if kwargs.get("event_callbacks") is None and is_private(self.context):
            kwargs["event_callbacks"] = SubscriptionEventCallbacks(use_default_callbacks=False)
        return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)


class ShutdownSafeNode(PrivateGraphNode):
    """A Node whose callbacks end quietly when the context shut down under them.

    Ctrl-C or SIGTERM makes rclpy's signal handler shut the context down from another thread,
    possibly while a callback runs — e.g. the plant publishing a run of ~200 ticks, a
    sweep worker being stopped. The callback's next publish then raises ("publisher's context
    is invalid") and the executor would log it as [FATAL] with a traceback. Every
    subscription, timer and service callback created here is wrapped: an exception (or a
    KeyboardInterrupt) raised after the context is no longer ok ends the callback without a
    result (the trial in progress is not one anyway); any other exception propagates as
    before.

    Its endpoints follow :class:`PrivateGraphNode`.
    """

    def _quiet_after_shutdown(self, callback: Callable[..., Any]) -> Callable[..., Any]:
        context = self.context

        @functools.wraps(callback)
        def guarded(*args: Any) -> Any:
            try:
                return callback(*args)
            except KeyboardInterrupt:
                # Ctrl-C in a callback: when rclpy's signal handlers are installed they shut
                # the context down (from their own thread, possibly just after this), and the
                # spin loop ends on that; raising here only printed [FATAL] (jobs:=1 sweep)
                if context.ok() and get_current_signal_handlers_options() == \
                        SignalHandlerOptions.NO:
                    raise
                return None
            except Exception:
                if context.ok():
                    raise
                return None

        return guarded

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[[Any], None],
                            qos_profile: Any, **kwargs: Any) -> Any:
        return super().create_subscription(msg_type, topic,
                                           self._quiet_after_shutdown(callback), qos_profile,
                                           **kwargs)

    def create_timer(self, timer_period_sec: float, callback: Callable[..., Any],
                     callback_group: CallbackGroup | None = None, clock: Clock | None = None,
                     autostart: bool = True) -> Timer:
        return super().create_timer(timer_period_sec, self._quiet_after_shutdown(callback),
                                    callback_group, clock, autostart)

    def create_service(self, srv_type: Any, srv_name: str, callback: Callable[[Any, Any], Any],
                       **kwargs: Any) -> Any:
        return super().create_service(srv_type, srv_name,
                                      self._quiet_after_shutdown(callback), **kwargs)


class RigNode(ShutdownSafeNode):
    """Base of the plant, G-Link and analyzer nodes (see the module docstring).

    ``parameters`` is the node's whole table (RIG_NODE_PARAMETERS first), declared here;
    the values are in :attr:`params` by name.
    """

    ROLE = "rig node"
    """What the node is, for its start-up log line."""

    def __init__(self, node_name: str, *, parameters: Sequence[ParamSpec] = RIG_NODE_PARAMETERS,
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **rig_node_kwargs(node_kwargs))
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.params = declare_all(self, parameters)
        self.match_timeout_s: float = self.params[MATCH_TIMEOUT_S.name]
        self.trial: TrialDescriptor | None = None
        self.state = TrialState.IDLE
        self._stray_reported = False
        self._match_deadline = 0.0
        self._match_timer: Any = None
        self._waiting_for: str | None = None
        self._ready_pub = self.create_publisher(DiagnosticStatus, rt.relative(rt.READY),
                                                rt.event_qos())
        self._diag_pub = self.create_publisher(DiagnosticArray, rt.relative(rt.DIAGNOSTICS),
                                               rt.event_qos())
        self.trial_subscription = self.create_subscription(
            DiagnosticStatus, rt.relative(rt.TRIAL), self._on_trial_bytes, rt.latched_qos(),
            raw=True)
        self._reset_srv = self.create_service(Trigger, "~/reset", self._on_reset)

    # -- subclass interface ------------------------------------------------------------------

    def prepare_trial(self, descriptor: TrialDescriptor, cdr_bytes: bytes) -> None:
        """Reset to the trial's defined state; raise to report ready ERROR."""
        raise NotImplementedError

    def reset_to_rest(self) -> None:
        """Back to rest with no trial (plant at θ = 0, buffers cleared, bag closed)."""
        raise NotImplementedError

    def stop_trial(self, reason: str) -> None:
        """The current trial ends unfinished (abort, fault, new trial): drop its state."""

    def required_endpoints(self) -> Sequence[Endpoint]:
        """Endpoints that must be matched before this node reports ready."""
        return ()

    def startup_parameters(self) -> dict[str, object]:
        """The key parameters for the start-up log line (subclasses add theirs)."""
        return {"match_timeout_s": self.match_timeout_s}

    def finish_init(self) -> None:
        """Call at the end of the subclass __init__: refuse undeclared parameter overrides,
        then log the start-up line."""
        reject_undeclared_overrides(self)
        self.get_logger().info(startup_line(self, self.ROLE, self.startup_parameters()))

    # -- helpers for subclasses ----------------------------------------------------------------

    @property
    def trial_id(self) -> str:
        return "" if self.trial is None else self.trial.trial_id

    def fault(self, reason: str) -> None:
        """Report a fault of the current trial on /diagnostics and stop processing it."""
        if self.state is TrialState.FAULTED:
            return
        self.state = TrialState.FAULTED
        if not self.context.ok():  # the error is the shutdown's (Ctrl-C, SIGTERM), not the
            self.stop_trial("shut down")  # trial's, and nothing could deliver a report
            return
        self.stop_trial(reason)
        self.publish_diagnostic(LEVEL_ERROR, reason)
        self.get_logger().error(f"trial {self.trial_id}: {reason}")

    def publish_diagnostic(self, level: int, message: str) -> None:
        status = DiagnosticStatus(level=bytes([level]), name=self.get_name(),
                                  message=message, hardware_id=self.trial_id)
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)

    def stray(self, topic: str) -> None:
        """A message arrived with no trial running: dropped, reported once per trial."""
        if not self._stray_reported:
            self._stray_reported = True
            self.publish_diagnostic(
                LEVEL_WARN, f"{topic}: message with no trial running ({self.state.value}) "
                            "dropped; later ones are dropped without report")

    def trial_finished(self) -> None:
        self.state = TrialState.DONE

    # -- handshake -----------------------------------------------------------------------------

    def _publish_ready(self, level: int, message_detail: str = "") -> None:
        self._ready_pub.publish(ReadyReport(node=self.get_name(), trial_id=self.trial_id,
                                            sweep_id=self._sweep_id(), level=level,
                                            detail=message_detail).to_cdr())

    def _sweep_id(self) -> str:
        return "" if self.trial is None else self.trial.sweep_id

    def _on_trial_bytes(self, cdr_bytes: bytes) -> None:
        try:
            status, decoded = decode_trial_message(cdr_bytes)
        except Exception as err:  # a foreign publisher on /mbc/trial
            self.publish_diagnostic(LEVEL_ERROR, f"{rt.TRIAL}: undecodable message: {err}")
            return
        if decoded is None:
            if self.trial is not None and status.name == self.trial.trial_id and \
                    self.state in (TrialState.PREPARING, TrialState.RUNNING):
                self._cancel_match_wait()
                self.stop_trial(f"aborted by the server: {status.message}")
                self.state = TrialState.IDLE
                self._stray_reported = False
            return
        if self.trial is not None and self.state in (TrialState.PREPARING, TrialState.RUNNING) \
                and status.name == self.trial.trial_id \
                and status.hardware_id == self.trial.sweep_id:
            return  # the same descriptor delivered again (e.g. a second latched copy)
        if self.state in (TrialState.PREPARING, TrialState.RUNNING):
            self._cancel_match_wait()
            self.stop_trial(f"superseded by trial {status.name}")
        self._stray_reported = False
        if isinstance(decoded, DescriptorError):
            self.trial = None
            self.state = TrialState.FAULTED
            self._publish_ready_error(str(status.name), f"bad trial descriptor: {decoded}")
            return
        descriptor = decoded
        self.trial = descriptor
        try:
            self.prepare_trial(descriptor, cdr_bytes)
        except Exception as err:
            self.state = TrialState.FAULTED
            self.stop_trial(f"reset failed: {err}")
            self._publish_ready(LEVEL_ERROR, f"reset failed: {type(err).__name__}: {err}")
            return
        self.state = TrialState.PREPARING
        self._match_deadline = time.monotonic() + self.match_timeout_s
        self._waiting_for = None
        self._check_matches()

    def _publish_ready_error(self, trial_id: str, reason: str) -> None:
        self._ready_pub.publish(ReadyReport(node=self.get_name(), trial_id=trial_id,
                                            sweep_id="", level=LEVEL_ERROR,
                                            detail=reason).to_cdr())

    def _check_matches(self) -> None:
        if self.state is not TrialState.PREPARING:
            self._cancel_match_wait()
            return
        endpoints = [Endpoint(f"publisher {rt.READY}", self._ready_pub.get_subscription_count,
                              1, f"subscriber: {rt.SERVER}"), *self.required_endpoints()]
        missing = [m for m in (e.missing() for e in endpoints) if m]
        if not missing:
            self._cancel_match_wait()
            self.state = TrialState.RUNNING
            self.on_running()
            self._publish_ready(LEVEL_OK)
            return
        text = "; ".join(missing)
        if time.monotonic() >= self._match_deadline:
            self._cancel_match_wait()
            self.state = TrialState.FAULTED
            self.stop_trial("endpoints not matched")
            self._publish_ready(LEVEL_ERROR, f"not matched after {self.match_timeout_s:g} s: "
                                             f"{text}")
            return
        if text != self._waiting_for:
            self._waiting_for = text
            self._publish_ready(LEVEL_WARN, f"waiting: {text}")
        if self._match_timer is None:
            self._match_timer = self.create_timer(MATCH_POLL_S, self._check_matches,
                                                  clock=self._steady)

    def on_running(self) -> None:
        """Hook: the trial's endpoints are matched and ready is about to be reported."""

    def _cancel_match_wait(self) -> None:
        if self._match_timer is not None:
            self.destroy_timer(self._match_timer)
            self._match_timer = None

    def _on_reset(self, request: Any, response: Any) -> Any:
        self._cancel_match_wait()
        if self.state in (TrialState.PREPARING, TrialState.RUNNING):
            self.stop_trial("reset by ~/reset")
        try:
            self.reset_to_rest()
        except Exception as err:
            response.success = False
            response.message = f"reset failed: {type(err).__name__}: {err}"
            return response
        self.trial = None
        self.state = TrialState.IDLE
        self._stray_reported = False
        response.success = True
        response.message = f"{self.get_name()} at rest, no trial"
        return response
