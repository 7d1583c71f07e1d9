"""The analyzer's recorder: which message of a trial goes to the bag when, in which order.

No ROS: the analyzer node (mbc_daq.analyzer_node) hands it each topic's serialized messages
in runs as they arrive, with the functions that read a run's stamps out of the bytes, and it
calls back ``write`` with what to append to the bag, ``report`` when a progress report is due
and ``complete`` when the trial has every message.

Deterministic bags. Messages of different topics arrive in an order that depends on
scheduling, so the recorder buffers them and writes in the total order (log time, topic rank
in the layout, index on the topic) up to a *watermark* below which nothing can still arrive:
the last tick every tick topic has delivered and the last G-Link progress whose sample count
has been received in full. Any interleaving of the topics' (each in its own order) arrivals
therefore writes the same messages in the same order.

Log times: a tick topic's message i is stamped tick i (checked), a sample topic's message at
its stamp (the first sample topic's stamps must increase strictly; the others are compared
with it at the end), the trial descriptor at 0, a G-Link progress at its tick, the plant
status at the last tick.

Completion is decided by counts, never by time: n_ticks messages on each tick topic, the
plant status, and the final G-Link progress with every sample it counts received on each
sample topic; then everything pending is written.

A run of messages is handled as arrays: its stamps are read in one call, checked against the
tick table (or for strict increase) in one comparison, and appended to the pending pool
(log times, bag order keys, bytes) in slices that end where a count reaches the value that
can move the watermark (a tick topic reaching the next progress tick or the last, a sample
topic reaching the oldest unconfirmed progress's count, :func:`TrialRecorder._set_triggers`),
where the watermark is re-evaluated; so it is on a progress or status message. A message at
fault ends the trial after the messages before it were taken, exactly as if the run had come
one message at a time. A flush sorts the pool once by (log time, rank, index) and takes what
is below the watermark.

Writing is decoupled from reporting: a report is due every M ticks of watermark advance (flow
control), a flush only at a report where the watermark has advanced by ``write_every_ticks``
since the last flush, and at the end. A complete bag is the same for any such spacing (the
writer's file does not depend on how its messages are batched; a trial that faults leaves in
its incomplete bag what was flushed before the fault); fewer, larger flushes pay the fixed
cost of a sort and a batch (≈ 60 numpy calls) less often.
"""

from __future__ import annotations

import itertools
import sys
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NoReturn, TypeVar

import numpy as np
import numpy.typing as npt

WATERMARK_MARGIN_NS = 2
"""A sample completed by a later tick than G is stamped ≥ t_G − 1 ns (rounding)."""
NEVER = sys.maxsize
"""A trigger no count reaches."""

Int64Array = npt.NDArray[np.int64]
RankArray = npt.NDArray[np.uint16]
"""Topic ranks: 16 bits, so that the pool's sort by rank is numpy's radix sort."""
MAX_TOPICS = 1 << 16
ObjectArray = npt.NDArray[np.object_]
StampReader = Callable[[Sequence[bytes]], tuple[Int64Array, int | None]]
"""(the stamps (ns), the messages' one length or None) of a run of messages; raises for a run
holding a message it cannot read, the error that message alone raises. The length is what the
bag's record framing needs (mbc_plant.sim_time.cdr_run_stamps_ns finds it anyway): given, a
run's messages are not measured again."""
SampleReader = Callable[[Sequence[bytes]], tuple[Int64Array, npt.NDArray[np.float64]]]
"""(stamps ns, the kept value of each sample) of a run of the first sample topic; raises like
a StampReader."""
BagWriter = Callable[[RankArray, Int64Array, list[bytes], Int64Array], None]
"""Appends messages to the bag, in the order given: (topic rank of each, log times ns,
serialized bytes, the byte length of each)."""
_Read = TypeVar("_Read")
_Scalar = TypeVar("_Scalar", bound=np.generic)


class RecordingError(Exception):
    """The trial cannot be recorded as it arrived (a misstamped message, a missing sample, an
    error while writing); the text says what, naming the topic."""

    def __init__(self, reason: str, *, handled: int = 1) -> None:
        super().__init__(reason)
        self.reason = reason
        self.handled = handled
        """Messages of the call that raised that were taken (the one at fault included); the
        rest arrived after the trial ended."""


@dataclass(frozen=True, kw_only=True)
class StreamLayout:
    """The recorded topics and their roles (mbc_plant.rig_topics gives the rig's)."""

    topics: tuple[str, ...]
    """Every recorded topic (fewer than MAX_TOPICS); the position is its rank, the bag order
    of equal log times."""
    descriptor: str
    """The trial descriptor's topic (one message, log time 0)."""
    ticks: tuple[str, ...]
    """Topics with one message per tick, message i stamped tick i."""
    samples: tuple[str, ...]
    """The G-Link's sample topics, as many messages as its progress counts; the first one's
    stamps increase strictly and its values are kept (the RMS axis)."""
    progress: str
    """The G-Link's progress (the sample counts that confirm a tick)."""
    status: str
    """The plant's status (one message, after the last tick)."""

    def __post_init__(self) -> None:
        if len(self.topics) > MAX_TOPICS:
            raise ValueError(f"{len(self.topics)} topics: a layout holds at most {MAX_TOPICS}")

    def rank(self, topic: str) -> int:
        return self.topics.index(topic)


@dataclass(frozen=True)
class ProgressMark:
    """What a G-Link progress report says: through ``tick``, ``n_samples`` were emitted."""

    tick: int
    n_samples: int
    final: bool


@dataclass(slots=True, eq=False)
class Stream:
    """One recorded topic of the trial."""

    rank: int
    count: int = 0
    """Messages received (the next one's index)."""
    stamps_ns: list[Int64Array] = field(default_factory=list)
    """Every stamp received (sample topics), in runs, for the completeness check."""
    trigger: int = NEVER
    """Re-evaluate the watermark when ``count`` reaches this."""


class Pending:
    """The messages received and not yet written, of every topic, as runs of columns: log
    times, topic ranks and bytes. Nothing is sorted on arrival; :meth:`take_below` sorts the
    pool by (log time, rank) with a stable sort, which keeps a topic's messages of one log
    time in pool order: their order on the topic (what a take leaves is in bag order, and a
    topic's later messages are added after it), so the bag order needs no index column.

    What is per run is made columns once per take, not per run (an array per run, and the
    concatenation of ≈ 60 of them, cost as much as the take's sort): a run's rank is one
    value, and so is its messages' byte length on a rig topic, both kept as (value, how
    many); its bytes as the run's list, made the pool's object array in one pass."""

    def __init__(self) -> None:
        self._log_time_ns: list[Int64Array] = []
        self._left_rank: RankArray = np.zeros(0, dtype=np.uint16)
        self._left_length: Int64Array = np.zeros(0, dtype=np.int64)
        self._left_data: ObjectArray = np.zeros(0, dtype=object)
        """What the last take left (the pool's first messages): ranks, byte lengths, bytes
        (its log times are the first of ``_log_time_ns``)."""
        self._runs: list[Sequence[bytes]] = []
        self._n_run = 0
        self._rank: list[int] = []
        self._rank_count: list[int] = []
        self._length: list[int] = []
        self._length_count: list[int] = []
        """The runs added since: their bytes, how many, and the ranks and byte lengths, each
        with how many in a row."""

    def add(self, rank: int, log_time_ns: Int64Array, data: Sequence[bytes],
            length: int | None = None) -> None:
        """The next messages of the topic of this rank, in their order on the topic (the
        sequence is kept: not to be changed after); ``length``: their one byte length, if
        they share one (else each is measured)."""
        n = len(data)
        self._log_time_ns.append(log_time_ns)
        self._runs.append(data)
        self._n_run += n
        self._rank.append(rank)
        self._rank_count.append(n)
        if length is not None:
            self._length.append(length)
            self._length_count.append(n)
        else:
            self._length += map(len, data)
            self._length_count += [1] * n

    def take_below(self, watermark_ns: int | None
                   ) -> tuple[RankArray, Int64Array, list[bytes], Int64Array]:
        """Take every message with log time < watermark (all if None), in bag order:
        (topic ranks, log times, bytes, byte lengths)."""
        if not self._log_time_ns:
            return np.zeros(0, dtype=np.uint16), np.zeros(0, dtype=np.int64), [], \
                np.zeros(0, dtype=np.int64)
        log_time_ns = _one(self._log_time_ns)
        data = _after(self._left_data, np.fromiter(
            itertools.chain.from_iterable(self._runs), dtype=object, count=self._n_run))
        rank = _after(self._left_rank, np.array(self._rank, dtype=np.uint16)
                      .repeat(self._rank_count))
        length = _after(self._left_length, np.array(self._length, dtype=np.int64)
                        .repeat(self._length_count))
        order = np.lexsort((rank, log_time_ns))  # stable: see the class docstring
        log_time_ns = log_time_ns[order]
        cut = len(order) if watermark_ns is None else \
            int(log_time_ns.searchsorted(watermark_ns))
        take, rest = order[:cut], order[cut:]
        self._left_rank, self._left_length, self._left_data = \
            rank[rest], length[rest], data[rest]
        self._log_time_ns = [log_time_ns[cut:]] if len(rest) else []
        self._runs, self._n_run = [], 0
        self._rank, self._rank_count, self._length, self._length_count = [], [], [], []
        return rank[take], log_time_ns[:cut], data[take].tolist(), length[take]


class TrialRecorder:
    """One trial being recorded (module docstring). The callbacks run inside the call that
    caused them: ``report`` after each watermark advance of at least M ticks (read
    :attr:`reported_tick` and the counts), ``write`` just before a report with the messages
    to append in bag order (possibly none) when the watermark has advanced by at least
    ``write_every_ticks`` since the last write (1: at every report), and at the end;
    ``complete`` once, after the last write."""

    def __init__(self, *, layout: StreamLayout,
                 tick_ns: Sequence[int] | npt.NDArray[np.int64],
                 progress_every_ticks: int, descriptor_cdr: bytes,
                 stamps_ns: StampReader, first_samples: SampleReader,
                 write: BagWriter, report: Callable[[], None],
                 complete: Callable[[], None], write_every_ticks: int = 1) -> None:
        self.layout = layout
        # tick_ns(k) for every tick of the trial (its length is n_ticks); never written: an
        # int64 array is taken as it is (mbc_plant.sim_time.tick_ns_array, shared by trials)
        self._tick_table = np.asarray(tick_ns, dtype=np.int64)
        self.n_ticks = len(self._tick_table)
        self.progress_every_ticks = progress_every_ticks
        self.write_every_ticks = write_every_ticks
        self._stamps_ns = stamps_ns
        self._first_samples = first_samples
        self._write, self._report, self._complete = write, report, complete
        self.streams = tuple(Stream(rank=rank) for rank in range(len(layout.topics)))
        self._ticks = tuple(self.streams[layout.rank(t)] for t in layout.ticks)
        self._samples = tuple(self.streams[layout.rank(t)] for t in layout.samples)
        self._values: list[npt.NDArray[np.float64]] = []
        self.unconfirmed: deque[ProgressMark] = deque()
        self.glink_tick = -1
        """Last G-Link progress tick whose samples have all arrived."""
        self.final: ProgressMark | None = None
        self.has_status = False
        self.reported_tick = -1
        self.written_tick = -1
        """The recorded tick at the last write (−1: none yet)."""
        self.written = 0
        self.done = False
        self.pending = Pending()
        self._append(self.streams[layout.rank(layout.descriptor)], np.zeros(1, dtype=np.int64),
                     [bytes(descriptor_cdr)])
        self._set_triggers()

    def count(self, topic: str) -> int:
        return self.streams[self.layout.rank(topic)].count

    def first_sample_stamps_ns(self) -> Int64Array:
        return _joined(self._samples[0].stamps_ns, np.int64)

    def first_sample_values(self) -> npt.NDArray[np.float64]:
        """The first sample topic's value of each sample (the RMS axis)."""
        return _joined(self._values, np.float64)

    # -- receiving -----------------------------------------------------------------------------

    def receive_ticks(self, rank: int, messages: Sequence[bytes]) -> int:
        """Messages of a tick topic in arrival order; how many were taken (the rest arrived
        after the trial completed). Raises RecordingError."""
        if self.done or not messages:
            return 0
        stream = self.streams[rank]
        (stamps, length), fault = _read_run(self._stamps_ns, messages)
        start, n_ticks = stream.count, self.n_ticks
        n_known = max(0, min(len(stamps), n_ticks - start))
        known, expected_ns = stamps[:n_known], self._tick_table[start:start + n_known]
        # the bytes compared first (≈ 5× cheaper than a comparison and any()); they differ
        # also for equal values of another dtype, which the comparison then clears
        wrong = None if n_known == len(stamps) and known.tobytes() == expected_ns.tobytes() \
            else known != expected_ns
        if wrong is not None and (n_known < len(stamps) or wrong.any()):
            bad = int(wrong.argmax()) if wrong.any() else n_known
            i = start + bad
            expected = int(self._tick_table[i]) if i < n_ticks else None
            fault = (bad, RecordingError(
                f"{self.layout.topics[rank]}: message {i} stamped {int(stamps[bad])} ns, "
                f"expected tick {i} of {n_ticks} at {expected} ns"))
        return self._take(stream, stamps, messages, fault, length)

    def receive_samples(self, rank: int, messages: Sequence[bytes]) -> int:
        """Messages of a sample topic in arrival order (see receive_ticks)."""
        if self.done or not messages:
            return 0
        stream = self.streams[rank]
        if stream is not self._samples[0]:
            (stamps, length), fault = _read_run(self._stamps_ns, messages)
            return self._take(stream, stamps, messages, fault, length, keep_stamps=True)
        (stamps, values), fault = _read_run(self._first_samples, messages)
        last = stream.stamps_ns[-1][-1:] if stream.stamps_ns else stamps[:0]
        if len(stamps) and not ((stamps[1:] > stamps[:-1]).all()
                                and (not len(last) or stamps[0] > last[0])):
            previous = np.concatenate((last, stamps[:-1]))
            after = len(stamps) - len(previous)  # 1: the first sample ever has none before
            late = np.flatnonzero(stamps[after:] <= previous)
            bad = int(late[0]) + after
            fault = (bad, RecordingError(
                f"{self.layout.topics[rank]}: sample {stream.count + bad} stamped "
                f"{int(stamps[bad])} ns is not after the previous one "
                f"({int(previous[late[0]])} ns)"))
        return self._take(stream, stamps, messages, fault, None, keep_stamps=True,
                          values=values)

    def receive_progress(self, mark: ProgressMark, data: bytes) -> None:
        """A G-Link progress (already checked to be this trial's). Raises RecordingError."""
        topic = self.layout.progress
        if not 0 <= mark.tick < self.n_ticks:
            raise RecordingError(f"{topic}: tick {mark.tick} outside the trial's "
                                 f"{self.n_ticks} ticks")
        stream = self.streams[self.layout.rank(topic)]
        self.unconfirmed.append(mark)
        self._append(stream, self._tick_table[mark.tick:mark.tick + 1], [data])
        self._advance_or_fault(stream.rank)

    def receive_status(self, data: bytes) -> None:
        """The plant status (already checked to be this trial's). Raises RecordingError."""
        topic = self.layout.status
        if self.has_status:
            raise RecordingError(f"{topic}: a second status for the trial")
        self.has_status = True
        stream = self.streams[self.layout.rank(topic)]
        self._append(stream, self._tick_table[-1:], [data])
        self._advance_or_fault(stream.rank)

    def _take(self, stream: Stream, stamps: Int64Array, messages: Sequence[bytes],
              fault: tuple[int, Exception] | None, length: int | None, *,
              keep_stamps: bool = False, values: npt.NDArray[np.float64] | None = None) -> int:
        """Append the run's messages before the one at fault (all, without one; ``length``
        their one byte length or None) in slices that end where the stream's count reaches
        its trigger, re-evaluating the watermark there, then raise the fault: what taking
        the messages one by one would do. How many were taken."""
        good = len(messages) if fault is None else fault[0]
        at = 0
        while at < good:
            end = min(good, at + stream.trigger - stream.count)
            self._append(stream, stamps[at:end], messages[at:end], length)
            if keep_stamps:
                stream.stamps_ns.append(stamps[at:end])
            if values is not None:
                self._values.append(values[at:end])
            at = end
            if stream.count >= stream.trigger:
                try:
                    self._advance()
                except Exception as err:
                    self._raise_fault(stream.rank, err, end)
                if self.done:
                    return end
        if fault is not None:
            self._raise_fault(stream.rank, fault[1], good + 1)
        return good

    def _append(self, stream: Stream, log_time_ns: Int64Array, data: Sequence[bytes],
                length: int | None = None) -> None:
        self.pending.add(stream.rank, log_time_ns, data, length)
        stream.count += len(data)

    def _advance_or_fault(self, rank: int) -> None:
        try:
            self._advance()
        except Exception as err:
            self._raise_fault(rank, err, 1)

    def _raise_fault(self, rank: int, err: Exception, handled: int) -> NoReturn:
        """End the trial with err itself, or with an error raised while recording (e.g. the
        disk is full) as a RecordingError naming the topic."""
        self.done = True
        if isinstance(err, RecordingError):
            err.handled = handled
            raise err
        raise RecordingError(f"{self.layout.topics[rank]}: {type(err).__name__}: {err}",
                             handled=handled) from err

    # -- watermark, flow control, completion ---------------------------------------------------

    def _advance(self) -> None:
        """Confirm G-Link progress, then complete the trial or, when the watermark has moved
        by M ticks, report (after a flush up to it if it has moved by write_every_ticks since
        the last one); then the triggers for the next evaluation."""
        n_sample = min(stream.count for stream in self._samples)
        while self.unconfirmed and self.unconfirmed[0].n_samples <= n_sample:
            mark = self.unconfirmed.popleft()
            self.glink_tick = mark.tick
            if mark.final:
                self.final = mark
        last_tick = min(stream.count for stream in self._ticks) - 1
        if self.final is not None and self.has_status and last_tick == self.n_ticks - 1:
            self._finish()
            return
        recorded = min(last_tick, self.glink_tick)
        if self.glink_tick >= 0 and recorded - self.reported_tick >= self.progress_every_ticks:
            if recorded - self.written_tick >= self.write_every_ticks:
                self._flush(watermark_ns(self._tick_table, glink_tick=self.glink_tick,
                                         last_tick=last_tick))
                self.written_tick = recorded
            self.reported_tick = recorded
            self._report()
        self._set_triggers()

    def _finish(self) -> None:
        """Every sample topic has the final count and the first one's stamps: write the rest."""
        assert self.final is not None
        n = self.final.n_samples
        first = self._samples[0]
        first_stamps = _joined(first.stamps_ns, np.int64)
        problems = [f"{self.layout.topics[s.rank]} has {s.count} samples, the G-Link emitted "
                    f"{n}" for s in self._samples if s.count != n]
        problems += [f"{self.layout.topics[s.rank]} stamps differ from "
                     f"{self.layout.topics[first.rank]}" for s in self._samples[1:]
                     if not np.array_equal(_joined(s.stamps_ns, np.int64), first_stamps)]
        if problems:
            raise RecordingError("; ".join(problems))
        self._flush(None)
        self.done = True
        self.reported_tick = self.written_tick = self.n_ticks - 1
        self._complete()

    def _flush(self, watermark: int | None) -> None:
        ranks, log_time_ns, data, lengths = self.pending.take_below(watermark)
        self._write(ranks, log_time_ns, data, lengths)
        self.written += len(data)

    def _set_triggers(self) -> None:
        """The counts at which a topic's next message can change what _advance does.

        A tick topic matters when it reaches the tick count that allows the next progress
        report (reported + M + 1) or, capped, all n_ticks; a sample topic when it reaches the
        sample count of the oldest unconfirmed G-Link progress. A topic already at or past
        that value is not what the watermark waits for (NEVER) until the next evaluation,
        which some other topic's trigger, a progress or the status causes. So _advance runs
        at exactly the messages where running it on every message would change something.
        """
        target = min(self.reported_tick + self.progress_every_ticks + 1, self.n_ticks)
        for stream in self._ticks:
            stream.trigger = target if stream.count < target else NEVER
        head = self.unconfirmed[0].n_samples if self.unconfirmed else NEVER
        for stream in self._samples:
            stream.trigger = head if stream.count < head else NEVER


def _read_run(read: Callable[[Sequence[bytes]], _Read], messages: Sequence[bytes]
              ) -> tuple[_Read, tuple[int, Exception] | None]:
    """What ``read`` gives for the run, or, when it raises, for the messages before the first
    one it refuses alone, with that message's position and error (a reader that refuses the
    run but none of its messages alone: the first, with the run's error)."""
    try:
        return read(messages), None
    except Exception as run_error:
        fault: tuple[int, Exception] = (0, run_error)
    for at, message in enumerate(messages):
        try:
            read([message])
        except Exception as err:
            fault = (at, err)
            break
    return read(messages[:fault[0]]), fault


def _after(left: npt.NDArray[_Scalar], runs: npt.NDArray[_Scalar]) -> npt.NDArray[_Scalar]:
    return np.concatenate((left, runs)) if len(left) else runs


def _one(parts: list[npt.NDArray[_Scalar]]) -> npt.NDArray[_Scalar]:
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def _joined(parts: list[npt.NDArray[_Scalar]], dtype: type[_Scalar]) -> npt.NDArray[_Scalar]:
    return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)


def watermark_ns(tick_ns: Sequence[int] | npt.NDArray[np.int64], *, glink_tick: int,
                 last_tick: int) -> int:
    """Log time below which nothing can still arrive: samples of ticks after the last
    confirmed G-Link tick are stamped ≥ its time − margin; tick messages after the last
    complete tick at ≥ the next tick's time."""
    watermark = int(tick_ns[glink_tick]) - WATERMARK_MARGIN_NS
    if last_tick + 1 < len(tick_ns):
        watermark = min(watermark, int(tick_ns[last_tick + 1]))
    return watermark


__all__ = ["MAX_TOPICS", "NEVER", "WATERMARK_MARGIN_NS", "BagWriter", "Pending",
           "ProgressMark", "RankArray", "RecordingError", "SampleReader", "StampReader",
           "StreamLayout", "TrialRecorder", "watermark_ns"]
