"""mbc_daq.core.recorder without ROS: what goes to the bag, and when, for any arrival order.

A synthetic trial in the rig's shape: five tick topics (message i stamped tick i), three
sample topics at a DAQ rate (a sample emitted at the tick that completes it), a progress
every M ticks and at the last (with the samples emitted so far), one status at the end. The
bytes carry their stamp (8 bytes) and an id, so the recorder's stamp readers are trivial.
The reference for the progress reports is the watermark policy evaluated after every message;
for the writes, a write before each report that is ``write_every`` ticks past the last one.
"""

from __future__ import annotations

import bisect
import itertools
import random
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_daq.core.recorder import (
    WATERMARK_MARGIN_NS,
    Pending,
    ProgressMark,
    RecordingError,
    StreamLayout,
    TrialRecorder,
    watermark_ns,
)

TICKS = ("clock", "command", "reference", "joints", "truth")
SAMPLES = ("imu", "imu_filtered", "time_ref")
LAYOUT = StreamLayout(topics=("trial", *TICKS, *SAMPLES, "progress", "status"),
                      descriptor="trial", ticks=TICKS, samples=SAMPLES, progress="progress",
                      status="status")
RANK = {topic: rank for rank, topic in enumerate(LAYOUT.topics)}
NS_PER_S = 1_000_000_000
DESCRIPTOR = b"descriptor"
_STAMP = struct.Struct("<q")
BagMessage = tuple[str, bytes, int]
"""(topic, bytes, log time ns): one message the recorder wrote."""


def _stamp_ns(data: bytes) -> int:
    return int(_STAMP.unpack_from(data)[0])


def _stamps_ns(messages: Sequence[bytes]) -> tuple[npt.NDArray[np.int64], int | None]:
    """The stamps, and the run's one length if its messages share one (the stamp readers'
    contract): the recorder then measures none of them, else each."""
    lengths = {len(m) for m in messages}
    return np.array([_stamp_ns(m) for m in messages], dtype=np.int64), \
        lengths.pop() if len(lengths) == 1 else None


def _first_samples(messages: Sequence[bytes]
                   ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    ns = _stamps_ns(messages)[0]
    return ns, (ns % 997).astype(np.float64)


@dataclass(frozen=True)
class Message:
    topic: str
    index: int
    log_time_ns: int
    data: bytes
    mark: ProgressMark | None = None


@dataclass(frozen=True)
class Trial:
    tick_ns: list[int]
    every: int
    streams: dict[str, list[Message]]
    write_every: int = 1
    """The recorder's write_every_ticks."""

    def bag_order(self) -> list[BagMessage]:
        sent = [Message("trial", 0, 0, DESCRIPTOR),
                *(m for ms in self.streams.values() for m in ms)]
        sent.sort(key=lambda m: (m.log_time_ns, RANK[m.topic], m.index))
        return [(m.topic, m.data, m.log_time_ns) for m in sent]


def make_trial(*, n_ticks: int, every: int, rate_hz: float, write_every: int = 1) -> Trial:
    tick_ns = [round(k * NS_PER_S / 1000.0) for k in range(n_ticks)]
    streams: dict[str, list[Message]] = {t: [] for t in LAYOUT.topics[1:]}

    def add(topic: str, ns: int, mark: ProgressMark | None = None) -> None:
        index = len(streams[topic])
        data = _STAMP.pack(ns) + f"{topic}/{index}".encode()
        streams[topic].append(Message(topic, index, ns, data, mark))

    n_samples = 0
    for k, t_ns in enumerate(tick_ns):
        for topic in TICKS:
            add(topic, t_ns)
        while round(n_samples * NS_PER_S / rate_hz) <= t_ns:
            for topic in SAMPLES:
                add(topic, round(n_samples * NS_PER_S / rate_hz))
            n_samples += 1
        if (k + 1) % every == 0 or k == n_ticks - 1:
            add("progress", t_ns, ProgressMark(tick=k, n_samples=n_samples,
                                               final=k == n_ticks - 1))
    add("status", tick_ns[-1])
    return Trial(tick_ns=tick_ns, every=every, streams=streams, write_every=write_every)


@dataclass
class Log:
    """What the recorder called back, in order."""

    batches: list[list[BagMessage]] = field(default_factory=list)
    reports: list[tuple[int, int, int]] = field(default_factory=list)
    """(arrival position, reported tick, messages written) of each report."""
    writes: list[int] = field(default_factory=list)
    """Reports made before each batch (the batch precedes the report of that index)."""
    completed_at: int | None = None


def _received(recorder: TrialRecorder) -> int:
    """Messages received so far (counted before the callbacks run), the descriptor aside."""
    return sum(stream.count for stream in recorder.streams) - 1


def deliver(recorder: TrialRecorder, run: list[Message]) -> int:
    """One call of the recorder with a run of one topic's messages; how many it took."""
    topic = run[0].topic
    if topic in TICKS:
        return recorder.receive_ticks(RANK[topic], [m.data for m in run])
    if topic in SAMPLES:
        return recorder.receive_samples(RANK[topic], [m.data for m in run])
    (message,) = run
    if message.mark is not None:
        recorder.receive_progress(message.mark, message.data)
    else:
        recorder.receive_status(message.data)
    return 1


def new_recorder(trial: Trial, log: Log) -> TrialRecorder:
    recorder: TrialRecorder

    def report() -> None:
        log.reports.append((_received(recorder) - 1, recorder.reported_tick, recorder.written))

    def complete() -> None:
        assert log.completed_at is None, "completed twice"
        log.completed_at = _received(recorder) - 1
        report()

    def write(batch: list[BagMessage]) -> None:
        log.batches.append(batch)
        log.writes.append(len(log.reports))

    recorder = TrialRecorder(
        layout=LAYOUT, tick_ns=trial.tick_ns, progress_every_ticks=trial.every,
        descriptor_cdr=DESCRIPTOR, stamps_ns=_stamps_ns, first_samples=_first_samples,
        write=_rows(write), report=report, complete=complete,
        write_every_ticks=trial.write_every)
    return recorder


def _rows(write: Callable[[list[BagMessage]], None]
          ) -> Callable[[npt.NDArray[np.uint16], npt.NDArray[np.int64], list[bytes],
                         npt.NDArray[np.int64]], None]:
    """The recorder's columns (ranks, log times, bytes, lengths) as (topic, bytes, log time)
    rows; each length must be its message's."""
    def columns(ranks: npt.NDArray[np.uint16], log_time_ns: npt.NDArray[np.int64],
                data: list[bytes], lengths: npt.NDArray[np.int64]) -> None:
        assert len(ranks) == len(log_time_ns) == len(data)
        assert lengths.dtype == np.int64 and lengths.tolist() == [len(d) for d in data]
        write([(LAYOUT.topics[rank], d, ns)
               for rank, ns, d in zip(ranks.tolist(), log_time_ns.tolist(), data, strict=True)])
    return columns


def record(trial: Trial, arrival: list[list[Message]]) -> tuple[TrialRecorder, Log]:
    """Feed a new recorder the arrival: a list of runs, one topic's consecutive messages per
    call, as the node takes them from a subscription's queue."""
    log = Log()
    recorder = new_recorder(trial, log)
    for run in arrival:
        assert deliver(recorder, run) == len(run)
    return recorder, log


def reference_reports(trial: Trial, arrival: list[Message]) -> list[tuple[int, int]]:
    """(arrival position, reported tick): the policy evaluated after every message."""
    counts = dict.fromkeys(LAYOUT.topics, 0)
    unconfirmed: list[ProgressMark] = []
    glink_tick, reported, final, status = -1, -1, False, False
    n_ticks = len(trial.tick_ns)
    out: list[tuple[int, int]] = []
    for position, message in enumerate(arrival):
        counts[message.topic] += 1
        if message.mark is not None:
            unconfirmed.append(message.mark)
        status = status or message.topic == "status"
        n_sample = min(counts[t] for t in SAMPLES)
        while unconfirmed and unconfirmed[0].n_samples <= n_sample:
            mark = unconfirmed.pop(0)
            glink_tick, final = mark.tick, final or mark.final
        last_tick = min(counts[t] for t in TICKS) - 1
        if final and status and last_tick == n_ticks - 1:
            return [*out, (position, n_ticks - 1)]
        recorded = min(last_tick, glink_tick)
        if glink_tick >= 0 and recorded - reported >= trial.every:
            out.append((position, recorded))
            reported = recorded
    raise AssertionError("the trial never completed")


def reference_writes(trial: Trial, ticks: list[int]) -> list[int]:
    """The reports (by index) that a write precedes, given the reported ticks: each
    write_every ticks past the last write, and the final one."""
    out, last = [], -1
    for at, tick in enumerate(ticks[:-1]):
        if tick - last >= trial.write_every:
            out.append(at)
            last = tick
    return [*out, len(ticks) - 1]


def interleave(trial: Trial, rng: random.Random, *, max_run: int) -> list[list[Message]]:
    """A random interleaving that keeps each topic's own order, in runs of up to max_run
    consecutive messages of one topic (progress and status: one message a call)."""
    queues = {t: list(ms) for t, ms in trial.streams.items()}
    runs: list[list[Message]] = []
    while queues:
        topic = rng.choice(sorted(queues))
        size = 1 if topic in ("progress", "status") else rng.randint(1, max_run)
        run, queues[topic] = queues[topic][:size], queues[topic][size:]
        runs.append(run)
        if not queues[topic]:
            del queues[topic]
    return runs


def _flat(arrival: list[list[Message]]) -> list[Message]:
    return [m for run in arrival for m in run]


trials = st.builds(make_trial, n_ticks=st.integers(2, 60), every=st.integers(1, 12),
                   rate_hz=st.sampled_from([617.0, 250.0, 1000.0, 1500.0]),
                   write_every=st.sampled_from([1, 1, 2, 7, 25, 100]))


@settings(max_examples=150, deadline=None)
@given(trial=trials, seed=st.integers(0, 2**32 - 1), max_run=st.integers(1, 20))
def test_any_interleaving_writes_the_bag_order_and_reports_where_the_policy_does(
        trial: Trial, seed: int, max_run: int) -> None:
    arrival = interleave(trial, random.Random(seed), max_run=max_run)
    recorder, log = record(trial, arrival)
    written = [m for batch in log.batches for m in batch]
    assert written == trial.bag_order()  # everything, each once, in (log time, rank, index)
    assert recorder.done and log.completed_at == len(_flat(arrival)) - 1
    assert recorder.written == len(written)
    assert [(p, tick) for p, tick, _ in log.reports] == \
        reference_reports(trial, _flat(arrival))
    ticks = [tick for _, tick, _ in log.reports]
    assert ticks == sorted(ticks) and ticks[-1] == len(trial.tick_ns) - 1
    assert all(b - a >= trial.every for a, b in itertools.pairwise(ticks[:-1]))
    assert log.writes == reference_writes(trial, ticks)
    assert [w for _, _, w in log.reports] == \
        [sum(map(len, log.batches[:bisect.bisect(log.writes, at)]))
         for at in range(len(log.reports))]


@settings(max_examples=100, deadline=None)
@given(trial=trials, seed=st.integers(0, 2**32 - 1))
def test_nothing_is_written_at_or_above_the_watermark_before_the_end(trial: Trial,
                                                                     seed: int) -> None:
    """Each flush before the last writes only messages below the watermark it advanced to,
    and the watermark never goes back: later messages never precede written ones."""
    arrival = interleave(trial, random.Random(seed), max_run=5)
    _, log = record(trial, arrival)
    n_ticks = len(trial.tick_ns)
    bounds = []
    for batch, at in zip(log.batches[:-1], log.writes[:-1], strict=True):
        # the report follows its flush; the watermark is at most the reported tick's time
        tick = log.reports[at][1]
        bound = trial.tick_ns[min(tick + 1, n_ticks - 1)]
        assert all(ns < bound for _, _, ns in batch)
        bounds.append(bound)
    assert bounds == sorted(bounds)
    written = [m for batch in log.batches for m in batch]
    assert written == sorted(written, key=lambda m: (m[2], RANK[m[0]]))


def test_one_message_per_call_and_whole_runs_give_the_same_bag() -> None:
    trial = make_trial(n_ticks=120, every=10, rate_hz=617.0)
    one_by_one = [[m] for m in _flat(interleave(trial, random.Random(3), max_run=1))]
    runs = interleave(trial, random.Random(3), max_run=50)
    assert [m for b in record(trial, one_by_one)[1].batches for m in b] == \
        [m for b in record(trial, runs)[1].batches for m in b] == trial.bag_order()


_pool_steps = st.lists(st.tuples(st.one_of(st.none(), st.integers(0, 3)),
                                  st.lists(st.integers(-3, 12), max_size=8),
                                  st.integers(-4, 14)), max_size=40)
"""(rank, log times, watermark): add the log times' run to that topic, or for None take below
the watermark."""


@settings(max_examples=300, deadline=None)
@given(steps=_pool_steps)
def test_the_pool_takes_in_bag_order_whatever_the_log_times(
        steps: list[tuple[int | None, list[int], int]]) -> None:
    """Runs of any log times (ties within and across topics, out of order on a topic) added
    and taken at any watermarks: each take is every message below it, in (log time, rank,
    index on the topic) order, with its length, then the rest at the end. A run's one
    length is given to every other run whose messages share one, the others measured."""
    pool = Pending()
    pending: list[tuple[int, int, int]] = []  # (log time, rank, index) not yet taken
    counts = [0] * 4

    def check(taken: tuple[npt.NDArray[np.uint16], npt.NDArray[np.int64], list[bytes],
                           npt.NDArray[np.int64]],
              expected: list[tuple[int, int, int]]) -> None:
        ranks, log_time_ns, data, lengths = taken
        assert list(zip(log_time_ns.tolist(), ranks.tolist(), data, strict=True)) == \
            [(ns, rank, b"%d/%d" % (rank, index)) for ns, rank, index in sorted(expected)]
        assert lengths.dtype == np.int64 and lengths.tolist() == [len(d) for d in data]

    for step, (rank, times, watermark) in enumerate(steps):
        if rank is not None:
            run = [b"%d/%d" % (rank, counts[rank] + k) for k in range(len(times))]
            one = {len(m) for m in run}
            pool.add(rank, np.array(times, dtype=np.int64), run,
                     one.pop() if len(one) == 1 and step % 2 else None)
            pending += [(ns, rank, counts[rank] + k) for k, ns in enumerate(times)]
            counts[rank] += len(times)
        else:
            below = [m for m in pending if m[0] < watermark]
            pending = [m for m in pending if m[0] >= watermark]
            check(pool.take_below(watermark), below)
    check(pool.take_below(None), pending)
    check(pool.take_below(None), [])


def test_the_watermark_waits_for_the_slowest_tick_topic_and_the_confirmed_glink_tick(
        ) -> None:
    tick_ns = [k * 1_000_000 for k in range(10)]
    assert watermark_ns(tick_ns, glink_tick=5, last_tick=9) == 5_000_000 - WATERMARK_MARGIN_NS
    assert watermark_ns(tick_ns, glink_tick=5, last_tick=2) == 3_000_000


def _lock_step(trial: Trial) -> list[list[Message]]:
    return [[m] for m in sorted(_flat([[m] for ms in trial.streams.values() for m in ms]),
                                key=lambda m: (m.log_time_ns, RANK[m.topic], m.index))]


def test_a_misstamped_tick_is_an_error_naming_topic_and_tick() -> None:
    trial = make_trial(n_ticks=20, every=5, rate_hz=617.0)
    joints = trial.streams["joints"]
    joints[7], joints[8] = joints[8], joints[7]
    with pytest.raises(RecordingError, match=r"^joints: message 7 stamped 8000000 ns, "
                                             r"expected tick 7 of 20 at 7000000 ns$") as info:
        record(trial, [trial.streams["joints"]])
    assert info.value.handled == 8  # the eighth message of the run was at fault


def test_a_repeated_first_sample_stamp_is_an_error() -> None:
    trial = make_trial(n_ticks=20, every=5, rate_hz=617.0)
    imu = trial.streams["imu"]
    imu.insert(4, imu[3])
    with pytest.raises(RecordingError, match=r"^imu: sample 4 stamped \d+ ns is not after "
                                             r"the previous one"):
        record(trial, [imu])


def test_missing_samples_are_an_error_at_the_end_and_nothing_more_is_written() -> None:
    trial = make_trial(n_ticks=20, every=5, rate_hz=617.0)
    trial.streams["time_ref"].pop()
    trial.streams["progress"][-1] = Message(
        "progress", 3, trial.tick_ns[-1], trial.streams["progress"][-1].data,
        ProgressMark(tick=19, n_samples=len(trial.streams["time_ref"]), final=True))
    with pytest.raises(RecordingError, match=r"imu has \d+ samples, the G-Link emitted"):
        record(trial, _lock_step(trial))


def test_an_unchecked_stream_out_of_order_is_sorted_into_the_bag_then_an_error() -> None:
    """time_ref's stamps are compared with imu's only at the end: sent first, with one
    sample moved earlier, it is out of order across several flushes; what is written before
    the error is still a prefix of the bag order."""
    trial = make_trial(n_ticks=200, every=10, rate_hz=617.0)
    expected = trial.bag_order()
    moved = trial.streams.pop("time_ref")
    moved.insert(6, moved.pop(100))
    log = Log()
    recorder = new_recorder(trial, log)
    recorder.receive_samples(RANK["time_ref"], [m.data for m in moved])
    with pytest.raises(RecordingError, match=r"^time_ref stamps differ from imu$"):
        for run in _lock_step(trial):
            deliver(recorder, run)
    written = [m for b in log.batches for m in b]
    assert len(written) > len(expected) // 2 and written == expected[:len(written)]


def test_a_write_error_becomes_a_recording_error_naming_the_topic() -> None:
    trial = make_trial(n_ticks=20, every=5, rate_hz=617.0)

    def full(_: list[BagMessage]) -> None:
        raise OSError("No space left on device")

    recorder = TrialRecorder(
        layout=LAYOUT, tick_ns=trial.tick_ns, progress_every_ticks=trial.every,
        descriptor_cdr=DESCRIPTOR, stamps_ns=_stamps_ns, first_samples=_first_samples,
        write=_rows(full), report=lambda: None, complete=lambda: None)
    with pytest.raises(RecordingError, match=r"^\w+: OSError: No space left on device$"):
        for run in _lock_step(trial):
            deliver(recorder, run)
    assert recorder.done


def test_a_progress_outside_the_trial_is_an_error() -> None:
    trial = make_trial(n_ticks=20, every=5, rate_hz=617.0)
    recorder, _ = record(trial, [])
    with pytest.raises(RecordingError, match=r"^progress: tick 20 outside the trial's 20"):
        recorder.receive_progress(ProgressMark(tick=20, n_samples=0, final=False), b"")


@dataclass
class Outcome:
    """What a recorder did with an arrival, up to its end or its first fault."""

    written: list[BagMessage]
    reports: list[tuple[int, int]]
    """(reported tick, messages written) of each report."""
    taken: int
    """Messages taken, the one at fault included."""
    error: str | None


def outcome(trial: Trial, arrival: list[list[Message]]) -> Outcome:
    log = Log()
    recorder = new_recorder(trial, log)
    taken = 0
    error = None
    for run in arrival:
        try:
            handled = deliver(recorder, run)
        except RecordingError as err:
            taken += err.handled
            error = err.reason
            break
        taken += handled
        if handled < len(run):  # the rest came after the trial completed
            break
    return Outcome([m for b in log.batches for m in b], [(t, w) for _, t, w in log.reports],
                   taken, error)


def _spoil(trial: Trial, topic: str, at: int, how: str) -> None:
    """One message of a stream made wrong: unreadable, misstamped, or one message too many
    (a tick topic: stamped as the tick after the last)."""
    stream = trial.streams[topic]
    if how == "extra":
        last = stream[-1]
        stream.append(Message(topic, last.index + 1, last.log_time_ns + 1,
                              _STAMP.pack(last.log_time_ns + 1)))
        return
    m = stream[at % len(stream)]
    data = b"bad" if how == "unreadable" else _STAMP.pack(
        stream[at % len(stream) - 1].log_time_ns if at % len(stream) else -5) + m.data[8:]
    stream[at % len(stream)] = Message(topic, m.index, m.log_time_ns, data)


@settings(max_examples=150, deadline=None)
@given(trial=trials, seed=st.integers(0, 2**32 - 1), max_run=st.integers(2, 40),
       topic=st.sampled_from([*TICKS, *SAMPLES]), at=st.integers(0, 10_000),
       how=st.sampled_from(["none", "unreadable", "misstamped", "extra"]))
def test_a_run_is_taken_as_its_messages_one_by_one(trial: Trial, seed: int, max_run: int,
                                                   topic: str, at: int, how: str) -> None:
    """Runs give what one message per call gives: the same writes and reports, and for a
    message at fault (unreadable, misstamped, a tick too many) the same error after the same
    messages; a message after the end is not taken."""
    if how != "none" and not (how == "extra" and topic in SAMPLES):
        _spoil(trial, topic, at, how)
    arrival = interleave(trial, random.Random(seed), max_run=max_run)
    in_runs = outcome(trial, arrival)
    one_by_one = outcome(trial, [[m] for m in _flat(arrival)])
    assert in_runs == one_by_one
    if how == "none" or (how == "extra" and topic in SAMPLES):
        assert in_runs.error is None and in_runs.written == trial.bag_order()
