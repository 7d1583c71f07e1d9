"""Classical lamination theory against hand calculations."""

from __future__ import annotations

import numpy as np
import pytest

from mbc_plant.core.laminate import (
    laminate_abd,
    reduced_stiffness_pa,
    rotated_stiffness_pa,
    section_properties,
)
from mbc_plant.core.rig import ArmGeometry, Ply


def test_reduced_stiffness_matches_hand_values() -> None:
    ply = Ply()
    nu21 = 0.22 * 13.96 / 40.51  # = 0.075813
    q = reduced_stiffness_pa(ply)
    assert q[0, 0] == pytest.approx(40.51e9 / (1 - 0.22 * nu21), rel=1e-12)
    assert q[1, 1] == pytest.approx(13.96e9 / (1 - 0.22 * nu21), rel=1e-12)
    assert q[0, 1] == pytest.approx(0.22 * 13.96e9 / (1 - 0.22 * nu21), rel=1e-12)
    assert q[2, 2] == 3.1e9


def test_rotation_by_90_degrees_swaps_the_fibre_and_transverse_axes() -> None:
    ply = Ply()
    q0 = reduced_stiffness_pa(ply)
    q90 = rotated_stiffness_pa(ply, 90.0)
    assert q90[0, 0] == pytest.approx(q0[1, 1], rel=1e-12)
    assert q90[1, 1] == pytest.approx(q0[0, 0], rel=1e-12)
    assert q90[2, 2] == pytest.approx(q0[2, 2], rel=1e-12)
    assert abs(q90[0, 2]) < 1e-6 * q0[0, 0]


def test_unidirectional_strip_gives_e1_b_t3_over_12() -> None:
    geometry = ArmGeometry(length_m=0.4, layup_deg=(0.0,) * 6)
    section = section_properties(geometry)
    expected = 40.51e9 * 0.020 * 0.003**3 / 12.0
    assert section.ei_inplane_nm2 == pytest.approx(expected, rel=1e-12)
    assert section.ei_outofplane_nm2 == pytest.approx(40.51e9 * 0.003 * 0.020**3 / 12.0, rel=1e-12)


def test_paper_layup_is_symmetric_and_d11_matches_hand_sum() -> None:
    ply = Ply()
    lam = laminate_abd(ply=ply, layup_deg=(0, 90, 0, 0, 90, 0), thickness_m=0.003)
    assert np.max(np.abs(lam.b_n)) < 1e-9
    q0 = reduced_stiffness_pa(ply)[0, 0]
    q90 = reduced_stiffness_pa(ply)[1, 1]
    # Plies of 0.5 mm: 0° at |z| ∈ [1.0, 1.5] and [0, 0.5] mm, 90° at [0.5, 1.0] mm.
    d11 = 2.0 / 3.0 * (q0 * (1.5**3 - 1.0**3 + 0.5**3) + q90 * (1.0**3 - 0.5**3)) * 1e-9
    assert lam.d_nm[0, 0] == pytest.approx(d11, rel=1e-12)
    # Narrow beam EI = b / d11 is below the plate value b·D11 (Poisson relief) but close.
    ei = section_properties(ArmGeometry(length_m=0.363)).ei_inplane_nm2
    assert 0.97 * 0.020 * d11 < ei < 0.020 * d11
