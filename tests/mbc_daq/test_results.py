"""mbc_daq.core.results: SummaryEncoder writes SweepSummary.to_json's text byte for byte, also
when it encodes a summary again and again as it grows and changes (a sweep's checkpoints)."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_daq.core.residual_metrics import ResidualMetrics
from mbc_daq.core.results import (
    STATUSES,
    ArmSummary,
    SummaryEncoder,
    SweepSummary,
    TrialRecord,
)
from tests.strategies import utf8_text

FINITE = st.floats(allow_nan=False, allow_infinity=False) | st.sampled_from(
    [0.0, -0.0, 1.0, 1e308, -1e-308, 5e-324])
NUMBER = FINITE | st.integers(-2**70, 2**70) | st.booleans()
"""What a JSON number field may hold: ints and bools encode differently from equal floats."""


def maybe(strategy: st.SearchStrategy[object]) -> st.SearchStrategy[object]:
    return st.none() | strategy


METRICS = st.builds(ResidualMetrics, peak_mps2=FINITE, settling_time_s=maybe(FINITE),
                    settling_threshold_mps2=FINITE, peak_frequency_hz=maybe(FINITE),
                    damping_ratio=maybe(FINITE), n_decrement_peaks=st.integers(0, 99))


def records(trial_id: str) -> st.SearchStrategy[TrialRecord]:
    return st.builds(
        TrialRecord, trial_id=st.just(trial_id), arm=utf8_text(max_size=4),
        length_mm=st.integers(0, 2000), family=utf8_text(max_size=3),
        params=st.dictionaries(utf8_text(max_size=3), NUMBER, max_size=3),
        status=st.sampled_from(STATUSES), feasible=st.booleans(), reason=utf8_text(max_size=8),
        t_a_s=maybe(FINITE), t_c_s=maybe(FINITE), t_d_s=maybe(FINITE),
        omega_max_radps=maybe(FINITE), peak_command_v=maybe(FINITE), rms_mps2=maybe(FINITE),
        saturation_count=st.integers(0, 10), torque_saturated_ticks=maybe(st.integers(0, 10)),
        peak_motor_torque_nm=maybe(FINITE), peak_gearbox_torque_nm=maybe(FINITE),
        n_samples=st.integers(0, 5000), bag=maybe(utf8_text(max_size=6)),
        reduction_pct=maybe(NUMBER), comparable=st.booleans(), is_reference=st.booleans(),
        note=utf8_text(max_size=6), residual_metrics=maybe(METRICS))


ARMS = st.lists(st.builds(
    ArmSummary, arm=utf8_text(max_size=4), length_mm=maybe(st.integers(0, 2000)),
    theta_m_deg=maybe(FINITE), t_m_s=maybe(FINITE), design_f1_hz=maybe(FINITE),
    plant_f1_hz=maybe(FINITE), plant_f1_uncalibrated_hz=maybe(FINITE),
    plant_f1_calibrated_hz=maybe(FINITE), stiffness_scale=maybe(FINITE),
    reference_trial_id=maybe(utf8_text(max_size=4)), reference_rms_mps2=maybe(FINITE),
    reference_candidates=st.lists(utf8_text(max_size=4), max_size=2).map(tuple),
    reference_note=utf8_text(max_size=4)), max_size=2).map(tuple)
JSONISH = st.recursive(st.none() | NUMBER | utf8_text(max_size=5),
                       lambda inner: st.lists(inner, max_size=3)
                       | st.dictionaries(utf8_text(max_size=4), inner, max_size=3),
                       max_leaves=8)


@st.composite
def summaries(draw: st.DrawFn, ids: list[str]) -> SweepSummary:
    """A summary over a drawn subset of ``ids`` (in order), every other field drawn too."""
    chosen = [i for i in ids if draw(st.booleans())]
    return SweepSummary(
        sweep_id=draw(utf8_text(max_size=6)), engine=draw(st.sampled_from(["graph", "batch"])),
        software=draw(st.dictionaries(utf8_text(max_size=4), utf8_text(max_size=4),
                                      max_size=2)),
        settings=draw(st.dictionaries(utf8_text(max_size=4), JSONISH, max_size=3)),
        arms=draw(ARMS), trials=tuple(draw(records(i)) for i in chosen),
        complete=draw(st.booleans()),
        missing_trials=tuple(i for i in ids if i not in chosen),
        extra=draw(st.dictionaries(utf8_text(max_size=4), JSONISH, max_size=3)))


def reference_text(summary: SweepSummary) -> str:
    return json.dumps(dataclasses.asdict(summary), indent=2, allow_nan=False) + "\n"


@settings(max_examples=60, deadline=None)
@given(ids=st.lists(utf8_text(min_size=1, max_size=4), unique=True, max_size=6),
       data=st.data())
def test_encoder_writes_to_json_text_for_every_summary_in_turn(ids: list[str],
                                                               data: st.DataObject) -> None:
    encoder = SummaryEncoder()
    for _ in range(data.draw(st.integers(1, 5))):
        summary = data.draw(summaries(ids))
        assert summary.to_json() == reference_text(summary)
        assert encoder.encode(summary) == summary.to_json()


@settings(max_examples=40, deadline=None)
@given(record=records("t1"), other=records("t2"))
def test_a_kept_record_text_is_not_used_for_a_value_that_only_compares_equal(
        record: TrialRecord, other: TrialRecord) -> None:
    """-0.0 == 0.0 and 1 == 1.0 == True, but their JSON texts differ."""
    base = SweepSummary(sweep_id="s", engine="graph", software={}, settings={}, arms=(),
                        trials=(record, other))
    encoder = SummaryEncoder()
    assert encoder.encode(base) == base.to_json()
    values: tuple[float, ...] = (0.0, -0.0, 0, False, 1, 1.0, True, 1.0)  # bool, int: floats
    for value in values:
        changed = dataclasses.replace(base, trials=(
            dataclasses.replace(record, reduction_pct=value, params={"r": value}), other))
        assert encoder.encode(changed) == changed.to_json()


def test_no_trials_and_one_trial() -> None:
    record = TrialRecord.failed("L1-M1", arm="L1", length_mm=1, family="M1",
                                params={"r_z": 1.0}, reason="x")
    empty = SweepSummary(sweep_id="s", engine="graph", software={}, settings={}, arms=(),
                         trials=(), missing_trials=("L1-M1",), complete=False)
    one = dataclasses.replace(empty, trials=(record,), missing_trials=(), complete=True)
    encoder = SummaryEncoder()
    for summary in (empty, one, empty, one):
        assert encoder.encode(summary) == reference_text(summary)
    assert '"trials": []' in encoder.encode(empty)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_floats_are_refused_as_by_to_json(bad: float) -> None:
    record = dataclasses.replace(TrialRecord.failed(
        "L1-M1", arm="L1", length_mm=1, family="M1", params={}, reason="x"), rms_mps2=bad)
    summary = SweepSummary(sweep_id="s", engine="graph", software={}, settings={}, arms=(),
                           trials=(record,))
    with pytest.raises(ValueError, match="not JSON compliant"):
        summary.to_json()
    with pytest.raises(ValueError, match="not JSON compliant"):
        SummaryEncoder().encode(summary)
