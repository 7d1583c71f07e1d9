"""The paper's design of experiments (SPEC §3 table) as a generator of trials.

Per arm (task θ_m, t_m from ``mbc_plant.core.rig.ARMS``), in this order:
Modification-1 over r_z × ζ × r_c (r_z outermost, r_c innermost), then
Modification-2 over r_n, then Modification-3 over r_z × ζ, then the plain trapezoid
(``TRAP``, not in the paper's sweep) over the fractions a × d of the task's t_m:
t_a = a t_m, t_d = d t_m, t_c = t_m − t_a − t_d (a triangle when a + d = 1; infeasible,
with the reason, when a + d > 1), so every TRAP trial makes the task's move (θ_m in t_m)
like the Modifications; its id gives the durations in s, ``L363-TRAP-ta0.1-tc0.8-td0.1``.
Only the families asked for are generated (default: the paper's M1, M2, M3). Arms come in the
order asked for (default: the order of ``ARMS``, L363 then L500). Infeasible
designs are yielded too, carrying their reason, so that every row is reported.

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

import math
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

from mbc_plant.core.rig import ARMS, arm_case
from mbc_profiles.core.profiles import (
    Family,
    M1Params,
    M2Params,
    M3Params,
    ProfileDesign,
    ProfileParams,
    modification_1,
    modification_2,
    modification_3,
    trapezoid,
)
from mbc_profiles.core.trajectory import TrajectoryProfile

REFERENCE_R_Z = 1.0
REFERENCE_ZETA = 0.1


class DoeError(ValueError):
    """A design-of-experiments grid or option is invalid."""


def format_number(x: float) -> str:
    """Stable decimal text for ids: ≤ 10 significant digits, no trailing zeros, no '-0'."""
    if not math.isfinite(x):
        raise DoeError(f"cannot format {x!r} in a trial id: values must be finite")
    text = f"{float(x):.10g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}e{int(exponent)}"
    return "0" if text in ("0", "-0") else text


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
_FRACTION_BOUNDS = GridBounds(low=0.0, low_inclusive=False, high=1.0, high_inclusive=True)
GRID_BOUNDS: dict[str, GridBounds] = {
    "m1_r_z": _R_Z_BOUNDS, "m1_zeta": _ZETA_BOUNDS, "m1_r_c": _NONNEG_BOUNDS,
    "m2_r_n": _NONNEG_BOUNDS, "m3_r_z": _R_Z_BOUNDS, "m3_zeta": _ZETA_BOUNDS,
    "trap_accel_fraction": _FRACTION_BOUNDS, "trap_decel_fraction": _FRACTION_BOUNDS,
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


PAPER_R_Z: tuple[float, ...] = (1.0, 2.0, 3.0)
PAPER_ZETA: tuple[float, ...] = tuple(i / 10 for i in range(1, 10))
PAPER_R_C: tuple[float, ...] = (0.0, 2.0)
TRAP_FRACTIONS: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5)
"""Default TRAP grid of a = t_a / t_m and of d = t_d / t_m (25 trials, all a + d ≤ 1)."""
PAPER_R_N_MAX: dict[str, float] = {"L363": 3.0, "L500": 10.0}
"""Largest r_n of the paper's Modification-2 grid per arm (step 0.5 from 0)."""


@dataclass(frozen=True)
class DoeGrid:
    """One arm's parameter grids, validated and frozen as tuples.

    The default m2_r_n is L363's (0…3); use :func:`paper_grid` for an arm's own grid.
    """

    m1_r_z: tuple[float, ...] = PAPER_R_Z
    m1_zeta: tuple[float, ...] = PAPER_ZETA
    m1_r_c: tuple[float, ...] = PAPER_R_C
    m2_r_n: tuple[float, ...] = field(default_factory=lambda: paper_r_n(3.0))
    m3_r_z: tuple[float, ...] = PAPER_R_Z
    m3_zeta: tuple[float, ...] = PAPER_ZETA
    trap_accel_fraction: tuple[float, ...] = TRAP_FRACTIONS
    trap_decel_fraction: tuple[float, ...] = TRAP_FRACTIONS

    def __post_init__(self) -> None:
        for name in GRID_BOUNDS:
            object.__setattr__(self, name, _grid(name, getattr(self, name)))

    @property
    def counts(self) -> tuple[int, int, int]:
        """(M1, M2, M3) trial counts."""
        return (len(self.m1_r_z) * len(self.m1_zeta) * len(self.m1_r_c), len(self.m2_r_n),
                len(self.m3_r_z) * len(self.m3_zeta))

    @property
    def trap_count(self) -> int:
        return len(self.trap_accel_fraction) * len(self.trap_decel_fraction)


def paper_r_n(r_n_max: float, *, step: float = 0.5) -> tuple[float, ...]:
    """r_n = 0, step, 2 step, … ≤ r_n_max, each as k · step from the integer k."""
    if not (math.isfinite(step) and step > 0.0):
        raise DoeError(f"step = {step!r} is outside the allowed range (0, inf)")
    if not (math.isfinite(r_n_max) and r_n_max >= 0.0):
        raise DoeError(f"r_n_max = {r_n_max!r} is outside the allowed range [0, inf)")
    count = math.floor(r_n_max / step + 1e-9) + 1
    return tuple(k * step for k in range(count))


def paper_grid(arm_key: str) -> DoeGrid:
    """The SPEC §3 grid of an arm (M2 r_n up to 3 for L363, up to 10 for L500)."""
    arm_case(arm_key)  # unknown arm: error listing the known ones
    if arm_key not in PAPER_R_N_MAX:
        raise DoeError(f"the paper gives no grid for arm {arm_key!r}; pass grid= explicitly")
    return DoeGrid(m2_r_n=paper_r_n(PAPER_R_N_MAX[arm_key]))


def trial_id(arm_key: str, params: ProfileParams) -> str:
    """Readable, stable id of a DoE trial, e.g. 'L363-M1-rz2-z0.3-rc0'."""
    f = format_number
    if isinstance(params, M1Params):
        tail = f"M1-rz{f(params.r_z)}-z{f(params.zeta)}-rc{f(params.r_c)}"
    elif isinstance(params, M2Params):
        tail = f"M2-rn{f(params.r_n)}"
    elif isinstance(params, M3Params):
        tail = f"M3-rz{f(params.r_z)}-z{f(params.zeta)}"
    else:
        tail = (f"TRAP-ta{f(params.t_a_s)}-tc{f(params.t_c_s)}-td{f(params.t_d_s)}")
    return f"{arm_key}-{tail}"


@dataclass(frozen=True)
class Trial:
    """One row of a design of experiments: id, arm and the (possibly infeasible) design, a
    family's or a trajectory of one's own."""

    trial_id: str
    arm_key: str
    design: ProfileDesign | TrajectoryProfile

    @property
    def family(self) -> Family:
        return self.design.family


PAPER_FAMILIES: tuple[Family, ...] = (Family.M1, Family.M2, Family.M3)


def arm_trials(arm_key: str, *, grid: DoeGrid | None = None, f1_hz: float | None = None,
               families: Collection[Family] = PAPER_FAMILIES) -> Iterator[Trial]:
    """The trials of one arm: M1, M2, M3 (then TRAP) in the table's nested-loop order, of
    the families asked for.

    f1_hz defaults to the arm's ``design_f1_hz`` (Table 2 simulation column).
    """
    arm = arm_case(arm_key)
    g = grid if grid is not None else paper_grid(arm_key)
    f1 = arm.design_f1_hz if f1_hz is None else f1_hz
    if not (math.isfinite(f1) and f1 > 0.0):
        raise DoeError(f"f1_hz = {f1_hz!r} is outside the allowed range (0, inf)")
    task = {"theta_m_rad": arm.theta_m_rad, "t_m_s": arm.t_m_s, "f1_hz": f1}

    def make(design: ProfileDesign) -> Trial:
        return Trial(trial_id=trial_id(arm_key, design.params), arm_key=arm_key, design=design)

    for r_z in g.m1_r_z if Family.M1 in families else ():
        for zeta in g.m1_zeta:
            for r_c in g.m1_r_c:
                yield make(modification_1(r_z=r_z, zeta=zeta, r_c=r_c, **task))
    for r_n in g.m2_r_n if Family.M2 in families else ():
        yield make(modification_2(r_n=r_n, **task))
    for r_z in g.m3_r_z if Family.M3 in families else ():
        for zeta in g.m3_zeta:
            yield make(modification_3(r_z=r_z, zeta=zeta, **task))
    for a in g.trap_accel_fraction if Family.TRAPEZOID in families else ():
        for d in g.trap_decel_fraction:
            yield make(trap_of_fractions(theta_m_rad=arm.theta_m_rad, t_m_s=arm.t_m_s,
                                         accel_fraction=a, decel_fraction=d))


def trap_of_fractions(*, theta_m_rad: float, t_m_s: float, accel_fraction: float,
                      decel_fraction: float) -> ProfileDesign:
    """The TRAP design of the task: t_a = a t_m, t_d = d t_m, t_c = t_m − t_a − t_d."""
    t_a = accel_fraction * t_m_s
    t_d = decel_fraction * t_m_s
    return trapezoid(theta_m_rad=theta_m_rad, t_a_s=t_a, t_c_s=t_m_s - t_a - t_d, t_d_s=t_d)


def paper_doe(*, arms: Sequence[str] | None = None, grids: Mapping[str, DoeGrid] | None = None,
              f1_hz: Mapping[str, float] | None = None,
              families: Collection[Family] = PAPER_FAMILIES) -> Iterator[Trial]:
    """The default sweep: every arm (default: all of ``ARMS`` in order), M1, M2, M3.

    ``grids`` and ``f1_hz`` override the paper's grid / design frequency per arm key;
    ``families`` chooses the families (TRAP among them if asked for).
    """
    keys = tuple(ARMS) if arms is None else tuple(arms)
    if not keys:
        raise DoeError("arms is empty: give at least one arm key")
    if len(set(keys)) != len(keys):
        raise DoeError(f"arms {keys!r} repeats an arm: trial ids would clash")
    for mapping_name, mapping in (("grids", grids), ("f1_hz", f1_hz)):
        extra = sorted(set(mapping or {}) - set(keys))
        if extra:
            raise DoeError(f"{mapping_name} names arms not in the sweep: {', '.join(extra)}")
    for key in keys:
        yield from arm_trials(key, grid=(grids or {}).get(key), f1_hz=(f1_hz or {}).get(key),
                              families=families)


def reference_candidate_ids(arm_key: str, *, grid: DoeGrid | None = None,
                            r_z: float = REFERENCE_R_Z,
                            zeta: float = REFERENCE_ZETA) -> tuple[str, ...]:
    """Ids of the reference candidates: M1 at (r_z, ζ) for every r_c of the grid.

    The analysis picks the one with the larger residual RMS (SPEC §3). Raises
    when the grid does not contain the reference point.
    """
    arm_case(arm_key)
    g = grid if grid is not None else paper_grid(arm_key)
    if not any(format_number(v) == format_number(r_z) for v in g.m1_r_z) or not any(
            format_number(v) == format_number(zeta) for v in g.m1_zeta):
        raise DoeError(
            f"the M1 grid of {arm_key} lacks the reference r_z = {format_number(r_z)}, "
            f"ζ = {format_number(zeta)}; add them to m1_r_z / m1_zeta")
    return tuple(trial_id(arm_key, M1Params(r_z=r_z, zeta=zeta, r_c=r_c)) for r_c in g.m1_r_c)
