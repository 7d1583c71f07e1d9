"""`ros2 run mbc_profiles sweep` (python -m mbc_profiles.sweep_graph): outputs and refusals."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from ament_index_python.packages import get_package_share_directory

from mbc_daq.bag import check_bag
from mbc_daq.core.results import load_summary
from mbc_plant.arm_files import paper_arm
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.rig import Rig
from mbc_profiles.core.doe import make_trial
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.paper_design import paper_grid
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.request import SweepRequest
from tests.graph._support import REPO, node_env

EXAMPLE_ARM = Path(get_package_share_directory("mbc_plant")) / "examples" / "L420.yaml"

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _sweep(domain_id: int, *params: str, timeout_s: float = 120.0
           ) -> subprocess.CompletedProcess[str]:
    args = [sys.executable, "-m", "mbc_profiles.sweep_graph", "--ros-args"]
    for param in params:
        args += ["-p", param]
    return subprocess.run(args, env=node_env(domain_id), cwd=REPO, capture_output=True,
                          text=True, timeout=timeout_s, check=False)


def test_sweep_writes_bags_summary_and_headline(graph_domain_id: int, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    done = _sweep(graph_domain_id, "arms:=L363", "families:=M2", "m2_r_n:=[0.5, 1.0]",
                  "t_r_s:=0.3", f"output_dir:={out}", "reference:=none")
    assert done.returncode == 0, done.stderr
    summary = load_summary(out / "summary.json")
    assert summary.engine == "graph"
    assert [t.trial_id for t in summary.trials] == ["L363-M2-rn0.5", "L363-M2-rn1"]
    assert summary.settings["t_r_s"] == 0.3
    for trial in summary.trials:
        assert trial.status == "ok"
        assert trial.rms_mps2 is not None and trial.rms_mps2 > 0.0
        assert trial.bag is not None and check_bag(trial.bag).complete
        assert Path(trial.bag).parent == out
    from mbc_profiles.core.command import trial_tick_count
    n_ticks = trial_tick_count(t_m_s=1.0, t_r_s=0.3, control_rate_hz=1000.0)
    assert summary.extra["ticks_run"] == 2 * n_ticks
    assert "best M2" in done.stdout and str(out / "summary.json") in done.stdout
    assert "2/2" in done.stderr  # the progress bar
    assert summary.to_json() == (out / "summary.json").read_text()  # the file's own bytes


def test_m2_alone_runs_the_reference_and_equals_the_batch_engine(graph_domain_id: int,
                                                                   tmp_path: Path) -> None:
    """families:=M2 (issue 11 item 6): the graph runs the added reference candidates too, and
    every record (reductions against them included) is the batch engine's."""
    out = tmp_path / "m2"
    done = _sweep(graph_domain_id, "arms:=L363", "families:=M2", "m2_r_n:=[1.0]",
                  "m1_r_c:=[2.0]", "t_r_s:=0.3", f"output_dir:={out}", "report:=false")
    assert done.returncode == 0, done.stderr
    graph = load_summary(out / "summary.json")
    grid = dataclasses.replace(paper_grid("L363"), m2_r_n=(1.0,), m1_r_c=(2.0,))
    batch = run_batch_sweep(SweepRequest(arms=("L363",), families=("M2",),
                                         grids=(("L363", grid),),
                                         settings=SweepSettings(t_r_s=0.3)), sweep_id="b")
    assert [t.trial_id for t in graph.trials] == ["L363-M1-rz1-z0.1-rc2", "L363-M2-rn1"]
    assert graph.arms[0].reference_trial_id == "L363-M1-rz1-z0.1-rc2"
    for g, b in zip(graph.trials, batch.trials, strict=True):
        assert dataclasses.replace(g, bag=None) == b
    assert graph.trials[1].reduction_pct is not None


def test_unknown_parameter_exits_2_listing_the_valid_ones(graph_domain_id: int) -> None:
    done = _sweep(graph_domain_id, "bogus_param:=1", "window:=100", timeout_s=60.0)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert "unknown parameter(s) bogus_param; valid parameters: arm_file, arms," in done.stderr
    valid = done.stderr.split("valid parameters:")[1]
    for name in ("window", "jobs", "executor", "external_nodes", "on_failure"):
        assert name in valid, name


@pytest.mark.parametrize(("param", "value", "needle"), [
    ("window", 1, "window"),
    ("daq_rate_hz", 600.0, "daq_rate_hz = 600.0 is not a G-Link rate"),
    # a G-Link rate, but its 25 Hz Nyquist frequency is below the 30 Hz filter: not offered
    ("daq_rate_hz", 50.0, "out of range Min: 100.0, Max: 617.0, value: 50.0"),
    ("observe_domain", 233, "Parameter observe_domain out of range. Min: -1, Max: 232"),
    ("arms", "L363,L999", "arms: unknown arm 'L999'; known: L363, L500"),
    ("progress_every", 150, "progress_every = 150 must be ≤ window / 2"),
    ("t_r_s", -0.5, "t_r_s"),  # 0 is allowed: the task files' t_r_s
    ("t_r_s", 61.0, "t_r_s"),
    ("design_f1_hz", [6.8, 4.1, 5.0], "design_f1_hz has 3 value"),
    ("plant_f1_hz", [-1.0, 4.2], r"plant_f1_hz\[L363\] = -1.0 must be > 0 Hz"),
    ("arm_file", "no_such_arm.yaml", "arm file no_such_arm.yaml: cannot be read"),
    ("task_file", str(EXAMPLE_ARM), "task_file_version is missing"),  # an arm file
    ("m1_zeta", [0.1, 1.5], "m1_zeta value 1.5 is outside the allowed range"),
    ("jobs", 0, "parameter jobs"),
    ("jobs", 17, "parameter jobs"),
    ("executor", "multi", "executor = 'multi' is not one of drain, events, single"),
])
def test_bad_parameter_values_are_refused_naming_the_parameter(
        graph_domain_id: int, param: str, value: object, needle: str) -> None:
    from rclpy.parameter import Parameter

    from mbc_plant.ros_params import ParameterOverrideError
    from mbc_profiles.sweep_graph import SweepNode
    from tests.ros_harness import ros_test_graph

    with ros_test_graph(domain_id=graph_domain_id) as graph, \
            pytest.raises(ParameterOverrideError, match=needle.replace("(", r"\(")):
        SweepNode(context=graph.context, parameter_overrides=[Parameter(param, value=value)])


def test_observing_a_jobs_sweep_is_refused_naming_both(graph_domain_id: int) -> None:
    from rclpy.parameter import Parameter

    from mbc_plant.ros_params import ParameterOverrideError
    from mbc_profiles.sweep_graph import SweepNode
    from tests.ros_harness import ros_test_graph

    with ros_test_graph(domain_id=graph_domain_id) as graph, pytest.raises(
            ParameterOverrideError, match="jobs = 2 runs private graphs in worker processes, "
                                          "which no ROS tool can observe, but observe_domain = 5"):
        SweepNode(context=graph.context, parameter_overrides=[
            Parameter("jobs", value=2), Parameter("observe_domain", value=5)])


def test_jobs_and_executor_parameters_have_descriptors(graph_domain_id: int) -> None:
    from rclpy.parameter import Parameter

    from mbc_profiles.sweep_graph import SweepNode
    from tests.ros_harness import ros_test_graph

    with ros_test_graph(domain_id=graph_domain_id) as graph:
        node = SweepNode(context=graph.context, parameter_overrides=[
            Parameter("jobs", value=2), Parameter("executor", value="single")])
        try:
            jobs, executor = node.describe_parameters(["jobs", "executor"])
            assert (node.options.graph.jobs, node.options.graph.executor) == (2, "single")
        finally:
            node.destroy_node()
    assert jobs.read_only and (jobs.integer_range[0].from_value,
                               jobs.integer_range[0].to_value) == (1, 16)
    assert "private composed graph" in jobs.description
    assert executor.read_only and \
        "one of: drain, events, single" in executor.additional_constraints


def test_grid_parameters_override_the_paper_grid(graph_domain_id: int) -> None:
    from rclpy.parameter import Parameter

    from mbc_profiles.sweep_graph import SweepNode
    from tests.ros_harness import ros_test_graph

    with ros_test_graph(domain_id=graph_domain_id) as graph:
        node = SweepNode(context=graph.context, parameter_overrides=[
            Parameter("arms", value="L500"), Parameter("m2_r_n", value=[0.0, 2.5]),
            Parameter("families", value="M1,M2"), Parameter("m1_r_c", value=[2.0])])
        try:
            ids = [t.trial_id for t in node.options.request.trials()]
        finally:
            node.destroy_node()
    assert len(ids) == 3 * 9 * 1 + 2
    assert ids[-2:] == ["L500-M2-rn0", "L500-M2-rn2.5"]
    assert all(i.endswith("rc2") for i in ids[:-2])


def _options_from_command_line(domain_id: int, *params: str) -> Any:
    """SweepNode's options from a real command line (rcl parses the -p rules and types them:
    ``[2]`` is an INTEGER_ARRAY, ``[L363]`` a STRING_ARRAY); no sweep runs."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from mbc_profiles.sweep_graph import SweepNode

    argv = ["sweep", "--ros-args", *(a for p in params for a in ("-p", p))]
    context = Context()
    rclpy.init(args=argv, context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = SweepNode(context=context)
        try:
            return node.options
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


@pytest.mark.parametrize(("params", "arms", "families", "m1_r_z", "m2_r_n"), [
    (("m1_r_z:=[2]",), ("L363", "L500"), ("M1", "M2", "M3"), (2.0,), None),
    (("m1_r_z:=[1, 2]", "m2_r_n:=[0,3]"), ("L363", "L500"), ("M1", "M2", "M3"), (1.0, 2.0),
     (0.0, 3.0)),
    (("m1_r_z:=[1.5, 2.5]",), ("L363", "L500"), ("M1", "M2", "M3"), (1.5, 2.5), None),
    (("arms:=[L363]", "families:=[M2]"), ("L363",), ("M2",), None, None),
    (("arms:=[L500, L363]", "families:=[M3, M1]"), ("L500", "L363"), ("M3", "M1"), None, None),
    (("arms:=L363,L500", "families:=M2,M3"), ("L363", "L500"), ("M2", "M3"), None, None),
    (("arms:=L500",), ("L500",), ("M1", "M2", "M3"), None, None),
], ids=["int-array-1", "int-arrays", "double-array", "string-arrays", "string-arrays-2",
        "comma-strings", "one-string"])
def test_array_spellings_a_ros_user_types_are_accepted(
        graph_domain_id: int, params: tuple[str, ...], arms: tuple[str, ...],
        families: tuple[str, ...], m1_r_z: tuple[float, ...] | None,
        m2_r_n: tuple[float, ...] | None) -> None:
    options = _options_from_command_line(graph_domain_id, *params, "t_r_s:=2")
    request = options.request
    assert (request.arms, request.families) == (arms, families)
    assert request.settings.t_r_s == 2.0  # an integer for a double, too
    for arm in arms:
        grid = request.grid(arm)
        assert grid.m1_r_z == (m1_r_z or paper_grid(arm).m1_r_z)
        assert grid.m2_r_n == (m2_r_n or paper_grid(arm).m2_r_n)
        assert all(type(v) is float for v in grid.m1_r_z + grid.m2_r_n)


@pytest.mark.parametrize(("param", "needle"), [
    ("arms:=[L999]", "arms: unknown arm 'L999'; known: L363, L500"),
    ("families:=[M2, M4]", "parameter families = [M2, M4] names 'M4', not one of M1, M2, M3, TRAP"),
    ("arms:=[L363, '']", "parameter arms = [L363, \"\"] has an empty name"),
    ("arms:=7", "parameter arms = 7 is not a list of names; allowed: a string array"),
    ("m1_r_z:=2", "parameter m1_r_z = 2 is not an array; allowed: an array of numbers"),
    ("m1_r_z:=[true]", "parameter m1_r_z = [true] has True, not a number"),
    ("m1_r_z:=[L363]", "parameter m1_r_z = [L363] has 'L363', not a number"),
    ("m1_r_z:=[]", "parameter m1_r_z is given but empty"),
    ("m1_zeta:=[1]", "m1_zeta value 1.0 is outside the allowed range (0.0, 1.0)"),
    ("t_r_s:=[1]", "parameter t_r_s = [1] is not a number; allowed: a number, range"),
])
def test_bad_array_values_name_the_parameter_and_what_is_allowed(
        graph_domain_id: int, param: str, needle: str) -> None:
    from mbc_plant.ros_params import ParameterOverrideError

    with pytest.raises(ParameterOverrideError) as caught:
        _options_from_command_line(graph_domain_id, param)
    assert needle in str(caught.value)


def test_a_bad_array_exits_2_from_the_command_line_without_traceback(
        graph_domain_id: int) -> None:
    done = _sweep(graph_domain_id, "m1_r_z:=[true]", timeout_s=60.0)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert done.stderr.startswith("sweep: node sweep: parameter m1_r_z = [true] has True, not "
                                  "a number; allowed: an array of numbers")


def test_design_and_plant_f1_parameters_run_the_mismatch_the_batch_engine_gives(
        graph_domain_id: int, tmp_path: Path) -> None:
    """-p design_f1_hz / plant_f1_hz (issue 11 item 3): profiles designed at 6.5 Hz on a
    plant calibrated to 7.5 Hz (the defaults: 6.839 and 6.85). The graph's RMS is the batch
    engine's for a plant built here at 7.5 Hz and a move designed here at 6.5 Hz, and differs
    from the matched defaults' (so both parameters reached the trial)."""
    out = tmp_path / "sweep"
    done = _sweep(graph_domain_id, "arms:=L363", "families:=M2", "m2_r_n:=[1.0]",
                  "t_r_s:=0.5", "design_f1_hz:=[6.5]", "plant_f1_hz:=[7.5]", "reference:=none",
                  "report:=false",
                  f"output_dir:={out}")
    assert done.returncode == 0, done.stderr
    summary = load_summary(out / "summary.json")
    [record] = summary.trials
    [arm_summary] = summary.arms
    assert arm_summary.design_f1_hz == 6.5
    assert arm_summary.plant_f1_hz == pytest.approx(7.5, rel=1e-9)

    arm = paper_arm("L363")
    settings = SweepSettings(t_r_s=0.5)

    def batch_rms(*, design_f1_hz: float, plant_f1_hz: float) -> float:
        plant = PlantModel.build(arm.geometry, rig=Rig(), calibrate_f1_hz=plant_f1_hz)
        assert plant.modes.frequencies_hz[0] == pytest.approx(plant_f1_hz, rel=1e-9)
        trial = make_trial("L363", "M2", {"r_n": 1.0}, task=MoveTask(
            theta_m_rad=math.radians(60.0), t_m_s=1.0, design_f1_hz=design_f1_hz))
        residual = run_trial(trial, plant=plant, settings=settings).residual
        assert residual is not None
        return residual.rms_mps2

    assert record.rms_mps2 == batch_rms(design_f1_hz=6.5, plant_f1_hz=7.5)
    assert record.rms_mps2 != batch_rms(design_f1_hz=6.839, plant_f1_hz=6.85)
