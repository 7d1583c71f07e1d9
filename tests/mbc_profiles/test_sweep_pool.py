"""mbc_profiles.sweep.pool without a graph: how a worker's end is told (describe_exit), the
worker process that remembers whether the sweep or the pool stopped it, which is how the trial
of a worker that died is told from the trials stopped with the broken pool, and the trials
queued ahead. (The pool running trials, a killed worker included:
tests/graph/test_graph_jobs.py.)"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import pytest

import mbc_profiles.sweep.graph as sweep_graph
from mbc_profiles.sweep.graph_spec import GraphSpec
from mbc_profiles.sweep.options import GraphSweepOptions
from mbc_profiles.sweep.pool import (
    QUEUE_AHEAD,
    LocalTrialPool,
    WorkerProcess,
    _TrackingContext,
    describe_exit,
)
from mbc_profiles.sweep.request import SweepRequest
from mbc_profiles.sweep.worker_graph import EXIT_TERMINATED


@pytest.mark.parametrize(("exitcode", "text"), [
    (-9, "killed by SIGKILL (signal 9, exit code -9)"),
    (-15, "killed by SIGTERM (signal 15, exit code -15)"),
    (-200, "killed by an unknown signal (signal 200, exit code -200)"),
    (0, "exit status 0"), (143, "exit status 143"), (None, "still running"),
])
def test_describe_exit_names_the_signal_or_the_status(exitcode: int | None, text: str) -> None:
    assert describe_exit(exitcode) == text


def _spawned(context: _TrackingContext, seconds: float) -> WorkerProcess:
    process = context.Process(target=time.sleep, args=(seconds,))
    process.start()
    return process


def test_a_worker_that_died_is_told_from_those_the_pool_stopped() -> None:
    """The broken pool terminates every process, the dead one too, possibly before its exit
    status can be read: it still counts as died (SIGKILL is not the stop's exit)."""
    context = _TrackingContext()
    victim, bystander = _spawned(context, 60.0), _spawned(context, 60.0)
    assert [p.number for p in context.processes] == [1, 2]
    assert context.by_pid(bystander.pid or -1) is bystander and context.by_pid(-1) is None
    assert [victim.died, bystander.died] == [False, False]  # running
    os.kill(victim.pid or -1, signal.SIGKILL)  # a user's kill -9: not through the pool
    victim.terminate()  # at once, as the pool's clean-up may
    bystander.terminate()
    victim.join()
    bystander.join()
    assert bystander.stopped and bystander.exitcode == -signal.SIGTERM
    assert victim.exitcode == -signal.SIGKILL
    assert [victim.died, bystander.died] == [True, False]
    assert "sweep worker 1 (pid" in victim.name_for_reason()


def test_a_worker_ending_by_itself_died_even_with_the_stops_exit_status() -> None:
    context = _TrackingContext()
    process = context.Process(target=sys.exit, args=(EXIT_TERMINATED,))
    process.start()
    process.join()
    process.terminate()  # already dead: not a stop
    assert (process.exitcode, process.stopped, process.died) == (EXIT_TERMINATED, False, True)


def test_a_worker_whose_task_loop_returns_exits_at_once_without_the_teardown(
        tmp_path: Path) -> None:
    """The pool closing: the loop returns and the process ends with status 0 without the
    interpreter's exit (an atexit handler the loop registered never runs)."""
    trace = tmp_path / "atexit-ran"
    context = _TrackingContext()
    process = context.Process(target=atexit.register, args=(os.mkdir, str(trace)))
    process.start()
    process.join()
    assert (process.exitcode, process.died) == (0, True)
    assert not trace.exists()


def test_the_pool_takes_its_queued_trials_beyond_one_per_worker() -> None:
    spec = GraphSpec.of(GraphSweepOptions(jobs=2))
    with LocalTrialPool(jobs=2, spec=spec) as pool:  # no worker starts before a submit
        assert pool.capacity() == 2
    with LocalTrialPool(jobs=3, spec=spec, queue_ahead=QUEUE_AHEAD) as pool:
        assert pool.capacity() == 3 + QUEUE_AHEAD


class _BuiltError(Exception):
    """Raised by the stand-in pool once it has seen its arguments."""


@pytest.mark.parametrize(("on_failure", "queued"), [("continue", QUEUE_AHEAD), ("stop", 0)])
def test_only_a_sweep_that_goes_on_after_a_failure_queues_trials_ahead(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path, on_failure: str, queued: int) -> None:
    """A queued trial starts whatever happened to the one before it in its worker, so with
    on_failure = stop (no trial starts after a failure) none is queued."""
    seen: dict[str, Any] = {}

    def pool(**kwargs: Any) -> None:
        seen.update(kwargs)
        raise _BuiltError

    monkeypatch.setattr(sweep_graph, "LocalTrialPool", pool)
    with pytest.raises(_BuiltError):
        sweep_graph.run_graph_sweep(SweepRequest(arms=("L363",)),
                                    GraphSweepOptions(jobs=2, on_failure=on_failure),
                                    sweep_id="s", output_dir=tmp_path)
    assert (seen["jobs"], seen["queue_ahead"]) == (2, queued)
