"""What a report is made of: a sweep's trials and per-arm facts, from summary.json or from bags.

The report code reads plain data, never the profile package's types (mbc_daq must not import
mbc_profiles): :func:`report_data_from_summary` takes the mapping of a ``summary.json``
(schema_version 1, docs/RESULTS.md), :func:`report_data_from_bags` builds the same view from
an offline analysis of a sweep's bags (:func:`mbc_daq.offline.analyze_sweep`).

From bags, every *measured* figure comes from the bags: residual RMS, saturation (the rail
count of the recording), the reference and the reductions (recomputed with
:func:`mbc_daq.core.analysis.reduction_table`). Facts a bag does not record are taken from the
sweep's ``summary.json`` when there is one: the rows of trials that have no bag (infeasible
or failed trials are never run, so they leave no recording), the per-arm design and plant
f1, the software versions of the run. Without a summary.json these are "not recorded".
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mbc_daq.core.analysis import ArmReference, TrialMeasurement, reduction_table
from mbc_daq.core.residual_metrics import ResidualMetrics
from mbc_plant.core.rig import ARMS

if TYPE_CHECKING:  # the bag side imports rclpy; summary-only reports never need it
    from mbc_daq.offline import BagAnalysis, SweepAnalysis

SUMMARY_SCHEMA_VERSION = 1
"""The summary.json schema this code reads."""

SOURCE_SUMMARY = "summary.json"
SOURCE_BAGS = "bags"

STATUS_OK = "ok"
STATUS_INFEASIBLE = "infeasible"
STATUS_FAILED = "failed"


class ReportDataError(ValueError):
    """The data given to the report lacks a field or has one that does not parse."""


@dataclass(frozen=True)
class ReportTrial:
    """One trial as the report shows it (SI units; None where a figure does not exist)."""

    trial_id: str
    arm: str
    family: str
    params: Mapping[str, float]
    status: str
    """'ok', 'infeasible' or 'failed'."""
    reason: str
    """Why the trial is infeasible or failed ('' when it ran)."""
    rms_mps2: float | None
    reduction_pct: float | None
    comparable: bool
    is_reference: bool
    note: str
    """The analysis's note (no RMS, saturation, reference saturated...)."""
    saturation_count: int = 0
    peak_command_v: float | None = None
    bag: str | None = None
    """Path of the trial's bag as recorded (relative to the sweep directory, or absolute)."""
    metrics: ResidualMetrics | None = None
    """Peak, settling time, spectrum peak and damping of the residual (None: not computed,
    e.g. a row of a summary written before summary.json had them)."""

    @property
    def has_rms(self) -> bool:
        r = self.rms_mps2
        return r is not None and math.isfinite(r) and r >= 0.0


@dataclass(frozen=True)
class ReportArm:
    """Per-arm facts every report states (None: not recorded where the data came from)."""

    arm: str
    length_mm: int | None
    theta_m_deg: float | None
    t_m_s: float | None
    design_f1_hz: float | None
    plant_f1_hz: float | None
    plant_f1_uncalibrated_hz: float | None
    plant_f1_calibrated_hz: float | None
    stiffness_scale: float | None
    reference_trial_id: str | None
    reference_rms_mps2: float | None
    reference_candidates: tuple[str, ...] = ()
    reference_note: str = ""


@dataclass(frozen=True)
class ReportData:
    """Everything a report shows, independent of where it came from."""

    sweep_id: str
    engine: str
    source: str
    """SOURCE_SUMMARY or SOURCE_BAGS."""
    software: Mapping[str, str]
    settings: Mapping[str, Any]
    arms: tuple[ReportArm, ...]
    trials: tuple[ReportTrial, ...]
    complete: bool = True
    missing_trials: tuple[str, ...] = ()
    extra: Mapping[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    """Provenance remarks shown under the settings (e.g. what came from summary.json)."""

    def arm(self, key: str) -> ReportArm:
        for arm in self.arms:
            if arm.arm == key:
                return arm
        raise ReportDataError(f"no arm {key!r} in sweep {self.sweep_id}; arms: "
                              f"{', '.join(a.arm for a in self.arms) or 'none'}")

    def arm_trials(self, key: str) -> tuple[ReportTrial, ...]:
        return tuple(t for t in self.trials if t.arm == key)

    def families(self, key: str) -> tuple[str, ...]:
        """The families of an arm in order of first appearance."""
        seen: list[str] = []
        for t in self.arm_trials(key):
            if t.family not in seen:
                seen.append(t.family)
        return tuple(seen)

    def trial(self, trial_id: str) -> ReportTrial:
        for t in self.trials:
            if t.trial_id == trial_id:
                return t
        raise ReportDataError(f"no trial {trial_id!r} in sweep {self.sweep_id}")


# -- parsing helpers --------------------------------------------------------------------------

def _get(data: Mapping[str, Any], key: str, *, where: str) -> Any:
    if key not in data:
        raise ReportDataError(f"{where}: missing field {key!r}")
    return data[key]


def _opt_float(value: Any, *, key: str, where: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ReportDataError(f"{where}: {key} = {value!r} is not a number")
    return float(value)


def _opt_int(value: Any, *, key: str, where: str) -> int | None:
    number = _opt_float(value, key=key, where=where)
    if number is None:
        return None
    if not (math.isfinite(number) and number == int(number)):
        raise ReportDataError(f"{where}: {key} = {value!r} is not an integer")
    return int(number)


def _params(value: Any, *, where: str) -> dict[str, float]:
    if not isinstance(value, Mapping):
        raise ReportDataError(f"{where}: params must be an object of numbers, got {value!r}")
    out: dict[str, float] = {}
    for k, v in value.items():
        number = _opt_float(v, key=f"params.{k}", where=where)
        if number is None:
            raise ReportDataError(f"{where}: params.{k} is null")
        out[str(k)] = number
    return out


_METRIC_INTS = {"n_decrement_peaks"}
_METRIC_REQUIRED = {"peak_mps2", "settling_threshold_mps2", "n_decrement_peaks"}


def metrics_from_mapping(value: Any, *, where: str) -> ResidualMetrics | None:
    """summary.json ``residual_metrics`` of a trial (null → None)."""
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise ReportDataError(f"{where}: residual_metrics must be an object, got {value!r}")
    names = {f.name for f in fields(ResidualMetrics)}
    unknown = sorted(set(value) - names)
    if unknown:
        raise ReportDataError(f"{where}: residual_metrics has unknown fields {unknown}")
    out: dict[str, Any] = {}
    for name in names:
        key = f"residual_metrics.{name}"
        parse = _opt_int if name in _METRIC_INTS else _opt_float
        out[name] = parse(value.get(name), key=key, where=where)
        if out[name] is None and name in _METRIC_REQUIRED:
            raise ReportDataError(f"{where}: {key} is missing or null")
    return ResidualMetrics(**out)


def trial_from_mapping(data: Mapping[str, Any], *, where: str = "trial") -> ReportTrial:
    """One entry of summary.json ``trials``."""
    trial_id = str(_get(data, "trial_id", where=where))
    where = f"{where} {trial_id}"
    status = str(_get(data, "status", where=where))
    if status not in (STATUS_OK, STATUS_INFEASIBLE, STATUS_FAILED):
        raise ReportDataError(f"{where}: status {status!r} is not one of ok, infeasible, failed")
    return ReportTrial(
        trial_id=trial_id, arm=str(_get(data, "arm", where=where)),
        family=str(_get(data, "family", where=where)),
        params=_params(_get(data, "params", where=where), where=where),
        status=status, reason=str(data.get("reason") or ""),
        rms_mps2=_opt_float(data.get("rms_mps2"), key="rms_mps2", where=where),
        reduction_pct=_opt_float(data.get("reduction_pct"), key="reduction_pct", where=where),
        comparable=bool(data.get("comparable", False)),
        is_reference=bool(data.get("is_reference", False)),
        note=str(data.get("note") or ""),
        saturation_count=_opt_int(data.get("saturation_count", 0), key="saturation_count",
                                  where=where) or 0,
        peak_command_v=_opt_float(data.get("peak_command_v"), key="peak_command_v",
                                  where=where),
        bag=None if data.get("bag") in (None, "") else str(data["bag"]),
        metrics=metrics_from_mapping(data.get("residual_metrics"), where=where))


def arm_from_mapping(data: Mapping[str, Any], *, where: str = "arm") -> ReportArm:
    """One entry of summary.json ``arms``."""
    key = str(_get(data, "arm", where=where))
    where = f"{where} {key}"

    def f(name: str) -> float | None:
        return _opt_float(data.get(name), key=name, where=where)

    return ReportArm(
        arm=key, length_mm=_opt_int(data.get("length_mm"), key="length_mm", where=where),
        theta_m_deg=f("theta_m_deg"), t_m_s=f("t_m_s"), design_f1_hz=f("design_f1_hz"),
        plant_f1_hz=f("plant_f1_hz"), plant_f1_uncalibrated_hz=f("plant_f1_uncalibrated_hz"),
        plant_f1_calibrated_hz=f("plant_f1_calibrated_hz"),
        stiffness_scale=f("stiffness_scale"),
        reference_trial_id=(None if data.get("reference_trial_id") is None
                            else str(data["reference_trial_id"])),
        reference_rms_mps2=f("reference_rms_mps2"),
        reference_candidates=tuple(str(c) for c in data.get("reference_candidates") or ()),
        reference_note=str(data.get("reference_note") or ""))


def report_data_from_summary(data: Mapping[str, Any]) -> ReportData:
    """The report's view of a summary.json (schema_version 1)."""
    version = data.get("schema_version")
    if version != SUMMARY_SCHEMA_VERSION:
        raise ReportDataError(f"summary schema_version {version!r} is not "
                              f"{SUMMARY_SCHEMA_VERSION}: this report reads version "
                              f"{SUMMARY_SCHEMA_VERSION} only")
    trials = tuple(trial_from_mapping(t, where=f"trials[{i}]")
                   for i, t in enumerate(_get(data, "trials", where="summary")))
    arms = tuple(arm_from_mapping(a, where=f"arms[{i}]")
                 for i, a in enumerate(_get(data, "arms", where="summary")))
    seen: set[str] = set()
    for t in trials:
        if t.trial_id in seen:
            raise ReportDataError(f"summary: trial {t.trial_id} appears twice")
        seen.add(t.trial_id)
    return ReportData(
        sweep_id=str(_get(data, "sweep_id", where="summary")),
        engine=str(data.get("engine", "")), source=SOURCE_SUMMARY,
        software={str(k): str(v) for k, v in (data.get("software") or {}).items()},
        settings=dict(data.get("settings") or {}), arms=arms, trials=trials,
        complete=bool(data.get("complete", True)),
        missing_trials=tuple(str(m) for m in data.get("missing_trials") or ()),
        extra=dict(data.get("extra") or {}))


# -- from bags --------------------------------------------------------------------------------

def relative_bag_path(bag: str | os.PathLike[str], *, sweep_dir: str | os.PathLike[str]) -> str:
    """A bag's path relative to the sweep directory (POSIX separators), as summary.json has it.

    Paths outside the sweep directory stay absolute.
    """
    bag_path = Path(bag).resolve()
    base = Path(sweep_dir).resolve()
    try:
        return bag_path.relative_to(base).as_posix()
    except ValueError:
        return bag_path.as_posix()


def _bag_trial(a: BagAnalysis) -> TrialMeasurement:
    d = a.descriptor
    assert d is not None
    return TrialMeasurement(trial_id=d.trial_id, arm=d.arm, family=d.family,
                            params=dict(d.params), rms_mps2=a.rms_mps2,
                            saturation_count=a.rail_count)


def _ordered_ids(analyses: Sequence[BagAnalysis], summary: ReportData | None) -> list[str]:
    bag_ids = [a.trial_id for a in analyses]
    if summary is None:
        return bag_ids
    order = [t.trial_id for t in summary.trials]
    known = set(order)
    return order + [i for i in bag_ids if i not in known]


def report_data_from_bags(analysis: SweepAnalysis, *, sweep_dir: str | os.PathLike[str],
                          summary: Mapping[str, Any] | ReportData | None = None
                          ) -> ReportData:
    """The report's view of a sweep recomputed from its bags (see the module doc).

    ``analysis`` is :func:`mbc_daq.offline.analyze_sweep` of the sweep; bags without a trial
    descriptor belong to no arm and are left out (the analysis lists them). ``summary``
    (summary.json, optional) supplies the rows of trials without a bag and the facts bags do
    not record; its measured figures are never used for a trial that has a bag.
    """
    prior = (summary if isinstance(summary, ReportData) or summary is None
             else report_data_from_summary(summary))
    described = list(analysis.described)
    by_id = {a.trial_id: a for a in described}
    prior_by_id = {} if prior is None else {t.trial_id: t for t in prior.trials}
    ids = _ordered_ids(described, prior)

    rows: list[TrialMeasurement] = []
    unrun: dict[str, ReportTrial] = {}
    for trial_id in ids:
        if trial_id in by_id:
            rows.append(_bag_trial(by_id[trial_id]))
            continue
        old = prior_by_id[trial_id]
        if old.status == STATUS_OK:
            # Ran in the sweep, but its bag is missing or could not be analysed: no figure.
            reason = next((p.reason for p in analysis.problems
                           if Path(p.bag).name == Path(old.bag or trial_id).name),
                          "no bag of this trial was found")
            old = ReportTrial(trial_id=old.trial_id, arm=old.arm, family=old.family,
                              params=old.params, status=STATUS_FAILED,
                              reason=f"bag not analysed: {reason}", rms_mps2=None,
                              reduction_pct=None, comparable=False, is_reference=False,
                              note="", bag=old.bag)
        unrun[trial_id] = old
        rows.append(TrialMeasurement(trial_id=old.trial_id, arm=old.arm, family=old.family,
                                     params=dict(old.params), rms_mps2=None))
    table = reduction_table(rows)
    reductions = {r.trial_id: r for r in table.rows}
    trials: list[ReportTrial] = []
    for trial_id in ids:
        red = reductions[trial_id]
        if trial_id in unrun:
            old = unrun[trial_id]
            trials.append(ReportTrial(
                trial_id=old.trial_id, arm=old.arm, family=old.family, params=old.params,
                status=old.status, reason=old.reason, rms_mps2=None, reduction_pct=None,
                comparable=False, is_reference=False, note=red.note, saturation_count=0,
                peak_command_v=old.peak_command_v, bag=old.bag))
            continue
        a = by_id[trial_id]
        d = a.descriptor
        assert d is not None
        old_row = prior_by_id.get(trial_id)
        trials.append(ReportTrial(
            trial_id=trial_id, arm=d.arm, family=d.family, params=dict(d.params),
            status=STATUS_OK, reason="", rms_mps2=a.rms_mps2, reduction_pct=red.reduction_pct,
            comparable=red.comparable, is_reference=red.is_reference, note=red.note,
            saturation_count=a.rail_count,
            peak_command_v=None if old_row is None else old_row.peak_command_v,
            bag=relative_bag_path(a.bag, sweep_dir=sweep_dir), metrics=a.residual.metrics))

    arms = _arms_from_bags(described, table.references, prior)
    notes = [f"Recomputed from {len(described)} bags under {Path(sweep_dir)}: residual RMS, "
             "saturation (rail count of each recording), references and reductions."]
    if prior is not None:
        notes.append(f"From the sweep's summary.json: {len(unrun)} trials without a bag "
                     "(infeasible or failed), per-arm design and plant f1, software versions "
                     "of the run.")
    else:
        notes.append("No summary.json: trials without a bag, the design and plant f1 and the "
                     "run's software versions are not recorded in the bags.")
    if analysis.undescribed:
        notes.append(f"{len(analysis.undescribed)} bags have no trial descriptor and belong "
                     "to no arm: " + ", ".join(Path(a.bag).name for a in analysis.undescribed))
    if analysis.problems:
        notes.append(f"{len(analysis.problems)} bags could not be analysed: "
                     + "; ".join(p.reason for p in analysis.problems))
    settings = dict(prior.settings) if prior is not None else {}
    settings.update(_settings_from_bags(described))
    sweep_id = prior.sweep_id if prior is not None else _sweep_id_from_bags(described, sweep_dir)
    return ReportData(
        sweep_id=sweep_id, engine=(prior.engine if prior is not None else "unknown"),
        source=SOURCE_BAGS, software=dict(prior.software) if prior is not None else {},
        settings=settings, arms=arms, trials=tuple(trials),
        complete=not analysis.problems and (prior is None or prior.complete),
        missing_trials=() if prior is None else prior.missing_trials,
        extra={} if prior is None else dict(prior.extra), notes=tuple(notes))


def _distinct(values: Iterable[Any]) -> Any:
    """The single value of a collection, or the sorted list of its distinct values."""
    unique = sorted(set(values))
    return unique[0] if len(unique) == 1 else unique


def _settings_from_bags(analyses: Sequence[BagAnalysis]) -> dict[str, Any]:
    if not analyses:
        return {}
    return {
        "t_r_s": _distinct(a.t_r_s for a in analyses),
        "daq_rate_hz": _distinct(a.sample_rate_hz for a in analyses),
        "filter_cutoff_hz": _distinct(a.cutoff_hz for a in analyses),
        "filter_order": _distinct(a.filter_order for a in analyses),
        "acceleration_topic": _distinct(a.topic for a in analyses),
        "acceleration_axis": _distinct(a.axis for a in analyses),
    }


def _sweep_id_from_bags(analyses: Sequence[BagAnalysis], sweep_dir: str | os.PathLike[str]
                        ) -> str:
    ids = {a.descriptor.extra.get("sweep_id") for a in analyses if a.descriptor is not None}
    ids.discard(None)
    if len(ids) == 1:
        return str(ids.pop())
    return Path(sweep_dir).resolve().name


def _extra_float(extra: Mapping[str, str], key: str) -> float | None:
    """A number the graph's trial descriptor carries beyond what the analysis needs."""
    try:
        value = float(extra[key])
    except (KeyError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _arms_from_bags(analyses: Sequence[BagAnalysis], references: Sequence[ArmReference],
                    prior: ReportData | None) -> tuple[ReportArm, ...]:
    prior_arms = {} if prior is None else {a.arm: a for a in prior.arms}
    t_m = {a.descriptor.arm: a.t_m_s for a in analyses if a.descriptor is not None}
    extras: dict[str, Mapping[str, str]] = {}
    for a in analyses:
        if a.descriptor is not None:
            extras.setdefault(a.descriptor.arm, a.descriptor.extra)
    out: list[ReportArm] = []
    for ref in references:
        old = prior_arms.get(ref.arm)
        case = ARMS.get(ref.arm)
        length = (old.length_mm if old is not None
                  else case.length_mm if case is not None else None)
        extra = extras.get(ref.arm, {})
        theta_rad = _extra_float(extra, "theta_m_rad")
        out.append(ReportArm(
            arm=ref.arm, length_mm=length,
            theta_m_deg=(old.theta_m_deg if old is not None
                         else None if theta_rad is None else math.degrees(theta_rad)),
            t_m_s=t_m.get(ref.arm, None if old is None else old.t_m_s),
            design_f1_hz=(old.design_f1_hz if old is not None
                          else _extra_float(extra, "design_f1_hz")),
            plant_f1_hz=None if old is None else old.plant_f1_hz,
            plant_f1_uncalibrated_hz=None if old is None else old.plant_f1_uncalibrated_hz,
            plant_f1_calibrated_hz=None if old is None else old.plant_f1_calibrated_hz,
            stiffness_scale=None if old is None else old.stiffness_scale,
            reference_trial_id=ref.trial_id, reference_rms_mps2=ref.rms_mps2,
            reference_candidates=tuple(ref.candidate_ids), reference_note=ref.note))
    return tuple(out)


__all__ = [
    "SOURCE_BAGS",
    "SOURCE_SUMMARY",
    "STATUS_FAILED",
    "STATUS_INFEASIBLE",
    "STATUS_OK",
    "SUMMARY_SCHEMA_VERSION",
    "ReportArm",
    "ReportData",
    "ReportDataError",
    "ReportTrial",
    "arm_from_mapping",
    "metrics_from_mapping",
    "relative_bag_path",
    "report_data_from_bags",
    "report_data_from_summary",
    "trial_from_mapping",
]
