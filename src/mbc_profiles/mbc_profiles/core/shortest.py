"""Shortest move (SPEC §7, issue 12 item 3): the least t_m at which a family meets a bound.

For a family (a function giving its best design for a task's t_m) and a residual bound (a
reduction ≥ R %, on the nominal plant or the worst over plant f1 × (1 ± h) at a few points),
a t_m *meets* the bound when the design is feasible on the rig (±10 V, speed, torques) and
its reduction, full batch chain, is ≥ R on every plant asked. The search:

1. **scan** t_m on :data:`SCAN_POINTS` evenly spaced values over [t_low, t_high];
2. the answer's bracket is the last failing scan point below the first scan point from which
   every scan point meets (if t_high fails, there is no answer within the range: reported);
3. **bisection** in that bracket to ``tol_s``.

Assumption: meeting the bound is monotone in t_m (a longer move has more time to cancel its
own vibration within the rig's limits). It holds in the large (rig limits only get easier
with t_m) but not exactly: for a fixed-structure family the residual oscillates with
f1 · t_m. The scan *checks* it: every scan point that meets the bound below one that fails
is listed in ``non_monotone_s``; the bisection's answer is then the shortest t_m above the
last failure, not an isolated shorter success (those are reported, not hidden).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mbc_profiles.core.doe import Trial
from mbc_profiles.core.evaluate import (
    ArmTask,
    plant_for,
    plant_reference_rms,
    reason_of,
    reduction_percent,
    rms_of,
    run_trials,
)
from mbc_profiles.core.trial import SweepSettings

SCAN_POINTS = 6
DEFAULT_TOL_S = 0.005

FamilyDesign = Callable[[ArmTask], Trial]
"""A family's best design for a task (its t_m) as a trial: what the search varies. A design
that cannot be made raises ValueError (its message is the check's reason)."""


class ShortestMoveError(ValueError):
    """A search range or bound is outside its allowed values."""


@dataclass(frozen=True)
class ResidualBound:
    """Reduction ≥ reduction_percent on plants f1 × (1 + offset) for every offset."""

    reduction_percent: float = 98.0
    f1_offsets: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.reduction_percent) and 0.0 < self.reduction_percent < 100.0):
            raise ShortestMoveError(f"reduction_percent = {self.reduction_percent!r} is "
                                    "outside (0, 100)")
        if not self.f1_offsets or any(not (-0.5 < x < 1.0) for x in self.f1_offsets):
            raise ShortestMoveError(f"f1_offsets = {self.f1_offsets!r}: give offsets in "
                                    "(-0.5, 1)")

    @classmethod
    def worst_over(cls, reduction_percent: float, half_width: float) -> ResidualBound:
        """The bound on the nominal plant and at both ends of ±half_width."""
        offsets = (0.0,) if half_width == 0.0 else (-half_width, 0.0, half_width)
        return cls(reduction_percent=reduction_percent, f1_offsets=offsets)


@dataclass(frozen=True)
class MoveCheck:
    t_m_s: float
    meets: bool
    worst_reduction_percent: float | None
    reason: str


@dataclass(frozen=True)
class ShortestMove:
    label: str
    bound: ResidualBound
    t_m_s: float | None
    """The shortest t_m found (None: not met even at t_high)."""
    design: Trial | None
    checks: tuple[MoveCheck, ...]
    non_monotone_s: tuple[float, ...] = field(default=())
    tol_s: float = DEFAULT_TOL_S


def check_move(design_for: FamilyDesign, *, task: ArmTask, t_m_s: float,
               bound: ResidualBound, settings: SweepSettings
               ) -> tuple[MoveCheck, Trial | None]:
    """Does the family's design at t_m meet the bound (module docstring)?"""
    try:
        trial = design_for(task.with_t_m(t_m_s))
    except ValueError as exc:  # an argument the family refuses at this t_m: a reason
        return MoveCheck(t_m_s, False, None, str(exc)), None
    worst: float | None = None
    for offset in bound.f1_offsets:
        f1 = task.plant_f1_hz * (1.0 + offset)
        run = run_trials([trial], plant=plant_for(task.arm, settings=settings, f1_hz=f1),
                         settings=settings)[0]
        rms = rms_of(run)
        if rms is None:
            return MoveCheck(t_m_s, False, None, reason_of(run)), trial
        red = reduction_percent(rms, plant_reference_rms(task, settings=settings, f1_hz=f1))
        worst = red if worst is None else min(worst, red)
    assert worst is not None
    meets = worst >= bound.reduction_percent
    reason = "" if meets else (f"worst reduction {worst:.3f} % < {bound.reduction_percent:g} %")
    return MoveCheck(t_m_s, meets, worst, reason), trial


def shortest_move(design_for: FamilyDesign, *, label: str, task: ArmTask, bound: ResidualBound,
                  settings: SweepSettings, t_low_s: float, t_high_s: float,
                  tol_s: float = DEFAULT_TOL_S) -> ShortestMove:
    """Scan, then bisect (module docstring)."""
    if not (math.isfinite(t_low_s) and math.isfinite(t_high_s) and 0.0 < t_low_s < t_high_s):
        raise ShortestMoveError(f"give 0 < t_low_s < t_high_s; got {t_low_s!r}, {t_high_s!r}")
    if not (math.isfinite(tol_s) and tol_s > 0.0):
        raise ShortestMoveError(f"tol_s = {tol_s!r} must be > 0 s")
    checks: list[MoveCheck] = []
    designs: dict[float, Trial | None] = {}

    def run(t: float) -> MoveCheck:
        check, profile = check_move(design_for, task=task, t_m_s=t, bound=bound,
                                    settings=settings)
        checks.append(check)
        designs[t] = profile
        return check

    scan = [run(float(t)) for t in np.linspace(t_low_s, t_high_s, SCAN_POINTS)]
    if not scan[-1].meets:
        return ShortestMove(label=label, bound=bound, t_m_s=None, design=None,
                            checks=tuple(checks), tol_s=tol_s)
    first = len(scan) - 1
    while first > 0 and scan[first - 1].meets:
        first -= 1
    non_monotone = tuple(c.t_m_s for c in scan[: max(first - 1, 0)] if c.meets)
    if first == 0:
        return ShortestMove(label=label, bound=bound, t_m_s=scan[0].t_m_s,
                            design=designs[scan[0].t_m_s], checks=tuple(checks),
                            non_monotone_s=non_monotone, tol_s=tol_s)
    lo, hi = scan[first - 1].t_m_s, scan[first].t_m_s
    while hi - lo > tol_s:
        mid = 0.5 * (lo + hi)
        if run(mid).meets:
            hi = mid
        else:
            lo = mid
    return ShortestMove(label=label, bound=bound, t_m_s=hi, design=designs[hi],
                        checks=tuple(checks), non_monotone_s=non_monotone, tol_s=tol_s)
