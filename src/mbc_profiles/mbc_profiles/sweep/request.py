"""What a sweep runs: arms, families, grids and settings, validated once for both engines."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from mbc_daq.core.analysis import ReferenceRule, TrialMeasurement
from mbc_plant.core.rig import ARMS, arm_case
from mbc_profiles.core.doe import (
    REFERENCE_R_Z,
    REFERENCE_ZETA,
    DoeGrid,
    Trial,
    arm_trials,
    paper_doe,
    paper_grid,
    reference_candidate_ids,
)
from mbc_profiles.core.profiles import Family
from mbc_profiles.core.records import profile_params
from mbc_profiles.core.trial import SweepSettings

SWEEP_FAMILIES = (Family.M1.value, Family.M2.value, Family.M3.value)
"""The default sweep's families (the paper's)."""
KNOWN_FAMILIES = (*SWEEP_FAMILIES, Family.TRAPEZOID.value)
"""Every family a sweep can run (TRAP: the plain trapezoid over fractions of t_m)."""
REFERENCE_AUTO = "auto"
"""The paper's reference (M1, r_z = 1, ζ = 0.1, the larger RMS over r_c), run even when the
request's families or grids leave it out."""
REFERENCE_NONE = "none"
"""No reference: no reductions; the tables rank the trials by RMS."""


class SweepRequestError(ValueError):
    """A sweep request names something that does not exist or is out of range."""


@dataclass(frozen=True)
class SweepRequest:
    """A design of experiments and the settings it runs with."""

    arms: tuple[str, ...] = tuple(ARMS)
    families: tuple[str, ...] = SWEEP_FAMILIES
    grids: tuple[tuple[str, DoeGrid], ...] = ()
    """Per-arm grid overrides; default: the paper's grid of each arm."""
    design_f1_hz: tuple[tuple[str, float], ...] = ()
    """Per-arm design-frequency overrides; default: Table 2 simulation column."""
    settings: SweepSettings = field(default_factory=SweepSettings)
    reference: tuple[str, ...] = (REFERENCE_AUTO,)
    """``auto``, ``none``, or trial ids of the sweep, at most one per arm (the other arms
    keep ``auto``)."""

    def __post_init__(self) -> None:
        if not self.arms:
            raise SweepRequestError(f"arms is empty; choose from {', '.join(ARMS)}")
        for key in self.arms:
            if key not in ARMS:
                raise SweepRequestError(f"arms: unknown arm {key!r}; known: {', '.join(ARMS)}")
        if len(set(self.arms)) != len(self.arms):
            raise SweepRequestError(f"arms {self.arms!r} lists an arm twice")
        if not self.families:
            raise SweepRequestError(f"families is empty; choose from {', '.join(KNOWN_FAMILIES)}")
        for fam in self.families:
            if fam not in KNOWN_FAMILIES:
                raise SweepRequestError(f"families: unknown family {fam!r}; known: "
                                        f"{', '.join(KNOWN_FAMILIES)}")
        for key, f1 in self.design_f1_hz:
            if key not in self.arms:
                raise SweepRequestError(f"design_f1_hz names arm {key!r}, not in arms")
            if not (math.isfinite(f1) and f1 > 0.0):
                raise SweepRequestError(f"design_f1_hz[{key}] = {f1!r} must be > 0 Hz")
        self._check_reference()

    def _check_reference(self) -> None:
        ref = self.reference
        if not ref:
            raise SweepRequestError("reference is empty; give auto, none or trial ids")
        if ref in ((REFERENCE_AUTO,), (REFERENCE_NONE,)):
            return
        if REFERENCE_AUTO in ref or REFERENCE_NONE in ref:
            raise SweepRequestError(f"reference {', '.join(ref)}: auto and none stand alone; "
                                    "give one of them, or trial ids")
        trials = {t.trial_id: t.arm_key for t in self._requested_trials()}
        seen: dict[str, str] = {}
        for trial_id in ref:
            if trial_id not in trials:
                raise SweepRequestError(
                    f"reference {trial_id!r} is not a trial of this sweep; name one of its "
                    "trials (e.g. " + ", ".join(list(trials)[:3]) + "), auto or none")
            arm = trials[trial_id]
            if arm in seen:
                raise SweepRequestError(f"reference names two trials of arm {arm}: "
                                        f"{seen[arm]}, {trial_id}; give one per arm")
            seen[arm] = trial_id

    def reference_rule(self) -> ReferenceRule:
        """The rule the analysis picks each arm's reference by."""
        if self.reference == (REFERENCE_NONE,):
            return ReferenceRule(enabled=False)
        if self.reference == (REFERENCE_AUTO,):
            return ReferenceRule()
        return ReferenceRule(named=self.reference)

    def design_f1(self, arm_key: str) -> float:
        return dict(self.design_f1_hz).get(arm_key, arm_case(arm_key).design_f1_hz)

    def grid(self, arm_key: str) -> DoeGrid:
        return dict(self.grids).get(arm_key, paper_grid(arm_key))

    def _requested_trials(self) -> list[Trial]:
        return list(paper_doe(arms=self.arms, grids=dict(self.grids) or None,
                              f1_hz={a: self.design_f1(a) for a in self.arms},
                              families={Family(f) for f in self.families}))

    def _reference_trials(self, arm_key: str) -> list[Trial]:
        """The paper's reference candidates of an arm: M1 at r_z = 1, ζ = 0.1 for every r_c
        of its M1 grid (the analysis takes the larger RMS)."""
        grid = dataclasses.replace(self.grid(arm_key), m1_r_z=(REFERENCE_R_Z,),
                                   m1_zeta=(REFERENCE_ZETA,))
        ids = set(reference_candidate_ids(arm_key, grid=grid))
        return [t for t in arm_trials(arm_key, grid=grid, f1_hz=self.design_f1(arm_key),
                                      families={Family.M1}) if t.trial_id in ids]

    def added_reference_ids(self) -> tuple[str, ...]:
        """Ids of the reference candidates run although the request leaves them out
        (``reference`` auto, for each arm with none of them among its trials)."""
        if self.reference != (REFERENCE_AUTO,):
            return ()
        rule = ReferenceRule()
        requested = self._requested_trials()
        added: list[str] = []
        for arm_key in self.arms:
            if not any(t.arm_key == arm_key and rule.matches(_measured(t)) for t in requested):
                added.extend(t.trial_id for t in self._reference_trials(arm_key))
        return tuple(added)

    def trials(self) -> list[Trial]:
        """The trials in the sweep's deterministic order (arm, M1, M2, M3), each arm's added
        reference candidates first (:meth:`added_reference_ids`)."""
        requested = self._requested_trials()
        added = set(self.added_reference_ids())
        out: list[Trial] = []
        for arm_key in self.arms:
            out.extend(t for t in self._reference_trials(arm_key) if t.trial_id in added)
            out.extend(t for t in requested if t.arm_key == arm_key)
        return out


def _measured(trial: Trial) -> TrialMeasurement:
    """A trial as the analysis sees it (family and parameters), to test the reference rule."""
    return TrialMeasurement(trial_id=trial.trial_id, arm=trial.arm_key,
                            family=trial.family.value, params=profile_params(trial.design.params))


def parse_list(name: str, text: str | Sequence[str]) -> tuple[str, ...]:
    """A comma-separated (or already split) list parameter, stripped, empty items rejected."""
    items = [text] if isinstance(text, str) else list(text)
    out: list[str] = []
    for item in items:
        for part in item.split(","):
            part = part.strip()
            if not part:
                raise SweepRequestError(f"{name}: empty item in {text!r}")
            out.append(part)
    return tuple(out)
