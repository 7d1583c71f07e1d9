"""Resume and the arm and task files (issue 11): a sweep directory is resumed only by the same
definitions; a changed file is refused naming exactly the fields that changed.

The previous run is the batch summary of the request labelled as a graph sweep's, with the
request identity the graph sweep keeps in summary.extra (as tests/mbc_profiles/
test_resume_summary_metrics.py does); tests/graph/test_own_arm.py refuses a changed file at
the command line after a real graph sweep.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from ament_index_python.packages import get_package_share_directory

from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.request import SweepRequest, request_from_files
from mbc_profiles.sweep.resume import ResumeMismatchError, load_resume_state, request_identity

ARM = (Path(get_package_share_directory("mbc_plant")) / "examples" / "L420.yaml").read_text(
    encoding="utf-8")
TASK = (Path(get_package_share_directory("mbc_profiles")) / "examples" / "L420.yaml"
        ).read_text(encoding="utf-8")


def _request(tmp_path: Path, arm: str, task: str) -> SweepRequest:
    (tmp_path / "arm.yaml").write_text(arm, encoding="utf-8")
    (tmp_path / "task.yaml").write_text(task, encoding="utf-8")
    return request_from_files(arm_files=[str(tmp_path / "arm.yaml")],
                              task_files=[str(tmp_path / "task.yaml")], families=["M2"],
                              t_r_s=0.2)


def _previous_run(out: Path, request: SweepRequest) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(run_batch_sweep(request, sweep_id="before").to_json())
    data["engine"] = "graph"
    data["extra"] = {"request": request_identity(request)}
    out.mkdir()
    (out / "summary.json").write_text(json.dumps(data), encoding="utf-8")
    return data


def test_the_same_files_resume(tmp_path: Path) -> None:
    request = _request(tmp_path, ARM, TASK)
    data = _previous_run(tmp_path / "out", request)
    state = load_resume_state(tmp_path / "out", _request(tmp_path, ARM, TASK),
                              software=data["software"])
    assert state is not None and state.sweep_id == "before"


@pytest.mark.parametrize(("arm_change", "task_change", "named"), [
    (("length_m: 0.420", "length_m: 0.430"), None,
     ["arm_definition L420.length_m: 0.42 there, 0.43 now"]),
    (("angle_deg: 45, thickness_m: 0.0005}\n  - {material: epoxy_glass, angle_deg: -45",
      "angle_deg: 30, thickness_m: 0.0005}\n  - {material: epoxy_glass, angle_deg: -45"),
     ("theta_m_deg: 60", "theta_m_deg: 50"),
     ["arm_definition L420.plies[1].angle_deg: 45.0 there, 30.0 now",
      "task_definition L420.theta_m_deg: 60.0 there, 50.0 now"]),
    (None, ("reference: {family: M1, r_z: 1, zeta: 0.1}",
            "reference: {family: M1, r_z: 1, zeta: 0.2}"),
     ["task_definition L420.reference.zeta: 0.1 there, 0.2 now"]),
])
def test_a_changed_file_is_refused_naming_the_changed_fields(
        tmp_path: Path, arm_change: tuple[str, str] | None,
        task_change: tuple[str, str] | None, named: list[str]) -> None:
    data = _previous_run(tmp_path / "out", _request(tmp_path, ARM, TASK))
    before = (tmp_path / "out" / "summary.json").read_bytes()
    for change, text in ((arm_change, ARM), (task_change, TASK)):
        assert change is None or text.count(change[0]) == 1
    changed = _request(tmp_path, ARM.replace(*arm_change) if arm_change else ARM,
                       TASK.replace(*task_change) if task_change else TASK)
    with pytest.raises(ResumeMismatchError) as refused:
        load_resume_state(tmp_path / "out", changed, software=data["software"])
    message = str(refused.value)
    # exactly the changed fields, and nothing else (design f1 follows the arm's own mode 1
    # when the arm changes, and is named too: it is part of the request)
    listed = message.split("cannot be resumed: ", 1)[1].rsplit(". Use the same", 1)[0]
    differences = listed.split("; ")
    assert [d for d in differences if "_definition " in d] == named
    assert all(d.startswith("design_f1_hz: ") for d in differences if "_definition " not in d)
    assert (tmp_path / "out" / "summary.json").read_bytes() == before
