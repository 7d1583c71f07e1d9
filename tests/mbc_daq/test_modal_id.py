"""Modal identification from residual windows (mbc_daq.core.modal_id and its estimators).

Synthetic windows (mbc_daq.core.modal_synthetic): y = A e^{−ζω_n t} sin(ω_d t + φ) +
noise, A = 2 m/s², 3 s, noise white through the 30 Hz post-processing filter at the filtered
G-Link's RMS or 10 × that. The twin: residual windows of L363
trials run by the batch engine on plants calibrated to 6.85 Hz, 6.85 × 0.9, 6.85 × 1.07 Hz
and with doubled Rayleigh damping; the truth is the plant's coupled mode-1 pole (the
eigenvalue of its one-tick map, drive and speed loop included).
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mbc_daq.core.modal_id import (
    ESTIMATORS,
    WindowIdentification,
    combine_modes,
    identify_window,
    weighted_mean,
)
from mbc_daq.core.modal_synthetic import (
    NOISE_MPS2,
    filtered_noise,
    synthetic_decay,
    unit_noise_rms,
)
from mbc_daq.core.modal_window import ModalIdError
from mbc_daq.report.histories import TrialHistory
from mbc_plant.arm_files import paper_arm
from mbc_plant.core.plant import PlantModel, coupled_mode_1
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.paper_design import arm_trials
from tests.paper import arm_case

TOLERANCE = {1: (0.005, 0.15), 10: (0.02, 0.40)}
"""Noise scale → (relative f tolerance, relative ζ tolerance)."""


def _inside(value: float, ci: tuple[float, float]) -> bool:
    return bool(ci[0] <= value <= ci[1])


@settings(max_examples=10, deadline=None, derandomize=True)
@given(f_hz=st.floats(2.0, 20.0), zeta=st.floats(0.005, 0.1),
       sample_rate_hz=st.sampled_from([617.0, 1000.0]), noise_scale=st.sampled_from([1, 10]),
       seed=st.integers(0, 2**16))
def test_both_estimators_recover_a_damped_sinusoid(f_hz: float, zeta: float,
                                                   sample_rate_hz: float, noise_scale: int,
                                                   seed: int) -> None:
    """At 10 × noise only decays with f·ζ ≤ 1 Hz (σ ≤ 2π/s): a faster one is gone within
    ≈ 0.3 s of the trimmed window and sits near the floor (measured at f = 20 Hz, ζ = 0.1:
    3–6 of 20 draws excluded, the PSD estimator's f off by up to 3 %; benchmarks.modal_id)."""
    assume(noise_scale == 1 or f_hz * zeta <= 1.0)
    t, y = synthetic_decay(f_hz=f_hz, zeta=zeta, sample_rate_hz=sample_rate_hz,
                  noise_scale=noise_scale, seed=seed)
    result = identify_window(t_s=t, y=y)
    assert not result.excluded and not result.failures
    assert len(result.peaks) == 1
    f_tol, z_tol = TOLERANCE[noise_scale]
    for estimator in ESTIMATORS:
        est = result.estimate(estimator=estimator, mode=1)
        assert est is not None
        assert est.f_hz == pytest.approx(f_hz, rel=f_tol), estimator
        assert est.zeta == pytest.approx(zeta, rel=z_tol), estimator
        assert est.f_ci_hz[0] < est.f_hz < est.f_ci_hz[1]
        assert est.zeta_ci[0] < est.zeta < est.zeta_ci[1]
        assert est.f_damped_hz == pytest.approx(est.f_hz * math.sqrt(1 - est.zeta**2),
                                                rel=1e-12)
        assert est.snr_db > 15.0


@pytest.mark.parametrize("noise_scale", [1, 10])
def test_the_95_percent_intervals_cover_the_truth_in_most_noise_draws(noise_scale: int) -> None:
    """50 noise draws of one decay (6.85 Hz, ζ = 0.02, 617 Hz): each estimator's interval
    holds the true f and ζ in ≥ 85 % of them (95 % nominal; a binomial 50-draw count falls
    below 43 with probability ≈ 1e-3 when the intervals are right)."""
    hits = {name: [0, 0] for name in ESTIMATORS}
    for seed in range(50):
        t, y = synthetic_decay(f_hz=6.85, zeta=0.02, sample_rate_hz=617.0, noise_scale=noise_scale,
                      seed=seed)
        result = identify_window(t_s=t, y=y)
        for name in ESTIMATORS:
            est = result.estimate(estimator=name, mode=1)
            assert est is not None
            hits[name][0] += _inside(6.85, est.f_ci_hz)
            hits[name][1] += _inside(0.02, est.zeta_ci)
    for name, (f_hits, z_hits) in hits.items():
        assert f_hits >= 43 and z_hits >= 43, (name, f_hits, z_hits)


def test_a_second_visible_mode_is_identified_too() -> None:
    fs = 617.0
    t, y = synthetic_decay(f_hz=5.0, zeta=0.02, sample_rate_hz=fs, noise_scale=1, seed=3)
    tau = t - t[0]
    wn = 2.0 * math.pi * 17.0
    y = y + 0.3 * np.exp(-0.01 * wn * tau) * np.sin(wn * math.sqrt(1 - 1e-4) * tau)
    result = identify_window(t_s=t, y=y)
    assert [round(p.f_hz) for p in result.peaks] == [5, 17]
    for name in ESTIMATORS:
        first = result.estimate(estimator=name, mode=1)
        second = result.estimate(estimator=name, mode=2)
        assert first is not None and second is not None
        assert first.f_hz == pytest.approx(5.0, rel=0.005)
        assert first.zeta == pytest.approx(0.02, rel=0.15)
        assert second.f_hz == pytest.approx(17.0, rel=0.005)
        assert second.zeta == pytest.approx(0.01, rel=0.15)
    one = identify_window(t_s=t, y=y, max_modes=1)
    assert [round(p.f_hz) for p in one.peaks] == [5]


# --- bad input -------------------------------------------------------------------------------


def test_pure_noise_is_excluded_with_its_snr() -> None:
    rng = np.random.default_rng(7)
    t = np.arange(1851) / 617.0
    result = identify_window(t_s=t, y=filtered_noise(rng, t.size, sample_rate_hz=617.0,
                                                      rms_mps2=NOISE_MPS2))
    assert result.estimates == ()
    assert result.excluded.startswith("no mode above the noise floor (SNR ")
    assert result.excluded.endswith(" dB < 15 dB)")
    snr = float(result.excluded.split("SNR ")[1].split(" dB")[0])
    assert snr < 15.0
    white_variance = (NOISE_MPS2 / unit_noise_rms(617.0)) ** 2  # the pass band's density
    assert result.noise_floor_psd == pytest.approx(2.0 * white_variance / 617.0, rel=0.3)


def test_a_weak_mode_is_excluded_and_a_stronger_one_of_the_same_shape_is_not() -> None:
    t, noise = synthetic_decay(f_hz=6.85, zeta=0.02, sample_rate_hz=617.0, noise_scale=1, seed=5,
                      amplitude=0.0)
    _, y = synthetic_decay(f_hz=6.85, zeta=0.02, sample_rate_hz=617.0, noise_scale=0, seed=5,
                  amplitude=1.0)
    assert identify_window(t_s=t, y=noise + 1e-4 * y).excluded
    assert not identify_window(t_s=t, y=noise + 0.05 * y).excluded


@pytest.mark.parametrize(("t", "y", "message"), [
    (np.arange(40) / 617.0, np.zeros(40), "too short"),
    (np.arange(300) / 617.0, np.zeros(300), "too short: 238 samples"),
    (np.arange(10) / 617.0, np.zeros(9), "equal length"),
    (np.r_[np.arange(900), np.arange(901, 1900)] / 617.0, np.zeros(1899),
     "not uniformly sampled: interval 899 → 900"),
    (np.arange(1851) / 617.0, np.r_[np.zeros(100), np.nan, np.zeros(1750)],
     "y has 1 non-finite value(s), the first at index 100"),
    (np.r_[np.arange(1850) / 617.0, np.inf], np.zeros(1851), "t_s has 1 non-finite"),
])
def test_unusable_windows_are_refused_with_what_is_wrong(t: np.ndarray, y: np.ndarray,
                                                         message: str) -> None:
    with pytest.raises(ModalIdError, match=re.escape(message)):
        identify_window(t_s=t, y=y)


def test_settings_out_of_range_are_refused_by_name() -> None:
    t, y = synthetic_decay(f_hz=6.85, zeta=0.02, sample_rate_hz=617.0, noise_scale=1, seed=1)
    with pytest.raises(ModalIdError, match=re.escape("confidence = 1.5")):
        identify_window(t_s=t, y=y, confidence=1.5)
    with pytest.raises(ModalIdError, match="trim_start_s = -1"):
        identify_window(t_s=t, y=y, trim_start_s=-1.0)
    with pytest.raises(ModalIdError, match="max_modes = 0"):
        identify_window(t_s=t, y=y, max_modes=0)


# --- combining trials ------------------------------------------------------------------------


def test_consistent_values_combine_to_the_weighted_mean_without_inflation() -> None:
    combined = weighted_mean([1.0, 1.2], [0.1, 0.2])
    w = np.array([100.0, 25.0])
    assert combined.value == pytest.approx((w @ [1.0, 1.2]) / w.sum(), rel=1e-12)
    assert combined.std == pytest.approx(1.0 / math.sqrt(125.0), rel=1e-12)
    assert combined.chi2 == pytest.approx(0.8, rel=1e-12)
    assert not combined.inflated
    assert combined.ci[1] - combined.value == pytest.approx(1.959964 * combined.std, rel=1e-5)


def test_disagreeing_values_inflate_the_interval_by_the_birge_ratio() -> None:
    combined = weighted_mean([1.0, 2.0, 3.0], [0.1, 0.1, 0.1])
    assert combined.birge_ratio == pytest.approx(math.sqrt(200.0 / 2.0), rel=1e-12)
    assert combined.inflated
    assert combined.std == pytest.approx(0.1 / math.sqrt(3.0) * 10.0, rel=1e-12)
    assert combined.p_value < 1e-20
    assert combined.ci[0] < 1.0 and combined.ci[1] > 3.0  # t quantile, 2 dof: 4.30


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(1e-3, 1e3)), min_size=1,
                max_size=12))
def test_the_combined_value_lies_within_the_values_and_ignores_their_order(
        rows: list[tuple[float, float]]) -> None:
    values, stds = zip(*rows, strict=True)
    combined = weighted_mean(values, stds)
    assert min(values) - 1e-9 <= combined.value <= max(values) + 1e-9
    assert combined.std <= min(stds) * max(1.0, combined.birge_ratio) * (1 + 1e-9)
    again = weighted_mean(values[::-1], stds[::-1])
    assert again.value == pytest.approx(combined.value, rel=1e-9, abs=1e-9)


def test_weighted_mean_refuses_unusable_input() -> None:
    with pytest.raises(ModalIdError, match="non-empty"):
        weighted_mean([], [])
    with pytest.raises(ModalIdError, match="stds finite and > 0"):
        weighted_mean([1.0], [0.0])


def test_combine_lists_every_left_out_window_with_its_reason() -> None:
    t, y = synthetic_decay(f_hz=6.85, zeta=0.02, sample_rate_hz=617.0, noise_scale=1, seed=2)
    noise = y - synthetic_decay(f_hz=6.85, zeta=0.02, sample_rate_hz=617.0, noise_scale=0,
                       seed=2)[1]
    windows: dict[str, WindowIdentification] = {
        "a": identify_window(t_s=t, y=y), "quiet": identify_window(t_s=t, y=noise),
        "b": identify_window(t_s=t, y=synthetic_decay(f_hz=6.85, zeta=0.02, sample_rate_hz=617.0,
                                            noise_scale=1, seed=9)[1])}
    combined = combine_modes(windows, estimator="time-fit")
    assert combined.trial_ids == ("a", "b")
    assert [tid for tid, _ in combined.left_out] == ["quiet"]
    assert combined.left_out[0][1].startswith("excluded: no mode above the noise floor")
    with pytest.raises(ModalIdError, match="no window has a psd estimate of mode 2"):
        combine_modes(windows, estimator="psd", mode=2)
    with pytest.raises(ModalIdError, match="known: psd, time-fit"):
        combine_modes(windows, estimator="esprit")


# --- the twin --------------------------------------------------------------------------------

TWIN_TRIALS = ("L363-M2-rn3", "L363-M1-rz2-z0.4-rc0", "L363-M3-rz2-z0.3", "L363-M1-rz1-z0.1-rc0")
"""Residual peaks from ≈ 0.5 to ≈ 20 m/s² (SNR 44–80 dB)."""


def _twin_plants() -> dict[str, tuple[SweepSettings, PlantModel]]:
    base = SweepSettings()
    f1 = arm_case("L363").plant_f1_hz
    plants = {}
    for name, factor in (("6.85 Hz", 1.0), ("-10 %", 0.9), ("+7 %", 1.07)):
        settings_ = dataclasses.replace(base, plant_f1_hz=(("L363", f1 * factor),))
        plants[name] = (settings_, settings_.build_plant(paper_arm("L363")))
    geometry = arm_case("L363").geometry
    damped = dataclasses.replace(geometry, rayleigh_alpha_per_s=2 * geometry.rayleigh_alpha_per_s,
                                 rayleigh_beta_s=2 * geometry.rayleigh_beta_s)
    plants["2 × damping"] = (base, PlantModel.build(
        damped, rig=base.rig, calibrate_f1_hz=base.plant_target_hz(paper_arm("L363")),
        n_modes=base.n_modes, n_elements=base.n_elements))
    return plants


def _residual_window(trial_id: str, *, settings_: SweepSettings, plant: PlantModel
                     ) -> tuple[np.ndarray, np.ndarray]:
    trial = next(tr for tr in arm_trials("L363") if tr.trial_id == trial_id)
    run = run_trial(trial, plant=plant, settings=settings_)
    assert run.samples is not None
    history = TrialHistory(trial_id=trial_id, t_m_s=trial.profile.t_m_s, t_r_s=settings_.t_r_s,
                           accel_t_s=run.samples.t_true_s,
                           accel_mps2=run.samples.accel_mps2[:, 0],
                           sample_rate_hz=settings_.glink.sample_rate_hz)
    return history.residual_window()


def test_the_twin_is_identified_at_its_plants_coupled_mode() -> None:
    """Every estimate within 0.5 % (f) and 15 % (ζ) of the plant's coupled pole (measured:
    ≤ 0.05 % and ≤ 1.5 %); every two-estimator combination over the trials holds the truth;
    the single-window intervals hold it in ≥ 80 % of the 64 (plant, trial, estimator,
    quantity) cases — 3 misses are expected at 95 %, 6 were measured (in 80 cases with
    L363-M2-rn2 too: 10; the twin's intervals are ≈ 25 % narrower than its scatter), so all
    cannot be asserted."""
    covered, total = 0, 0
    for name, (settings_, plant) in _twin_plants().items():
        f_true, zeta_true = coupled_mode_1(plant)
        windows = {}
        for tid in TWIN_TRIALS:
            t, y = _residual_window(tid, settings_=settings_, plant=plant)
            windows[tid] = identify_window(t_s=t, y=y)
        for tid, result in windows.items():
            assert not result.excluded and len(result.peaks) == 1, (name, tid)
            for estimator in ESTIMATORS:
                est = result.estimate(estimator=estimator, mode=1)
                assert est is not None
                where = (name, tid, estimator, f_true, zeta_true, est)
                assert est.f_hz == pytest.approx(f_true, rel=0.005), where
                assert est.zeta == pytest.approx(zeta_true, rel=0.15), where
                covered += int(_inside(f_true, est.f_ci_hz)) + int(_inside(zeta_true, est.zeta_ci))
                total += 2
        for estimator in ESTIMATORS:
            combined = combine_modes(windows, estimator=estimator)
            assert combined.trial_ids == TWIN_TRIALS
            assert _inside(f_true, combined.f_hz.ci), (name, estimator, combined)
            assert _inside(zeta_true, combined.zeta.ci), (name, estimator, combined)
    assert covered >= 0.8 * total, (covered, total)
