"""The linear part of the chain: command volts → filtered residual window, noiseless (SPEC §7).

What is linear, precisely. Between the ideal (unquantised) speed command V_k and the
filtered residual window y every stage is a linear map of its input, *while the speed loop's
torque clamp is not reached*:

* the plant (mbc_plant.core.plant): a linear state-space map per control period from the
  held command; the clamp (and its anti-windup) is the only nonlinearity, and it is off
  unless a speed-loop update exceeds the motor's torque limit (``torque_saturated``);
* the sensor's bending axis x = x_s φ̈ + Σ φ_i(x_s) η̈_i: linear in the state and torque
  (the y axis, x_s φ̇², is not, but the residual reads x only);
* the G-Link's anti-aliasing pole (an LTI recursion started in steady state at the first
  tick's value, itself linear in the input) and its linear interpolation onto the sensor's
  own clock (fixed weights; the instants do not depend on the signal);
* the 30 Hz zero-phase Butterworth (sosfiltfilt with odd padding and initial conditions
  scaled by the record's first value: linear), then the fixed window t_m ≤ t < t_m + t_r.

Not linear, and left out of this model: the myRIO's 12-bit DAC (an error of at most ½ LSB
= 2.44 mV per tick during the move, zero at rest since 0 V is a code), the G-Link's ±10 g
saturation, its 12-bit ADC (≤ ½ LSB = 2.44 mg per sample) and its white noise. The full
pipeline's RMS differs from this model's by at most the RMS of those errors' filtered
responses (triangle inequality); :func:`prediction_tolerance_mps2` bounds it and the tests
check both the exact case (fine quantisers, no noise) and the rig's.

So the window of any command is Y v for one matrix Y per plant, and for a command that is a
weighted sum of basis commands, v = B w, the window is (Y B) w: one plant run per basis
column gives the exact residual of every weight vector (:class:`LinearResidual`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import sosfreqz

from mbc_daq.core.analysis import residual_window
from mbc_daq.core.filters import ButterworthDesign
from mbc_daq.core.glink import glink_batch
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.plant_lockstep import simulate_many
from mbc_profiles.core.command import trial_tick_count
from mbc_profiles.core.trial import SweepSettings

FloatArray = NDArray[np.float64]


class LinearityError(ValueError):
    """A basis command left the linear range (the plant's torque clamp acted)."""


@dataclass(frozen=True)
class LinearResidual:
    """The noiseless residual windows of basis commands on one plant, for one t_m."""

    t_m_s: float
    n_ticks: int
    window: FloatArray
    """(n_window, k): the filtered residual window of each basis command (column)."""

    @property
    def n_window(self) -> int:
        return int(self.window.shape[0])

    def response(self, weights: FloatArray) -> FloatArray:
        """Window of the command Σ w_i (basis i)."""
        return np.asarray(self.window @ np.asarray(weights, dtype=np.float64), dtype=np.float64)

    def rms_mps2(self, weights: FloatArray) -> float:
        y = self.response(weights)
        return float(math.sqrt(float(y @ y) / self.n_window))

    def gram(self) -> FloatArray:
        """Q with RMS² = wᵀ Q w."""
        return np.asarray(self.window.T @ self.window / self.n_window, dtype=np.float64)


def linear_residual(basis_volts: FloatArray, *, t_m_s: float, plant: PlantModel,
                    settings: SweepSettings) -> LinearResidual:
    """Run each column of basis_volts (n_ticks × k, V per control tick) through the plant and
    the G-Link's linear stages and filter and window it as the residual RMS does."""
    n_ticks = trial_tick_count(t_m_s=t_m_s, t_r_s=settings.t_r_s,
                               control_rate_hz=settings.rig.control_rate_hz)
    columns = np.asarray(basis_volts, dtype=np.float64)
    if columns.ndim != 2 or columns.shape[0] != n_ticks:
        raise LinearityError(f"basis_volts has shape {columns.shape}; expected ({n_ticks}, k): "
                             "one column per basis command over the trial's ticks")
    config = dataclasses.replace(settings.glink, noise_rms_mg=0.0)
    analog: list[FloatArray] = []
    t_s: FloatArray | None = None
    for i, outputs in enumerate(simulate_many(plant, list(columns.T))):
        if outputs.torque_saturated.any():
            raise LinearityError(f"basis command {i} reached the motor's torque limit: scale "
                                 "the basis down (the response is linear in its amplitude)")
        samples = glink_batch(outputs.sensor_specific_force_mps2, config=config)
        analog.append(samples.accel_analog_mps2[:, 0])
        t_s = samples.t_true_s
    assert t_s is not None
    window = residual_window(t_s, np.column_stack(analog), t_m_s=t_m_s,
                             sample_rate_hz=config.sample_rate_hz, t_r_s=settings.t_r_s,
                             cutoff_hz=settings.cutoff_hz, order=settings.filter_order).y
    return LinearResidual(t_m_s=t_m_s, n_ticks=n_ticks, window=window)


def filter_noise_gain(settings: SweepSettings) -> float:
    """RMS of the zero-phase filtered record per unit RMS of white noise at the sensor rate:
    √(2/f_s ∫₀^{f_s/2} |H(f)|⁴ df) (forward-backward filtering squares |H|)."""
    design = ButterworthDesign(sample_rate_hz=settings.glink.sample_rate_hz,
                               cutoff_hz=settings.cutoff_hz, order=settings.filter_order)
    _, h = sosfreqz(design.sos, worN=8192)
    return float(math.sqrt(float(np.mean(np.abs(h) ** 4))))


def sensor_error_rms_mps2(settings: SweepSettings) -> float:
    """RMS per sample of the G-Link's error: white noise and the ADC's rounding (uniform,
    LSB/√12), independent."""
    g = settings.glink
    return math.sqrt(g.noise_rms_mps2**2 + g.lsb_mps2**2 / 12.0)


def prediction_tolerance_mps2(*, dac_error_window_rms_mps2: float,
                              settings: SweepSettings, spread: float = 2.0) -> float:
    """|RMS_full − RMS_linear| bound: the DAC error's own window RMS (exact, from the linear
    model applied to V_quantised − V) plus ``spread`` × the expected filtered sensor error
    (:func:`sensor_error_rms_mps2` × :func:`filter_noise_gain`). The RMS of the filtered
    sensor error over a ~t_r f_s-sample window varies by ≈ 1/√(2 t_r B) relative (B ≈ the
    filter's noise bandwidth, ≈ 25 Hz: ≈ 8 % for 3 s), so 2× is a generous margin."""
    return dac_error_window_rms_mps2 + spread * sensor_error_rms_mps2(settings) * \
        filter_noise_gain(settings)
