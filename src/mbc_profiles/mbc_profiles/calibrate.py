"""`ros2 run mbc_profiles calibrate --results FILE.csv --arm L363`: the twin fitted to results.

Reads a table of measured per-trial results (columns trial_id and reduction_pct or rms_mps2;
any subset of the arm's trials, ids as the sweep writes them) and fits the twin's plant f1
(--fit plant-f1, the default) or the time base of the executed motion (--fit time-scale) that
best explains it: least squares over a scan then a local fit, with a profile-likelihood
interval; the agreement before (the twin as it is) and after (Spearman ρ, mean absolute
error); the trials no value explains, with the model's linear bound; and the task's design
recommended for the calibrated twin (mbc_profiles.core.recommendation). The arm and task are
files (--arm-file, --task-file; default the shipped ones of --arm). --write-arm writes the
calibrated arm (the fitted plant f1 as its mode-1 calibration target), --write-task the task
of a time-scale fit; sweeps take both as they are. Objective, rule and JSON fields:
docs/IDENTIFY.md. Recordings are identified by `ros2 run mbc_daq identify`.

This executable lives in mbc_profiles because its model is the twin's batch engine (profiles,
commands, plant, G-Link, analysis), which only this package sees whole
(mbc_plant < mbc_daq < mbc_profiles).

Exit status: 0 done; 2 bad arguments or a table that cannot be used (the row and column
named; nothing written).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from mbc_plant.arm_files import paper_arms, read_arm_mapping, shipped_arm_files
from mbc_plant.cli_args import EXIT_USAGE, finite_number, integer
from mbc_plant.core.arm_update import ArmUpdateError, updated_arm_mapping
from mbc_plant.core.definition_io import DefinitionError, definition_yaml
from mbc_profiles.core.calibration import (
    CONFIDENCE,
    DEFAULT_SCAN_POINTS,
    PARAMETERS,
    Calibration,
    CalibrationError,
    CalibrationTarget,
    FitOptions,
    calibrate,
    residuals,
    time_scaled_task,
)
from mbc_profiles.core.recommendation import (
    WITHIN_NOISE_FACTOR,
    DesignScore,
    Recommendation,
    recommend,
)
from mbc_profiles.core.results_table import (
    QUANTITIES,
    ResultsTable,
    ResultsTableError,
    read_results_table,
)
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.sweep.request import SweepRequestError, request_from_files
from mbc_profiles.task_files import read_task_mapping, shipped_task_files

OUTPUT_VERSION = 2
"""Version of the --json document (docs/IDENTIFY.md; 2: recommendation, written)."""
TOOL = "mbc_profiles.calibrate"
EXIT_OK = 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="calibrate", description=(__doc__ or "").splitlines()[0],
        epilog="Example: calibrate --results measured.csv --arm L363 --json /tmp/cal.json")
    p.add_argument("--results", type=Path, required=True,
                   help=f"CSV table: trial_id and {' or '.join(QUANTITIES)} (other columns "
                        "ignored; an empty value = not measured)")
    p.add_argument("--arm", default=None,
                   help=f"the arm the table was measured on: a shipped arm "
                        f"({', '.join(paper_arms())}) or the name in --arm-file")
    p.add_argument("--arm-file", type=Path, default=None,
                   help="the arm's file (docs/ARM_AND_TASK_FILES.md; default: the shipped "
                        "arm named by --arm)")
    p.add_argument("--task-file", type=Path, default=None,
                   help="the task the table's trials ran (default: the shipped task of the "
                        "arm's name)")
    p.add_argument("--fit", choices=sorted(PARAMETERS), default="plant-f1",
                   help="the parameter fitted: plant-f1 (Hz, default) or time-scale (the "
                        "executed motion's time base, 1 = as designed)")
    p.add_argument("--low", type=finite_number("low", low=0.0, inclusive=False, unit=""),
                   default=None,
                   help="lower end of the scan (default: 0.75 × the arm's plant f1, or 0.85)")
    p.add_argument("--high", type=finite_number("high", low=0.0, inclusive=False, unit=""),
                   default=None,
                   help="upper end of the scan (default: 1.25 × the arm's plant f1, or 1.15)")
    p.add_argument("--scan-points", type=integer("scan_points", low=5, high=1000),
                   default=DEFAULT_SCAN_POINTS,
                   help=f"values scanned before the local fit, 5…1000 (default "
                        f"{DEFAULT_SCAN_POINTS})")
    p.add_argument("--sigma-floor", type=finite_number("sigma_floor", low=0.0, inclusive=False,
                                                       unit=""), default=None,
                   help="least residual scale of the interval (points, or %% of the RMS; "
                        "default 0.1)")
    p.add_argument("--tolerance", type=finite_number("tolerance", low=0.0, inclusive=False,
                                                     unit=""), default=None,
                   help="least residual called unexplained (default 2 points, or 10 %% of "
                        "the RMS)")
    p.add_argument("--confidence", type=finite_number("confidence", low=0.0, inclusive=False,
                                                      unit=""), default=CONFIDENCE,
                   help=f"level of the interval, in (0, 1) (default {CONFIDENCE:g})")
    p.add_argument("--no-engine-check", action="store_true",
                   help="skip re-running the fitted trials through the batch engine at the "
                        "best value")
    p.add_argument("--json", dest="json_path", default=None,
                   help="also write machine-readable results to this file ('-' = stdout, "
                        "instead of the text)")
    p.add_argument("--write-arm", type=Path, default=None,
                   help="write the calibrated arm file here (plant-f1: the fitted f1 as "
                        "calibration.mode1_target_hz, every other field the arm's)")
    p.add_argument("--write-task", type=Path, default=None,
                   help="write the calibrated task file here (time-scale: t_m × s against "
                        "the design f1 / s, the motion the rig executed)")
    return p


WRITES = {"plant-f1": "--write-arm", "time-scale": "--write-task"}
"""What each fitted parameter changes: the arm (its plant f1) or the task (its timing)."""


def check_writes(args: argparse.Namespace) -> None:
    """Refuse a file the fit does not change (before any work: nothing is written)."""
    given = {"--write-arm": args.write_arm, "--write-task": args.write_task}
    for flag, path in given.items():
        if path is not None and WRITES[args.fit] != flag:
            raise CalibrationError(
                f"{flag}: a {args.fit} fit changes the "
                f"{'arm' if args.fit == 'plant-f1' else 'task'}, not the "
                f"{'arm' if flag == '--write-arm' else 'task'}; give {WRITES[args.fit]}")
        if path is not None and path.suffix.lower() not in (".yaml", ".yml"):
            raise CalibrationError(f"{flag} {path}: an arm or task file is YAML; give a name "
                                   "ending in .yaml")


def calibration_target(*, arm: str | None = None, arm_file: Path | None = None,
                       task_file: Path | None = None,
                       settings: SweepSettings | None = None) -> CalibrationTarget:
    """The arm, task and design the table is compared with: the one place the CLI's arm and
    task input becomes the model (the sweep's own reading of arm and task files, so the
    trial ids and settings are the sweep's). ``arm`` names a shipped arm, or must be the
    arm file's name; ``settings``: the sweep's (default: sweep_batch's defaults)."""
    if arm is None and arm_file is None:
        raise CalibrationError("give --arm (a shipped arm) or --arm-file")
    request = request_from_files(arm_files=[str(arm_file)] if arm_file is not None else (),
                                 task_files=[str(task_file)] if task_file is not None else (),
                                 arms=() if arm is None else (arm,), base=settings)
    (key,) = request.arms if arm is None else (arm,)
    return CalibrationTarget(arm=request.arm(key), settings=request.settings,
                             trials=tuple(request.trials()),
                             reference=request.task(key).reference_rule)


def _provenance(c: Calibration, table: ResultsTable, *, base: Path) -> list[str]:
    unit = f" {c.unit}" if c.unit else ""
    lo, hi = c.interval
    return [
        f"written by `ros2 run mbc_profiles calibrate` (docs/IDENTIFY.md) from {base}",
        f"fitted {c.parameter} = {c.best:.6g}{unit}, {c.confidence:.0%} profile-likelihood "
        f"interval [{_bound(lo, unit)}, {_bound(hi, unit)}],",
        f"to {len(c.trial_ids)} rows ({c.quantity}) of {table.source}; Spearman rho "
        f"{c.before.spearman_rho:.3f} before, {c.after.spearman_rho:.3f} after",
    ]


def calibrated_arm_text(c: Calibration, table: ResultsTable, *, base: Path) -> str:
    """The arm file of a plant-f1 fit: the base file with calibration.mode1_target_hz = the
    fitted f1 (every other field as written there), checked by the strict reader."""
    mapping, _ = updated_arm_mapping(read_arm_mapping(base), mode1_target_hz=c.best,
                                     source=f"calibrated arm from {base}")
    return definition_yaml(mapping, header=[
        f"Calibrated arm {c.arm_key}: the twin's plant f1 fitted to measured results.",
        *_provenance(c, table, base=base),
        "calibration.mode1_target_hz is the fitted value; every other field is the base's."])


def calibrated_task_text(c: Calibration, table: ResultsTable, target: CalibrationTarget, *,
                         base: Path) -> str:
    """The task file of a time-scale fit (mbc_profiles.core.calibration.time_scaled_task)."""
    design_f1 = target.trials[0].task.design_f1_hz
    assert design_f1 is not None  # a task's families are designed against an f1
    mapping, _ = time_scaled_task(read_task_mapping(base), scale=c.best,
                                  design_f1_hz=design_f1,
                                  source=f"calibrated task from {base}")
    return definition_yaml(mapping, header=[
        f"Calibrated task of arm {c.arm_key}: the motion the rig executed, s = {c.best:.6g}.",
        *_provenance(c, table, base=base),
        f"t_m_s = s x {mapping['t_m_s'] / c.best:g} s, design_f1_hz = {design_f1:g} Hz / s: "
        "the same trial ids, each its motion run s times slower."])


def write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")


# -- output ------------------------------------------------------------------------------------

def _bound(v: float | None, unit: str) -> str:
    return "beyond the scan" if v is None else f"{v:.5g}{unit}"


def format_calibration(c: Calibration, table: ResultsTable) -> str:
    unit = f" {c.unit}" if c.unit else ""
    res = c.residual_unit
    lo, hi = c.interval
    lines = [
        f"calibrate: {table.source}: {len(c.trial_ids)} rows ({c.quantity}) of {c.arm_key}; "
        f"fitted {c.parameter} ({PARAMETERS[c.parameter].doc})",
        f"  best {c.parameter} = {c.best:.5g}{unit}; {c.confidence:.0%} profile-likelihood "
        f"interval [{_bound(lo, unit)}, {_bound(hi, unit)}] (σ̂ = {c.sigma:.3g} {res}; "
        f"{c.evaluations} model evaluations)",
        f"  {'agreement':<18s} {c.parameter:>12s} {'Spearman ρ':>11s} {'MAE':>9s}",
        f"  {'before (nominal)':<18s} {c.before.value:12.5g} {c.before.spearman_rho:11.3f} "
        f"{c.before.mean_abs_error:9.3f}",
        f"  {'after (best)':<18s} {c.after.value:12.5g} {c.after.spearman_rho:11.3f} "
        f"{c.after.mean_abs_error:9.3f}   (MAE in {res})",
    ]
    if c.engine_check_max_diff is not None:
        lines.append(f"  batch-engine check at the best value: max |model − engine| = "
                     f"{c.engine_check_max_diff:.2g} {res}")
    lines.append(f"  {'trial':<26s} {'measured':>10s} {'before':>10s} {'after':>10s} "
                 f"{'residual':>9s}")
    measured = {r.trial_id: r.value for r in table.rows}
    for tid in c.trial_ids:
        m_after = c.after.model[tid]
        lines.append(f"  {tid:<26s} {measured[tid]:10.4g} {c.before.model[tid]:10.4g} "
                     f"{m_after:10.4g} {_residual(measured[tid], m_after, c):9.3f}")
    if c.unexplained:
        lines.append(f"  unexplained at the best value (|residual| > {c.threshold:.3g} {res}):")
        for u in c.unexplained:
            where = ("outside it: no value in the scan explains it" if u.outside_bound
                     else "inside it")
            lines.append(f"    {u.trial_id}: measured {u.measured:.4g}, model {u.model:.4g}; "
                         f"the model's linear bound over the scan [{u.bound[0]:.4g}, "
                         f"{u.bound[1]:.4g}], {where}")
    else:
        lines.append(f"  unexplained at the best value (|residual| > {c.threshold:.3g} {res}): "
                     "none")
    if c.also_compatible:
        lines.append("  also compatible with the table (outside the interval): "
                     + ", ".join(f"{v:.5g}" for v in c.also_compatible))
    for tid, why in c.unused:
        lines.append(f"  not used: {tid}: {why}")
    return "\n".join(lines)


def _params_text(params: dict[str, float]) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in params.items())


def format_recommendation(r: Recommendation) -> str:
    unit = f" {r.unit}" if r.unit else ""
    lo, best, hi = r.values
    rec = r.recommended
    lines = [
        f"recommended for the calibrated twin: {rec.trial_id} ({rec.family}: "
        f"{_params_text(rec.params)}): reduction {rec.reduction_pct:.2f} % at {best:.5g}{unit}, "
        f"worst {rec.worst_reduction_pct:.2f} % over [{lo:.5g}, {hi:.5g}]{unit}; residual RMS "
        f"{rec.rms_mps2:.3g} m/s²",
        f"  rule: the largest worst-case reduction over the fit's interval, among the task's "
        f"{r.candidates} designs the rig can run ({len(r.infeasible)} cannot)",
        f"  sensor floor {r.floor_rms_mps2:.3g} m/s² (no motion); {r.within_noise} designs stay "
        f"below {WITHIN_NOISE_FACTOR:g} × the floor"
        + ("; the recommendation is among them: the ranking at the top is within noise"
           if r.top_within_noise else ""),
        "  best of each family:"]
    lines += [f"    {s.family:<4s} {s.trial_id:<26s} {s.reduction_pct:7.2f} % (worst "
              f"{s.worst_reduction_pct:.2f} %)" for s in r.best_per_family]
    return "\n".join(lines)


def _score_doc(s: DesignScore) -> dict[str, Any]:
    return {"trial_id": s.trial_id, "family": s.family, "params": s.params,
            "reduction_pct": s.reduction_pct, "worst_reduction_pct": s.worst_reduction_pct,
            "worst_at": s.worst_at, "rms_mps2": s.rms_mps2, "max_rms_mps2": s.max_rms_mps2}


def recommendation_document(r: Recommendation) -> dict[str, Any]:
    return {"values": list(r.values), "recommended": _score_doc(r.recommended),
            "best_per_family": [_score_doc(s) for s in r.best_per_family],
            "candidates": r.candidates,
            "infeasible": [{"trial_id": tid, "reason": why} for tid, why in r.infeasible],
            "floor_rms_mps2": r.floor_rms_mps2, "within_noise": r.within_noise,
            "top_within_noise": r.top_within_noise}


def _residual(measured: float, model: float, c: Calibration) -> float:
    return float(residuals(measured, model, c.quantity))


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def calibration_document(c: Calibration, table: ResultsTable, *, options: FitOptions,
                         recommendation: Recommendation,
                         written: dict[str, str]) -> dict[str, Any]:
    """The --json document (version OUTPUT_VERSION; docs/IDENTIFY.md)."""
    measured = {r.trial_id: r.value for r in table.rows}

    def agreement(a: Any) -> dict[str, Any]:
        return {"value": a.value, "spearman_rho": _finite(a.spearman_rho),
                "mean_abs_error": a.mean_abs_error, "objective": a.objective}

    return {
        "version": OUTPUT_VERSION, "tool": TOOL, "results": table.source, "arm": c.arm_key,
        "quantity": c.quantity, "residual_unit": c.residual_unit, "parameter": c.parameter,
        "unit": c.unit, "best": c.best, "interval": list(c.interval),
        "confidence": c.confidence, "sigma": c.sigma,
        "options": {"low": options.low, "high": options.high,
                    "scan_points": options.scan_points, "sigma_floor": options.sigma_floor,
                    "tolerance": options.tolerance, "engine_check": options.engine_check},
        "scan": [{"value": th, "objective": j} for th, j in c.scan],
        "also_compatible": list(c.also_compatible),
        "before": agreement(c.before), "after": agreement(c.after),
        "trials": [{"trial_id": tid, "measured": measured[tid],
                    "model_before": c.before.model[tid], "model_after": c.after.model[tid],
                    "residual_after": _residual(measured[tid], c.after.model[tid], c)}
                   for tid in c.trial_ids],
        "threshold": c.threshold,
        "unexplained": [{"trial_id": u.trial_id, "measured": u.measured, "model": u.model,
                         "residual": u.residual, "bound": list(u.bound),
                         "outside_bound": u.outside_bound} for u in c.unexplained],
        "unused": [{"trial_id": tid, "reason": why} for tid, why in c.unused],
        "engine_check_max_diff": c.engine_check_max_diff, "evaluations": c.evaluations,
        "recommendation": recommendation_document(recommendation), "written": written,
    }


def main(argv: Sequence[str] | None = None, *, stdout: TextIO | None = None,
         stderr: TextIO | None = None) -> int:
    out = stdout if stdout is not None else sys.stdout
    err = stderr if stderr is not None else sys.stderr
    args = build_parser().parse_args(None if argv is None else list(argv))
    try:
        check_writes(args)
        options = FitOptions(parameter=args.fit, low=args.low, high=args.high,
                             scan_points=args.scan_points, sigma_floor=args.sigma_floor,
                             tolerance=args.tolerance, confidence=args.confidence,
                             engine_check=not args.no_engine_check)
        target = calibration_target(arm=args.arm, arm_file=args.arm_file,
                                    task_file=args.task_file)
        table = read_results_table(args.results,
                                   known_ids=[t.trial_id for t in target.trials])
        result = calibrate(table, target, options=options)
        recommendation = recommend(target, result)
        texts: dict[Path, str] = {}
        if args.write_arm is not None:
            base = args.arm_file or shipped_arm_files()[target.arm_key]
            texts[args.write_arm] = calibrated_arm_text(result, table, base=base)
        if args.write_task is not None:
            base = args.task_file or shipped_task_files()[target.arm_key]
            texts[args.write_task] = calibrated_task_text(result, table, target, base=base)
    except (CalibrationError, ResultsTableError, SweepRequestError, DefinitionError,
            ArmUpdateError) as error:
        print(f"calibrate: {error}", file=err)
        return EXIT_USAGE
    written: dict[str, str] = {}
    for path, text in texts.items():
        try:
            write_text(path, text)
        except OSError as error:
            print(f"calibrate: {path} cannot be written: {error}", file=err)
            return EXIT_USAGE
        written["arm" if path == args.write_arm else "task"] = str(path)
    if args.json_path != "-":
        print(format_calibration(result, table), file=out)
        print(format_recommendation(recommendation), file=out)
        for kind, path_text in written.items():
            print(f"calibrated {kind} file: {path_text}", file=out)
    if args.json_path is not None:
        doc = calibration_document(result, table, options=options,
                                   recommendation=recommendation, written=written)
        text = json.dumps(doc, indent=2, allow_nan=False) + "\n"
        if args.json_path == "-":
            out.write(text)
        else:
            write_text(Path(args.json_path), text)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
