"""One worker of a ``jobs`` > 1 graph sweep: ``python -m mbc_profiles.sweep.worker <number>``.

Started by :class:`mbc_profiles.sweep.jobs.WorkerPool` (never by hand): reads its
:class:`~mbc_profiles.sweep.jobs.WorkerConfig` and then trial jobs from stdin, composes the
graph (server, plant, glink, analyzer on one executor) in a private Context
(mbc_plant.private_graph: no DDS discovery, unreachable from any other ROS 2 participant) and
answers every job with its :class:`~mbc_profiles.sweep.plan.TrialOutcome` on stdout. Whatever
else writes to stdout (a print, a C library) goes to stderr instead, so the protocol stays
clean. SIGTERM (rclpy's handler shuts the graph's context down, as in the sweep itself) or the
end of its input ends it; SIGINT is ignored (the parent decides about Ctrl-C); it gets SIGTERM
when its parent dies.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Sequence
from typing import IO

from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from mbc_plant.private_graph import init_context
from mbc_profiles.sweep.graph import GraphRunner
from mbc_profiles.sweep.jobs import WorkerConfig, WorkerProtocolError, encode_frame, read_frame
from mbc_profiles.sweep.plan import TrialJob, TrialOutcome, error_reason

PR_SET_PDEATHSIG = 1
EXIT_TERMINATED = 128 + signal.SIGTERM


class ParentGoneError(RuntimeError):
    """The sweep that started this worker is no longer its parent."""


def _die_with_parent(parent_pid: int) -> None:
    """SIGTERM this process when its parent dies (Linux), so no worker outlives a sweep
    that was killed with SIGKILL."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before the prctl
        raise ParentGoneError(f"parent {parent_pid} is gone")


def _protocol_streams() -> tuple[IO[bytes], IO[bytes]]:
    """(in, out) of the protocol; fd 1 is pointed at stderr for everything else."""
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    return sys.stdin.buffer, out


def serve(inp: IO[bytes], out: IO[bytes]) -> int:
    """Build the graph from the config message, then run jobs until quit or end of input."""
    def send(message: object) -> None:
        out.write(encode_frame(message))
        out.flush()

    message = read_frame(inp)
    if message is None:
        return 0
    if not (isinstance(message, tuple) and message[0] == "config"
            and isinstance(message[1], WorkerConfig)):
        raise WorkerProtocolError(f"expected the config, got {message!r}")
    config: WorkerConfig = message[1]
    _die_with_parent(config.parent_pid)
    context = Context()
    try:
        init_context(private=True, context=context, args=[],
                     signal_handler_options=SignalHandlerOptions.SIGTERM)
        with GraphRunner(
                context=context, executor=config.executor, namespace=config.namespace,
                server_parameters=[Parameter(n, value=v) for n, v in config.server_parameters],
                node_parameters={name: [Parameter(n, value=v) for n, v in params]
                                 for name, params in config.node_parameters.items()}) as runner:
            send(("ready",))
            while (message := read_frame(inp)) is not None:
                if message == ("quit",):
                    break
                if not (isinstance(message, tuple) and len(message) == 3
                        and message[0] == "job" and isinstance(message[2], TrialJob)):
                    raise WorkerProtocolError(f"expected a job, got {message!r}")
                _, index, job = message
                try:
                    outcome = runner.run_job(job)
                except ExternalShutdownException:  # SIGTERM: the trial is no result
                    return EXIT_TERMINATED
                except Exception as error:  # one trial's failure, reported as its outcome
                    outcome = TrialOutcome(trial_id=job.descriptor.trial_id, ok=False,
                                           reason=error_reason(error))
                send(("done", index, outcome))
    finally:
        context.try_shutdown()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Serve until quit, end of input or SIGTERM (argv: the worker number, for ps only)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides about Ctrl-C
    inp, out = _protocol_streams()
    try:
        return serve(inp, out)
    except (BrokenPipeError, ParentGoneError):  # the parent is gone
        return 1


if __name__ == "__main__":
    sys.exit(main())
