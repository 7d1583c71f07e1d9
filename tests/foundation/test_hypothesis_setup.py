"""The Hypothesis set-up of docs/TESTING.md: no example database, reproducible output, and
every text strategy from tests/strategies.py."""

from __future__ import annotations

import ast
import unicodedata

from hypothesis import given, settings

from tests.foundation._support import REPO_ROOT
from tests.strategies import ros_text, utf8_text

STRATEGIES_MODULE = REPO_ROOT / "tests" / "strategies.py"


def test_the_loaded_profile_keeps_no_example_database_and_prints_the_blob() -> None:
    for name in ("dev", "ci"):
        profile = settings.get_profile(name)
        assert profile is not None, name
        assert profile.database is None, name
        assert profile.print_blob, name
        assert profile.deadline is None, name
    loaded = settings.default  # what conftest.py loaded for this run
    assert loaded is not None and loaded.database is None and loaded.print_blob
    ci = settings.get_profile("ci")
    assert ci is not None and ci.derandomize


@settings(max_examples=300)
@given(ros_text(max_size=40), utf8_text(max_size=40))
def test_text_strategies_draw_only_what_their_format_holds(ros: str, utf8: str) -> None:
    ros.encode("utf-8")  # no lone surrogate
    utf8.encode("utf-8")
    assert "\x00" not in ros
    assert not any(unicodedata.category(ch) == "Cs" for ch in ros + utf8)


def _own_text_strategies(source: str, filename: str) -> list[str]:
    """``st.text``/``st.characters`` uses in one file's source, as ``file:line: st.name``."""
    found: list[str] = []
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Attribute) and node.attr in ("text", "characters") \
                and isinstance(node.value, ast.Name) and node.value.id in ("st", "strategies"):
            found.append(f"{filename}:{node.lineno}: st.{node.attr}")
    return found


def test_no_test_builds_its_own_text_strategy() -> None:
    """st.text / st.characters appear in tests/strategies.py only (one place says what a
    string may hold; a bare st.characters() draws lone surrogates)."""
    offenders = [found for path in sorted((REPO_ROOT / "tests").rglob("*.py"))
                 if path != STRATEGIES_MODULE
                 for found in _own_text_strategies(path.read_text(encoding="utf-8"),
                                                   str(path.relative_to(REPO_ROOT)))]
    assert not offenders, ("use tests.strategies.ros_text/utf8_text instead:\n"
                           + "\n".join(offenders))


def test_the_convention_check_sees_a_bare_strategy() -> None:
    source = ("from hypothesis import strategies as st\n"
              "names = st.text(alphabet=st.characters(exclude_characters='\\x00'))\n")
    assert _own_text_strategies(source, "t.py") == ["t.py:2: st.text", "t.py:2: st.characters"]
    assert _own_text_strategies(STRATEGIES_MODULE.read_text(encoding="utf-8"), "s.py")
