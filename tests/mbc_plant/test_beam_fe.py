"""Beam finite elements against Euler–Bernoulli closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from mbc_plant.core.beam_fe import MeshError, assemble_bending, mesh_with_node_at
from mbc_plant.core.modal import in_plane_modes
from mbc_plant.core.rig import ArmGeometry, Ply

EI = 1.52  # N·m²
RHO_A = 0.0906  # kg/m
L = 0.5
CANTILEVER_BETA_L = (1.8751040687, 4.6940911330, 7.8547574382)


def _clamped_uniform(n_elements: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nodes = mesh_with_node_at(length_m=L, node_at_m=L, n_elements=n_elements)
    model = assemble_bending(nodes_m=nodes, ei_nm2=EI, mass_per_length_kgpm=RHO_A,
                             sensor_at_m=L, sensor_mass_kg=0.0, sensor_rotary_inertia_kgm2=0.0)
    return model.stiffness[1:, 1:], model.mass[1:, 1:], nodes  # root rotation clamped


def test_uniform_cantilever_frequencies_match_the_closed_form() -> None:
    k, m, _ = _clamped_uniform(24)
    f = np.sqrt(scipy.linalg.eigh(k, m, eigvals_only=True)[:3]) / (2 * np.pi)
    expected = np.array(CANTILEVER_BETA_L) ** 2 / (2 * np.pi) * np.sqrt(EI / (RHO_A * L**4))
    np.testing.assert_allclose(f, expected, rtol=1e-5)


def test_static_tip_deflection_matches_pl3_over_3ei() -> None:
    k, _, _ = _clamped_uniform(7)
    load = np.zeros(k.shape[0])
    load[-2] = 2.5  # N at the tip's transverse DOF
    u = np.linalg.solve(k, load)
    assert u[-2] == pytest.approx(2.5 * L**3 / (3 * EI), rel=1e-10)
    assert u[-1] == pytest.approx(2.5 * L**2 / (2 * EI), rel=1e-10)


def test_mode1_converges_from_above_with_element_count() -> None:
    geometry = ArmGeometry(length_m=0.363)
    def f1(n: int) -> float:
        return float(in_plane_modes(geometry, joint_stiffness_nm_per_rad=16000.0, n_modes=1,
                                    n_elements=n).frequencies_hz[0])

    # Beyond ~40 elements rounding in the eigensolver (~1e-8) exceeds the discretisation error.
    reference = f1(32)
    errors = np.array([f1(n) - reference for n in (2, 4, 8)]) / reference
    assert np.all(errors > 0.0), f"consistent-mass Hermite elements bound from above: {errors}"
    # Cubic elements: frequency error ∝ h⁴, so each halving of h cuts it ~16×.
    assert np.all(errors[:-1] / errors[1:] > 10.0), errors
    assert abs(f1(24) - reference) / reference < 1e-7  # the default mesh is converged


def test_rigid_arm_on_joint_spring_rocks_at_sqrt_k_over_j() -> None:
    def rocking(scale: float) -> tuple[float, float]:
        ply = Ply(e1_pa=40.51e9 * scale, e2_pa=13.96e9 * scale, g12_pa=3.1e9 * scale)
        modes = in_plane_modes(ArmGeometry(length_m=0.363, ply=ply),
                               joint_stiffness_nm_per_rad=16000.0, n_modes=1)
        rigid = np.sqrt(16000.0 / modes.joint_inertia_kgm2) / (2 * np.pi)
        return float(modes.frequencies_hz[0]), float(rigid)

    f5, rigid = rocking(1e5)
    f6, _ = rocking(1e6)
    assert f5 < f6 < rigid
    assert f6 == pytest.approx(rigid, rel=1e-3)
    # Dunkerley: 1/f² = 1/f_rigid² + (link compliance ∝ 1/scale).
    excess = [1 / f**2 - 1 / rigid**2 for f in (f5, f6)]
    assert excess[0] / excess[1] == pytest.approx(10.0, rel=1e-2)


def test_joint_inertia_is_the_rigid_link_plus_sensor() -> None:
    geometry = ArmGeometry(length_m=0.5)
    modes = in_plane_modes(geometry, joint_stiffness_nm_per_rad=16000.0)
    rho_a = 1510 * 0.020 * 0.003
    xs = 0.5 - 0.04
    expected = rho_a * 0.5**3 / 3 + 0.054 * xs**2 + geometry.sensor_inertia_inplane_kgm2
    assert modes.joint_inertia_kgm2 == pytest.approx(expected, rel=1e-12)


def test_mesh_needs_a_node_each_side_of_the_sensor() -> None:
    with pytest.raises(MeshError, match="n_elements"):
        mesh_with_node_at(length_m=0.4, node_at_m=0.36, n_elements=1)
    nodes = mesh_with_node_at(length_m=0.4, node_at_m=0.36, n_elements=10)
    assert np.any(nodes == 0.36) and nodes[0] == 0.0 and nodes[-1] == 0.4
