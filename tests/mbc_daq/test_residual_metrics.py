"""mbc_daq.core.residual_metrics against closed forms: a damped sinusoid of known f and ζ.

y(t) = A e^{−ζ ω_n t} sin(ω_d t), ω_d = ω_n √(1 − ζ²), sampled at the G-Link's 617 Hz: the
spectrum peak must be f_d, the log decrement ζ, the peak |y| and the settling time the
closed-form ones (the envelope A e^{−ζ ω_n t} crosses the threshold at t = ln(A / thr) / (ζ ω_n)).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mbc_daq.core.residual_metrics import (
    SETTLING_THRESHOLD_MPS2,
    damping_from_decay_rate,
    envelope,
    log_decrement_damping,
    peak_residual,
    residual_metrics,
    residual_psd,
    settling_time,
    spectrum_peak_hz,
)

FS = 617.0


def damped(f_n: float, zeta: float, *, amp: float = 5.0, t_m: float = 1.0, t_r: float = 3.0
           ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    t = t_m + np.arange(int(t_r * FS)) / FS
    tau = t - t_m
    w_n = 2 * math.pi * f_n
    y = amp * np.exp(-zeta * w_n * tau) * np.sin(w_n * math.sqrt(1 - zeta ** 2) * tau)
    return t, y


@given(f_n=st.floats(3.0, 12.0), zeta=st.floats(0.005, 0.06))
def test_damped_sinusoid_gives_back_its_frequency_and_damping(f_n: float, zeta: float) -> None:
    t, y = damped(f_n, zeta)
    m = residual_metrics(t, y, t_m_s=1.0, sample_rate_hz=FS, damping_floor_mps2=1e-6)
    f_d = f_n * math.sqrt(1 - zeta ** 2)
    assert m.peak_frequency_hz == pytest.approx(f_d, abs=0.05)
    assert m.damping_ratio == pytest.approx(zeta, rel=0.03)
    assert m.n_decrement_peaks >= 3


@given(zeta=st.floats(0.01, 0.05), thr=st.floats(0.05, 1.0))
def test_settling_time_is_where_the_envelope_crosses_the_threshold(zeta: float, thr: float
                                                                   ) -> None:
    f_n, amp = 6.85, 5.0
    t, y = damped(f_n, zeta, amp=amp)
    exact = math.log(amp / thr) / (zeta * 2 * math.pi * f_n)
    got = settling_time(t, y, t_m_s=1.0, threshold_mps2=thr)
    if exact > 2.9:  # still above the threshold near the end of the 3 s window
        return
    assert got is not None
    # the last crest above thr lies within one period before the envelope's crossing
    assert exact - 1.0 / f_n - 2.0 / FS <= got <= exact + 2.0 / FS


def test_settling_time_edge_cases() -> None:
    t = np.arange(10) / FS
    assert settling_time(t, np.zeros(10), t_m_s=0.0) == 0.0
    assert settling_time(t, np.ones(10), t_m_s=0.0, threshold_mps2=0.5) is None  # never settles
    y = np.zeros(10)
    y[3] = -2.0  # a negative excursion counts: |y|
    assert settling_time(t, y, t_m_s=0.0, threshold_mps2=0.5) == pytest.approx(t[4])
    with pytest.raises(ValueError, match="threshold"):
        settling_time(t, y, t_m_s=0.0, threshold_mps2=0.0)
    assert SETTLING_THRESHOLD_MPS2 > 0.0


def test_peak_and_psd_of_a_sine() -> None:
    t = np.arange(int(3 * FS)) / FS
    y = 2.0 * np.sin(2 * math.pi * 7.3 * t)
    assert peak_residual(-y) == pytest.approx(2.0, rel=1e-3)
    f, p = residual_psd(y, sample_rate_hz=FS)
    assert spectrum_peak_hz(f, p) == pytest.approx(7.3, abs=0.02)
    # Parseval: the PSD integrates to the signal's variance (2² / 2)
    assert float(np.sum(p) * (f[1] - f[0])) == pytest.approx(2.0, rel=0.05)
    env = envelope(y, window_samples=round(FS / 7.3) + 1)  # one period: every crest seen
    assert float(env.min()) == pytest.approx(2.0, rel=0.01)
    t_d, y_d = damped(6.0, 0.02)
    env_d = envelope(y_d, window_samples=round(FS / 6.0) + 1)
    exact = 5.0 * np.exp(-0.02 * 2 * math.pi * 6.0 * (t_d - 1.0))
    late = t_d > 1.2
    # a peak-hold envelope lies on the closed-form one within half a period's decay
    assert np.all(env_d[late] <= exact[late] * np.exp(0.02 * 2 * math.pi * 6.0 / 12.0) * 1.001)
    assert np.all(env_d[late] >= exact[late] * np.exp(-0.02 * 2 * math.pi * 6.0 / 1.5))


def test_damping_formula_and_no_estimate_without_decay() -> None:
    # δ = ln(x_k / x_{k+1}) = 2π ζ / √(1 − ζ²): inverting it gives ζ back
    zeta = 0.2
    delta = 2 * math.pi * zeta / math.sqrt(1 - zeta ** 2)
    assert damping_from_decay_rate(delta * 5.0, 5.0) == pytest.approx(zeta, rel=1e-12)
    t = np.arange(int(3 * FS)) / FS
    steady = np.sin(2 * math.pi * 5.0 * t)
    zeta_steady, n = log_decrement_damping(t, steady, f_hz=5.0, sample_rate_hz=FS)
    assert n >= 3 and zeta_steady is not None and abs(zeta_steady) < 1e-5  # undamped: ζ ≈ 0
    growing = np.exp(0.5 * t) * steady
    assert log_decrement_damping(t, growing, f_hz=5.0, sample_rate_hz=FS)[0] is None
    silent = np.full(t.size, 1e-4) * np.sin(2 * math.pi * 5.0 * t)  # below the floor
    assert log_decrement_damping(t, silent, f_hz=5.0, sample_rate_hz=FS) == (None, 0)


def test_times_count_in_whole_nanoseconds_only() -> None:
    # A bag's stamps are the live float times rounded to (sec, nanosec): same metrics.
    t, y = damped(6.85, 0.02)
    sec, nanosec = np.divmod(np.rint(t * 1e9).astype(np.int64), 1_000_000_000)
    from_bag = sec + nanosec * 1e-9
    assert np.any(from_bag != t)
    a = residual_metrics(t, y, t_m_s=1.0, sample_rate_hz=FS)
    b = residual_metrics(from_bag, y, t_m_s=1.0, sample_rate_hz=FS)
    assert a == b and a.settling_time_s is not None and a.damping_ratio is not None
