"""The batch sweep: the paper's full design of experiments, its determinism, failures, results.

The full design is run once in-process and once as a separate program at the same time
(module fixture, ~10 s on two cores); every other test reuses those two runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu

from mbc_daq.bag import QosDescription, Rosbag2McapWriter
from mbc_daq.core.results import (
    SCHEMA_VERSION,
    STATUS_FAILED,
    STATUS_INFEASIBLE,
    STATUS_OK,
    ResultsSchemaError,
    SweepSummary,
    TrialRecord,
    load_summary,
    write_json_atomic,
)
from mbc_daq.offline.bag_analysis import analyze_bag
from mbc_daq.offline.descriptor import DESCRIPTOR_KEY, LIVE_RMS_KEY
from mbc_daq.offline.topics import TRIAL_TYPE
from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import paper_arm
from mbc_plant.core.plant import simulate
from mbc_plant.sim_time import seconds_to_ns, split_ns
from mbc_plant.trial_descriptor import descriptor_to_status
from mbc_profiles import sweep_batch
from mbc_profiles.core import trial as trial_module
from mbc_profiles.core.doe import DoeGrid
from mbc_profiles.core.records import record_from_run
from mbc_profiles.core.trial import SweepSettings, run_trial, trial_seed
from mbc_profiles.paper_design import paper_task
from mbc_profiles.sweep import batch
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.console import headline
from mbc_profiles.sweep.request import SweepRequest, SweepRequestError
from mbc_profiles.trial_msg import build_descriptor

EXPECTED_INFEASIBLE = {
    "L363-M3-rz3-z0.9",
    *(f"L500-M2-rn{rn}" for rn in ("6.5", "7", "7.5", "8", "8.5", "9", "9.5", "10")),
    "L500-M3-rz3-z0.9",
}
REFERENCE_CANDIDATES = {arm: (f"{arm}-M1-rz1-z0.1-rc0", f"{arm}-M1-rz1-z0.1-rc2")
                        for arm in ("L363", "L500")}
RUN_DEPENDENT = ("sweep_id", "extra")
"""summary.json fields that differ between runs by design (the id and the wall time)."""


@dataclass(frozen=True)
class FullRuns:
    summary: SweepSummary
    progress: tuple[tuple[int, int, str], ...]
    program: SweepSummary
    """summary.json written by `python -m mbc_profiles.sweep_batch` (a second run)."""
    program_stdout: str


@pytest.fixture(scope="module")
def full(tmp_path_factory: pytest.TempPathFactory) -> Iterator[FullRuns]:
    out_dir = tmp_path_factory.mktemp("sweep_program")
    proc = subprocess.Popen(
        [sys.executable, "-m", "mbc_profiles.sweep_batch", "--output-dir", str(out_dir)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        calls: list[tuple[int, int, str]] = []
        summary = run_batch_sweep(
            SweepRequest(), sweep_id="test-full",
            progress=lambda done, total, trial: calls.append((done, total, trial.trial_id)))
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr
    yield FullRuns(summary=summary, progress=tuple(calls),
                   program=load_summary(out_dir / "summary.json"), program_stdout=stdout)


def records(summary: SweepSummary, arm: str | None = None) -> list[TrialRecord]:
    return [t for t in summary.trials if arm is None or t.arm == arm]


def comparable_form(summary: SweepSummary) -> SweepSummary:
    """The summary without what differs between runs by design (RUN_DEPENDENT)."""
    return dataclasses.replace(summary, sweep_id="", extra={})


# -- the full design -------------------------------------------------------------------------

@pytest.mark.slow
def test_full_design_completes_with_every_trial(full: FullRuns) -> None:
    s = full.summary
    assert len(s.trials) == 190
    assert (len(records(s, "L363")), len(records(s, "L500"))) == (88, 102)
    assert [t.trial_id for t in s.trials] == [t.trial_id for t in SweepRequest().trials()]
    assert len({t.trial_id for t in s.trials}) == 190
    assert s.complete and not s.missing_trials and s.schema_version == SCHEMA_VERSION == 1
    assert s.engine == "batch"
    assert [a.arm for a in s.arms] == ["L363", "L500"]
    assert not [t.trial_id for t in s.trials if t.status == STATUS_FAILED]
    # progress: one call before each trial, then the final one
    assert len(full.progress) == 191
    assert full.progress[0] == (0, 190, "L363-M1-rz1-z0.1-rc0")
    assert full.progress[-1] == (190, 190, "L500-M3-rz3-z0.9")


@pytest.mark.slow
def test_infeasible_trials_carry_their_reasons(full: FullRuns) -> None:
    infeasible = {t.trial_id: t for t in full.summary.trials if t.status == STATUS_INFEASIBLE}
    assert set(infeasible) == EXPECTED_INFEASIBLE
    for t in infeasible.values():
        assert not t.feasible and t.rms_mps2 is None and t.reduction_pct is None
        assert "≤ 0" in t.reason and ("t_m" in t.reason)
        assert t.n_samples == 0 and not t.comparable
    assert "r_n must be < t_m / (2 t_n)" in infeasible["L500-M2-rn6.5"].reason
    assert "t_1m = r_z π / w_d" in infeasible["L363-M3-rz3-z0.9"].reason
    # the design's durations stay visible even when infeasible: t_a < 0 is the reason
    rn7 = infeasible["L500-M2-rn7"]
    assert rn7.t_a_s is not None and rn7.t_a_s < 0.0 and rn7.t_a_s == rn7.t_d_s


@pytest.mark.slow
def test_feasible_trials_have_results(full: FullRuns) -> None:
    for t in full.summary.trials:
        if t.status != STATUS_OK:
            continue
        assert t.feasible and t.reason == ""
        assert t.rms_mps2 is not None and math.isfinite(t.rms_mps2) and t.rms_mps2 > 0.0
        assert t.reduction_pct is not None and t.comparable
        assert t.saturation_count == 0 and t.torque_saturated_ticks == 0
        assert t.peak_command_v is not None and 0.0 < t.peak_command_v <= 10.0
        assert t.t_a_s is not None and t.t_d_s is not None and t.t_c_s is not None
        design_t_m = 1.0 if t.arm == "L363" else 1.5
        assert t.t_a_s + t.t_c_s + t.t_d_s == pytest.approx(design_t_m, abs=1e-12)
        # the G-Link emits sample j (t_j = j / 617 s) once the tick after it exists; the
        # trial has round((t_m + t_r)·1000) + 1 ticks, numbered from 0 (the last at t_m + t_r)
        n_ticks = round((design_t_m + 3.0) * 1000.0) + 1
        assert t.n_samples == sum(1 for j in range(5000) if j * 1000 // 617 + 1 < n_ticks)


@pytest.mark.slow
def test_record_holds_every_sample_before_t_m_plus_t_r(full: FullRuns) -> None:
    for t in full.summary.trials:
        if t.status == STATUS_OK:
            t_end = (1.0 if t.arm == "L363" else 1.5) + 3.0
            assert t.n_samples == math.ceil(t_end * 617.0), t.trial_id


@pytest.mark.slow
def test_two_runs_give_identical_summaries(full: FullRuns) -> None:
    # The second run is another process: no state shared with the first.
    first = full.summary
    assert comparable_form(full.program) == comparable_form(first)
    assert full.program.sweep_id != first.sweep_id
    assert full.program.extra["wall_time_s"] > 0.0


@pytest.mark.slow
def test_program_prints_the_headline(full: FullRuns) -> None:
    out = full.program_stdout
    assert out.startswith(f"sweep {full.program.sweep_id} (batch): 190 trials, t_r = 3 s")
    for arm in full.summary.arms:
        assert (f"{arm.arm}: design f1 {arm.design_f1_hz:.3f} Hz, plant f1 "
                f"{arm.plant_f1_hz:.3f} Hz; reference {arm.reference_trial_id} RMS "
                f"{arm.reference_rms_mps2:.4f} m/s²") in out
    assert out.count("    best M") == 6
    assert headline(full.summary).splitlines()[1:] == out.splitlines()[1:-2]
    assert out.splitlines()[-1].startswith("report: ")


@pytest.mark.slow
def test_reference_is_the_worse_r_c_candidate(full: FullRuns) -> None:
    by_id = {t.trial_id: t for t in full.summary.trials}
    for arm in full.summary.arms:
        candidates = REFERENCE_CANDIDATES[arm.arm]
        assert arm.reference_candidates == candidates
        rms = {c: by_id[c].rms_mps2 for c in candidates}
        assert all(r is not None for r in rms.values())
        worst = max(candidates, key=lambda c: rms[c] or 0.0)
        assert rms[candidates[0]] != rms[candidates[1]]
        assert arm.reference_trial_id == worst
        assert arm.reference_rms_mps2 == rms[worst]
        flagged = [t.trial_id for t in records(full.summary, arm.arm) if t.is_reference]
        assert flagged == [worst]
        assert by_id[worst].reduction_pct == 0.0
        other = by_id[candidates[1] if worst == candidates[0] else candidates[0]]
        assert other.reduction_pct is not None and other.reduction_pct > 0.0


@pytest.mark.slow
def test_reductions_recomputed_by_hand(full: FullRuns) -> None:
    refs = {a.arm: a.reference_rms_mps2 for a in full.summary.arms}
    for t in full.summary.trials:
        if t.rms_mps2 is None:
            assert t.reduction_pct is None
            continue
        ref = refs[t.arm]
        assert ref is not None
        assert t.reduction_pct == pytest.approx((ref - t.rms_mps2) / ref * 100.0, rel=1e-13,
                                                abs=1e-12)
    # the arms' plants: calibrated mode 1 at the Table 2 experiment column
    f1 = {a.arm: a for a in full.summary.arms}
    assert f1["L363"].plant_f1_hz == pytest.approx(6.850, rel=1e-6)
    assert f1["L500"].plant_f1_hz == pytest.approx(4.187, rel=1e-6)
    assert (f1["L363"].design_f1_hz, f1["L500"].design_f1_hz) == (6.839, 4.173)


@pytest.mark.slow
def test_summary_json_round_trips_through_load_summary(tmp_path: Path, full: FullRuns) -> None:
    path = tmp_path / "sweep" / "summary.json"
    write_json_atomic(path, full.summary.to_json())
    loaded = load_summary(path)
    assert loaded == full.summary                        # floats survive JSON exactly
    assert loaded.to_json() == path.read_text()          # and so do the file's bytes
    assert list(loaded.trials[0].params.items()) == [("r_z", 1.0), ("zeta", 0.1), ("r_c", 0.0)]
    assert [p.name for p in path.parent.iterdir()] == ["summary.json"]   # no temporaries
    data = json.loads(path.read_text())
    data["schema_version"] = 2
    path.write_text(json.dumps(data))
    with pytest.raises(ResultsSchemaError, match="schema_version 2 is not 1"):
        load_summary(path)


def test_noise_seed_depends_only_on_sweep_seed_and_trial_id() -> None:
    a = trial_seed(0, "L363-M2-rn1")
    assert a == trial_seed(0, "L363-M2-rn1")
    assert len({a, trial_seed(1, "L363-M2-rn1"), trial_seed(0, "L363-M2-rn1.5")}) == 3
    assert 0 <= a < 2**32


# -- a failing trial -------------------------------------------------------------------------

def _small_request() -> SweepRequest:
    grid = DoeGrid(m1_r_z=(1.0, 2.0), m1_zeta=(0.1,), m1_r_c=(0.0, 2.0), m2_r_n=(1.0,))
    return SweepRequest(arms=("L363",), families=("M1", "M2"), grids=(("L363", grid),))


def _assert_others_as_in_full(summary: SweepSummary, full: FullRuns, doomed: str) -> None:
    """Every trial but the doomed one has exactly its result of the full sweep."""
    reference = {t.trial_id: t for t in full.summary.trials}
    for record in summary.trials:
        if record.trial_id != doomed:
            assert record.status == STATUS_OK
            assert record.rms_mps2 == reference[record.trial_id].rms_mps2
            assert record.peak_motor_torque_nm == reference[record.trial_id].peak_motor_torque_nm


@pytest.mark.slow
def test_a_trial_that_raises_is_recorded_failed(monkeypatch: pytest.MonkeyPatch,
                                                full: FullRuns) -> None:
    request = _small_request()
    doomed = "L363-M1-rz1-z0.1-rc2"
    real = batch.finish_trial

    def flaky(plan: trial_module.TrialPlan, *args: Any, **kwargs: Any
              ) -> trial_module.TrialRun:
        if plan.trial.trial_id == doomed:
            raise FloatingPointError("plant diverged (test)")
        return real(plan, *args, **kwargs)

    monkeypatch.setattr(batch, "finish_trial", flaky)
    summary = run_batch_sweep(request, sweep_id="test-failing")
    by_id = {t.trial_id: t for t in summary.trials}
    assert list(by_id) == ["L363-M1-rz1-z0.1-rc0", doomed, "L363-M1-rz2-z0.1-rc0",
                           "L363-M1-rz2-z0.1-rc2", "L363-M2-rn1"]
    failed = by_id[doomed]
    assert failed.status == STATUS_FAILED and failed.rms_mps2 is None
    assert failed.reason.startswith("FloatingPointError: plant diverged (test) (at ")
    assert failed.params == {"r_z": 1.0, "zeta": 0.1, "r_c": 2.0}
    assert failed.reduction_pct is None and not failed.is_reference
    # The others keep exactly the results they have in the full sweep (seeds per trial id).
    _assert_others_as_in_full(summary, full, doomed)
    # Only the surviving candidate can be the reference now.
    [arm] = summary.arms
    assert arm.reference_trial_id == "L363-M1-rz1-z0.1-rc0"
    ref = by_id["L363-M1-rz1-z0.1-rc0"].rms_mps2
    assert ref is not None and by_id["L363-M2-rn1"].rms_mps2 is not None
    assert by_id["L363-M2-rn1"].reduction_pct == pytest.approx(
        (ref - by_id["L363-M2-rn1"].rms_mps2) / ref * 100.0, rel=1e-13)
    assert "1 failed" in headline(summary)


@pytest.mark.slow
def test_a_trial_whose_command_the_plant_rejects_fails_alone(monkeypatch: pytest.MonkeyPatch,
                                                              full: FullRuns) -> None:
    """One bad command fails the arm's trials stepped side by side: they are then stepped one
    by one, so only that trial fails, with the plant's own message."""
    doomed = "L363-M1-rz2-z0.1-rc0"
    real = trial_module.command_batch
    doomed_profile = next(t.profile for t in SweepRequest().trials() if t.trial_id == doomed)

    def corrupted(design: Any, **kwargs: Any) -> Any:
        block = real(design, **kwargs)
        if design == doomed_profile:
            volts = block.volts_v.copy()
            volts[7] = math.nan
            return dataclasses.replace(block, volts_v=volts)
        return block

    monkeypatch.setattr(trial_module, "command_batch", corrupted)
    summary = run_batch_sweep(_small_request(), sweep_id="test-bad-command")
    failed = summary.trial(doomed)
    assert failed.status == STATUS_FAILED
    assert failed.reason.startswith("PlantInputError: command_v[7] = nan is not a finite")
    _assert_others_as_in_full(summary, full, doomed)


@pytest.mark.slow
def test_stepping_side_by_side_failing_midway_steps_the_rest_alone(
        monkeypatch: pytest.MonkeyPatch, full: FullRuns) -> None:
    real = batch.simulate_many
    broke: list[int] = []

    def breaks_after_two(model: Any, commands: Any) -> Iterator[Any]:
        outputs = real(model, commands)

        def gen() -> Iterator[Any]:
            yield next(outputs)
            yield next(outputs)
            broke.append(len(commands))
            raise FloatingPointError("group diverged (test)")

        return gen()

    monkeypatch.setattr(batch, "simulate_many", breaks_after_two)
    summary = run_batch_sweep(_small_request(), sweep_id="test-midway")
    assert broke == [5] and len(summary.trials) == 5
    _assert_others_as_in_full(summary, full, doomed="")


SWEEP_LEVEL = ("reduction_pct", "comparable", "is_reference", "note")
"""Record fields the summary fills in from the other trials (not from the trial's run)."""


@pytest.mark.slow
def test_records_equal_the_trials_run_one_by_one(full: FullRuns) -> None:
    """The batch engine steps an arm's trials side by side; run_trial runs one alone."""
    request = SweepRequest()
    plants = {arm: request.settings.build_plant(paper_arm(arm)) for arm in request.arms}
    for trial in request.trials()[::9]:
        alone = record_from_run(run_trial(trial, plant=plants[trial.arm_key],
                                          settings=request.settings),
                                length_mm=request.arm(trial.arm_key).length_mm)
        in_sweep = dataclasses.asdict(full.summary.trial(trial.trial_id))
        assert {k: v for k, v in dataclasses.asdict(alone).items() if k not in SWEEP_LEVEL} == {
            k: v for k, v in in_sweep.items() if k not in SWEEP_LEVEL}


def test_finishing_a_plan_needs_outputs_exactly_when_feasible() -> None:
    request = _small_request()
    settings = request.settings
    plant = settings.build_plant(paper_arm("L363"))
    [feasible, *_] = request.trials()
    plan = trial_module.plan_trial(feasible, plant=plant, settings=settings)
    assert plan.command is not None
    with pytest.raises(trial_module.TrialPlanError, match="exactly when the plan has a command"):
        trial_module.finish_trial(plan, None, settings=settings)
    short = simulate(plant, plan.command.volts_v[:-1])
    with pytest.raises(trial_module.TrialPlanError, match="ticks of plant outputs"):
        trial_module.finish_trial(plan, short, settings=settings)
    infeasible = dataclasses.replace(plan, command=None)
    with pytest.raises(trial_module.TrialPlanError, match="exactly when the plan has a command"):
        trial_module.finish_trial(infeasible, short, settings=settings)
    run = trial_module.finish_trial(infeasible, None, settings=settings)
    assert run.plant is None and run.samples is None and run.residual is None


# -- the executable --------------------------------------------------------------------------

@pytest.mark.slow
def test_program_for_one_arm_and_family(tmp_path: Path, full: FullRuns) -> None:
    """families M2 alone: the reference candidates are run too (issue 11 item 6) and the M2
    trials get the full design's reductions."""
    out = tmp_path / "m2"
    proc = subprocess.run(
        [sys.executable, "-m", "mbc_profiles.sweep_batch", "--arms", "L363", "--families", "M2",
         "--output-dir", str(out)], capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    data = load_summary(out / "summary.json")
    ids = [t.trial_id for t in data.trials]
    m2 = [f"L363-M2-rn{rn}" for rn in ("0", "0.5", "1", "1.5", "2", "2.5", "3")]
    assert ids == ["L363-M1-rz1-z0.1-rc0", "L363-M1-rz1-z0.1-rc2", *m2]
    reference = {t.trial_id: t for t in full.summary.trials}
    assert [t.rms_mps2 for t in data.trials] == [reference[i].rms_mps2 for i in ids]
    full_arm = next(a for a in full.summary.arms if a.arm == "L363")
    assert data.arms[0].reference_trial_id == full_arm.reference_trial_id
    assert [t.reduction_pct for t in data.trials] == [reference[i].reduction_pct for i in ids]
    assert all(t.comparable for t in data.trials)
    added = [t for t in data.trials if t.family == "M1"]
    assert all(t.note.startswith("run as a reference candidate") for t in added)
    assert sum(t.is_reference for t in data.trials) == 1
    lines = proc.stdout.splitlines()
    assert lines[0].endswith("(batch): 9 trials, t_r = 3 s")
    assert (f"L363: design f1 6.839 Hz, plant f1 6.850 Hz; reference "
            f"{full_arm.reference_trial_id}") in lines[1]
    best = max((t for t in data.trials if t.family == "M2"),
               key=lambda t: t.reduction_pct or 0.0)
    assert any(line.startswith(f"    best M2: {best.trial_id}  RMS {best.rms_mps2:.4f} m/s², "
                               "reduction ") for line in lines)
    assert lines[-2] == f"results: {out / 'summary.json'}"
    assert lines[-1].startswith(f"report: {out / 'report.html'}")
    assert not (tmp_path / "latest").exists()     # an explicit --output-dir gets no link


@pytest.mark.slow  # the module's full-design fixture: one xdist group builds it once
def test_no_reference_ranks_by_rms(full: FullRuns) -> None:
    request = SweepRequest(arms=("L363",), families=("M2",), reference=("none",))
    summary = run_batch_sweep(request, sweep_id="none")
    assert [t.family for t in summary.trials] == ["M2"] * 7   # nothing added
    assert summary.arms[0].reference_trial_id is None
    assert all(t.reduction_pct is None and t.comparable for t in summary.trials)
    expected = {t.trial_id: t.rms_mps2 for t in full.summary.trials}
    assert all(t.rms_mps2 == expected[t.trial_id] for t in summary.trials)
    best = min(summary.trials, key=lambda t: t.rms_mps2 or 0.0)
    assert f"best M2: {best.trial_id}  RMS {best.rms_mps2:.4f} m/s²\n" in headline(summary) + "\n"


@pytest.mark.slow  # the module's full-design fixture: one xdist group builds it once
def test_a_named_reference_gives_reductions_against_it(full: FullRuns) -> None:
    request = SweepRequest(arms=("L363",), families=("M2",), reference=("L363-M2-rn1",))
    summary = run_batch_sweep(request, sweep_id="named")
    rows = {t.trial_id: t for t in summary.trials}
    ref_rms = rows["L363-M2-rn1"].rms_mps2
    assert ref_rms is not None and summary.arms[0].reference_trial_id == "L363-M2-rn1"
    for t in summary.trials:
        assert t.rms_mps2 is not None
        assert t.reduction_pct == pytest.approx((ref_rms - t.rms_mps2) / ref_rms * 100, abs=1e-12)
    with pytest.raises(SweepRequestError, match=r"'L363-M3-rz1-z0\.1' is not a trial of this"):
        SweepRequest(arms=("L363",), families=("M2",), reference=("L363-M3-rz1-z0.1",))


def test_the_task_files_reference_rule_picks_the_reference() -> None:
    """A task whose reference is M1 r_z = 2, ζ = 0.1: the analysis takes that trial (not the
    paper's r_z = 1, also run), with and without the reference among the requested trials."""
    task = dataclasses.replace(paper_task("L363"), reference_r_z=2.0)
    grid = dataclasses.replace(DoeGrid(), m1_r_z=(1.0, 2.0), m1_zeta=(0.1,), m1_r_c=(0.0,),
                               m2_r_n=(1.0,))
    request = SweepRequest(arms=("L363",), families=("M1", "M2"), tasks=(task,),
                           grids=(("L363", grid),), settings=SweepSettings(t_r_s=0.5))
    summary = run_batch_sweep(request, sweep_id="rz2")
    rows = {t.trial_id: t for t in summary.trials}
    assert summary.arms[0].reference_trial_id == "L363-M1-rz2-z0.1-rc0"
    assert rows["L363-M1-rz2-z0.1-rc0"].is_reference
    ref = rows["L363-M1-rz2-z0.1-rc0"].rms_mps2
    rms = rows["L363-M2-rn1"].rms_mps2
    assert ref is not None and rms is not None
    assert rows["L363-M2-rn1"].reduction_pct == pytest.approx((ref - rms) / ref * 100, abs=1e-12)
    added = run_batch_sweep(dataclasses.replace(request, families=("M2",)), sweep_id="rz2-m2")
    assert [t.trial_id for t in added.trials] == ["L363-M1-rz2-z0.1-rc0", "L363-M2-rn1"]
    assert "the reference (M1, r_z = 2, ζ = 0.1)" in added.trials[0].note
    assert added.trials[1].reduction_pct == rows["L363-M2-rn1"].reduction_pct


@pytest.mark.slow  # the module's full-design fixture: one xdist group builds it once
def test_trap_family_runs_with_the_added_reference(full: FullRuns) -> None:
    """TRAP is in no shipped task: asked for, it runs over the grid's TRAP durations."""
    grid = dataclasses.replace(DoeGrid(), trap_t_a_s=(0.2, 0.5), trap_t_c_s=(0.0,),
                               trap_t_d_s=(0.5,))
    summary = run_batch_sweep(SweepRequest(arms=("L363",), families=("TRAP",),
                                           grids=(("L363", grid),)), sweep_id="trap")
    ids = [t.trial_id for t in summary.trials]
    assert ids == ["L363-M1-rz1-z0.1-rc0", "L363-M1-rz1-z0.1-rc2",
                   "L363-TRAP-ta0.2-tc0-td0.5", "L363-TRAP-ta0.5-tc0-td0.5"]
    expected = {t.trial_id: t for t in full.summary.trials}
    ref = summary.arms[0]
    assert ref.reference_trial_id == next(a for a in full.summary.arms
                                          if a.arm == "L363").reference_trial_id
    for t in summary.trials[2:]:
        assert t.family == "TRAP" and t.params["t_d_s"] == 0.5 and t.status == "ok"
        assert t.rms_mps2 is not None and ref.reference_rms_mps2 is not None
        assert t.reduction_pct == pytest.approx(
            (ref.reference_rms_mps2 - t.rms_mps2) / ref.reference_rms_mps2 * 100, abs=1e-12)
    assert [t.rms_mps2 for t in summary.trials[:2]] == [expected[i].rms_mps2 for i in ids[:2]]


@pytest.mark.parametrize(("args", "words"), [
    (["--arms", "L999"], ["arms", "L999", "L363"]),
    (["--families", "M4"], ["families", "M4"]),
    (["--daq-rate", "600"], ["sample_rate_hz", "600", "617"]),
    (["--t-r", "nan"], ["t_r_s", "nan"]),
    (["--t-r", "0"], ["t_r_s", "(0, 60]"]),
    (["--control-rate", "2000"], ["control_rate_hz", "2000"]),
])
def test_bad_arguments_exit_non_zero_naming_the_parameter(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, args: list[str],
        words: list[str]) -> None:
    code = sweep_batch.main([*args, "--output-dir", str(tmp_path / "never")])
    captured = capsys.readouterr()
    assert code == 2
    for word in words:
        assert word in captured.err
    assert not (tmp_path / "never").exists()


# -- a batch trial re-analysed from a bag ----------------------------------------------------

@pytest.mark.slow
def test_a_batch_trial_written_to_a_bag_reanalyses_to_its_rms(tmp_path: Path,
                                                             full: FullRuns) -> None:
    request = SweepRequest(arms=("L500",))
    [trial] = [t for t in request.trials() if t.trial_id == "L500-M3-rz1-z0.9"]
    run = run_trial(trial, plant=request.settings.build_plant(paper_arm("L500")),
                    settings=request.settings)
    assert run.samples is not None and run.residual is not None
    record = full.summary.trial(trial.trial_id)
    assert run.residual.rms_mps2 == record.rms_mps2
    # The graph's own descriptor, through the graph's codec, as the analyzer records it.
    desc = build_descriptor(trial, arm=request.arm(trial.arm_key),
                            task=request.task(trial.arm_key), settings=request.settings,
                            sweep_id="test-full",
                            trial_index=0, bag_dir=tmp_path / "bag", progress_every_ticks=50)
    custom_data = {DESCRIPTOR_KEY: desc.to_json(), LIVE_RMS_KEY: repr(record.rms_mps2)}
    with Rosbag2McapWriter(tmp_path / "bag", fsync=False, custom_data=custom_data) as bag:
        bag.add_topic(rt.TRIAL, TRIAL_TYPE, qos=QosDescription(depth=1))
        bag.add_topic(rt.GLINK_IMU, "sensor_msgs/msg/Imu", qos=QosDescription(depth=100))
        bag.write(rt.TRIAL, serialize_message(descriptor_to_status(desc)), 0)
        for t_s, accel in zip(run.samples.t_true_s, run.samples.accel_mps2, strict=True):
            msg = Imu()
            stamp_ns = seconds_to_ns(float(t_s))
            msg.header.stamp.sec, msg.header.stamp.nanosec = split_ns(stamp_ns)
            msg.header.frame_id = "glink"
            msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (
                float(a) for a in accel)
            bag.write(rt.GLINK_IMU, serialize_message(msg), stamp_ns)
    result = analyze_bag(tmp_path / "bag")
    assert result.rms_mps2 == record.rms_mps2 and result.live_match is True
    assert result.residual.n_window == run.residual.n_window
    assert result.rail_count == record.saturation_count == 0


# -- the paper's design from its shipped files, against the code before issue 11 -------------

GOLDEN = Path(__file__).parent / "data" / "paper_batch_golden.json"
"""Digests of every part of the batch summary.json of the paper's design as the code wrote it
before arms and tasks became files (its "about" says how it was made)."""


def _digest(part: Any) -> str:
    return hashlib.sha256(json.dumps(part, allow_nan=False).encode()).hexdigest()[:20]


@pytest.mark.slow
def test_paper_design_equals_the_summary_before_issue_11_record_by_record(
        full: FullRuns) -> None:
    golden = json.loads(GOLDEN.read_text(encoding="utf-8"))
    written = json.loads(full.summary.to_json())
    assert _digest(written["settings"]) == golden["settings"]
    assert {a["arm"]: _digest(a) for a in written["arms"]} == golden["arms"]
    trials = {t["trial_id"]: _digest(t) for t in written["trials"]}
    assert list(trials) == list(golden["trials"])
    differing = [tid for tid, digest in trials.items() if digest != golden["trials"][tid]]
    assert differing == []
