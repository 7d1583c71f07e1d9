"""Robustness of a fixed design to a wrong plant (SPEC §7): sensitivity curve, worst case, band.

The design (a trial) is held fixed and run (full batch chain, mbc_profiles.core.evaluate) on plants
whose mode 1 is the nominal plant's f1 × scale (the calibration target, which scales the
bending stiffness), optionally with the damping scaled too. At each scale the reduction is
taken against the arm's reference *run on the same plant* (SPEC §3's reduction, per plant:
the reference rings at the plant's own f1 too), so a curve answers "what reduction would a
user measure if the real arm's f1 were this".

* :func:`sensitivity_curve`: RMS and reduction at each scale;
* :meth:`SensitivityCurve.worst_case`: the lowest reduction over scales within 1 ± half-width
  (the grid points in the band: its resolution is the grid's);
* :meth:`SensitivityCurve.band`: the widest interval of scales around 1 on which the
  reduction stays ≥ a threshold, its edges interpolated linearly between grid points where
  the reduction crosses the threshold; ``open_low``/``open_high`` when it still holds at the
  grid's end (the band is then at least that wide). No band (None) when the nominal plant
  itself misses the threshold.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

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

DEFAULT_F1_SCALES: tuple[float, ...] = tuple(round(0.8 + 0.01 * i, 10) for i in range(41))
"""Plant f1 / nominal plant f1 from 0.8 to 1.2 in 1 % steps."""


class RobustnessError(ValueError):
    """A robustness grid or band is outside its range."""


@dataclass(frozen=True)
class SensitivityPoint:
    f1_scale: float
    damping_scale: float
    plant_f1_hz: float
    rms_mps2: float | None
    reference_mps2: float
    reason: str = ""

    @property
    def reduction_percent(self) -> float | None:
        return None if self.rms_mps2 is None else reduction_percent(self.rms_mps2,
                                                                    self.reference_mps2)


@dataclass(frozen=True)
class Band:
    """Scales [low, high] around 1 on which the reduction stays ≥ threshold."""

    threshold_percent: float
    low_scale: float
    high_scale: float
    open_low: bool
    open_high: bool

    @property
    def width(self) -> float:
        """high − low (as a fraction of the nominal f1)."""
        return self.high_scale - self.low_scale


@dataclass(frozen=True)
class SensitivityCurve:
    label: str
    points: tuple[SensitivityPoint, ...]

    @property
    def scales(self) -> tuple[float, ...]:
        return tuple(p.f1_scale for p in self.points)

    def reductions(self) -> list[float]:
        """Reduction per point, −inf where the design did not run (counts as failing)."""
        return [-math.inf if p.reduction_percent is None else p.reduction_percent
                for p in self.points]

    def nominal(self) -> SensitivityPoint:
        return min(self.points, key=lambda p: abs(p.f1_scale - 1.0))

    def worst_case(self, half_width: float) -> SensitivityPoint:
        """The point of lowest reduction with |scale − 1| ≤ half_width."""
        inside = [p for p in self.points if abs(p.f1_scale - 1.0) <= half_width + 1e-9]
        if not inside:
            raise RobustnessError(f"no grid point within ±{half_width:g} of the nominal f1")
        return min(inside, key=lambda p: -math.inf if p.reduction_percent is None
                   else p.reduction_percent)

    def band(self, threshold_percent: float) -> Band | None:
        scales = np.asarray(self.scales)
        red = np.asarray(self.reductions())
        i0 = int(np.argmin(np.abs(scales - 1.0)))
        if not red[i0] >= threshold_percent:
            return None
        hi = i0
        while hi + 1 < len(red) and red[hi + 1] >= threshold_percent:
            hi += 1
        lo = i0
        while lo > 0 and red[lo - 1] >= threshold_percent:
            lo -= 1
        return Band(threshold_percent=threshold_percent,
                    low_scale=_crossing(scales, red, lo, lo - 1, threshold_percent),
                    high_scale=_crossing(scales, red, hi, hi + 1, threshold_percent),
                    open_low=lo == 0, open_high=hi == len(red) - 1)


def _crossing(scales: np.ndarray, red: np.ndarray, inside: int, outside: int,
              threshold: float) -> float:
    """Where the reduction crosses threshold between a passing and a failing grid point
    (linear interpolation; at the failing point's side when that one did not run)."""
    if outside < 0 or outside >= len(red):
        return float(scales[inside])
    if not math.isfinite(red[outside]):
        return float(scales[inside])
    frac = (red[inside] - threshold) / (red[inside] - red[outside])
    return float(scales[inside] + frac * (scales[outside] - scales[inside]))


def sensitivity_curves(trials: Sequence[Trial], *, task: ArmTask, settings: SweepSettings,
                       f1_scales: Sequence[float] = DEFAULT_F1_SCALES,
                       damping_scale: float = 1.0) -> list[SensitivityCurve]:
    """Each trial on plants of mode 1 = task.plant_f1_hz × scale (module docstring), the
    trials of one plant run side by side (run_trials)."""
    if not f1_scales or sorted(f1_scales) != list(f1_scales):
        raise RobustnessError("f1_scales must be a non-empty increasing sequence")
    for scale in f1_scales:
        if not (math.isfinite(scale) and 0.5 <= scale <= 2.0):
            raise RobustnessError(f"f1 scale {scale!r} is outside [0.5, 2]")
    points: list[list[SensitivityPoint]] = [[] for _ in trials]
    for scale in f1_scales:
        f1 = task.plant_f1_hz * scale
        plant = plant_for(task.arm, settings=settings, f1_hz=f1, damping_scale=damping_scale)
        ref = plant_reference_rms(task, settings=settings, f1_hz=f1, damping_scale=damping_scale)
        for i, run in enumerate(run_trials(trials, plant=plant, settings=settings)):
            points[i].append(SensitivityPoint(
                f1_scale=float(scale), damping_scale=damping_scale, plant_f1_hz=f1,
                rms_mps2=rms_of(run), reference_mps2=ref, reason=reason_of(run)))
    return [SensitivityCurve(label=t.trial_id, points=tuple(p))
            for t, p in zip(trials, points, strict=True)]


def sensitivity_curve(trial: Trial, *, task: ArmTask, settings: SweepSettings,
                      f1_scales: Sequence[float] = DEFAULT_F1_SCALES,
                      damping_scale: float = 1.0) -> SensitivityCurve:
    """:func:`sensitivity_curves` of one trial."""
    return sensitivity_curves([trial], task=task, settings=settings, f1_scales=f1_scales,
                              damping_scale=damping_scale)[0]
