"""Optimised B-spline profiles (mbc_profiles.core.optimised) and the linear residual model
they are optimised with (mbc_profiles.core.linear_response): the profile's area, rest and
peaks; the linear model against the full batch chain, exactly with fine quantisers and within
the derived tolerance on the rig's; the optimiser's constraints and its minimax."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy import integrate

from mbc_daq.core.glink import GLinkConfig
from mbc_plant.arm_files import paper_arm
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.rig import AnalogOutput, Rig
from mbc_profiles.core.bspline import (
    BSplineProfile,
    OptimisedProfileError,
    basis_areas,
    clamped_knots,
    free_slice,
    full_coefficients,
    weights_profile,
)
from mbc_profiles.core.command import command_batch, command_volts, max_joint_speed_radps
from mbc_profiles.core.doe import Trial
from mbc_profiles.core.evaluate import (
    ArmTask,
    arm_task,
    plant_for,
    plant_reference_rms,
)
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.linear_response import (
    linear_residual,
    prediction_tolerance_mps2,
)
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.optimised import PlantBand, basis_volts, design_optimised
from mbc_profiles.core.smooth_profiles import CycloidalProfile
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.paper_design import paper_task

THETA_M = math.radians(60.0)
SHORT = SweepSettings(t_r_s=1.0)
"""One second of residual keeps each plant run short; the chain is the same."""
FINE = dataclasses.replace(
    SHORT, rig=Rig(output=AnalogOutput(bits=32)),
    glink=GLinkConfig(bits=24, noise_rms_mg=0.0))
"""Quantisers 2^20 and 2^12 times finer than the rig's and no noise: the full chain is then
the linear model up to a DAC error ≤ 2.3e-9 V and an ADC error ≤ 5.8e-6 m/s² per sample."""


def _profile(inner: list[float], t_m: float) -> BSplineProfile:
    knots = clamped_knots(t_m, len(inner))
    areas = basis_areas(knots)[free_slice(knots)]
    w = np.asarray(inner) * THETA_M / float(np.dot(areas, inner))
    return BSplineProfile(theta_m_rad=THETA_M, knots=tuple(knots),
                          coefficients=tuple(full_coefficients(knots, w)))


@given(st.lists(st.floats(0.05, 1.0), min_size=1, max_size=12), st.floats(0.3, 2.0))
@settings(max_examples=40)
def test_area_rest_and_peaks(inner: list[float], t_m: float) -> None:
    p = _profile(inner, t_m)
    pieces = np.unique(np.asarray(p.knots))
    area = math.fsum(integrate.fixed_quad(p.omega_radps, a, b, n=4)[0]
                     for a, b in itertools.pairwise(pieces))
    assert area == pytest.approx(THETA_M, rel=1e-12)  # Gauss 4-point: exact for cubics
    eps = 1e-9 * t_m
    for t in (0.0, eps, t_m - eps):
        assert abs(float(p.omega_radps(t))) < 1e-6 and abs(float(p.alpha_radps2(t))) < 1e-3
    assert float(p.theta_rad(t_m)) == THETA_M
    assert float(p.theta_rad(t_m - eps)) == pytest.approx(THETA_M, abs=1e-9)
    grid = np.linspace(0.0, t_m, 20001)
    peak_grid = float(np.max(p.omega_radps(grid)))
    assert peak_grid <= p.omega_max_radps * (1.0 + 1e-12)
    assert p.omega_max_radps <= peak_grid * (1.0 + 1e-5)
    alpha_grid = float(np.max(np.abs(p.alpha_radps2(grid))))
    assert alpha_grid <= p.peak_abs_alpha_radps2 * (1.0 + 1e-12)
    assert p.peak_abs_alpha_radps2 <= alpha_grid * (1.0 + 1e-3)


L363 = paper_arm("L363")


def _task(t_m: float = 1.0) -> ArmTask:
    return arm_task(L363, paper_task("L363"), settings=SHORT).with_t_m(t_m)


def _rms(profile: MotionProfile, *, plant: PlantModel, settings: SweepSettings) -> float | None:
    """The full batch chain's residual RMS of any profile (a trial of it, run_trial)."""
    trial = Trial(trial_id="L363-OPT-test", arm_key="L363", family="OPT", params={},
                  task=MoveTask(theta_m_rad=profile.theta_m_rad, t_m_s=profile.t_m_s,
                                design_f1_hz=None), profile=profile)
    residual = run_trial(trial, plant=plant, settings=settings).residual
    return None if residual is None else residual.rms_mps2


@pytest.mark.parametrize("which", ["bspline", "cycloidal"])
def test_linear_model_is_the_chain_without_its_quantisers(which: str) -> None:
    """With fine quantisers and no noise the full chain's RMS equals the linear model's: the
    plant, the G-Link's anti-aliasing and interpolation and the filter are linear."""
    task = _task()
    plant = plant_for(L363, settings=FINE, f1_hz=task.plant_f1_hz)
    profile = (_profile([0.3, 1.0, 0.6, 0.9, 0.2], 1.0) if which == "bspline"
               else CycloidalProfile(theta_m_rad=THETA_M, t_m_s=1.0))
    full = _rms(profile, plant=plant, settings=FINE)
    volts = command_volts(command_batch(profile, rig=FINE.rig, t_r_s=FINE.t_r_s).omega_radps,
                          rig=FINE.rig)
    model = linear_residual(volts[:, None], t_m_s=1.0, plant=plant, settings=FINE)
    assert full is not None and full > 0.05
    assert model.rms_mps2(np.array([1.0])) == pytest.approx(full, rel=1e-6, abs=1e-5)


def test_optimiser_prediction_equals_the_full_chain_within_its_tolerance() -> None:
    """On the design plant with the rig's quantisers and noise, |RMS_full − RMS_linear| ≤ the
    DAC error's window RMS + 2 × the filtered sensor error (linear_response's bound)."""
    task = _task()
    result = design_optimised(task, settings=SHORT, n_interior=8)
    assert result.success, result.message
    plant = plant_for(L363, settings=SHORT, f1_hz=task.design_f1_hz)
    reference = plant_reference_rms(task, settings=SHORT, f1_hz=task.design_f1_hz)
    predicted = result.predicted_ratio[0] * reference
    full = _rms(result.profile, plant=plant, settings=SHORT)
    assert full is not None
    command = command_batch(result.profile, rig=SHORT.rig, t_r_s=SHORT.t_r_s)
    dac_error = command.volts_v - command_volts(command.omega_radps, rig=SHORT.rig)
    dac_rms = linear_residual(dac_error[:, None], t_m_s=1.0, plant=plant,
                              settings=SHORT).rms_mps2(np.array([1.0]))
    tolerance = prediction_tolerance_mps2(dac_error_window_rms_mps2=dac_rms, settings=SHORT)
    assert tolerance < 0.02  # the bound is at the sensor floor's scale, not the result's
    assert abs(full - predicted) <= tolerance
    # And with fine quantisers and no noise, the same weights' prediction is exact.
    fine_plant = plant_for(L363, settings=FINE, f1_hz=task.design_f1_hz)
    knots = np.asarray(result.profile.knots)
    n_ticks = command.tick.size
    model = linear_residual(basis_volts(knots, n_ticks=n_ticks, rig=FINE.rig), t_m_s=1.0,
                            plant=fine_plant, settings=FINE)
    weights = np.asarray(result.profile.coefficients)[free_slice(knots)]
    exact = _rms(result.profile, plant=fine_plant, settings=FINE)
    assert exact == pytest.approx(model.rms_mps2(weights), rel=1e-5, abs=1e-5)


def test_optimiser_respects_area_rest_and_the_speed_cap() -> None:
    task = _task()
    cap = 1.6  # rad/s: below the unconstrained optimum's peak
    result = design_optimised(task, settings=SHORT, n_interior=8, omega_cap_radps=cap)
    p = result.profile
    assert result.success and p.feasible
    grid = np.linspace(0.0, 1.0, 4001)
    assert float(np.min(p.omega_radps(grid))) >= -1e-9
    assert p.omega_max_radps <= cap * (1.0 + 1e-6)
    assert float(np.sum(basis_areas(np.asarray(p.knots)) * np.asarray(p.coefficients))) == \
        pytest.approx(THETA_M, rel=1e-9)


def test_minimax_lowers_the_worst_case_of_the_band() -> None:
    """Over design f1 ± 10 %, the minimax design's worst predicted ratio is below the
    nominal design's worst on the same plants (the nominal one is tuned to one f1 only)."""
    task = _task()
    band = PlantBand.symmetric(0.10, n_points=3)
    robust = design_optimised(task, settings=SHORT, n_interior=8, band=band)
    nominal = design_optimised(task, settings=SHORT, n_interior=8)
    knots = np.asarray(nominal.profile.knots)
    volts = basis_volts(knots, n_ticks=2001, rig=SHORT.rig)
    weights = np.asarray(nominal.profile.coefficients)[free_slice(knots)]
    worst_nominal = 0.0
    for offset in band.f1_offsets:
        f1 = task.design_f1_hz * (1.0 + offset)
        model = linear_residual(volts, t_m_s=1.0, settings=SHORT,
                                plant=plant_for(L363, settings=SHORT, f1_hz=f1))
        ratio = model.rms_mps2(weights) / plant_reference_rms(task, settings=SHORT, f1_hz=f1)
        worst_nominal = max(worst_nominal, ratio)
    assert robust.success
    assert max(robust.predicted_ratio) < 0.5 * worst_nominal


def test_an_impossible_problem_is_a_reason_not_a_crash() -> None:
    """A cap below the mean speed θ_m / t_m leaves no profile of area θ_m."""
    result = design_optimised(_task(), settings=SHORT, n_interior=6, omega_cap_radps=0.5)
    assert not result.success and not result.usable
    assert result.constraint_violation > 1e-3  # the area cannot be met under that cap
    assert not result.profile.feasible
    assert "did not converge" in result.profile.feasibility.reason


def test_bad_arguments_name_the_argument() -> None:
    with pytest.raises(OptimisedProfileError, match="n_interior"):
        clamped_knots(1.0, 0)
    with pytest.raises(OptimisedProfileError, match="cannot be designed for a band that wide"):
        PlantBand(f1_offsets=(-0.6, 0.0))


def test_rig_speed_limit_is_the_command_range() -> None:
    """The rig's joint-speed limit is the +9.995 V command (below the servo's 10 V)."""
    rig = Rig()
    assert float(command_volts(max_joint_speed_radps(rig=rig), rig=rig)) == \
        pytest.approx(rig.output.v_max_v, rel=1e-12)


@given(st.lists(st.floats(-0.5, 2.0), min_size=2, max_size=20), st.floats(0.05, 3.0),
       st.floats(0.2, 2.0))
@settings(max_examples=40)
@example(weights=[0.0, 2.225073858507e-311], theta=1.0, t_m=1.0)  # subnormal: once NaN
def test_weights_rebuild_the_design_scaled_to_its_area(weights: list[float], theta: float,
                                                      t_m: float) -> None:
    """The OPT families' parameters: any weights give area θ_m exactly (or, with no positive
    area, an infeasible profile saying so); scaling the weights changes nothing."""
    p = weights_profile(theta_m_rad=theta, t_m_s=t_m, weights=weights)
    knots = np.asarray(p.knots)
    raw_area = float(basis_areas(knots)[free_slice(knots)] @ np.asarray(weights))
    if raw_area <= 0.0:
        assert not p.feasible and "area" in p.feasibility.reason
        return
    assert p.feasible
    assert float(basis_areas(knots) @ np.asarray(p.coefficients)) == pytest.approx(theta,
                                                                                    rel=1e-12)
    q = weights_profile(theta_m_rad=theta, t_m_s=t_m, weights=[3.0 * w for w in weights])
    assert np.allclose(q.coefficients, p.coefficients, rtol=1e-12, atol=1e-15)


def test_the_design_is_its_weights() -> None:
    """The optimiser's profile is weights_profile of its weights, bit for bit (what a node
    rebuilds from the descriptor's parameters)."""
    result = design_optimised(_task(), settings=SHORT, n_interior=6)
    again = weights_profile(theta_m_rad=THETA_M, t_m_s=1.0, weights=result.weights)
    assert again == result.profile
