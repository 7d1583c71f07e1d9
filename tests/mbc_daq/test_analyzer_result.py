"""analyzer_result: the live RMS is analyze's number, the live reduction is the reduction
table of this sweep's trials so far, and the result report carries every figure."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from mbc_daq.analyzer_result import LiveReductions, live_residual, trial_result
from mbc_daq.core.analysis import (
    ReferenceRule,
    TrialMeasurement,
    reduction_table,
    residual_rms,
    rule_to_mapping,
)
from mbc_plant.arm_files import paper_arm
from mbc_plant.core.arm_model import arm_to_json
from mbc_plant.rig_reports import GLinkProgress, PlantStatus
from mbc_plant.sim_time import NS_PER_S, seconds_to_ns, stamps_to_s
from mbc_plant.trial_descriptor import TrialDescriptor

DAQ_HZ = 617.0


def _descriptor(trial_id: str = "L363-M1-rn1", *, sweep_id: str = "s1", family: str = "M1",
                rn: float = 1.0, params: dict[str, float] | None = None) -> TrialDescriptor:
    return TrialDescriptor(
        arm_definition=arm_to_json(paper_arm("L363")), task_definition="{}",
        trial_id=trial_id, sweep_id=sweep_id, trial_index=0, arm="L363", family=family,
        params={"r_n": rn} if params is None else params, design_f1_hz=None,
        theta_m_rad=1.0, t_m_s=0.5, t_r_s=1.0, t_a_s=0.1, t_c_s=0.3, t_d_s=0.1,
        omega_max_radps=2.5, n_ticks=1501,
        control_rate_hz=1000.0, progress_every_ticks=50, daq_rate_hz=DAQ_HZ,
        daq_start_offset_s=0.0, daq_clock_drift_ppm=0.0, daq_anti_alias_hz=None,
        daq_range_g=2.0, daq_bits=12, noise_rms_mg=0.1, noise_seed=1, cutoff_hz=30.0,
        filter_order=2, plant_calibrate_f1_hz=None, plant_n_modes=2, plant_n_elements=4,
        bag_dir="/tmp/bags/x")


def _samples(amplitude: float) -> tuple[list[int], list[float]]:
    t = np.arange(0, int(1.5 * DAQ_HZ)) / DAQ_HZ
    stamps = [seconds_to_ns(float(x)) for x in t]
    return stamps, (amplitude * np.sin(2 * np.pi * 8.0 * t)).tolist()


def test_the_live_rms_is_residual_rms_of_the_stamps_as_a_bag_gives_them() -> None:
    d = _descriptor()
    stamps, values = _samples(0.3)
    got = live_residual(d, stamps_ns=stamps, values=values)
    sec, nanosec = np.divmod(np.asarray(stamps, dtype=np.int64), NS_PER_S)
    expected = residual_rms(stamps_to_s(sec, nanosec), np.asarray(values), t_m_s=d.t_m_s,
                            sample_rate_hz=DAQ_HZ, t_r_s=d.t_r_s, cutoff_hz=d.cutoff_hz,
                            order=d.filter_order)
    assert got.error == ""
    assert got.rms_mps2 == expected.rms_mps2  # bit for bit
    assert got.n_window == expected.n_window > 0
    assert expected.metrics is not None
    assert got.metrics == dataclasses.asdict(expected.metrics)


def test_no_samples_in_the_record_is_a_reason_not_an_exception() -> None:
    got = live_residual(_descriptor(), stamps_ns=[], values=[])
    assert (got.rms_mps2, got.n_window, got.metrics) == (None, 0, None)
    assert got.error.startswith("residual RMS: no samples in the record")


def test_the_live_reduction_is_the_reduction_table_of_the_sweep_so_far() -> None:
    reductions = LiveReductions()
    trials = [("L363-M1-rn1", "M1", 1.0, 0.4), ("L363-M1-rn2", "M1", 2.0, 0.1),
              ("L363-M2-rn1", "M2", 1.0, 0.2)]
    seen: list[TrialMeasurement] = []
    for trial_id, family, rn, rms in trials:
        d = _descriptor(trial_id, family=family, rn=rn)
        got = reductions.add(d, rms_mps2=rms, saturation_count=0)
        seen.append(TrialMeasurement(trial_id=trial_id, arm="L363", family=family,
                                     params={"r_n": rn}, rms_mps2=rms))
        table = reduction_table(seen)
        row = next(r for r in table.rows if r.trial_id == trial_id)
        assert got == (row.reduction_pct, table.reference("L363").trial_id)


def test_the_live_reduction_is_against_the_worse_reference_of_its_sweep() -> None:
    """The paper's rule: of the r_c candidates of Modification-1 (rz1, z0.1), the one with
    the larger RMS is the reference; figures by hand."""
    def trial(trial_id: str, params: dict[str, float], sweep: str = "s1") -> TrialDescriptor:
        return _descriptor(trial_id, sweep_id=sweep, family=trial_id.split("-")[1],
                           params=params)

    ref0 = trial("L363-M1-rz1-z0.1-rc0", {"r_z": 1.0, "zeta": 0.1, "r_c": 0.0})
    ref2 = trial("L363-M1-rz1-z0.1-rc2", {"r_z": 1.0, "zeta": 0.1, "r_c": 2.0})
    other = trial("L363-M2-rn1", {"r_n": 1.0})
    reductions = LiveReductions()
    assert reductions.add(ref0, rms_mps2=5.0, saturation_count=0) == (0.0, ref0.trial_id)
    assert reductions.add(ref2, rms_mps2=8.0, saturation_count=0) == (0.0, ref2.trial_id)
    reduction, reference = reductions.add(other, rms_mps2=2.0, saturation_count=0)
    assert reference == ref2.trial_id
    assert reduction == pytest.approx((8.0 - 2.0) / 8.0 * 100.0, rel=1e-15)
    # a new sweep starts from scratch: no reference candidate has run in it
    fresh = trial("L363-M2-rn1", {"r_n": 1.0}, sweep="s2")
    assert reductions.add(fresh, rms_mps2=2.0, saturation_count=0) == (None, None)


_IDS = ("a", "b", "c")
_M1 = ReferenceRule(params=())
_RULES = st.builds(ReferenceRule, family=st.sampled_from(("M1", "M2")),
                   params=st.sampled_from(((), (("r_n", 1.0),), (("r_n", 2.0),))),
                   named=st.sampled_from(((), ("b",), ("x",))), enabled=st.booleans(),
                   strict_named=st.booleans())
_ADDS = st.lists(st.tuples(
    st.sampled_from(("L363", "L500")), st.sampled_from(_IDS), st.sampled_from(("M1", "M2")),
    st.sampled_from((1.0, 2.0)),
    st.one_of(st.none(), st.sampled_from((0.0, 0.25, 0.5, float("nan"), float("inf"))),
              st.floats(0.0, 2.0)),
    st.integers(0, 2), _RULES, st.sampled_from(("s1", "s1", "s1", "s2")),
), max_size=25)


@given(_ADDS)
@example([  # a trial seen again becomes a candidate: at its first place, so it wins the tie
    ("L363", "a", "M2", 1.0, 0.5, 0, _M1, "s1"), ("L363", "b", "M1", 1.0, 0.5, 0, _M1, "s1"),
    ("L363", "a", "M1", 1.0, 0.5, 0, _M1, "s1")])
def test_the_live_reduction_equals_the_table_of_every_trial_so_far(adds: list[tuple[
        str, str, str, float, float | None, int, ReferenceRule, str]]) -> None:
    """Trials seen again (the latest figures, at the first place), ties of RMS, no or
    unusable RMS, saturation, rules that change, named and strict rules, new sweeps: the
    reduction and reference of the whole table of the sweep's trials so far, by each arm's
    latest rule."""
    reductions = LiveReductions()
    sweep: str | None = None
    seen: dict[str, TrialMeasurement] = {}
    rules: dict[str, ReferenceRule] = {}
    for arm, name, family, rn, rms, saturated, rule, sweep_id in adds:
        if sweep_id != sweep:
            sweep, seen, rules = sweep_id, {}, {}
        trial_id = f"{arm}-{name}"
        d = dataclasses.replace(
            _descriptor(trial_id, sweep_id=sweep_id, family=family, rn=rn), arm=arm,
            arm_definition=arm_to_json(paper_arm(arm)),
            reference_rule=json.dumps(rule_to_mapping(rule)))
        got = reductions.add(d, rms_mps2=rms, saturation_count=saturated)
        seen[trial_id] = TrialMeasurement(trial_id=trial_id, arm=arm, family=family,
                                          params={"r_n": rn}, rms_mps2=rms,
                                          saturation_count=saturated)
        rules[arm] = rule
        table = reduction_table(seen.values(), arm_rules=rules)
        row = next(r for r in table.rows if r.trial_id == trial_id)
        assert got == (row.reduction_pct, table.reference(arm).trial_id)


def test_a_new_sweep_starts_the_reductions_over() -> None:
    reductions = LiveReductions()
    reductions.add(_descriptor("L363-M1-rn1", sweep_id="s1"), rms_mps2=0.4, saturation_count=0)
    again = reductions.add(_descriptor("L363-M1-rn2", sweep_id="s2", rn=2.0), rms_mps2=0.1,
                           saturation_count=0)
    alone = reduction_table([TrialMeasurement(trial_id="L363-M1-rn2", arm="L363", family="M1",
                                              params={"r_n": 2.0}, rms_mps2=0.1)])
    assert again == (alone.rows[0].reduction_pct, alone.reference("L363").trial_id)


def test_the_result_carries_the_glink_the_plant_and_the_residual_figures() -> None:
    d = _descriptor()
    stamps, values = _samples(0.3)
    residual = live_residual(d, stamps_ns=stamps, values=values)
    final = GLinkProgress(node="glink", trial_id=d.trial_id, sweep_id=d.sweep_id, tick=1500,
                          n_samples=len(stamps), saturation_x=2, saturation_y=1,
                          saturation_z=0, final=True)
    plant = PlantStatus(node="plant", trial_id=d.trial_id, sweep_id=d.sweep_id, n_ticks=1501,
                        peak_motor_torque_nm=1.5, peak_gearbox_torque_nm=80.25,
                        torque_saturated_ticks=3)
    result = trial_result(d, ok=True, reason="", residual=residual, reduction_pct=12.5,
                          reference_trial_id="L363-M1-rn1", final=final, plant=plant,
                          n_messages=9000)
    assert (result.trial_id, result.sweep_id, result.ok, result.reason) == (
        d.trial_id, d.sweep_id, True, "")
    assert (result.rms_mps2, result.n_window, result.residual_metrics) == (
        residual.rms_mps2, residual.n_window, residual.metrics)
    assert (result.reduction_pct, result.reference_trial_id) == (12.5, "L363-M1-rn1")
    assert (result.n_samples, result.saturation_count, result.saturation_y,
            result.saturation_z) == (len(stamps), 2, 1, 0)
    assert (result.peak_motor_torque_nm, result.peak_gearbox_torque_nm,
            result.torque_saturated_ticks, result.n_messages) == (1.5, 80.25, 3, 9000)
    assert result.bag == str(Path(d.bag_dir))
    assert type(result).from_msg(result.to_msg()) == result


@pytest.mark.parametrize("reason", ["residual RMS: no samples", "closing bag /x: OSError: full"])
def test_a_failed_trial_keeps_its_reason(reason: str) -> None:
    d = _descriptor()
    residual = live_residual(d, stamps_ns=[], values=[])
    final = GLinkProgress(node="glink", trial_id=d.trial_id, sweep_id=d.sweep_id, tick=0,
                          n_samples=0, saturation_x=0, saturation_y=0, saturation_z=0,
                          final=True)
    plant = PlantStatus(node="plant", trial_id=d.trial_id, sweep_id=d.sweep_id, n_ticks=1,
                        peak_motor_torque_nm=0.0, peak_gearbox_torque_nm=0.0,
                        torque_saturated_ticks=0)
    result = trial_result(d, ok=False, reason=reason, residual=residual, reduction_pct=None,
                          reference_trial_id=None, final=final, plant=plant, n_messages=0)
    assert (result.ok, result.reason, result.rms_mps2) == (False, reason, None)
