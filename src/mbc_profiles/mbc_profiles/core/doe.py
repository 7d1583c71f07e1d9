"""A design of experiments (SPEC §3 table) as a generator of trials.

Per arm (its task's θ_m, t_m and design f1), family by family in the order given (the
paper's: M1, M2, M3), each over the product of its parameters' grids in the family's
parameter order, the first outermost: Modification-1 over r_z × ζ × r_c (r_c innermost),
Modification-2 over r_n, Modification-3 over r_z × ζ, and (not in the paper's tasks) TRAP,
the plain trapezoid, over t_a × t_c × t_d in s (its own t_m = t_a + t_c + t_d: give
durations summing to the task's t_m to compare on the task's move). Infeasible designs are
yielded too, carrying their reason, so that every row is reported. Beyond the paper (SPEC
§7), the shapers ZV … EI3 ∗ trapezoid over ζ × cruise fraction (EI: × tolerance V) and
SCURVE over jerk periods × cruise fraction have grids too (:data:`GRID_BOUNDS`); POLY and
CYCLOIDAL are one trial each. The paper's arms and
tasks are files (mbc_profiles.paper_design reads them); this module reads none.

Trial ids read ``<arm>-<family>-<params>``, e.g. ``L363-M1-rz2-z0.3-rc0``,
``L363-M2-rn1.5``, ``L500-M3-rz1-z0.1``. Numbers are printed with at most 10
significant digits and no trailing zeros, so a grid built by arithmetic
(0.1 * 3 = 0.30000000000000004) still reads ``z0.3``; two grid values that
print alike are rejected as duplicates, so ids are unique.

The reference (SPEC §3) is Modification-1 with r_z = 1, ζ = 0.1; where several
r_c were run, the one with the larger residual RMS is chosen later, by the
analysis: :func:`reference_candidate_ids` gives the ids to choose from.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from mbc_daq.core.analysis import REST_FAMILY
from mbc_profiles.core.families import (
    MoveTask,
    build_defined,
    build_profile,
    family_params,
    family_spec,
    format_number,
    trial_id,
)
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.profiles import Family
from mbc_profiles.core.shapers import DEFAULT_EI_TOLERANCE, SHAPERS

REFERENCE_R_Z = 1.0
REFERENCE_ZETA = 0.1


class DoeError(ValueError):
    """A design-of-experiments grid or option is invalid."""


@dataclass(frozen=True)
class GridBounds:
    """The values a grid may hold: low … high, each end open or closed."""

    low: float
    low_inclusive: bool
    high: float = math.inf
    high_inclusive: bool = True

    def contains(self, v: float) -> bool:
        ok_low = v >= self.low if self.low_inclusive else v > self.low
        ok_high = v <= self.high if self.high_inclusive else v < self.high
        return math.isfinite(v) and ok_low and ok_high

    def text(self) -> str:
        """E.g. '(0.0, 1.0)' or '[0.0, inf)'."""
        closed = self.high_inclusive and math.isfinite(self.high)
        return (f"{'[' if self.low_inclusive else '('}{self.low}, {self.high}"
                f"{']' if closed else ')'}")


_R_Z_BOUNDS = GridBounds(low=0.0, low_inclusive=False)
_ZETA_BOUNDS = GridBounds(low=0.0, low_inclusive=False, high=1.0, high_inclusive=False)
_NONNEG_BOUNDS = GridBounds(low=0.0, low_inclusive=True)
_DURATION_BOUNDS = GridBounds(low=0.0, low_inclusive=False, high=60.0)
_CRUISE_BOUNDS = GridBounds(low=0.0, low_inclusive=True, high=60.0)
_SHAPER_ZETA_BOUNDS = GridBounds(low=0.0, low_inclusive=True, high=1.0, high_inclusive=False)
_FRACTION_BOUNDS = GridBounds(low=0.0, low_inclusive=True, high=1.0, high_inclusive=False)
_TOLERANCE_BOUNDS = GridBounds(low=0.0, low_inclusive=False, high=1.0, high_inclusive=False)
_JERK_PERIODS_BOUNDS = GridBounds(low=0.0, low_inclusive=False, high=60.0)
SHAPER_FAMILIES: tuple[str, ...] = tuple(SHAPERS)
"""ZV, ZVD, MZV, EI, EI2, EI3 (mbc_profiles.core.shapers): each over zeta × cruise_fraction
(EI: zeta × tolerance × cruise_fraction)."""
SMOOTH_FAMILIES: tuple[str, ...] = ("SCURVE", "POLY", "CYCLOIDAL")
"""SCURVE over jerk_periods × cruise_fraction; POLY and CYCLOIDAL take no parameters (one
trial each)."""
GRID_BOUNDS: dict[str, GridBounds] = {
    "m1_r_z": _R_Z_BOUNDS, "m1_zeta": _ZETA_BOUNDS, "m1_r_c": _NONNEG_BOUNDS,
    "m2_r_n": _NONNEG_BOUNDS, "m3_r_z": _R_Z_BOUNDS, "m3_zeta": _ZETA_BOUNDS,
    "trap_t_a_s": _DURATION_BOUNDS, "trap_t_c_s": _CRUISE_BOUNDS,
    "trap_t_d_s": _DURATION_BOUNDS,
    **{f"{tag.lower()}_{param}": bounds for tag in SHAPER_FAMILIES
       for param, bounds in (("zeta", _SHAPER_ZETA_BOUNDS),
                             *((("tolerance", _TOLERANCE_BOUNDS),) if tag == "EI" else ()),
                             ("cruise_fraction", _FRACTION_BOUNDS))},
    "scurve_jerk_periods": _JERK_PERIODS_BOUNDS, "scurve_cruise_fraction": _FRACTION_BOUNDS,
}
"""Every DoeGrid field and the values it allows."""


def _grid(name: str, values: Iterable[float]) -> tuple[float, ...]:
    grid = tuple(float(v) for v in values)
    if not grid:
        raise DoeError(f"{name} grid is empty: give at least one value")
    bounds = GRID_BOUNDS[name]
    for v in grid:
        if not bounds.contains(v):
            raise DoeError(f"{name} value {v!r} is outside the allowed range {bounds.text()}")
    texts = [format_number(v) for v in grid]
    duplicates = sorted({t for t in texts if texts.count(t) > 1})
    if duplicates:
        raise DoeError(f"{name} grid repeats {', '.join(duplicates)}: trial ids would clash")
    return grid


_PAPER_R_Z: tuple[float, ...] = (1.0, 2.0, 3.0)
_PAPER_ZETA: tuple[float, ...] = tuple(i / 10 for i in range(1, 10))
_PAPER_R_C: tuple[float, ...] = (0.0, 2.0)
TRAP_T_A_S: tuple[float, ...] = (0.25, 0.5)
TRAP_T_C_S: tuple[float, ...] = (0.0, 0.5)
TRAP_T_D_S: tuple[float, ...] = (0.25, 0.5)
"""Default TRAP grid (s): 8 trapezoids and triangles of t_m 0.5 … 1.5 s."""
SHAPER_ZETA: tuple[float, ...] = (0.01, 0.02)
"""Default shaper design damping ratios: around the paper arms' plant ζ1 (0.011 for L500,
0.018 for L363); a task file gives its own arm's."""
CRUISE_FRACTIONS: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6)
"""Default cruise fractions of the shaped trapezoids and S-curves (0: a triangle)."""
EI_TOLERANCE: tuple[float, ...] = (DEFAULT_EI_TOLERANCE,)
SCURVE_JERK_PERIODS: tuple[float, ...] = (1.0, 2.0)
"""Default S-curve jerk times in periods of the design f1 (t_j = k / f1)."""


@dataclass(frozen=True)
class DoeGrid:
    """One arm's parameter grids, validated and frozen as tuples.

    The defaults are the L363 grid, for grids built in code (tests); a sweep's grids come
    from its task files (mbc_profiles.core.task), the paper's from the shipped ones.
    """

    m1_r_z: tuple[float, ...] = _PAPER_R_Z
    m1_zeta: tuple[float, ...] = _PAPER_ZETA
    m1_r_c: tuple[float, ...] = _PAPER_R_C
    m2_r_n: tuple[float, ...] = field(default_factory=lambda: paper_r_n(3.0))
    m3_r_z: tuple[float, ...] = _PAPER_R_Z
    m3_zeta: tuple[float, ...] = _PAPER_ZETA
    trap_t_a_s: tuple[float, ...] = TRAP_T_A_S
    trap_t_c_s: tuple[float, ...] = TRAP_T_C_S
    trap_t_d_s: tuple[float, ...] = TRAP_T_D_S
    zv_zeta: tuple[float, ...] = SHAPER_ZETA
    zv_cruise_fraction: tuple[float, ...] = CRUISE_FRACTIONS
    zvd_zeta: tuple[float, ...] = SHAPER_ZETA
    zvd_cruise_fraction: tuple[float, ...] = CRUISE_FRACTIONS
    mzv_zeta: tuple[float, ...] = SHAPER_ZETA
    mzv_cruise_fraction: tuple[float, ...] = CRUISE_FRACTIONS
    ei_zeta: tuple[float, ...] = SHAPER_ZETA
    ei_tolerance: tuple[float, ...] = EI_TOLERANCE
    ei_cruise_fraction: tuple[float, ...] = CRUISE_FRACTIONS
    ei2_zeta: tuple[float, ...] = SHAPER_ZETA
    ei2_cruise_fraction: tuple[float, ...] = CRUISE_FRACTIONS
    ei3_zeta: tuple[float, ...] = SHAPER_ZETA
    ei3_cruise_fraction: tuple[float, ...] = CRUISE_FRACTIONS
    scurve_jerk_periods: tuple[float, ...] = SCURVE_JERK_PERIODS
    scurve_cruise_fraction: tuple[float, ...] = CRUISE_FRACTIONS

    def __post_init__(self) -> None:
        for name in GRID_BOUNDS:
            object.__setattr__(self, name, _grid(name, getattr(self, name)))

    @property
    def counts(self) -> tuple[int, int, int]:
        """(M1, M2, M3) trial counts."""
        return (len(self.m1_r_z) * len(self.m1_zeta) * len(self.m1_r_c), len(self.m2_r_n),
                len(self.m3_r_z) * len(self.m3_zeta))


def paper_r_n(r_n_max: float, *, step: float = 0.5) -> tuple[float, ...]:
    """r_n = 0, step, 2 step, … ≤ r_n_max, each as k · step from the integer k."""
    if not (math.isfinite(step) and step > 0.0):
        raise DoeError(f"step = {step!r} is outside the allowed range (0, inf)")
    if not (math.isfinite(r_n_max) and r_n_max >= 0.0):
        raise DoeError(f"r_n_max = {r_n_max!r} is outside the allowed range [0, inf)")
    count = math.floor(r_n_max / step + 1e-9) + 1
    return tuple(k * step for k in range(count))


def grid_field(family: str, param: str) -> str:
    """The DoeGrid field of a family's parameter: 'm1_r_z'."""
    return f"{family.lower()}_{param}"


GRID_FAMILIES: tuple[str, ...] = (Family.M1.value, Family.M2.value, Family.M3.value,
                                  Family.TRAPEZOID.value, *SHAPER_FAMILIES, *SMOOTH_FAMILIES,
                                  REST_FAMILY)
"""The families a DoeGrid holds grids for (POLY, CYCLOIDAL and REST, the no-motion trial:
the empty product, one trial)."""


@dataclass(frozen=True)
class Trial:
    """One trial: its id, arm, family tag and parameters, the task, and the move they make.

    The move is any :class:`~mbc_profiles.core.motion.MotionProfile` (possibly infeasible);
    ``family`` and ``params`` rebuild it through the registry
    (:func:`mbc_profiles.core.families.build_profile`) from ``task``, or, for a family
    defined by data, ``definition`` does (:func:`rebuild_trial`; ``params`` then are the
    figures its record shows).
    """

    trial_id: str
    arm_key: str
    family: str
    params: Mapping[str, float] = field(hash=False)
    task: MoveTask
    profile: MotionProfile
    definition: Mapping[str, Any] | None = field(default=None, hash=False)
    """The move's data for a family defined by data (plain JSON values); None otherwise."""


def make_trial(arm_key: str, family: str, params: Mapping[str, float], *,
               task: MoveTask) -> Trial:
    """The trial of a family's parameters on an arm: its id and its move (registry-built)."""
    values = family_params(family, params)
    return Trial(trial_id=trial_id(arm_key, family, values), arm_key=arm_key, family=family,
                 params=values, task=task, profile=build_profile(family, values, task))


def make_defined_trial(arm_key: str, family: str, definition: Mapping[str, Any], *,
                       task: MoveTask, control_rate_hz: float) -> Trial:
    """The trial of a family defined by data (the registry's second path): its id
    ``<arm>-<family>-<suffix>``, its move and its record's parameters."""
    suffix, profile, params = build_defined(family, definition, task,
                                            control_rate_hz=control_rate_hz)
    return Trial(trial_id="-".join([arm_key, family, suffix]), arm_key=arm_key, family=family,
                 params=params, task=task, profile=profile, definition=dict(definition))


def rebuild_trial(arm_key: str, family: str, params: Mapping[str, float], *, task: MoveTask,
                  definition: Mapping[str, Any] | None, control_rate_hz: float) -> Trial:
    """A trial of any registered family from what a trial descriptor carries: a family of
    parameters from ``params`` (``definition`` must be None or empty), a family defined by
    data from ``definition`` (``params``, the record's figures, follow from it)."""
    if family_spec(family).defined is None:
        if definition:
            raise DoeError(f"family {family} is built from its parameters; it takes no "
                           "definition (profile_definition must be {})")
        return make_trial(arm_key, family, params, task=task)
    if not definition:
        raise DoeError(f"family {family} is defined by data: its definition "
                       "(profile_definition) is empty")
    return make_defined_trial(arm_key, family, definition, task=task,
                              control_rate_hz=control_rate_hz)


def grid_trials(arm_key: str, *, task: MoveTask, grid: DoeGrid,
                families: Sequence[str] = GRID_FAMILIES) -> Iterator[Trial]:
    """The trials of one arm: each family in order, over the product of its grids."""
    f1 = task.design_f1_hz
    if f1 is None or not (math.isfinite(f1) and f1 > 0.0):
        raise DoeError(f"design_f1_hz = {f1!r} is outside the allowed range (0, inf)")
    for family in families:
        if family not in GRID_FAMILIES:
            raise DoeError(f"no grid for family {family!r}; grids exist for "
                           f"{', '.join(GRID_FAMILIES)}")
        names = family_spec(family).param_names
        axes = [getattr(grid, grid_field(family, name)) for name in names]
        for values in itertools.product(*axes):
            yield make_trial(arm_key, family, dict(zip(names, values, strict=True)), task=task)


def reference_candidate_ids(arm_key: str, *, grid: DoeGrid,
                            r_z: float = REFERENCE_R_Z,
                            zeta: float = REFERENCE_ZETA) -> tuple[str, ...]:
    """Ids of the reference candidates: M1 at (r_z, ζ) for every r_c of the grid.

    The analysis picks the one with the larger residual RMS (SPEC §3). Raises
    when the grid does not contain the reference point.
    """
    g = grid
    if not any(format_number(v) == format_number(r_z) for v in g.m1_r_z) or not any(
            format_number(v) == format_number(zeta) for v in g.m1_zeta):
        raise DoeError(
            f"the M1 grid of {arm_key} lacks the reference r_z = {format_number(r_z)}, "
            f"ζ = {format_number(zeta)}; add them to m1_r_z / m1_zeta")
    return tuple(trial_id(arm_key, Family.M1.value, {"r_z": r_z, "zeta": zeta, "r_c": r_c})
                 for r_c in g.m1_r_c)
