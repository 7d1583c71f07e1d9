"""`ros2 run mbc_profiles sweep`: the design of experiments through the ROS 2 node graph.

The ``sweep`` node declares the sweep's parameters (``--ros-args -p name:=value`` or
``--params-file share/mbc_profiles/config/sweep.yaml``), runs every trial through the composed
graph (server, plant, glink, analyzer on one EventsExecutor, or ``executor:=single``; or, with
``external_nodes``, only the server here and the other three as separate processes; or, with
``jobs:=N``, N local worker processes each composing the graph privately; or, with
``cluster:=tcp://host:8786``, the workers of a Dask cluster, each composing it privately:
trials merged in design order, results and bags the same as ``jobs:=1``; the options are
mbc_profiles.sweep.options), and writes one bag per
trial plus ``summary.json`` (docs/RESULTS.md) under ``bags/<sweep-id>/`` with a
``bags/latest`` link, or under ``output_dir``. A progress bar shows trials done, the current
trial and the time elapsed/remaining; at the end it prints the headline and where the results
are.

The composed graph is private (mbc_plant.private_graph): no DDS discovery, so nothing outside
the sweep can reach its topics and it reaches nothing outside, whatever ROS domains other
nodes use. ``observe_domain:=N`` (jobs:=1, no cluster) and ``external_nodes`` opt in to a
public graph.

Exit status: 0 when every trial ran or was infeasible, 1 when some trial failed (the summary
is written all the same and says why; with ``-p on_failure:=stop`` the sweep ends at the first
failed trial, the rest listed as missing), 2 for invalid parameters, an output_dir that cannot be
written or lacks disk space, an output_dir holding another request's sweep, or a Dask cluster
that cannot run the sweep (mbc_profiles.sweep.cluster says what is checked); 130 when
interrupted (Ctrl-C or SIGTERM: the trial in progress is dropped with its bag, the summary of
the trials done is written, the rest listed as missing).

The same command on the same ``output_dir`` resumes (mbc_profiles.sweep.resume): verified
trials are kept, the rest run. summary.json is rewritten after every trial, so ``kill -9``
loses at most the trial in progress.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.node import Node

from mbc_daq.core.glink import (
    DEFAULT_NOISE_RMS_MG,
    DEFAULT_SAMPLE_RATE_HZ,
    GLinkConfig,
)
from mbc_daq.core.results import (
    STATUS_FAILED,
    SummaryEncoder,
    SweepSummary,
    write_json_atomic,
)
from mbc_plant import rig_topics as rt
from mbc_plant.core.rig import Rig
from mbc_plant.private_graph import PrivateGraphError, init_context
from mbc_plant.rig_node import rig_node_kwargs, startup_line
from mbc_plant.ros_main import EXIT_INTERRUPTED, Executable, run_main
from mbc_plant.ros_params import (
    ParameterOverrideError,
    ParamKind,
    ParamSpec,
    declare_all,
    reject_undeclared_overrides,
)
from mbc_profiles.core.doe import GRID_BOUNDS
from mbc_profiles.core.trajectory import TrajectorySamples
from mbc_profiles.core.trial import SWEEP_SAMPLE_RATES_HZ, SweepSettings
from mbc_profiles.server_params import NOISE_SEED, T_R_S, TRAJECTORY_JOINT, TRAJECTORY_TOPIC
from mbc_profiles.sweep.console import headline, resume_command, trial_progress
from mbc_profiles.sweep.errors import ClusterError, GraphSweepOptionsError
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import OPTION_PARAMETERS, GraphSweepOptions
from mbc_profiles.sweep.output import (
    DEFAULT_OUTPUT_ROOT,
    new_sweep_id,
    software_versions,
    update_latest_link,
)
from mbc_profiles.sweep.request import (
    KNOWN_FAMILIES,
    REFERENCE_AUTO,
    SweepRequest,
    SweepRequestError,
    request_from_files,
)
from mbc_profiles.sweep.resume import (
    SUMMARY_NAME,
    OutputDirError,
    ResumeMismatchError,
    check_output_dir,
    estimated_bag_bytes,
    load_resume_state,
)
from mbc_profiles.trajectory_io.load import TrajectorySource, load_trajectory

ARM_FILE = ParamSpec(
    name="arm_file", default=(), kind=ParamKind.NAMES,
    description="Arm file(s) (docs/ARM_AND_TASK_FILES.md): one path or a list [a.yaml, "
                "b.yaml] of arms on one drive; empty = the paper's shipped arms L363, L500.")
TASK_FILE = ParamSpec(
    name="task_file", default=(), kind=ParamKind.NAMES,
    description="Task file(s), one per arm of your own (a shipped arm without one keeps its "
                "shipped task); empty = the shipped tasks.")
ARMS_PARAM = ParamSpec(
    name="arms", default=(), kind=ParamKind.NAMES,
    description="The arms to run, by name; empty = every arm of the arm files.")
FAMILIES = ParamSpec(
    name="families", default=(), kind=ParamKind.NAMES, choices=KNOWN_FAMILIES,
    description="The profile families to run (Modification-1/2/3; TRAP: the plain trapezoid "
                "over the grids trap_t_a_s x trap_t_c_s x trap_t_d_s; the shapers ZV, ZVD, MZV, "
                "EI, EI2, EI3 over <tag>_zeta x <tag>_cruise_fraction (EI: x ei_tolerance); "
                "SCURVE over scurve_jerk_periods x scurve_cruise_fraction; POLY, CYCLOIDAL; "
                "REST, the no-motion trial, added with any of those; trajectory: the file of "
                "the trajectory parameter, once per arm); empty = each task's.")
TRAJECTORY = ParamSpec(
    name="trajectory", default="",
    description="The trajectory family's file (docs/TRAJECTORIES.md): a CSV (t_s,theta_rad or "
                "t_s,omega_radps ...), a YAML list of samples or JointTrajectory, or a rosbag2 "
                "bag directory with a JointTrajectory topic; with families:=[...,trajectory].")
REFERENCE = ParamSpec(
    name="reference", default=(REFERENCE_AUTO,), kind=ParamKind.NAMES,
    description="The reference of the reductions: auto = Modification-1 r_z = 1, zeta = 0.1 "
                "(the larger RMS over r_c), run even when families or grids leave it out; "
                "none = no reference (tables rank by RMS); or trial ids of the design, one "
                "per arm.")
DESIGN_F1_HZ = ParamSpec(
    name="design_f1_hz", default=None, kind=ParamKind.DOUBLES,
    constraints="one value > 0 per arm run, in order",
    description="Profile design frequency f1 (Hz) per arm; unset = the task's design_f1_hz "
                "(the paper's: Table 2 simulated), else the arm model's own mode 1.")
PLANT_F1_HZ = ParamSpec(
    name="plant_f1_hz", default=None, kind=ParamKind.DOUBLES,
    constraints="one value > 0 per arm run, in order",
    description="Plant mode-1 calibration target (Hz) per arm; unset = the arm file's "
                "calibration.mode1_target_hz (the paper's: Table 2 measured).")
PLANT_F1_SCALES = ParamSpec(
    name="plant_f1_scales", default=None, kind=ParamKind.DOUBLES,
    constraints="each in [0.2, 5], no repeats",
    description="Robustness: plant f1 / the nominal plant's f1; every arm also runs its designs, "
                "held fixed, on each scaled plant, as arm <arm>_f<percent> (e.g. L363_f90); "
                "unset = [1], the nominal plant only (docs/COMPARE.md).")
PLANT_DAMPING_SCALES = ParamSpec(
    name="plant_damping_scales", default=None, kind=ParamKind.DOUBLES,
    constraints="each in [0.2, 5], no repeats",
    description="Robustness: scales of the plant's modal damping, arms <arm>_d<percent>; with "
                "plant_f1_scales every combination; unset = [1].")
SWEEP_T_R_S = dataclasses.replace(
    T_R_S, default=0.0, float_range=(0.0, 60.0),
    description="Residual time t_r (s) after the motion, the window of the residual RMS; one "
                "value for every trial; 0 = the task files' t_r_s (3 s for the paper's).")
CONTROL_RATE_HZ = ParamSpec(
    name="control_rate_hz", default=Rig().control_rate_hz, float_range=(1.0, 1000.0),
    constraints="the speed-loop rate must be a multiple of it",
    description="myRIO control rate f_c (Hz).")
DAQ_RATE_HZ = ParamSpec(
    name="daq_rate_hz", default=DEFAULT_SAMPLE_RATE_HZ,
    float_range=(min(SWEEP_SAMPLE_RATES_HZ), max(SWEEP_SAMPLE_RATES_HZ)),
    constraints="one of " + ", ".join(f"{r:g}" for r in SWEEP_SAMPLE_RATES_HZ),
    description="G-Link sample rate (Hz); the G-Link's 50 Hz is not offered: its Nyquist "
                "frequency is below the 30 Hz post-processing filter.")
NOISE_RMS_MG = ParamSpec(
    name="noise_rms_mg", default=DEFAULT_NOISE_RMS_MG, float_range=(0.0, 1000.0),
    description="G-Link white noise per axis (mg rms).")
CALIBRATE_PLANT = ParamSpec(
    name="calibrate_plant", default=True,
    description="Calibrate each arm's mode 1 to Table 2's experiment column; false = the "
                "first-principles plant.")
OUTPUT_DIR = ParamSpec(
    name="output_dir", default="",
    description=f"Sweep directory (bags + summary.json + report); empty = "
                f"{DEFAULT_OUTPUT_ROOT}/<sweep-id>/ with a '{DEFAULT_OUTPUT_ROOT}/latest' link. "
                "The same command on the same directory resumes the sweep.")
REPORT = ParamSpec(
    name="report", default=True,
    description="Write report.html, tables/ and figures/ after the sweep (docs/REPORTS.md).")
GRIDS: tuple[ParamSpec, ...] = tuple(
    ParamSpec(name=name, default=None, kind=ParamKind.DOUBLES,
              constraints=f"every value in {bounds.text()}",
              description=f"Grid {name} for every arm; unset = the paper's grid of each arm.")
    for name, bounds in GRID_BOUNDS.items())
"""DoeGrid fields settable as double arrays; unset = the paper's grid of each arm."""

SWEEP_PARAMETERS: tuple[ParamSpec, ...] = (
    ARM_FILE, TASK_FILE, ARMS_PARAM, FAMILIES, TRAJECTORY, TRAJECTORY_JOINT, TRAJECTORY_TOPIC,
    REFERENCE, DESIGN_F1_HZ, PLANT_F1_HZ, PLANT_F1_SCALES, PLANT_DAMPING_SCALES, SWEEP_T_R_S,
    CONTROL_RATE_HZ, DAQ_RATE_HZ, NOISE_RMS_MG, NOISE_SEED,
    CALIBRATE_PLANT, OUTPUT_DIR, REPORT, *OPTION_PARAMETERS, *GRIDS)
"""The sweep node's parameters: the design, where the results go, and how the graph runs
(mbc_profiles.sweep.options: window … real_time are the server's, passed on to it)."""

EXECUTABLE = Executable(
    package="mbc_profiles", name="sweep", node_name=rt.SWEEP, params_file="sweep.yaml",
    parameters=SWEEP_PARAMETERS, interrupted_status=EXIT_INTERRUPTED,
    example=("arms:=[L363]", "families:=[M2,M3]", "m2_r_n:=[1,2]", "jobs:=2",
             "output_dir:=bags/l363-m2m3"),
    about="""The design of experiments (default: the paper's, both arms, 190 trials) through
    the ROS 2 node graph in simulated time: one rosbag2/MCAP bag per trial, summary.json and
    report.html under bags/<sweep-id>/ (or output_dir), a progress bar meanwhile. The same
    design without ROS, in batch, is `ros2 run mbc_profiles sweep_batch`.

    Exit status 0 when every trial ran or was infeasible, 1 when a trial failed (summary.json
    says why), 2 for a bad command line or parameter or an unusable output_dir, 130 when
    interrupted (Ctrl-C, SIGTERM: the trials done are kept; the same command resumes).""")


@dataclasses.dataclass(frozen=True)
class SweepOptions:
    """The sweep node's parameters, validated: the design, where its results go and how the
    graph runs."""

    request: SweepRequest
    output_dir: Path | None
    report: bool
    graph: GraphSweepOptions


class SweepNode(Node):
    """Holds the sweep's parameters (SWEEP_PARAMETERS, with descriptors) while the graph runs."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(rt.SWEEP, **rig_node_kwargs(node_kwargs))
        self.options = self._options(declare_all(self, SWEEP_PARAMETERS))
        reject_undeclared_overrides(self)
        options = self.options
        self.get_logger().info(startup_line(self, "sweep (design of experiments through the "
                                                  "node graph)", {
            "arms": list(options.request.arms), "families": list(options.request.families),
            "trials": len(options.request.trials()), "jobs": options.graph.jobs,
            **({"cluster": options.graph.cluster} if options.graph.cluster else {}),
            "executor": options.graph.executor,
            "external_nodes": options.graph.external_nodes,
            "output_dir": str(options.output_dir or ""), "on_failure": options.graph.on_failure,
            "graph": "private" if not options.graph.public else "PUBLIC"}))

    @property
    def use_sim_time(self) -> bool:
        """``-p use_sim_time:=true``: passed on to every node of the graph."""
        return bool(self.get_parameter("use_sim_time").value)

    def _options(self, values: dict[str, Any]) -> SweepOptions:
        def refuse(text: str) -> ParameterOverrideError:
            return ParameterOverrideError(f"node {self.get_name()}: {text}")

        daq_rate_hz: float = values[DAQ_RATE_HZ.name]
        if daq_rate_hz not in SWEEP_SAMPLE_RATES_HZ:
            raise refuse(f"parameter daq_rate_hz = {daq_rate_hz!r} is not a G-Link rate whose "
                         "Nyquist frequency is above the 30 Hz post-processing cut-off; "
                         f"allowed: {', '.join(f'{r:g}' for r in SWEEP_SAMPLE_RATES_HZ)}")
        grids = {spec.name: values[spec.name] for spec in GRIDS
                 if values[spec.name] is not None}
        try:
            rig = Rig(control_rate_hz=values[CONTROL_RATE_HZ.name])
            glink = GLinkConfig(sample_rate_hz=daq_rate_hz, control_rate_hz=rig.control_rate_hz,
                                noise_rms_mg=values[NOISE_RMS_MG.name],
                                seed=values[NOISE_SEED.name])
            settings = SweepSettings(rig=rig, glink=glink,
                                     calibrate_plant=values[CALIBRATE_PLANT.name])
            t_r_s: float = values[SWEEP_T_R_S.name]
            trajectory = _trajectory(values)
            request = request_from_files(
                arm_files=values[ARM_FILE.name], task_files=values[TASK_FILE.name],
                arms=values[ARMS_PARAM.name], families=values[FAMILIES.name],
                grid_overrides=grids, design_f1_hz=values[DESIGN_F1_HZ.name] or (),
                plant_f1_hz=values[PLANT_F1_HZ.name] or (), t_r_s=t_r_s or None,
                base=settings, reference=values[REFERENCE.name], trajectory=trajectory,
                plant_f1_scales=values[PLANT_F1_SCALES.name] or (1.0,),
                plant_damping_scales=values[PLANT_DAMPING_SCALES.name] or (1.0,))
            if trajectory is not None:  # the rig limits need each arm's plant (its inertia)
                request.check_rig_limits({key: request.settings.build_plant(request.arm(key))
                                          for key in request.arms})
        except ValueError as err:
            raise refuse(str(err)) from None
        try:
            graph = GraphSweepOptions.from_parameters(values, namespace=self.get_namespace(),
                                                      use_sim_time=self.use_sim_time)
        except GraphSweepOptionsError as err:
            raise refuse(str(err)) from None
        output_dir: str = values[OUTPUT_DIR.name]
        return SweepOptions(request=request, output_dir=Path(output_dir) if output_dir else None,
                            report=values[REPORT.name], graph=graph)


def _trajectory(values: dict[str, Any]) -> TrajectorySamples | None:
    """The trajectory parameter's samples (None when unset); its options need it."""
    path: str = values[TRAJECTORY.name]
    joint: str = values[TRAJECTORY_JOINT.name]
    topic: str = values[TRAJECTORY_TOPIC.name]
    if not path:
        if joint or topic:
            raise SweepRequestError(f"parameters {TRAJECTORY_JOINT.name} and "
                                    f"{TRAJECTORY_TOPIC.name} choose inside the "
                                    f"{TRAJECTORY.name} file; give -p {TRAJECTORY.name}:=FILE")
        return None
    return load_trajectory(TrajectorySource(path=Path(path), joint=joint or None,
                                            topic=topic or None))


def init_private(argv: list[str]) -> None:
    """rclpy.init of the default context, private: the sweep's parameters are read there.
    Exit 2 if a private graph cannot be guaranteed (another RMW implementation)."""
    try:
        init_context(private=True, args=argv)
    except PrivateGraphError as error:
        print(f"sweep: {error}", file=sys.stderr)
        raise SystemExit(2) from None


def build_sweep_node(*, argv: list[str]) -> SweepNode:
    """The sweep node, after :func:`init_private`; with an opt-in to a public graph it is
    made again on a public context (the domain observe_domain names, or the caller's
    ROS_DOMAIN_ID for external_nodes), which the graph then shares."""
    node = SweepNode()
    if not node.options.graph.public:
        return node
    domain_id = node.options.graph.observe_domain
    node.destroy_node()
    rclpy.shutdown()
    init_context(private=False, args=argv, domain_id=domain_id)
    return SweepNode()


def run_sweep(node: SweepNode, *, ros_args: Sequence[str]) -> int:
    """Run the sweep of the node's options; see the module docstring for the exit status.
    ``ros_args``: the command line after the program, for the resume hint."""
    options = node.options
    if options.graph.public:
        print(f"sweep: PUBLIC graph on ROS domain {node.context.get_domain_id()} ("
              + ("external_nodes" if options.graph.external_nodes else "observe_domain")
              + "): every ROS 2 node of that domain can see, and publish into, the "
              "sweep's topics", file=sys.stderr)
    sweep_id = new_sweep_id("graph")
    out_dir = options.output_dir if options.output_dir is not None \
        else DEFAULT_OUTPUT_ROOT / sweep_id
    summary_path = out_dir / SUMMARY_NAME
    try:
        resume = load_resume_state(out_dir, options.request, software=software_versions())
        check_output_dir(out_dir, need_bytes=estimated_bag_bytes(
            options.request, skip=list(resume.kept) if resume is not None else ()))
    except (ResumeMismatchError, OutputDirError) as err:
        print(f"sweep: {err}", file=sys.stderr)
        return 2
    if resume is not None:
        sweep_id = resume.sweep_id or sweep_id
        print(f"sweep: resuming {summary_path}: {len(resume.kept)} trial(s) verified and "
              f"kept, {len(options.request.trials()) - len(resume.kept)} to run"
              + (f" ({len(resume.redo)} recorded but redone, e.g. "
                 f"{next(iter(resume.redo))}: {next(iter(resume.redo.values()))})"
                 if resume.redo else ""), file=sys.stderr)
    out_dir.mkdir(parents=True, exist_ok=True)

    encoder = SummaryEncoder()  # a checkpoint re-encodes only the records new since the last

    def checkpoint(partial: SweepSummary) -> None:
        write_json_atomic(summary_path, encoder.encode(partial))

    start = time.monotonic()
    try:
        summary = run_graph_sweep(
            options.request, options.graph, sweep_id=sweep_id, output_dir=out_dir,
            progress=trial_progress(), context=node.context, extra_nodes=[node],
            resume=resume, checkpoint=checkpoint)
    except ClusterError as err:
        print(f"sweep: {err}", file=sys.stderr)
        return 2
    summary = dataclasses.replace(
        summary, extra={**summary.extra, "wall_time_s": time.monotonic() - start})
    write_json_atomic(summary_path, encoder.encode(summary))
    if options.output_dir is None:
        update_latest_link(out_dir)
    print(headline(summary))
    extra = summary.extra
    print(f"simulated {extra['simulated_time_s']:.1f} s in {extra['wall_time_s']:.1f} s "
          f"wall ({extra['ticks_run']} ticks"
          + (f", {extra['us_per_tick']:.0f} µs per tick)" if extra["us_per_tick"] else ")"))
    if extra.get("trials_kept"):
        print(f"resumed: {extra['trials_kept']} trial(s) kept from the previous run in "
              f"{out_dir}")
    print(f"results: {summary_path} (bags in {out_dir}/<trial_id>/)")
    stopped_on = extra.get("stopped_on_failure")
    resume_hint = ("resume it (finished trials are kept) with\n  "
                   + resume_command(ros_args, out_dir))
    if options.report and summary.missing_trials:
        print("sweep: no report for an incomplete sweep (it is written when the sweep "
              f"completes); {resume_hint}", file=sys.stderr)
    elif options.report:
        # imported here: matplotlib is ~30 MB the sweep process need not hold while the
        # trials run (and with jobs > 1 every megabyte of the parent adds to the peak);
        # measured 132 -> 160 MB peak RSS, +0.6 s (tests/foundation/test_layering.py)
        from mbc_profiles.sweep.report import write_sweep_report
        try:
            write_sweep_report(summary, out_dir)
        except Exception as error:  # summary.json and the bags are complete regardless
            print(f"sweep: the report could not be written ({type(error).__name__}: "
                  f"{error}); re-run `ros2 run mbc_daq analyze {out_dir} --report`",
                  file=sys.stderr)
            return 1
    if stopped_on:
        print(f"sweep: stopped after trial {stopped_on} failed (on_failure = stop); "
              f"{len(summary.missing_trials)} trial(s) not run (listed in summary.json "
              f"missing_trials); {resume_hint}", file=sys.stderr)
        return 1
    if summary.missing_trials:
        print(f"sweep: interrupted; {len(summary.missing_trials)} trial(s) not run "
              f"(listed in summary.json missing_trials); {resume_hint}", file=sys.stderr)
        return 130
    failed = [t.trial_id for t in summary.trials if t.status == STATUS_FAILED]
    if failed:
        print(f"sweep: {len(failed)} trial(s) failed: {', '.join(failed[:5])}"
              + (" …" if len(failed) > 5 else "")
              + f"; to run them again, {resume_hint}", file=sys.stderr)
        return 1
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """Run the sweep (``--help``: EXECUTABLE); args = the whole argv."""
    argv = list(sys.argv if args is None else args)
    return run_main(EXECUTABLE, args=argv, build=functools.partial(build_sweep_node, argv=argv),
                    run=functools.partial(run_sweep, ros_args=argv[1:]), init=init_private)


if __name__ == "__main__":
    sys.exit(main())
