"""A recommended profile for the calibrated twin (issue #13): the task's best design on it.

**The rule.** The candidates are every trial of the task's design (its families and grids,
designed as the task says: the ids of the table's trials) that the rig can run. Each is run
on the calibrated twin (mbc_profiles.core.calibration.LinearTwin: the batch chain, the plant
by linearity) at three values of the fitted parameter: the best value and the two ends of
its interval (an end beyond the scan: the scan's end), so the recommendation is robust to
what the table leaves uncertain. Its figure is the **worst-case reduction** over the three
(vs the task's reference at the same value, SPEC §3); the recommended design has the
largest, ties by the reduction at the best value. The best design of each family is listed
beside it, so a user sees what each family can do on this arm.

**Within noise.** The sensor floor is the twin's no-motion reading (the G-Link's noise and
12-bit quantisation through the 30 Hz filter, ≈ 0.004 m/s², SPEC §7), with the recommended
trial's own noise seed. Designs whose residual RMS stays below twice the floor at all
three values cannot be told apart on the rig: they are counted, and when the recommended
one is among them the ranking at the top is said to be within noise.

This is a nominal-and-interval check over one fitted parameter, not the robustness
analysis over a band of plant f1 (SPEC §7, its own module when that work lands).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mbc_profiles.core.calibration import (
    Calibration,
    CalibrationError,
    CalibrationTarget,
    LinearTwin,
    model_values,
    twin_point,
)
from mbc_profiles.core.results_table import REDUCTION

WITHIN_NOISE_FACTOR = 2.0
"""Residual RMS below this many times the sensor floor is within noise (SPEC §7)."""


@dataclass(frozen=True)
class DesignScore:
    """One candidate design on the calibrated twin."""

    trial_id: str
    family: str
    params: dict[str, float]
    reduction_pct: float
    """At the best value."""
    worst_reduction_pct: float
    """The least over the evaluated values."""
    worst_at: float
    """The parameter value where it is least."""
    rms_mps2: float
    """Residual RMS at the best value."""
    max_rms_mps2: float
    """The largest residual RMS over the evaluated values."""


@dataclass(frozen=True)
class Recommendation:
    parameter: str
    unit: str
    values: tuple[float, float, float]
    """(low, best, high): the parameter values the candidates are run at."""
    recommended: DesignScore
    best_per_family: tuple[DesignScore, ...]
    """Each family's best design by the same rule, in the task's family order."""
    candidates: int
    infeasible: tuple[tuple[str, str], ...]
    """(trial id, why) of the design's trials the rig cannot run."""
    floor_rms_mps2: float
    within_noise: int
    """Candidates whose RMS stays below WITHIN_NOISE_FACTOR × the floor at every value."""

    @property
    def top_within_noise(self) -> bool:
        return self.recommended.max_rms_mps2 < WITHIN_NOISE_FACTOR * self.floor_rms_mps2


def evaluation_values(c: Calibration) -> tuple[float, float, float]:
    """(low, best, high): the interval's ends, the scan's ends for an end beyond the scan."""
    scan = [v for v, _ in c.scan]
    low = c.interval[0] if c.interval[0] is not None else min(scan)
    high = c.interval[1] if c.interval[1] is not None else max(scan)
    return low, c.best, high


def _best(scores: list[DesignScore]) -> DesignScore:
    return max(scores, key=lambda s: (s.worst_reduction_pct, s.reduction_pct))


def recommend(target: CalibrationTarget, calibration: Calibration) -> Recommendation:
    """The module doc's rule on the twin calibrated by ``calibration``."""
    twin = LinearTwin(target, [t.trial_id for t in target.trials])
    values = evaluation_values(calibration)
    rms_at, reductions = [], []
    ids = list(twin.ids)
    for value in values:
        kappa, time_scale = twin_point(target, calibration.parameter, value)
        rms = twin.rms(stiffness_scale=kappa, time_scale=time_scale)
        rms_at.append([rms[tid] for tid in ids])
        red = model_values(rms, target=target, quantity=REDUCTION, ids=ids)
        reductions.append([red[tid] for tid in ids])
    rms_a, red_a = np.array(rms_at), np.array(reductions)
    by_id = {t.trial_id: t for t in target.trials}
    scores = [DesignScore(trial_id=tid, family=by_id[tid].family,
                          params=dict(by_id[tid].params), reduction_pct=float(red_a[1, i]),
                          worst_reduction_pct=float(red_a[:, i].min()),
                          worst_at=values[int(np.argmin(red_a[:, i]))],
                          rms_mps2=float(rms_a[1, i]), max_rms_mps2=float(rms_a[:, i].max()))
              for i, tid in enumerate(ids)]
    if not scores:
        raise CalibrationError(f"no trial of {target.arm_key}'s design can run on the rig: "
                               "nothing to recommend")
    best = _best(scores)
    families = list(dict.fromkeys(s.family for s in scores))
    per_family = tuple(_best([s for s in scores if s.family == f]) for f in families)
    time_scale = twin_point(target, calibration.parameter, values[1])[1]
    floor = twin.floor_rms(best.trial_id, time_scale=time_scale)
    quiet = int(np.count_nonzero(rms_a.max(axis=0) < WITHIN_NOISE_FACTOR * floor))
    return Recommendation(parameter=calibration.parameter, unit=calibration.unit,
                          values=values, recommended=best, best_per_family=per_family,
                          candidates=len(scores), infeasible=tuple(twin.infeasible.items()),
                          floor_rms_mps2=floor, within_noise=quiet)
