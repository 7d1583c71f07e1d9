"""What a sweep prints: a progress bar while it runs, the headline when it ends, and the command
that resumes it."""

from __future__ import annotations

import shlex
from collections.abc import Callable, Sequence
from pathlib import Path

from mbc_daq.console import ProgressBar
from mbc_daq.core.analysis import REST_FAMILY, WITHIN_NOISE_FACTOR
from mbc_daq.core.results import STATUS_FAILED, STATUS_INFEASIBLE, SweepSummary
from mbc_profiles.core.doe import Trial


def trial_progress(bar: ProgressBar | None = None) -> Callable[[int, int, Trial], None]:
    """The sweep's progress callback: the shared progress bar (mbc_daq.console; a line every
    10 trials when stderr is not a terminal), labelled with each trial's id."""
    shown = bar if bar is not None else ProgressBar()

    def report(done: int, total: int, trial: Trial) -> None:
        shown(done, total, trial.trial_id)
    return report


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
            floor = next((t for t in rows if t.family == family == REST_FAMILY
                          and t.rms_mps2 is not None), None)
            if floor is not None and floor.rms_mps2 is not None:
                lines.append(f"    sensor floor: {floor.trial_id}  RMS {floor.rms_mps2:.4f} "
                             f"m/s² (below {WITHIN_NOISE_FACTOR:g} × that: within noise)")
                continue
            ranked = [t for t in rows if t.family == family and t.comparable
                      and t.rms_mps2 is not None]
            if not ranked:
                lines.append(f"    best {family}: none comparable")
                continue
            best = min(ranked, key=lambda t: t.rms_mps2 or 0.0)  # smallest RMS = largest reduction
            tail = ("" if best.reduction_pct is None
                    else f", reduction {best.reduction_pct:.1f} %")
            lines.append(f"    best {family}: {best.trial_id}  RMS {best.rms_mps2:.4f} m/s²{tail}")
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
