"""Figures of merit (SPEC §3): residual RMS, reference per arm, reduction ratios.

Residual RMS of one trial. The bending-axis (x) acceleration as the G-Link
recorded it, with its aligned PC time stamps, is

1. cut to the record ``0 ≤ t < t_m + t_r``,
2. filtered zero-phase over that whole record (2nd-order 30 Hz Butterworth at
   the sensor's *nominal* rate, filters.zero_phase_lowpass: so the result does
   not depend on how long the recording ran past t_m + t_r),
3. windowed to ``t_m ≤ t < t_m + t_r`` (half-open: a t_r-second window holds
   about t_r·f_s samples and a sample exactly at t_m + t_r, which needs a
   later tick to exist, is never required), and
4. RMS = sqrt(mean(y²)) over the window (no mean removal: the bending axis
   reads 0 at rest).

Window membership is decided on time stamps rounded to whole nanoseconds (the
resolution of a ROS stamp), so a live record and the bag made from it select
the same samples.

Reference and reduction. The reference of an arm is its Modification-1 trial
with r_z = 1, ζ = 0.1; where several candidates (both r_c) have an RMS, the
one with the larger RMS (worst case; ties: first in input order). A trial named
as the reference (``ReferenceRule.named``) replaces the rule for its arm; with
``ReferenceRule.enabled`` false no arm has one, and the trials are still
comparable (ranked) by RMS, without reductions. Each arm may have its own rule
(a task file's r_z, ζ; ``reduction_table(…, arm_rules=…)``), and a graph trial
carries its arm's rule (:func:`rule_to_mapping`) so its bags re-analyse alike. Reduction
ratio = (RMS_ref − RMS) / RMS_ref × 100 %, per arm. Infeasible or failed trials
carry no RMS (None or non-finite) and simply get no reduction. A trial whose
acceleration saturated, or whose arm reference saturated, keeps its numbers
but is flagged not comparable.

This module does not know the profile package's types: trials are anything
with the attributes of ``TrialLike``; the family name and parameter keys that
identify the reference are configurable in ``ReferenceRule`` (defaults: family
"M1", parameters "r_z" and "zeta").
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from mbc_daq.core.filters import (
    POSTPROCESS_CUTOFF_HZ,
    POSTPROCESS_ORDER,
    ButterworthDesign,
    PadType,
    zero_phase_lowpass,
)
from mbc_daq.core.residual_metrics import ResidualMetrics, residual_metrics

DEFAULT_RESIDUAL_TIME_S = 3.0
"""t_r: one value for every trial of a sweep (SPEC §3)."""
REST_FAMILY = "REST"
"""The no-motion trial's family (SPEC §7 the sensor floor: 0 V throughout, noise and
quantisation only); mbc_profiles registers it, the reports read its RMS as the floor."""
FLOOR_NOTE = "the sensor floor: no motion, noise and quantisation only (not ranked)"
WITHIN_NOISE_FACTOR = 2.0
"""A residual RMS below this × the sensor floor is within noise: rankings there are not
something the rig can tell (SPEC §7)."""


def within_noise(rms_mps2: float | None, floor_mps2: float | None) -> bool:
    """RMS < WITHIN_NOISE_FACTOR × floor (False when either is missing)."""
    return (rms_mps2 is not None and floor_mps2 is not None and math.isfinite(rms_mps2)
            and rms_mps2 < WITHIN_NOISE_FACTOR * floor_mps2)


class AnalysisError(ValueError):
    """Inputs to an analysis cannot give a meaningful figure; the message says why."""


@dataclass(frozen=True)
class ResidualRms:
    """Residual RMS of one trial and what it was computed over."""

    rms_mps2: float
    t_m_s: float
    t_r_s: float
    n_record: int
    """Samples in the filtered record 0 ≤ t < t_m + t_r."""
    n_window: int
    """Samples in the window t_m ≤ t < t_m + t_r."""
    window_first_s: float
    window_last_s: float
    metrics: ResidualMetrics | None = None
    """Peak, settling time, spectrum peak and damping of the same window
    (mbc_daq.core.residual_metrics)."""


def _ns(t_s: npt.NDArray[np.float64] | float) -> npt.NDArray[np.int64]:
    return np.asarray(np.rint(np.asarray(t_s, dtype=np.float64) * 1e9), dtype=np.int64)


@dataclass(frozen=True, eq=False)
class ResidualWindow:
    """The residual of one trial: the zero-phase filtered bending acceleration y in the
    window t_m ≤ t < t_m + t_r (what the RMS, the residual metrics and the modal
    identification are all computed over)."""

    t_s: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    t_m_s: float
    t_r_s: float
    sample_rate_hz: float
    n_record: int
    """Samples in the filtered record 0 ≤ t < t_m + t_r."""


def residual_window(t_s: npt.ArrayLike, accel_bending_mps2: npt.ArrayLike, *, t_m_s: float,
                    sample_rate_hz: float, t_r_s: float = DEFAULT_RESIDUAL_TIME_S,
                    cutoff_hz: float = POSTPROCESS_CUTOFF_HZ, order: int = POSTPROCESS_ORDER,
                    padtype: PadType = "odd", padlen: int | None = None) -> ResidualWindow:
    """Steps 1–3 of the module doc: the filtered bending acceleration over [t_m, t_m + t_r).

    ``accel_bending_mps2`` may also be (n, k): k records sampled at the same instants t_s,
    filtered column by column (y is then (n_window, k))."""
    t = np.asarray(t_s, dtype=np.float64)
    a = np.asarray(accel_bending_mps2, dtype=np.float64)
    if t.ndim != 1 or a.ndim not in (1, 2) or a.shape[0] != t.shape[0]:
        raise AnalysisError(
            f"t_s (shape {t.shape}) and accel_bending_mps2 (shape {a.shape}) must be 1-D "
            "(or n × k) and of equal length")
    if not (math.isfinite(t_m_s) and t_m_s >= 0.0):
        raise AnalysisError(f"t_m_s = {t_m_s!r} must be finite and ≥ 0 s")
    if not (math.isfinite(t_r_s) and t_r_s > 0.0):
        raise AnalysisError(f"t_r_s = {t_r_s!r} must be finite and > 0 s")
    if t.size and (not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0)):
        raise AnalysisError("t_s must be finite and strictly increasing")
    if not np.all(np.isfinite(a)):
        raise AnalysisError("accel_bending_mps2 has non-finite values")
    t_ns = _ns(t)
    m_ns = int(_ns(t_m_s))
    end_ns = int(_ns(t_m_s + t_r_s))
    in_record = (t_ns >= 0) & (t_ns < end_ns)
    if not in_record.any():
        raise AnalysisError(
            f"no samples in the record 0 ≤ t < t_m + t_r = {t_m_s + t_r_s:g} s")
    design = _butterworth(float(sample_rate_hz), float(cutoff_hz), order)
    y = zero_phase_lowpass(a[in_record], design=design, padtype=padtype, padlen=padlen)
    t_rec = t_ns[in_record]
    in_window = t_rec >= m_ns
    if not in_window.any():
        raise AnalysisError(
            f"no samples in the residual window {t_m_s:g} ≤ t < {t_m_s + t_r_s:g} s")
    return ResidualWindow(t_s=t[in_record][in_window], y=y[in_window], t_m_s=t_m_s,
                          t_r_s=t_r_s, sample_rate_hz=float(sample_rate_hz),
                          n_record=int(y.shape[0]))


def window_rms(window: ResidualWindow) -> ResidualRms:
    """Step 4 of the module doc, and the residual metrics of the same window."""
    yw, t_win = window.y, window.t_s
    return ResidualRms(
        rms_mps2=float(np.sqrt(np.mean(yw * yw))), t_m_s=window.t_m_s, t_r_s=window.t_r_s,
        n_record=window.n_record, n_window=int(yw.shape[0]),
        window_first_s=float(t_win[0]), window_last_s=float(t_win[-1]),
        metrics=residual_metrics(t_win, yw, t_m_s=window.t_m_s,
                                 sample_rate_hz=window.sample_rate_hz))


def window_rms_columns(window: ResidualWindow) -> npt.NDArray[np.float64]:
    """Step 4 for each column of an (n_window, k) window: k residual RMS values."""
    y = window.y
    return np.asarray(np.sqrt(np.mean(y * y, axis=0)), dtype=np.float64)


def residual_rms(t_s: npt.ArrayLike, accel_bending_mps2: npt.ArrayLike, *, t_m_s: float,
                 sample_rate_hz: float, t_r_s: float = DEFAULT_RESIDUAL_TIME_S,
                 cutoff_hz: float = POSTPROCESS_CUTOFF_HZ, order: int = POSTPROCESS_ORDER,
                 padtype: PadType = "odd", padlen: int | None = None) -> ResidualRms:
    """RMS of the zero-phase filtered bending acceleration over [t_m, t_m + t_r)."""
    return window_rms(residual_window(t_s, accel_bending_mps2, t_m_s=t_m_s,
                                      sample_rate_hz=sample_rate_hz, t_r_s=t_r_s,
                                      cutoff_hz=cutoff_hz, order=order, padtype=padtype,
                                      padlen=padlen))


@functools.lru_cache(maxsize=32)
def _butterworth(sample_rate_hz: float, cutoff_hz: float, order: int) -> ButterworthDesign:
    """One design per (rate, cut-off, order): immutable, and designing it costs more than
    filtering a trial's record (a sweep asks for the same one every trial)."""
    return ButterworthDesign(sample_rate_hz=sample_rate_hz, cutoff_hz=cutoff_hz, order=order)


class TrialLike(Protocol):
    """What the analysis needs to know of a trial (the profile package adapts to it)."""

    @property
    def trial_id(self) -> str: ...

    @property
    def arm(self) -> str: ...

    @property
    def family(self) -> str: ...

    @property
    def params(self) -> Mapping[str, float]: ...

    @property
    def rms_mps2(self) -> float | None: ...

    @property
    def saturation_count(self) -> int: ...


@dataclass(frozen=True)
class TrialMeasurement:
    """A plain TrialLike value: the per-trial result of a run (rms None = no result)."""

    trial_id: str
    arm: str
    family: str
    params: Mapping[str, float] = field(default_factory=dict)
    rms_mps2: float | None = None
    saturation_count: int = 0
    note: str = ""
    """Why there is no RMS (infeasible/failed), or anything else worth reporting."""


def has_rms(trial: TrialLike) -> bool:
    """True when the trial carries a usable (finite, ≥ 0) RMS."""
    r = trial.rms_mps2
    return r is not None and math.isfinite(r) and r >= 0.0


NO_REFERENCE_NOTE = "no reference (reference none): trials ranked by RMS, no reductions"
NAMED_REFERENCE_NOTE = "named by the user"


@dataclass(frozen=True)
class ReferenceRule:
    """Which trials are reference candidates: a family and exact parameter values; or trials
    named by id (an arm with a named trial takes it instead of the rule); or none at all.

    One rule may serve every arm, or each arm has its own (``reduction_table``'s
    ``arm_rules``: a task file's r_z, ζ; a sweep's named reference). A trial carries its
    arm's rule (the graph's trial descriptor, as :func:`rule_to_mapping`), so a re-analysis
    of its bags applies the sweep's rule."""

    family: str = "M1"
    params: tuple[tuple[str, float], ...] = (("r_z", 1.0), ("zeta", 0.1))
    abs_tol: float = 1e-9
    """Tolerance on parameter equality (ζ = 0.1 may arrive as 0.1000000001)."""
    named: tuple[str, ...] = ()
    """Trial ids named as references (at most one per arm; arms without one use the rule)."""
    enabled: bool = True
    """False: no arm has a reference (trials are still ranked by RMS)."""
    strict_named: bool = False
    """True (an arm's own rule that names its reference): the named trial or none, never the
    family rule, also when the named trial is not among the trials (an infeasible trial
    leaves no bag)."""

    def may_select(self, trial: TrialLike) -> bool:
        """Whether :func:`select_reference` can take this trial into account: named, or
        matching the rule. Its choice over any trials is its choice over those of them for
        which this holds (in the same order)."""
        return trial.trial_id in self.named or self.matches(trial)

    def matches(self, trial: TrialLike) -> bool:
        if not self.enabled:
            return False
        if trial.family != self.family:
            return False
        for key, want in self.params:
            got = trial.params.get(key)
            if got is None or not abs(float(got) - want) <= self.abs_tol:
                return False
        return True


_RULE_KEYS = ("enabled", "family", "params", "named", "strict_named")


def rule_to_mapping(rule: ReferenceRule) -> dict[str, object]:
    """The rule as plain JSON values (its tolerance is the default's), read back exactly by
    :func:`rule_from_mapping`."""
    return {"enabled": rule.enabled, "family": rule.family,
            "params": {k: float(v) for k, v in rule.params}, "named": list(rule.named),
            "strict_named": rule.strict_named}


def rule_from_json(text: str, *, where: str) -> ReferenceRule:
    """:func:`rule_from_mapping` of a JSON text (a trial descriptor's reference_rule)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise AnalysisError(f"{where}: the reference rule is not JSON: {err}") from None
    if not isinstance(data, dict):
        raise AnalysisError(f"{where}: the reference rule must be a JSON object")
    return rule_from_mapping(data, where=where)


def rule_from_mapping(data: Mapping[str, object], *, where: str) -> ReferenceRule:
    """Parse :func:`rule_to_mapping`'s dict; an empty one is the paper's rule (a trial that
    states none). AnalysisError names ``where`` and the key."""
    if not data:
        return ReferenceRule()
    unknown = sorted(set(data) - set(_RULE_KEYS))
    missing = [k for k in _RULE_KEYS if k not in data]
    if unknown or missing:
        raise AnalysisError(f"{where}: the reference rule takes keys {', '.join(_RULE_KEYS)}"
                            + (f"; missing: {', '.join(missing)}" if missing else "")
                            + (f"; unknown: {', '.join(unknown)}" if unknown else ""))
    enabled, family, params = data["enabled"], data["family"], data["params"]
    named, strict = data["named"], data["strict_named"]
    if not isinstance(enabled, bool) or not isinstance(strict, bool):
        raise AnalysisError(f"{where}: reference enabled and strict_named must be true or false")
    if not isinstance(family, str) or not family:
        raise AnalysisError(f"{where}: reference family = {family!r} must be a family tag")
    if not isinstance(params, Mapping) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in params.values()):
        raise AnalysisError(f"{where}: reference params = {params!r} must map names to "
                            "finite numbers")
    if not isinstance(named, list) or not all(isinstance(n, str) and n for n in named):
        raise AnalysisError(f"{where}: reference named = {named!r} must be a list of trial ids")
    return ReferenceRule(family=family, params=tuple((str(k), float(v)) for k, v in
                                                     params.items()),
                         named=tuple(named), enabled=enabled, strict_named=strict)


@dataclass(frozen=True)
class ArmReference:
    """The chosen reference of one arm (trial_id None when no candidate has an RMS)."""

    arm: str
    trial_id: str | None
    rms_mps2: float | None
    candidate_ids: tuple[str, ...]
    """All trials matching the rule, in input order, with or without an RMS."""
    saturated: bool
    note: str


def select_reference(trials: Iterable[TrialLike], *, arm: str,
                     rule: ReferenceRule | None = None) -> ArmReference:
    """The worst-case (largest-RMS) reference candidate of `arm`; never raises for data."""
    rule = rule if rule is not None else ReferenceRule()
    if not rule.enabled:
        return ArmReference(arm=arm, trial_id=None, rms_mps2=None, candidate_ids=(),
                            saturated=False, note=NO_REFERENCE_NOTE)
    items = [tr for tr in trials if tr.arm == arm]
    candidates = [tr for tr in items if tr.trial_id in rule.named]
    named = bool(candidates) or (rule.strict_named and bool(rule.named))
    if not named:
        candidates = [tr for tr in items if rule.matches(tr)]
    ids = tuple(tr.trial_id for tr in candidates)
    usable = [tr for tr in candidates if has_rms(tr)]
    if not usable:
        why = ("no trial matches the reference rule" if not named and not candidates
               else f"the named reference {ids[0] if ids else ', '.join(rule.named)} has "
                    "no RMS (infeasible or failed)" if named
               else "no reference candidate has an RMS (all infeasible or failed)")
        return ArmReference(arm=arm, trial_id=None, rms_mps2=None, candidate_ids=ids,
                            saturated=False, note=why)
    best = usable[0]
    for tr in usable[1:]:
        assert tr.rms_mps2 is not None and best.rms_mps2 is not None
        if tr.rms_mps2 > best.rms_mps2:
            best = tr
    assert best.rms_mps2 is not None
    note = NAMED_REFERENCE_NOTE if named else ""
    if best.rms_mps2 == 0.0:
        note = "reference RMS is 0: reduction ratios are undefined"
    elif best.saturation_count > 0:
        note = "reference acceleration saturated: reductions are not comparable"
    return ArmReference(arm=arm, trial_id=best.trial_id, rms_mps2=float(best.rms_mps2),
                        candidate_ids=ids, saturated=best.saturation_count > 0, note=note)


def reduction_pct(*, rms_mps2: float, rms_ref_mps2: float) -> float:
    """(RMS_ref − RMS) / RMS_ref × 100 %."""
    if not (math.isfinite(rms_ref_mps2) and rms_ref_mps2 > 0.0):
        raise AnalysisError(f"rms_ref_mps2 = {rms_ref_mps2!r} must be finite and > 0")
    if not (math.isfinite(rms_mps2) and rms_mps2 >= 0.0):
        raise AnalysisError(f"rms_mps2 = {rms_mps2!r} must be finite and ≥ 0")
    reduction = (rms_ref_mps2 - rms_mps2) / rms_ref_mps2 * 100.0
    if not math.isfinite(reduction):  # a reference RMS so small the ratio overflows
        raise AnalysisError(f"the reduction of RMS {rms_mps2!r} against the reference's "
                            f"{rms_ref_mps2!r} m/s² is beyond a float's range")
    return reduction


@dataclass(frozen=True)
class TrialReduction:
    """One trial's figures relative to its arm's reference."""

    trial_id: str
    arm: str
    family: str
    rms_mps2: float | None
    reduction_pct: float | None
    saturated: bool
    comparable: bool
    """Rankable by RMS: an RMS exists, this trial did not saturate, and, where the arm has a
    reference, a reduction exists and the reference did not saturate either."""
    is_reference: bool
    note: str


@dataclass(frozen=True)
class ReductionReport:
    """References per arm (in order of first appearance) and one row per trial (input order)."""

    references: tuple[ArmReference, ...]
    rows: tuple[TrialReduction, ...]

    def reference(self, arm: str) -> ArmReference:
        for ref in self.references:
            if ref.arm == arm:
                return ref
        raise AnalysisError(
            f"no arm {arm!r} in this report; arms: {', '.join(r.arm for r in self.references)}")

    def best_by_family(self) -> dict[tuple[str, str], TrialReduction]:
        """Largest comparable reduction per (arm, family); ties: first in input order."""
        best: dict[tuple[str, str], TrialReduction] = {}
        for row in self.rows:
            if not row.comparable or row.reduction_pct is None:
                continue
            key = (row.arm, row.family)
            cur = best.get(key)
            if cur is None or (cur.reduction_pct is not None
                               and row.reduction_pct > cur.reduction_pct):
                best[key] = row
        return best


def reduction_table(trials: Iterable[TrialLike], *, rule: ReferenceRule | None = None,
                    arm_rules: Mapping[str, ReferenceRule] | None = None) -> ReductionReport:
    """References and reduction ratios for every arm present in `trials`; each arm by its
    own rule of ``arm_rules``, else by ``rule`` (default: the paper's)."""
    items = list(trials)
    arms: list[str] = []
    for tr in items:
        if tr.arm not in arms:
            arms.append(tr.arm)
    own = arm_rules or {}
    refs = {arm: select_reference(items, arm=arm, rule=own.get(arm, rule)) for arm in arms}
    rows: list[TrialReduction] = []
    for tr in items:
        ref = refs[tr.arm]
        saturated = tr.saturation_count > 0
        notes: list[str] = []
        red: float | None = None
        rms = float(tr.rms_mps2) if has_rms(tr) and tr.rms_mps2 is not None else None
        if rms is None:
            notes.append("no RMS (infeasible or failed)")
        elif ref.rms_mps2 is None or ref.rms_mps2 <= 0.0:
            notes.append(f"no reduction: {ref.note}")
        else:
            try:
                red = reduction_pct(rms_mps2=rms, rms_ref_mps2=ref.rms_mps2)
            except AnalysisError as err:  # the inputs are valid here: only an overflow
                notes.append(f"no reduction: {err}")
        if saturated:
            notes.append(f"acceleration saturated ({tr.saturation_count} samples): "
                         "RMS not comparable")
        if ref.saturated and red is not None:
            notes.append("reference saturated: reduction not comparable")
        floor = tr.family == REST_FAMILY
        if floor:
            notes.append(FLOOR_NOTE)
        rows.append(TrialReduction(
            trial_id=tr.trial_id, arm=tr.arm, family=tr.family, rms_mps2=rms,
            reduction_pct=red, saturated=saturated,
            comparable=(rms is not None and not saturated and not floor
                        and (ref.trial_id is None or (red is not None and not ref.saturated))),
            is_reference=ref.trial_id is not None and tr.trial_id == ref.trial_id,
            note="; ".join(notes)))
    return ReductionReport(references=tuple(refs[a] for a in arms), rows=tuple(rows))
