"""Modal analysis and reduction of the arm (SPEC §2).

The in-plane model is the link on the joint spring K_m with the gearbox
output held: its modes are what planar joint motion excites. Out-of-plane
bending and torsion come from the same section data with the root clamped
(the joint bearing is taken as rigid out of the plane of motion); planar
joint motion does not excite them, so they are reported, not simulated.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import NDArray
from threadpoolctl import ThreadpoolController

from mbc_plant.core.beam_fe import (
    BendingModel,
    assemble_bending,
    assemble_torsion,
    mesh_with_node_at,
)
from mbc_plant.core.laminate import section_properties
from mbc_plant.core.rig import ArmGeometry

FloatArray = NDArray[np.float64]

DEFAULT_N_ELEMENTS = 24
"""FE mesh of the link; mode 1 changes < 1e-7 relative beyond this (tests/mbc_plant)."""
DEFAULT_N_MODES = 3
"""In-plane modes kept in the plant (see docs/MODEL.md for the convergence study)."""


class ModalError(ValueError):
    """A modal model cannot be built with the requested settings."""


_BLAS_LIMIT_LOCK = threading.Lock()


@functools.cache
def _blas_controller() -> ThreadpoolController:
    return ThreadpoolController()


def _eigh_one_blas_thread(a: FloatArray, b: FloatArray, **kwargs: Any) -> Any:
    """scipy.linalg.eigh(a, b, **kwargs) with BLAS limited to one thread for the call.

    Why: these FE eigenproblems are tiny (~50 DOF), yet OpenBLAS hands parts of the solver
    (its dsygst and dsyev steps) to its threads at this size. On the 2-core machine, partly
    busy, a 49-DOF solve took 5.7 ms threaded against 0.5 ms on one thread, and a calibrated
    plant build makes ~23 of them (issue 6). One thread gives the same bits as the threaded
    solve did here, and the same on any core count. Scoped: the caller's limits come back on
    exit; the lock keeps concurrent calls from restoring each other's limits.
    """
    with _BLAS_LIMIT_LOCK, _blas_controller().limit(limits=1, user_api="blas"):
        return scipy.linalg.eigh(a, b, **kwargs)


def in_plane_fe(geometry: ArmGeometry, *, n_elements: int = DEFAULT_N_ELEMENTS,
                stiffness_scale: float = 1.0) -> BendingModel:
    """FE model of in-plane bending (through the thickness), bending stiffness × stiffness_scale."""
    if not (math.isfinite(stiffness_scale) and stiffness_scale > 0.0):
        raise ModalError(f"stiffness_scale = {stiffness_scale} must be finite and > 0")
    section = section_properties(geometry)
    nodes = mesh_with_node_at(length_m=geometry.length_m, node_at_m=geometry.sensor_position_m,
                              n_elements=n_elements)
    return assemble_bending(nodes_m=nodes, ei_nm2=section.ei_inplane_nm2 * stiffness_scale,
                            mass_per_length_kgpm=section.mass_per_length_kgpm,
                            sensor_at_m=geometry.sensor_position_m,
                            sensor_mass_kg=geometry.sensor_mass_kg,
                            sensor_rotary_inertia_kgm2=geometry.sensor_inertia_inplane_kgm2)


@dataclass(frozen=True)
class ArmModes:
    """Reduced in-plane modal model of the arm on its joint spring.

    Arm DOFs are q = r·φ + Φ·η, with φ the gearbox-output angle, r the unit
    rigid rotation and Φ the mass-normalised modes of the arm on K_m with the
    output held. Then, exactly for the kept modes,
        (J_drive + J_arm) φ̈ + Γᵀ η̈ = τ_output,
        Γ_i φ̈ + η̈_i + 2 ζ_i ω_i η̇_i + ω_i² η_i = 0,
    with Γ = Φᵀ M r. Rayleigh damping C = α M + β K acts on the elastic
    coordinates only: mass-proportional damping of the rigid rotation would be a
    drag torque on the whole arm that a real arm does not have.
    """

    frequencies_hz: FloatArray
    damping_ratios: FloatArray
    participation: FloatArray
    """Γ_i = φ_iᵀ M r (kg^½·m)."""
    joint_inertia_kgm2: float
    """Rigid arm with sensor about the joint axis, rᵀ M r."""
    sensor_position_m: float
    sensor_shape: FloatArray
    """Bending-direction displacement of the sensor per unit modal coordinate."""
    root_shape: FloatArray
    """Root rotation relative to the gearbox output per unit modal coordinate."""
    joint_stiffness_nm_per_rad: float
    stiffness_scale: float

    @property
    def n_modes(self) -> int:
        return int(self.frequencies_hz.size)

    @property
    def omega_rad_s(self) -> FloatArray:
        return 2.0 * np.pi * self.frequencies_hz

    def prescribed_motion_response(self, joint_accel_radps2: FloatArray, *, dt_s: float
                                   ) -> tuple[FloatArray, FloatArray]:
        """Sensor bending acceleration (total, elastic) for a prescribed joint acceleration.

        An ideal (infinitely stiff, massless) drive: φ̈ is held constant over each
        dt_s interval (zero-order hold) and each mode is integrated exactly.
        Returns values at the start of each interval, right-hand limits, with the
        elastic part starting from rest. A reference for the full drive model.
        """
        accel = np.asarray(joint_accel_radps2, dtype=float)
        n = accel.size
        elastic = np.zeros(n)
        for i in range(self.n_modes):
            w = float(self.omega_rad_s[i])
            z = float(self.damping_ratios[i])
            a = np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]])
            b = np.array([0.0, -float(self.participation[i])])
            ad, bd = zoh(a, b, dt_s)
            x = np.zeros(2)
            eta_dd = np.empty(n)
            for k in range(n):
                eta_dd[k] = a[1] @ x + b[1] * accel[k]
                x = ad @ x + bd * accel[k]
            elastic += self.sensor_shape[i] * eta_dd
        return self.sensor_position_m * accel + elastic, elastic


def zoh(a: FloatArray, b: FloatArray, dt_s: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of ẋ = A x + B u over dt_s (Van Loan)."""
    n = a.shape[0]
    b2 = b.reshape(n, -1)
    m = b2.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b2
    e = scipy.linalg.expm(block * dt_s)
    bd = e[:n, n:]
    return e[:n, :n], (bd.ravel() if b.ndim == 1 else bd)


def in_plane_modes(geometry: ArmGeometry, *, joint_stiffness_nm_per_rad: float,
                   n_modes: int = DEFAULT_N_MODES, n_elements: int = DEFAULT_N_ELEMENTS,
                   stiffness_scale: float = 1.0) -> ArmModes:
    """Reduce the in-plane FE model to its first n_modes modes on the joint spring."""
    fe = in_plane_fe(geometry, n_elements=n_elements, stiffness_scale=stiffness_scale)
    if not 1 <= n_modes <= fe.n_dof:
        raise ModalError(f"n_modes = {n_modes} must be in [1, {fe.n_dof}] for "
                         f"n_elements = {n_elements}")
    if not (math.isfinite(joint_stiffness_nm_per_rad) and joint_stiffness_nm_per_rad > 0.0):
        raise ModalError(f"joint_stiffness_nm_per_rad = {joint_stiffness_nm_per_rad} must be > 0")
    k = fe.with_root_spring(joint_stiffness_nm_per_rad)
    # The full solver: the subset driver loses ~1e-6 on mode 1 on fine meshes.
    eigval, shapes = _eigh_one_blas_thread(k, fe.mass, driver="gv")
    omega = np.sqrt(eigval[:n_modes])
    shapes = shapes[:, :n_modes]
    # Sign convention: positive sensor displacement in each mode.
    sensor_dof = fe.v_dof(fe.sensor_node)
    shapes = shapes * np.where(shapes[sensor_dof] < 0.0, -1.0, 1.0)
    r = fe.rigid_rotation()
    alpha = geometry.rayleigh_alpha_per_s
    beta = geometry.rayleigh_beta_s
    return ArmModes(
        frequencies_hz=omega / (2.0 * np.pi),
        damping_ratios=alpha / (2.0 * omega) + beta * omega / 2.0,
        participation=shapes.T @ fe.mass @ r,
        joint_inertia_kgm2=float(r @ fe.mass @ r),
        sensor_position_m=geometry.sensor_position_m,
        sensor_shape=shapes[sensor_dof].copy(),
        root_shape=shapes[0].copy(),
        joint_stiffness_nm_per_rad=joint_stiffness_nm_per_rad,
        stiffness_scale=stiffness_scale,
    )


def calibrate_stiffness_scale(geometry: ArmGeometry, *, target_f1_hz: float,
                              joint_stiffness_nm_per_rad: float,
                              n_elements: int = DEFAULT_N_ELEMENTS) -> float:
    """Bending-stiffness factor that puts in-plane mode 1 at target_f1_hz (model updating)."""
    if not (math.isfinite(target_f1_hz) and target_f1_hz > 0.0):
        raise ModalError(f"target_f1_hz = {target_f1_hz} must be finite and > 0")

    def f1_error(scale: float) -> float:
        modes = in_plane_modes(geometry, joint_stiffness_nm_per_rad=joint_stiffness_nm_per_rad,
                               n_modes=1, n_elements=n_elements, stiffness_scale=scale)
        return float(modes.frequencies_hz[0]) - target_f1_hz

    # f1 ∝ √scale while the joint spring is far stiffer than the link, so the first guess is
    # nearly exact and a narrow bracket keeps the number of eigen-solves small.
    guess = (target_f1_hz / (f1_error(1.0) + target_f1_hz)) ** 2
    low, high = 0.98 * guess, 1.02 * guess
    if f1_error(low) > 0.0 or f1_error(high) < 0.0:
        low, high = 1e-3, 1e3
        if f1_error(low) > 0.0 or f1_error(high) < 0.0:
            raise ModalError(f"target_f1_hz = {target_f1_hz} is not reachable by scaling the "
                             "arm's bending stiffness within ×[0.001, 1000] (the joint spring "
                             "limits it)")
    return float(scipy.optimize.brentq(f1_error, low, high, xtol=1e-14, rtol=1e-13))


@dataclass(frozen=True)
class NamedMode:
    """One structural mode of the arm with what it is and whether planar motion excites it."""

    frequency_hz: float
    kind: str
    """'in-plane bending', 'out-of-plane bending' or 'torsion'."""
    order: int
    """1 for the first mode of its kind."""
    excited_by_planar_motion: bool


def all_modes(geometry: ArmGeometry, *, joint_stiffness_nm_per_rad: float,
              n_per_kind: int = 3, n_elements: int = DEFAULT_N_ELEMENTS,
              stiffness_scale: float = 1.0) -> list[NamedMode]:
    """The arm's lowest modes of every kind, sorted by frequency, named.

    stiffness_scale multiplies every elastic modulus (a calibration of the laminate).
    """
    section = section_properties(geometry)
    nodes = mesh_with_node_at(length_m=geometry.length_m, node_at_m=geometry.sensor_position_m,
                              n_elements=n_elements)
    named: list[NamedMode] = []
    inplane = in_plane_modes(geometry, joint_stiffness_nm_per_rad=joint_stiffness_nm_per_rad,
                             n_modes=n_per_kind, n_elements=n_elements,
                             stiffness_scale=stiffness_scale)
    named += [NamedMode(float(f), "in-plane bending", i + 1, True)
              for i, f in enumerate(inplane.frequencies_hz)]
    out = assemble_bending(nodes_m=nodes, ei_nm2=section.ei_outofplane_nm2 * stiffness_scale,
                           mass_per_length_kgpm=section.mass_per_length_kgpm,
                           sensor_at_m=geometry.sensor_position_m,
                           sensor_mass_kg=geometry.sensor_mass_kg,
                           sensor_rotary_inertia_kgm2=geometry.sensor_inertia_outofplane_kgm2)
    # Clamped root out of plane: drop the root rotation DOF too.
    k_out, m_out = out.stiffness[1:, 1:], out.mass[1:, 1:]
    w2 = _eigh_one_blas_thread(k_out, m_out, eigvals_only=True, driver="gv")[:n_per_kind]
    named += [NamedMode(float(np.sqrt(v) / (2 * np.pi)), "out-of-plane bending", i + 1, False)
              for i, v in enumerate(w2)]
    k_t, m_t = assemble_torsion(nodes_m=nodes, gj_nm2=section.gj_nm2 * stiffness_scale,
                                polar_inertia_per_length_kgm=section.polar_inertia_per_length_kgm,
                                sensor_at_m=geometry.sensor_position_m,
                                sensor_polar_inertia_kgm2=geometry.sensor_inertia_polar_kgm2)
    w2t = _eigh_one_blas_thread(k_t, m_t, eigvals_only=True, driver="gv")[:n_per_kind]
    named += [NamedMode(float(np.sqrt(v) / (2 * np.pi)), "torsion", i + 1, False)
              for i, v in enumerate(w2t)]
    return sorted(named, key=lambda m: m.frequency_hz)
