"""The report's tables from a hand-made summary: marks, reasons, best/worst, ratios, CSV.

The summary is built the way the sweeps build summary.json (reduction_table fills the
reference, reductions and notes); every expected number below is computed by hand from the
RMS values chosen here.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mbc_daq.core.analysis import TrialMeasurement, reduction_table
from mbc_daq.core.results import ResultsSchemaError, SweepSummary, TrialRecord
from mbc_daq.report.tables import (
    arm_overview,
    extremes,
    family_tables,
    format_rms,
    overview_csv,
    overview_markdown,
    table_csv,
    table_markdown,
)

INFEASIBLE_REASON = "t_a = -0.01 s ≤ 0: t_d | t_c too long; lower r_z"
FAILED_REASON = "RuntimeError: plant diverged"

# (trial_id, family, params, status, rms, saturation_count)
HAND_TRIALS: list[tuple[str, str, dict[str, float], str, float | None, int]] = [
    ("L363-M1-rz1-z0.1-rc0", "M1", {"r_z": 1.0, "zeta": 0.1, "r_c": 0.0}, "ok", 4.0, 0),
    ("L363-M1-rz1-z0.1-rc2", "M1", {"r_z": 1.0, "zeta": 0.1, "r_c": 2.0}, "ok", 5.0, 0),
    ("L363-M1-rz2-z0.1-rc0", "M1", {"r_z": 2.0, "zeta": 0.1, "r_c": 0.0}, "ok", 1.0, 0),
    ("L363-M1-rz2-z0.2-rc0", "M1", {"r_z": 2.0, "zeta": 0.2, "r_c": 0.0}, "infeasible", None,
     0),
    ("L363-M2-rn0", "M2", {"r_n": 0.0}, "ok", 2.0, 0),
    ("L363-M2-rn0.5", "M2", {"r_n": 0.5}, "ok", 0.5, 0),
    ("L363-M2-rn1", "M2", {"r_n": 1.0}, "failed", None, 0),
    ("L363-M3-rz1-z0.1", "M3", {"r_z": 1.0, "zeta": 0.1}, "ok", 6.0, 0),
    ("L363-M3-rz2-z0.1", "M3", {"r_z": 2.0, "zeta": 0.1}, "ok", 0.2, 3),
    ("L500-M2-rn0", "M2", {"r_n": 0.0}, "ok", 0.75, 0),
    ("L500-M2-rn0.5", "M2", {"r_n": 0.5}, "ok", 0.25, 0),
]


OLD_ROW = "L363-M2-rn0"
"""An ok row written before summary.json had residual metrics (no such key)."""


def hand_metrics(rms: float) -> dict[str, float | int | None]:
    """Residual metrics of a hand-made ok row: peak 3 × RMS, settles at RMS s, 6.85 Hz."""
    return {"peak_mps2": 3.0 * rms, "settling_time_s": None if rms >= 5.0 else rms,
            "settling_threshold_mps2": 0.2, "peak_frequency_hz": 6.85,
            "damping_ratio": 0.012 if rms >= 0.5 else None,
            "n_decrement_peaks": 12 if rms >= 0.5 else 1}


def hand_summary(*, bags: Mapping[str, str] | None = None) -> dict[str, Any]:
    """A summary.json (schema 1) of HAND_TRIALS, references and reductions as summarise does."""
    measurements = [TrialMeasurement(trial_id=i, arm=i.split("-")[0], family=f, params=p,
                                     rms_mps2=r, saturation_count=s)
                    for i, f, p, _, r, s in HAND_TRIALS]
    report = reduction_table(measurements)
    rows = {r.trial_id: r for r in report.rows}
    trials = []
    for trial_id, family, params, status, rms, sat in HAND_TRIALS:
        red = rows[trial_id]
        trials.append({
            "trial_id": trial_id, "arm": trial_id.split("-")[0],
            "length_mm": int(trial_id[1:4]), "family": family, "params": params,
            "status": status, "feasible": status != "infeasible",
            "reason": {"infeasible": INFEASIBLE_REASON, "failed": FAILED_REASON}.get(status,
                                                                                      ""),
            "t_a_s": None, "t_c_s": None, "t_d_s": None, "omega_max_radps": None,
            "peak_command_v": 1.5 if rms is not None else None, "rms_mps2": rms,
            "saturation_count": sat, "torque_saturated_ticks": 0,
            "peak_motor_torque_nm": None, "peak_gearbox_torque_nm": None, "n_samples": 0,
            "bag": None if bags is None else bags.get(trial_id),
            "reduction_pct": red.reduction_pct, "comparable": red.comparable,
            "is_reference": red.is_reference, "note": red.note})
        if rms is not None and trial_id != OLD_ROW:
            trials[-1]["residual_metrics"] = hand_metrics(rms)
        elif rms is None:
            trials[-1]["residual_metrics"] = None
    arms = []
    for arm, length, theta, t_m, f1 in (("L363", 363, 60.0, 1.0, 6.839),
                                        ("L500", 500, 75.0, 1.5, 4.173)):
        ref = report.reference(arm)
        arms.append({"arm": arm, "length_mm": length, "theta_m_deg": theta, "t_m_s": t_m,
                     "design_f1_hz": f1, "plant_f1_hz": f1 * 1.002,
                     "plant_f1_uncalibrated_hz": f1 * 1.05, "plant_f1_calibrated_hz": f1 * 1.002,
                     "stiffness_scale": 0.95, "reference_trial_id": ref.trial_id,
                     "reference_rms_mps2": ref.rms_mps2,
                     "reference_candidates": list(ref.candidate_ids)})
    return {"sweep_id": "hand-made", "engine": "batch",
            "software": {"mbc_daq": "0.1.0", "numpy": "2.4.6"},
            "settings": {"t_r_s": 3.0, "control_rate_hz": 1000.0, "daq_rate_hz": 617.0,
                         "noise_seed": 7, "filter_cutoff_hz": 30.0, "filter_order": 2,
                         "calibrate_plant": True, "plant_f1_hz": {}, "n_elements": 24,
                         "joint_stiffness_nm_per_rad": 16000.0},
            "arms": arms, "trials": trials, "complete": True, "missing_trials": [],
            "schema_version": 1, "extra": {"wall_time_s": 1.0}}


@pytest.fixture(scope="module")
def data() -> Any:
    return SweepSummary.from_mapping(hand_summary())


def test_reference_is_the_worst_case_candidate_and_reductions_are_hand_values(data: Any
                                                                                ) -> None:
    # Candidates rc0 (4.0) and rc2 (5.0): the larger RMS is the reference (SPEC §3).
    ov = arm_overview(data, "L363")
    assert ov.reference is not None and ov.reference.trial_id == "L363-M1-rz1-z0.1-rc2"
    by_id = {t.trial_id: t for t in data.trials}
    assert by_id["L363-M1-rz1-z0.1-rc0"].reduction_pct == pytest.approx(20.0)
    assert by_id["L363-M1-rz2-z0.1-rc0"].reduction_pct == pytest.approx(80.0)
    assert by_id["L363-M2-rn0.5"].reduction_pct == pytest.approx(90.0)
    assert by_id["L363-M3-rz1-z0.1"].reduction_pct == pytest.approx(-20.0)


def test_markdown_table_marks_reference_and_shows_infeasible_reason(data: Any) -> None:
    m1 = family_tables(data, "L363")[0]
    text = table_markdown(m1)
    lines = {line.split("|")[1].strip(): line for line in text.splitlines()
             if line.startswith("| ") and "L363-" in line}
    ref_line = lines["**L363-M1-rz1-z0.1-rc2**"]
    assert "**reference**" in ref_line and "worst" in ref_line
    assert "| 5.0000 | 0.0 |" in ref_line
    infeasible = lines["L363-M1-rz2-z0.2-rc0"]
    # The reason is shown whole, its pipe escaped so the table keeps its columns.
    assert "infeasible: t_a = -0.01 s ≤ 0: t_d \\| t_c too long; lower r_z" in infeasible
    assert "| — | — |" in infeasible
    assert infeasible.count(" | ") == lines["L363-M1-rz2-z0.1-rc0"].count(" | ")
    best = lines["L363-M1-rz2-z0.1-rc0"]
    assert "| 2 | 0.1 | 0 | 1.0000 | 80.0 | 3 | 1.000 | 6.85 | 0.0120 | best |" in best
    assert "| 5.0000 | 0.0 | 15 | > t_r | 6.85 | 0.0120 |" in ref_line  # never settled
    assert ("Best: L363-M1-rz2-z0.1-rc0 (RMS 1.0000 m/s², reduction 80.0 %). Worst: "
            "L363-M1-rz1-z0.1-rc2 (RMS 5.0000 m/s², reduction 0.0 %). Max/min RMS = 5.00: "
            "reduced by 5.00 times.") in text
    assert "4 trials, 3 comparable, 1 infeasible, 0 failed." in text


def test_best_worst_and_ratios_per_family_and_arm(data: Any) -> None:
    tables = {t.family: t for t in family_tables(data, "L363")}
    assert [t.trial_id for t in tables["M2"].rows] == ["L363-M2-rn0", "L363-M2-rn0.5",
                                                       "L363-M2-rn1"]
    m2 = tables["M2"].extremes
    assert (m2.best and m2.best.trial_id, m2.worst and m2.worst.trial_id) == (
        "L363-M2-rn0.5", "L363-M2-rn0")
    assert m2.ratio == pytest.approx(4.0)
    # M3: the saturated trial (RMS 0.2) is not comparable, so it is not the best.
    m3 = tables["M3"].extremes
    assert m3.best is not None and m3.best.trial_id == "L363-M3-rz1-z0.1"
    assert m3.worst is m3.best and m3.ratio == pytest.approx(1.0)
    assert "saturated" in table_markdown(tables["M3"])
    ov = arm_overview(data, "L363")
    assert ov.overall.best is not None and ov.overall.best.trial_id == "L363-M2-rn0.5"
    assert ov.overall.worst is not None and ov.overall.worst.trial_id == "L363-M3-rz1-z0.1"
    assert ov.overall.ratio == pytest.approx(12.0)
    assert ov.reference_over_best == pytest.approx(10.0)
    text = overview_markdown(ov)
    assert "reduced by 12.0 times" in text
    assert "The best trial's RMS is 10.0 times smaller than the reference's." in text
    assert "| M1 | 4 | 1 | 0 | L363-M1-rz2-z0.1-rc0 | 1.0000 | 80.0 |" in text
    assert "| M2 | 3 | 0 | 1 | L363-M2-rn0.5 | 0.5000 | 90.0 |" in text


def test_arm_without_reference_says_so_and_ranks_by_rms(data: Any) -> None:
    ov = arm_overview(data, "L500")
    assert ov.reference is None
    assert all(t.reduction_pct is None for t in data.arm_trials("L500"))
    text = overview_markdown(ov)
    assert "Reference: none" in text and "reductions are undefined" in text
    # still ranked by RMS (issue 11 item 6): best 0.25 m/s², worst 0.75 m/s²
    assert ov.overall.best is not None and ov.overall.best.trial_id == "L500-M2-rn0.5"
    assert ov.overall.worst is not None and ov.overall.worst.trial_id == "L500-M2-rn0"
    assert ov.overall.ratio == pytest.approx(3.0)


def _parse_csv(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def test_csv_parses_back_to_the_same_numbers(data: Any) -> None:
    summary = hand_summary()
    source = {t["trial_id"]: t for t in summary["trials"]}
    seen = 0
    for arm in ("L363", "L500"):
        for table in family_tables(data, arm):
            rows = _parse_csv(table_csv(table))
            assert [r["trial_id"] for r in rows] == [t.trial_id for t in table.rows]
            for row in rows:
                want = source[row["trial_id"]]
                for key in ("rms_mps2", "reduction_pct"):
                    got = None if row[key] == "" else float(row[key])
                    assert got == want[key]  # exact: repr round-trips
                for name, value in want["params"].items():
                    assert float(row[name]) == value
                assert row["status"] == want["status"]
                assert row["reason"] == want["reason"]
                assert row["is_reference"] == str(want["is_reference"]).lower()
                metrics = want.get("residual_metrics") or {}
                for column, key in (("residual_peak_mps2", "peak_mps2"),
                                    ("settling_time_s", "settling_time_s"),
                                    ("residual_peak_hz", "peak_frequency_hz"),
                                    ("damping_ratio", "damping_ratio")):
                    got = None if row[column] == "" else float(row[column])
                    assert got == metrics.get(key)
                seen += 1
    assert seen == len(HAND_TRIALS)
    overview = _parse_csv(overview_csv(arm_overview(data, "L363")))
    assert [r["family"] for r in overview] == ["M1", "M2", "M3", "all"]
    assert float(overview[-1]["max_over_min_rms"]) == 6.0 / 0.5
    assert float(overview[0]["reference_rms_mps2"]) == 5.0


def test_a_row_without_residual_metrics_still_reads_and_shows_dashes(data: Any) -> None:
    # summary.json rows written before residual_metrics existed (OLD_ROW has no such key)
    old = data.trial(OLD_ROW)
    assert old.rms_mps2 == 2.0 and old.residual_metrics is None
    line = next(x for x in table_markdown(family_tables(data, "L363")[1]).splitlines()
                if x.startswith(f"| {OLD_ROW} |"))
    assert "| 2.0000 | 60.0 | — | — | — | — |" in line
    with_metrics = data.trial("L363-M2-rn0.5").residual_metrics
    assert with_metrics is not None and with_metrics.peak_frequency_hz == 6.85
    assert with_metrics.damping_ratio == 0.012 and with_metrics.n_decrement_peaks == 12


def test_malformed_residual_metrics_are_refused_naming_the_field() -> None:
    bad = hand_summary()
    bad["trials"][0]["residual_metrics"]["peak_mps2"] = "high"
    with pytest.raises(ResultsSchemaError,
                       match=r"rc0\): residual_metrics: peak_mps2 = 'high' is not a number"):
        SweepSummary.from_mapping(bad)
    extra = hand_summary()
    extra["trials"][0]["residual_metrics"]["q_factor"] = 3.0
    with pytest.raises(ResultsSchemaError, match=r"unknown field\(s\) q_factor"):
        SweepSummary.from_mapping(extra)


def test_summary_of_another_schema_version_is_refused() -> None:
    bad = hand_summary()
    bad["schema_version"] = 2
    with pytest.raises(ResultsSchemaError, match="schema_version 2"):
        SweepSummary.from_mapping(bad)
    broken = hand_summary()
    broken["trials"][0]["status"] = "maybe"
    with pytest.raises(ResultsSchemaError, match=r"L363-M1-rz1-z0\.1-rc0.*status 'maybe'"):
        SweepSummary.from_mapping(broken)


def test_format_rms_keeps_small_values_readable() -> None:
    assert format_rms(6.446308986104563) == "6.4463"
    assert format_rms(0.0004567) == "4.567e-04"
    assert format_rms(None) == "—"
    assert format_rms(math.nan) == "—"


def _trial(i: int, rms: float | None, comparable: bool) -> TrialRecord:
    return TrialRecord(trial_id=f"T{i}", arm="A", length_mm=363, family="M2",
                       params={"r_n": float(i)},
                       status="ok" if rms is not None else "infeasible",
                       feasible=rms is not None, reason="", t_a_s=None, t_c_s=None,
                       t_d_s=None, omega_max_radps=None, peak_command_v=None, rms_mps2=rms,
                       saturation_count=0, torque_saturated_ticks=0,
                       peak_motor_torque_nm=None, peak_gearbox_torque_nm=None, n_samples=0,
                       reduction_pct=None if rms is None else 1.0,
                       comparable=comparable and rms is not None, is_reference=False, note="")


@given(st.lists(st.tuples(st.one_of(st.none(), st.floats(0.0, 50.0)), st.booleans()),
                max_size=30))
def test_extremes_match_a_brute_force_search(items: list[tuple[float | None, bool]]) -> None:
    trials = [_trial(i, rms, ok) for i, (rms, ok) in enumerate(items)]
    pool = [t for t in trials if t.comparable]
    ex = extremes(trials)
    assert ex.n_comparable == len(pool)
    if not pool:
        assert ex.best is None and ex.worst is None and ex.ratio is None
        return
    low = min(t.rms_mps2 for t in pool if t.rms_mps2 is not None)
    high = max(t.rms_mps2 for t in pool if t.rms_mps2 is not None)
    assert ex.best is not None and ex.worst is not None
    # ties go to the first in sweep order
    assert ex.best.trial_id == next(t.trial_id for t in pool if t.rms_mps2 == low)
    assert ex.worst.trial_id == next(t.trial_id for t in pool if t.rms_mps2 == high)
    assert ex.ratio == (None if low == 0.0 else high / low)
