"""Issue 12 in the sweep: the new families' grids from a task file, plant variants with the
designs held fixed (each judged against the reference run on its own plant), the sensor
floor's "within noise" note and the report's mismatch map."""

from __future__ import annotations

from pathlib import Path

import pytest

from mbc_daq.report.mismatch import mismatch_curves
from mbc_profiles.core.task import TaskError, task_from_text
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.request import request_from_files
from mbc_profiles.sweep_batch import main as sweep_batch_main

TASK = """task_file_version: 1
arm: L363
theta_m_deg: 60
t_m_s: 1.0
design_f1_hz: 6.839
families:
  ZVD: {zeta: [0.0183], cruise_fraction: [0, 0.2]}
  POLY: {}
"""


def test_task_files_give_the_new_families_grids() -> None:
    task = task_from_text(TASK, source="t.yaml")
    assert task.families == ("ZVD", "POLY")
    assert task.grid.zvd_zeta == (0.0183,) and task.grid.zvd_cruise_fraction == (0.0, 0.2)
    with pytest.raises(TaskError, match=r"families.ZVD.cruise_fraction\[0\] = 1.0 is outside"):
        task_from_text(TASK.replace("[0, 0.2]", "[1.0]"), source="t.yaml")


def test_variants_hold_the_designs_and_are_judged_on_their_own_plant() -> None:
    request = request_from_files(
        arms=["L363"], families=["ZVD"], base=SweepSettings(t_r_s=0.5),
        grid_overrides={"zvd_zeta": (0.0183,), "zvd_cruise_fraction": (0.2,),
                        "m1_r_c": (0.0,)},
        plant_f1_scales=[0.9, 1.0, 1.1])
    summary = run_batch_sweep(request, sweep_id="v")
    ids = [t.trial_id for t in summary.trials]
    assert ids == [f"{arm}-{t}" for arm in ("L363", "L363_f90", "L363_f110")
                   for t in ("M1-rz1-z0.1-rc0", "ZVD-z0.0183-c0.2", "REST")]
    by_id = {t.trial_id: t for t in summary.trials}
    for arm, scale in (("L363", 1.0), ("L363_f90", 0.9), ("L363_f110", 1.1)):
        info = summary.arm(arm)
        assert info.design_f1_hz == 6.839
        assert info.plant_f1_hz == pytest.approx(6.85 * scale, rel=1e-6)
        zvd = by_id[f"{arm}-ZVD-z0.0183-c0.2"]
        assert zvd.params == by_id["L363-ZVD-z0.0183-c0.2"].params
        assert info.reference_rms_mps2 is not None and zvd.rms_mps2 is not None
        assert zvd.reduction_pct == pytest.approx(
            100.0 * (1.0 - zvd.rms_mps2 / info.reference_rms_mps2), rel=1e-12)
        floor = by_id[f"{arm}-REST"]
        assert floor.rms_mps2 is not None and not floor.comparable
        assert ("within noise" in zvd.note) == (zvd.rms_mps2 < 2.0 * floor.rms_mps2)
    assert summary.extra["plant_variants"]["L363_f90"] == {
        "arm": "L363", "f1_scale": 0.9, "damping_scale": 1.0}
    # The mismatch map: the nominal-best ZVD design on each plant, at plant f1 / design f1.
    zvd_curve = next(c for c in mismatch_curves(summary, "L363") if c.family == "ZVD")
    assert [p.arm for p in zvd_curve.points] == ["L363_f90", "L363", "L363_f110"]
    assert [p.record.trial_id for p in zvd_curve.points] == [
        f"{a}-ZVD-z0.0183-c0.2" for a in ("L363_f90", "L363", "L363_f110")]
    assert zvd_curve.points[0].ratio == pytest.approx(0.9 * 6.85 / 6.839, rel=1e-6)


@pytest.mark.parametrize(("args", "needle"), [
    (["--plant-f1-scales", "0.1,1"], "f1_scale = 0.1 is outside the allowed range [0.2, 5]"),
    (["--plant-f1-scales", "0.9,0.9"], "plant_f1_scales [0.9, 0.9] repeats a scale"),
    (["--plant-f1-scales", "0.9", "--uncalibrated"], "need calibrate_plant true"),
])
def test_bad_plant_scales_exit_2_writing_nothing(args: list[str], needle: str, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert sweep_batch_main(["--arms", "L363", "--families", "ZVD", *args,
                             "--output-dir", str(out)]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()
