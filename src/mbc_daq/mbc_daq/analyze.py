"""`ros2 run mbc_daq analyze <bag-or-sweep-dir>`: residual RMS and reductions from bags alone.

For one bag (a directory with metadata.yaml and an MCAP file) it recomputes the trial's
residual RMS and says what it was computed from; for a sweep directory it analyses every
bag below it and prints, per arm, the reference and every trial's reduction ratio. The
numbers are those of the live analyzer (same functions, same arrays: mbc_daq.offline).

A sweep's bags are analysed in ``--jobs`` worker processes (default: one per CPU) with a
progress bar on stderr when stderr is a terminal (none with ``--quiet``, none in pipes and
logs). Two bags recording the same trial id (two sweeps under one directory) are refused
before any bag is read, from their metadata.yaml.

Exit status: 0 done; 1 a bag is missing, incomplete or cannot be analysed (the reason is
printed; the other bags of a sweep are still reported); 2 bad arguments, or bags that
repeat a trial id; 3 with --check-live, a recomputed RMS differs from the live one recorded
in the bag.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from mbc_daq.bag import is_bag_dir
from mbc_daq.bag.errors import BagError
from mbc_daq.bag_cli import (
    add_jobs_arguments,
    add_recording_arguments,
    options_from_args,
    write_json,
)
from mbc_daq.console import ProgressBar
from mbc_daq.core.analysis import ReductionReport
from mbc_daq.core.glink import GLinkConfig
from mbc_daq.core.recording import RATE_SNAP_TOLERANCE
from mbc_daq.offline.bag_analysis import BagAnalysis, OfflineOptions
from mbc_daq.offline.descriptor import DESCRIPTOR_KEY, LIVE_RMS_KEY
from mbc_daq.offline.errors import DuplicateTrialError, OfflineAnalysisError
from mbc_daq.offline.sweep_analysis import (
    SweepAnalysis,
    analyze_sweep,
    default_jobs,
    find_bags,
)
from mbc_plant import rig_topics as rt
from mbc_plant.sim_time import SimTimeError

OUTPUT_VERSION = 1
"""Version of the --json document."""

EXIT_OK = 0
EXIT_BAG_PROBLEM = 1
EXIT_USAGE = 2
EXIT_LIVE_MISMATCH = 3


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="analyze", description=(__doc__ or "").splitlines()[0],
        epilog="Without a trial descriptor in the bag (/mbc/trial or custom_data), give --t-m.")
    p.add_argument("target", type=Path, help="a bag directory, or a directory of bags (sweep)")
    add_recording_arguments(p)
    p.add_argument("--json", dest="json_path", default=None,
                   help="also write machine-readable results to this file ('-' = stdout, "
                        "instead of the text)")
    p.add_argument("--report", action="store_true",
                   help="also (re)write the sweep's report (report.html, tables/, figures/; "
                        "docs/REPORTS.md) from the bags alone")
    p.add_argument("--report-dir", type=Path, default=None,
                   help="with --report: write it here instead of into the sweep directory")
    add_jobs_arguments(p)
    p.add_argument("--check-live", action="store_true",
                   help=f"exit {EXIT_LIVE_MISMATCH} unless every bag's recomputed RMS equals "
                        f"the live one in its custom_data[{LIVE_RMS_KEY}] exactly")
    return p


# -- output ----------------------------------------------------------------------------------

def _params_text(params: Any) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in params.items()) if params else "no parameters"


def _order_text(order: int) -> str:
    suffix = {1: "st", 2: "nd", 3: "rd"}.get(order, "th")
    return f"{order}{suffix}-order"


def _live_text(a: BagAnalysis) -> str:
    if a.live_rms_mps2 is None:
        return f"live RMS: none recorded (custom_data[{LIVE_RMS_KEY}])"
    verdict = ("identical" if a.live_match
               else f"DIFFERS by {a.rms_mps2 - a.live_rms_mps2:+.3e} m/s²")
    return f"live RMS (custom_data): {a.live_rms_mps2!r} m/s², {verdict}"


def format_bag(a: BagAnalysis) -> str:
    """The one-bag report."""
    r = a.residual
    fs_g = GLinkConfig().range_g
    lines = [f"bag: {a.bag} (complete)"]
    d = a.descriptor
    if d is None:
        lines.append(f"trial: no descriptor ({rt.TRIAL} / custom_data[{DESCRIPTOR_KEY}]); "
                     f"analysed as {a.trial_id}")
    else:
        lines.append(f"trial: {d.trial_id} (arm {d.arm}, family {d.family}, "
                     f"{_params_text(d.params)}; descriptor from {a.descriptor_source})")
    lines += [
        f"acceleration: {a.topic}, axis {a.axis}, {a.n_samples} samples "
        f"({a.rail_count} at the ±{fs_g:g} g rails)",
        f"sample rate: {a.sample_rate_text()}",
        f"time: header stamps − {a.t_start_ns} ns (t = 0 at the motion start)",
        f"residual window: t_m = {a.t_m_s:g} s ({a.t_m_source}) ≤ t < t_m + t_r = "
        f"{a.t_m_s + a.t_r_s:g} s (t_r = {a.t_r_s:g} s, {a.t_r_source}): {r.n_window} samples, "
        f"{r.window_first_s:.6f} … {r.window_last_s:.6f} s",
        f"filter: {_order_text(a.filter_order)} Butterworth low-pass {a.cutoff_hz:g} Hz, "
        f"zero-phase over the {r.n_record}-sample record 0 ≤ t < {a.t_m_s + a.t_r_s:g} s",
        f"residual RMS: {a.rms_mps2!r} m/s²",
        _live_text(a),
    ]
    return "\n".join(lines)


def _distinct(values: Sequence[Any], fmt: Callable[[Any], str]) -> str:
    counts = Counter(values)
    if len(counts) == 1:
        return fmt(next(iter(counts)))
    return "varies: " + ", ".join(f"{fmt(v)} ({n} bags)" for v, n in sorted(counts.items()))


def _live_mark(a: BagAnalysis) -> str:
    return {None: "", True: "=", False: "≠"}[a.live_match]


def format_sweep(s: SweepAnalysis) -> str:
    """Per-arm tables: reference, every trial's RMS and reduction, best per family."""
    n_bags = len(s.analyses) + len(s.problems)
    lines = [f"analyze: {s.root}: {n_bags} bags, {len(s.analyses)} analysed, "
             f"{len(s.problems)} with problems"]
    if s.analyses:
        a0 = s.analyses
        lines += [
            f"  acceleration: {_distinct([a.topic for a in a0], str)}, axis "
            f"{_distinct([a.axis for a in a0], str)}; t_r = "
            f"{_distinct([a.t_r_s for a in a0], lambda v: f'{v:g} s')}",
            f"  filter: Butterworth, zero-phase; order "
            f"{_distinct([a.filter_order for a in a0], str)}, cut-off "
            f"{_distinct([a.cutoff_hz for a in a0], lambda v: f'{v:g} Hz')}",
        ]
        rates = _distinct([(a.sample_rate_hz, a.sample_rate_source) for a in a0],
                          lambda v: f"{v[0]:g} Hz from {v[1]}")
        lines.append(f"  sample rate: {rates}")
    by_id = {a.trial_id: a for a in s.described}
    report: ReductionReport = s.report
    best = report.best_by_family()
    for ref in report.references:
        if ref.trial_id is None:
            lines.append(f"{ref.arm}: no reference ({ref.note})")
        else:
            lines.append(f"{ref.arm}: reference {ref.trial_id}, RMS {ref.rms_mps2:.6f} m/s² "
                         f"(worst of {', '.join(ref.candidate_ids)})"
                         + (f"; {ref.note}" if ref.note else ""))
        lines.append(f"  {'trial':<26s} {'family':<6s} {'RMS (m/s²)':>12s} "
                     f"{'reduction (%)':>14s} {'live':>4s}  note")
        for row in (r for r in report.rows if r.arm == ref.arm):
            red = "" if row.reduction_pct is None else f"{row.reduction_pct:.2f}"
            rms = "" if row.rms_mps2 is None else f"{row.rms_mps2:.6f}"
            note = "; ".join(n for n in ("REFERENCE" if row.is_reference else "",
                                         "" if row.comparable else "not comparable",
                                         row.note) if n)
            lines.append(f"  {row.trial_id:<26s} {row.family:<6s} {rms:>12s} {red:>14s} "
                         f"{_live_mark(by_id[row.trial_id]):>4s}  {note}".rstrip())
        for (arm, family), row in sorted(best.items()):
            if arm == ref.arm:
                lines.append(f"  best {family}: {row.trial_id}, RMS {row.rms_mps2:.6f} m/s², "
                             f"reduction {row.reduction_pct:.1f} %")
    if s.undescribed:
        lines.append("bags without a trial descriptor (in no arm's table):")
        lines += [f"  {a.bag}: RMS {a.rms_mps2!r} m/s² (t_m = {a.t_m_s:g} s)"
                  for a in s.undescribed]
    if s.problems:
        lines.append("problems:")
        lines += [f"  {p.reason}" for p in s.problems]
    return "\n".join(lines)


def results_document(s: SweepAnalysis, *, mode: str, options: OfflineOptions) -> dict[str, Any]:
    """The --json document (version OUTPUT_VERSION)."""
    report = s.report
    return {
        "version": OUTPUT_VERSION,
        "tool": "mbc_daq.analyze",
        "mode": mode,
        "target": s.root,
        "options": {"topic": options.topic, "axis": options.axis, "t_m_s": options.t_m_s,
                    "t_r_s": options.t_r_s, "cutoff_hz": options.cutoff_hz,
                    "filter_order": options.filter_order, "t_start_ns": options.t_start_ns,
                    "t_start_first": options.start_at_first,
                    "rate_snap_tolerance": RATE_SNAP_TOLERANCE},
        "bags": [a.to_dict() for a in s.analyses],
        "references": [{"arm": r.arm, "trial_id": r.trial_id, "rms_mps2": r.rms_mps2,
                        "candidate_ids": list(r.candidate_ids), "saturated": r.saturated,
                        "note": r.note} for r in report.references],
        "rows": [{"trial_id": r.trial_id, "arm": r.arm, "family": r.family,
                  "rms_mps2": r.rms_mps2, "reduction_pct": r.reduction_pct,
                  "saturated": r.saturated, "comparable": r.comparable,
                  "is_reference": r.is_reference, "note": r.note} for r in report.rows],
        "best_by_family": [{"arm": arm, "family": family, "trial_id": r.trial_id,
                            "rms_mps2": r.rms_mps2, "reduction_pct": r.reduction_pct}
                           for (arm, family), r in sorted(report.best_by_family().items())],
        "problems": [{"bag": p.bag, "reason": p.reason} for p in s.problems],
    }


def main(argv: Sequence[str] | None = None, *, stdout: TextIO | None = None,
         stderr: TextIO | None = None) -> int:
    out = stdout if stdout is not None else sys.stdout
    err = stderr if stderr is not None else sys.stderr
    args = build_parser().parse_args(None if argv is None else list(argv))
    try:
        options = options_from_args(args)
    except (OfflineAnalysisError, SimTimeError) as error:
        print(f"analyze: {error}", file=err)
        return EXIT_USAGE
    target: Path = args.target
    if args.report_dir is not None and not args.report:
        print("analyze: --report-dir needs --report", file=err)
        return EXIT_USAGE
    try:
        single = target.exists() and is_bag_dir(target.resolve())
        if args.report and single:
            print(f"analyze: --report needs a sweep directory; {target} is one bag",
                  file=err)
            return EXIT_USAGE
        bags = find_bags(target)
        if not bags:
            print(f"analyze: no bags under {target} (a bag is a directory with "
                  "metadata.yaml and an .mcap file)", file=err)
            return EXIT_BAG_PROBLEM
        bar = None if args.quiet or single else ProgressBar(stream=err, every=None)
        sweep = analyze_sweep(target, options=options, bags=bags,
                              jobs=default_jobs() if args.jobs is None else args.jobs,
                              progress=None if bar is None or not bar.shown else bar)
    except DuplicateTrialError as error:
        print(f"analyze: {error}", file=err)
        return EXIT_USAGE
    except (OfflineAnalysisError, BagError) as error:
        print(f"analyze: {error}", file=err)
        return EXIT_BAG_PROBLEM
    mode = "bag" if single else "sweep"
    if args.json_path != "-":
        if single and sweep.analyses:
            print(format_bag(sweep.analyses[0]), file=out)
        elif not single:
            print(format_sweep(sweep), file=out)
    if args.json_path is not None:
        write_json(args.json_path, results_document(sweep, mode=mode, options=options), out)
    if args.report:
        # imported here: the report's matplotlib adds ~30 MB and ~0.9 s to every analyze
        # (measured, 127 -> 157 MB); only --report needs it (tests/foundation/test_layering.py)
        from mbc_daq.report import render_report_from_analysis, summary_paths

        try:
            files = render_report_from_analysis(target, sweep, options=options,
                                                output_dir=args.report_dir)
        except (OSError, ValueError) as error:
            print(f"analyze: the report could not be written: {error}", file=err)
            return EXIT_BAG_PROBLEM
        for line in summary_paths(files):
            print(line, file=err if args.json_path == "-" else out)
    for problem in sweep.problems:
        print(f"analyze: {problem.reason}", file=err)
    if sweep.problems:
        return EXIT_BAG_PROBLEM
    if args.check_live:
        bad = [a for a in sweep.analyses if a.live_match is not True]
        for a in bad:
            why = "no live RMS recorded" if a.live_rms_mps2 is None else (
                f"live {a.live_rms_mps2!r} ≠ recomputed {a.rms_mps2!r} m/s²")
            print(f"analyze: {a.bag}: {why}", file=err)
        if bad:
            return EXIT_LIVE_MISMATCH
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
