"""The modal table of a report: the arm model's modes against the paper's Table 2.

Built with the sweep's own model settings (joint stiffness, element count, calibration
target), so it describes the plant the sweep ran; see mbc_plant.core.table2.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from mbc_plant.arm_files import paper_arms
from mbc_plant.core.modal import DEFAULT_N_ELEMENTS
from mbc_plant.core.rig import HarmonicDrive, Rig
from mbc_plant.core.table2 import ModalComparison, compare_with_table2


def _float(settings: Mapping[str, Any], key: str) -> float | None:
    value = settings.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def modal_comparisons(arm_keys: tuple[str, ...], *, settings: Mapping[str, Any]
                      ) -> tuple[ModalComparison, ...]:
    """compare_with_table2 for every arm of the sweep that is a shipped arm with published
    (Table 2) frequencies; others are skipped."""
    stiffness = _float(settings, "joint_stiffness_nm_per_rad")
    gearbox = (HarmonicDrive() if stiffness is None
               else HarmonicDrive(stiffness_nm_per_rad=stiffness))
    rig = Rig(gearbox=gearbox)
    n_elements_value = _float(settings, "n_elements")
    n_elements = DEFAULT_N_ELEMENTS if n_elements_value is None else int(n_elements_value)
    targets = settings.get("plant_f1_hz")
    targets = targets if isinstance(targets, Mapping) else {}
    out = []
    arms = paper_arms()
    for key in arm_keys:
        if key not in arms or not arms[key].has_table2:
            continue
        target = targets.get(key)
        out.append(compare_with_table2(
            arms[key], rig=rig, n_elements=n_elements,
            calibrate_f1_hz=None if not isinstance(target, int | float) else float(target)))
    return tuple(out)


MODAL_HEADER = ("model mode", "planar motion excites", "first principles (Hz)",
                "calibrated (Hz)", "paper mode", "paper sim (Hz)", "paper exp (Hz)",
                "first principles vs exp")


def modal_rows(comparison: ModalComparison) -> list[list[str]]:
    """The table's rows as text (the same cells as table2.render_markdown)."""
    def fmt(value: float | None) -> str:
        return "" if value is None else f"{value:.3f}"

    rows = []
    for r in comparison.rows:
        err = r.first_principles_error_pct
        rows.append([f"{r.kind} {r.order}", "yes" if r.excited_by_planar_motion else "no",
                     f"{r.first_principles_hz:.3f}", f"{r.calibrated_hz:.3f}",
                     "" if r.paper_mode is None else str(r.paper_mode), fmt(r.paper_sim_hz),
                     fmt(r.paper_exp_hz), "" if err is None else f"{err:+.1f} %"])
    return rows


__all__ = ["MODAL_HEADER", "modal_comparisons", "modal_rows"]
