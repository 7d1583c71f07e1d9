"""Residual RMS, reference selection and reduction ratios (SPEC §3 figures of merit)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import butter, sosfiltfilt

from mbc_daq.core.analysis import (
    DEFAULT_RESIDUAL_TIME_S,
    AnalysisError,
    ReferenceRule,
    TrialMeasurement,
    reduction_pct,
    reduction_table,
    residual_rms,
    residual_window,
    rule_from_json,
    rule_from_mapping,
    rule_to_mapping,
    select_reference,
)
from mbc_daq.core.glink import GLinkConfig, glink_batch

FS = 617.0


def zero_phase_gain(f_hz: float, fs_hz: float = FS, fc_hz: float = 30.0) -> float:
    """|H(f)|² of the 2nd-order digital Butterworth (the forward-backward gain)."""
    return 1.0 / (1.0 + (math.tan(math.pi * f_hz / fs_hz) / math.tan(math.pi * fc_hz / fs_hz)) ** 4)


# --- residual RMS ----------------------------------------------------------------------------

def test_default_residual_time_is_3s() -> None:
    assert DEFAULT_RESIDUAL_TIME_S == 3.0


@pytest.mark.parametrize("f_hz", [2.0, 6.85, 20.0])
def test_rms_of_a_known_sinusoid_closed_form(f_hz: float) -> None:
    # 4 s at 617 Hz; the 3 s window holds 1851 samples. A·|H|²/√2 within the end-padding effect.
    amp = 1.7
    t = np.arange(int(4 * FS) + 60) / FS
    res = residual_rms(t, amp * np.sin(2 * np.pi * f_hz * t), t_m_s=1.0, sample_rate_hz=FS)
    assert res.rms_mps2 == pytest.approx(amp * zero_phase_gain(f_hz) / math.sqrt(2), rel=2e-4)
    assert (res.n_window, res.n_record) == (1851, 2468)


def test_rms_equals_independent_scipy_pipeline() -> None:
    rng = np.random.default_rng(8)
    t = np.arange(3000) / FS
    x = np.sin(2 * np.pi * 4.187 * t) * np.exp(-0.3 * t) + rng.normal(scale=0.05, size=t.size)
    res = residual_rms(t, x, t_m_s=1.5, sample_rate_hz=FS, t_r_s=2.5)
    record = t < 4.0 - 1e-12
    y = sosfiltfilt(butter(2, 30.0, fs=FS, output="sos"), x[record])
    window = t[record] >= 1.5
    assert res.rms_mps2 == pytest.approx(float(np.sqrt(np.mean(y[window] ** 2))), rel=1e-13)


def test_window_ends_inclusive_start_exclusive_end() -> None:
    t = np.arange(2469) / FS          # the last sample is exactly t = 4.0 s
    assert t[617] == 1.0 and t[-1] == 4.0
    x = np.random.default_rng(1).normal(size=t.size)
    res = residual_rms(t, x, t_m_s=1.0, sample_rate_hz=FS)
    assert res.window_first_s == 1.0             # t_m itself is in the window…
    assert res.window_last_s == t[-2]            # …t_m + t_r is not (nor in the record)
    assert (res.n_window, res.n_record) == (1851, 2468)
    cut = residual_rms(t[:-1], x[:-1], t_m_s=1.0, sample_rate_hz=FS)
    assert cut.rms_mps2 == res.rms_mps2


def test_record_is_cut_before_filtering() -> None:
    # Whatever follows t_m + t_r (or precedes 0) must not change the result.
    t = np.arange(-100, 4000) / FS
    x = np.sin(2 * np.pi * 6.85 * t) * np.exp(-t.clip(0))
    base = residual_rms(t, x, t_m_s=1.0, sample_rate_hz=FS)
    y = x.copy()
    y[t >= 4.0] = 50.0
    y[t < 0.0] = -50.0
    assert residual_rms(t, y, t_m_s=1.0, sample_rate_hz=FS).rms_mps2 == base.rms_mps2
    whole = residual_rms(t[t >= 0], x[t >= 0], t_m_s=1.0, sample_rate_hz=FS)
    assert whole.rms_mps2 == base.rms_mps2


def test_window_membership_is_decided_at_nanosecond_resolution() -> None:
    t = np.arange(2468) / FS
    x = np.random.default_rng(2).normal(size=t.size)
    base = residual_rms(t, x, t_m_s=1.0, sample_rate_hz=FS)
    jittered = t + np.where(np.arange(t.size) % 2, 3e-10, -3e-10)  # a bag's rounding
    assert residual_rms(jittered, x, t_m_s=1.0, sample_rate_hz=FS).rms_mps2 == base.rms_mps2


def test_glink_record_of_a_decaying_mode() -> None:
    # End to end with the sensor: the residual of a 6.85 Hz mode of 1 m/s² decaying from t_m.
    f, zeta = 6.85, 0.01
    wn = 2 * np.pi * f
    t_k = np.arange(4001) / 1000.0
    resid = np.where(t_k >= 1.0, np.exp(-zeta * wn * (t_k - 1.0)) * np.sin(wn * (t_k - 1.0)), 0.0)
    truth = np.stack([resid, 0 * t_k, 9.80665 + 0 * t_k], axis=1)
    out = glink_batch(truth, config=GLinkConfig(noise_rms_mg=0.0))
    res = residual_rms(out.t_true_s, out.accel_mps2[:, 0], t_m_s=1.0, sample_rate_hz=FS)
    s = zeta * wn
    mean_sq = (1 - np.exp(-2 * s * 3.0)) / (4 * s)  # ∫₀³ e^{−2st} sin² ≈ ½ ∫ e^{−2st}
    assert res.rms_mps2 == pytest.approx(zero_phase_gain(f) * math.sqrt(mean_sq / 3.0), rel=5e-3)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"t_m_s": 10.0}, "no samples in the residual window"),
    ({"t_m_s": 1.0, "t_r_s": 0.0}, "t_r_s"),
    ({"t_m_s": -1.0}, "t_m_s"),
    ({"t_m_s": float("nan")}, "t_m_s"),
])
def test_bad_windows_are_typed_errors(kwargs: dict[str, Any], match: str) -> None:
    t = np.arange(2000) / FS
    with pytest.raises(AnalysisError, match=match):
        residual_rms(t, np.zeros_like(t), sample_rate_hz=FS, **kwargs)


def test_bad_records_are_typed_errors() -> None:
    t = np.arange(100) / FS
    with pytest.raises(AnalysisError, match="equal length"):
        residual_rms(t, np.zeros(99), t_m_s=0.0, sample_rate_hz=FS)
    with pytest.raises(AnalysisError, match="increasing"):
        residual_rms(t[::-1], np.zeros(100), t_m_s=0.0, sample_rate_hz=FS)
    with pytest.raises(AnalysisError, match="non-finite"):
        residual_rms(t, np.full(100, np.nan), t_m_s=0.0, sample_rate_hz=FS)
    with pytest.raises(AnalysisError, match="record"):
        residual_rms(t + 10.0, np.zeros(100), t_m_s=0.0, sample_rate_hz=FS)


# --- reference and reduction -----------------------------------------------------------------

def m1(arm: str, rz: float, zeta: float, rc: float, rms: float | None, sat: int = 0
       ) -> TrialMeasurement:
    return TrialMeasurement(trial_id=f"{arm}-M1-rz{rz:g}-z{zeta:g}-rc{rc:g}", arm=arm,
                            family="M1", params={"r_z": rz, "zeta": zeta, "r_c": rc},
                            rms_mps2=rms, saturation_count=sat)


def other(arm: str, family: str, name: str, rms: float | None, sat: int = 0,
          note: str = "") -> TrialMeasurement:
    return TrialMeasurement(trial_id=f"{arm}-{family}-{name}", arm=arm, family=family,
                            params={"r_n": 1.0}, rms_mps2=rms, saturation_count=sat, note=note)


HAND_SET = [
    m1("L363", 1, 0.1, 0, 0.8),
    m1("L363", 1, 0.1 + 1e-12, 2, 1.0),          # the worst case: the reference
    m1("L363", 2, 0.1, 0, 0.1),                  # 90 %
    other("L363", "M2", "rn1", 0.25),            # 75 %
    other("L363", "M3", "rz1-z0.5", 1.2),        # −20 %
    other("L363", "M2", "rn3", None, note="infeasible: t_d = -0.02 s <= 0"),
    other("L363", "M3", "rz3-z0.9", float("nan"), note="failed"),
    m1("L500", 1, 0.1, 0, 2.0),                  # the only candidate with an RMS
    m1("L500", 1, 0.1, 2, None),                 # infeasible candidate
    other("L500", "M2", "rn4", 0.5),             # 75 %
    other("L500", "M2", "rn5", 0.4, sat=12),     # 80 % but saturated: not comparable
    other("L500", "M3", "rz2-z0.3", 2.0),        # 0 %
    other("L600", "M2", "rn1", 0.3),             # an arm with no reference at all
]


def test_reference_selection_hand_made() -> None:
    ref363 = select_reference(HAND_SET, arm="L363")
    assert ref363.trial_id == "L363-M1-rz1-z0.1-rc2" and ref363.rms_mps2 == 1.0
    assert ref363.candidate_ids == ("L363-M1-rz1-z0.1-rc0", "L363-M1-rz1-z0.1-rc2")
    ref500 = select_reference(HAND_SET, arm="L500")
    assert ref500.trial_id == "L500-M1-rz1-z0.1-rc0" and ref500.rms_mps2 == 2.0
    assert len(ref500.candidate_ids) == 2 and not ref500.saturated
    none = select_reference(HAND_SET, arm="L600")
    assert none.trial_id is None and none.rms_mps2 is None and "no trial matches" in none.note
    only_infeasible = select_reference([m1("L363", 1, 0.1, 0, None)], arm="L363")
    assert only_infeasible.trial_id is None and "infeasible" in only_infeasible.note


def test_reduction_ratios_hand_made() -> None:
    report = reduction_table(HAND_SET)
    rows = {r.trial_id: r for r in report.rows}
    assert [r.arm for r in report.references] == ["L363", "L500", "L600"]
    expect = {
        "L363-M1-rz1-z0.1-rc0": 20.0, "L363-M1-rz1-z0.1-rc2": 0.0, "L363-M1-rz2-z0.1-rc0": 90.0,
        "L363-M2-rn1": 75.0, "L363-M3-rz1-z0.5": -20.0, "L500-M1-rz1-z0.1-rc0": 0.0,
        "L500-M2-rn4": 75.0, "L500-M2-rn5": 80.0, "L500-M3-rz2-z0.3": 0.0,
    }
    for tid, pct in expect.items():
        assert rows[tid].reduction_pct == pytest.approx(pct, abs=1e-12), tid
    for tid in ("L363-M2-rn3", "L363-M3-rz3-z0.9", "L500-M1-rz1-z0.1-rc2"):
        assert rows[tid].reduction_pct is None and not rows[tid].comparable, tid
    # an arm without a reference: no reduction, but still ranked by its RMS (issue 11 item 6)
    assert rows["L600-M2-rn1"].reduction_pct is None and rows["L600-M2-rn1"].comparable
    assert rows["L363-M3-rz3-z0.9"].rms_mps2 is None      # NaN = failed = no RMS
    assert rows["L500-M2-rn5"].saturated and not rows["L500-M2-rn5"].comparable
    assert "saturated" in rows["L500-M2-rn5"].note
    assert rows["L363-M1-rz1-z0.1-rc2"].is_reference
    assert not rows["L363-M1-rz1-z0.1-rc0"].is_reference
    assert [r.trial_id for r in report.rows] == [t.trial_id for t in HAND_SET]
    best = report.best_by_family()
    assert best[("L363", "M1")].trial_id == "L363-M1-rz2-z0.1-rc0"
    assert best[("L363", "M2")].reduction_pct == pytest.approx(75.0)
    assert best[("L500", "M2")].trial_id == "L500-M2-rn4"  # rn5 is larger but saturated
    assert ("L600", "M2") not in best


def test_a_named_reference_replaces_the_rule_for_its_arm() -> None:
    rule = ReferenceRule(named=("L363-M2-rn1",))
    report = reduction_table(HAND_SET, rule=rule)
    ref363 = report.reference("L363")
    assert ref363.trial_id == "L363-M2-rn1" and ref363.note == "named by the user"
    rows = {r.trial_id: r for r in report.rows}
    assert rows["L363-M2-rn1"].is_reference and rows["L363-M2-rn1"].reduction_pct == 0.0
    assert rows["L363-M1-rz1-z0.1-rc2"].reduction_pct == pytest.approx(
        (0.25 - 1.0) / 0.25 * 100.0)
    assert report.reference("L500").trial_id == "L500-M1-rz1-z0.1-rc0"  # the rule still


def test_no_reference_ranks_by_rms_without_reductions() -> None:
    report = reduction_table(HAND_SET, rule=ReferenceRule(enabled=False))
    assert all(r.trial_id is None and "ranked by RMS" in r.note for r in report.references)
    rows = {r.trial_id: r for r in report.rows}
    assert all(r.reduction_pct is None and not r.is_reference for r in report.rows)
    assert rows["L363-M2-rn1"].comparable and not rows["L500-M2-rn5"].comparable  # saturated


def test_saturated_reference_makes_its_arm_not_comparable() -> None:
    trials = [m1("L363", 1, 0.1, 0, 1.0, sat=3), other("L363", "M2", "rn1", 0.5)]
    report = reduction_table(trials)
    assert report.reference("L363").saturated
    row = report.rows[1]
    assert row.reduction_pct == pytest.approx(50.0) and not row.comparable
    with pytest.raises(AnalysisError, match="L999"):
        report.reference("L999")


def test_zero_reference_rms_gives_no_reductions_but_no_crash() -> None:
    report = reduction_table([m1("L363", 1, 0.1, 0, 0.0), other("L363", "M2", "rn1", 0.5)])
    assert report.rows[1].reduction_pct is None and "undefined" in report.rows[1].note


def test_a_reduction_beyond_a_floats_range_is_none_with_its_reason() -> None:
    """A subnormal reference RMS (5e-324 m/s²) makes (RMS_ref − RMS) / RMS_ref overflow: no
    reduction and a note, not −inf (which summary.json, strict JSON, cannot hold)."""
    with pytest.raises(AnalysisError, match="beyond a float's range"):
        reduction_pct(rms_mps2=0.001, rms_ref_mps2=5e-324)
    assert reduction_pct(rms_mps2=5e-324, rms_ref_mps2=5e-324) == 0.0
    report = reduction_table([m1("L363", 1, 0.1, 0, 5e-324), other("L363", "M2", "rn1", 0.5)])
    row = report.rows[1]
    assert row.reduction_pct is None and not row.comparable
    assert "no reduction: the reduction of RMS 0.5" in row.note
    assert report.rows[0].reduction_pct == 0.0 and report.rows[0].is_reference


def test_each_arm_by_its_own_rule() -> None:
    """A task file's r_z, ζ per arm (arm_rules), the other arms by the common rule."""
    own = {"L363": ReferenceRule(params=(("r_z", 2.0), ("zeta", 0.1)))}
    report = reduction_table(HAND_SET, arm_rules=own)
    assert report.reference("L363").trial_id == "L363-M1-rz2-z0.1-rc0"  # RMS 0.1
    rows = {r.trial_id: r for r in report.rows}
    assert rows["L363-M2-rn1"].reduction_pct == pytest.approx((0.1 - 0.25) / 0.1 * 100.0)
    assert report.reference("L500").trial_id == "L500-M1-rz1-z0.1-rc0"  # the paper's rule


def test_a_strictly_named_reference_never_falls_back_to_the_rule() -> None:
    """An arm's own rule naming a trial that is not among the trials (an infeasible trial
    leaves no bag): no reference, as the sweep had none, rather than the family rule's."""
    lenient = ReferenceRule(named=("L363-M2-rn9",))
    assert select_reference(HAND_SET, arm="L363", rule=lenient).trial_id == (
        "L363-M1-rz1-z0.1-rc2")
    strict = ReferenceRule(named=("L363-M2-rn9",), strict_named=True)
    ref = select_reference(HAND_SET, arm="L363", rule=strict)
    assert ref.trial_id is None and "L363-M2-rn9 has no RMS" in ref.note
    assert select_reference(HAND_SET, arm="L363", rule=ReferenceRule(
        named=("L363-M2-rn1",), strict_named=True)).trial_id == "L363-M2-rn1"


@pytest.mark.parametrize("rule", [
    ReferenceRule(), ReferenceRule(enabled=False),
    ReferenceRule(params=(("r_z", 3.0), ("zeta", 0.30000000000000004))),
    ReferenceRule(named=("L363-trajectory-0123456789",), strict_named=True)])
def test_a_rule_round_trips_through_its_mapping_and_json(rule: ReferenceRule) -> None:
    import json

    assert rule_from_mapping(rule_to_mapping(rule), where="x") == rule
    assert rule_from_json(json.dumps(rule_to_mapping(rule)), where="x") == rule
    assert rule_from_mapping({}, where="x") == ReferenceRule()  # a trial that states none


@pytest.mark.parametrize(("data", "needle"), [
    ({"enabled": True}, "missing: family, params, named, strict_named"),
    ({**rule_to_mapping(ReferenceRule()), "r_z": 1}, "unknown: r_z"),
    ({**rule_to_mapping(ReferenceRule()), "enabled": "yes"}, "enabled and strict_named"),
    ({**rule_to_mapping(ReferenceRule()), "params": {"r_z": "1"}}, "params = "),
    ({**rule_to_mapping(ReferenceRule()), "named": "L363-M2-rn1"}, "named = "),
])
def test_a_bad_rule_is_refused_naming_the_key(data: dict[str, Any], needle: str) -> None:
    with pytest.raises(AnalysisError, match=f"bag x: .*{needle}"):
        rule_from_mapping(data, where="bag x")


def test_custom_reference_rule_for_other_naming() -> None:
    rule = ReferenceRule(family="modification-1", params=(("rz", 1.0), ("z", 0.1)))
    trials = [TrialMeasurement("a", "L363", "modification-1", {"rz": 1, "z": 0.1}, 2.0),
              TrialMeasurement("b", "L363", "modification-2", {}, 0.5)]
    report = reduction_table(trials, rule=rule)
    assert report.rows[1].reduction_pct == pytest.approx(75.0)
    assert reduction_table(trials).rows[1].reduction_pct is None  # default rule finds no "M1"


@given(ref=st.floats(1e-6, 1e3), frac=st.floats(0.0, 5.0))
@settings(max_examples=100, deadline=None)
def test_reduction_formula(ref: float, frac: float) -> None:
    assert reduction_pct(rms_mps2=frac * ref, rms_ref_mps2=ref) == pytest.approx(
        (1.0 - frac) * 100.0, rel=1e-12, abs=1e-10)
    assert reduction_pct(rms_mps2=ref, rms_ref_mps2=ref) == 0.0
    assert reduction_pct(rms_mps2=0.0, rms_ref_mps2=ref) == 100.0


@pytest.mark.parametrize(("rms", "ref", "name"), [(1.0, 0.0, "rms_ref_mps2"),
                                                  (1.0, float("nan"), "rms_ref_mps2"),
                                                  (-1.0, 1.0, "rms_mps2")])
def test_reduction_formula_errors(rms: float, ref: float, name: str) -> None:
    with pytest.raises(AnalysisError, match=name):
        reduction_pct(rms_mps2=rms, rms_ref_mps2=ref)


def test_residual_window_is_linear_and_is_what_residual_rms_takes() -> None:
    """Two records filtered as two columns are each record's own window, and the window of
    their sum is the sum of the windows; its RMS is residual_rms's."""
    rate = 617.0
    t = np.arange(int(4.0 * rate)) / rate
    a = np.sin(2 * np.pi * 6.85 * t) * np.exp(-0.3 * t)
    b = np.cos(2 * np.pi * 12.0 * t)
    window = residual_window(t, np.column_stack([a, b]), t_m_s=1.0, sample_rate_hz=rate)
    t_w, both = window.t_s, window.y
    only_a = residual_window(t, a, t_m_s=1.0, sample_rate_hz=rate).y
    summed = residual_window(t, 2.0 * a - b, t_m_s=1.0, sample_rate_hz=rate).y
    np.testing.assert_allclose(both[:, 0], only_a, rtol=0, atol=1e-13)
    np.testing.assert_allclose(summed, 2.0 * both[:, 0] - both[:, 1], rtol=0, atol=1e-12)
    assert t_w[0] >= 1.0 and t_w[-1] < 4.0
    rms = residual_rms(t, a, t_m_s=1.0, sample_rate_hz=rate).rms_mps2
    assert float(np.sqrt(np.mean(only_a**2))) == rms
