"""What a sweep runs: arms, families, grids and settings, validated once for both engines."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from mbc_daq.core.analysis import ReferenceRule, TrialMeasurement
from mbc_plant.core.plant import PlantModel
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
from mbc_profiles.core.trajectory import TrajectorySamples, trajectory_profile
from mbc_profiles.core.trial import SweepSettings, check_trial

SWEEP_FAMILIES = (Family.M1.value, Family.M2.value, Family.M3.value)
"""The default sweep's families (the paper's)."""
TRAJECTORY_FAMILY = Family.TRAJECTORY.value
KNOWN_FAMILIES = (*SWEEP_FAMILIES, Family.TRAPEZOID.value, TRAJECTORY_FAMILY)
"""Every family a sweep can run (TRAP: the plain trapezoid over fractions of t_m;
trajectory: the request's trajectory, one trial per arm)."""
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
    trajectory: TrajectorySamples | None = None
    """The samples of the ``trajectory`` family (given exactly when it is in families)."""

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
        self._check_trajectory()
        self._check_reference()

    def _check_trajectory(self) -> None:
        wanted = Family.TRAJECTORY.value in self.families
        if wanted and self.trajectory is None:
            raise SweepRequestError("families names trajectory but no trajectory is given; "
                                    "give the trajectory file (sweep_batch --trajectory FILE, "
                                    "sweep -p trajectory_file:=FILE)")
        if not wanted and self.trajectory is not None:
            raise SweepRequestError(f"a trajectory ({self.trajectory.source}) is given but "
                                    "families does not name trajectory; add it to families")
        reasons = [f"{t.arm_key}: {r}" for t in self._trajectory_trials()
                   for r in t.design.feasibility.reasons]
        if reasons:
            raise SweepRequestError("the trajectory cannot run: " + "; ".join(reasons))

    def _trajectory_trials(self) -> list[Trial]:
        """One trial per arm: the trajectory as that arm's move (its task θ_m, t_m)."""
        if self.trajectory is None:
            return []
        out = []
        for arm_key in self.arms:
            arm = arm_case(arm_key)
            profile = trajectory_profile(self.trajectory, theta_m_rad=arm.theta_m_rad,
                                         t_m_s=arm.t_m_s,
                                         control_rate_hz=self.settings.rig.control_rate_hz)
            out.append(Trial(trial_id=trajectory_trial_id(arm_key, self.trajectory),
                             arm_key=arm_key, design=profile))
        return out

    def check_rig_limits(self, plants: Mapping[str, PlantModel]) -> None:
        """Refuse (SweepRequestError, every reason) a trajectory the rig cannot follow: the
        command range and the torque limits of each arm's plant. The paper's families' rig
        limits are per trial (reported, never refused): only the one given file is refused."""
        reasons: list[str] = []
        for trial in self._trajectory_trials():
            check = check_trial(trial, plant=plants[trial.arm_key], settings=self.settings)
            reasons.extend(f"{trial.arm_key}: {r}" for r in check.feasibility.reasons)
        if reasons:
            raise SweepRequestError(f"the trajectory {self.trajectory_source} cannot run on "
                                    "the rig: " + "; ".join(reasons))

    @property
    def trajectory_source(self) -> str:
        return "" if self.trajectory is None else self.trajectory.source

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
        grid_trials = list(paper_doe(arms=self.arms, grids=dict(self.grids) or None,
                                     f1_hz={a: self.design_f1(a) for a in self.arms},
                                     families={Family(f) for f in self.families}))
        trajectories = {t.arm_key: t for t in self._trajectory_trials()}
        out: list[Trial] = []
        for arm_key in self.arms:  # each arm's grid trials, then its trajectory
            out.extend(t for t in grid_trials if t.arm_key == arm_key)
            if arm_key in trajectories:
                out.append(trajectories[arm_key])
        return out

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


def trajectory_trial_id(arm_key: str, samples: TrajectorySamples) -> str:
    """``<arm>-trajectory-<first 10 hex digits of the samples' SHA-256>``: a changed file is
    another trial (resume runs it again)."""
    return f"{arm_key}-{Family.TRAJECTORY.value}-{samples.digest[:10]}"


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
