"""`ros2 run mbc_profiles sweep_batch`: the design of experiments through the batch engine.

Runs the same numeric objects the node graph runs, on whole arrays, and writes
`<output_dir>/summary.json` (docs/RESULTS.md) with a `latest` link beside it, then the
report (report.html, tables/, figures/: docs/REPORTS.md) into the same directory.
No bags: recordings come from the graph sweep (`ros2 run mbc_profiles sweep`); the report's
time histories are batch re-runs of the trials.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from mbc_daq.core.analysis import DEFAULT_RESIDUAL_TIME_S
from mbc_daq.core.glink import (
    DEFAULT_NOISE_RMS_MG,
    DEFAULT_SAMPLE_RATE_HZ,
    GLinkConfig,
)
from mbc_daq.core.results import write_json_atomic
from mbc_plant.cli_args import EXIT_USAGE
from mbc_plant.core.rig import Rig
from mbc_profiles.core.trial import SWEEP_SAMPLE_RATES_HZ, SweepSettings
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.console import headline, trial_progress
from mbc_profiles.sweep.output import DEFAULT_OUTPUT_ROOT, new_sweep_id, update_latest_link
from mbc_profiles.sweep.report import batch_histories, write_sweep_report
from mbc_profiles.sweep.request import (
    KNOWN_FAMILIES,
    REFERENCE_AUTO,
    REFERENCE_NONE,
    SweepRequest,
    SweepRequestError,
    parse_list,
    request_from_files,
)
from mbc_profiles.trajectory_io.load import TrajectorySource, load_trajectory


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sweep_batch", description=__doc__.splitlines()[0],
        epilog="Exit status: 0 done; 1 the report could not be written (summary.json is "
               "complete); 2 a bad option, a trajectory that cannot be read or run, or an "
               "output directory that cannot be created (checked before any trial runs, "
               "nothing written). Example: sweep_batch --arms L363 --families M2,trajectory "
               "--trajectory move.csv")
    p.add_argument("--arm-file", action="append", default=[], dest="arm_files",
                   metavar="FILE",
                   help="an arm file (docs/ARM_AND_TASK_FILES.md; repeatable); default: the "
                        "paper's shipped arms L363 and L500")
    p.add_argument("--task-file", action="append", default=[], dest="task_files",
                   metavar="FILE",
                   help="a task file for one of the arms (repeatable); default: the shipped "
                        "task of each shipped arm (an arm file of your own needs one)")
    p.add_argument("--arms", default="",
                   help="comma-separated arms to run, by name (default: every arm)")
    p.add_argument("--families", default="",
                   help=f"comma-separated families, of {','.join(KNOWN_FAMILIES)} (default: "
                        "each task's; TRAP: the plain trapezoid over the grid's t_a x t_c x "
                        "t_d; trajectory: the --trajectory file)")
    p.add_argument("--reference", default=REFERENCE_AUTO,
                   help=f"the reference of the reductions: {REFERENCE_AUTO} (Modification-1 "
                        "r_z = 1, ζ = 0.1, the larger RMS over r_c; run even when --families "
                        f"or the grids leave it out), {REFERENCE_NONE} (no reductions; the "
                        "tables rank by RMS) or comma-separated trial ids of the design, one "
                        f"per arm (default {REFERENCE_AUTO})")
    p.add_argument("--trajectory", type=Path, default=None, metavar="FILE",
                   help="the trajectory family's file: a CSV (t_s,theta_rad or t_s,omega_radps "
                        "…), a YAML list of samples or JointTrajectory, or a rosbag2 bag "
                        "directory with a JointTrajectory topic (docs/TRAJECTORIES.md); "
                        "with --families …,trajectory")
    p.add_argument("--joint", default=None,
                   help="the joint of a JointTrajectory with several")
    p.add_argument("--topic", default=None,
                   help="the bag topic of the JointTrajectory (default: the bag's only one)")
    p.add_argument("--design-f1", default="", dest="design_f1_hz",
                   help="profile design frequency in Hz, comma-separated, one per arm run "
                        "(default: the task's design_f1_hz, else the arm model's own mode 1)")
    p.add_argument("--plant-f1", default="", dest="plant_f1_hz",
                   help="plant mode-1 calibration target in Hz, comma-separated, one per arm "
                        "run (default: the arm file's calibration.mode1_target_hz)")
    p.add_argument("--plant-f1-scales", default="1", dest="plant_f1_scales",
                   help="robustness: comma-separated plant f1 scales (plant mode 1 / the "
                        "nominal plant's, e.g. 0.9,1,1.1): every arm also runs its designs, "
                        "held fixed, on each scaled plant, as arm <arm>_f<percent> "
                        "(docs/COMPARE.md 'Robustness in a sweep'; default 1)")
    p.add_argument("--plant-damping-scales", default="1", dest="plant_damping_scales",
                   help="robustness: comma-separated scales of the plant's modal damping, "
                        "arms <arm>_d<percent> (default 1)")
    p.add_argument("--t-r", type=float, default=None, dest="t_r_s",
                   help=f"residual time t_r in s, one for every trial (default: the task "
                        f"files' t_r_s, else {DEFAULT_RESIDUAL_TIME_S:g})")
    p.add_argument("--control-rate", type=float, default=Rig().control_rate_hz,
                   help="myRIO control rate in Hz, ≤ 1000 (default 1000)")
    p.add_argument("--daq-rate", type=float, default=DEFAULT_SAMPLE_RATE_HZ,
                   help="G-Link rate in Hz, one of "
                        f"{', '.join(f'{r:g}' for r in SWEEP_SAMPLE_RATES_HZ)} (default 617)")
    p.add_argument("--noise-mg", type=float, default=DEFAULT_NOISE_RMS_MG,
                   help=f"G-Link white noise, mg rms per axis (default {DEFAULT_NOISE_RMS_MG:g})")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the sweep (default 0)")
    p.add_argument("--uncalibrated", action="store_true",
                   help="run the first-principles plant (no mode-1 calibration)")
    p.add_argument("--output-dir", type=Path, default=None,
                   help=f"where summary.json goes (default {DEFAULT_OUTPUT_ROOT}/<sweep-id>/)")
    p.add_argument("--no-report", action="store_true",
                   help="write summary.json only (no report.html, tables or figures)")
    return p


def request_from_args(args: argparse.Namespace) -> SweepRequest:
    rig = Rig(control_rate_hz=args.control_rate)
    glink = GLinkConfig(sample_rate_hz=args.daq_rate, control_rate_hz=rig.control_rate_hz,
                        noise_rms_mg=args.noise_mg, seed=args.seed)
    settings = SweepSettings(rig=rig, glink=glink, calibrate_plant=not args.uncalibrated,
                             t_r_s=DEFAULT_RESIDUAL_TIME_S)
    trajectory = None
    if args.trajectory is not None:
        trajectory = load_trajectory(TrajectorySource(path=args.trajectory, joint=args.joint,
                                                      topic=args.topic))
    elif args.joint is not None or args.topic is not None:
        raise SweepRequestError("--joint and --topic choose inside a --trajectory file; give "
                                "--trajectory")
    request = request_from_files(
        arm_files=args.arm_files, task_files=args.task_files,
        arms=parse_list("arms", args.arms) if args.arms else (),
        families=parse_list("families", args.families) if args.families else (),
        design_f1_hz=_numbers("--design-f1", args.design_f1_hz),
        plant_f1_hz=_numbers("--plant-f1", args.plant_f1_hz), t_r_s=args.t_r_s, base=settings,
        reference=parse_list("reference", args.reference), trajectory=trajectory,
        plant_f1_scales=_numbers("--plant-f1-scales", args.plant_f1_scales, unit="1"),
        plant_damping_scales=_numbers("--plant-damping-scales", args.plant_damping_scales,
                                      unit="1"))
    if trajectory is not None:  # the rig limits need each arm's plant (its inertia)
        request.check_rig_limits({key: request.settings.build_plant(request.arm(key))
                                  for key in request.arms})
    return request


def _numbers(name: str, text: str, *, unit: str = "Hz") -> tuple[float, ...]:
    if not text:
        return ()
    try:
        return tuple(float(v) for v in parse_list(name, text))
    except ValueError:
        raise ValueError(f"{name} = {text!r} must be comma-separated numbers ({unit})") from None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        request = request_from_args(args)
    except ValueError as error:
        print(f"sweep_batch: {error}", file=sys.stderr)
        return EXIT_USAGE
    sweep_id = new_sweep_id("batch")
    out_dir: Path = (args.output_dir if args.output_dir is not None
                     else DEFAULT_OUTPUT_ROOT / sweep_id)
    try:  # before the sweep, not after it: a typo in --output-dir costs nothing
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        print(f"sweep_batch: cannot create the output directory {out_dir}: {error}",
              file=sys.stderr)
        return EXIT_USAGE
    start = time.monotonic()
    summary = run_batch_sweep(request, sweep_id=sweep_id, progress=trial_progress())
    summary = dataclasses.replace(summary, extra={**summary.extra,
                                                  "wall_time_s": time.monotonic() - start})
    summary_path = out_dir / "summary.json"
    write_json_atomic(summary_path, summary.to_json())
    if args.output_dir is None:
        update_latest_link(out_dir)
    print(headline(summary))
    print(f"results: {summary_path}")
    if args.no_report:
        return 0
    try:
        write_sweep_report(summary, out_dir, histories=batch_histories(request))
    except (OSError, ValueError) as error:
        print(f"sweep_batch: the report could not be written ({type(error).__name__}: "
              f"{error}); {summary_path} is complete", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
