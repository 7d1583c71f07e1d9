"""``jobs`` = 1: a graph sweep's trials one after the other on one graph in this process.

The graph is a :class:`~mbc_profiles.sweep.runner.GraphRunner` the caller's ``make_runner``
builds (composed, or the server alone against external nodes), closed before an unfinished
bag is removed (its analyzer may still write to it until then). The summary is checkpointed
after every trial; when the context shuts down (Ctrl-C, SIGTERM) the trial in progress is not
recorded and its unfinished bag is removed; ``on_failure`` = stop ends the sweep at the first
failed trial.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from rclpy.executors import ExternalShutdownException

from mbc_daq.core.results import STATUS_FAILED, SweepSummary
from mbc_profiles.core.doe import Trial
from mbc_profiles.sweep.book import SweepBook
from mbc_profiles.sweep.plan import (
    ON_FAILURE_STOP,
    PlannedTrial,
    ProgressCallback,
    error_reason,
    failed_record,
    record_of_outcome,
)
from mbc_profiles.sweep.resume import remove_stale_bag
from mbc_profiles.sweep.runner import GraphRunner


def run_in_process(book: SweepBook, *, make_runner: Callable[[], GraphRunner],
                   prepare: Callable[[int, Trial], PlannedTrial], output_dir: Path,
                   progress: ProgressCallback | None,
                   checkpoint: Callable[[SweepSummary], None] | None,
                   on_failure: str) -> str | None:
    """Run the book's trials (all but the kept ones) on one graph; record each in the book.
    Returns the failed trial the sweep stopped on (on_failure = stop) or None."""
    trials = book.trials
    interrupted_bag: Path | None = None
    stopped_on: str | None = None
    with make_runner() as runner:
        for i, trial in enumerate(trials):
            if progress is not None:
                progress(i, len(trials), trial)
            if trial.trial_id in book.kept:
                continue
            interrupted_bag = None
            try:
                if not runner.context.ok():
                    raise ExternalShutdownException()
                interrupted_bag = output_dir / trial.trial_id
                planned = prepare(i, trial)
                record = planned.base if planned.job is None else \
                    record_of_outcome(planned, runner.run_job(planned.job))
                if not runner.context.ok():  # shut down during the trial: not a result
                    raise ExternalShutdownException()
                interrupted_bag = None
            except (ExternalShutdownException, KeyboardInterrupt):
                break
            except Exception as error:  # one trial's failure must not end the sweep
                if not runner.context.ok():  # the error is the shutdown's: not a result
                    break
                interrupted_bag = None
                record = failed_record(trial, error_reason(error), length_mm=book.request.arm(
                    trial.arm_key).length_mm)
            book.add(i, record)
            if record.status == STATUS_FAILED and on_failure == ON_FAILURE_STOP:
                stopped_on = trial.trial_id  # this trial is recorded; the rest are missing
                break
            if checkpoint is not None and i + 1 < len(trials):
                checkpoint(book.summary())
    if interrupted_bag is not None:
        # the trial in progress is not a result: never leave its (half) bag behind
        remove_stale_bag(interrupted_bag, output_dir=output_dir)
    return stopped_on


__all__ = ["run_in_process"]
