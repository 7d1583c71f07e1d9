"""Arm and task files: the shipped paper files, a custom arm, and bad input refused (exit 2)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory

from mbc_plant.arm_files import load_arm_file, paper_arm, shipped_arms_dir
from mbc_plant.core.arm_model import arm_from_json, arm_to_json
from mbc_plant.core.definition_io import DefinitionError
from mbc_plant.core.laminate import section_properties
from mbc_plant.core.rig import ArmGeometry
from mbc_profiles import sweep_batch
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.request import request_from_files

PAPER = shipped_arms_dir() / "L363.yaml"
EXAMPLE_ARM = Path(get_package_share_directory("mbc_plant")) / "examples" / "L420.yaml"
CUSTOM_ARM = EXAMPLE_ARM.read_text(encoding="utf-8")
"""The shipped example arm (README "Your own arm"): 420 mm, (0, 45, −45, −45, 45, 0), sensor
100 mm from the tip, no calibration target."""
CUSTOM_TASK = """\
task_file_version: 1
arm: L420
theta_m_deg: 60
t_m_s: 1.2
t_r_s: 1.0
families:
  M2: {r_n: [0, 1]}
"""


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_the_shipped_arm_is_the_paper_arm_bit_for_bit() -> None:
    arm = paper_arm("L363")
    # the pre-issue-11 code's arm: ArmGeometry defaults with L = 0.363 m
    assert section_properties(arm.geometry) == section_properties(ArmGeometry(length_m=0.363))
    assert arm.geometry.sensor_inertia_inplane_kgm2 == ArmGeometry(
        length_m=0.363).sensor_inertia_inplane_kgm2
    assert arm_from_json(arm_to_json(arm)) == arm


def test_a_custom_arm_runs_in_batch_with_its_own_task(tmp_path: Path) -> None:
    request = request_from_files(arm_files=[str(_write(tmp_path, "arm.yaml", CUSTOM_ARM))],
                                 task_files=[str(_write(tmp_path, "task.yaml", CUSTOM_TASK))])
    arm = request.arm("L420")
    assert arm.geometry.sensor_position_m == pytest.approx(0.320, abs=1e-15)
    # no design_f1_hz in the task: the arm model's own first-principles mode 1
    assert request.design_f1("L420") == pytest.approx(
        request.settings.build_plant(arm).modes.frequencies_hz[0], rel=1e-12)
    summary = run_batch_sweep(request, sweep_id="custom")
    # the task runs M2 only: the reference candidates are run too (issue 11 item 6)
    assert [t.trial_id for t in summary.trials] == [
        "L420-M1-rz1-z0.1-rc0", "L420-M1-rz1-z0.1-rc2", "L420-M2-rn0", "L420-M2-rn1"]
    assert all(t.reduction_pct is not None for t in summary.trials)
    assert all(t.status == "ok" and t.length_mm == 420 for t in summary.trials)
    assert summary.settings["t_r_s"] == 1.0
    # no calibration target in the file: the plant runs first-principles
    assert summary.arms[0].plant_f1_calibrated_hz is None
    assert summary.arms[0].plant_f1_hz == summary.arms[0].plant_f1_uncalibrated_hz


@pytest.mark.parametrize(("change", "message"), [
    (("    ", "    "), None),
    (("damping: {rayleigh_alpha_per_s: 0.00171, rayleigh_beta_s: 0.00085}\n", ""),
     "damping is missing"),
    (("angle_deg: -45, thickness_m: 0.0005}\n  - {material: epoxy_glass, angle_deg: -45, "
      "thickness_m: 0.0005}", "angle_deg: -45, thickness_m: 0.0005}\n  - {material: "
      "epoxy_glass, angle_deg: -45, thickness_m: -0.001}"),
     r"plies\[3\]\.thickness_m = -0\.001 m must be > 0 m"),
    (("distance_from_tip_m: 0.100", "distance_from_tip_m: 0.500"),
     r"sensor\.distance_from_tip_m = 0\.5 m must be ≥ 0 and ≤ 0\.42 m"),
    (("length_m: 0.420\n", "length_m: 0.420\nlength_mm: 420\n"), "unknown key\\(s\\) length_mm"),
])
def test_bad_arm_files_name_the_field(tmp_path: Path, change: tuple[str, str],
                                      message: str | None) -> None:
    path = _write(tmp_path, "arm.yaml", CUSTOM_ARM.replace(*change))
    if message is None:
        assert load_arm_file(path).key == "L420"
        return
    with pytest.raises(DefinitionError, match=message):
        load_arm_file(path)


def test_a_file_that_is_not_yaml_is_refused(tmp_path: Path) -> None:
    with pytest.raises(DefinitionError, match="not a YAML file at line 2"):
        load_arm_file(_write(tmp_path, "arm.yaml", "name: [L420\n"))


def test_sweep_batch_exits_2_naming_the_field_and_writes_nothing(tmp_path: Path) -> None:
    bad = _write(tmp_path, "arm.yaml",
                 CUSTOM_ARM.replace("thickness_m: 0.0005}\n", "thickness_m: -0.001}\n", 1))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "mbc_profiles.sweep_batch", "--arm-file",
                           str(bad), "--output-dir", str(out)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert "plies[0].thickness_m = -0.001 m must be > 0 m" in proc.stderr
    assert not out.exists()


def test_the_example_arm_is_what_its_comments_say() -> None:
    arm = load_arm_file(EXAMPLE_ARM)
    g = arm.geometry
    assert (arm.key, g.length_m, g.layup_deg) == ("L420", 0.420,
                                                  (0.0, 45.0, -45.0, -45.0, 45.0, 0.0))
    assert g.sensor_offset_from_tip_m == 0.100 and arm.calibrate_f1_hz is None
    paper = paper_arm("L363")  # on the paper's drive: it can share a sweep with L363
    assert (arm.servo, arm.gearbox) == (paper.servo, paper.gearbox)


TASK_CASES = [
    pytest.param(("theta_m_deg: 60\n", ""), "theta_m_deg is missing (a number, deg)",
                 id="missing-field"),
    pytest.param(("t_m_s: 1.2\n", "t_m_s: 75\n"), "t_m_s = 75 s must be > 0 and ≤ 60 s",
                 id="out-of-range"),
    pytest.param(("  M2: {r_n: [0, 1]}\n", "  M2: {r_n: [0, -1]}\n"),
                 "families.M2.r_n[1] = -1.0 is outside the allowed range", id="grid-range"),
    pytest.param(("t_r_s: 1.0\n", "t_r_s: 1.0\nt_residual_s: 2\n"),
                 "the file: unknown key(s) t_residual_s; allowed: task_file_version, arm,",
                 id="unknown-key"),
    pytest.param(("arm: L420\n", "arm: [L420\n"),
                 "not a YAML file at line 3, column 12: expected ',' or ']'", id="not-yaml"),
    pytest.param((CUSTOM_TASK, "t_s,theta_rad\n0,0\n1,1.0472\n"),
                 "not a YAML mapping of fields (got str)", id="a-csv-file"),
]


@pytest.mark.parametrize(("change", "message"), TASK_CASES)
def test_bad_task_files_exit_2_naming_the_field_and_write_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], change: tuple[str, str],
        message: str) -> None:
    """sweep_batch's main() (what the entry point exits with), one case per kind of error."""
    assert change[0] in CUSTOM_TASK
    arm = _write(tmp_path, "arm.yaml", CUSTOM_ARM)
    task = _write(tmp_path, "task.yaml", CUSTOM_TASK.replace(*change))
    out = tmp_path / "out"
    status = sweep_batch.main(["--arm-file", str(arm), "--task-file", str(task),
                               "--output-dir", str(out)])
    stderr = capsys.readouterr().err
    assert status == 2, stderr
    assert f"sweep_batch: task file {task}: {message}" in stderr
    assert not out.exists()
