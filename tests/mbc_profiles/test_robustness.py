"""Robustness (mbc_profiles.core.robustness), the sensor floor (core.sensor_floor) and the
shortest-move search (core.shortest)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mbc_plant.arm_files import paper_arm
from mbc_profiles.core.doe import Trial, make_trial
from mbc_profiles.core.evaluate import (
    ArmTask,
    arm_task,
    plant_for,
    plant_reference_rms,
    reference_rms,
)
from mbc_profiles.core.linear_response import filter_noise_gain, sensor_error_rms_mps2
from mbc_profiles.core.robustness import SensitivityCurve, SensitivityPoint, sensitivity_curve
from mbc_profiles.core.sensor_floor import WITHIN_NOISE_FACTOR, sensor_floor
from mbc_profiles.core.shortest import (
    ResidualBound,
    ShortestMoveError,
    check_move,
    shortest_move,
)
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.paper_design import paper_task

SHORT = SweepSettings(t_r_s=1.0)
L363 = paper_arm("L363")


def _task() -> ArmTask:
    return arm_task(L363, paper_task("L363"), settings=SHORT)


def _zvd(task: ArmTask, cruise_fraction: float) -> Trial:
    return make_trial("L363", "ZVD", {"zeta": 0.01, "cruise_fraction": cruise_fraction},
                      task=task.move)


def _curve(scales: list[float], reductions: list[float | None]) -> SensitivityCurve:
    ref = 10.0
    return SensitivityCurve(label="x", points=tuple(
        SensitivityPoint(f1_scale=s, damping_scale=1.0, plant_f1_hz=s, reference_mps2=ref,
                         rms_mps2=None if r is None else ref * (1.0 - r / 100.0))
        for s, r in zip(scales, reductions, strict=True)))


@given(st.floats(0.81, 0.99), st.floats(1.01, 1.19))
def test_band_edges_are_the_crossings_of_a_piecewise_linear_curve(lo: float, hi: float) -> None:
    """A reduction that is exactly linear in the scale on each side of 1 (99.9 % at 1, 98 %
    at lo and hi): the grid's linear interpolation finds lo and hi."""
    scales = [round(0.8 + 0.01 * i, 10) for i in range(41)]

    def red(s: float) -> float:
        edge = lo if s < 1.0 else hi
        return 99.9 - (99.9 - 98.0) * (s - 1.0) / (edge - 1.0)

    band = _curve(scales, [red(s) for s in scales]).band(98.0)
    assert band is not None and not band.open_low and not band.open_high
    assert band.low_scale == pytest.approx(lo, abs=1e-9)
    assert band.high_scale == pytest.approx(hi, abs=1e-9)


def test_band_open_missing_and_worst_case() -> None:
    curve = _curve([0.9, 0.95, 1.0, 1.05, 1.1], [99.0, 99.6, 99.9, None, 99.7])
    band = curve.band(98.0)
    assert band is not None and band.open_low and band.low_scale == 0.9
    assert band.high_scale == 1.0 and not band.open_high  # an infeasible point fails
    assert curve.worst_case(0.05).f1_scale == 1.05  # no result counts as the worst
    assert curve.worst_case(0.0).f1_scale == 1.0
    assert _curve([0.9, 1.0, 1.1], [99.0, 97.0, 99.0]).band(98.0) is None


def test_sensitivity_curve_runs_each_plant_against_its_own_reference() -> None:
    task = _task()
    curve = sensitivity_curve(_zvd(task, 0.2), task=task, settings=SHORT,
                              f1_scales=(0.9, 1.0, 1.1))
    for p in curve.points:
        plant = plant_for(L363, settings=SHORT, f1_hz=task.plant_f1_hz * p.f1_scale)
        # rel 1e-6: the calibration's own solve
        assert plant.modes.frequencies_hz[0] == pytest.approx(p.plant_f1_hz, rel=1e-6)
        assert p.reference_mps2 == reference_rms(task, plant=plant, settings=SHORT)
    nominal, low, high = curve.nominal(), curve.points[0], curve.points[2]
    assert nominal.reduction_percent is not None and nominal.reduction_percent > 99.5
    # ZVD loses reduction off its design frequency, on both sides.
    assert low.reduction_percent is not None and high.reduction_percent is not None
    assert max(low.reduction_percent, high.reduction_percent) < nominal.reduction_percent


def test_sensor_floor_matches_the_noise_model_and_flags_rankings() -> None:
    """The floor's RMS is of the order of the filtered noise + rounding (the rounding of a
    zero signal is below uniform: between ½ and 1 of the model), and varies with the seed."""
    floor = sensor_floor(_task(), settings=SHORT, seeds=(0, 1, 2))
    model = sensor_error_rms_mps2(SHORT) * filter_noise_gain(SHORT)
    assert 0.5 * model < floor.mean_mps2 < model
    assert len(set(floor.rms_mps2)) == 3 and floor.spread_mps2 > 0.0
    assert floor.within_noise(floor.mean_mps2 * (WITHIN_NOISE_FACTOR - 0.01))
    assert not floor.within_noise(floor.mean_mps2 * (WITHIN_NOISE_FACTOR + 0.01))
    assert not floor.within_noise(None)


def test_filter_noise_gain_closed_form() -> None:
    """|H|⁴ of a 2nd-order Butterworth integrates to f_c · 3π/(8√2) (analog prototype;
    the bilinear warp at 30 of 617 Hz changes it by < 1 %)."""
    fs, fc = SHORT.glink.sample_rate_hz, SHORT.cutoff_hz
    analog = math.sqrt(2.0 / fs * fc * 3.0 * math.pi / (8.0 * math.sqrt(2.0)))
    assert filter_noise_gain(SHORT) == pytest.approx(analog, rel=0.01)


def test_shortest_move_is_the_edge_of_the_bound() -> None:
    """ZVD ∗ triangle, 98 % nominal: the answer meets the bound and t − tol does not."""
    task = _task()

    def zvd(t: ArmTask) -> Trial:
        return _zvd(t, 0.0)

    bound = ResidualBound(reduction_percent=98.0)
    result = shortest_move(zvd, label="zvd", task=task, bound=bound, settings=SHORT,
                           t_low_s=0.3, t_high_s=1.0, tol_s=0.01)
    assert result.t_m_s is not None and 0.3 < result.t_m_s < 1.0
    met, _ = check_move(zvd, task=task, t_m_s=result.t_m_s, bound=bound, settings=SHORT)
    below, _ = check_move(zvd, task=task, t_m_s=result.t_m_s - 0.01, bound=bound,
                          settings=SHORT)
    assert met.meets and not below.meets
    assert below.reason  # why it fails: a rig limit or the reduction
    assert np.all(np.diff([c.t_m_s for c in result.checks[:6]]) > 0)


def test_shortest_move_arguments() -> None:
    with pytest.raises(ShortestMoveError, match="reduction_percent"):
        ResidualBound(reduction_percent=100.0)
    with pytest.raises(ShortestMoveError, match="t_low_s"):
        shortest_move(lambda t: _zvd(t, 0.0), label="x", task=_task(),
                      bound=ResidualBound(), settings=SHORT, t_low_s=1.0, t_high_s=0.5)
    assert plant_reference_rms(_task(), settings=SHORT, f1_hz=6.85) > 1.0
