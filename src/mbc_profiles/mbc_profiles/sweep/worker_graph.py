"""The graph a sweep worker process composes once, and the tasks that run trials on it.

One composed graph (server, plant, glink and analyzer on one executor in a private Context,
mbc_plant.private_graph: no DDS discovery, unreachable from any other ROS 2 participant) per
worker process, built from the sweep's :class:`~mbc_profiles.sweep.graph_spec.GraphSpec` and
kept for every trial that process runs:

* a local pool worker (mbc_profiles.sweep.pool) composes it in its initializer
  :func:`compose_worker_graph` and runs :func:`run_trial` tasks. The initializer also makes
  the process one that only its parent stops: SIGINT is ignored (a Ctrl-C at the terminal
  reaches the whole process group; the sweep decides), it gets SIGTERM when the sweep dies
  (PR_SET_PDEATHSIG), and its stdout is pointed at stderr (the sweep's stdout carries the
  progress bar and the results, nothing a node or a C library prints). SIGTERM ends it
  quietly: idle, at once; running a trial, the graph's context is shut down, the trial ends
  (no result), the graph is closed and the process exits with :data:`EXIT_TERMINATED`.
  Each task first puts ``(pid, trial_index)`` on the pool's report queue, so the sweep knows
  which trial a worker that dies was running.
* a Dask worker (mbc_profiles.sweep.cluster) composes it lazily, in :func:`run_trial_lazily`
  on its first trial (again if a later sweep asks for another spec): in the task thread that
  then uses it, with nothing installed on a cluster that other clients may share, and again
  after the nanny restarts a dead worker. Dask owns that process's signals.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
from dataclasses import dataclass
from multiprocessing.queues import SimpleQueue
from types import FrameType
from typing import NoReturn

from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from mbc_plant.private_graph import init_context
from mbc_profiles.sweep.graph_spec import GraphSpec
from mbc_profiles.sweep.plan import TrialJob, TrialOutcome, error_reason
from mbc_profiles.sweep.runner import GraphRunner

PR_SET_PDEATHSIG = 1
EXIT_TERMINATED = 128 + signal.SIGTERM
"""Exit status of a local worker stopped by SIGTERM (the shell's convention)."""

StartReport = tuple[int, int]
"""(pid, trial_index) a local worker puts on the report queue as it starts a trial."""


class ParentGoneError(RuntimeError):
    """The sweep that started this worker is no longer its parent."""


@dataclass
class _WorkerGraph:
    """This process's graph and what it is doing."""

    spec: GraphSpec
    runner: GraphRunner
    reports: SimpleQueue[StartReport] | None
    """The local pool's report queue; None on a Dask worker."""
    exit_on_shutdown: bool
    """Local worker: a shut-down context (SIGTERM) ends the process."""
    busy: bool = False
    terminating: bool = False


_GRAPH: _WorkerGraph | None = None
_LAZY_LOCK = threading.Lock()
"""One trial at a time in a Dask worker process (its graph is one lock-step rig)."""


def _compose(spec: GraphSpec) -> GraphRunner:
    context = init_context(private=True, context=Context(), args=[],
                           signal_handler_options=SignalHandlerOptions.NO)
    try:
        return GraphRunner(context=context, **spec.runner_arguments())
    except BaseException:
        context.try_shutdown()
        raise


def die_with_parent(parent_pid: int) -> None:
    """SIGTERM this process when its parent dies (Linux), so no worker outlives a sweep
    that was killed with SIGKILL."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before the prctl
        raise ParentGoneError(f"parent {parent_pid} is gone")


def compose_worker_graph(spec: GraphSpec, parent_pid: int,
                         reports: SimpleQueue[StartReport]) -> None:
    """The local pool's initializer: signals, stdout, then the graph (module docstring)."""
    global _GRAPH
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the sweep decides about Ctrl-C
    signal.signal(signal.SIGTERM, _on_sigterm)
    die_with_parent(parent_pid)
    os.dup2(2, 1)
    _GRAPH = _WorkerGraph(spec=spec, runner=_compose(spec), reports=reports,
                          exit_on_shutdown=True)


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    """Idle (or still composing): exit now. Running a trial: shut the graph's context down;
    :func:`_run` then closes the graph and exits."""
    graph = _GRAPH
    if graph is None or not graph.busy:
        os._exit(EXIT_TERMINATED)
    graph.terminating = True
    graph.runner.context.try_shutdown()


def run_trial(job: TrialJob) -> TrialOutcome:
    """A local pool's task: report the start, run the trial on this process's graph."""
    graph = _GRAPH
    if graph is None:
        raise RuntimeError("run_trial runs in a sweep pool worker, after compose_worker_graph")
    if graph.reports is not None:
        graph.reports.put((os.getpid(), job.descriptor.trial_index))
    return _run(graph, job)


def run_trial_lazily(spec: GraphSpec, job: TrialJob) -> TrialOutcome:
    """A Dask task: compose this process's graph for ``spec`` if it has none for it yet, then
    run the trial. Refused (a failed outcome) while another trial runs in this process."""
    global _GRAPH
    if not _LAZY_LOCK.acquire(blocking=False):
        return TrialOutcome(trial_id=job.descriptor.trial_id, ok=False, reason=(
            "this Dask worker process is already running a trial in another task thread; "
            "start the workers with --nthreads 1"))
    try:
        if _GRAPH is None or _GRAPH.spec != spec:
            if _GRAPH is not None:
                _GRAPH.runner.close()
                _GRAPH = None
            _GRAPH = _WorkerGraph(spec=spec, runner=_compose(spec), reports=None,
                                  exit_on_shutdown=False)
        return _run(_GRAPH, job)
    finally:
        _LAZY_LOCK.release()


def _run(graph: _WorkerGraph, job: TrialJob) -> TrialOutcome:
    graph.busy = True
    try:
        return graph.runner.run_job(job)
    except ExternalShutdownException as stopped:  # SIGTERM: the trial is no result
        if graph.exit_on_shutdown:
            _exit_closed(graph, EXIT_TERMINATED)
        raise RuntimeError("the worker's graph was shut down during the trial") from stopped
    except Exception as error:  # one trial's failure, reported as its outcome
        return TrialOutcome(trial_id=job.descriptor.trial_id, ok=False,
                            reason=error_reason(error))
    finally:
        graph.busy = False
        if graph.terminating:  # SIGTERM came as the trial ended: no more trials here
            _exit_closed(graph, EXIT_TERMINATED)


def exit_idle() -> NoReturn:
    """End a local pool worker whose pool is closing (its task loop has returned): close its
    graph, if it composed one, and exit with status 0 at once.

    The interpreter's own exit would then free every module (rclpy, numpy, scipy, …):
    ≈ 0.35 s that the sweep waits for while it joins the pool, with nothing left to save
    (every bag is closed, every result sent; stdout and stderr are flushed here)."""
    _exit_closed(_GRAPH, 0)


def _exit_closed(graph: _WorkerGraph | None, status: int) -> NoReturn:
    """Close the graph (its nodes end quietly on a shut-down context) and exit."""
    if graph is not None:
        graph.runner.close()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


__all__ = ["EXIT_TERMINATED", "ParentGoneError", "StartReport", "compose_worker_graph",
           "die_with_parent", "exit_idle", "run_trial", "run_trial_lazily"]
