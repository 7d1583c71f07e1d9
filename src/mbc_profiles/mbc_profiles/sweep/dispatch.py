"""A graph sweep's trials on a pool of workers through the ``concurrent.futures`` interface.

:func:`run_on_pool` is the sweep side shared by the local process pool
(mbc_profiles.sweep.pool) and a Dask cluster (mbc_profiles.sweep.cluster), both a
:class:`TrialPool`: each trial is a task returning its :class:`TrialOutcome`; at most
``pool.capacity()`` are in flight at once (a local pool with on_failure = continue keeps one
queued beyond its workers), handed out longest first (:func:`plan.longest_first`), so
``on_failure`` = stop starts nothing more while the trials running finish. Each outcome is
recorded under the trial's place in the design, so summary.json lists the records in design
order and equals the ``jobs`` = 1 one (every bag too: a trial's bag depends only on its
descriptor). summary.json is checkpointed after every finished trial.

Faults: a task that raises is the pool's to judge (:meth:`TrialPool.lost`): the trial failed
(e.g. its worker died: the reason names the worker and how it ended), or it is to be run again
(its worker was stopped because another one died: its unfinished bag is removed first; a
trial is deterministic, so the new run gives the same bag). When the sweep's context shuts
down (Ctrl-C, SIGTERM) or KeyboardInterrupt reaches this process, nothing more is started,
the pool stops the workers running trials (:meth:`TrialPool.terminate`), and those trials are
not recorded: their unfinished bags are removed.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Protocol

from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from mbc_daq.core.results import STATUS_FAILED, SweepSummary
from mbc_profiles.core.doe import Trial
from mbc_profiles.sweep.book import SweepBook
from mbc_profiles.sweep.executors import make_executor
from mbc_profiles.sweep.plan import (
    ON_FAILURE_STOP,
    PlannedTrial,
    ProgressCallback,
    TrialJob,
    TrialOutcome,
    error_reason,
    failed_record,
    longest_first,
    record_of_outcome,
)
from mbc_profiles.sweep.resume import remove_stale_bag

POLL_S = 0.05
"""Longest wait for a finished trial before the loop checks for shutdown and spins the
sweep process's own nodes (the sweep node's parameter services)."""


class TrialPool(Protocol):
    """Workers that run trials (each a composed graph): what :func:`run_on_pool` needs."""

    def capacity(self) -> int:
        """How many trials may be in flight (running, or queued for a worker) now."""
        ...

    def submit(self, job: TrialJob) -> cf.Future[TrialOutcome]:
        """Start running a trial; the future gives its outcome."""
        ...

    def breaks_all(self, error: BaseException) -> bool:
        """Whether this task error means every trial in flight is lost with it (then
        :meth:`lost` is called once all of them have settled)."""
        ...

    def lost(self, errors: Mapping[int, BaseException]) -> dict[int, str | None]:
        """For each trial (by design index) whose task raised: the reason it failed, or None
        to run it again."""
        ...

    def terminate(self) -> None:
        """Stop every worker running a trial (interrupted sweep) and wait for them."""
        ...


def run_on_pool(book: SweepBook, pool: TrialPool, *,
                prepare: Callable[[int, Trial], PlannedTrial], output_dir: Path,
                progress: ProgressCallback | None,
                checkpoint: Callable[[SweepSummary], None] | None, on_failure: str,
                context: Context | None, extra_nodes: Sequence[Node],
                executor: str) -> str | None:
    """Run the book's trials (all but the kept ones) on the pool; record each result in the
    book. Returns the failed trial the sweep stopped on (on_failure = stop) or None.

    ``extra_nodes`` (on ``context``, or their own) stay in this process and are spun on an
    ``executor`` between results; the sweep stops when that context shuts down.
    """
    trials = book.trials
    stopped_on: str | None = None
    queue: list[PlannedTrial] = []
    for i, trial in enumerate(trials):
        if trial.trial_id in book.kept:
            continue
        try:
            planned = prepare(i, trial)
        except Exception as error:  # e.g. a bag directory holding a user's files
            book.add(i, failed_record(trial, error_reason(error), length_mm=book.request.arm(
                trial.arm_key).length_mm))
            if on_failure == ON_FAILURE_STOP:
                return trial.trial_id  # nothing is started, the rest missing
            continue
        if planned.job is None:
            book.add(i, planned.base)  # infeasible: recorded without running
        else:
            queue.append(planned)

    parent_context = context if context is not None else (
        extra_nodes[0].context if extra_nodes else None)
    spinner = None
    if extra_nodes and parent_context is not None:
        spinner = make_executor(executor, parent_context)
        for node in extra_nodes:
            spinner.add_node(node)

    def should_stop() -> bool:
        return parent_context is not None and not parent_context.ok()

    def record(planned: PlannedTrial, outcome: TrialOutcome) -> None:
        nonlocal stopped_on
        result = record_of_outcome(planned, outcome)
        book.add(planned.index, result)
        if result.status == STATUS_FAILED and on_failure == ON_FAILURE_STOP \
                and stopped_on is None:
            stopped_on = planned.trial.trial_id
        if book.done < len(trials):  # the last one: run_graph_sweep reports the end
            # per finished trial only: several run at once, so a report per dispatch as well
            # would print the same count twice
            if progress is not None:
                progress(book.done, len(trials), planned.trial)
            if checkpoint is not None:
                checkpoint(book.summary())

    pending = sorted(queue, key=longest_first)
    running: dict[cf.Future[TrialOutcome], PlannedTrial] = {}
    interrupted = False

    def refill() -> None:
        while stopped_on is None and pending and len(running) < pool.capacity():
            planned = pending.pop(0)
            assert planned.job is not None
            running[pool.submit(planned.job)] = planned
    try:
        while True:
            if should_stop():
                interrupted = True
                break
            refill()
            if not running:
                break
            done, _ = cf.wait(running, timeout=POLL_S, return_when=cf.FIRST_COMPLETED)
            if any(pool.breaks_all(exc) for f in done if (exc := _error_of(f)) is not None):
                done, _ = cf.wait(running)  # every trial in flight settles with it
            finished = [(future, running.pop(future)) for future in done]
            if all(_error_of(f) is None and f.result().ok for f, _ in finished):
                # Hand the free workers their next trials before recording these: a record
                # (summary, checkpoint, progress line) takes tens of ms the workers would
                # otherwise wait. After a failure, on_failure decides first.
                refill()
            errors: dict[int, BaseException] = {}
            by_index: dict[int, PlannedTrial] = {}
            for future, planned in finished:
                failure = _error_of(future)
                if failure is None:
                    record(planned, future.result())
                else:
                    errors[planned.index] = failure
                    by_index[planned.index] = planned
            if errors:
                for index, reason in sorted(pool.lost(errors).items()):
                    planned = by_index[index]
                    if reason is None:  # stopped with a dead worker's pool: run it again
                        remove_stale_bag(planned.bag_dir, output_dir=output_dir)
                        pending = sorted([*pending, planned], key=longest_first)
                    else:
                        record(planned, TrialOutcome(trial_id=planned.trial.trial_id,
                                                     ok=False, reason=reason))
            if spinner is not None and not should_stop():
                spinner.spin_once(timeout_sec=0.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    finally:
        if interrupted:
            for future in running:
                future.cancel()
            pool.terminate()
            for planned in running.values():
                # the workers are stopped: their unfinished bags are no results
                remove_stale_bag(planned.bag_dir, output_dir=output_dir)
        if spinner is not None:
            for node in extra_nodes:
                with contextlib.suppress(Exception):
                    spinner.remove_node(node)
            spinner.shutdown(timeout_sec=1.0)
    return stopped_on


def _error_of(future: cf.Future[TrialOutcome]) -> BaseException | None:
    """What a settled task raised (a cancelled one: CancelledError), None if it returned."""
    if future.cancelled():
        return cf.CancelledError("the trial's task was cancelled")
    return future.exception()


__all__ = ["POLL_S", "TrialPool", "run_on_pool"]
