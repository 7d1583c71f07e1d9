"""A task as data (SPEC §6): the move θ_m in t_m on one arm, t_r, the design f1, the grids.

A task file (YAML, docs/ARM_AND_TASK_FILES.md) names its arm, the move (θ_m in degrees, t_m),
optionally t_r and the design frequency f1 (default: the arm model's own first-principles
mode 1), the families to run with their grids, and the reference rule (SPEC §3; issue 11
item 6 generalises it). :func:`task_from_text` reads it strictly into a
:class:`TaskDefinition`; :func:`task_to_mapping` is its canonical plain form (descriptor,
resume), read back by :func:`task_from_mapping` exactly.

Grids: a family's parameter takes a list of values, or ``{from: a, to: b, step: s}``
(a + k·s for k = 0, 1, … while ≤ b; the paper's r_n = 0 … 10 step 0.5). The trials of a
family are the product of its parameters' grids in the family's parameter order, the first
outermost (M1: r_z × ζ × r_c), families in the file's order.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from mbc_daq.core.analysis import ReferenceRule
from mbc_plant.core.definition_io import DefinitionError, Section, load_yaml_mapping
from mbc_profiles.core.doe import (
    GRID_BOUNDS,
    GRID_FAMILIES,
    REFERENCE_R_Z,
    REFERENCE_ZETA,
    DoeError,
    DoeGrid,
    grid_field,
)
from mbc_profiles.core.families import family_spec

TASK_FILE_VERSION = 1


class TaskError(DefinitionError):
    """A task file or definition is invalid; the message names the field path."""


@dataclass(frozen=True)
class TaskDefinition:
    """One arm's move and design of experiments."""

    arm: str
    """The arm's name (its arm file's ``name``)."""
    theta_m_deg: float
    t_m_s: float
    t_r_s: float | None
    """None: the sweep's t_r (one value for every trial of a sweep)."""
    design_f1_hz: float | None
    """None: the arm model's own first-principles mode 1."""
    families: tuple[str, ...]
    grid: DoeGrid
    reference_r_z: float = REFERENCE_R_Z
    reference_zeta: float = REFERENCE_ZETA

    @property
    def theta_m_rad(self) -> float:
        return math.radians(self.theta_m_deg)

    @property
    def reference_rule(self) -> ReferenceRule:
        """The task's reference as the analysis selects it (M1 at r_z, ζ; SPEC §3)."""
        return ReferenceRule(family="M1", params=(("r_z", self.reference_r_z),
                                                  ("zeta", self.reference_zeta)))


def _grid_values(s: Section, key: str, *, family: str) -> tuple[float, ...]:
    path = f"{s.path}.{key}"
    raw = s.raw(key, what="a list of values or {from, to, step}")
    if isinstance(raw, dict):
        rng = Section(raw, path=path, source=s.source)
        start = rng.number("from", unit="1", ge=0.0)
        stop = rng.number("to", unit="1", ge=start)
        step = rng.number("step", unit="1", gt=0.0)
        rng.done()
        count = math.floor((stop - start) / step + 1e-9) + 1
        values = tuple(start + k * step for k in range(count))
    elif isinstance(raw, list) and raw:
        values = tuple(_number(v, f"{path}[{i}]", s.source) for i, v in enumerate(raw))
    else:
        raise TaskError(f"{s.source}: {path} = {raw!r} must be a non-empty list of values or "
                        "{from: a, to: b, step: s}")
    bounds = GRID_BOUNDS[grid_field(family, key)]
    for i, v in enumerate(values):
        if not bounds.contains(v):
            raise TaskError(f"{s.source}: {path}[{i}] = {v!r} is outside the allowed range "
                            f"{bounds.text()}")
    return values


def _number(value: Any, path: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
            float(value)):
        raise TaskError(f"{source}: {path} = {value!r} is not a finite number")
    return float(value)


def task_from_mapping(data: Mapping[str, Any], *, source: str = "task") -> TaskDefinition:
    """Validate a parsed task file (or :func:`task_to_mapping`'s dict)."""
    top = Section(data, path="", source=source)
    top.integer("task_file_version", low=1, high=TASK_FILE_VERSION)
    arm = top.text("arm", what="the name of the arm this task moves (its arm file's name)")
    theta_m_deg = top.number("theta_m_deg", unit="deg", gt=0.0, le=360.0)
    t_m_s = top.number("t_m_s", unit="s", gt=0.0, le=60.0)
    t_r_s = top.optional_number("t_r_s", unit="s", gt=0.0, le=60.0)
    design_f1_hz = top.optional_number("design_f1_hz", unit="Hz", gt=0.0)
    families_section = top.section("families", what="the families to run and their grids")
    grids: dict[str, tuple[float, ...]] = {}
    families: list[str] = []
    for tag in families_section.field_names():
        if tag not in GRID_FAMILIES:
            raise TaskError(f"{source}: families.{tag}: a task file gives grids for "
                            f"{', '.join(GRID_FAMILIES)} only")
        fam = families_section.section(tag, what="the family's parameter grids")
        for param in family_spec(tag).param_names:
            grids[grid_field(tag, param)] = _grid_values(fam, param, family=tag)
        fam.done()
        families.append(tag)
    families_section.done()
    if not families:
        raise TaskError(f"{source}: families is empty: give at least one family and its grid")
    reference = top.optional_section("reference")
    r_z, zeta = REFERENCE_R_Z, REFERENCE_ZETA
    if reference is not None:
        reference.text("family", what="the reference's family (M1)",
                       check=lambda f: "" if f == "M1" else "must be M1 (SPEC §3)")
        r_z = reference.number("r_z", unit="1", gt=0.0)
        zeta = reference.number("zeta", unit="1", gt=0.0, lt=1.0)
        reference.done()
    top.done()
    try:
        grid = DoeGrid(**grids)
    except DoeError as err:
        raise TaskError(f"{source}: families: {err}") from None
    return TaskDefinition(arm=arm, theta_m_deg=theta_m_deg, t_m_s=t_m_s, t_r_s=t_r_s,
                          design_f1_hz=design_f1_hz, families=tuple(families), grid=grid,
                          reference_r_z=r_z, reference_zeta=zeta)


def task_from_text(text: str, *, source: str) -> TaskDefinition:
    return task_from_mapping(load_yaml_mapping(text, source=source), source=source)


def task_to_mapping(task: TaskDefinition) -> dict[str, Any]:
    """The canonical plain form (the file's structure, grids as lists)."""
    grid = dataclasses.asdict(task.grid)
    return {
        "task_file_version": TASK_FILE_VERSION, "arm": task.arm,
        "theta_m_deg": task.theta_m_deg, "t_m_s": task.t_m_s, "t_r_s": task.t_r_s,
        "design_f1_hz": task.design_f1_hz,
        "families": {tag: {p: list(grid[grid_field(tag, p)])
                           for p in family_spec(tag).param_names} for tag in task.families},
        "reference": {"family": "M1", "r_z": task.reference_r_z, "zeta": task.reference_zeta},
    }
