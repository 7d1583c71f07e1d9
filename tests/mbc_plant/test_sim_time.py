"""sim_time's array and cached forms give exactly the scalar rule's stamps."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mbc_plant.sim_time import (
    SimTimeError,
    seconds_to_ns,
    split_ns,
    stamps_of_seconds,
    tick_ns,
    tick_ns_table,
    tick_stamps,
)

times = st.floats(min_value=0.0, max_value=3600.0, allow_nan=False)


@given(st.lists(times, max_size=50))
def test_stamps_of_seconds_is_the_scalar_rule(t_s: list[float]) -> None:
    assert stamps_of_seconds(t_s) == [split_ns(seconds_to_ns(t)) for t in t_s]


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -1e-3])
def test_stamps_of_seconds_refuses_what_is_no_stamp(bad: float) -> None:
    with pytest.raises(SimTimeError):
        stamps_of_seconds([0.0, bad])


@pytest.mark.parametrize("rate_hz", [1000.0, 617.0, 4000.0, 1234.5])
def test_cached_tables_are_the_scalar_rule(rate_hz: float) -> None:
    n = 4501
    assert tick_ns_table(n, rate_hz) == [tick_ns(k, rate_hz) for k in range(n)]
    assert tick_stamps(n, rate_hz) == tuple(split_ns(tick_ns(k, rate_hz)) for k in range(n))


def test_a_caller_cannot_change_the_cached_table() -> None:
    table = tick_ns_table(10, 1000.0)
    table[3] = -1
    assert tick_ns_table(10, 1000.0)[3] == 3_000_000
