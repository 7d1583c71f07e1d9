"""WriteQueue: a file's write jobs run in the order submitted, on one background thread or at once.

The bag writer (:class:`mbc_daq.bag.mcap_file.McapFileWriter`) hands each closed chunk's
compression, CRC and writes, and every record that must follow them in the file, to a queue
as a job. Threaded, one worker thread runs the jobs in FIFO order while the caller goes on
(zstandard, zlib.crc32 on large buffers and file writes release the GIL); inline, each job
runs in :meth:`WriteQueue.submit` itself. Both give the same file: the jobs are the same calls
in the same order, and state they write is read only by later jobs or after :meth:`drain`.

Bounded: at most ``depth`` jobs wait or run; a submit beyond that waits for the oldest.

Failures: the first job that raises stops the queue. The jobs after it do not run (the file
would no longer be what its summary says), and that job's exception itself (an OSError for a
full disk, a ValueError for a closed file) is raised on the caller's thread by the first
:meth:`submit`, :meth:`check` or :meth:`drain` after it is seen, and by every one after that.
:meth:`close` stops the thread without raising it.

No ROS: tests/mbc_daq/test_write_queue.py draws job sequences with failures.
"""

from __future__ import annotations

import collections
import concurrent.futures
from collections.abc import Callable

DEFAULT_DEPTH = 2
"""Jobs waiting or running before a submit waits: two closed chunks (≈ 1.5 MB) at most."""


class WriteQueue:
    """Runs jobs in the order submitted: on one thread of its own (``threaded``), at most
    ``depth`` of them waiting or running, or each at once on the caller's thread."""

    def __init__(self, *, threaded: bool, depth: int = DEFAULT_DEPTH,
                 name: str = "write-queue") -> None:
        if depth < 1:
            raise ValueError(f"depth = {depth} must be at least 1")
        self.threaded = threaded
        self._depth = depth
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1,
                                                           thread_name_prefix=name) \
            if threaded else None
        self._pending: collections.deque[concurrent.futures.Future[None]] = \
            collections.deque()
        self._error: BaseException | None = None
        """The first failed job's exception, once the caller's thread has seen it."""
        self._stopped = False
        """Worker side: a job failed, the later ones are skipped. Read by the worker only."""
        self._closed = False

    @property
    def error(self) -> BaseException | None:
        """The exception of the job that failed, if one did and it has been seen."""
        return self._error

    def submit(self, job: Callable[[], None]) -> None:
        """Queue ``job`` (threaded: after waiting for the oldest job when ``depth`` are
        pending) or run it now; raises the failed job's exception instead, and a closed
        queue's RuntimeError."""
        if self._closed:
            raise RuntimeError("the write queue is closed")
        self.check()
        pool = self._pool
        if pool is None:
            try:
                job()
            except BaseException as err:
                self._error = err
                raise
            return
        if len(self._pending) >= self._depth:
            self._wait_oldest()
        self._pending.append(pool.submit(self._run, job))

    def check(self) -> None:
        """Raise the exception of a job that has failed; the jobs done so far leave the
        queue. Does not wait."""
        if self._error is not None:
            raise self._error
        pending = self._pending
        while pending and pending[0].done():
            self._wait_oldest()

    def drain(self) -> None:
        """Wait for every job submitted; raise the exception of one that failed."""
        self.check()
        while self._pending:
            self._wait_oldest()

    def close(self) -> None:
        """Wait for the jobs submitted (none run after a failed one) and stop the thread;
        raises nothing. Idempotent; the queue takes no job after it."""
        if self._closed:
            return
        self._closed = True
        if self._pool is not None:
            self._pool.shutdown(wait=True)
        while self._pending and self._error is None:
            self._error = self._pending.popleft().exception()
        self._pending.clear()

    # -- internals -----------------------------------------------------------------------------

    def _wait_oldest(self) -> None:
        # the job's own exception only: a KeyboardInterrupt while waiting leaves it queued
        error = self._pending[0].exception()
        self._pending.popleft()
        if error is not None:
            self._error = error
            raise error

    def _run(self, job: Callable[[], None]) -> None:
        """A job on the worker thread, skipped after one that failed."""
        if self._stopped:
            return
        try:
            job()
        except BaseException:
            self._stopped = True
            raise


__all__ = ["DEFAULT_DEPTH", "WriteQueue"]
