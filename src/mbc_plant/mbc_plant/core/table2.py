"""The model against the paper's Table 2: first-principles and calibrated modes side by side."""

from __future__ import annotations

import functools
from dataclasses import dataclass

from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.modal import (
    DEFAULT_N_ELEMENTS,
    NamedMode,
    all_modes,
    calibrate_stiffness_scale,
    in_plane_modes,
)
from mbc_plant.core.rig import Rig


@dataclass(frozen=True)
class ModeRow:
    """One model mode, with the paper's mode it is identified with (if any)."""

    arm_key: str
    kind: str
    order: int
    excited_by_planar_motion: bool
    first_principles_hz: float
    calibrated_hz: float
    paper_mode: int | None
    paper_sim_hz: float | None
    paper_exp_hz: float | None

    @property
    def first_principles_error_pct(self) -> float | None:
        """Uncalibrated model against the paper's experiment."""
        if self.paper_exp_hz is None:
            return None
        return (self.first_principles_hz - self.paper_exp_hz) / self.paper_exp_hz * 100.0


@dataclass(frozen=True)
class ModalComparison:
    arm: ArmModel
    stiffness_scale: float
    target_f1_hz: float
    rows: tuple[ModeRow, ...]


@functools.lru_cache(maxsize=64)
def in_plane_f1_hz(arm: ArmModel, *, k_m: float, n_elements: int) -> float:
    """The arm model's own (first-principles) mode 1 on a joint of stiffness k_m.

    Cached (an arm model is frozen and hashable): every summary states it for each arm, and
    a graph sweep summarises after every trial, on the core its workers need (≈ 2.7 ms an
    eigen-solve, twice per checkpoint)."""
    modes = in_plane_modes(arm.geometry, joint_stiffness_nm_per_rad=k_m, n_modes=1,
                           n_elements=n_elements)
    return float(modes.frequencies_hz[0])


def compare_with_table2(arm: ArmModel, *, rig: Rig | None = None, max_hz: float = 150.0,
                        calibrate_f1_hz: float | None = None,
                        n_elements: int = DEFAULT_N_ELEMENTS) -> ModalComparison:
    """Model modes up to max_hz for one arm, each paper mode matched to the nearest model mode.

    Matching is by first-principles frequency, over every kind of mode, so which
    physical mode the paper's modes 2 and 3 are is a result, not an input.
    The calibration target defaults to the arm's experimental mode 1; the
    calibrated column scales every modulus of the laminate by the same factor
    (a calibration of the material), so out-of-plane and torsion modes move too.
    """
    rig = rig if rig is not None else arm.rig()
    k_m = rig.gearbox.stiffness_nm_per_rad
    sim_hz, exp_hz = arm.published_sim_hz or (), arm.published_exp_hz or ()
    target = calibrate_f1_hz if calibrate_f1_hz is not None else arm.calibrate_f1_hz
    if target is None:
        target = exp_hz[0] if exp_hz else in_plane_f1_hz(arm, k_m=k_m, n_elements=n_elements)
    scale = calibrate_stiffness_scale(arm.geometry, target_f1_hz=target,
                                      joint_stiffness_nm_per_rad=k_m, n_elements=n_elements)
    raw = all_modes(arm.geometry, joint_stiffness_nm_per_rad=k_m, n_elements=n_elements)
    cal = all_modes(arm.geometry, joint_stiffness_nm_per_rad=k_m, n_elements=n_elements,
                    stiffness_scale=scale)
    by_key = {(m.kind, m.order): m for m in cal}
    matched: dict[tuple[str, int], int] = {}
    for i, paper_hz in enumerate(exp_hz):
        nearest: NamedMode = min(raw, key=lambda m: abs(m.frequency_hz - paper_hz))
        matched.setdefault((nearest.kind, nearest.order), i)
    rows = []
    for mode in raw:
        key = (mode.kind, mode.order)
        if mode.frequency_hz > max_hz and key not in matched:
            continue
        paper = matched.get(key)
        rows.append(ModeRow(
            arm_key=arm.key, kind=mode.kind, order=mode.order,
            excited_by_planar_motion=mode.excited_by_planar_motion,
            first_principles_hz=mode.frequency_hz, calibrated_hz=by_key[key].frequency_hz,
            paper_mode=None if paper is None else paper + 1,
            paper_sim_hz=None if paper is None else sim_hz[paper],
            paper_exp_hz=None if paper is None else exp_hz[paper]))
    return ModalComparison(arm=arm, stiffness_scale=scale, target_f1_hz=target,
                           rows=tuple(rows))


def render_markdown(comparison: ModalComparison) -> str:
    """The comparison as a Markdown table with a one-line caption."""
    arm = comparison.arm
    lines = [f"**{arm.key}** (L = {arm.length_mm} mm): calibrated bending stiffness × "
             f"{comparison.stiffness_scale:.4f} (mode 1 → {comparison.target_f1_hz} Hz)", "",
             "| model mode | planar motion excites | first principles (Hz) | calibrated (Hz) "
             "| paper mode | paper sim (Hz) | paper exp (Hz) | first principles vs exp |",
             "|---|---|---|---|---|---|---|---|"]

    def fmt(value: float | None, spec: str) -> str:
        return "" if value is None else format(value, spec)

    for r in comparison.rows:
        err = r.first_principles_error_pct
        lines.append(
            f"| {r.kind} {r.order} | {'yes' if r.excited_by_planar_motion else 'no'} "
            f"| {r.first_principles_hz:.3f} | {r.calibrated_hz:.3f} "
            f"| {'' if r.paper_mode is None else r.paper_mode} | {fmt(r.paper_sim_hz, '.3f')} "
            f"| {fmt(r.paper_exp_hz, '.3f')} | {'' if err is None else f'{err:+.1f} %'} |")
    return "\n".join(lines)
