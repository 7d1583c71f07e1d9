"""`ros2 run mbc_profiles compare`: every profile family side by side on one arm (SPEC §7).

For each arm and task: every family's best and recommended design, their robustness curves
(residual RMS vs plant f1), worst cases over ±10 % / ±20 %, band widths at 98 % and 99.5 %,
the shortest moves, peak command and torque, settling time and the sensor floor, through the
batch engine (``--engine graph``: the chosen designs also through the node graph, with bags:
mbc_profiles.comparison.graph_engine). Writes <output-dir>/summary.json (docs/COMPARE.md),
then report.html, tables/ and figures/ beside it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from mbc_daq.core.results import write_json_atomic
from mbc_plant.arm_files import load_arm_file, paper_arm
from mbc_plant.cli_args import EXIT_USAGE
from mbc_plant.core.arm_model import ArmModel
from mbc_profiles.comparison.graph_engine import (
    attach_graph_results,
    graph_differences,
    run_designs_on_graph,
)
from mbc_profiles.comparison.report import write_compare_report
from mbc_profiles.comparison.summary import comparison_to_json
from mbc_profiles.core.compare import CANDIDATES, check_families
from mbc_profiles.core.compare_run import F1_SCALES, compare_arm
from mbc_profiles.core.task import TaskDefinition
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.paper_design import paper_task
from mbc_profiles.sweep.output import DEFAULT_OUTPUT_ROOT, new_sweep_id, software_versions
from mbc_profiles.task_files import load_task_file

ENGINES = ("batch", "graph")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="compare", description=__doc__.splitlines()[0],
        epilog="Exit status: 0 done; 1 the report could not be written (summary.json is "
               "complete); 2 a bad option (named), checked before anything runs or is written.")
    p.add_argument("--arm", action="append", default=[], dest="arms", metavar="ARM",
                   help="a shipped arm, L363 or L500 (repeatable; default: both unless "
                        "--arm-file is given)")
    p.add_argument("--arm-file", action="append", default=[], dest="arm_files",
                   metavar="FILE", help="an arm file of your own (docs/ARM_AND_TASK_FILES.md; "
                                        "repeatable, each with its --task-file)")
    p.add_argument("--task-file", action="append", default=[], dest="task_files",
                   metavar="FILE", help="the task file of an --arm-file arm (or of a shipped "
                                        "arm, replacing its shipped task)")
    p.add_argument("--families", default="",
                   help=f"comma-separated families, of {','.join(CANDIDATES)} (default: all)")
    p.add_argument("--engine", default="batch", choices=ENGINES,
                   help="batch (default), or graph: the chosen designs (each family's best "
                        "and recommended), the reference and the no-motion trial also run "
                        "through the ROS 2 node graph, one bag each under "
                        "<output-dir>/graph/<arm>/, their figures checked equal to batch's "
                        "(docs/COMPARE.md)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--f1-scales", default="", metavar="LIST",
                   help="plant f1 / nominal f1 of the robustness curves, comma-separated, "
                        "increasing, within [0.5, 2], 1 included (default 0.80 … 1.20 in 2 %% "
                        "steps)")
    shortest = p.add_mutually_exclusive_group()
    shortest.add_argument("--shortest", action="store_true",
                          help="also search the shortest moves (OPT10 and ZVD, 98 %% nominal "
                               "and worst over ±10 %%): ~75 s more for both arms, most of a "
                               "run's time (docs/COMPARE.md)")
    shortest.add_argument("--no-shortest", action="store_true",
                          help="skip the shortest-move searches (the default)")
    p.add_argument("--floor-seeds", type=int, default=5, metavar="N",
                   help="noise seeds of the sensor floor's no-motion trial (default 5)")
    p.add_argument("--output-dir", type=Path, default=None,
                   help=f"where summary.json goes (default {DEFAULT_OUTPUT_ROOT}/<compare-id>/)")
    p.add_argument("--no-report", action="store_true",
                   help="write summary.json only (no report.html, tables or figures)")
    return p


def _arms_and_tasks(args: argparse.Namespace) -> list[tuple[ArmModel, TaskDefinition]]:
    """The (arm, task) pairs asked for; ValueError naming the flag and value otherwise."""
    tasks: dict[str, TaskDefinition] = {}
    for path in args.task_files:
        task = load_task_file(path)
        if task.arm in tasks:
            raise ValueError(f"--task-file {path}: a second task for arm {task.arm}")
        tasks[task.arm] = task
    pairs: list[tuple[ArmModel, TaskDefinition]] = []
    own = [load_arm_file(p) for p in args.arm_files]
    keys = list(args.arms) or ([] if own else ["L363", "L500"])
    for key in keys:
        try:
            arm = paper_arm(key)
        except (KeyError, ValueError):
            raise ValueError(f"--arm {key!r}: not a shipped arm; give L363 or L500, or an "
                             "--arm-file") from None
        pairs.append((arm, tasks.get(key) or paper_task(key)))
    for arm in own:
        if arm.key not in tasks:
            raise ValueError(f"--arm-file: arm {arm.key} has no task; give its --task-file")
        pairs.append((arm, tasks[arm.key]))
    unused = sorted(set(tasks) - {a.key for a, _ in pairs})
    if unused:
        raise ValueError(f"--task-file: the tasks of {', '.join(unused)} move no arm asked for")
    names = [a.key for a, _ in pairs]
    if len(set(names)) != len(names):
        raise ValueError(f"--arm/--arm-file: arm {names} named twice")
    return pairs


def _families(text: str) -> tuple[str, ...] | None:
    if not text:
        return None
    try:
        return check_families(tuple(f.strip() for f in text.split(",") if f.strip()))
    except ValueError as error:
        raise ValueError(f"--families {text!r}: {error}") from None


def _scales(text: str) -> tuple[float, ...]:
    if not text:
        return F1_SCALES
    try:
        scales = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--f1-scales {text!r}: give comma-separated numbers") from None
    if (list(scales) != sorted(set(scales)) or 1.0 not in scales
            or not all(0.5 <= s <= 2.0 for s in scales)):
        raise ValueError(f"--f1-scales {text!r}: give increasing scales within [0.5, 2] "
                         "including 1")
    return scales


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        pairs = _arms_and_tasks(args)
        families = _families(args.families)
        if args.floor_seeds < 1:
            raise ValueError(f"--floor-seeds {args.floor_seeds}: give at least 1")
        f1_scales = _scales(args.f1_scales)
    except ValueError as error:
        print(f"compare: {error}", file=sys.stderr)
        return EXIT_USAGE
    base = SweepSettings()
    settings = dataclasses.replace(base, glink=dataclasses.replace(base.glink, seed=args.seed))
    out_dir: Path = (args.output_dir if args.output_dir is not None
                     else DEFAULT_OUTPUT_ROOT / new_sweep_id("compare"))
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        print(f"compare: --output-dir {out_dir} cannot be created: {error}", file=sys.stderr)
        return EXIT_USAGE
    start = time.monotonic()
    comparisons = []
    for arm, task in pairs:
        t0 = time.monotonic()
        comparisons.append(compare_arm(
            arm, task, settings=settings, families=families, shortest=args.shortest,
            f1_scales=f1_scales,
            floor_seeds=tuple(range(args.seed, args.seed + args.floor_seeds)),
            progress=lambda text: print(f"  {text}", flush=True)))
        print(f"{arm.key}: compared in {time.monotonic() - t0:.1f} s", flush=True)
    summary = comparison_to_json(comparisons, engine=args.engine, settings=settings,
                                 f1_scales=f1_scales, wall_time_s=time.monotonic() - start,
                                 software=software_versions())
    if args.engine == "graph":
        for comparison, arm_json in zip(comparisons, summary["arms"], strict=True):
            key = comparison.task.arm_key
            print(f"  {key}: the designs through the node graph", flush=True)
            graph = run_designs_on_graph(comparison, output_dir=out_dir,
                                         sweep_id=f"{out_dir.name}-{key}")
            attach_graph_results(arm_json, graph)
        summary["wall_time_s"] = time.monotonic() - start
    summary_path = out_dir / "summary.json"
    write_json_atomic(summary_path, json.dumps(summary, indent=1, allow_nan=False))
    differ = graph_differences(summary["arms"])
    if differ:
        print(f"compare: the graph's figures differ from batch's for {', '.join(differ)}",
              file=sys.stderr)
        return 1
    print(f"results: {summary_path} ({summary['wall_time_s']:.1f} s)")
    if args.no_report:
        return 0
    try:
        files = write_compare_report(summary, out_dir)
    except (OSError, ValueError) as error:
        print(f"compare: the report could not be written ({type(error).__name__}: {error}); "
              f"{summary_path} is complete", file=sys.stderr)
        return 1
    print(f"report: {files.html}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
