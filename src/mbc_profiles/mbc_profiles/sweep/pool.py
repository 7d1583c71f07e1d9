"""``jobs`` > 1: a graph sweep's trials in a local ``ProcessPoolExecutor``.

``jobs`` worker processes, started with the ``spawn`` method (fresh interpreters: nothing is
forked after rclpy is initialised), each compose the graph once in the pool's initializer
(:func:`mbc_profiles.sweep.worker_graph.compose_worker_graph`: a private Context, SIGINT
ignored, SIGTERM when the sweep dies) and run :func:`~mbc_profiles.sweep.worker_graph.run_trial`
tasks, writing each bag into the same ``output_dir/<trial_id>/`` as ``jobs`` = 1 would.
mbc_profiles.sweep.dispatch hands the trials out and records them.

A dead worker: ProcessPoolExecutor then breaks as a whole: every trial in flight raises
BrokenProcessPool and the pool stops (SIGTERM) the other workers. To tell the trial whose
worker died from those stopped with it, every task first puts ``(pid, trial_index)`` on a
report queue (a ``SimpleQueue`` passed in the initializer's arguments; a new one per pool, so
a worker killed while writing to it cannot block the next pool), and every worker process is
a :class:`WorkerProcess` that remembers whether the sweep or the pool stopped it. Once the
broken pool has joined its processes, a trial whose worker :attr:`~WorkerProcess.died` (ended
other than by that SIGTERM) fails, the
reason naming the worker and how it ended (e.g. ``sweep worker 1 (pid 4242) died while
running this trial: killed by SIGKILL (signal 9, exit code -9)``); the other trials in flight
are run again on a new pool (their unfinished bags removed first; a trial is deterministic).
A pool that breaks with no trial to blame (a worker dies while composing its graph) is
started again; after :data:`MAX_BLIND_BREAKS` of those, the trials in flight fail instead.

Interrupted sweep (:meth:`LocalTrialPool.terminate`): every worker gets SIGTERM (a running
trial ends, its graph is closed, the process exits), SIGKILL after :data:`TERMINATE_GRACE_S`.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import multiprocessing.context
import multiprocessing.queues
import os
import signal
import threading
from collections.abc import Mapping
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from mbc_profiles.sweep.graph_spec import GraphSpec
from mbc_profiles.sweep.plan import TrialJob, TrialOutcome, error_reason
from mbc_profiles.sweep.worker_graph import (
    EXIT_TERMINATED,
    StartReport,
    compose_worker_graph,
    exit_idle,
    run_trial,
)

TERMINATE_GRACE_S = 2.0
"""After SIGTERM, how long the workers get to close their graph before SIGKILL."""

MAX_BLIND_BREAKS = 3
"""Broken pools with no trial to blame after which the trials in flight fail."""

QUEUE_AHEAD = 1
"""Trials handed to the pool beyond one per worker (``queue_ahead``, on_failure = continue):
waiting in the pool's call queue, the next trial starts the moment a worker is free instead
of after the round trip through the sweep process (result, its threads, submit, its feeder
thread: ≈ 10 ms a trial with two busy workers on two cores, measured)."""


def describe_exit(exitcode: int | None) -> str:
    """How a process ended, for a reason: 'killed by SIGKILL (signal 9, exit code -9)' /
    'exit status 1' (a negative exit code is the signal that ended it)."""
    if exitcode is None:
        return "still running"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = "an unknown signal"
        return f"killed by {name} (signal {-exitcode}, exit code {exitcode})"
    return f"exit status {exitcode}"


class WorkerProcess(multiprocessing.context.SpawnProcess):
    """A pool worker that remembers its number and whether it was stopped on purpose."""

    number = 0
    stopped = False
    """True once the pool (another worker died) or the sweep (interrupted) sent it SIGTERM
    while it did not look dead yet (a broken pool terminates the dead worker too, possibly
    in the instant before the kernel lets its exit status be read)."""

    @property
    def died(self) -> bool:
        """Ended, and not by the SIGTERM the pool or the sweep sent: a stopped worker exits
        with its own EXIT_TERMINATED (or -SIGTERM before its handler is installed)."""
        code = self.exitcode
        return code is not None and not (
            self.stopped and code in (EXIT_TERMINATED, -signal.SIGTERM))

    def run(self) -> None:
        """The pool's task loop; once it returns (the pool is closing) the process ends at
        once, its graph closed (:func:`~mbc_profiles.sweep.worker_graph.exit_idle`)."""
        super().run()
        exit_idle()

    def terminate(self) -> None:
        self.stopped = self.stopped or self.exitcode is None
        super().terminate()

    def kill(self) -> None:
        self.stopped = self.stopped or self.exitcode is None
        super().kill()

    def name_for_reason(self) -> str:
        return f"sweep worker {self.number} (pid {self.pid})"


class _TrackingContext(multiprocessing.context.SpawnContext):
    """The spawn context, making :class:`WorkerProcess` es and keeping every one by pid."""

    def __init__(self) -> None:
        super().__init__()
        self.processes: list[WorkerProcess] = []

    # ProcessPoolExecutor calls mp_context.Process(...) as a factory: a method serves it
    def Process(self, *args: Any, **kwargs: Any) -> WorkerProcess:  # type: ignore[override]
        process = WorkerProcess(*args, **kwargs)
        process.number = len(self.processes) + 1
        self.processes.append(process)
        return process

    def by_pid(self, pid: int) -> WorkerProcess | None:
        return next((p for p in self.processes if p.pid == pid), None)


class LocalTrialPool:
    """``jobs`` local worker processes as a :class:`mbc_profiles.sweep.dispatch.TrialPool`;
    ``queue_ahead`` more trials than workers in flight (:data:`QUEUE_AHEAD`). A queued trial
    starts whatever happens to the others, so on_failure = stop wants none."""

    def __init__(self, *, jobs: int, spec: GraphSpec, queue_ahead: int = 0) -> None:
        self._jobs = jobs
        self._queue_ahead = queue_ahead
        self._spec = spec
        self._context = _TrackingContext()
        self._blind_breaks = 0
        self._executor, self._reports = self._new_executor()

    def _new_executor(self) -> tuple[cf.ProcessPoolExecutor,
                                     multiprocessing.queues.SimpleQueue[StartReport]]:
        reports: multiprocessing.queues.SimpleQueue[StartReport] = self._context.SimpleQueue()
        executor = cf.ProcessPoolExecutor(
            max_workers=self._jobs, mp_context=self._context,
            initializer=compose_worker_graph, initargs=(self._spec, os.getpid(), reports))
        return executor, reports

    def capacity(self) -> int:
        return self._jobs + self._queue_ahead

    def submit(self, job: TrialJob) -> cf.Future[TrialOutcome]:
        return self._executor.submit(run_trial, job)

    def breaks_all(self, error: BaseException) -> bool:
        return isinstance(error, BrokenProcessPool)

    def lost(self, errors: Mapping[int, BaseException]) -> dict[int, str | None]:
        """The trial a dead worker was running fails; the rest of a broken pool run again."""
        broken = any(isinstance(e, BrokenProcessPool) for e in errors.values())
        if broken:
            self._executor.shutdown(wait=True)  # joined: every exit code is known now
        started: dict[int, int] = {}
        while not self._reports.empty():
            pid, index = self._reports.get()
            started[index] = pid
        verdicts: dict[int, str | None] = {}
        for index, error in errors.items():
            if not isinstance(error, BrokenProcessPool):  # the task itself raised
                verdicts[index] = error_reason(error)
                continue
            process = self._context.by_pid(started.get(index, -1))
            if process is None or not process.died:
                verdicts[index] = None  # not started, or stopped with the pool: run again
            else:
                verdicts[index] = (f"{process.name_for_reason()} died while running this "
                                   f"trial: {describe_exit(process.exitcode)}; the other "
                                   "trials go on in other workers")
        if broken:
            if all(v is None for v in verdicts.values()):
                self._blind_breaks += 1
                if self._blind_breaks >= MAX_BLIND_BREAKS:
                    verdicts = dict.fromkeys(verdicts, self._blind_reason())
            self._executor, self._reports = self._new_executor()
        return verdicts

    def _blind_reason(self) -> str:
        dead = [p for p in self._context.processes if p.died]
        ends = "; ".join(f"{p.name_for_reason()}: {describe_exit(p.exitcode)}" for p in dead)
        return (f"the sweep's worker processes died {self._blind_breaks} times before running "
                f"a trial ({ends or 'no exit code'}); see the errors above on stderr")

    def terminate(self) -> None:
        """SIGTERM every live worker, SIGKILL after the grace time; the pool is joined."""
        alive = [p for p in self._context.processes if p.pid is not None and p.exitcode is None]
        for process in alive:
            process.terminate()
        joined = threading.Thread(target=self._executor.shutdown,
                                  kwargs={"wait": True, "cancel_futures": True}, daemon=True)
        joined.start()
        joined.join(TERMINATE_GRACE_S)
        if joined.is_alive():
            for process in alive:
                if process.exitcode is None:
                    process.kill()
            joined.join()

    def close(self) -> None:
        """Every trial done: the idle workers exit, the pool is joined."""
        self._executor.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> LocalTrialPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["MAX_BLIND_BREAKS", "QUEUE_AHEAD", "TERMINATE_GRACE_S", "LocalTrialPool",
           "WorkerProcess", "describe_exit"]
