"""`ros2 run mbc_profiles sweep`: the design of experiments through the ROS 2 node graph.

The ``sweep`` node declares the sweep's parameters (``--ros-args -p name:=value`` or
``--params-file share/mbc_profiles/config/sweep.yaml``), runs every trial through the composed
graph (server, plant, glink, analyzer on one EventsExecutor, or ``executor:=single``; or, with
``external_nodes``, only the server here and the other three as separate processes; or, with
``jobs:=N``, N worker processes each composing the graph on a ROS domain of its own, trials
merged in design order, results and bags the same as ``jobs:=1``), and writes one bag per
trial plus ``summary.json`` (docs/RESULTS.md) under ``bags/<sweep-id>/`` with a
``bags/latest`` link, or under ``output_dir``. A progress bar shows trials done, the current
trial and the time elapsed/remaining; at the end it prints the headline and where the results
are.

Exit status: 0 when every trial ran or was infeasible, 1 when some trial failed (the summary
is written all the same and says why; with ``-p on_failure:=stop`` the sweep ends at the first
failed trial, the rest listed as missing), 2 for invalid parameters, an output_dir that cannot be
written or lacks disk space, or an output_dir holding another request's sweep; 130 when
interrupted (Ctrl-C or SIGTERM: the trial in progress is dropped with its bag, the summary of
the trials done is written, the rest listed as missing).

The same command on the same ``output_dir`` resumes (mbc_profiles.sweep.resume): verified
trials are kept, the rest run. summary.json is rewritten after every trial, so ``kill -9``
loses at most the trial in progress.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from mbc_daq.core.analysis import DEFAULT_RESIDUAL_TIME_S
from mbc_daq.core.glink import (
    DEFAULT_NOISE_RMS_MG,
    DEFAULT_SAMPLE_RATE_HZ,
    GLINK_SAMPLE_RATES_HZ,
    GLinkConfig,
)
from mbc_plant import rig_topics as rt
from mbc_plant.core.rig import ARMS, Rig
from mbc_plant.ros_params import ParameterOverrideError, declare, reject_undeclared_overrides
from mbc_profiles.core.doe import paper_grid
from mbc_profiles.core.results import STATUS_FAILED, SweepSummary, write_json_atomic
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.server_node import DEFAULT_TRIAL_TIMEOUT_S
from mbc_profiles.sweep.console import headline, trial_progress
from mbc_profiles.sweep.graph import (
    EXECUTOR_CHOICES,
    MAX_JOBS,
    ON_FAILURE_CHOICES,
    run_graph_sweep,
)
from mbc_profiles.sweep.output import (
    DEFAULT_OUTPUT_ROOT,
    new_sweep_id,
    software_versions,
    update_latest_link,
)
from mbc_profiles.sweep.request import SWEEP_FAMILIES, SweepRequest, parse_list
from mbc_profiles.sweep.resume import (
    SUMMARY_NAME,
    OutputDirError,
    ResumeMismatchError,
    check_output_dir,
    estimated_bag_bytes,
    load_resume_state,
)

GRID_PARAMETERS = ("m1_r_z", "m1_zeta", "m1_r_c", "m2_r_n", "m3_r_z", "m3_zeta")
"""DoeGrid fields settable as double arrays; unset = the paper's grid of each arm."""


@dataclasses.dataclass(frozen=True)
class SweepOptions:
    """The sweep node's parameters, validated."""

    request: SweepRequest
    output_dir: Path | None
    window: int
    progress_every: int
    trial_timeout_s: float
    real_time: bool
    external_nodes: bool
    report: bool
    on_failure: str
    jobs: int
    executor: str


class SweepNode(Node):
    """Holds the sweep's parameters (with descriptors) while the graph runs."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(rt.SWEEP, **node_kwargs)
        self.options = self._declare()
        reject_undeclared_overrides(self)

    def _declare(self) -> SweepOptions:
        def p(name: str, default: Any, description: str, **kwargs: Any) -> Any:
            return declare(self, name, default, description=description, read_only=True,
                           **kwargs)

        arms = p("arms", ",".join(ARMS), f"Comma-separated arms ({', '.join(ARMS)}).")
        families = p("families", ",".join(SWEEP_FAMILIES),
                     f"Comma-separated profile families ({', '.join(SWEEP_FAMILIES)}).")
        t_r_s = p("t_r_s", DEFAULT_RESIDUAL_TIME_S,
                  "Residual time t_r (s), one value for every trial.", float_range=(0.001, 60.0))
        control_rate_hz = p("control_rate_hz", Rig().control_rate_hz,
                            "myRIO control rate f_c (Hz); the speed-loop rate must be a "
                            "multiple of it.", float_range=(1.0, 1000.0))
        daq_rate_hz = p("daq_rate_hz", DEFAULT_SAMPLE_RATE_HZ,
                        "G-Link sample rate (Hz).", float_range=(50.0, 617.0),
                        additional_constraints="one of "
                        + ", ".join(f"{r:g}" for r in GLINK_SAMPLE_RATES_HZ))
        noise_rms_mg = p("noise_rms_mg", DEFAULT_NOISE_RMS_MG,
                         "G-Link white noise per axis (mg rms).", float_range=(0.0, 1000.0))
        noise_seed = p("noise_seed", 0, "Noise seed of the sweep; each trial derives its own.",
                       int_range=(0, 2**31 - 1))
        calibrate = p("calibrate_plant", True,
                      "Calibrate each arm's mode 1 to Table 2's experiment column; false = the "
                      "first-principles plant.")
        output_dir = p("output_dir", "",
                       f"Sweep directory (bags + summary.json); empty = "
                       f"{DEFAULT_OUTPUT_ROOT}/<sweep-id>/ with a 'latest' link.")
        window = p("window", rt.DEFAULT_WINDOW_TICKS,
                   "Flow control: most ticks the server runs ahead of the analyzer.",
                   int_range=(2, rt.MAX_WINDOW_TICKS))
        progress_every = p("progress_every", rt.DEFAULT_PROGRESS_EVERY_TICKS,
                           "Progress period M in ticks (≤ window / 2).",
                           int_range=(1, rt.MAX_WINDOW_TICKS // 2))
        timeout = p("trial_timeout_s", DEFAULT_TRIAL_TIMEOUT_S,
                    "Longest silence (wall s) before a trial fails, naming the silent node.",
                    float_range=(0.1, 3600.0))
        real_time = p("real_time", False, "Pace ticks on the wall clock (live viewing).")
        external = p("external_nodes", False,
                     "Run only the server here; plant, glink and analyzer run as separate "
                     "processes on the same ROS domain.")
        on_failure = p("on_failure", ON_FAILURE_CHOICES[0],
                       "After a failed trial: 'continue' with the next one, or 'stop' the "
                       "sweep (the rest listed as missing in summary.json; exit status 1).",
                       choices=ON_FAILURE_CHOICES)
        report = p("report", True, "Write report.html, tables/ and figures/ after the sweep "
                   "(docs/REPORTS.md).")
        jobs = p("jobs", 1, "Worker processes running trials at once, each a composed graph "
                 "on a ROS domain of its own; results and bags are the same as with 1 (one "
                 "per core is fastest). Not with external_nodes.", int_range=(1, MAX_JOBS))
        executor = p("executor", EXECUTOR_CHOICES[0],
                     "The graph's executor: 'events' (rclpy.experimental.EventsExecutor) or "
                     "'single' (SingleThreadedExecutor); same results, different speed.",
                     choices=EXECUTOR_CHOICES)
        grids: dict[str, Any] = {}
        for name in GRID_PARAMETERS:
            value = self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, _descriptor(
                f"Grid {name} for every arm (double array, e.g. [1.0, 2.0]); unset = the "
                "paper's grid.")).value
            if value is not None:
                grids[name] = tuple(float(v) for v in value)
        if float(daq_rate_hz) not in GLINK_SAMPLE_RATES_HZ:
            raise ParameterOverrideError(
                f"node {self.get_name()}: parameter daq_rate_hz = {daq_rate_hz!r} is not a "
                f"G-Link rate; allowed: {', '.join(f'{r:g}' for r in GLINK_SAMPLE_RATES_HZ)}")
        try:
            rig = Rig(control_rate_hz=float(control_rate_hz))
            glink = GLinkConfig(sample_rate_hz=float(daq_rate_hz),
                                control_rate_hz=rig.control_rate_hz,
                                noise_rms_mg=float(noise_rms_mg), seed=int(noise_seed))
            settings = SweepSettings(t_r_s=float(t_r_s), rig=rig, glink=glink,
                                     calibrate_plant=bool(calibrate))
            arm_keys = parse_list("arms", str(arms))
            arm_grids = tuple((key, dataclasses.replace(paper_grid(key), **grids))
                              for key in arm_keys if key in ARMS) if grids else ()
            request = SweepRequest(arms=arm_keys, families=parse_list("families", str(families)),
                                   grids=arm_grids, settings=settings)
        except ValueError as err:
            raise ParameterOverrideError(f"node {self.get_name()}: {err}") from None
        if int(jobs) > 1 and bool(external):
            raise ParameterOverrideError(
                f"node {self.get_name()}: jobs = {jobs} and external_nodes = true cannot be "
                "combined (external plant, glink and analyzer nodes serve one graph): set "
                "jobs:=1 or external_nodes:=false")
        if int(progress_every) * 2 > int(window):
            raise ParameterOverrideError(
                f"node {self.get_name()}: progress_every = {progress_every} must be ≤ "
                f"window / 2 = {int(window) // 2}")
        return SweepOptions(request=request,
                            output_dir=Path(output_dir) if output_dir else None,
                            window=int(window), progress_every=int(progress_every),
                            trial_timeout_s=float(timeout), real_time=bool(real_time),
                            external_nodes=bool(external), report=bool(report),
                            on_failure=str(on_failure), jobs=int(jobs),
                            executor=str(executor))


def _descriptor(description: str) -> Any:
    from rcl_interfaces.msg import ParameterDescriptor

    return ParameterDescriptor(description=description, read_only=True)


def main(args: Sequence[str] | None = None) -> int:
    """Run the sweep; see the module docstring for the exit status."""
    rclpy.init(args=list(args) if args is not None else None)
    node: SweepNode | None = None
    try:
        try:
            node = SweepNode()
        except ParameterOverrideError as err:
            print(f"sweep: {err}", file=sys.stderr)
            return 2
        options = node.options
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

        def checkpoint(partial: SweepSummary) -> None:
            write_json_atomic(summary_path, partial.to_json())

        start = time.monotonic()
        summary = run_graph_sweep(
            options.request, sweep_id=sweep_id, output_dir=out_dir, progress=trial_progress(),
            external_nodes=options.external_nodes, trial_timeout_s=options.trial_timeout_s,
            real_time=options.real_time, window=options.window,
            progress_every=options.progress_every, context=node.context, extra_nodes=[node],
            resume=resume, checkpoint=checkpoint, on_failure=options.on_failure,
            jobs=options.jobs, executor=options.executor)
        summary = dataclasses.replace(
            summary, extra={**summary.extra, "wall_time_s": time.monotonic() - start})
        write_json_atomic(summary_path, summary.to_json())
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
        if options.report and summary.missing_trials:
            print("sweep: no report for an incomplete sweep; re-run the same command to "
                  "resume it (the report is written when it completes)", file=sys.stderr)
        elif options.report:
            # imported here: matplotlib is ~30 MB the sweep process need not hold while the
            # trials run (and with jobs > 1 every megabyte of the parent adds to the peak)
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
                  "missing_trials)", file=sys.stderr)
            return 1
        if summary.missing_trials:
            print(f"sweep: interrupted; {len(summary.missing_trials)} trial(s) not run "
                  f"(listed in summary.json missing_trials)", file=sys.stderr)
            return 130
        failed = [t.trial_id for t in summary.trials if t.status == STATUS_FAILED]
        if failed:
            print(f"sweep: {len(failed)} trial(s) failed: {', '.join(failed[:5])}"
                  + (" …" if len(failed) > 5 else ""), file=sys.stderr)
            return 1
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        print("sweep: interrupted", file=sys.stderr)
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
