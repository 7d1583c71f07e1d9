"""Resuming a graph sweep in the same output directory, and checking it can be written.

Rule: running the same request again with the same ``output_dir`` resumes. The directory's
``summary.json`` (complete or not, schema 1) must come from the same request: same settings,
arms, families, grids, design frequencies and versions of our three packages; otherwise
:class:`ResumeMismatchError` names what differs and nothing is touched. Each finished trial is
verified (status ok: bag complete per ``check_bag`` and its custom_data descriptor and live RMS
equal to the record; infeasible: nothing to verify) and kept; everything else (missing, failed,
unverifiable) is run again. A stale bag directory of a trial to be re-run is removed only if it
holds nothing but bag files.

Output safety: :func:`check_output_dir` refuses, before the first trial, a directory that cannot
be created or written and a disk with less free space than the bags are estimated to need.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mbc_daq.bag import check_bag, is_bag_file, read_bag_metadata
from mbc_daq.core.results import (
    SCHEMA_VERSION,
    STATUS_INFEASIBLE,
    STATUS_OK,
    ResultsSchemaError,
    TrialRecord,
)
from mbc_daq.offline.descriptor import LIVE_RMS_KEY, custom_data_descriptor
from mbc_daq.offline.errors import OfflineAnalysisError
from mbc_plant.core.arm_model import arm_to_mapping
from mbc_plant.core.definition_io import differences
from mbc_plant.trial_descriptor import DescriptorError
from mbc_profiles.core.doe import GRID_FAMILIES, Trial, grid_field
from mbc_profiles.core.families import family_spec
from mbc_profiles.core.records import settings_dict
from mbc_profiles.core.task import task_to_mapping
from mbc_profiles.sweep.request import REFERENCE_AUTO, SWEEP_FAMILIES, SweepRequest
from mbc_profiles.trial_msg import trial_from_descriptor

SUMMARY_NAME = "summary.json"
OUR_PACKAGES = ("mbc_profiles", "mbc_plant", "mbc_daq")
"""Distributions whose versions must match for a resume (the libraries may differ)."""

BAG_BYTES_PER_SIMULATED_S = 270_000
"""Bag size per simulated second of a trial (measured: the 7 L363 M2 trials at t_r 0.5 s wrote
2 747 182 bytes for 10.5 simulated s = 262 kB/s; a full sweep ~190 MB per 766 s = 248 kB/s;
rounded up). Used only to estimate the disk space a sweep needs."""

DISK_MARGIN_BYTES = 16 * 1024 * 1024
"""Free space kept on top of the estimate (summary.json, report, file-system slack)."""


class ResumeMismatchError(ValueError):
    """output_dir holds a sweep of a different request (or an unreadable summary)."""


class OutputDirError(OSError):
    """output_dir cannot be written, or its disk is too small for the sweep."""


def request_identity(request: SweepRequest) -> dict[str, Any]:
    """What makes two runs the same sweep (plain JSON values), kept in summary.extra."""
    # The paper's grids always, another family's only when it runs: earlier summaries resume.
    kept_fields = {grid_field(f, p) for f in GRID_FAMILIES
                   if f in SWEEP_FAMILIES or f in request.families
                   for p in family_spec(f).param_names}
    trials_grids = {arm: {k: list(v) for k, v in dataclasses.asdict(request.grid(arm)).items()
                          if k in kept_fields}
                    for arm in request.arms}
    identity: dict[str, Any] = {
        "arms": list(request.arms), "families": list(request.families),
        "grids": trials_grids,
        "design_f1_hz": {arm: request.design_f1(arm) for arm in request.arms},
        "arm_definitions": {arm: arm_to_mapping(request.arm(arm)) for arm in request.arms},
        "task_definitions": {arm: task_to_mapping(request.task(arm)) for arm in request.arms}}
    if request.reference != (REFERENCE_AUTO,):  # absent when auto: earlier summaries resume
        identity["reference"] = list(request.reference)
    if request.trajectory is not None:
        identity[TRAJECTORY_KEY] = request.trajectory.digest
    if request.designs:
        identity["designs"] = [t.trial_id for t in request.designs]
    return identity


TRAJECTORY_KEY = "trajectory_sha256"
"""request_identity's key of the trajectory family's samples (their SHA-256)."""


def _trajectory_difference(there: object, request: SweepRequest) -> str:
    """What changed about the trajectory, naming the file."""
    if request.trajectory is None:
        return (f"trajectory: the sweep ran a trajectory (samples sha256 {there}), this "
                "request has none; add families trajectory and its file")
    source, now = request.trajectory.source, request.trajectory.digest
    if there is None:
        return (f"trajectory {source}: this request adds it (the sweep ran none); remove it "
                "from families")
    return (f"trajectory {source} changed: its samples' sha256 is {now[:12]}… now, "
            f"{str(there)[:12]}… when the sweep ran it; give the file the sweep ran")


@dataclass(frozen=True)
class ResumeState:
    """What a previous run in the same output_dir left that can be kept."""

    sweep_id: str
    kept: Mapping[str, TrialRecord]
    """Verified records by trial id."""
    redo: Mapping[str, str]
    """Trial id → why a recorded trial is run again (failed, bag incomplete, mismatch)."""


def load_resume_state(output_dir: Path, request: SweepRequest, *,
                      software: Mapping[str, str]) -> ResumeState | None:
    """The verified trials of a previous run in output_dir; None if there is no summary.json.

    Raises ResumeMismatchError (naming each difference) when the summary is unreadable or
    belongs to another request; reads only, never writes.
    """
    path = output_dir / SUMMARY_NAME
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ResumeMismatchError(f"{path} is unreadable ({err}); move it away or choose "
                                  "another output_dir") from None
    if not isinstance(data, dict) or data.get("schema_version") != SCHEMA_VERSION:
        version = data.get("schema_version") if isinstance(data, dict) else None
        raise ResumeMismatchError(f"{path}: schema_version {version!r} is not "
                                  f"{SCHEMA_VERSION}; choose another output_dir")
    differences = _differences(data, request, software=software)
    if differences:
        raise ResumeMismatchError(
            f"{path} is from a different sweep request, so output_dir cannot be resumed: "
            + "; ".join(differences) + ". Use the same parameters or another output_dir")
    wanted = {t.trial_id: t for t in request.trials()}
    kept: dict[str, TrialRecord] = {}
    redo: dict[str, str] = {}
    for row in data.get("trials", []):
        record = _record(row, path=path)
        if record.trial_id not in wanted:
            raise ResumeMismatchError(f"{path}: trial {record.trial_id!r} is not in this "
                                      "request; choose another output_dir")
        problem = verify_record(record, request=request, trial=wanted[record.trial_id])
        if problem:
            redo[record.trial_id] = problem
        else:
            kept[record.trial_id] = record
    return ResumeState(sweep_id=str(data.get("sweep_id", "")), kept=kept, redo=redo)


def _differences(data: Mapping[str, Any], request: SweepRequest, *,
                 software: Mapping[str, str]) -> list[str]:
    out: list[str] = []
    if data.get("engine") != "graph":
        out.append(f"engine {data.get('engine')!r} is not 'graph'")
    ours = json.loads(json.dumps(settings_dict(request.settings)))
    theirs = data.get("settings", {})
    for key in sorted(set(ours) | set(theirs)):
        if ours.get(key) != theirs.get(key):
            out.append(f"settings.{key}: {theirs.get(key)!r} there, {ours.get(key)!r} now")
    identity = json.loads(json.dumps(request_identity(request)))
    recorded = data.get("extra", {}).get("request", {})
    for key in sorted(set(identity) | ({TRAJECTORY_KEY} & set(recorded))):
        if key.endswith("_definitions"):  # name the changed fields of an arm or task file
            out.extend(f"{key[:-1]} {d}" for d in differences(recorded.get(key, {}),
                                                               identity[key]))
        elif key == TRAJECTORY_KEY and recorded.get(key) != identity.get(key):
            out.append(_trajectory_difference(recorded.get(key), request))
        elif recorded.get(key) != identity[key]:
            out.append(f"{key}: {recorded.get(key)!r} there, {identity[key]!r} now")
    for name in OUR_PACKAGES:
        there = data.get("software", {}).get(name)
        if there != software.get(name):
            out.append(f"software {name}: {there!r} there, {software.get(name)!r} now")
    return out


def _record(row: Any, *, path: Path) -> TrialRecord:
    trial_id = row.get("trial_id") if isinstance(row, dict) else None
    try:
        return TrialRecord.from_mapping(row, where=f"{path}: trial {trial_id!r}")
    except ResultsSchemaError as err:
        raise ResumeMismatchError(f"{err}; choose another output_dir") from None


def verify_record(record: TrialRecord, *, request: SweepRequest, trial: Trial) -> str:
    """Why a recorded trial cannot be kept ('' when it can); ``trial``: the request's."""
    if record.status == STATUS_INFEASIBLE:
        return ""
    if record.status != STATUS_OK:
        return f"status {record.status} ({record.reason})"
    if record.bag is None or record.rms_mps2 is None:
        return "ok but no bag or no RMS recorded"
    completeness = check_bag(record.bag)
    if not completeness.complete:
        return f"bag incomplete: {completeness.reason}"
    metadata = read_bag_metadata(record.bag)
    custom = metadata.custom_data
    try:
        info = custom_data_descriptor(metadata, bag=record.bag)
    except OfflineAnalysisError as err:
        return f"bag descriptor unreadable: {err}"
    if info is None:
        return "bag descriptor unreadable: its metadata.yaml custom_data records none"
    settings = request.settings
    expected = (record.trial_id, record.arm, record.family, dict(record.params),
                settings.t_r_s, settings.glink.sample_rate_hz)
    found = (info.trial_id, info.arm, info.family, dict(info.params), info.t_r_s,
             info.daq_rate_hz)
    if found != expected:
        return f"bag descriptor {found!r} differs from the record {expected!r}"
    try:  # the move the bag's descriptor describes is this request's (a trajectory's samples)
        rebuilt = trial_from_descriptor(info)
    except DescriptorError as err:
        return f"bag descriptor does not rebuild its trial: {err}"
    if (rebuilt.definition or {}) != (trial.definition or {}):
        return "bag descriptor's profile_definition differs from this request's move"
    try:
        live_rms = float(custom.get(LIVE_RMS_KEY, "nan"))
    except ValueError:
        live_rms = math.nan
    if live_rms != record.rms_mps2:
        return f"bag live RMS {live_rms!r} differs from the record {record.rms_mps2!r}"
    return ""


def remove_stale_bag(bag_dir: Path, *, output_dir: Path) -> bool:
    """Remove a trial's bag directory if it is inside output_dir and holds only bag files.

    True when removed (or absent); False when it holds anything else (left alone, so the
    trial fails naming it rather than losing a user's file).
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.exists():
        return True
    if Path(os.path.realpath(bag_dir)).parent != Path(os.path.realpath(output_dir)):
        return False
    if not bag_dir.is_dir() or bag_dir.is_symlink():
        return False
    entries = list(bag_dir.iterdir())
    if not all(is_bag_file(e) for e in entries):
        return False
    for entry in entries:
        entry.unlink()
    bag_dir.rmdir()
    return True


def estimated_bag_bytes(request: SweepRequest, *, skip: Sequence[str] = ()) -> int:
    """Bytes the bags of the request's trials (except ``skip``) are estimated to take."""
    skipped = set(skip)
    simulated_s = sum(t.profile.t_m_s + request.settings.t_r_s for t in request.trials()
                      if t.trial_id not in skipped and t.profile.feasible)
    return math.ceil(simulated_s * BAG_BYTES_PER_SIMULATED_S)


def check_output_dir(output_dir: Path, *, need_bytes: int) -> None:
    """Refuse an output_dir that cannot be created/written or whose disk is too small.

    Leaves nothing behind: whether a directory can be made where output_dir would go is
    tried with a temporary one, removed at once (permission bits alone do not tell: root
    may write anywhere by them, yet not in /proc or on a read-only mount).
    """
    existing = Path(os.path.abspath(output_dir))
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise OutputDirError(f"output_dir {output_dir}: {existing} is not a directory, so "
                             "it cannot be created; choose another output_dir")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".mbc-write-check-", dir=existing))
    except OSError as error:
        raise OutputDirError(f"output_dir {output_dir}: {existing} is not writable "
                             f"({error.strerror}); choose a writable output_dir") from None
    free = shutil.disk_usage(existing).free
    if free < need_bytes + DISK_MARGIN_BYTES:
        raise OutputDirError(
            f"output_dir {output_dir}: {free / 1e6:.1f} MB free on its disk, the sweep needs "
            f"≈ {(need_bytes + DISK_MARGIN_BYTES) / 1e6:.1f} MB ({need_bytes / 1e6:.1f} MB of "
            f"bags at {BAG_BYTES_PER_SIMULATED_S / 1e3:.0f} kB per simulated second + "
            f"{DISK_MARGIN_BYTES / 1e6:.0f} MB margin); free space or choose another output_dir")


__all__ = ["BAG_BYTES_PER_SIMULATED_S", "OutputDirError", "ResumeMismatchError",
           "ResumeState", "check_output_dir", "estimated_bag_bytes", "load_resume_state",
           "remove_stale_bag", "request_identity", "verify_record"]
