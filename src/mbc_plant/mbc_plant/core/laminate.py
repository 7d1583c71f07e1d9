"""Classical lamination theory for the arm's section (SPEC §2).

The arm bends in the plane of motion through its thickness, so the in-plane
bending stiffness is a laminate (plate) bending stiffness; bending about the
other axis and torsion come from the same ply data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mbc_plant.core.rig import ArmGeometry, Ply, PlyLayer

FloatArray = NDArray[np.float64]


def reduced_stiffness_pa(ply: Ply) -> FloatArray:
    """Plane-stress reduced stiffness [Q] of one ply in its material axes (Pa)."""
    nu21 = ply.nu12 * ply.e2_pa / ply.e1_pa
    denom = 1.0 - ply.nu12 * nu21
    q11 = ply.e1_pa / denom
    q22 = ply.e2_pa / denom
    q12 = ply.nu12 * ply.e2_pa / denom
    return np.array([[q11, q12, 0.0], [q12, q22, 0.0], [0.0, 0.0, ply.g12_pa]])


def rotated_stiffness_pa(ply: Ply, angle_deg: float) -> FloatArray:
    """Transformed reduced stiffness [Q̄] of a ply at angle_deg from the arm axis (Pa)."""
    q = reduced_stiffness_pa(ply)
    c = math.cos(math.radians(angle_deg))
    s = math.sin(math.radians(angle_deg))
    # Reuter-matrix form: Q̄ = T⁻¹ Q T⁻ᵀ for engineering shear strain.
    t_inv = np.array([[c * c, s * s, -2.0 * c * s],
                      [s * s, c * c, 2.0 * c * s],
                      [c * s, -c * s, c * c - s * s]])
    qbar: FloatArray = t_inv @ q @ t_inv.T
    return qbar


@dataclass(frozen=True)
class LaminateStiffness:
    """[A], [B], [D] of a laminate per unit width (N/m, N, N·m)."""

    a_npm: FloatArray
    b_n: FloatArray
    d_nm: FloatArray
    thickness_m: float


def laminate_abd(*, ply: Ply, layup_deg: tuple[float, ...],
                 thickness_m: float) -> LaminateStiffness:
    """ABD matrices for equal-thickness plies stacked from the bottom face up."""
    each = thickness_m / len(layup_deg)
    return laminate_abd_layers(tuple(PlyLayer(material=ply, angle_deg=a, thickness_m=each)
                                     for a in layup_deg), thickness_m=thickness_m)


def ply_boundaries_m(layers: tuple[PlyLayer, ...], *, thickness_m: float) -> FloatArray:
    """z of the ply interfaces from −t/2 to t/2 (equal plies: evenly spaced, exactly as
    ``np.linspace``; otherwise −t/2 plus the running sum of the ply thicknesses)."""
    n = len(layers)
    if all(p.thickness_m == layers[0].thickness_m for p in layers):
        return np.linspace(-thickness_m / 2.0, thickness_m / 2.0, n + 1)
    z = -thickness_m / 2.0 + np.concatenate(([0.0], np.cumsum([p.thickness_m for p in layers])))
    z[-1] = thickness_m / 2.0
    return np.asarray(z, dtype=np.float64)


def laminate_abd_layers(layers: tuple[PlyLayer, ...], *,
                        thickness_m: float) -> LaminateStiffness:
    """ABD matrices of plies (each its own material, angle and thickness), bottom face up."""
    z = ply_boundaries_m(layers, thickness_m=thickness_m)
    a = np.zeros((3, 3))
    b = np.zeros((3, 3))
    d = np.zeros((3, 3))
    for k, layer in enumerate(layers):
        qbar = rotated_stiffness_pa(layer.material, layer.angle_deg)
        a += qbar * (z[k + 1] - z[k])
        b += qbar * (z[k + 1] ** 2 - z[k] ** 2) / 2.0
        d += qbar * (z[k + 1] ** 3 - z[k] ** 3) / 3.0
    return LaminateStiffness(a_npm=a, b_n=b, d_nm=d, thickness_m=thickness_m)


@dataclass(frozen=True)
class SectionProperties:
    """Beam section properties of the arm derived from its laminate."""

    ei_inplane_nm2: float
    """Bending in the plane of motion (through the thickness): narrow-beam b / d11."""
    ei_outofplane_nm2: float
    """Bending in the vertical plane (through the width): membrane modulus × t b³ / 12."""
    gj_nm2: float
    """Saint-Venant torsional stiffness of the thin laminate strip."""
    mass_per_length_kgpm: float
    polar_inertia_per_length_kgm: float
    """Mass moment of inertia per length about the beam axis (torsion)."""
    rotary_inertia_inplane_per_length_kgm: float
    """ρ·I for in-plane bending (rotary inertia of the section, kept for completeness)."""


def section_properties(geometry: ArmGeometry) -> SectionProperties:
    """Section stiffnesses and inertias of an arm from its plies and lay-up.

    Narrow-beam assumption for in-plane bending (width 20 mm vs thickness 3 mm):
    the free edges carry no transverse moment, so EI = b / d11 with [d] = [D]⁻¹
    rather than b·D11 (which would be a plate in cylindrical bending).
    Torsion uses GJ = 4 b / d66 · (1 − 0.630 t/b), the thin-strip Saint-Venant
    value with the first-order edge correction for a rectangle.
    """
    layers = geometry.layers
    lam = laminate_abd_layers(layers, thickness_m=geometry.thickness_m)
    b_m = geometry.width_m
    t_m = geometry.thickness_m
    if np.max(np.abs(lam.b_n)) > 1e-9 * np.max(np.abs(lam.a_npm)) * t_m:
        # An unsymmetric lay-up couples bending and stretching; use the reduced
        # bending compliance from the full ABD inverse.
        abd = np.block([[lam.a_npm, lam.b_n], [lam.b_n, lam.d_nm]])
        compliance = np.linalg.inv(abd)
        a_inv = compliance[:3, :3]
        d_inv = compliance[3:, 3:]
    else:
        a_inv = np.linalg.inv(lam.a_npm)
        d_inv = np.linalg.inv(lam.d_nm)
    ei_in = b_m / d_inv[0, 0]
    membrane_modulus_pa = 1.0 / (t_m * a_inv[0, 0])
    ei_out = membrane_modulus_pa * t_m * b_m**3 / 12.0
    gj = 4.0 * b_m / d_inv[2, 2] * (1.0 - 0.630 * t_m / b_m)
    rho = mean_density_kgpm3(layers, thickness_m=t_m)
    return SectionProperties(
        ei_inplane_nm2=float(ei_in),
        ei_outofplane_nm2=float(ei_out),
        gj_nm2=float(gj),
        mass_per_length_kgpm=rho * b_m * t_m,
        polar_inertia_per_length_kgm=rho * b_m * t_m * (b_m**2 + t_m**2) / 12.0,
        rotary_inertia_inplane_per_length_kgm=rho * b_m * t_m**3 / 12.0,
    )


def mean_density_kgpm3(layers: tuple[PlyLayer, ...], *, thickness_m: float) -> float:
    """The section's density: the plies' one density, or their thickness-weighted mean."""
    densities = {p.material.density_kgpm3 for p in layers}
    if len(densities) == 1:
        return densities.pop()
    return sum(p.material.density_kgpm3 * p.thickness_m for p in layers) / thickness_m
