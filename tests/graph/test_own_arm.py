"""Your own arm (issue 11): the README's "Your own arm" lines, run as they stand.

In a scratch directory, the block copies the shipped example arm (420 mm, lay-up
(0, 45, −45, −45, 45, 0), sensor 100 mm from the tip) and its task, sweeps them in batch and
through the graph with ``jobs:=2`` (bags and a report), and re-analyses one bag. Then: the
graph's records equal the batch engine's trial by trial, each bag's descriptor carries the
arm and task files' definitions, the sweep line run again after an edit of the arm file is
refused (exit 2) naming the changed field with nothing written, and ``analyze`` of the bag
alone (the arm and task files deleted first) prints the record's RMS exactly.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from mbc_daq.core.results import STATUS_OK, load_summary
from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import load_arm_file
from mbc_plant.core.arm_model import arm_to_json
from mbc_plant.trial_descriptor import descriptor_from_status
from mbc_profiles.core.task import task_to_mapping
from mbc_profiles.task_files import load_task_file
from tests.foundation.doc_blocks import DocCommand, copy_source, is_plain_copy, section_commands
from tests.graph._support import REPO, decoded

pytestmark = [pytest.mark.ros, pytest.mark.slow]

README_SECTION = "## Your own arm"
RMS_LINE = re.compile(r"^residual RMS: (\S+) m/s²$", flags=re.M)


def _run(command: DocCommand, workdir: Path, env: dict[str, str], *, status: int = 0
         ) -> subprocess.CompletedProcess[str] | None:
    """One README command in workdir (a cp, or a `.venv/bin/ros2 run` that must exit with
    status); the finished process (None for a cp)."""
    argv = list(command.argv)
    if is_plain_copy(argv):
        shutil.copyfile(copy_source(command, argv[1], workdir), workdir / argv[2])
        return None
    assert argv[0] == ".venv/bin/ros2" and argv[1] == "run", command
    done = subprocess.run([str(REPO / ".venv" / "bin" / "ros2"), *argv[1:]], cwd=workdir,
                          env=env, capture_output=True, text=True, timeout=300, check=False,
                          stdin=subprocess.DEVNULL)
    assert done.returncode == status, f"{command}\nexit {done.returncode}\n{done.stderr[-3000:]}"
    return done


def test_the_readme_own_arm_lines_run_and_the_graph_equals_batch(
        tmp_path: Path, graph_domain_id: int) -> None:
    commands = section_commands(REPO / "README.md", README_SECTION)
    programs = [c.argv[3] if c.argv[0].endswith("ros2") else c.argv[0] for c in commands]
    assert programs == ["cp", "cp", "sweep_batch", "sweep", "analyze"], programs
    sweep_argv = commands[3].argv
    assert "jobs:=2" in sweep_argv
    batch_dir = tmp_path / commands[2].argv[commands[2].argv.index("--output-dir") + 1]
    graph_dir = tmp_path / next(a.split(":=", 1)[1] for a in sweep_argv
                                if a.startswith("output_dir:="))
    env = {**os.environ, "ROS_DOMAIN_ID": str(graph_domain_id)}
    for command in commands[:4]:
        _run(command, tmp_path, env)
    arm = load_arm_file(tmp_path / "my_arm.yaml")
    task = load_task_file(tmp_path / "my_task.yaml")
    assert (arm.key, arm.length_mm, arm.geometry.layup_deg) == (
        "L420", 420, (0.0, 45.0, -45.0, -45.0, 45.0, 0.0))
    assert arm.geometry.sensor_offset_from_tip_m == 0.100

    batch, graph = load_summary(batch_dir / "summary.json"), load_summary(
        graph_dir / "summary.json")
    assert graph.engine == "graph" and batch.engine == "batch"
    assert [t.trial_id for t in graph.trials] == [
        "L420-M1-rz1-z0.1-rc0", "L420-M1-rz1-z0.1-rc2", "L420-M2-rn1", "L420-M2-rn2"]
    assert all(t.status == STATUS_OK for t in graph.trials)
    for g, b in zip(graph.trials, batch.trials, strict=True):  # trial by trial, every field
        assert dataclasses.replace(g, bag=None) == b, g.trial_id
        assert g.rms_mps2 == b.rms_mps2
    assert graph.arms == batch.arms
    assert (graph_dir / "report.html").is_file() and (batch_dir / "report.html").is_file()
    assert "L420-M2-rn1" in (graph_dir / "report.html").read_text(encoding="utf-8")

    for record in graph.trials:  # every bag carries the files' whole definitions
        assert record.bag == f"{graph_dir.name}/{record.trial_id}"  # as output_dir names it
        [trial_msg] = decoded(tmp_path / record.bag, rt.TRIAL)
        descriptor = descriptor_from_status(trial_msg)
        assert descriptor.arm_definition == arm_to_json(arm)
        assert descriptor.arm_model == arm
        assert json.loads(descriptor.task_definition) == json.loads(
            json.dumps(task_to_mapping(task)))

    # the same sweep line after an edit of the arm file: resume refuses it, naming the field
    arm_file = tmp_path / "my_arm.yaml"
    arm_file.write_text(arm_file.read_text(encoding="utf-8").replace(
        "length_m: 0.420", "length_m: 0.430"), encoding="utf-8")
    before = {p: p.stat().st_mtime_ns for p in graph_dir.rglob("*")}
    refused = _run(commands[3], tmp_path, env, status=2)
    assert refused is not None
    assert "arm_definition L420.length_m: 0.42 there, 0.43 now" in refused.stderr
    assert {p: p.stat().st_mtime_ns for p in graph_dir.rglob("*")} == before

    arm_file.unlink()  # the bag alone: no arm or task file left
    (tmp_path / "my_task.yaml").unlink()
    analyze = commands[4]
    bag_name = Path(analyze.argv[-1]).name
    done = _run(analyze, tmp_path, env)
    assert done is not None
    [rms_text] = RMS_LINE.findall(done.stdout)
    [record] = [t for t in graph.trials if t.trial_id == bag_name]
    assert float(rms_text) == record.rms_mps2
