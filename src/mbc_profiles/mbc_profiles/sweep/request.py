"""What a sweep runs: arms, families, grids and settings, validated once for both engines."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from mbc_plant.core.rig import ARMS, arm_case
from mbc_profiles.core.doe import DoeGrid, Trial, paper_doe, paper_grid
from mbc_profiles.core.profiles import Family
from mbc_profiles.core.trial import SweepSettings

SWEEP_FAMILIES = (Family.M1.value, Family.M2.value, Family.M3.value)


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

    def __post_init__(self) -> None:
        if not self.arms:
            raise SweepRequestError(f"arms is empty; choose from {', '.join(ARMS)}")
        for key in self.arms:
            if key not in ARMS:
                raise SweepRequestError(f"arms: unknown arm {key!r}; known: {', '.join(ARMS)}")
        if len(set(self.arms)) != len(self.arms):
            raise SweepRequestError(f"arms {self.arms!r} lists an arm twice")
        if not self.families:
            raise SweepRequestError(f"families is empty; choose from {', '.join(SWEEP_FAMILIES)}")
        for fam in self.families:
            if fam not in SWEEP_FAMILIES:
                raise SweepRequestError(f"families: unknown family {fam!r}; known: "
                                        f"{', '.join(SWEEP_FAMILIES)}")
        for key, f1 in self.design_f1_hz:
            if key not in self.arms:
                raise SweepRequestError(f"design_f1_hz names arm {key!r}, not in arms")
            if not (math.isfinite(f1) and f1 > 0.0):
                raise SweepRequestError(f"design_f1_hz[{key}] = {f1!r} must be > 0 Hz")

    def design_f1(self, arm_key: str) -> float:
        return dict(self.design_f1_hz).get(arm_key, arm_case(arm_key).design_f1_hz)

    def grid(self, arm_key: str) -> DoeGrid:
        return dict(self.grids).get(arm_key, paper_grid(arm_key))

    def trials(self) -> list[Trial]:
        """The trials in the sweep's deterministic order (arm, M1, M2, M3)."""
        chosen = set(self.families)
        return [t for t in paper_doe(arms=self.arms, grids=dict(self.grids) or None,
                                     f1_hz={a: self.design_f1(a) for a in self.arms})
                if t.family in chosen]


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
