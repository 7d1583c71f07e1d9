"""mbc_daq.core.write_queue without ROS: jobs in order, the first failure stops and surfaces."""

from __future__ import annotations

import threading

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_daq.core.write_queue import WriteQueue


class JobFailedError(OSError):
    """A job's error, told apart from every other by its job number."""


def _jobs(n: int, failing: frozenset[int], ran: list[int], depth: int,
          submitted: list[int]) -> list[object]:
    def job(k: int) -> None:
        # the submit of job k + depth waits for job k: at most k + depth have returned
        assert submitted[0] <= k + depth, (k, submitted[0])
        ran.append(k)
        if k in failing:
            raise JobFailedError(28, f"job {k} failed")

    return [lambda k=k: job(k) for k in range(n)]


@settings(max_examples=80, deadline=None)
@given(n=st.integers(0, 12), failing=st.frozensets(st.integers(0, 11), max_size=3),
       threaded=st.booleans(), depth=st.integers(1, 3), drain_every=st.integers(0, 4))
def test_jobs_run_in_order_until_the_first_failure_which_every_later_call_raises(
        n: int, failing: frozenset[int], threaded: bool, depth: int, drain_every: int) -> None:
    """Whatever the depth, the mode and where the caller drains: the jobs that run are
    0, 1, ... up to the first failing one, and its exception (that object) is what submit,
    check and drain raise from when it is seen; close raises nothing."""
    before = threading.active_count()
    ran: list[int] = []
    submitted = [0]
    queue = WriteQueue(threaded=threaded, depth=depth)
    first = min((k for k in failing if k < n), default=None)
    raised: BaseException | None = None
    for k, job in enumerate(_jobs(n, failing, ran, depth, submitted)):
        try:
            queue.submit(job)  # type: ignore[arg-type]
            submitted[0] += 1
            if drain_every and k % drain_every == 0:
                queue.drain()
        except JobFailedError as err:
            raised = err
            break
    if raised is None:
        try:
            queue.drain()
        except JobFailedError as err:
            raised = err
    queue.close()
    queue.close()  # idempotent
    expected = list(range(n)) if first is None else list(range(first + 1))
    assert ran == expected
    if first is None:
        assert raised is None and queue.error is None
    else:
        assert isinstance(raised, JobFailedError) and raised.args == (28, f"job {first} failed")
        assert queue.error is raised
        with pytest.raises(JobFailedError) as again:
            queue.check()
        assert again.value is raised
    with pytest.raises(RuntimeError, match="closed"):
        queue.submit(lambda: None)
    assert threading.active_count() == before


def test_a_threaded_queue_runs_jobs_on_its_own_thread_and_inline_on_the_callers() -> None:
    for threaded in (True, False):
        where: list[threading.Thread] = []
        queue = WriteQueue(threaded=threaded)
        queue.submit(lambda: where.append(threading.current_thread()))  # noqa: B023
        queue.drain()
        queue.close()
        assert (where[0] is threading.current_thread()) is not threaded


def test_a_submit_beyond_the_depth_waits_for_the_oldest_job() -> None:
    release = threading.Event()
    started = threading.Event()
    queue = WriteQueue(threaded=True, depth=2)

    def blocked() -> None:
        started.set()
        release.wait()

    queue.submit(blocked)
    queue.submit(lambda: None)
    started.wait()
    third_done = threading.Event()

    def third() -> None:
        queue.submit(lambda: None)
        third_done.set()

    caller = threading.Thread(target=third)
    caller.start()
    assert not third_done.wait(0.2)  # two pending: the third submit is still waiting
    release.set()
    caller.join()
    assert third_done.is_set()
    queue.drain()
    queue.close()


def test_close_after_a_failure_stops_the_thread_without_raising() -> None:
    before = threading.active_count()
    ran: list[int] = []
    queue = WriteQueue(threaded=True, depth=3)
    gate = threading.Event()

    def fail() -> None:
        gate.wait()
        raise JobFailedError(5, "boom")

    queue.submit(fail)
    queue.submit(lambda: ran.append(1))
    gate.set()
    queue.close()
    assert ran == [] and isinstance(queue.error, JobFailedError)
    assert threading.active_count() == before


def test_depth_must_be_positive() -> None:
    with pytest.raises(ValueError, match="depth"):
        WriteQueue(threaded=False, depth=0)
