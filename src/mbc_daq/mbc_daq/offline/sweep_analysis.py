"""Every bag below a directory: results in trial order, problems, per-arm reductions.

A bag that cannot be analysed becomes a :class:`BagProblem` and the others go on. Two bags of
one trial id (two sweeps under one root) are refused: from their metadata.yaml before any
MCAP file is read, and again after the analysis for ids only the /mbc/trial messages record.
The reference and reductions are :func:`mbc_daq.core.analysis.reduction_table` of the bags'
results, each arm by the reference rule its bags' descriptors carry (the sweep's: the task
file's r_z, ζ, ``reference:=none`` or a named trial; bags of one arm that disagree are
refused). The bags can be analysed in forked worker processes (the same results, in the same
order).
"""

from __future__ import annotations

import dataclasses
import functools
import multiprocessing
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from mbc_daq.bag import BagMetadata, is_bag_dir, read_bag_metadata
from mbc_daq.bag.errors import BagError
from mbc_daq.bag.metadata import METADATA_FILENAME
from mbc_daq.core.analysis import ReductionReport, ReferenceRule, reduction_table
from mbc_daq.offline.bag_analysis import BagAnalysis, OfflineOptions, analyze_bag
from mbc_daq.offline.descriptor import metadata_trial_id
from mbc_daq.offline.errors import DuplicateTrialError, OfflineAnalysisError

T = TypeVar("T")
ProgressCallback = Callable[[int, int, str], None]
"""``progress(done, total, current)`` after each analysed bag (current: its directory name)."""


@dataclass(frozen=True)
class BagProblem:
    """A bag that could not be analysed, and why."""

    bag: str
    reason: str


@dataclass(frozen=True)
class SweepAnalysis:
    """Every bag below a directory: results (trial order), problems, per-arm reductions."""

    root: str
    analyses: tuple[BagAnalysis, ...]
    problems: tuple[BagProblem, ...]
    report: ReductionReport
    arm_rules: Mapping[str, ReferenceRule] = dataclasses.field(default_factory=dict)
    """Each arm's reference rule, from its bags (what ``report`` applied)."""

    @property
    def described(self) -> tuple[BagAnalysis, ...]:
        return tuple(a for a in self.analyses if a.descriptor is not None)

    @property
    def undescribed(self) -> tuple[BagAnalysis, ...]:
        return tuple(a for a in self.analyses if a.descriptor is None)


def find_bags(root: str | os.PathLike[str]) -> list[Path]:
    """`root` itself if it is a bag, else every bag below it (symlinks such as `latest`
    are not followed, so a sweep is never counted twice), sorted by path."""
    base = Path(root)
    if not base.exists():
        raise OfflineAnalysisError(f"{base} does not exist")
    base = base.resolve()
    if is_bag_dir(base):
        return [base]
    if not base.is_dir():
        raise OfflineAnalysisError(f"{base} is neither a bag directory nor a sweep directory")
    found: list[Path] = []
    for dirpath, dirnames, _ in os.walk(base, followlinks=False):
        here = Path(dirpath)
        if here != base and is_bag_dir(here):
            found.append(here)
            dirnames.clear()
            continue
        dirnames.sort()
    return sorted(found)


def default_jobs() -> int:
    """Worker processes of a sweep analysis by default: the CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _trial_order(a: BagAnalysis) -> tuple[int, int, str]:
    """The live sweep's order (trial_index), bags without a descriptor last, by path."""
    return (0, a.descriptor.trial_index, a.bag) if a.descriptor is not None else (1, 0, a.bag)


def _refuse_duplicates(bags_by_id: Mapping[str, Sequence[str]]) -> None:
    duplicates = {tid: bags for tid, bags in bags_by_id.items() if len(bags) > 1}
    if not duplicates:
        return
    shown = sorted(duplicates.items())
    lines = [f"  {tid}: {', '.join(bags)}" for tid, bags in shown[:10]]
    if len(shown) > 10:
        lines.append(f"  … and {len(shown) - 10} more")
    raise DuplicateTrialError(
        f"{len(duplicates)} trial id(s) recorded by more than one bag (two sweeps under one "
        "directory?); analyse one sweep directory at a time:\n" + "\n".join(lines))


def read_sweep_metadata(paths: Sequence[Path]) -> dict[Path, BagMetadata]:
    """Each bag's parsed metadata.yaml, for the bags whose metadata.yaml is readable (the
    others are left to analyze_bag, which says what is wrong with them)."""
    out: dict[Path, BagMetadata] = {}
    for path in paths:
        if (path / METADATA_FILENAME).is_file():
            try:
                out[path] = read_bag_metadata(path)
            except (BagError, OSError, UnicodeDecodeError):
                continue
    return out


def check_unique_trial_ids(metadata: Mapping[Path, BagMetadata]) -> None:
    """DuplicateTrialError naming every trial id that more than one bag's metadata.yaml
    records, with those bags' paths; reads no MCAP file."""
    bags_by_id: dict[str, list[str]] = {}
    for path, meta in metadata.items():
        trial_id = metadata_trial_id(meta)
        if trial_id is not None:
            bags_by_id.setdefault(trial_id, []).append(str(path))
    _refuse_duplicates(bags_by_id)


BagWork = Callable[[Path, BagMetadata | None], T]
"""``work(bag, metadata)``: what is done with one bag (a module-level function or a
functools.partial of one, so worker processes can receive it)."""


def _work_or_problem(work: BagWork[T], path: Path,
                     metadata: BagMetadata | None) -> T | BagProblem:
    try:
        return work(path, metadata)
    except (OfflineAnalysisError, BagError) as err:
        return BagProblem(bag=str(path), reason=str(err))
    except Exception as err:  # one unreadable bag must not hide the others' results
        return BagProblem(bag=str(path), reason=f"{path}: {type(err).__name__}: {err}")


def map_bags(paths: Sequence[Path], metadata: Mapping[Path, BagMetadata], work: BagWork[T],
             *, jobs: int, progress: ProgressCallback | None) -> list[T | BagProblem]:
    """``work`` of every path (a bag it raises on becomes a BagProblem), in this process or in
    ``jobs`` worker processes (forked: they start with this process's modules loaded);
    results in the order of ``paths``."""
    total = len(paths)
    results: dict[int, T | BagProblem] = {}
    if jobs <= 1 or total <= 1:
        for i, path in enumerate(paths):
            results[i] = _work_or_problem(work, path, metadata.get(path))
            if progress is not None:
                progress(i + 1, total, path.name)
        return [results[i] for i in range(total)]
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else None)
    try:
        with ProcessPoolExecutor(max_workers=min(jobs, total), mp_context=context) as pool:
            futures = {pool.submit(_work_or_problem, work, path, metadata.get(path)): i
                       for i, path in enumerate(paths)}
            for done, future in enumerate(as_completed(futures), start=1):
                i = futures[future]
                results[i] = future.result()
                if progress is not None:
                    progress(done, total, paths[i].name)
    except BrokenProcessPool as err:
        raise OfflineAnalysisError(
            f"an analysis worker process died ({err}); analyse in this process with "
            "--jobs 1") from None
    return [results[i] for i in range(total)]


def _analyze(options: OfflineOptions | None, path: Path,
             metadata: BagMetadata | None) -> BagAnalysis:
    return analyze_bag(path, options=options, metadata=metadata)


def arm_rules_of(analyses: Sequence[BagAnalysis]) -> dict[str, ReferenceRule]:
    """Each arm's reference rule as its bags carry it; OfflineAnalysisError naming two bags of
    one arm whose rules differ (bags of two sweeps under one directory?)."""
    rules: dict[str, tuple[ReferenceRule, str]] = {}
    for a in analyses:
        rule = a.reference_rule
        if a.descriptor is None or rule is None:
            continue
        arm = a.descriptor.arm
        first = rules.setdefault(arm, (rule, a.bag))
        if first[0] != rule:
            raise OfflineAnalysisError(
                f"arm {arm}: the bags state different reference rules ({first[1]}: "
                f"{first[0]}; {a.bag}: {rule}); analyse the bags of one sweep at a time")
    return {arm: rule for arm, (rule, _) in rules.items()}


def analyze_sweep(root: str | os.PathLike[str], *, options: OfflineOptions | None = None,
                  bags: Sequence[Path] | None = None, jobs: int = 1,
                  progress: ProgressCallback | None = None) -> SweepAnalysis:
    """Analyse every bag below root (or ``bags``); see the module doc. ``jobs`` > 1 analyses
    them in that many worker processes; ``progress`` is called after each bag."""
    if jobs < 1:
        raise OfflineAnalysisError(f"jobs = {jobs} must be ≥ 1")
    paths = find_bags(root) if bags is None else list(bags)
    metadata = read_sweep_metadata(paths)
    check_unique_trial_ids(metadata)
    analyses: list[BagAnalysis] = []
    problems: list[BagProblem] = []
    for result in map_bags(paths, metadata, functools.partial(_analyze, options), jobs=jobs,
                           progress=progress):
        if isinstance(result, BagProblem):
            problems.append(result)
        else:
            analyses.append(result)
    analyses.sort(key=_trial_order)
    bags_by_id: dict[str, list[str]] = {}
    for a in analyses:
        if a.descriptor is not None:
            bags_by_id.setdefault(a.trial_id, []).append(a.bag)
    _refuse_duplicates(bags_by_id)
    measurements = [m for m in (a.measurement() for a in analyses) if m is not None]
    rules = arm_rules_of(analyses)
    return SweepAnalysis(root=str(root), analyses=tuple(analyses), problems=tuple(problems),
                         report=reduction_table(measurements, arm_rules=rules),
                         arm_rules=rules)


__all__ = ["BagProblem", "BagWork", "ProgressCallback", "SweepAnalysis", "analyze_sweep",
           "arm_rules_of", "check_unique_trial_ids", "default_jobs", "find_bags", "map_bags",
           "read_sweep_metadata"]
