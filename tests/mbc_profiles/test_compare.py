"""The comparison (issue 12): its families in the one registry, rebuilt exactly from their
parameters; designs that cannot be made as reasons; run_trials as run_trial; and
`ros2 run mbc_profiles compare` end to end on a tiny task (a short t_r, two families)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mbc_plant.arm_files import paper_arm
from mbc_profiles.comparison.cli import main
from mbc_profiles.core.compare import CANDIDATES, CompareContext, family_candidates
from mbc_profiles.core.doe import make_trial
from mbc_profiles.core.evaluate import arm_task, plant_for, run_trials
from mbc_profiles.core.families import FAMILIES, MoveTask, build_profile, parse_trial_id
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.paper_design import paper_task

SHORT = SweepSettings(t_r_s=0.5)
L363 = paper_arm("L363")
TASK = arm_task(L363, paper_task("L363"), settings=SHORT)
MOVE = TASK.move


def test_every_compared_family_is_a_registered_one() -> None:
    assert set(CANDIDATES) <= set(FAMILIES)
    assert {"M1", "M2", "M3", "ZV", "ZVD", "MZV", "EI", "EI2", "EI3", "SCURVE", "RUCKIG",
            "POLY", "CYCLOIDAL", "OPT", "OPT10", "OPT20"} <= set(CANDIDATES)


@pytest.mark.parametrize("family", ["ZVD", "EI", "EI3", "SCURVE", "RUCKIG", "POLY",
                                    "CYCLOIDAL"])
def test_candidates_rebuild_from_their_parameters_and_ids(family: str) -> None:
    """What a node does with a descriptor (family + params) and the standalone server with a
    trial id: the same profile."""
    ctx = CompareContext(settings=SHORT)
    t = np.linspace(-0.1, 1.1, 997)
    for cand in family_candidates(family, TASK, ctx):
        assert cand.trial is not None
        again = build_profile(cand.trial.family, cand.trial.params, MOVE)
        assert np.array_equal(again.omega_radps(t), cand.trial.profile.omega_radps(t))
        arm, tag, params = parse_trial_id(cand.trial.trial_id)
        assert (arm, tag) == ("L363", family)
        from_id = build_profile(tag, params, MOVE)  # ids carry 10 significant digits
        assert np.allclose(from_id.omega_radps(t), again.omega_radps(t), rtol=1e-8, atol=1e-9)
        assert float(again.theta_rad(1.0)) == pytest.approx(MOVE.theta_m_rad, rel=1e-9)


def test_designs_that_cannot_be_made_are_reasons() -> None:
    bad_zeta = build_profile("ZV", {"zeta": 1.2, "cruise_fraction": 0.0}, MOVE)
    assert not bad_zeta.feasible and "zeta = 1.2" in bad_zeta.feasibility.reason
    short = MoveTask(theta_m_rad=1.0, t_m_s=0.1, design_f1_hz=6.85)
    too_long = build_profile("EI3", {"zeta": 0.02, "cruise_fraction": 0.0}, short)
    assert not too_long.feasible and "lengthen t_m" in too_long.feasibility.reason
    assert too_long.t_m_s == 0.1
    jerk = build_profile("SCURVE", {"jerk_periods": 1.0, "cruise_fraction": 0.0}, short)
    assert not jerk.feasible and "t_j_s" in jerk.feasibility.reason
    # And the rig check turns them into infeasible runs, not errors.
    trial = make_trial("L363", "EI3", {"zeta": 0.02, "cruise_fraction": 0.0}, task=short)
    run = run_trial(trial, plant=plant_for(L363, settings=SHORT, f1_hz=6.85), settings=SHORT)
    assert not run.feasible and run.residual is None


def test_run_trials_is_run_trial_one_by_one() -> None:
    plant = plant_for(L363, settings=SHORT, f1_hz=TASK.plant_f1_hz)
    trials = [make_trial("L363", f, p, task=MOVE) for f, p in (
        ("ZVD", {"zeta": 0.02, "cruise_fraction": 0.2}), ("POLY", {}),
        ("EI3", {"zeta": 0.02, "cruise_fraction": 0.0}))]
    together = run_trials(trials, plant=plant, settings=SHORT)
    for trial, run in zip(trials, together, strict=True):
        alone = run_trial(trial, plant=plant, settings=SHORT)
        assert (alone.residual is None) == (run.residual is None)
        if alone.residual is not None and run.residual is not None:
            assert alone.residual.rms_mps2 == run.residual.rms_mps2


TINY_TASK = """task_file_version: 1
arm: L363
theta_m_deg: 60
t_m_s: 1.0
t_r_s: 0.5
design_f1_hz: 6.839
families:
  M1: {r_z: [1], zeta: [0.1], r_c: [0, 2]}
"""


def test_compare_cli_writes_its_outputs(tmp_path: Path) -> None:
    task_file = tmp_path / "tiny.yaml"
    task_file.write_text(TINY_TASK, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["--arm", "L363", "--task-file", str(task_file), "--families", "ZVD,POLY",
                 "--no-shortest", "--floor-seeds", "2", "--f1-scales", "0.8,0.9,1,1.1",
                 "--output-dir", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    arm = summary["arms"][0]
    assert arm["arm"] == "L363" and arm["t_r_s"] == 0.5
    assert [f["family"] for f in arm["families"]] == ["ZVD", "POLY"]
    assert len(arm["sensor_floor"]["rms_mps2"]) == 2
    zvd = arm["families"][0]
    best = zvd["best"]
    assert zvd["candidates"] == 4 and best["family"] == "ZVD"
    # The best is the lowest nominal RMS of the family; its curve holds the nominal plant.
    curve = best["curve"]
    nominal = curve["f1_scale"].index(1.0)
    assert curve["rms_mps2"][nominal] == best["rms_mps2"]
    assert best["reduction_percent"] == pytest.approx(
        100.0 * (1.0 - best["rms_mps2"] / arm["reference_rms_mps2"]), rel=1e-12)
    worst10 = min(r for s, r in zip(curve["f1_scale"], curve["reduction_percent"], strict=True)
                  if abs(s - 1.0) <= 0.1 + 1e-9)
    assert best["worst_percent"]["10"] == worst10
    assert math.isfinite(best["peak_command_v"]) and best["peak_motor_torque_nm"] > 0.0
    for name in ("report.html", "tables/L363-families.md", "tables/L363-families.csv",
                 "tables/L363-shortest.md", "figures/L363-robustness.png"):
        assert (out / name).is_file(), name
    assert best["trial_id"] in (out / "report.html").read_text(encoding="utf-8")


@pytest.mark.parametrize(("args", "flag"), [
    (["--families", "ZVD,BOGUS"], "--families"),
    (["--arm", "L999"], "--arm"),
    (["--floor-seeds", "0"], "--floor-seeds"),
    (["--f1-scales", "0.9,1.1"], "--f1-scales"),
])
def test_compare_cli_bad_input_exits_2_naming_the_flag(
        args: list[str], flag: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main([*args, "--output-dir", str(out)]) == 2
    assert flag in capsys.readouterr().err
    assert not out.exists()
