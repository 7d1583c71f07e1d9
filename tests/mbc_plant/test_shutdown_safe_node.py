"""Callbacks that run while Ctrl-C / SIGTERM shuts the context down end quietly
(mbc_plant.rig_node.ShutdownSafeNode), and a rig node reports no fault after the shutdown."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

pytestmark = pytest.mark.ros


@pytest.fixture
def context(ros_domain_id: int) -> Iterator[Any]:
    """A context of this test's own, which the test shuts down itself."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=ros_domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


def test_callbacks_raise_while_ok_and_end_quietly_after_shutdown(context: Any) -> None:
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger

    from mbc_plant.rig_node import ShutdownSafeNode

    calls: list[str] = []

    def failing(*args: Any) -> None:
        calls.append("called")
        raise RuntimeError("publisher's context is invalid")

    node = ShutdownSafeNode("guarded", context=context)
    try:
        sub = node.create_subscription(Float64, "/x", failing, 10)
        timer = node.create_timer(3600.0, failing)
        service = node.create_service(Trigger, "~/t", failing)
        wrapped = [(sub.callback, (Float64(),)), (timer.callback, ()),
                   (service.callback, (Trigger.Request(), Trigger.Response()))]
        for callback, args in wrapped:
            with pytest.raises(RuntimeError, match="context is invalid"):
                callback(*args)
        context.shutdown()
        for callback, args in wrapped:
            assert callback(*args) is None
        assert len(calls) == 2 * len(wrapped)
    finally:
        node.destroy_node()


def test_a_ctrl_c_in_a_callback_propagates_while_ok_and_ends_quietly_after_shutdown(
        context: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without rclpy's signal handlers (as here) a KeyboardInterrupt is the program's while
    the context is ok; after the shutdown it ends the callback. (With rclpy's handlers it
    always ends the callback: they shut the context down themselves.)"""
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Float64

    from mbc_plant import rig_node
    from mbc_plant.rig_node import ShutdownSafeNode

    def interrupted(msg: Float64) -> None:
        raise KeyboardInterrupt

    node = ShutdownSafeNode("guarded_ctrl_c", context=context)
    try:
        sub = node.create_subscription(Float64, "/x", interrupted, 10)
        # the handler options are process-wide state an earlier test may have changed
        monkeypatch.setattr(rig_node, "get_current_signal_handlers_options",
                            lambda: SignalHandlerOptions.NO)
        with pytest.raises(KeyboardInterrupt):
            sub.callback(Float64())
        monkeypatch.setattr(rig_node, "get_current_signal_handlers_options",
                            lambda: SignalHandlerOptions.ALL)
        assert sub.callback(Float64()) is None  # rclpy's handlers will shut the context down
        monkeypatch.setattr(rig_node, "get_current_signal_handlers_options",
                            lambda: SignalHandlerOptions.NO)
        context.shutdown()
        assert sub.callback(Float64()) is None
    finally:
        node.destroy_node()


def test_a_fault_after_shutdown_is_not_reported(context: Any) -> None:
    from mbc_plant.plant_node import PlantNode
    from mbc_plant.rig_node import TrialState

    node = PlantNode(context=context)
    try:
        node.state = TrialState.RUNNING
        node.fault("a step failed")  # while ok: published on /diagnostics, logged
        assert node.state is TrialState.FAULTED
        node.state = TrialState.RUNNING
        context.shutdown()
        node.fault("Failed to publish: publisher's context is invalid")  # no publish: no raise
        assert node.state is TrialState.FAULTED
    finally:
        node.destroy_node()


def _event_handlers(node: Any) -> list[Any]:
    from rclpy.event_handler import EventHandler

    return [w for w in node.waitables if isinstance(w, EventHandler)]


def test_endpoints_keep_rclpys_qos_event_handlers_outside_a_private_graph(context: Any) -> None:
    """A context initialised by rclpy.init (or init_context public) is not private: the
    incompatible-QoS and incompatible-type handlers of every endpoint stay."""
    from std_msgs.msg import Float64

    from mbc_plant.rig_node import ShutdownSafeNode

    node = ShutdownSafeNode("public_events", context=context)
    try:
        before = len(_event_handlers(node))  # /parameter_events' publisher has its two
        assert before == 2
        node.create_publisher(Float64, "/x", 10)
        node.create_subscription(Float64, "/x", lambda msg: None, 10)
        assert len(_event_handlers(node)) == before + 4
    finally:
        node.destroy_node()


def test_a_private_graph_leaves_out_the_default_qos_event_handlers(ros_domain_id: int) -> None:
    """In a private context a ShutdownSafeNode's endpoints get no default event handlers (its
    /parameter_events publisher neither); callbacks the caller asks for are created, and a
    plain rclpy Node on the same context keeps rclpy's defaults."""
    from rclpy.context import Context
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Float64

    from mbc_plant.private_graph import init_context
    from mbc_plant.rig_node import ShutdownSafeNode

    private = init_context(private=True, context=Context(), args=[], domain_id=ros_domain_id,
                           signal_handler_options=SignalHandlerOptions.NO)
    node = ShutdownSafeNode("private_events", context=private)
    plain = Node("plain_events", context=private)
    try:
        node.create_publisher(Float64, "/x", 10)
        node.create_subscription(Float64, "/x", lambda msg: None, 10)
        assert _event_handlers(node) == []
        node.create_publisher(Float64, "/y", 10, event_callbacks=PublisherEventCallbacks(
            incompatible_qos=lambda event: None, use_default_callbacks=False))
        node.create_subscription(Float64, "/y", lambda msg: None, 10,
                                 event_callbacks=SubscriptionEventCallbacks(
                                     matched=lambda event: None))
        # the publisher's own incompatible_qos; the subscription's matched and rclpy's two
        assert len(_event_handlers(node)) == 1 + 3
        plain.create_subscription(Float64, "/x", lambda msg: None, 10)
        assert len(_event_handlers(plain)) == 2 + 2
    finally:
        plain.destroy_node()
        node.destroy_node()
        private.try_shutdown()
