"""Plant variants (SPEC §7 robustness): the arm with its mode-1 frequency and damping scaled."""

from __future__ import annotations

import numpy as np
import pytest

from mbc_plant.arm_files import paper_arm
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.plant_variant import PlantVariant, PlantVariantError, variant_arm
from mbc_plant.core.rig import Rig

L363 = paper_arm("L363")


def _plant(arm: ArmModel) -> PlantModel:
    return PlantModel.build(arm.geometry, rig=Rig(), calibrate_f1_hz=arm.calibrate_f1_hz)


def test_names_say_the_scales_in_percent() -> None:
    assert PlantVariant(f1_scale=0.9).key("L363") == "L363_f90"
    assert PlantVariant(f1_scale=0.975, damping_scale=0.5).key("L363") == "L363_f97p5_d50"
    assert PlantVariant(damping_scale=2.0).key("L500") == "L500_d200"
    assert variant_arm(L363, PlantVariant(), nominal_f1_hz=6.85) is L363
    with pytest.raises(PlantVariantError, match=r"f1_scale = 0\.1 is outside"):
        PlantVariant(f1_scale=0.1)
    with pytest.raises(PlantVariantError, match="not a valid arm name"):
        PlantVariant(f1_scale=0.9).key("A" * 30)


def test_damping_scale_scales_every_modal_damping_ratio() -> None:
    """Rayleigh damping ζ_i = α / (2 ω_i) + β ω_i / 2: α and β × d at the same ω_i give ζ_i × d."""
    nominal = _plant(L363)
    doubled = _plant(variant_arm(L363, PlantVariant(damping_scale=2.0), nominal_f1_hz=6.85))
    np.testing.assert_allclose(doubled.modes.frequencies_hz, nominal.modes.frequencies_hz,
                               rtol=1e-9)
    np.testing.assert_allclose(doubled.modes.damping_ratios, 2.0 * nominal.modes.damping_ratios,
                               rtol=1e-9)


def test_f1_scale_moves_mode_1_to_the_scaled_target() -> None:
    low = _plant(variant_arm(L363, PlantVariant(f1_scale=0.9), nominal_f1_hz=6.85))
    assert low.modes.frequencies_hz[0] == pytest.approx(0.9 * 6.85, rel=1e-6)
