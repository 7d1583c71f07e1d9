"""The paper's tables: per arm and family, parameters against residual RMS and reduction.

Every table is built once as data (:class:`FamilyTable`, :class:`ArmOverview`) and written as
Markdown (for a lab notebook), CSV (for a spreadsheet; numbers printed with ``repr`` so they
parse back to the same floats) and HTML (in report.html) from that data.

Best and worst of a family are taken over its *comparable* trials (an RMS exists, the trial
did not saturate and, where the arm has a reference, a reduction exists and the reference did
not saturate; an arm without a reference is still ranked by RMS): best = smallest RMS, worst =
largest, ties to the first in sweep order. "Reduced by N times" is the worst RMS over the
best RMS of the same set.

(A little over 400 lines: each table's data and its three renderings stay together, so a
column added to a table is added to all three formats in one place.)
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass

from mbc_daq.core.analysis import NAMED_REFERENCE_NOTE, REST_FAMILY, WITHIN_NOISE_FACTOR
from mbc_daq.core.results import (
    STATUS_FAILED,
    STATUS_INFEASIBLE,
    ArmSummary,
    SweepSummary,
    TrialRecord,
)
from mbc_daq.report.metric_columns import (
    METRIC_CSV_COLUMNS,
    METRIC_HEADERS,
    metric_cells,
    metric_csv_cells,
)

PARAM_ORDER: dict[str, tuple[str, ...]] = {
    "M1": ("r_z", "zeta", "r_c"),
    "M2": ("r_n",),
    "M3": ("r_z", "zeta"),
    "TRAP": ("t_a_s", "t_c_s", "t_d_s"),
}
"""Parameter columns of each family, in the order of the paper's tables."""

PARAM_LABELS: dict[str, str] = {"r_z": "r_z", "zeta": "ζ", "r_c": "r_c", "r_n": "r_n",
                                "t_a_s": "t_a (s)", "t_c_s": "t_c (s)", "t_d_s": "t_d (s)"}

FAMILY_TITLES: dict[str, str] = {"M1": "Modification-1", "M2": "Modification-2",
                                 "M3": "Modification-3", "TRAP": "Trapezoid"}

RMS_HEADER = "residual RMS (m/s²)"
REDUCTION_HEADER = "reduction (%)"
MISSING = "—"

CSV_COLUMNS_HEAD = ("trial_id", "arm", "family")
CSV_COLUMNS_TAIL = ("status", "rms_mps2", "reduction_pct", "is_reference", "comparable",
                    "best", "worst", "saturation_count", "reason", "note")


def param_names(family: str, trials: Sequence[TrialRecord]) -> tuple[str, ...]:
    """The family's parameter columns: the paper's order, then any others alphabetically."""
    known = PARAM_ORDER.get(family, ())
    present = {k for t in trials for k in t.params}
    return tuple(k for k in known if k in present) + tuple(sorted(present - set(known)))


def format_param(value: float | None) -> str:
    """A parameter as the trial ids print it (≤ 10 significant digits, no trailing zeros)."""
    if value is None:
        return ""
    text = f"{value:.10g}"
    return "0" if text in ("0", "-0") else text


def format_rms(value: float | None) -> str:
    """RMS in m/s²: 4 decimals (scientific below 1 mm/s²); '—' when there is none."""
    if value is None or not math.isfinite(value):
        return MISSING
    return f"{value:.4f}" if abs(value) >= 1e-3 or value == 0.0 else f"{value:.3e}"


def format_pct(value: float | None) -> str:
    return MISSING if value is None or not math.isfinite(value) else f"{value:.1f}"


def format_ratio(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return MISSING
    return f"{value:.1f}" if value >= 10.0 else f"{value:.2f}"


@dataclass(frozen=True)
class Extremes:
    """Best and worst comparable trial of a set (None when none is comparable)."""

    best: TrialRecord | None
    worst: TrialRecord | None
    n_comparable: int

    @property
    def ratio(self) -> float | None:
        """Largest over smallest RMS: the residual vibration is "reduced by N times"."""
        if self.best is None or self.worst is None:
            return None
        lo, hi = self.best.rms_mps2, self.worst.rms_mps2
        if lo is None or hi is None or lo <= 0.0:
            return None
        return hi / lo


def extremes(trials: Sequence[TrialRecord]) -> Extremes:
    """Best (smallest RMS) and worst (largest) of the comparable trials; ties: first."""
    pool = [t for t in trials if t.comparable and t.has_rms]
    best: TrialRecord | None = None
    worst: TrialRecord | None = None
    for t in pool:
        assert t.rms_mps2 is not None
        if best is None or (best.rms_mps2 is not None and t.rms_mps2 < best.rms_mps2):
            best = t
        if worst is None or (worst.rms_mps2 is not None and t.rms_mps2 > worst.rms_mps2):
            worst = t
    return Extremes(best=best, worst=worst, n_comparable=len(pool))


@dataclass(frozen=True)
class FamilyTable:
    """One family of one arm: every trial in sweep order, and its best and worst."""

    arm: str
    family: str
    param_names: tuple[str, ...]
    rows: tuple[TrialRecord, ...]
    extremes: Extremes

    @property
    def title(self) -> str:
        return f"{self.arm} {FAMILY_TITLES.get(self.family, self.family)}"

    @property
    def stem(self) -> str:
        """File name stem of the table's files, e.g. 'L363-M1'."""
        return f"{self.arm}-{self.family}"

    @property
    def n_infeasible(self) -> int:
        return sum(t.status == STATUS_INFEASIBLE for t in self.rows)

    @property
    def n_failed(self) -> int:
        return sum(t.status == STATUS_FAILED for t in self.rows)


@dataclass(frozen=True)
class ArmOverview:
    """One arm: its facts, reference, family tables and the best/worst over all families."""

    arm: ArmSummary
    reference: TrialRecord | None
    families: tuple[FamilyTable, ...]
    overall: Extremes

    @property
    def overall_rows(self) -> tuple[TrialRecord, ...]:
        return tuple(t for f in self.families for t in f.rows)

    @property
    def stem(self) -> str:
        return f"{self.arm.arm}-overview"

    @property
    def floor(self) -> TrialRecord | None:
        """The arm's no-motion trial (the sensor floor), if the sweep ran one with an RMS."""
        return next((t for f in self.families if f.family == REST_FAMILY for t in f.rows
                     if t.has_rms), None)

    @property
    def reference_over_best(self) -> float | None:
        """Reference RMS over the best trial's RMS (how many times the best beats it)."""
        best = self.overall.best
        if self.reference is None or best is None or not best.has_rms:
            return None
        ref, low = self.reference.rms_mps2, best.rms_mps2
        if ref is None or low is None or low <= 0.0:
            return None
        return ref / low


def family_tables(data: SweepSummary, arm: str) -> tuple[FamilyTable, ...]:
    """The family tables of an arm, families in order of first appearance."""
    trials = data.arm_trials(arm)
    out = []
    for family in data.families(arm):
        rows = tuple(t for t in trials if t.family == family)
        out.append(FamilyTable(arm=arm, family=family, param_names=param_names(family, rows),
                               rows=rows, extremes=extremes(rows)))
    return tuple(out)


def arm_overview(data: SweepSummary, arm: str) -> ArmOverview:
    info = data.arm(arm)
    trials = data.arm_trials(arm)
    reference = next((t for t in trials if t.is_reference), None)
    return ArmOverview(arm=info, reference=reference, families=family_tables(data, arm),
                       overall=extremes(trials))


def overviews(data: SweepSummary) -> tuple[ArmOverview, ...]:
    return tuple(arm_overview(data, a.arm) for a in data.arms)


# -- one row's status -------------------------------------------------------------------------

def row_marks(trial: TrialRecord, table: FamilyTable) -> list[str]:
    """Short marks of a row: reference, best, worst."""
    marks = []
    if trial.is_reference:
        marks.append("reference")
    best, worst = table.extremes.best, table.extremes.worst
    if best is not None and best.trial_id == trial.trial_id:
        marks.append("best")
    if worst is not None and worst.trial_id == trial.trial_id:
        marks.append("worst")
    return marks


def row_note(trial: TrialRecord) -> str:
    """Why a row has no figure, or what limits it ('' for a plain comparable row)."""
    if trial.status == STATUS_INFEASIBLE:
        return f"infeasible: {trial.reason}"
    if trial.status == STATUS_FAILED:
        return f"failed: {trial.reason}"
    if not trial.comparable:
        return trial.note or "not comparable"
    return trial.note


# -- Markdown ---------------------------------------------------------------------------------

def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _md_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(_md_cell(c) for c in cells) + " |"


def _trial_text(t: TrialRecord | None) -> str:
    if t is None:
        return "none comparable"
    return (f"{t.trial_id} (RMS {format_rms(t.rms_mps2)} m/s², reduction "
            f"{format_pct(t.reduction_pct)} %)")


def extremes_text(ex: Extremes) -> str:
    """'best …; worst …; reduced by N times' in one sentence."""
    if ex.best is None:
        return "No comparable trial: no best or worst."
    ratio = ex.ratio
    tail = ("" if ratio is None else
            f" Max/min RMS = {format_ratio(ratio)}: reduced by {format_ratio(ratio)} times.")
    return f"Best: {_trial_text(ex.best)}. Worst: {_trial_text(ex.worst)}.{tail}"


def family_header(table: FamilyTable) -> list[str]:
    """Column headers of a family table (Markdown and HTML)."""
    return ["trial", *(PARAM_LABELS.get(p, p) for p in table.param_names), RMS_HEADER,
            REDUCTION_HEADER, *METRIC_HEADERS, "mark", "note"]


def table_markdown(table: FamilyTable) -> str:
    """The family's table in the paper's form, reference row in bold, then best/worst."""
    header = family_header(table)
    lines = [f"#### {table.title}", "", _md_row(header),
             "|" + "|".join(["---"] * (1 + len(table.param_names))
                            + ["---:"] * (2 + len(METRIC_HEADERS)) + ["---", "---"]) + "|"]
    for t in table.rows:
        marks = row_marks(t, table)
        trial = f"**{t.trial_id}**" if t.is_reference else t.trial_id
        cells = [trial, *(format_param(t.params.get(p)) for p in table.param_names),
                 format_rms(t.rms_mps2), format_pct(t.reduction_pct), *metric_cells(t),
                 ", ".join(f"**{m}**" if m == "reference" else m for m in marks), row_note(t)]
        lines.append(_md_row(cells))
    counts = (f"{len(table.rows)} trials, {table.extremes.n_comparable} comparable, "
              f"{table.n_infeasible} infeasible, {table.n_failed} failed.")
    lines += ["", counts + " " + extremes_text(table.extremes)]
    return "\n".join(lines) + "\n"


def _arm_heading(arm: ArmSummary) -> str:
    parts = []
    if arm.length_mm is not None:
        parts.append(f"L = {arm.length_mm} mm")
    if arm.theta_m_deg is not None:
        parts.append(f"θ_m = {arm.theta_m_deg:.4g}°")
    if arm.t_m_s is not None:
        parts.append(f"t_m = {arm.t_m_s:g} s")
    return f"{arm.arm} ({', '.join(parts)})" if parts else arm.arm


def reference_text(ov: ArmOverview) -> str:
    arm = ov.arm
    if ov.reference is None or arm.reference_trial_id is None:
        why = f" ({arm.reference_note})" if arm.reference_note else ""
        return f"Reference: none{why}; reductions are undefined, trials ranked by RMS."
    if arm.reference_note.startswith(NAMED_REFERENCE_NOTE):
        return (f"Reference ({arm.reference_note}): {arm.reference_trial_id}, "
                f"RMS {format_rms(arm.reference_rms_mps2)} m/s².")
    cands = arm.reference_candidates
    among = f"; the larger RMS of {', '.join(cands)}" if len(cands) > 1 else ""
    return (f"Reference (Modification-1, r_z = 1, ζ = 0.1{among}): {arm.reference_trial_id}, "
            f"RMS {format_rms(arm.reference_rms_mps2)} m/s².")


OVERVIEW_HEADER = ("family", "trials", "infeasible", "failed", "best trial",
                   "best RMS (m/s²)", "best reduction (%)", "worst trial", "worst RMS (m/s²)",
                   "max/min RMS")


def overview_rows(ov: ArmOverview) -> list[list[str]]:
    """The overview table's rows as text: one per family and one for the whole arm."""
    rows = []
    sets: list[tuple[str, int, int, int, Extremes]] = [
        (t.family, len(t.rows), t.n_infeasible, t.n_failed, t.extremes) for t in ov.families]
    sets.append(("all", sum(len(t.rows) for t in ov.families),
                 sum(t.n_infeasible for t in ov.families),
                 sum(t.n_failed for t in ov.families), ov.overall))
    for name, n, n_inf, n_fail, ex in sets:
        rows.append([name, str(n), str(n_inf), str(n_fail),
                     MISSING if ex.best is None else ex.best.trial_id,
                     format_rms(None if ex.best is None else ex.best.rms_mps2),
                     format_pct(None if ex.best is None else ex.best.reduction_pct),
                     MISSING if ex.worst is None else ex.worst.trial_id,
                     format_rms(None if ex.worst is None else ex.worst.rms_mps2),
                     format_ratio(ex.ratio)])
    return rows


def overview_sentence(ov: ArmOverview) -> str:
    ex = ov.overall
    if ex.best is None or ex.worst is None:
        return "No comparable trial in this arm."
    text = (f"Over all families the residual RMS ranges from {format_rms(ex.best.rms_mps2)} "
            f"m/s² ({ex.best.trial_id}) to {format_rms(ex.worst.rms_mps2)} m/s² "
            f"({ex.worst.trial_id})")
    if ex.ratio is not None:
        text += f": reduced by {format_ratio(ex.ratio)} times"
    text += "."
    ref_ratio = ov.reference_over_best
    if ref_ratio is not None:
        text += (f" The best trial's RMS is {format_ratio(ref_ratio)} times smaller than the "
                 "reference's.")
    return text + floor_text(ov)


def floor_text(ov: ArmOverview) -> str:
    """The sensor floor beside the ranking (SPEC §7), '' when the sweep ran no REST trial."""
    floor = ov.floor
    if floor is None or floor.rms_mps2 is None:
        return ""
    limit = WITHIN_NOISE_FACTOR * floor.rms_mps2
    below = [t for t in ov.overall_rows if t.family != REST_FAMILY and t.has_rms
             and t.rms_mps2 is not None and t.rms_mps2 < limit]
    return (f" Sensor floor (no-motion trial {floor.trial_id}): {format_rms(floor.rms_mps2)} "
            f"m/s²; {len(below)} trial(s) lie below {WITHIN_NOISE_FACTOR:g} × that "
            f"({format_rms(limit)} m/s²) and are within noise: their order is not something "
            "this rig can tell (noted in their rows).")


def overview_markdown(ov: ArmOverview) -> str:
    lines = [f"### {_arm_heading(ov.arm)}", "", reference_text(ov), "",
             _md_row(OVERVIEW_HEADER),
             "|" + "|".join(["---"] * 4 + ["---", "---:", "---:", "---", "---:", "---:"]) + "|"]
    lines += [_md_row(r) for r in overview_rows(ov)]
    lines += ["", overview_sentence(ov)]
    return "\n".join(lines) + "\n"


# -- CSV --------------------------------------------------------------------------------------

def _csv_number(value: float | None) -> str:
    return "" if value is None else repr(float(value))


def table_csv_columns(table: FamilyTable) -> tuple[str, ...]:
    return (*CSV_COLUMNS_HEAD, *table.param_names, *CSV_COLUMNS_TAIL, *METRIC_CSV_COLUMNS)


def table_csv(table: FamilyTable) -> str:
    """The family's table as CSV: one row per trial, numbers exact (repr), blank = none."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(table_csv_columns(table))
    for t in table.rows:
        marks = row_marks(t, table)
        writer.writerow([
            t.trial_id, t.arm, t.family, *(_csv_number(t.params.get(p)) for p in table.param_names),
            t.status, _csv_number(t.rms_mps2), _csv_number(t.reduction_pct),
            str(t.is_reference).lower(), str(t.comparable).lower(),
            str("best" in marks).lower(), str("worst" in marks).lower(), str(t.saturation_count),
            t.reason, t.note, *metric_csv_cells(t)])
    return buf.getvalue()


def overview_csv(ov: ArmOverview) -> str:
    """The overview as CSV (exact numbers, blank = none)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["arm", "family", "trials", "infeasible", "failed", "best_trial_id",
                     "best_rms_mps2", "best_reduction_pct", "worst_trial_id", "worst_rms_mps2",
                     "max_over_min_rms", "reference_trial_id", "reference_rms_mps2"])
    sets = [(t.family, len(t.rows), t.n_infeasible, t.n_failed, t.extremes)
            for t in ov.families]
    sets.append(("all", sum(len(t.rows) for t in ov.families),
                 sum(t.n_infeasible for t in ov.families),
                 sum(t.n_failed for t in ov.families), ov.overall))
    for name, n, n_inf, n_fail, ex in sets:
        writer.writerow([
            ov.arm.arm, name, n, n_inf, n_fail,
            "" if ex.best is None else ex.best.trial_id,
            _csv_number(None if ex.best is None else ex.best.rms_mps2),
            _csv_number(None if ex.best is None else ex.best.reduction_pct),
            "" if ex.worst is None else ex.worst.trial_id,
            _csv_number(None if ex.worst is None else ex.worst.rms_mps2),
            _csv_number(ex.ratio), ov.arm.reference_trial_id or "",
            _csv_number(ov.arm.reference_rms_mps2)])
    return buf.getvalue()


__all__ = [
    "FAMILY_TITLES",
    "PARAM_LABELS",
    "PARAM_ORDER",
    "ArmOverview",
    "Extremes",
    "FamilyTable",
    "arm_overview",
    "extremes",
    "extremes_text",
    "family_tables",
    "format_param",
    "format_pct",
    "format_ratio",
    "format_rms",
    "overview_csv",
    "overview_markdown",
    "overview_rows",
    "overview_sentence",
    "overviews",
    "reference_text",
    "row_marks",
    "row_note",
    "table_csv",
    "table_markdown",
]
