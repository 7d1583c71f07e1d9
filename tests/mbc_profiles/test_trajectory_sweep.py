"""The trajectory family through `sweep_batch` (batch engine): a trajectory file runs as each
arm's move with the reference added; bad input exits 2 naming the field, nothing written."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mbc_daq.core.results import load_summary
from mbc_plant.cli_args import EXIT_USAGE
from mbc_profiles import sweep_batch
from mbc_profiles.core.doe import Trial
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.profiles import modification_3, trapezoid
from mbc_profiles.core.trajectory import position_samples, trajectory_profile
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.sweep.request import trajectory_trial_id
from tests.paper import arm_case

THETA_M = math.radians(60.0)
M3 = modification_3(theta_m_rad=THETA_M, t_m_s=1.0, f1_hz=6.839, r_z=1.0, zeta=0.1)
T = np.arange(1001) / 1000.0


def _csv(path: Path, t: np.ndarray, theta: np.ndarray) -> Path:
    path.write_text("t_s,theta_rad\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(
        t, theta, strict=True)))
    return path


def test_a_trajectory_file_runs_against_the_added_reference(tmp_path: Path) -> None:
    move = _csv(tmp_path / "m3.csv", T, M3.theta_rad(T))
    out = tmp_path / "sweep"
    code = sweep_batch.main(["--arms", "L363", "--families", "trajectory", "--trajectory",
                             str(move), "--t-r", "0.5", "--no-report", "--output-dir", str(out)])
    assert code == 0
    summary = load_summary(out / "summary.json")
    samples = position_samples(T, M3.theta_rad(T), source=str(move))
    traj_id = trajectory_trial_id("L363", samples)
    assert [t.trial_id for t in summary.trials] == [
        "L363-M1-rz1-z0.1-rc0", "L363-M1-rz1-z0.1-rc2", traj_id]
    row = summary.trials[-1]
    assert row.family == "trajectory" and row.params["n_samples"] == 1001.0
    assert row.t_a_s is None and row.status == "ok" and row.reduction_pct is not None
    # the CLI's trial is the core's: the same RMS, bit for bit
    settings = SweepSettings(t_r_s=0.5)
    profile = trajectory_profile(samples, theta_m_rad=THETA_M, t_m_s=1.0,
                                 control_rate_hz=1000.0)
    task = MoveTask(theta_m_rad=THETA_M, t_m_s=1.0, design_f1_hz=6.839)
    trial = Trial(trial_id=traj_id, arm_key="L363", family="trajectory", params={}, task=task,
                  profile=profile)
    run = run_trial(trial, plant=settings.build_plant(arm_case("L363").model), settings=settings)
    assert run.residual is not None and row.rms_mps2 == run.residual.rms_mps2


def _refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], move: Path,
             *extra: str) -> str:
    out = tmp_path / "never"
    code = sweep_batch.main(["--arms", "L363", "--families", "trajectory", "--trajectory",
                             str(move), "--no-report", "--output-dir", str(out), *extra])
    assert code == EXIT_USAGE
    assert not out.exists()  # nothing written
    return " ".join(capsys.readouterr().err.split())


def test_bad_trajectories_exit_2_naming_the_problem(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    truncated = _csv(tmp_path / "truncated.csv", T[:800], M3.theta_rad(T[:800]))
    err = _refused(tmp_path, capsys, truncated)
    assert f"L363: {truncated} does not end at rest: ω = 0.8627 rad/s at its last sample" in err
    short = _csv(tmp_path / "short.csv", T, M3.theta_rad(T) * 55.0 / 60.0)
    err = _refused(tmp_path, capsys, short)
    assert f"L363: {short} ends at θ = 0.959931 rad (55°), 5° short of the task's θ_m" in err
    fast_design = trapezoid(theta_m_rad=THETA_M, t_a_s=0.15, t_c_s=0.0, t_d_s=0.15)
    fast = _csv(tmp_path / "fast.csv", T, fast_design.theta_rad(T))
    err = _refused(tmp_path, capsys, fast)
    assert f"the trajectory {fast} cannot run on the rig: L363: peak command " in err
    assert "V exceeds +9.995 V (the myRIO output range)" in err
    unsorted = tmp_path / "unsorted.csv"
    unsorted.write_text("t_s,theta_rad\n0,0\n0.5,0.5\n0.25,0.7\n1,1.0471975511965976\n")
    err = _refused(tmp_path, capsys, unsorted)
    assert f"{unsorted}: t_s is not strictly increasing: t_s[2] = 0.25 ≤ t_s[1] = 0.5" in err
    text = tmp_path / "move.txt"
    text.write_text("t_s,theta_rad\n0,0\n")
    err = _refused(tmp_path, capsys, text)
    assert f"{text}: not a trajectory file (.txt): give a CSV (.csv), a YAML" in err
    err = _refused(tmp_path, capsys, tmp_path / "absent.yaml")
    assert "absent.yaml: no such file" in err


def test_trajectory_family_and_file_go_together(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    code = sweep_batch.main(["--arms", "L363", "--families", "trajectory", "--no-report",
                             "--output-dir", str(tmp_path / "x")])
    assert code == EXIT_USAGE and not (tmp_path / "x").exists()
    assert "families names trajectory but no trajectory is given" in capsys.readouterr().err
