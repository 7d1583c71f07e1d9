"""Private and public rclpy contexts: who else a graph's DDS participant can ever talk to.

A composed sweep (server, plant, G-Link and analyzer in one process, one Context, so one DDS
participant) needs no discovery at all: Fast DDS matches the endpoints of one participant
locally and delivers their data in-process. Its Context is therefore **private**: it is
initialised with ``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``, which rmw_fastrtps_cpp turns into
the participant's discovery protocol ``NONE`` (rmw_fastrtps_shared_cpp ``participant.cpp``).
The participant then sends no discovery announcement and processes none, so no other
participant, on any ROS domain, on this machine or another, ever learns its endpoints or
delivers to them; static peers and a discovery server (``ROS_STATIC_PEERS``,
``ROS_DISCOVERY_SERVER``) are ignored for the same reason and removed for the init anyway.
The domain id is then irrelevant. tests/graph/test_private_graph.py runs foreign nodes on the
caller's domain and proves no message crosses either way.

Only rmw_fastrtps_cpp's handling of ``OFF`` is checked by that test, so a private context
refuses any other RMW implementation rather than trusting it.

A **public** context (the opt-in ``observe_domain``, ``external_nodes``, the standalone nodes)
is initialised from the caller's environment, exactly as ``rclpy.init`` would.

:func:`is_private` tells which contexts :func:`init_context` made private: in a private graph
every endpoint that can ever match belongs to the process, so the rig's nodes leave out the
QoS-event handlers a public graph needs (mbc_plant.rig_node.ShutdownSafeNode,
docs/ARCHITECTURE.md "Performance").
"""

from __future__ import annotations

import contextlib
import os
import weakref
from collections.abc import Iterator, Sequence

import rclpy
from rclpy.context import Context
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import get_rmw_implementation_identifier

DISCOVERY_RANGE_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
PRIVATE_DISCOVERY_RANGE = "OFF"
PRIVATE_RMW = "rmw_fastrtps_cpp"
"""The one RMW implementation whose ``OFF`` discovery range the isolation test checks."""
DISCOVERY_PEER_ENVS = ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER")
"""Removed while a private context initialises: nothing to announce to, nobody to ask."""


_PRIVATE_CONTEXTS: weakref.WeakSet[Context] = weakref.WeakSet()
"""The contexts :func:`init_context` initialised private."""


class PrivateGraphError(RuntimeError):
    """A private graph cannot be guaranteed here; the message says what to change."""


@contextlib.contextmanager
def _private_discovery_environment() -> Iterator[None]:
    """The process environment of a private init, restored afterwards.

    rcl reads the discovery settings from the environment when a context is initialised
    (``rcl_init``); later changes do not affect an initialised context.
    """
    names = (DISCOVERY_RANGE_ENV, *DISCOVERY_PEER_ENVS)
    saved = {name: os.environ.get(name) for name in names}
    os.environ[DISCOVERY_RANGE_ENV] = PRIVATE_DISCOVERY_RANGE
    for name in DISCOVERY_PEER_ENVS:
        os.environ.pop(name, None)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def check_private_rmw() -> None:
    """Raise PrivateGraphError unless the RMW implementation is the one the test checks."""
    rmw = get_rmw_implementation_identifier()
    if rmw != PRIVATE_RMW:
        raise PrivateGraphError(
            f"a private sweep graph needs {PRIVATE_RMW} (its 'discovery range OFF' is what "
            f"keeps the graph off the network), but RMW_IMPLEMENTATION gives {rmw}; unset "
            f"RMW_IMPLEMENTATION or set it to {PRIVATE_RMW}, or opt in to a public graph "
            "(-p observe_domain:=N)")


def init_context(*, private: bool, context: Context | None = None,
                 args: Sequence[str] | None = None, domain_id: int | None = None,
                 signal_handler_options: SignalHandlerOptions | None = None) -> Context:
    """``rclpy.init`` of ``context`` (None: rclpy's default context), private or public.

    ``args`` are ROS command-line arguments (None: ``sys.argv``); ``domain_id`` None takes
    ``ROS_DOMAIN_ID`` (it changes nothing for a private context, which discovers no one).
    """
    kwargs = {} if signal_handler_options is None else {
        "signal_handler_options": signal_handler_options}
    init_args = list(args) if args is not None else None
    if not private:
        rclpy.init(args=init_args, context=context, domain_id=domain_id, **kwargs)
    else:
        check_private_rmw()
        with _private_discovery_environment():
            rclpy.init(args=init_args, context=context, domain_id=domain_id, **kwargs)
    initialised = context if context is not None else rclpy.get_default_context()
    if private:  # a Context is initialised once only
        _PRIVATE_CONTEXTS.add(initialised)
    return initialised


def is_private(context: Context) -> bool:
    """Whether :func:`init_context` initialised ``context`` private (a context initialised
    any other way, e.g. by ``rclpy.init``, is not)."""
    return context in _PRIVATE_CONTEXTS


__all__ = ["DISCOVERY_RANGE_ENV", "PRIVATE_DISCOVERY_RANGE", "PRIVATE_RMW", "PrivateGraphError",
           "check_private_rmw", "init_context", "is_private"]
