"""Publish runs of serialized messages from inside a callback, one message per publish.

A rig node publishes a run of ≈ 190 ticks' messages per callback (mbc_plant.ros_take explains
the runs), each message on its own. ``Publisher.publish(bytes)`` pays, per message, rclpy's
Python wrapper: entering and leaving the publisher's handle (two pybind11 calls that guard it
against destruction) and two ``isinstance`` checks, before it calls the handle's
``publish_raw``. :func:`raw_publishers` enters each publisher's handle once for the whole run
and hands out the handles' ``publish_raw`` itself: the same rcl call per message, the same
bytes on the wire and the same order, ≈ 1.2–1.5 µs less per message (``benchmarks.floor``
measures both, its ``raw`` and ``publish`` variants: 8–11 µs per tick of ≈ 6.9 messages).

Only for serialized messages (``bytes``), which every per-tick stream of the rig is
(mbc_plant.rig_cdr_encoders); a message object still goes through ``Publisher.publish``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

from rclpy.publisher import Publisher

RawPublish = Callable[[bytes], None]
"""Publishes one serialized message (CDR bytes of the publisher's type)."""


@contextlib.contextmanager
def raw_publishers(*publishers: Publisher) -> Iterator[tuple[RawPublish, ...]]:
    """The publishers' ``publish_raw``, in the order given, valid inside the block: their
    handles are held (not destroyed meanwhile) until it ends."""
    with contextlib.ExitStack() as held:
        handles = [publisher.handle for publisher in publishers]
        for handle in handles:
            held.enter_context(handle)
        yield tuple(handle.publish_raw for handle in handles)


__all__ = ["RawPublish", "raw_publishers"]
