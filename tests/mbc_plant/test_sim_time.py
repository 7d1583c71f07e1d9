"""mbc_plant.sim_time, the one time conversion: hand cases, and the array and cached forms give
exactly the scalar rule's stamps (and the run stamp reader the scalar reader's)."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_plant.sim_time import (
    NS_PER_S,
    SimTimeError,
    StampArrays,
    cdr_run_stamps_ns,
    cdr_stamp_ns,
    decimal_seconds_to_ns,
    seconds_to_ns,
    split_ns,
    split_ns_array,
    stamp_to_s,
    stamps_of_seconds,
    stamps_to_s,
    tick_ns,
    tick_ns_array,
    tick_ns_table,
    tick_stamps,
    ticks_in_sequence,
)

NS = 1_000_000_000
EPOCH_NS = 1_702_460_000 * NS + 123_456_789
times = st.floats(min_value=0.0, max_value=3600.0, allow_nan=False)


def _pairs(stamps: StampArrays) -> list[tuple[int, int]]:
    sec, nanosec = stamps
    assert sec.dtype == np.int32 and nanosec.dtype == np.uint32  # builtin_interfaces/Time's
    return list(zip(sec.tolist(), nanosec.tolist(), strict=True))


@given(st.lists(st.one_of(times, st.floats(min_value=-4e-10, max_value=0.0),
                          st.floats(min_value=2.0**31 - 1.0, max_value=2.0**31 - 1e-6)),
                max_size=50))
def test_stamps_of_seconds_is_the_scalar_rule(t_s: list[float]) -> None:
    assert _pairs(stamps_of_seconds(t_s)) == [split_ns(seconds_to_ns(t)) for t in t_s]


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -1e-3, 2.0**31])
def test_stamps_of_seconds_refuses_what_is_no_stamp(bad: float) -> None:
    with pytest.raises(SimTimeError):
        stamps_of_seconds([0.0, bad])


@given(st.lists(st.integers(min_value=0, max_value=2**31 * NS - 1), max_size=20))
def test_split_ns_array_is_split_ns(ns: list[int]) -> None:
    assert _pairs(split_ns_array(np.array(ns, dtype=np.int64))) == [split_ns(n) for n in ns]


@pytest.mark.parametrize("bad", [-1, 2**31 * NS])
def test_split_ns_array_refuses_what_an_int32_of_seconds_cannot_hold(bad: int) -> None:
    with pytest.raises(SimTimeError, match="outside"):
        split_ns_array([0, bad])


@pytest.mark.parametrize("rate_hz", [1000.0, 617.0, 4000.0, 1234.5])
def test_cached_tables_are_the_scalar_rule(rate_hz: float) -> None:
    n = 4501
    assert tick_ns_table(n, rate_hz) == [tick_ns(k, rate_hz) for k in range(n)]
    assert tick_ns_array(n, rate_hz).tolist() == tick_ns_table(n, rate_hz)
    assert _pairs(tick_stamps(n, rate_hz)) == [split_ns(tick_ns(k, rate_hz)) for k in range(n)]


def test_a_caller_cannot_change_the_cached_table() -> None:
    table = tick_ns_table(10, 1000.0)
    table[3] = -1
    assert tick_ns_table(10, 1000.0)[3] == 3_000_000
    for array in (tick_ns_array(10, 1000.0), *tick_stamps(10, 1000.0)):
        with pytest.raises(ValueError, match="read-only"):
            array[3] = 0

def test_stamp_to_s_hand_cases() -> None:
    assert stamp_to_s(1, 500_000_000) == 1.5
    assert stamp_to_s(0, 1) == 1e-9
    assert stamp_to_s(3, 0) == 3.0
    assert split_ns(seconds_to_ns(1.5)) == (1, 500_000_000)
    assert split_ns(seconds_to_ns(1 / 617)) == (0, 1_620_746)  # 1 620 745.54 ns rounds up
    assert decimal_seconds_to_ns("1702460000.123456789") == EPOCH_NS
    with pytest.raises(SimTimeError, match="t_start"):
        decimal_seconds_to_ns("soon", name="t_start")


@given(st.lists(st.tuples(st.integers(0, 2**31 - 1), st.integers(0, NS - 1)),
                min_size=1, max_size=40))
def test_vectorised_stamp_conversion_is_bit_identical(stamps: list[tuple[int, int]]) -> None:
    sec = np.array([s for s, _ in stamps])
    nsec = np.array([n for _, n in stamps])
    vec = stamps_to_s(sec, nsec)
    assert [float(v).hex() for v in vec] == [stamp_to_s(s, n).hex() for s, n in stamps]


@given(st.floats(0.0, 1.0e5, allow_nan=False))
def test_stamping_then_converting_keeps_the_nanosecond(t_s: float) -> None:
    # What the window decision in residual_rms rounds to: the same samples are selected
    # from a bag as from the live float times.
    sec, nanosec = split_ns(seconds_to_ns(t_s))
    assert 0 <= nanosec < NS
    assert round(stamp_to_s(sec, nanosec) * 1e9) == round(t_s * 1e9)



def _in_sequence_one_by_one(stamps: list[int], k0: int, table: list[int],
                            numbers: list[float] | None) -> int:
    """The nodes' rule message by message (what they did before runs were checked at once)."""
    for i, stamp in enumerate(stamps):
        k = k0 + i
        if (numbers is not None and numbers[i] != k) or k >= len(table) or stamp != table[k]:
            return i
    return len(stamps)


@given(st.integers(min_value=0, max_value=40), st.integers(min_value=0, max_value=45),
       st.integers(min_value=0, max_value=12), st.booleans(), st.data())
def test_ticks_in_sequence_is_the_message_by_message_rule(n_ticks: int, k0: int, n: int,
                                                         numbered: bool,
                                                         data: st.DataObject) -> None:
    table = tick_ns_table(n_ticks, 617.0)
    stamps = [table[k] if k < n_ticks else tick_ns(k, 617.0) for k in range(k0, k0 + n)]
    numbers = [float(k) for k in range(k0, k0 + n)]
    for i in data.draw(st.lists(st.integers(min_value=0, max_value=max(n - 1, 0)),
                                max_size=2 if n else 0)):
        if data.draw(st.booleans()):
            stamps[i] += data.draw(st.sampled_from([-1, 1, 10**9]))
        else:
            numbers[i] = data.draw(st.sampled_from([float("nan"), numbers[i] + 1, -0.5]))
    got = ticks_in_sequence(np.array(stamps, dtype=np.int64).reshape(n), k0,
                            tick_ns_array(n_ticks, 617.0),
                            np.array(numbers).reshape(n) if numbered else None)
    assert got == _in_sequence_one_by_one(stamps, k0, table, numbers if numbered else None)
_cdr_message = st.one_of(
    # a stamped message: encapsulation (mostly little-endian), sec, nanosec, then a body
    st.builds(lambda head, sec, nanosec, body, big: head + struct.pack(
        ">iI" if big else "<iI", sec, nanosec) + body,
        st.sampled_from([b"\x00\x01\x00\x00", b"\x00\x01\x00\x00", b"\x00\x00\x00\x00",
                         b"\x00\x07\x00\x00"]),
        st.integers(-(1 << 31), (1 << 31) - 1), st.integers(0, (1 << 32) - 1),
        st.binary(max_size=40), st.booleans()),
    st.binary(max_size=14),  # short or arbitrary bytes
)


def _scalar_stamps(messages: list[bytes]) -> list[int] | str:
    try:
        return [cdr_stamp_ns(m) for m in messages]
    except SimTimeError as err:
        return str(err)


@settings(max_examples=300)
@given(messages=st.lists(_cdr_message, max_size=12), same_length=st.booleans())
def test_cdr_run_stamps_ns_is_the_scalar_reader_with_its_first_error(messages: list[bytes],
                                                                  same_length: bool) -> None:
    """Runs of one length (the rig's fixed layouts) or of mixed lengths, empty and single,
    negative and largest stamps, big-endian and bad encapsulations, messages too short."""
    if same_length and messages:
        width = max(len(m) for m in messages)
        messages = [m.ljust(width, b"\x05") for m in messages]
    expected = _scalar_stamps(messages)
    if isinstance(expected, str):
        with pytest.raises(SimTimeError) as info:
            cdr_run_stamps_ns(messages)[0]
        assert str(info.value) == expected
    else:
        got = cdr_run_stamps_ns(messages)[0]
        assert got.dtype == np.int64 and got.tolist() == expected
        stamps, length = cdr_run_stamps_ns(messages)
        assert stamps.dtype == np.int64 and stamps.tolist() == expected
        lengths = {len(m) for m in messages}
        assert length == (lengths.pop() if len(lengths) == 1 else None)


def test_cdr_run_stamps_ns_hand_cases() -> None:
    le = b"\x00\x01\x00\x00"
    extremes = [le + struct.pack("<iI", -(1 << 31), 0), le + struct.pack("<iI", (1 << 31) - 1,
                                                                          (1 << 32) - 1)]
    assert cdr_run_stamps_ns(extremes)[0].tolist() == [-(1 << 31) * NS_PER_S,
                                                ((1 << 31) - 1) * NS_PER_S + (1 << 32) - 1]
    assert cdr_run_stamps_ns([])[0].shape == (0,)
    with pytest.raises(SimTimeError, match="too short to hold a stamp"):
        cdr_run_stamps_ns([*extremes, le])[0]
