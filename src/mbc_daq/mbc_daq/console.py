"""A progress bar on stderr, shared by the sweep (mbc_profiles) and `analyze` (mbc_daq).

It lives in mbc_daq, the lower of the two packages, so that both can use it
(mbc_plant ← mbc_daq ← mbc_profiles).
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


def duration_text(seconds: float) -> str:
    """'4.2 s' below a minute, else '2 min 05 s'."""
    seconds = max(0.0, seconds)
    if seconds < 60.0:
        return f"{seconds:4.1f} s"
    minutes, sec = divmod(round(seconds), 60)
    return f"{minutes:d} min {sec:02d} s"


class ProgressBar:
    """Items done, the current item, elapsed and estimated remaining time.

    Call it as ``bar(done, total, current)`` after each item. On a terminal it redraws one
    line (and ends it when done == total); otherwise it prints a line every ``every`` items
    and at the end so that logs stay short, or nothing at all with ``every=None``.
    """

    def __init__(self, *, stream: TextIO | None = None, width: int = 24,
                 every: int | None = 10) -> None:
        self._stream = stream if stream is not None else sys.stderr
        self._tty = self._stream.isatty()
        self._width = width
        self._every = every
        self._start = time.monotonic()

    @property
    def shown(self) -> bool:
        """Whether it writes anything to its stream."""
        return self._tty or self._every is not None

    def __call__(self, done: int, total: int, current: str) -> None:
        if not self.shown:
            return
        elapsed = time.monotonic() - self._start
        remaining = elapsed / done * (total - done) if done else float("nan")
        filled = round(self._width * done / total) if total else self._width
        bar = "#" * filled + "-" * (self._width - filled)
        label = "done" if done == total else current
        eta = "?" if done == 0 else duration_text(remaining)
        line = (f"[{bar}] {done:4d}/{total} {label:<24s} elapsed {duration_text(elapsed)}, "
                f"remaining {eta}")
        if self._tty:
            self._stream.write("\r" + line + ("\n" if done == total else ""))
            self._stream.flush()
        elif self._every is not None and (done == total or done % self._every == 0):
            self._stream.write(line + "\n")
            self._stream.flush()


__all__ = ["ProgressBar", "duration_text"]
