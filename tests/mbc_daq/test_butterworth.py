"""Post-processing Butterworth: response against closed forms and scipy.signal,
causal streaming = sosfilt, zero-phase = sosfiltfilt (SPEC §1, §5)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import butter, sosfilt, sosfilt_zi, sosfiltfilt, sosfreqz

from mbc_daq.core.filters import (
    ButterworthDesign,
    CausalButterworth,
    FilterConfigError,
    causal_lowpass,
    zero_phase_lowpass,
)
from tests.strategies import float64_bits


def butterworth_power_gain(f_hz: np.ndarray, *, fc_hz: float, fs_hz: float, order: int
                           ) -> np.ndarray:
    """|H|² of the bilinear (pre-warped) digital Butterworth, in closed form."""
    ratio = np.tan(np.pi * f_hz / fs_hz) / math.tan(math.pi * fc_hz / fs_hz)
    out: np.ndarray = 1.0 / (1.0 + ratio ** (2 * order))
    return out


def fit_sine(t: np.ndarray, y: np.ndarray, f_hz: float) -> tuple[float, float]:
    """Amplitude and phase (rad, relative to sin) of the f_hz component of y."""
    basis = np.stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)], axis=1)
    (s, c), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return math.hypot(s, c), math.atan2(c, s)


def test_defaults_are_spec_2nd_order_30hz() -> None:
    d = ButterworthDesign(sample_rate_hz=617.0)
    assert (d.cutoff_hz, d.order, d.n_sections) == (30.0, 2, 1)
    assert d.default_padlen == 9


@pytest.mark.parametrize(("fs", "fc", "order"), [(617.0, 30.0, 2), (1000.0, 30.0, 2),
                                                 (256.0, 30.0, 4), (617.0, 12.5, 3)])
def test_frequency_response_matches_closed_form(fs: float, fc: float, order: int) -> None:
    d = ButterworthDesign(sample_rate_hz=fs, cutoff_hz=fc, order=order)
    f = np.linspace(0.0, 0.49 * fs, 400)
    _, h = sosfreqz(d.sos, worN=f, fs=fs)
    np.testing.assert_allclose(np.abs(h) ** 2,
                               butterworth_power_gain(f, fc_hz=fc, fs_hz=fs, order=order),
                               rtol=1e-9, atol=1e-14)
    _, h_c = sosfreqz(d.sos, worN=[fc], fs=fs)
    assert 20 * math.log10(abs(h_c[0])) == pytest.approx(-10 * math.log10(2.0), abs=1e-9)


def test_design_matches_scipy_butter() -> None:
    np.testing.assert_allclose(ButterworthDesign(sample_rate_hz=617.0).sos,
                               butter(2, 30.0, fs=617.0, output="sos"), rtol=1e-14)


def test_sos_copy_cannot_mutate_the_design() -> None:
    d = ButterworthDesign(sample_rate_hz=617.0)
    s = d.sos
    s[:] = 0.0
    assert d.sos[0, 0] != 0.0


@pytest.mark.parametrize(("kw", "name"), [
    ({"sample_rate_hz": 617.0, "cutoff_hz": 308.5}, "cutoff_hz"),
    ({"sample_rate_hz": 617.0, "cutoff_hz": 0.0}, "cutoff_hz"),
    ({"sample_rate_hz": -1.0}, "sample_rate_hz"),
    ({"sample_rate_hz": 617.0, "order": 0}, "order"),
    ({"sample_rate_hz": 617.0, "order": 2.0}, "order"),
])
def test_bad_design_is_a_typed_error(kw: dict[str, float], name: str) -> None:
    with pytest.raises(FilterConfigError, match=name):
        ButterworthDesign(**kw)  # type: ignore[arg-type]


def test_causal_30hz_sine_is_minus_3db_and_minus_90_degrees() -> None:
    fs = 617.0
    t = np.arange(6170) / fs
    y = causal_lowpass(np.sin(2 * np.pi * 30.0 * t), design=ButterworthDesign(sample_rate_hz=fs))
    keep = t > 1.0
    amp, phase = fit_sine(t[keep], y[keep], 30.0)
    assert amp == pytest.approx(1 / math.sqrt(2), rel=1e-6)
    assert phase == pytest.approx(-math.pi / 2, abs=1e-6)


def test_zero_phase_30hz_sine_is_minus_6db_without_lag() -> None:
    fs = 617.0
    t = np.arange(6170) / fs
    design = ButterworthDesign(sample_rate_hz=fs)
    y = zero_phase_lowpass(np.sin(2 * np.pi * 30.0 * t), design=design)
    mid = (t > 1.0) & (t < 9.0)
    amp, phase = fit_sine(t[mid], y[mid], 30.0)
    assert amp == pytest.approx(0.5, rel=1e-6)
    assert phase == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("sizes", [[1], [7], [100], [5000], [3, 1, 999]])
@pytest.mark.parametrize("channels", [None, 3])
def test_causal_streaming_equals_sosfilt(sizes: list[int], channels: int | None) -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5000,) if channels is None else (5000, channels))
    design = ButterworthDesign(sample_rate_hz=617.0)
    want = sosfilt(butter(2, 30.0, fs=617.0, output="sos"), x, axis=0)
    filt = CausalButterworth(design=design)
    parts, i, k = [], 0, 0
    while i < x.shape[0]:
        n = sizes[k % len(sizes)]
        parts.append(filt.step(x[i:i + n]))
        i, k = i + n, k + 1
    got = np.concatenate(parts)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13)
    np.testing.assert_array_equal(got, causal_lowpass(x, design=design))


def test_steady_initial_state_equals_sosfilt_with_scaled_zi() -> None:
    rng = np.random.default_rng(2)
    x = 9.80665 + rng.normal(scale=0.01, size=(2000, 3))
    design = ButterworthDesign(sample_rate_hz=617.0)
    sos = design.sos
    zi = sosfilt_zi(sos)[:, :, None] * x[0]
    want, _ = sosfilt(sos, x, axis=0, zi=zi)
    filt = CausalButterworth(design=design, initial="steady")
    got = np.concatenate([filt.step(x[:5]), filt.step(x[5:])])
    np.testing.assert_array_equal(got, want)
    const = causal_lowpass(np.full(300, 9.80665), design=design, initial="steady")
    np.testing.assert_allclose(const, 9.80665, rtol=1e-13)


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


@given(design=st.builds(ButterworthDesign, sample_rate_hz=st.sampled_from([50.0, 256.0, 617.0]),
                        cutoff_hz=st.floats(1.0, 24.0), order=st.integers(1, 12)),
       channels=st.sampled_from([None, 1, 3]), initial=st.sampled_from(["zero", "steady"]),
       n=st.integers(1, 300), cuts=st.lists(st.integers(0, 300), max_size=8),
       specials=st.lists(st.tuples(st.integers(0, 299), float64_bits()), max_size=6),
       seed=st.integers(0, 2**16))
@settings(max_examples=150, deadline=None)
def test_causal_streaming_is_sosfilt_bit_for_bit(
        design: ButterworthDesign, channels: int | None, initial: str, n: int,
        cuts: list[int], specials: list[tuple[int, float]], seed: int) -> None:
    """The streaming filter, its state carried across blocks, gives the bits of one sosfilt
    of the whole record (NaN payloads, ±0.0, ±inf, subnormals, huge values included) over
    any blocking, from either initial state."""
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=10.0, size=(n,) if channels is None else (n, channels))
    flat = x.reshape(-1)
    for at, value in specials:
        flat[at % flat.size] = value
    sos = design.sos
    zi = sosfilt_zi(sos) if channels is None else sosfilt_zi(sos)[:, :, None] * np.ones(channels)
    zi = zi * x[0] if initial == "steady" else np.zeros_like(zi)
    want, _ = sosfilt(sos, x, axis=0, zi=zi)
    filt = CausalButterworth(design=design, initial=initial)  # type: ignore[arg-type]
    edges = sorted({0, n, *(c for c in cuts if c < n)})
    blocks = [x[a:b] for a, b in itertools.pairwise(edges)]
    got = [filt.step(block) for block in blocks]
    assert [g.shape for g in got] == [block.shape for block in blocks]
    assert _bits(np.concatenate(got)) == _bits(want)


def test_reset_restarts_and_channel_change_needs_reset() -> None:
    x = np.random.default_rng(3).normal(size=(400, 2))
    filt = CausalButterworth(design=ButterworthDesign(sample_rate_hz=512.0))
    first = filt.step(x)
    with pytest.raises(FilterConfigError, match="reset"):
        filt.step(np.zeros((5, 3)))
    filt.reset()
    np.testing.assert_array_equal(filt.step(x), first)
    with pytest.raises(FilterConfigError, match="initial"):
        CausalButterworth(design=filt.design, initial="warm")  # type: ignore[arg-type]


@given(fs=st.sampled_from([50.0, 100.0, 256.0, 512.0, 617.0]), n=st.integers(20, 3000),
       seed=st.integers(0, 2**16))
@settings(max_examples=40, deadline=None)
def test_zero_phase_equals_sosfiltfilt_default_padding(fs: float, n: int, seed: int) -> None:
    fc = min(30.0, 0.4 * fs)
    x = np.random.default_rng(seed).normal(size=(n, 2))
    design = ButterworthDesign(sample_rate_hz=fs, cutoff_hz=fc)
    want = sosfiltfilt(butter(2, fc, fs=fs, output="sos"), x, axis=0)
    np.testing.assert_allclose(zero_phase_lowpass(x, design=design), want, rtol=1e-12,
                               atol=1e-13)


def test_zero_phase_padding_options_and_short_record() -> None:
    design = ButterworthDesign(sample_rate_hz=617.0)
    x = np.random.default_rng(4).normal(size=200)
    sos = design.sos
    np.testing.assert_allclose(zero_phase_lowpass(x, design=design, padtype="even", padlen=50),
                               sosfiltfilt(sos, x, padtype="even", padlen=50), rtol=1e-12)
    np.testing.assert_allclose(zero_phase_lowpass(x, design=design, padtype=None),
                               sosfiltfilt(sos, x, padtype=None), rtol=1e-12)
    with pytest.raises(FilterConfigError, match="padlen = 9"):
        zero_phase_lowpass(x[:9], design=design)


def test_zero_phase_is_time_reversal_symmetric() -> None:
    # Away from the ends (edge transients decay with 1/(ζ·ω_c) ≈ 4.6 samples), forward-backward
    # filtering commutes with reversing the record: the impulse response is symmetric.
    design = ButterworthDesign(sample_rate_hz=617.0)
    x = np.random.default_rng(5).normal(size=1234)
    rev = zero_phase_lowpass(x[::-1], design=design)[::-1]
    fwd = zero_phase_lowpass(x, design=design)
    np.testing.assert_allclose(rev[150:-150], fwd[150:-150], rtol=0, atol=1e-9)
    assert np.max(np.abs(rev[:5] - fwd[:5])) > 1e-3  # the ends do differ (start-up states)
