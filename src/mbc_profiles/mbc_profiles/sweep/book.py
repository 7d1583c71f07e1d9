"""A graph sweep's records by design position, and the summary so far (SweepBook).

Shared by the in-process loop (mbc_profiles.sweep.inprocess) and the pool dispatcher
(mbc_profiles.sweep.dispatch); it imports neither.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

from mbc_daq.core.results import STATUS_FAILED, SweepSummary, TrialRecord
from mbc_plant.core.plant import PlantModel
from mbc_profiles.core.command import trial_tick_count
from mbc_profiles.core.records import summarise
from mbc_profiles.sweep.output import software_versions
from mbc_profiles.sweep.request import SweepRequest, plant_variants_extra
from mbc_profiles.sweep.resume import remove_stale_bag, request_identity


class SweepBook:
    """The records of a sweep by design position, kept ones included; the summary so far."""

    def __init__(self, request: SweepRequest, *, sweep_id: str, plants: dict[str, PlantModel],
                 kept: dict[str, TrialRecord]) -> None:
        self.request = request
        self.trials = request.trials()
        self.sweep_id = sweep_id
        self.plants = plants
        self.kept = kept
        self.records: dict[int, TrialRecord] = {}
        self.ticks = 0
        self.simulated_s = 0.0
        # What every summary of this sweep says besides its records: fixed by the request and
        # this process, and 20-25 ms to derive (the design rebuilt for the added reference
        # ids, every package's metadata read for the versions), so derived once rather than
        # at every checkpoint
        self._arms = {a: request.arm(a) for a in request.arms}
        self._tasks = {a: request.move_task(a) for a in request.arms}
        self._arm_rules = request.reference_rules()
        self._added_reference_ids = request.added_reference_ids()
        self._plant_variants = plant_variants_extra(request)
        self._software = software_versions()
        self._identity = request_identity(request)
        self._rows_seen: dict[str, tuple[TrialRecord, TrialRecord]] = {}
        """The last summary's rows (summarise's ``rows_seen``): the same row objects again
        where nothing changed, so a checkpoint encodes only the new ones."""

    def add(self, index: int, record: TrialRecord) -> None:
        trial = self.trials[index]
        self.records[index] = record
        if record.status != STATUS_FAILED and record.bag is not None:
            settings = self.request.settings
            self.ticks += trial_tick_count(t_m_s=trial.profile.t_m_s, t_r_s=settings.t_r_s,
                                           control_rate_hz=settings.rig.control_rate_hz)
            self.simulated_s += trial.profile.t_m_s + settings.t_r_s

    def record(self, index: int) -> TrialRecord | None:
        return self.records.get(index, self.kept.get(self.trials[index].trial_id))

    @property
    def done(self) -> int:
        return sum(self.record(i) is not None for i in range(len(self.trials)))

    def summary(self) -> SweepSummary:
        """Every known record in design order; the trials without one in missing_trials."""
        rows = [r for i in range(len(self.trials)) if (r := self.record(i)) is not None]
        missing = [t.trial_id for i, t in enumerate(self.trials) if self.record(i) is None]
        summary = summarise(rows, settings=self.request.settings, plants=self.plants,
                            arms=self._arms, tasks=self._tasks, sweep_id=self.sweep_id,
                            engine="graph", software=self._software, missing_trials=missing,
                            arm_rules=self._arm_rules,
                            added_reference_ids=self._added_reference_ids,
                            plant_variants=self._plant_variants, rows_seen=self._rows_seen)
        return dataclasses.replace(summary, extra={**summary.extra,
                                                   "request": copy.deepcopy(self._identity)})


def clear_bag_dir(bag_dir: Path, *, output_dir: Path) -> None:
    """Remove a stale bag of a trial about to run; refuse a directory holding other files."""
    if not remove_stale_bag(bag_dir, output_dir=output_dir):
        raise FileExistsError(
            f"{bag_dir} exists and holds files other than a bag; move them away "
            "and re-run the sweep to redo this trial")


__all__ = ["SweepBook", "clear_bag_dir"]
