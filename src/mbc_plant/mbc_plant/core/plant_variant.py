"""A plant variant: the arm with its mode-1 frequency and its damping scaled (SPEC §7 robustness).

A robustness sweep holds the designs fixed and runs them on plants whose f1 is the nominal
plant's × ``f1_scale`` and whose modal damping is × ``damping_scale``. A variant is an arm
model of its own, so that every engine, the descriptor and the reports treat it as any arm:

* its mode 1 is calibrated to ``nominal_f1_hz × f1_scale`` (the calibration scales the
  bending stiffness: mbc_plant.core.plant.PlantModel.build);
* both Rayleigh coefficients α, β are × ``damping_scale``, which scales every modal damping
  ratio ζ_i = α / (2 ω_i) + β ω_i / 2 by that factor at fixed ω_i;
* its name is the arm's with the scales in percent, ``L363_f90``, ``L363_d200``,
  ``L363_f97p5_d50`` (``p`` for the decimal point: arm names hold letters, digits and '_'),
  so its trial ids (``L363_f90-M2-rn1.5``) and bag directories name the scales.

The nominal variant (both scales 1) is the arm itself, its name unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from mbc_plant.core.arm_model import ARM_KEY, ArmModel

SCALE_RANGE: tuple[float, float] = (0.2, 5.0)
"""Allowed f1 and damping scales (a stiffness scale of f1_scale², 0.04 … 25)."""


class PlantVariantError(ValueError):
    """A scale outside SCALE_RANGE, or a variant name an arm name cannot hold."""


def _percent_text(scale: float) -> str:
    """100 × scale, ≤ 6 significant digits, '.' written 'p': 0.9 → '90', 0.975 → '97p5'."""
    return f"{100.0 * scale:.6g}".replace(".", "p")


@dataclass(frozen=True)
class PlantVariant:
    f1_scale: float = 1.0
    """Plant mode-1 frequency / the nominal plant's."""
    damping_scale: float = 1.0
    """Modal damping ratios / the nominal plant's."""

    def __post_init__(self) -> None:
        low, high = SCALE_RANGE
        for name in ("f1_scale", "damping_scale"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)
                    and low <= value <= high):
                raise PlantVariantError(f"{name} = {value!r} is outside the allowed range "
                                        f"[{low:g}, {high:g}]")

    @property
    def nominal(self) -> bool:
        return self.f1_scale == 1.0 and self.damping_scale == 1.0

    @property
    def suffix(self) -> str:
        """'' for the nominal plant, else '_f<percent>' and/or '_d<percent>'."""
        parts = ([f"f{_percent_text(self.f1_scale)}"] if self.f1_scale != 1.0 else []) + (
            [f"d{_percent_text(self.damping_scale)}"] if self.damping_scale != 1.0 else [])
        return "".join(f"_{p}" for p in parts)

    def key(self, arm_key: str) -> str:
        """The variant arm's name: arm_key + suffix (refused if no arm name can hold it)."""
        key = arm_key + self.suffix
        if not ARM_KEY.match(key):
            raise PlantVariantError(f"plant variant {key!r} of arm {arm_key!r} is not a valid "
                                    "arm name (≤ 32 letters, digits and '_'): shorten the "
                                    "arm's name or round the scales")
        return key


def variant_arm(arm: ArmModel, variant: PlantVariant, *, nominal_f1_hz: float) -> ArmModel:
    """The arm model of a variant (module docstring); ``nominal_f1_hz`` is the nominal plant's
    mode 1 (its calibration target, or its first-principles f1 when it has none)."""
    if variant.nominal:
        return arm
    if not (math.isfinite(nominal_f1_hz) and nominal_f1_hz > 0.0):
        raise PlantVariantError(f"nominal_f1_hz = {nominal_f1_hz!r} must be > 0 Hz")
    g = arm.geometry
    geometry = dataclasses.replace(
        g, rayleigh_alpha_per_s=g.rayleigh_alpha_per_s * variant.damping_scale,
        rayleigh_beta_s=g.rayleigh_beta_s * variant.damping_scale)
    return dataclasses.replace(arm, key=variant.key(arm.key), geometry=geometry,
                               calibrate_f1_hz=nominal_f1_hz * variant.f1_scale)


__all__ = ["SCALE_RANGE", "PlantVariant", "PlantVariantError", "variant_arm"]
