"""Hypothesis strategies for text and float64 bits, shared by every test (the one place that
says what a string of ours may hold).

A ROS string is UTF-8 on the wire, so it cannot hold a lone surrogate (U+D800–U+DFFF:
``str.encode("utf-8")`` raises), and rcl and rclpy treat it as a NUL-terminated C string, so
it cannot hold NUL either (``mbc_plant.rig_cdr`` refuses one). A bare ``st.characters()``
draws both — surrogates rarely enough that a test passes most runs and fails one in a few.
Use :func:`ros_text` for anything that becomes a ROS string (message fields, topic names,
bag metadata) and :func:`utf8_text` where a format can hold NUL (YAML, JSON).
"""

from __future__ import annotations

import struct

import numpy as np
import numpy.typing as npt
from hypothesis import strategies as st

_F64_EDGES = (0.0, -0.0, float("inf"), float("-inf"), float("nan"), 5e-324, -5e-324,
              2.2250738585072009e-308, 1.7976931348623157e308)


def utf8_characters() -> st.SearchStrategy[str]:
    """Any character UTF-8 can encode: every code point but the surrogates."""
    return st.characters(codec="utf-8")


def ros_characters() -> st.SearchStrategy[str]:
    """Any character a ROS string can hold: UTF-8 encodable and not NUL."""
    return st.characters(codec="utf-8", exclude_characters="\x00")


def utf8_text(*, min_size: int = 0, max_size: int | None = None) -> st.SearchStrategy[str]:
    """Strings of :func:`utf8_characters`."""
    return st.text(utf8_characters(), min_size=min_size, max_size=max_size)


def printable_text(*, min_size: int = 0, max_size: int | None = None) -> st.SearchStrategy[str]:
    """UTF-8 strings without control characters (categories Cc, Cs): what a name in a YAML
    file of ours holds. PyYAML writes a C1 control such as NEL (U+0085, a YAML 1.1 line break)
    unquoted and reads it back as a space, so a round trip of it is not ours to promise."""
    return st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")),
                   min_size=min_size, max_size=max_size)


def ros_text(*, min_size: int = 0, max_size: int | None = None) -> st.SearchStrategy[str]:
    """Strings a ROS ``string`` field can hold (:func:`ros_characters`)."""
    return st.text(ros_characters(), min_size=min_size, max_size=max_size)


def float64_bits() -> st.SearchStrategy[float]:
    """Any float64 bit pattern, as a Python float: NaNs with any payload and sign (quiet and
    signalling), ±0.0, ±inf, subnormals, and the usual finite values. Compare what a codec
    writes by its bytes (a NaN is not equal to itself)."""
    patterns = st.integers(min_value=0, max_value=2**64 - 1).map(
        lambda bits: struct.unpack("<d", struct.pack("<Q", bits))[0])
    return st.one_of(st.sampled_from(_F64_EDGES), patterns, st.floats(width=64))


def float64_specials(*, max_size: int) -> st.SearchStrategy[list[tuple[int, float]]]:
    """Up to ``max_size`` (position, float64_bits value) pairs for :func:`with_specials`."""
    return st.lists(st.tuples(st.integers(0, 10_000), float64_bits()), max_size=max_size)


def with_specials(values: npt.NDArray[np.float64],
                  specials: list[tuple[int, float]]) -> npt.NDArray[np.float64]:
    """``values`` with each drawn special written at its position modulo the size (in
    place, in order: a later one at the same place wins); returned for chaining."""
    flat = values.reshape(-1)
    for at, value in specials:
        if flat.size:
            flat[at % flat.size] = value
    return values


__all__ = ["float64_bits", "float64_specials", "printable_text", "ros_characters", "ros_text",
           "utf8_characters", "utf8_text", "with_specials"]
