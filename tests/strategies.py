"""Hypothesis strategies for text, shared by every test (the one place that says what a
string of ours may hold).

A ROS string is UTF-8 on the wire, so it cannot hold a lone surrogate (U+D800–U+DFFF:
``str.encode("utf-8")`` raises), and rcl and rclpy treat it as a NUL-terminated C string, so
it cannot hold NUL either (``mbc_plant.rig_cdr`` refuses one). A bare ``st.characters()``
draws both — surrogates rarely enough that a test passes most runs and fails one in a few.
Use :func:`ros_text` for anything that becomes a ROS string (message fields, topic names,
bag metadata) and :func:`utf8_text` where a format can hold NUL (YAML, JSON).
"""

from __future__ import annotations

from hypothesis import strategies as st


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


__all__ = ["printable_text", "ros_characters", "ros_text", "utf8_characters", "utf8_text"]
