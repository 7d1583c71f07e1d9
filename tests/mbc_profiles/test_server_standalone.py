"""mbc_profiles.server_standalone.standalone_request: the one trial `ros2 run mbc_profiles
server` runs, any family of the registry, a trajectory from its file (issue 11)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mbc_profiles.server_params import StandaloneJob
from mbc_profiles.server_standalone import standalone_request
from mbc_profiles.sweep.request import request_from_files
from mbc_profiles.trajectory_io.load import TrajectorySource, load_trajectory

REPO = Path(__file__).resolve().parents[2]
MOVE = REPO / "docs" / "examples" / "L363-M3-rz1-z0.1_omega.csv"


def _job(trial_id: str, trajectory: str = "") -> StandaloneJob:
    return StandaloneJob(trial_id=trial_id, arm_file="", task_file="", output_dir="out",
                         t_r_s=0.5, noise_seed=0, trajectory=trajectory)


def test_a_trajectory_trial_is_the_sweeps_trial_of_that_file() -> None:
    samples = load_trajectory(TrajectorySource(path=MOVE))
    sweep = request_from_files(arms=["L363"], families=["trajectory"], trajectory=samples,
                               t_r_s=0.5)
    want = sweep.trials()[-1]
    for trial_id in ("L363-trajectory", want.trial_id):
        request, trial = standalone_request(_job(trial_id, str(MOVE)))
        assert (trial.trial_id, trial.profile, trial.definition) == (
            want.trial_id, want.profile, want.definition)
        assert request.reference_rules() == sweep.reference_rules()


@pytest.mark.parametrize(("trial_id", "trajectory", "needle"), [
    ("L363-trajectory-0123456789", str(MOVE), "names another trajectory than the file"),
    ("L363-trajectory", "", "is defined by data: give its file, -p trajectory:=FILE"),
    ("L363-M2-rn1", str(MOVE), "is built from its parameters: leave trajectory empty"),
])
def test_a_trajectory_that_does_not_fit_the_trial_id_is_refused(
        trial_id: str, trajectory: str, needle: str) -> None:
    with pytest.raises(ValueError, match=needle.replace("(", r"\(")):
        standalone_request(_job(trial_id, trajectory))
