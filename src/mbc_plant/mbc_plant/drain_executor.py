"""An rclpy SingleThreadedExecutor that takes its subscriptions' messages in loops first.

rclpy's SingleThreadedExecutor rebuilds its wait set from every entity of every node each time
it waits — in a composed rig graph 19 subscriptions, 32 services (the parameter services and
``~/reset``), timers and guard conditions (and, in a public graph, 84 QoS-event waitables:
mbc_plant.rig_node), all in Python — and it
dispatches one callback per wait through a Task, triggering its guard condition twice per
callback, so the next wait returns at once and rebuilds again. The EventsExecutor, written in
C++, has no wait set, but it wakes once per message, also for the messages a queued run has
already taken (docs/ARCHITECTURE.md "Performance").

In the rig's simulated lock-step every message is published from a callback of the same
thread and Fast DDS delivers it into the subscribers' queues before ``publish`` returns, so
after a callback the work to do is simply what is queued. :class:`DrainingExecutor`
therefore, on each ``spin_once``, first runs a *take round*: for every subscription of its
nodes, in the order the nodes were added (not rclpy's set order, which changes with the
process: the sweep adds server, plant, G-Link and analyzer in the data flow's order, so one
round carries a run of ticks down the whole chain), it takes messages in a loop
(``take_message`` until the queue is empty, at most the subscription's history depth per
round, so a callback that feeds its own topic cannot hold the round) and calls the
subscription's callback with each, as rclpy's executors do (raw bytes for a raw
subscription, with the MessageInfo when the callback asks for it). Only when a round
takes nothing does it wait, through the SingleThreadedExecutor's own machinery, on the whole
wait set: timers, services (``ros2 param`` on every node), guard conditions, waitables, tasks
and subscriptions, with the caller's timeout. While rounds keep finding messages, a
non-blocking pass over that wait set still runs at least every :data:`POLL_S`, so timers and
service requests are served during a long trial too; that pass leaves out the subscriptions
the rounds take from (``can_execute`` is False for them while it gathers), since the next
round takes their messages anyway.

Each message is still taken and handed to its callback on its own, per topic in arrival
order; only the interleaving of different topics differs from the other executors, and the
rig's results and bags do not depend on it (mbc_daq.core.recorder orders what it records).
Coroutine callbacks and callbacks of a callback group that cannot run now are left to the
base executor's path.

What a round needs of each subscription (its handle and take function, message type, raw,
round limit, callback group, whether its callback is a coroutine and wants the MessageInfo)
is derived once and kept until the executor's nodes or their subscriptions change:
``add_node`` / ``remove_node`` here, and rclpy wakes a node's executor (``wake``) whenever
an entity of the node is created or destroyed. A callback replaced through its property is
seen at the next round. A subscription destroyed by a callback of the round is skipped
(InvalidHandle) as before the cache. rclpy's own callback groups answer ``can_execute`` for
the whole group, so each is asked once per round; any other group per subscription.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor, TimeoutObject
from rclpy.node import Node
from rclpy.subscription import Subscription

POLL_S = 0.005
"""Longest wall time between two passes over the whole wait set while take rounds keep
finding messages: how late a timer or a service request may be served during a trial."""

ROUND_LIMIT = 1000
"""Most messages a round takes from a subscription whose QoS gives no depth (keep all)."""

_WITH_INFO = Subscription.CallbackType.WithMessageInfo
_WHOLE_GROUPS = (MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup)
"""rclpy's callback groups, whose ``can_execute`` answers for the group, not per entity, and
changes only when the base executor begins or ends a callback: asked once per round."""


class _Drained:
    """What a take round needs of one subscription, derived when the round's list is built
    (the callback's part again whenever the callback is replaced)."""

    __slots__ = ("callback", "can_execute", "coroutine", "group_key", "handle", "limit",
                 "msg_type", "raw", "subscription", "with_info")

    def __init__(self, subscription: Subscription) -> None:
        self.subscription = subscription
        self.handle: Any = subscription.handle
        self.msg_type: Any = subscription.msg_type
        self.raw: bool = subscription.raw
        self.limit: int = subscription.qos_profile.depth or ROUND_LIMIT
        group = subscription.callback_group
        self.can_execute: Callable[[Any], bool] = group.can_execute
        self.group_key: int | None = id(group) if type(group) in _WHOLE_GROUPS else None
        self.callback: Callable[..., Any] = subscription.callback
        self.coroutine = inspect.iscoroutinefunction(self.callback)
        self.with_info = subscription._callback_type is _WITH_INFO

    def refresh_callback(self) -> None:
        self.callback = self.subscription.callback
        self.coroutine = inspect.iscoroutinefunction(self.callback)
        self.with_info = self.subscription._callback_type is _WITH_INFO


class DrainingExecutor(SingleThreadedExecutor):
    """SingleThreadedExecutor whose ``spin_once`` first drains every subscription in loops."""

    def __init__(self, *, context: Context | None = None) -> None:
        super().__init__(context=context)
        self._last_poll = time.monotonic()
        self._added: list[Node] = []
        self._drained: list[_Drained] = []
        self._drained_by_id: dict[int, _Drained] = {}
        self._drained_stale = True
        self._polling = False

    def add_node(self, node: Node) -> bool:
        added = super().add_node(node)
        if added:
            self._added.append(node)
        self._drained_stale = True
        return added

    def remove_node(self, node: Node) -> None:
        super().remove_node(node)
        if node in self._added:
            self._added.remove(node)
        self._drained_stale = True

    def wake(self) -> None:
        # rclpy calls this when an entity of one of the nodes is created or destroyed
        self._drained_stale = True
        super().wake()

    def _drained_subscriptions(self) -> list[_Drained]:
        if self._drained_stale:
            self._drained_stale = False  # before reading: a change meanwhile marks it again
            nodes = set(self.get_nodes())  # empty after shutdown
            self._drained = [_Drained(sub) for node in self._added if node in nodes
                             for sub in node.subscriptions]
            self._drained_by_id = {id(entry.subscription): entry for entry in self._drained}
        return self._drained

    def can_execute(self, entity: Any) -> bool:
        if self._polling:  # the rounds take these subscriptions' messages themselves
            entry = self._drained_by_id.get(id(entity))
            if entry is not None and entry.subscription is entity and not entry.coroutine:
                return False
        return super().can_execute(entity)

    def _take_round(self) -> int:
        """Take every message queued on every subscription and run its callback: the number
        of messages dispatched."""
        dispatched = 0
        group_can_execute: dict[int, bool] = {}
        for entry in self._drained_subscriptions():
            sub = entry.subscription
            if sub.callback is not entry.callback:
                entry.refresh_callback()
            if entry.coroutine or sub._executor_event:
                continue
            key = entry.group_key
            if key is None:
                can_execute = entry.can_execute(sub)
            else:
                known = group_can_execute.get(key)
                if known is None:
                    known = group_can_execute[key] = entry.can_execute(sub)
                can_execute = known
            if not can_execute:
                continue
            callback, take, msg_type, raw = (entry.callback, entry.handle.take_message,
                                             entry.msg_type, entry.raw)
            with_info = entry.with_info
            try:
                with entry.handle:
                    for _ in range(entry.limit):
                        got = take(msg_type, raw)
                        if got is None:
                            break
                        dispatched += 1
                        if with_info:
                            callback(*got)
                        else:
                            callback(got[0])
            except InvalidHandle:  # destroyed by a callback of this round
                continue
        return dispatched

    def _spin_once_impl(self, timeout_sec: float | TimeoutObject | None = None,
                        wait_condition: Any = lambda: False) -> None:
        if self._context.ok() and not self._is_shutdown and self._take_round():
            now = time.monotonic()
            if now - self._last_poll < POLL_S:
                return
            # messages keep coming: look at the rest without blocking, and without the
            # subscriptions, which the next round takes from
            self._last_poll = time.monotonic()
            self._polling = True
            try:
                super()._spin_once_impl(0.0, wait_condition)
            finally:
                self._polling = False
            return
        self._last_poll = time.monotonic()
        super()._spin_once_impl(timeout_sec, wait_condition)


__all__ = ["POLL_S", "ROUND_LIMIT", "DrainingExecutor"]
