"""`ros2 run mbc_daq identify <bag | sweep dir>`: the arm's mode 1 (f1, ζ) from recordings.

For every bag, its residual window (the one `analyze` computes the RMS over) is identified
by two estimators that share no fitted quantity, each with a confidence interval
(mbc_daq.core.modal_id): a fit of the magnitude spectrum ("psd") and a damped-sinusoid
least-squares fit of the samples ("time-fit"); the next mode too where it stands above the
SNR rule. Per arm, each estimator's estimates are combined over the trials (inverse-variance
mean, interval widened by the Birge ratio when the trials disagree). Beside them, the design
f1 and the plant f1 each bag's trial descriptor records. A recording of another tool (no
descriptor, wall-clock stamps, only an Imu topic) is read as `analyze` reads it: give
--topic, --t-m and --t-start first.

Output: a table on stdout; --json FILE (fields in docs/IDENTIFY.md), --figure FILE.png (each
arm's residual spectrum with the estimates, the design f1 and the plant f1 marked);
--write-arm FILE.yaml: the arm file (base: --arm-file, else the bags' own arm definition)
with the identified mode 1 as its calibration target and damping (mbc_daq.identify_arm),
which sweeps take as it is.

Exit status: 0 done; 1 a bag is missing, incomplete or cannot be identified (the reason is
printed; the other bags are still reported), or no bag has a visible mode; 2 bad arguments,
bags that repeat a trial id, or an arm that cannot be written as asked (nothing written).
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from mbc_daq.bag import BagMetadata
from mbc_daq.bag.errors import BagError
from mbc_daq.bag_cli import (
    add_jobs_arguments,
    add_recording_arguments,
    options_from_args,
    write_json,
)
from mbc_daq.console import ProgressBar
from mbc_daq.core.modal_id import (
    ESTIMATORS,
    CombinedMode,
    CombinedValue,
    WindowIdentification,
    combine_modes,
)
from mbc_daq.core.modal_psd import MAX_MODES, MIN_SNR_DB
from mbc_daq.core.modal_window import CONFIDENCE, ModalIdError, ModeEstimate
from mbc_daq.identify_arm import (
    IdentifiedArm,
    WriteArmError,
    identified_arm,
    identified_arm_document,
)
from mbc_daq.offline.bag_analysis import OfflineOptions
from mbc_daq.offline.bag_identify import BagIdentification, IdentifyOptions, identify_bag
from mbc_daq.offline.errors import DuplicateTrialError, OfflineAnalysisError
from mbc_daq.offline.sweep_analysis import (
    BagProblem,
    ProgressCallback,
    check_unique_trial_ids,
    default_jobs,
    find_bags,
    map_bags,
    read_sweep_metadata,
)
from mbc_plant.arm_files import load_arm_file
from mbc_plant.cli_args import finite_number, integer
from mbc_plant.core.arm_update import ArmUpdateError
from mbc_plant.core.definition_io import DefinitionError
from mbc_plant.sim_time import SimTimeError

OUTPUT_VERSION = 2
"""Version of the --json document (docs/IDENTIFY.md; 2: arm_written)."""
TOOL = "mbc_daq.identify"
NO_ARM = "(no descriptor)"
"""The group of bags without a trial descriptor (a foreign recording belongs to no arm)."""

EXIT_OK = 0
EXIT_BAG_PROBLEM = 1
EXIT_USAGE = 2


def _confidence(text: str) -> float:
    value = finite_number("confidence", low=0.0, inclusive=False, unit="")(text)
    if not value < 1.0:
        raise argparse.ArgumentTypeError(f"confidence = {text} must lie in (0, 1)")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="identify", description=(__doc__ or "").splitlines()[0],
        epilog="Examples: identify bags/latest --json /tmp/id.json --figure /tmp/id.png; "
               "identify rig.bag --topic /imu --t-m 1.0 --t-start first. Without a trial "
               "descriptor in the bag (/mbc/trial or custom_data), give --t-m. A table of "
               "measured results is calibrated by `ros2 run mbc_profiles calibrate`.")
    p.add_argument("target", type=Path, help="a bag directory, or a directory of bags (sweep)")
    add_recording_arguments(p)
    p.add_argument("--min-snr-db", type=finite_number("min_snr_db", low=0.0, inclusive=True,
                                                      unit="dB"),
                   default=MIN_SNR_DB,
                   help=f"a mode counts as visible from this SNR over the noise (default "
                        f"{MIN_SNR_DB:g} dB)")
    p.add_argument("--max-modes", type=integer("max_modes", low=1, high=MAX_MODES),
                   default=MAX_MODES,
                   help=f"modes sought per window, 1…{MAX_MODES} (default {MAX_MODES}: mode 1 "
                        "and the next)")
    p.add_argument("--confidence", type=_confidence, default=CONFIDENCE,
                   help=f"level of every interval, in (0, 1) (default {CONFIDENCE:g})")
    p.add_argument("--json", dest="json_path", default=None,
                   help="also write machine-readable results to this file ('-' = stdout, "
                        "instead of the text); fields in docs/IDENTIFY.md")
    p.add_argument("--figure", dest="figure_path", type=Path, default=None,
                   help="also draw each arm's residual spectrum with the estimates, the "
                        "design f1 and the plant f1 into this PNG file")
    p.add_argument("--write-arm", type=Path, default=None,
                   help="write the identified arm file here (.yaml): the base arm with the "
                        "identified mode 1 as calibration.mode1_target_hz and its damping")
    p.add_argument("--arm-file", type=Path, default=None,
                   help="base of --write-arm (default: the arm definition in the bags' "
                        "descriptors)")
    p.add_argument("--arm", default=None,
                   help="the arm whose bags --write-arm uses, when the target holds several")
    add_jobs_arguments(p)
    return p


def check_write_arm(args: argparse.Namespace) -> None:
    """--write-arm's options, checked before any bag is read."""
    if args.write_arm is None:
        for flag, value in (("--arm-file", args.arm_file), ("--arm", args.arm)):
            if value is not None:
                raise WriteArmError(f"{flag} chooses the base of --write-arm; give --write-arm")
        return
    if args.write_arm.suffix.lower() not in (".yaml", ".yml"):
        raise WriteArmError(f"--write-arm {args.write_arm}: an arm file is YAML; give a name "
                            "ending in .yaml")
    if args.arm_file is not None:
        load_arm_file(args.arm_file)


def arm_to_write(r: IdentifyResult, args: argparse.Namespace) -> IdentifiedArm:
    """The identified arm of the chosen group (--arm, or the only one)."""
    groups = {a.arm: a for a in r.arms}
    names = ", ".join(groups)
    if args.arm is not None:
        if args.arm not in groups:
            raise WriteArmError(f"--arm {args.arm}: no bags of that arm under {r.root} "
                                f"(arms: {names or 'none'})")
        group = groups[args.arm]
    elif len(groups) == 1:
        (group,) = groups.values()
    else:
        raise WriteArmError(f"--write-arm: {r.root} holds bags of {len(groups)} arms "
                            f"({names}); choose one with --arm")
    descriptors = [t.analysis.descriptor for t in group.trials
                   if t.analysis.descriptor is not None]
    return identified_arm(group=group.arm, modes=group.combined, descriptors=descriptors,
                          arm_file=args.arm_file, source=r.root)


@dataclass(frozen=True)
class ArmResult:
    """The trials of one arm (or of no arm) and their modes combined."""

    arm: str
    trials: tuple[BagIdentification, ...]
    combined: tuple[CombinedMode, ...]
    """Per (mode, estimator) with at least one estimate, mode 1 first."""
    not_combined: tuple[tuple[int, str, str], ...]
    """(mode, estimator, why) where no trial has an estimate."""

    @property
    def design_f1_hz(self) -> tuple[float, ...]:
        return tuple(sorted({t.design_f1_hz for t in self.trials if t.design_f1_hz is not None}))

    @property
    def plant_f1_hz(self) -> tuple[float, ...]:
        return tuple(sorted({t.plant_f1_hz for t in self.trials if t.plant_f1_hz is not None}))

    def mode(self, *, estimator: str, mode: int = 1) -> CombinedMode | None:
        for c in self.combined:
            if c.estimator == estimator and c.mode == mode:
                return c
        return None


@dataclass(frozen=True)
class IdentifyResult:
    root: str
    arms: tuple[ArmResult, ...]
    problems: tuple[BagProblem, ...]


def _identify(options: OfflineOptions, how: IdentifyOptions, keep_window: bool, path: Path,
              metadata: BagMetadata | None) -> BagIdentification:
    return identify_bag(path, options=options, identify=how, metadata=metadata,
                        keep_window=keep_window)


def _order(b: BagIdentification) -> tuple[int, int, str]:
    d = b.analysis.descriptor
    return (0, d.trial_index, b.bag) if d is not None else (1, 0, b.bag)


def combine_arm(arm: str, trials: Sequence[BagIdentification], *, max_modes: int,
                confidence: float) -> ArmResult:
    """Every estimator's modes 1…max_modes combined over the arm's trials."""
    windows: dict[str, WindowIdentification] = {t.trial_id: t.identification for t in trials}
    combined: list[CombinedMode] = []
    missing: list[tuple[int, str, str]] = []
    for mode in range(1, max_modes + 1):
        for estimator in ESTIMATORS:
            try:
                combined.append(combine_modes(windows, estimator=estimator, mode=mode,
                                              confidence=confidence))
            except ModalIdError as err:
                missing.append((mode, estimator, str(err)))
    return ArmResult(arm=arm, trials=tuple(trials), combined=tuple(combined),
                     not_combined=tuple(missing))


def identify_target(target: Path, *, options: OfflineOptions, how: IdentifyOptions,
                    bags: Sequence[Path], jobs: int, keep_windows: bool,
                    progress: ProgressCallback | None = None) -> IdentifyResult:
    """Every bag identified (in ``jobs`` worker processes), grouped by arm and combined."""
    metadata = read_sweep_metadata(bags)
    check_unique_trial_ids(metadata)
    work = functools.partial(_identify, options, how, keep_windows)
    found: list[BagIdentification] = []
    problems: list[BagProblem] = []
    for item in map_bags(bags, metadata, work, jobs=jobs, progress=progress):
        if isinstance(item, BagProblem):
            problems.append(item)
        else:
            found.append(item)
    found.sort(key=_order)
    by_arm: dict[str, list[BagIdentification]] = {}
    for b in found:
        by_arm.setdefault(b.arm if b.arm is not None else NO_ARM, []).append(b)
    arms = tuple(combine_arm(arm, trials, max_modes=how.max_modes, confidence=how.confidence)
                 for arm, trials in by_arm.items())
    return IdentifyResult(root=str(target), arms=arms, problems=tuple(problems))


# -- text ------------------------------------------------------------------------------------

def pm(value: float, ci: tuple[float, float]) -> str:
    """'value ± half-width', to the half-width's second significant digit."""
    half = 0.5 * (ci[1] - ci[0])
    if not (math.isfinite(half) and half > 0.0):
        return f"{value:.6g}"
    digits = max(0, 1 - math.floor(math.log10(half)))
    return f"{value:.{digits}f} ± {half:.{digits}f}"


def _hz_list(values: tuple[float, ...]) -> str:
    return ", ".join(f"{v:.4g} Hz" for v in values) if values else "not recorded"


CELL = 20


def _est_cells(est: ModeEstimate | None) -> str:
    if est is None:
        return f"{'—':>{CELL}s} {'—':>{CELL}s}"
    return f"{pm(est.f_hz, est.f_ci_hz):>{CELL}s} {pm(est.zeta, est.zeta_ci):>{CELL}s}"


def _combined_text(c: CombinedMode) -> str:
    f, z = c.f_hz, c.zeta
    return (f"  mode {c.mode} {c.estimator:>8s}: f = {pm(f.value, f.ci)} Hz, "
            f"ζ = {pm(z.value, z.ci)} over {len(c.trial_ids)} trials "
            f"(Birge ratio {f.birge_ratio:.2f} / {z.birge_ratio:.2f}"
            f"{', intervals widened' if f.inflated or z.inflated else ''})"
            + (f"; {len(c.left_out)} left out" if c.left_out else ""))


def format_result(r: IdentifyResult, *, confidence: float) -> str:
    n_ok = sum(len(a.trials) for a in r.arms)
    lines = [f"identify: {r.root}: {n_ok + len(r.problems)} bags, {n_ok} identified, "
             f"{len(r.problems)} with problems; ± half-width of the {confidence:.0%} "
             "intervals"]
    for a in r.arms:
        lines.append(f"{a.arm}: design f1 {_hz_list(a.design_f1_hz)}; plant f1 "
                     f"{_hz_list(a.plant_f1_hz)} (descriptor)")
        lines.append(f"  {'trial':<26s} {'psd: f1 (Hz)':>{CELL}s} {'ζ':>{CELL}s}  "
                     f"{'time-fit: f1 (Hz)':>{CELL}s} {'ζ':>{CELL}s} {'SNR dB':>6s}  "
                     "next mode (Hz)")
        for t in a.trials:
            w = t.identification
            if w.excluded:
                lines.append(f"  {t.trial_id:<26s} excluded: {w.excluded}")
                continue
            psd = w.estimate(estimator=ESTIMATORS[0])
            fit = w.estimate(estimator=ESTIMATORS[1])
            snr = next((e.snr_db for e in (psd, fit) if e is not None), float("nan"))
            nxt = [e for e in (w.estimate(estimator=est, mode=2) for est in ESTIMATORS)
                   if e is not None]
            failures = "; ".join(f"{est} failed: {why}" for est, why in w.failures)
            lines.append(f"  {t.trial_id:<26s} {_est_cells(psd)}  {_est_cells(fit)} "
                         f"{snr:6.1f}  {f'{nxt[0].f_hz:.3f}' if nxt else '—'}"
                         + (f"  ({failures})" if failures else ""))
        lines += [_combined_text(c) for c in a.combined]
        lines += [f"  mode {m} {est:>8s}: not combined ({why})" for m, est, why in a.not_combined
                  if m == 1]
    if r.problems:
        lines.append("problems:")
        lines += [f"  {p.reason}" for p in r.problems]
    return "\n".join(lines)


# -- JSON ------------------------------------------------------------------------------------

def _estimate_doc(e: ModeEstimate) -> dict[str, Any]:
    return {"mode": e.mode, "estimator": e.estimator, "f_hz": e.f_hz, "f_ci_hz": list(e.f_ci_hz),
            "f_std_hz": e.f_std_hz, "zeta": e.zeta, "zeta_ci": list(e.zeta_ci),
            "zeta_std": e.zeta_std, "f_damped_hz": e.f_damped_hz, "snr_db": e.snr_db,
            "n_samples": e.n_samples}


def _value_doc(v: CombinedValue) -> dict[str, Any]:
    return {"value": v.value, "ci": list(v.ci), "std": v.std, "chi2": v.chi2, "dof": v.dof,
            "birge_ratio": v.birge_ratio, "inflated": v.inflated, "p_value": v.p_value}


def _trial_doc(t: BagIdentification) -> dict[str, Any]:
    w, a = t.identification, t.analysis
    return {"trial_id": t.trial_id, "bag": t.bag, "arm": t.arm, "family": t.family,
            "params": None if a.descriptor is None else dict(a.descriptor.params),
            "design_f1_hz": t.design_f1_hz, "plant_f1_hz": t.plant_f1_hz,
            "topic": a.topic, "axis": a.axis, "t_m_s": a.t_m_s, "t_r_s": a.t_r_s,
            "sample_rate_hz": a.sample_rate_hz, "rms_mps2": a.rms_mps2,
            "n_samples": w.n_samples, "duration_s": w.duration_s,
            "noise_floor_psd": w.noise_floor_psd, "excluded": w.excluded or None,
            "failures": [{"estimator": est, "reason": why} for est, why in w.failures],
            "estimates": [_estimate_doc(e) for e in w.estimates]}


def result_document(r: IdentifyResult, *, options: OfflineOptions, how: IdentifyOptions,
                    arm_written: dict[str, Any] | None = None) -> dict[str, Any]:
    """The --json document (version OUTPUT_VERSION; docs/IDENTIFY.md)."""
    return {
        "version": OUTPUT_VERSION, "tool": TOOL, "target": r.root,
        "options": {"topic": options.topic, "axis": options.axis, "t_m_s": options.t_m_s,
                    "t_r_s": options.t_r_s, "cutoff_hz": options.cutoff_hz,
                    "filter_order": options.filter_order, "t_start_ns": options.t_start_ns,
                    "t_start_first": options.start_at_first, "min_snr_db": how.min_snr_db,
                    "max_modes": how.max_modes, "confidence": how.confidence},
        "arms": [{
            "arm": None if a.arm == NO_ARM else a.arm,
            "design_f1_hz": list(a.design_f1_hz), "plant_f1_hz": list(a.plant_f1_hz),
            "combined": [{"mode": c.mode, "estimator": c.estimator, "f_hz": _value_doc(c.f_hz),
                          "zeta": _value_doc(c.zeta), "trial_ids": list(c.trial_ids),
                          "left_out": [{"trial_id": tid, "reason": why}
                                       for tid, why in c.left_out]} for c in a.combined],
            "not_combined": [{"mode": m, "estimator": est, "reason": why}
                             for m, est, why in a.not_combined],
            "trials": [_trial_doc(t) for t in a.trials],
        } for a in r.arms],
        "problems": [{"bag": p.bag, "reason": p.reason} for p in r.problems],
        "arm_written": arm_written,
    }


def main(argv: Sequence[str] | None = None, *, stdout: TextIO | None = None,
         stderr: TextIO | None = None) -> int:
    out = stdout if stdout is not None else sys.stdout
    err = stderr if stderr is not None else sys.stderr
    args = build_parser().parse_args(None if argv is None else list(argv))
    try:
        options = options_from_args(args)
        how = IdentifyOptions(min_snr_db=args.min_snr_db, max_modes=args.max_modes,
                              confidence=args.confidence)
        check_write_arm(args)
    except (OfflineAnalysisError, SimTimeError, WriteArmError, DefinitionError) as error:
        print(f"identify: {error}", file=err)
        return EXIT_USAGE
    if args.figure_path is not None and args.figure_path.suffix.lower() != ".png":
        print(f"identify: --figure {args.figure_path}: the figure is a PNG file; give a "
              "name ending in .png", file=err)
        return EXIT_USAGE
    try:
        bags = find_bags(args.target)
        if not bags:
            print(f"identify: no bags under {args.target} (a bag is a directory with "
                  "metadata.yaml and an .mcap file)", file=err)
            return EXIT_BAG_PROBLEM
        bar = None if args.quiet or len(bags) == 1 else ProgressBar(stream=err, every=None)
        result = identify_target(args.target, options=options, how=how, bags=bags,
                                 jobs=default_jobs() if args.jobs is None else args.jobs,
                                 keep_windows=args.figure_path is not None,
                                 progress=None if bar is None or not bar.shown else bar)
    except DuplicateTrialError as error:
        print(f"identify: {error}", file=err)
        return EXIT_USAGE
    except (OfflineAnalysisError, BagError) as error:
        print(f"identify: {error}", file=err)
        return EXIT_BAG_PROBLEM
    written: dict[str, Any] | None = None
    if args.write_arm is not None:
        try:
            arm = arm_to_write(result, args)
            args.write_arm.parent.mkdir(parents=True, exist_ok=True)
            args.write_arm.write_text(arm.text, encoding="utf-8")
        except (WriteArmError, DefinitionError, ArmUpdateError, OSError) as error:
            print(f"identify: {error}", file=err)
            return EXIT_USAGE
        written = identified_arm_document(arm, path=args.write_arm)
    if args.json_path != "-":
        print(format_result(result, confidence=how.confidence), file=out)
        if written is not None:
            print(f"identified arm file: {args.write_arm} ({written['arm']}: mode-1 target "
                  f"{written['mode1_target_hz']:.6g} Hz, damping × "
                  f"{written['damping_factor']:.4g}, from the {written['estimator']} "
                  "combination)", file=out)
    if args.json_path is not None:
        write_json(args.json_path, result_document(result, options=options, how=how,
                                                    arm_written=written), out)
    if args.figure_path is not None and result.arms:
        # imported here: matplotlib adds ~0.9 s and ~30 MB to every identify; only --figure
        # needs it (tests/foundation/test_layering.py)
        from mbc_daq.identify_figure import write_identify_figure

        try:
            write_identify_figure(args.figure_path, result)
        except (OSError, ValueError) as error:
            print(f"identify: the figure could not be written: {error}", file=err)
            return EXIT_BAG_PROBLEM
        print(f"figure: {args.figure_path}", file=err if args.json_path == "-" else out)
    for problem in result.problems:
        print(f"identify: {problem.reason}", file=err)
    if result.problems:
        return EXIT_BAG_PROBLEM
    if not any(a.mode(estimator=est) for a in result.arms for est in ESTIMATORS):
        print("identify: no bag has a mode above the noise floor", file=err)
        return EXIT_BAG_PROBLEM
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
