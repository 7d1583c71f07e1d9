"""`identify --write-arm FILE`: the identified mode 1 written into an arm file (issue #13).

The base arm is ``--arm-file`` (its fields as written) or, by default, the arm definition
the bags' trial descriptors carry (descriptor version 2: the very arm the bags were recorded
with). The identified values are one estimator's combination over the arm's trials: the
estimator whose combined f1 interval is the narrower (the two estimate the same recordings,
so they are not combined with each other). What the recordings show is the coupled plant's
pole (f_n, ζ); mbc_plant.core.arm_update.arm_for_coupled_mode_1 finds the arm's mode-1
calibration target and Rayleigh damping (α and β scaled by one factor) whose coupled pole it
is, on the bags' rig (output stage, control rate) with the base arm's drive, and the strict
reader checks the file before it is written.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mbc_daq.core.modal_id import ESTIMATORS, CombinedMode
from mbc_plant.arm_files import load_arm_file, read_arm_mapping
from mbc_plant.core.arm_model import ArmModel, arm_digest, arm_to_mapping
from mbc_plant.core.arm_update import CoupledFit, arm_for_coupled_mode_1, updated_arm_mapping
from mbc_plant.core.definition_io import definition_yaml
from mbc_plant.core.rig import Rig
from mbc_plant.trial_descriptor import TrialDescriptor


class WriteArmError(ValueError):
    """The identified arm cannot be written as asked; the message says what to give."""


@dataclass(frozen=True)
class IdentifiedArm:
    group: str
    """The identify result's arm group the values come from."""
    estimator: str
    combined: CombinedMode
    base: str
    """Where the base arm came from: the arm file, or the bags' descriptors."""
    arm: ArmModel
    """The written arm, as the strict reader reads it."""
    fit: CoupledFit
    text: str


def pick_estimator(modes: Sequence[CombinedMode]) -> CombinedMode:
    """Mode 1 of the estimator with the narrower combined f1 interval."""
    ones = [c for c in modes if c.mode == 1]
    if not ones:
        raise WriteArmError("--write-arm: no estimator identified mode 1 in these bags; "
                            "nothing to write")
    return min(ones, key=lambda c: (c.f_hz.ci[1] - c.f_hz.ci[0], ESTIMATORS.index(c.estimator)))


def descriptor_arm(descriptors: Sequence[TrialDescriptor]) -> ArmModel:
    """The one arm definition the descriptors carry (refused when they differ)."""
    digests = {arm_digest(d.arm_model) for d in descriptors}
    if len(digests) != 1:
        raise WriteArmError(f"--write-arm: the bags of arm {descriptors[0].arm} carry "
                            f"{len(digests)} different arm definitions; give --arm-file")
    return descriptors[0].arm_model


def identified_arm(*, group: str, modes: Sequence[CombinedMode],
                   descriptors: Sequence[TrialDescriptor], arm_file: Path | None,
                   source: str) -> IdentifiedArm:
    """The base arm with the identified mode 1 (module doc), and its file's text."""
    combined = pick_estimator(modes)
    if arm_file is not None:
        base_arm = load_arm_file(arm_file)
        base_mapping = read_arm_mapping(arm_file)
        base = str(arm_file)
    elif descriptors:
        base_arm = descriptor_arm(descriptors)
        base_mapping = arm_to_mapping(base_arm)
        base = f"the arm definition in the bags' descriptors ({base_arm.key})"
    else:
        raise WriteArmError("--write-arm: these bags carry no trial descriptor (no arm "
                            "definition); give the arm as --arm-file")
    rig = base_arm.rig(base=descriptors[0].rig) if descriptors else base_arm.rig(base=Rig())
    fit = arm_for_coupled_mode_1(base_arm, f_n_hz=combined.f_hz.value,
                                 zeta=combined.zeta.value, rig=rig)
    mapping, arm = updated_arm_mapping(base_mapping, mode1_target_hz=fit.mode1_target_hz,
                                       damping=fit.damping, source=f"identified arm ({base})")
    f, z = combined.f_hz, combined.zeta
    header = [
        f"Identified arm {arm.key}: mode 1 from recordings, written by `ros2 run mbc_daq "
        "identify` (docs/IDENTIFY.md).",
        f"recordings: {source} ({len(combined.trial_ids)} trials combined, estimator "
        f"{combined.estimator}); base: {base}",
        f"coupled mode 1: f_n = {f.value:.6g} Hz [{f.ci[0]:.6g}, {f.ci[1]:.6g}], zeta = "
        f"{z.value:.4g} [{z.ci[0]:.4g}, {z.ci[1]:.4g}] (intervals as identify prints them)",
        f"-> calibration.mode1_target_hz (output held) and damping (the base's alpha, beta x "
        f"{fit.damping_factor:.6g}) put the plant's coupled pole there; every other field is "
        "the base's.",
    ]
    return IdentifiedArm(group=group, estimator=combined.estimator, combined=combined,
                         base=base, arm=arm, fit=fit, text=definition_yaml(mapping,
                                                                           header=header))


def identified_arm_document(a: IdentifiedArm, *, path: Path) -> dict[str, Any]:
    """The --json document's ``arm_written`` (docs/IDENTIFY.md)."""
    return {"file": str(path), "arm": a.arm.key, "group": a.group, "base": a.base,
            "estimator": a.estimator, "f_n_hz": a.combined.f_hz.value,
            "f_ci_hz": list(a.combined.f_hz.ci), "zeta": a.combined.zeta.value,
            "zeta_ci": list(a.combined.zeta.ci), "mode1_target_hz": a.fit.mode1_target_hz,
            "rayleigh_alpha_per_s": a.fit.damping.alpha_per_s,
            "rayleigh_beta_s": a.fit.damping.beta_s, "damping_factor": a.fit.damping_factor}
