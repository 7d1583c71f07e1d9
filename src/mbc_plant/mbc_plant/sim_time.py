"""Simulated time of the node graph: stamps from integer control ticks (docs/ARCHITECTURE.md).

One rule everywhere: control tick k is at

    ns_k = round(k · 10⁹ / f_c)

computed *exactly* in integer arithmetic from the integer k and the exact binary value of the
float f_c (so always the nearest nanosecond, ties to even; k · 10⁶ at 1 kHz). Never
accumulated, so tick 4000 is as exact as tick 1. A G-Link sample's stamp is
``round(t_j · 10⁹)`` of its aligned instant t_j in float64 (the same rounding as
``mbc_daq.core.analysis``, whose window is decided on whole nanoseconds). No ROS import:
stamps are written into messages by the callers.
"""

from __future__ import annotations

import decimal
import functools
import math
import struct
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

NS_PER_S = 1_000_000_000

_CDR_LE = b"\x00\x01"
_CDR_BE = b"\x00\x00"
_STAMP_LE = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")
_NS_LIMIT = 2**31 * NS_PER_S  # the first stamp whose seconds an int32 cannot hold

StampArrays = tuple[npt.NDArray[np.int32], npt.NDArray[np.uint32]]
"""(sec, nanosec) of n stamps, builtin_interfaces/Time's integer types: what the encoders'
``encode_many`` writes without a range check."""
_STAMP_END = 4 + _STAMP_LE.size
"""A stamp's last byte + 1: the encapsulation header, then int32 sec and uint32 nanosec."""


class SimTimeError(ValueError):
    """A tick, rate or stamp is outside what simulated time allows."""


def tick_ns(tick: int, control_rate_hz: float) -> int:
    """Stamp of control tick `tick` in nanoseconds: round(tick · 10⁹ / f_c)."""
    if tick < 0:
        raise SimTimeError(f"tick = {tick} must be ≥ 0")
    num, den = _rate_ratio(control_rate_hz)
    return _round_div(tick * NS_PER_S * den, num)


def tick_ns_table(n_ticks: int, control_rate_hz: float) -> list[int]:
    """tick_ns(k) for k = 0 … n_ticks − 1 (precomputed once per trial by the nodes)."""
    return list(_tick_ns_table(n_ticks, control_rate_hz))


def tick_ns_array(n_ticks: int, control_rate_hz: float) -> npt.NDArray[np.int64]:
    """tick_ns_table as a read-only int64 array (shared between trials of the same length):
    what the nodes check each run of received ticks' stamps against."""
    return _tick_ns_array(n_ticks, control_rate_hz)


def tick_stamps(n_ticks: int, control_rate_hz: float) -> StampArrays:
    """(sec, nanosec) of tick_ns(k) for k = 0 … n_ticks − 1, read-only arrays: what the nodes
    write into the stamps of a trial's tick messages (shared between trials of the same
    length)."""
    return _tick_stamps(n_ticks, control_rate_hz)


@functools.lru_cache(maxsize=8)
def _tick_ns_table(n_ticks: int, control_rate_hz: float) -> tuple[int, ...]:
    # A sweep's trials have a few lengths only: each table is computed once per process.
    if n_ticks < 0:
        raise SimTimeError(f"n_ticks = {n_ticks} must be ≥ 0")
    num, den = _rate_ratio(control_rate_hz)
    step = NS_PER_S * den
    return tuple(_round_div(k * step, num) for k in range(n_ticks))


@functools.lru_cache(maxsize=8)
def _tick_ns_array(n_ticks: int, control_rate_hz: float) -> npt.NDArray[np.int64]:
    ns = np.array(_tick_ns_table(n_ticks, control_rate_hz), dtype=np.int64).reshape(n_ticks)
    ns.flags.writeable = False
    return ns


@functools.lru_cache(maxsize=8)
def _tick_stamps(n_ticks: int, control_rate_hz: float) -> StampArrays:
    sec, nanosec = split_ns_array(_tick_ns_array(n_ticks, control_rate_hz))
    sec.flags.writeable = False
    nanosec.flags.writeable = False
    return sec, nanosec


def ticks_in_sequence(stamps_ns: npt.NDArray[np.int64], k0: int,
                      tick_ns: npt.NDArray[np.int64],
                      numbers: npt.NDArray[np.float64] | None = None) -> int:
    """How many of a run of received tick messages, from the first, are ticks k0, k0 + 1, …
    of the trial whose ``tick_ns_array`` is ``tick_ns``: stamped t_k (and, given ``numbers``,
    numbered k, as the speed command's z is), k < n_ticks. What a node steps before it
    reports the first message out of sequence (the rest it does not look at)."""
    expected = tick_ns[k0:k0 + len(stamps_ns)]
    n = len(expected)  # ticks past the trial's last are out of sequence
    wrong = stamps_ns[:n] != expected
    if numbers is not None:
        wrong |= numbers[:n] != np.arange(k0, k0 + n)
    if not np.count_nonzero(wrong):  # the run in sequence, found by one C call
        return n
    return int(np.flatnonzero(wrong)[0])


def _rate_ratio(control_rate_hz: float) -> tuple[int, int]:
    if not (math.isfinite(control_rate_hz) and control_rate_hz > 0.0):
        raise SimTimeError(f"control_rate_hz = {control_rate_hz!r} must be finite and > 0")
    return float(control_rate_hz).as_integer_ratio()


def _round_div(numerator: int, denominator: int) -> int:
    """numerator / denominator rounded to the nearest integer, ties to even (exact)."""
    q, r = divmod(numerator, denominator)
    twice = 2 * r
    if twice > denominator or (twice == denominator and q % 2 == 1):
        q += 1
    return q


def seconds_to_ns(t_s: float) -> int:
    """Nearest whole nanosecond of a time in seconds (ties to even, like numpy.rint)."""
    if not math.isfinite(t_s):
        raise SimTimeError(f"t_s = {t_s!r} must be finite to become a stamp")
    return round(t_s * 1e9)


def decimal_seconds_to_ns(text: str, *, name: str = "time") -> int:
    """Exact integer nanoseconds of a decimal number of seconds ('1702460000.123456789'):
    a time typed by a user (e.g. an epoch stamp), which float64 could not hold to the ns."""
    try:
        value = decimal.Decimal(text.strip())
    except decimal.InvalidOperation:
        raise SimTimeError(f"{name} = {text!r} is not a number of seconds") from None
    if not value.is_finite():
        raise SimTimeError(f"{name} = {text!r} must be a finite number of seconds")
    return int((value * NS_PER_S).to_integral_value(rounding=decimal.ROUND_HALF_EVEN))


def stamps_of_seconds(t_s: npt.ArrayLike) -> StampArrays:
    """(sec, nanosec) of seconds_to_ns for each time of an array (the G-Link's samples): the
    same integers, rounded by numpy.rint on the same float64 products, in a few calls."""
    t = np.asarray(t_s, dtype=np.float64)
    ns = np.rint(t * 1e9)
    # a NaN makes min and max NaN, which fails both comparisons: one test for all
    if ns.size and not (ns.min() >= 0 and ns.max() < _NS_LIMIT):
        if not np.all(np.isfinite(t)):
            raise SimTimeError(f"t_s has non-finite times {t[~np.isfinite(t)][:3]!r}: a stamp "
                               "needs a finite time")
        if np.any(ns < 0):
            raise SimTimeError(f"t_s has negative times {t[ns < 0][:3]!r}; simulated time "
                               "starts at 0")
        raise SimTimeError(f"t_s has times {t[ns >= _NS_LIMIT][:3]!r} past what an int32 of "
                           "seconds holds")
    return _split_ns_array(ns.astype(np.int64))


def split_ns(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a non-negative stamp in nanoseconds (builtin_interfaces/Time)."""
    if ns < 0:
        raise SimTimeError(f"stamp {ns} ns is negative; simulated time starts at 0")
    sec, nanosec = divmod(ns, NS_PER_S)
    return sec, nanosec


def split_ns_array(ns: npt.ArrayLike) -> StampArrays:
    """split_ns element-wise, as builtin_interfaces/Time's types (int32 sec, uint32 nanosec);
    SimTimeError if a stamp is negative or its seconds do not fit an int32."""
    ns_i = np.asarray(ns, dtype=np.int64)
    if ns_i.size and (ns_i.min() < 0 or ns_i.max() >= _NS_LIMIT):
        raise SimTimeError(f"stamps {ns_i[(ns_i < 0) | (ns_i >= _NS_LIMIT)][:3]!r} ns are "
                           "outside 0 … 2³¹ s (builtin_interfaces/Time)")
    return _split_ns_array(ns_i)


def _split_ns_array(ns: npt.NDArray[np.int64]) -> StampArrays:
    """split_ns_array of stamps already known to be in its range."""
    sec, nanosec = np.divmod(ns, NS_PER_S)
    return sec.astype(np.int32), nanosec.astype(np.uint32)


def join_ns(sec: int, nanosec: int) -> int:
    """Nanoseconds of a (sec, nanosec) stamp."""
    return sec * NS_PER_S + nanosec


def stamp_to_s(sec: int, nanosec: int) -> float:
    """Seconds of a ROS stamp: ``sec + nanosec·1e-9`` (the one conversion, live and offline).

    Not ``rclpy.time.Time.nanoseconds / 1e9``: that rounds differently. Window membership in
    the analysis is decided on whole nanoseconds, so either selects the same samples, but the
    live analyzer and this module must produce the *same* float arrays.
    """
    return sec + nanosec * 1e-9


def stamps_to_s(sec: npt.ArrayLike, nanosec: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """:func:`stamp_to_s` element-wise (bit-identical to the scalar function)."""
    s = np.asarray(sec, dtype=np.int64).astype(np.float64)
    ns = np.asarray(nanosec, dtype=np.int64).astype(np.float64)
    out: npt.NDArray[np.float64] = s + ns * 1e-9
    return out


def cdr_stamp_ns(cdr_bytes: bytes) -> int:
    """The first builtin_interfaces/Time of a serialized message, in nanoseconds.

    Works for every message whose first field is a std_msgs/Header or a Time (all stamped
    rig topics and rosgraph_msgs/Clock): after the 4-byte encapsulation header come int32 sec
    and uint32 nanosec. Lets the recorder read stamps without deserialising each message.
    """
    if len(cdr_bytes) < _STAMP_END:
        raise SimTimeError(f"serialized message of {len(cdr_bytes)} bytes is too short to "
                           f"hold a stamp (need ≥ {_STAMP_END})")
    head = bytes(cdr_bytes[:2])
    if head == _CDR_LE:
        sec, nanosec = _STAMP_LE.unpack_from(cdr_bytes, 4)
    elif head == _CDR_BE:
        sec, nanosec = _STAMP_BE.unpack_from(cdr_bytes, 4)
    else:
        raise SimTimeError(f"unknown CDR encapsulation {head.hex()}; expected 0001 (little "
                           "endian) or 0000 (big endian)")
    return int(sec) * NS_PER_S + int(nanosec)


def cdr_run_stamps_ns(messages: Sequence[bytes]
                      ) -> tuple[npt.NDArray[np.int64], int | None]:
    """:func:`cdr_stamp_ns` of each message of a run — the same integers, and for a run
    holding a message the scalar reader refuses, its error (SimTimeError) for the first such
    message — and the messages' one length (None when they differ, or for an empty run).

    A run of little-endian messages of one length (the rig's fixed-layout topics) is read as
    one numpy record array over the messages' concatenation; any other run message by
    message. The length is what the check for that read finds anyway, handed on for a caller
    that needs each message's length too (the analyzer's recorder: the bag's record
    framing)."""
    n = len(messages)
    if n == 0:
        return np.zeros(0, dtype=np.int64), None
    width = len(messages[0])
    # list.count, not a set: small ints compare by identity, ≈ 2× faster on a run of 200
    one_length = width >= _STAMP_END and list(map(len, messages)).count(width) == n
    if one_length:
        joined = b"".join(messages)
        if joined[0::width] == bytes(n) and joined[1::width] == _CDR_LE[1:] * n:
            fields = np.frombuffer(joined, dtype=_stamp_fields(width))
            stamps: npt.NDArray[np.int64] = fields["sec"] * np.int64(NS_PER_S) + \
                fields["nanosec"]
            return stamps, width
    return np.array([cdr_stamp_ns(m) for m in messages], dtype=np.int64), \
        width if one_length else None


@functools.lru_cache(maxsize=64)
def _stamp_fields(width: int) -> np.dtype[np.void]:
    """The stamp of a little-endian message of ``width`` bytes, as a record."""
    return np.dtype({"names": ["sec", "nanosec"], "formats": ["<i4", "<u4"],
                     "offsets": [4, 8], "itemsize": width})
