"""mbc_daq.console.ProgressBar: what it writes on a terminal, in a log, and when told to be
silent (the sweep's trial_progress labels it with the trial ids)."""

from __future__ import annotations

import io
from dataclasses import dataclass

from mbc_daq.console import ProgressBar, duration_text
from mbc_profiles.sweep.console import trial_progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_one_redrawn_line_ended_when_done() -> None:
    out = Terminal()
    bar = ProgressBar(stream=out, width=4, every=None)
    for done in range(1, 4):
        bar(done, 3, f"bag{done}")
    frames = out.getvalue().split("\r")[1:]
    assert len(frames) == 3 and out.getvalue().endswith("\n")
    assert frames[0].startswith("[#---]    1/3 bag1 ") and "remaining" in frames[0]
    assert frames[-1].startswith("[####]    3/3 done ")
    assert "\n" not in "".join(frames[:-1])


def test_a_log_gets_every_nth_line_and_the_last_or_nothing() -> None:
    log = io.StringIO()
    bar = ProgressBar(stream=log, every=2)
    for done in range(1, 6):
        bar(done, 5, "x")
    assert [line.split()[1] for line in log.getvalue().splitlines()] == ["2/5", "4/5", "5/5"]
    silent = io.StringIO()
    quiet = ProgressBar(stream=silent, every=None)
    assert not quiet.shown
    quiet(1, 1, "x")
    assert silent.getvalue() == ""


@dataclass(frozen=True)
class _Trial:
    trial_id: str


def test_the_sweep_labels_it_with_the_trial_id() -> None:
    log = io.StringIO()
    report = trial_progress(ProgressBar(stream=log, every=1))
    report(1, 2, _Trial("L363-M2-rn1"))  # type: ignore[arg-type]
    assert " 1/2 L363-M2-rn1 " in log.getvalue()


def test_durations() -> None:
    assert duration_text(4.24) == " 4.2 s"
    assert duration_text(125.0) == "2 min 05 s"
    assert duration_text(-1.0) == " 0.0 s"
