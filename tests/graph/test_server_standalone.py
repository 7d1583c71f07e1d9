"""`ros2 run mbc_profiles server` (issue 11 item 5): the profile server alone runs any trial the
descriptor describes, against plant, glink and analyzer running as separate processes.

One trial of the example arm of one's own (arm and task files), off its task's grid, against
the three node processes: its RMS equals the batch engine's for the trial built here from
the arm, the move and the design frequency, and its bag carries the arm's definition. The
server's trial for a paper arm off its grid (L363 M2 r_n = 1.25; the grid steps by 0.5) is
the batch engine's trial, and a trial id of another arm than the file's is refused: checked
without the graph (one graph run costs ≈ 15 s here).
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory

from mbc_daq.bag import check_bag
from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import load_arm_file, paper_arm
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.rig import Rig
from mbc_plant.trial_descriptor import descriptor_from_status
from mbc_profiles.core.doe import make_trial
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.server_params import StandaloneJob
from mbc_profiles.server_standalone import standalone_request
from tests.graph._support import REPO, NodeProcesses, decoded, node_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]

T_R_S = 0.5
RESULT = re.compile(r"^(\S+): ok: RMS (\S+) m/s², bag (\S+)$", flags=re.M)


def _server(domain_id: int, *params: str) -> subprocess.CompletedProcess[str]:
    args = [sys.executable, "-m", "mbc_profiles.server_standalone", "--ros-args"]
    for param in (*params, f"t_r_s:={T_R_S}", "trial_timeout_s:=30.0"):
        args += ["-p", param]
    return subprocess.run(args, env=node_env(domain_id), cwd=REPO, capture_output=True,
                          text=True, timeout=120, check=False)


def _batch_rms(arm: ArmModel, family: str, params: dict[str, float], *, theta_m_deg: float,
               t_m_s: float, design_f1_hz: float | None) -> float:
    """The trial through the batch engine, built here: the arm's plant (calibrated to its
    file's target, if any) and the move designed at design_f1_hz (None: the arm model's own
    first-principles mode 1)."""
    plant = PlantModel.build(arm.geometry, rig=Rig(), calibrate_f1_hz=arm.calibrate_f1_hz)
    f1 = design_f1_hz if design_f1_hz is not None else PlantModel.build(
        arm.geometry, rig=Rig()).modes.frequencies_hz[0]
    trial = make_trial(arm.key, family, params, task=MoveTask(
        theta_m_rad=math.radians(theta_m_deg), t_m_s=t_m_s, design_f1_hz=f1))
    residual = run_trial(trial, plant=plant, settings=SweepSettings(t_r_s=T_R_S)).residual
    assert residual is not None
    return residual.rms_mps2


def test_the_server_alone_runs_an_off_grid_trial_of_a_custom_arm(
        public_domain_id: int, tmp_path: Path) -> None:
    examples = {pkg: Path(get_package_share_directory(pkg)) / "examples" / "L420.yaml"
                for pkg in ("mbc_plant", "mbc_profiles")}
    custom = load_arm_file(examples["mbc_plant"])
    # off the example task's grid (M1 r_z 1, ζ 0.1): an off-grid trial of an arm of one's own
    # (the paper's arm off its grid: test_a_paper_trial_off_its_grid_is_the_batch_trial)
    cases: list[tuple[tuple[str, ...], ArmModel, float]] = [
        ((f"arm_file:={examples['mbc_plant']}", f"task_file:={examples['mbc_profiles']}",
          "trial_id:=L420-M1-rz1.5-z0.15-rc0"), custom,
         _batch_rms(custom, "M1", {"r_z": 1.5, "zeta": 0.15, "r_c": 0.0}, theta_m_deg=60.0,
                    t_m_s=1.0, design_f1_hz=None)),
    ]
    nodes = NodeProcesses(public_domain_id, log_dir=tmp_path)
    try:
        for params, arm, expected_rms in cases:
            done = _server(public_domain_id, *params, f"output_dir:={tmp_path / 'bags'}")
            logs = {name: nodes.log(name)[-1500:] for name in nodes}
            assert done.returncode == 0, (done.stdout, done.stderr, logs)
            [(trial_id, rms_text, bag)] = RESULT.findall(done.stdout)
            assert trial_id == params[-1].split(":=")[1]
            assert check_bag(bag).complete
            [trial_msg] = decoded(bag, rt.TRIAL)
            assert descriptor_from_status(trial_msg).arm_model == arm
            assert float(rms_text) == expected_rms, trial_id
    finally:
        nodes.close()


def _job(trial_id: str, *, arm_file: str = "", task_file: str = "") -> StandaloneJob:
    return StandaloneJob(trial_id=trial_id, arm_file=arm_file, task_file=task_file,
                         output_dir="unused", t_r_s=T_R_S, noise_seed=0)


def test_a_paper_trial_off_its_grid_is_the_batch_trial() -> None:
    request, trial = standalone_request(_job("L363-M2-rn1.25"))
    assert 1.25 not in request.grid("L363").m2_r_n
    assert (trial.trial_id, trial.family, dict(trial.params)) == (
        "L363-M2-rn1.25", "M2", {"r_n": 1.25})
    arm = paper_arm("L363")
    assert request.arm("L363") == arm
    assert trial.task == MoveTask(theta_m_rad=math.radians(60.0), t_m_s=1.0,
                                  design_f1_hz=6.839)
    plant = request.settings.build_plant(arm)
    assert run_trial(trial, plant=plant, settings=request.settings).residual == run_trial(
        make_trial("L363", "M2", {"r_n": 1.25}, task=trial.task),
        plant=PlantModel.build(arm.geometry, rig=Rig(), calibrate_f1_hz=6.85),
        settings=SweepSettings(t_r_s=T_R_S)).residual


def test_a_trial_of_another_arm_than_the_file_is_refused() -> None:
    example = Path(get_package_share_directory("mbc_plant")) / "examples" / "L420.yaml"
    with pytest.raises(ValueError, match="trial_id 'L363-M2-rn1' is of arm L363, but the arm "
                                         "file names L420"):
        standalone_request(_job("L363-M2-rn1", arm_file=str(example)))
