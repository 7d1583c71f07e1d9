"""An arm file updated to identified values (issue #13, SPEC §8): the calibrated arm.

Two kinds of identified value reach an arm file (docs/ARM_AND_TASK_FILES.md):

- **the plant's mode-1 calibration target** ``calibration.mode1_target_hz``: the arm's mode 1
  on the joint spring with the output held, which the plant's bending stiffness is scaled to
  (model updating). A calibration to a table of results fits it directly;
- **mode 1 as it rings** (f_n, ζ): what `identify` measures in a recording is the *coupled*
  plant's pole, drive and speed loop included (mbc_plant.core.plant.coupled_mode_1), ≈ 0.1 %
  below the calibration target. :func:`arm_for_coupled_mode_1` finds the target and the
  Rayleigh damping whose coupled pole is the identified one.

**Damping.** The arm carries Rayleigh α, β ([C] = α[M] + β[K]), two numbers; one identified
mode gives one ζ. The rule: α and β are scaled by one factor c (the base arm's α : β kept,
so every mode's ζ_i = α/(2ω_i) + β ω_i/2 scales by c), c chosen so the coupled mode-1 ζ is
the identified one. An arm without damping (α = β = 0) takes stiffness-proportional damping
(α = 0, β from ζ = β ω1 / 2, then the same factor). Both α and β would follow from two
identified modes; the 30 Hz residual window rarely shows mode 2 (46 Hz on L363), so this is
not done.

Both unknowns are found together by a fixed-point iteration: the target scaled by
f_id / f_n and c by ζ_id / ζ until both match to :data:`RTOL` (each step is one plant
build: ≈ 0.08 s; the cross-coupling is weak, 3–5 steps).

:func:`updated_arm_mapping` writes the values into an arm file's own mapping (its material
names, published frequencies and the rest kept) and checks the result with the strict reader,
so what is written is an arm file that sweeps take.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from mbc_plant.core.arm_model import ArmModel, arm_from_mapping
from mbc_plant.core.plant import PlantModel, coupled_mode_1
from mbc_plant.core.rig import ArmGeometry, Rig

RTOL = 1e-9
"""Relative match of the coupled pole to the identified (f_n, ζ)."""
MAX_STEPS = 40


class ArmUpdateError(ValueError):
    """Identified values cannot be put into the arm; the message names the value and why."""


@dataclass(frozen=True)
class RayleighDamping:
    alpha_per_s: float
    beta_s: float


@dataclass(frozen=True)
class CoupledFit:
    """The arm values whose coupled mode-1 pole is the identified one."""

    mode1_target_hz: float
    damping: RayleighDamping
    damping_factor: float
    """c: the new α, β over the base arm's (for an undamped base, over β = 2ζ/ω1)."""
    f_n_hz: float
    zeta: float
    """The coupled pole reached (equal to the identified one to RTOL)."""
    steps: int


def damped(geometry: ArmGeometry, damping: RayleighDamping) -> ArmGeometry:
    """The geometry with this Rayleigh damping."""
    return dataclasses.replace(geometry, rayleigh_alpha_per_s=damping.alpha_per_s,
                               rayleigh_beta_s=damping.beta_s)


def coupled_pole(arm: ArmModel, *, rig: Rig, mode1_target_hz: float,
                 damping: RayleighDamping) -> tuple[float, float]:
    """(f_n, ζ) of the coupled mode-1 pole of the arm's plant at this target and damping."""
    plant = PlantModel.build(damped(arm.geometry, damping), rig=rig,
                             calibrate_f1_hz=mode1_target_hz, n_modes=arm.n_modes,
                             n_elements=arm.n_elements)
    return coupled_mode_1(plant)


def arm_for_coupled_mode_1(arm: ArmModel, *, f_n_hz: float, zeta: float,
                           rig: Rig | None = None) -> CoupledFit:
    """The calibration target and Rayleigh damping (module doc's rule) that put the coupled
    mode-1 pole of the arm's plant at (f_n_hz, zeta); ``rig``: the output stage and control
    rate (default: the arm's drive on the default rig)."""
    if not (math.isfinite(f_n_hz) and f_n_hz > 0.0):
        raise ArmUpdateError(f"f_n_hz = {f_n_hz!r} must be a finite frequency > 0 Hz")
    if not (math.isfinite(zeta) and 0.0 < zeta < 0.5):
        raise ArmUpdateError(f"zeta = {zeta!r} must lie in (0, 0.5): a lightly damped mode")
    the_rig = rig if rig is not None else arm.rig()
    g = arm.geometry
    base = RayleighDamping(g.rayleigh_alpha_per_s, g.rayleigh_beta_s)
    if base.alpha_per_s == 0.0 and base.beta_s == 0.0:
        base = RayleighDamping(0.0, 2.0 * zeta / (2.0 * math.pi * f_n_hz))
    target, c = f_n_hz, 1.0
    for step in range(1, MAX_STEPS + 1):
        damping = RayleighDamping(c * base.alpha_per_s, c * base.beta_s)
        f, z = coupled_pole(arm, rig=the_rig, mode1_target_hz=target, damping=damping)
        if abs(f / f_n_hz - 1.0) <= RTOL and abs(z / zeta - 1.0) <= RTOL:
            return CoupledFit(mode1_target_hz=target, damping=damping, damping_factor=c,
                              f_n_hz=f, zeta=z, steps=step)
        if not (math.isfinite(f) and math.isfinite(z) and z > 0.0):
            break
        target, c = target * f_n_hz / f, c * zeta / z
    raise ArmUpdateError(f"no calibration target and Rayleigh damping of arm {arm.key} put its "
                         f"coupled mode 1 at f_n = {f_n_hz:.6g} Hz, ζ = {zeta:.4g} (not "
                         f"converged in {MAX_STEPS} steps): is the value this arm's mode 1?")


def updated_arm_mapping(base: Mapping[str, Any], *, mode1_target_hz: float,
                        damping: RayleighDamping | None = None,
                        source: str = "calibrated arm") -> tuple[dict[str, Any], ArmModel]:
    """A copy of an arm file's mapping with ``calibration.mode1_target_hz`` (and the
    damping, when given) replaced, and the ArmModel the strict reader makes of it."""
    out = copy.deepcopy(dict(base))
    out["calibration"] = {"mode1_target_hz": float(mode1_target_hz)}
    if damping is not None:
        out["damping"] = {"rayleigh_alpha_per_s": float(damping.alpha_per_s),
                          "rayleigh_beta_s": float(damping.beta_s)}
    return out, arm_from_mapping(out, source=source)
