"""What a sweep prints: a progress bar while it runs, the headline when it ends, and the command
that resumes it."""

from __future__ import annotations

import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from mbc_profiles.core.doe import Trial
from mbc_profiles.core.results import STATUS_FAILED, STATUS_INFEASIBLE, SweepSummary


def _duration(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60.0:
        return f"{seconds:4.1f} s"
    minutes, sec = divmod(round(seconds), 60)
    return f"{minutes:d} min {sec:02d} s"


class ProgressBar:
    """Trials done, current trial, elapsed and estimated remaining time.

    On a terminal it redraws one line; otherwise (CI logs) it prints a line
    every `every` trials so logs stay short.
    """

    def __init__(self, *, stream: TextIO | None = None, width: int = 24, every: int = 10) -> None:
        self._stream = stream if stream is not None else sys.stderr
        self._tty = self._stream.isatty()
        self._width = width
        self._every = every
        self._start = time.monotonic()

    def __call__(self, done: int, total: int, trial: Trial) -> None:
        elapsed = time.monotonic() - self._start
        remaining = elapsed / done * (total - done) if done else float("nan")
        filled = round(self._width * done / total) if total else self._width
        bar = "#" * filled + "-" * (self._width - filled)
        current = "done" if done == total else trial.trial_id
        eta = "?" if done == 0 else _duration(remaining)
        line = (f"[{bar}] {done:4d}/{total} {current:<24s} elapsed {_duration(elapsed)}, "
                f"remaining {eta}")
        if self._tty:
            self._stream.write("\r" + line + ("\n" if done == total else ""))
            self._stream.flush()
        elif done == total or done % self._every == 0:
            self._stream.write(line + "\n")
            self._stream.flush()


def headline(summary: SweepSummary) -> str:
    """Reference RMS per arm and the best trial of each family with its reduction."""
    lines = [f"sweep {summary.sweep_id} ({summary.engine}): {len(summary.trials)} trials, "
             f"t_r = {summary.settings['t_r_s']:g} s"]
    for arm in summary.arms:
        rows = [t for t in summary.trials if t.arm == arm.arm]
        infeasible = sum(t.status == STATUS_INFEASIBLE for t in rows)
        failed = sum(t.status == STATUS_FAILED for t in rows)
        ref = ("none" if arm.reference_rms_mps2 is None
               else f"{arm.reference_trial_id} RMS {arm.reference_rms_mps2:.4f} m/s²")
        lines.append(f"  {arm.arm}: design f1 {arm.design_f1_hz:.3f} Hz, plant f1 "
                     f"{arm.plant_f1_hz:.3f} Hz; reference {ref}; "
                     f"{infeasible} infeasible, {failed} failed")
        families = sorted({t.family for t in rows})
        for family in families:
            ranked = [t for t in rows if t.family == family and t.comparable
                      and t.reduction_pct is not None]
            if not ranked:
                lines.append(f"    best {family}: none comparable")
                continue
            best = max(ranked, key=lambda t: t.reduction_pct or 0.0)
            lines.append(f"    best {family}: {best.trial_id}  RMS {best.rms_mps2:.4f} m/s², "
                         f"reduction {best.reduction_pct:.1f} %")
    return "\n".join(lines)


def resume_command(ros_args: Sequence[str], output_dir: Path) -> str:
    """The command line that resumes this sweep: its own arguments, with ``output_dir``
    pinned to the directory it wrote (the default output is new on every run, so re-running
    the same command without it would start a new sweep)."""
    args = list(ros_args)
    pin = f"output_dir:={output_dir.resolve()}"
    for i, arg in enumerate(args[:-1]):
        if arg in ("-p", "--param") and args[i + 1].startswith("output_dir:="):
            args[i + 1] = pin
            break
    else:
        if "--ros-args" not in args:
            args.append("--ros-args")
        args[args.index("--ros-args") + 1:args.index("--ros-args") + 1] = ["-p", pin]
    return shlex.join(["ros2", "run", "mbc_profiles", "sweep", *args])
