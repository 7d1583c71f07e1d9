"""Modal model: the paper's Table 2, calibration, damping and modal completeness."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
import scipy.linalg
from threadpoolctl import threadpool_info, threadpool_limits

from mbc_plant.core.modal import (
    DEFAULT_N_ELEMENTS,
    all_modes,
    calibrate_stiffness_scale,
    in_plane_fe,
    in_plane_modes,
)
from mbc_plant.core.table2 import compare_with_table2, in_plane_f1_hz
from tests.paper import ARMS

K_M = 16000.0


def _row(arm_key: str, kind: str, order: int):  # type: ignore[no-untyped-def]
    rows = compare_with_table2(ARMS[arm_key].model).rows
    return next(r for r in rows if r.kind == kind and r.order == order)


def test_l500_mode1_uncalibrated_is_within_5_percent_of_table2() -> None:
    row = _row("L500", "in-plane bending", 1)
    assert row.paper_mode == 1
    assert abs(row.first_principles_hz / 4.187 - 1.0) < 0.05
    assert abs(row.first_principles_hz / 4.173 - 1.0) < 0.05


@pytest.mark.xfail(strict=True, reason=(
    "Known deviation, reported in docs/MODEL.md: the first-principles L = 363 mm arm has "
    "mode 1 at 7.205 Hz, +5.2 % over the experiment (6.850 Hz) and +5.4 % over the "
    "paper's ANSYS model (6.839 Hz), while the L = 500 mm arm from the same data is within "
    "0.5 %. Strict: this test fails loudly if a model change brings it inside 5 %."))
def test_l363_mode1_uncalibrated_is_within_5_percent_of_table2() -> None:
    row = _row("L363", "in-plane bending", 1)
    assert abs(row.first_principles_hz / 6.850 - 1.0) < 0.05


def test_l363_mode1_uncalibrated_value_is_the_documented_one() -> None:
    row = _row("L363", "in-plane bending", 1)
    assert row.first_principles_hz == pytest.approx(7.205, abs=5e-4)


@pytest.mark.parametrize("arm_key", sorted(ARMS))
def test_paper_modes_are_in_plane_1_out_of_plane_1_in_plane_2(arm_key: str) -> None:
    rows = compare_with_table2(ARMS[arm_key].model).rows
    matched = {r.paper_mode: (r.kind, r.order) for r in rows if r.paper_mode is not None}
    assert matched == {1: ("in-plane bending", 1), 2: ("out-of-plane bending", 1),
                       3: ("in-plane bending", 2)}
    assert all(r.excited_by_planar_motion == (r.kind == "in-plane bending") for r in rows)


@pytest.mark.parametrize("arm_key", sorted(ARMS))
def test_calibration_puts_mode1_on_the_experiment(arm_key: str) -> None:
    arm = ARMS[arm_key]
    scale = calibrate_stiffness_scale(arm.geometry, target_f1_hz=arm.plant_f1_hz,
                                      joint_stiffness_nm_per_rad=K_M)
    modes = in_plane_modes(arm.geometry, joint_stiffness_nm_per_rad=K_M, stiffness_scale=scale)
    assert modes.frequencies_hz[0] == pytest.approx(arm.plant_f1_hz, rel=1e-9)


def test_participation_factors_are_complete_in_the_mass_metric() -> None:
    geometry = ARMS["L363"].geometry
    fe = in_plane_fe(geometry, n_elements=10)
    modes = in_plane_modes(geometry, joint_stiffness_nm_per_rad=K_M, n_modes=fe.n_dof,
                           n_elements=10)
    # r lies in the span of all modes: Σ Γ_i² = rᵀ M r.
    assert np.sum(modes.participation**2) == pytest.approx(modes.joint_inertia_kgm2, rel=1e-9)
    # Mode 1 carries most of it for this tip-loaded arm.
    assert modes.participation[0] ** 2 > 0.95 * modes.joint_inertia_kgm2


def test_free_vibration_energy_decays_at_the_rayleigh_modal_damping() -> None:
    """Propagate the full FE model (not the modal one) with C = αM + βK exactly by the
    matrix exponential of its first-order form, and compare the energy ratio over whole
    damped periods with exp(−2 ζ₁ ω₁ t), ζ₁ = α/(2ω₁) + βω₁/2."""
    geometry = dataclasses.replace(ARMS["L500"].geometry, rayleigh_alpha_per_s=0.5,
                                   rayleigh_beta_s=0.0004)
    fe = in_plane_fe(geometry, n_elements=8)
    k = fe.with_root_spring(K_M)
    m = fe.mass
    c = geometry.rayleigh_alpha_per_s * m + geometry.rayleigh_beta_s * k
    w2, shapes = scipy.linalg.eigh(k, m)
    w1 = float(np.sqrt(w2[0]))
    zeta1 = 0.5 / (2 * w1) + 0.0004 * w1 / 2
    n = k.shape[0]
    m_inv = np.linalg.inv(m)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-m_inv @ k, -m_inv @ c]])
    period = 2 * np.pi / (w1 * np.sqrt(1 - zeta1**2))
    y0 = np.concatenate([shapes[:, 0] * 1e-3, np.zeros(n)])

    def energy(y: np.ndarray) -> float:
        return float(0.5 * y[:n] @ k @ y[:n] + 0.5 * y[n:] @ m @ y[n:])

    e0 = energy(y0)
    for periods in (3, 6):
        y = scipy.linalg.expm(a * periods * period) @ y0
        expected = np.exp(-2 * zeta1 * w1 * periods * period)
        assert energy(y) / e0 == pytest.approx(expected, rel=1e-7)
    modes = in_plane_modes(geometry, joint_stiffness_nm_per_rad=K_M, n_elements=8)
    assert modes.damping_ratios[0] == pytest.approx(zeta1, rel=1e-9)


def _blas_threads() -> list[int]:
    return [info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas"]


def test_eigen_solves_run_on_one_blas_thread_and_leave_the_callers_limit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Tiny eigenproblems are far slower threaded (issue 6); the limit is scoped to them."""
    during: list[list[int]] = []
    real = scipy.linalg.eigh

    def spy(*args: Any, **kwargs: Any) -> Any:
        during.append(_blas_threads())
        return real(*args, **kwargs)

    monkeypatch.setattr(scipy.linalg, "eigh", spy)
    with threadpool_limits(limits=2, user_api="blas"):
        assert _blas_threads() and set(_blas_threads()) == {2}
        modes = all_modes(ARMS["L363"].geometry, joint_stiffness_nm_per_rad=K_M)
        assert set(_blas_threads()) == {2}
    assert len(modes) == 9 and len(during) == 3
    assert all(set(threads) == {1} for threads in during)


def test_in_plane_f1_is_cached_per_arm_and_stiffness() -> None:
    """The cache (summaries state each arm's f1 at every checkpoint) gives what the
    eigen-solve gives for that arm and stiffness, never another's."""
    for arm in (paper.model for paper in ARMS.values()):
        for k_m in (K_M, 2 * K_M):
            fresh = in_plane_f1_hz.__wrapped__(arm, k_m=k_m, n_elements=DEFAULT_N_ELEMENTS)
            assert in_plane_f1_hz(arm, k_m=k_m, n_elements=DEFAULT_N_ELEMENTS) == fresh
            assert in_plane_f1_hz(arm, k_m=k_m, n_elements=DEFAULT_N_ELEMENTS) == fresh
    stiff, soft = (in_plane_f1_hz(ARMS["L363"].model, k_m=k, n_elements=DEFAULT_N_ELEMENTS)
                   for k in (2 * K_M, K_M))
    assert stiff > soft
