"""Take the messages already queued on a subscription, from inside its callback.

A rig node that is handed tick k by its executor usually has ticks k+1, k+2, … waiting in the
same subscription's queue (the server publishes a flow-control window's worth at once). Taking
them now lets the node step its numeric core once over the whole run of ticks, which the cores
make bit-identical to stepping tick by tick, instead of paying numpy's per-call overhead for
every tick. Nothing is skipped or reordered: the messages come out in arrival order (reliable,
one publisher), each is processed and each still gets its own output messages. The executors
tolerate it: when they later try to take a message for an event whose message was already
taken here, rcl returns nothing and they skip it (rclpy's Executor and its EventsExecutor both
check for ``None``).
"""

from __future__ import annotations

from typing import Any

from rclpy.subscription import Subscription


def take_queued(subscription: Subscription, *, limit: int) -> list[Any]:
    """Up to ``limit`` messages waiting on ``subscription`` (raw ``bytes`` for a raw one),
    oldest first; an empty list if none is waiting."""
    taken: list[Any] = []
    handle = subscription.handle
    msg_type, raw = subscription.msg_type, subscription.raw
    with handle:
        take = handle.take_message
        for _ in range(limit):
            got = take(msg_type, raw)
            if got is None:
                break
            taken.append(got[0])
    return taken


__all__ = ["take_queued"]
