"""G-Link model: instants, drift, rates, anti-aliasing, interpolation, saturation,
noise, quantisation and streaming = batch (issue 3 items 4 and 6)."""

from __future__ import annotations

import itertools
import math
from fractions import Fraction
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter, lsim

from mbc_daq.core.glink import (
    GLINK_SAMPLE_RATES_HZ,
    GLink,
    GLinkConfig,
    GLinkConfigError,
    GLinkInputError,
    GLinkSamples,
    SampleGrid,
    anti_alias_coefficients,
    glink_batch,
    mg_to_mps2,
    mps2_to_mg,
    quantise,
    sample_instants_s,
    samples_until,
    sensor_clock_s,
)
from mbc_plant.core.constants import STANDARD_GRAVITY_MPS2 as G
from tests.strategies import float64_bits


def clean(**kw: Any) -> GLinkConfig:
    """No filter, no noise: the sample value is the interpolated truth, then clip + ADC."""
    return GLinkConfig(anti_alias_hz=None, noise_rms_mg=0.0, **kw)


def run_blocks(truth: np.ndarray, cfg: GLinkConfig, sizes: list[int]) -> GLinkSamples:
    glink = GLink(config=cfg)
    parts, i, s = [], 0, 0
    while i < truth.shape[0]:
        n = sizes[s % len(sizes)]
        parts.append(glink.step(truth[i:i + n]))
        i += n
        s += 1
    return GLinkSamples.concatenate(parts)


FIELDS = ("index", "tick", "t_true_s", "t_sensor_s", "accel_analog_mps2", "accel_mps2", "code",
          "saturated")


def assert_same(a: GLinkSamples, b: GLinkSamples) -> None:
    """Every field equal bit for bit (−0.0 is not 0.0, a NaN's payload counts)."""
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert (x.dtype, x.shape) == (y.dtype, y.shape), name
        assert np.ascontiguousarray(x).tobytes() == np.ascontiguousarray(y).tobytes(), name


# --- configuration ---------------------------------------------------------------------------

@pytest.mark.parametrize("rate", GLINK_SAMPLE_RATES_HZ)
def test_every_listed_rate_is_accepted(rate: float) -> None:
    assert GLinkConfig(sample_rate_hz=rate).sample_rate_hz == rate
    assert GLinkConfig(sample_rate_hz=int(rate)).true_rate_hz == rate


def test_default_rate_is_617() -> None:
    assert GLinkConfig().sample_rate_hz == 617.0
    assert GLinkConfig().control_rate_hz == 1000.0


@pytest.mark.parametrize("rate", [600.0, 617.5, 1000.0, 0.0, -617.0, float("nan"), 49.999])
def test_unlisted_rate_is_a_typed_error_naming_parameter_and_set(rate: float) -> None:
    with pytest.raises(GLinkConfigError) as err:
        GLinkConfig(sample_rate_hz=rate)
    msg = str(err.value)
    assert "sample_rate_hz" in msg
    for allowed in ("50", "100", "256", "512", "617"):
        assert allowed in msg


@pytest.mark.parametrize(("field", "value"), [
    ("start_offset_s", -1e-3), ("clock_drift_ppm", 2e4), ("clock_drift_ppm", float("inf")),
    ("anti_alias_hz", -5.0), ("range_g", 0.0), ("bits", 0), ("bits", 12.0),
    ("noise_rms_mg", -0.1), ("seed", -1), ("control_rate_hz", 0.0),
])
def test_bad_config_values_name_the_parameter(field: str, value: Any) -> None:
    kwargs: dict[str, Any] = {field: value}
    with pytest.raises(GLinkConfigError, match=field):
        GLinkConfig(**kwargs)


def test_bad_block_shape_is_a_typed_error() -> None:
    with pytest.raises(GLinkInputError, match=r"\(n_ticks, 3\)"):
        GLink().step(np.zeros((10, 2)))
    with pytest.raises(GLinkInputError, match="non-finite"):
        GLink().step(np.full((4, 3), np.nan))


def test_unit_conversions() -> None:
    assert mg_to_mps2(1000.0) == pytest.approx(G, rel=1e-15)
    assert mps2_to_mg(mg_to_mps2(1.5)) == pytest.approx(1.5, rel=1e-15)
    assert GLinkConfig(noise_rms_mg=2.0).noise_rms_mps2 == pytest.approx(2e-3 * G, rel=1e-15)


# --- sample instants, drift and emission -----------------------------------------------------

@pytest.mark.parametrize(("offset_s", "ppm", "rate"), [
    (0.0, 0.0, 617.0), (0.0123, 250.0, 617.0), (0.5, -80.0, 256.0), (0.001, 1000.0, 50.0)])
def test_sample_instants_and_sensor_clock_closed_form(offset_s: float, ppm: float,
                                                       rate: float) -> None:
    cfg = clean(sample_rate_hz=rate, start_offset_s=offset_s, clock_drift_ppm=ppm)
    out = glink_batch(np.zeros((5000, 3)), config=cfg)
    j = out.index.astype(float)
    np.testing.assert_array_equal(out.index, np.arange(len(out)))
    np.testing.assert_allclose(out.t_true_s, offset_s + j / (rate * (1.0 + ppm * 1e-6)),
                               rtol=1e-15, atol=0)
    np.testing.assert_allclose(out.t_sensor_s, j / rate, rtol=1e-15, atol=0)
    # The drift relation τ = (t − offset)(1 + ppm·1e-6): the sensor clock runs ahead if ppm > 0.
    np.testing.assert_allclose(out.t_sensor_s, (out.t_true_s - offset_s) * (1.0 + ppm * 1e-6),
                               rtol=1e-12, atol=1e-15)
    lead_s = out.t_sensor_s[-1] - (out.t_true_s[-1] - offset_s)
    assert np.sign(lead_s) == np.sign(ppm)


def exact_count(n_ticks: int, *, f_c: int, f_s: int, offset: Fraction, ppm: int) -> int:
    """#{j : floor(t_j·f_c) + 1 ≤ n_ticks − 1} in exact rational arithmetic."""
    rate = Fraction(f_s) * (1 + Fraction(ppm, 10**6))
    count = 0
    while math.floor((offset + Fraction(count) / rate) * f_c) + 1 <= n_ticks - 1:
        count += 1
    return count


def test_sample_count_of_one_second_hand_computed() -> None:
    # 1000 ticks (0…999) at 617 Hz: samples need t_j·1000 < 999, so j ≤ 616: 617 samples.
    assert len(glink_batch(np.zeros((1000, 3)))) == 617
    # A clock 2000 ppm slow: j < 0.999·617·0.998 = 615.15, so 616 samples.
    assert len(glink_batch(np.zeros((1000, 3)), config=GLinkConfig(clock_drift_ppm=-2000))) == 616


@pytest.mark.parametrize(("offset_ms", "ppm", "rate", "n_ticks"), [
    (0, 100, 617, 100_000), (7, -300, 512, 20_000), (3, 40, 100, 9_999), (0, 0, 256, 4_001)])
def test_sample_count_matches_exact_rational_count(offset_ms: int, ppm: int, rate: int,
                                                   n_ticks: int) -> None:
    cfg = clean(sample_rate_hz=rate, start_offset_s=offset_ms / 1000, clock_drift_ppm=ppm)
    got = len(glink_batch(np.zeros((n_ticks, 3)), config=cfg))
    assert got == exact_count(n_ticks, f_c=1000, f_s=rate, offset=Fraction(offset_ms, 1000),
                              ppm=ppm)


def test_drift_accumulates_one_sample_per_ppm_inverse() -> None:
    # A clock 1000 ppm fast over 20 s at 50 Hz: 20 s · 50 Hz · 1e-3 = 1 extra sample.
    base = len(glink_batch(np.zeros((20_001, 3)), config=clean(sample_rate_hz=50)))
    fast = len(glink_batch(np.zeros((20_001, 3)),
                           config=clean(sample_rate_hz=50, clock_drift_ppm=1000)))
    assert (base, fast) == (1000, 1001)


def test_sample_on_a_tick_waits_for_the_next_tick() -> None:
    glink = GLink(config=clean(sample_rate_hz=50))  # t_j = j/50 = tick 20·j
    emitted = [len(glink.step(np.zeros(3))) for _ in range(42)]
    # tick 0 → nothing; tick 1 completes j=0; tick 21 completes j=1; tick 41 completes j=2.
    assert [k for k, n in enumerate(emitted) if n] == [1, 21, 41]
    glink.reset()
    np.testing.assert_array_equal(glink.step(np.zeros((42, 3))).tick, [1, 21, 41])


def test_emitted_samples_do_not_depend_on_future_ticks() -> None:
    rng = np.random.default_rng(3)
    head = rng.normal(scale=20.0, size=(333, 3))
    cfg = GLinkConfig(start_offset_s=0.0021, clock_drift_ppm=77)
    a, b = GLink(config=cfg), GLink(config=cfg)
    out_a = a.step(head)
    out_b = b.step(head)
    assert_same(out_a, out_b)
    assert np.all(np.floor(out_a.t_true_s * 1000.0) + 1 <= 332)
    later_a = a.step(rng.normal(size=(50, 3)))
    later_b = b.step(rng.normal(size=(50, 3)) + 100.0)
    np.testing.assert_array_equal(later_a.index, later_b.index)


# --- anti-aliasing pole and interpolation ------------------------------------------------------

@given(offset=st.floats(0.0, 0.05), ppm=st.floats(-500.0, 500.0),
       rate=st.sampled_from(GLINK_SAMPLE_RATES_HZ),
       c0=st.floats(-50.0, 50.0), c1=st.floats(-40.0, 40.0))
@settings(max_examples=40, deadline=None)
def test_interpolation_is_exact_for_linear_truth(offset: float, ppm: float, rate: float,
                                                  c0: float, c1: float) -> None:
    t_k = np.arange(1500) / 1000.0
    truth = np.stack([c0 + c1 * t_k, c1 - c0 * t_k, 0.5 * c0 + 0.0 * t_k], axis=1)
    cfg = clean(sample_rate_hz=rate, start_offset_s=offset, clock_drift_ppm=ppm)
    out = glink_batch(truth, config=cfg)
    t = out.t_true_s
    want = np.stack([c0 + c1 * t, c1 - c0 * t, 0.5 * c0 + 0.0 * t], axis=1)
    np.testing.assert_allclose(out.accel_analog_mps2, want, rtol=0, atol=1e-12 * (1 + abs(c0)
                               + abs(c1)))


def test_interpolation_error_of_a_sinusoid_is_the_h2_bound() -> None:
    f = 7.0
    t_k = np.arange(3000) / 1000.0
    truth = np.zeros((3000, 3))
    truth[:, 0] = np.sin(2 * np.pi * f * t_k)
    out = glink_batch(truth, config=clean(start_offset_s=0.00031))
    err = np.max(np.abs(out.accel_analog_mps2[:, 0] - np.sin(2 * np.pi * f * out.t_true_s)))
    bound = (1e-3) ** 2 / 8.0 * (2 * np.pi * f) ** 2
    assert 0.1 * bound < err <= bound


def test_anti_alias_coefficients_closed_form() -> None:
    b0, b1, e = anti_alias_coefficients(corner_hz=500.0, control_rate_hz=1000.0)
    assert e == pytest.approx(math.exp(-math.pi), rel=1e-15)
    assert b0 == pytest.approx(1.0 - (1.0 - math.exp(-math.pi)) / math.pi, rel=1e-14)
    assert b0 + b1 + e == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("corner_hz", [500.0, 100.0, 20.0])
def test_pole_ramp_response_is_the_analytic_first_order_response(corner_hz: float) -> None:
    # At 50 Hz every sample sits on a tick, so the sample value is the filter output there.
    c = 30.0
    t_k = np.arange(2001) / 1000.0
    truth = np.stack([c * t_k, -c * t_k, 2.0 + c * t_k], axis=1)
    cfg = GLinkConfig(sample_rate_hz=50, anti_alias_hz=corner_hz, noise_rms_mg=0.0)
    out = glink_batch(truth, config=cfg)
    a = 2 * np.pi * corner_hz
    t = out.t_true_s
    ramp = c * (t - (1.0 - np.exp(-a * t)) / a)
    np.testing.assert_allclose(out.accel_analog_mps2[:, 0], ramp, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.accel_analog_mps2[:, 1], -ramp, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.accel_analog_mps2[:, 2], 2.0 + ramp, rtol=0, atol=1e-12)


def test_pole_equals_continuous_simulation_of_the_piecewise_linear_truth() -> None:
    # scipy's lsim with interp=True integrates the same linear-between-ticks input.
    corner = 120.0
    a = 2 * np.pi * corner
    rng = np.random.default_rng(11)
    truth = np.cumsum(rng.normal(size=(1001, 3)), axis=0)
    out = glink_batch(truth, config=GLinkConfig(sample_rate_hz=50, anti_alias_hz=corner,
                                                noise_rms_mg=0.0))
    t_k = np.arange(1001) / 1000.0
    ticks = np.rint(out.t_true_s * 1000.0).astype(int)
    for axis in range(3):
        _, y, _ = lsim(([[-a]], [[a]], [[1.0]], [[0.0]]), truth[:, axis], t_k,
                       X0=[truth[0, axis]], interp=True)
        np.testing.assert_allclose(out.accel_analog_mps2[:, axis], y[ticks], rtol=0, atol=1e-9)


def test_pole_sinusoid_gain_and_phase() -> None:
    corner, f, f_c = 50.0, 20.0, 10_000.0
    t_k = np.arange(20_000) / f_c
    truth = np.zeros((t_k.size, 3))
    truth[:, 0] = np.sin(2 * np.pi * f * t_k)
    cfg = GLinkConfig(control_rate_hz=f_c, anti_alias_hz=corner, noise_rms_mg=0.0)
    out = glink_batch(truth, config=cfg)
    keep = out.t_true_s > 0.2  # transient (τ = 3.2 ms) long gone
    t, y = out.t_true_s[keep], out.accel_analog_mps2[keep, 0]
    basis = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)], axis=1)
    (s, c), *_ = np.linalg.lstsq(basis, y, rcond=None)
    ratio = f / corner
    assert math.hypot(s, c) == pytest.approx(1.0 / math.sqrt(1 + ratio**2), rel=1e-4)
    assert math.atan2(c, s) == pytest.approx(-math.atan(ratio), abs=1e-4)


def test_pole_off_passes_truth_and_constant_passes_pole() -> None:
    truth = np.tile([1.0, -2.0, G], (500, 1))
    out = glink_batch(truth, config=GLinkConfig(noise_rms_mg=0.0))
    np.testing.assert_allclose(out.accel_analog_mps2, truth[: len(out)], rtol=1e-14)
    for zero in (None, 0.0):
        glink = GLink(config=GLinkConfig(anti_alias_hz=zero, noise_rms_mg=0.0, sample_rate_hz=50))
        ramp = np.repeat(np.arange(101.0)[:, None], 3, axis=1)
        got = glink.step(ramp).accel_analog_mps2
        np.testing.assert_array_equal(got[:, 0], 20.0 * np.arange(len(got)))


# --- saturation ------------------------------------------------------------------------------

def test_saturation_exactly_at_10g_and_counts() -> None:
    fs = 10.0 * G
    n = 400
    truth = np.tile([fs, np.nextafter(fs, np.inf), -20.0 * G], (n, 1))
    glink = GLink(config=clean())
    out = glink.step(truth)
    m = len(out)
    assert m > 0
    assert glink.saturation_counts == (0, m, m)
    assert glink.saturated
    np.testing.assert_array_equal(out.saturated.sum(axis=0), [0, m, m])
    np.testing.assert_array_equal(out.code[:, 0], 4095)   # +10 g reads the top code…
    np.testing.assert_array_equal(out.code[:, 1], 4095)
    np.testing.assert_array_equal(out.code[:, 2], 0)      # …and −10 g the bottom one
    np.testing.assert_array_equal(out.accel_mps2[:, 2], -fs)
    np.testing.assert_allclose(out.accel_mps2[:, 0], fs - 20.0 * G / 4096, rtol=1e-15)
    more = glink.step(np.tile([-fs, 0.0, 10.5 * G], (100, 1)))
    assert glink.saturation_counts == (0, m, m + len(more))
    glink.reset()
    assert glink.saturation_counts == (0, 0, 0) and not glink.saturated


def test_in_range_signal_never_saturates() -> None:
    t_k = np.arange(3000) / 1000.0
    truth = np.stack([9.99 * G * np.sin(2 * np.pi * 3 * t_k), 0 * t_k, G + 0 * t_k], axis=1)
    glink = GLink()
    glink.step(truth)
    assert glink.saturation_counts == (0, 0, 0) and not glink.saturated


# --- quantisation ----------------------------------------------------------------------------

def test_quantisation_lsb_and_hand_codes() -> None:
    cfg = GLinkConfig()
    fs = 10.0 * G
    lsb = cfg.lsb_mps2
    assert lsb == 20.0 * G / 4096
    assert mps2_to_mg(lsb) == pytest.approx(4.8828125, rel=1e-14)
    values = np.array([0.0, lsb, 0.49 * lsb, 0.5 * lsb, -0.5 * lsb, -0.51 * lsb, -fs, fs,
                       fs - lsb, -fs - 5.0, fs + 5.0, 3.3 * lsb])
    codes, reading = quantise(values, config=cfg)
    np.testing.assert_array_equal(codes, [2048, 2049, 2048, 2049, 2048, 2047, 0, 4095, 4095, 0,
                                          4095, 2051])
    np.testing.assert_array_equal(reading, -fs + codes * lsb)
    assert reading[0] == 0.0


@given(x=st.floats(-10.0 * G, 10.0 * G - 20.0 * G / 8192, allow_nan=False),
       bits=st.integers(4, 16))
@settings(max_examples=200, deadline=None)
def test_quantisation_error_is_at_most_half_an_lsb(x: float, bits: int) -> None:
    cfg = GLinkConfig(bits=bits)
    if x >= cfg.full_scale_mps2 - cfg.lsb_mps2 / 2:
        return
    code, reading = quantise(np.array([x]), config=cfg)
    assert 0 <= int(code[0]) < (1 << bits)
    assert abs(float(reading[0]) - x) <= cfg.lsb_mps2 / 2 * (1 + 1e-12)


def test_glink_readings_are_the_quantised_clipped_values() -> None:
    rng = np.random.default_rng(5)
    truth = rng.uniform(-12 * G, 12 * G, size=(2000, 3))
    out = glink_batch(truth, config=clean())
    clipped = np.clip(out.accel_analog_mps2, -10 * G, 10 * G)
    fs, lsb = 10 * G, 20 * G / 4096
    want = np.clip(np.floor((clipped + fs) / lsb + 0.5), 0, 4095)
    np.testing.assert_array_equal(out.code, want)
    assert out.accel_mps2.tobytes() == (-fs + want * lsb).tobytes()


@given(values=st.lists(float64_bits(), min_size=1, max_size=40), bits=st.integers(1, 24),
       range_g=st.sampled_from([0.5, 2.0, 10.0]))
def test_quantise_is_the_documented_expression_bit_for_bit(values: list[float], bits: int,
                                                            range_g: float) -> None:
    """quantise's in-place steps give clip(floor((x + FS)/LSB + 0.5), 0, top) and
    −FS + code·LSB exactly, at the rails, ±0.0, ±inf and NaN too."""
    cfg = GLinkConfig(bits=bits, range_g=range_g)
    fs, lsb, top = cfg.full_scale_mps2, cfg.lsb_mps2, (1 << bits) - 1
    x = np.array([*values, fs, -fs, fs - lsb / 2, -fs - lsb / 2])
    with np.errstate(invalid="ignore", over="ignore"):  # NaN, inf: their codes are not defined
        code, reading = quantise(x, config=cfg)
        want = np.clip(np.floor((x + fs) / lsb + 0.5), 0.0, float(top))
        assert reading.tobytes() == (-fs + want * lsb).tobytes()
        finite = np.isfinite(want)
        np.testing.assert_array_equal(code[finite], want[finite].astype(np.int32))


# --- noise -----------------------------------------------------------------------------------

def test_noise_is_the_seeded_sequence_drawn_per_sample_in_order() -> None:
    sigma_mg = 3.0
    cfg = GLinkConfig(anti_alias_hz=None, noise_rms_mg=sigma_mg, seed=42)
    out = glink_batch(np.zeros((2000, 3)), config=cfg)
    draws = np.random.default_rng(42).standard_normal((len(out), 3)) * mg_to_mps2(sigma_mg)
    fs, lsb = 10 * G, 20 * G / 4096
    np.testing.assert_array_equal(out.code, np.floor((draws + fs) / lsb + 0.5).astype(int))


def test_noise_statistics() -> None:
    sigma = mg_to_mps2(1.5)
    cfg = GLinkConfig(anti_alias_hz=None, noise_rms_mg=1.5, bits=24, seed=7)
    truth = np.tile([0.0, 1.0, G], (60_000, 1))
    out = glink_batch(truth, config=cfg)
    resid = out.accel_mps2 - out.accel_analog_mps2
    n = resid.shape[0]
    assert n > 30_000
    np.testing.assert_allclose(resid.std(axis=0), sigma, rtol=0.02)
    assert np.all(np.abs(resid.mean(axis=0)) < 4 * sigma / math.sqrt(n))
    corr = np.asarray(np.corrcoef(resid.T))
    assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 0.03)
    lag1 = np.corrcoef(resid[1:, 0], resid[:-1, 0])[0, 1]
    assert abs(lag1) < 0.03


def test_default_noise_is_documented_1p5_mg_and_zero_is_allowed() -> None:
    assert GLinkConfig().noise_rms_mg == 1.5
    truth = np.tile([0.123, -4.5, G], (3000, 1))
    quiet = glink_batch(truth, config=GLinkConfig(noise_rms_mg=0.0))
    _, expect = quantise(np.clip(quiet.accel_analog_mps2, -10 * G, 10 * G),
                         config=GLinkConfig())
    np.testing.assert_array_equal(quiet.accel_mps2, expect)


def test_seeding_reproducibility_and_reset() -> None:
    truth = np.random.default_rng(0).normal(size=(1500, 3))
    a = glink_batch(truth, config=GLinkConfig(seed=1))
    b = glink_batch(truth, config=GLinkConfig(seed=1))
    c = glink_batch(truth, config=GLinkConfig(seed=2))
    assert_same(a, b)
    assert not np.array_equal(a.accel_mps2, c.accel_mps2)
    glink = GLink(config=GLinkConfig(seed=1))
    glink.step(truth[:700])
    glink.step(truth[700:])
    glink.reset()
    assert glink.n_ticks == 0 and glink.n_samples == 0
    assert_same(glink.step(truth), a)


# --- streaming = batch -----------------------------------------------------------------------

def _stream_truth() -> np.ndarray:
    rng = np.random.default_rng(2024)
    t = np.arange(3000) / 1000.0
    truth = np.stack([14 * G * np.sin(2 * np.pi * 6.85 * t) * np.exp(-t),
                      0.3 * np.sin(2 * np.pi * 40 * t), G + 0.0 * t], axis=1)
    return truth + rng.normal(scale=0.5, size=truth.shape)


STREAM_CFG = GLinkConfig(start_offset_s=0.0037, clock_drift_ppm=123.0, noise_rms_mg=1.5, seed=9)


@pytest.mark.parametrize("sizes", [[1], [7], [100], [3000], [1, 2, 500, 13]])
def test_streaming_equals_batch_bit_identical(sizes: list[int]) -> None:
    truth = _stream_truth()
    batch = glink_batch(truth, config=STREAM_CFG)
    assert batch.saturated.any()  # the saturation path is exercised
    assert_same(run_blocks(truth, STREAM_CFG, sizes), batch)


@given(cuts=st.lists(st.integers(1, 3000), min_size=1, max_size=12))
@settings(max_examples=30, deadline=None)
def test_streaming_equals_batch_for_random_blockings(cuts: list[int]) -> None:
    truth = _stream_truth()
    edges = sorted(set(cuts) | {3000})
    sizes = [b - a for a, b in zip([0, *edges[:-1]], edges, strict=True)]
    glink = GLink(config=STREAM_CFG)
    parts = []
    start = 0
    for n in sizes:
        parts.append(glink.step(truth[start:start + n]))
        start += n
    batch = glink_batch(truth, config=STREAM_CFG)
    assert_same(GLinkSamples.concatenate(parts), batch)
    assert glink.saturation_counts == tuple(int(c) for c in batch.saturated.sum(axis=0))


@given(head=st.integers(0, 400), n=st.integers(1, 600),
       cuts=st.lists(st.integers(0, 600), max_size=8))
@settings(max_examples=60, deadline=None)
def test_one_step_cut_by_emitted_by_is_the_steps_ending_at_those_ticks(
        head: int, n: int, cuts: list[int]) -> None:
    """What the node publishes per run from one step over a callback's ticks: emitted_by's
    counts and saturations at each run's last tick are those of the steps ending there."""
    truth = _stream_truth()[:head + n]
    one, runs = GLink(config=STREAM_CFG), GLink(config=STREAM_CFG)
    one.step(truth[:head])
    runs.step(truth[:head])
    ends = sorted({head + n - 1, *(head + c for c in cuts if c < n)})
    samples = one.step(truth[head:])
    got_n, got_sat = samples.emitted_by(ends)
    # the same array whether any sample saturated (a cumulative sum) or none did (zeros)
    assert (got_sat.shape, got_sat.dtype) == ((len(ends), 3), np.dtype(np.int64))
    n0, sat0 = runs.n_samples, np.array(runs.saturation_counts)
    parts, start = [], head
    for i, end in enumerate(ends):
        parts.append(runs.step(truth[start:end + 1]))
        start = end + 1
        assert int(got_n[i]) == runs.n_samples - n0
        np.testing.assert_array_equal(got_sat[i], np.array(runs.saturation_counts) - sat0)
    assert_same(samples, GLinkSamples.concatenate(parts))
    assert (one.n_samples, one.saturation_counts) == (runs.n_samples, runs.saturation_counts)
    np.testing.assert_array_equal(samples.tick, np.floor(samples.t_true_s * 1000.0) + 1)


@given(good=st.integers(0, 500), bad_at=st.integers(0, 99), value=st.sampled_from(
    [math.nan, math.inf, -math.inf]))
@settings(max_examples=30, deadline=None)
def test_a_refused_block_changes_no_state(good: int, bad_at: int, value: float) -> None:
    """The node relies on it: after a refused block the G-Link goes on as if it had never
    been offered."""
    truth = _stream_truth()
    glink, clean_run = GLink(config=STREAM_CFG), GLink(config=STREAM_CFG)
    first = glink.step(truth[:good])
    assert_same(first, clean_run.step(truth[:good]))
    bad = truth[good:good + 100].copy()
    bad[bad_at, 1] = value
    state = (glink.n_ticks, glink.n_samples, glink.saturation_counts)
    with pytest.raises(GLinkInputError, match=f"ticks {good}…{good + 99}"):
        glink.step(bad)
    assert (glink.n_ticks, glink.n_samples, glink.saturation_counts) == state
    assert_same(glink.step(truth[good:]), clean_run.step(truth[good:]))


def test_sample_instants_function_matches_emitted_instants() -> None:
    out = glink_batch(_stream_truth(), config=STREAM_CFG)
    np.testing.assert_array_equal(sample_instants_s(out.index, config=STREAM_CFG), out.t_true_s)


# --- the sample grid: what a step computed per block, once -----------------------------------

class _PerBlockGLink:
    """The G-Link as it was before the SampleGrid: each step computes its samples' numbers,
    instants, ticks and weights from an arange over its own estimate, and filters with
    scipy's public lfilter (the reference the grid and the kernel call must give the bits
    of)."""

    def __init__(self, cfg: GLinkConfig) -> None:
        self.cfg = cfg
        self.b = self.a = None
        if cfg.anti_alias_enabled:
            assert cfg.anti_alias_hz is not None
            b0, b1, e = anti_alias_coefficients(corner_hz=cfg.anti_alias_hz,
                                                control_rate_hz=cfg.control_rate_hz)
            self.b, self.a = np.array([b0, b1]), np.array([1.0, -e])
        self.n_ticks = self.next_j = 0
        self.zi: np.ndarray | None = None
        self.y_last = np.zeros(3)
        self.rng = np.random.default_rng(cfg.seed)

    def step(self, u: np.ndarray) -> GLinkSamples:
        cfg, fc = self.cfg, self.cfg.control_rate_hz
        if u.shape[0] == 0:
            return GLinkSamples.empty()
        y = u
        if self.b is not None:
            if self.zi is None:
                self.zi = ((1.0 - self.b[0]) * u[0])[None, :]
            y, self.zi = lfilter(self.b, self.a, u, axis=0, zi=self.zi)
        k0 = self.n_ticks
        ext, base = (np.concatenate((self.y_last[None, :], y)), k0 - 1) if k0 else (y, 0)
        self.n_ticks += u.shape[0]
        self.y_last = y[-1].copy()
        k_last = self.n_ticks - 1
        j_end = math.floor((k_last / fc - cfg.start_offset_s) * cfg.true_rate_hz) + 3
        if j_end <= self.next_j:
            return GLinkSamples.empty()
        j = np.arange(self.next_j, j_end, dtype=np.int64)
        t = sample_instants_s(j, config=cfg)
        p = t * fc
        k = np.floor(p)
        m = int(np.searchsorted(k, float(k_last) - 1.0, side="right"))
        if m == 0:
            return GLinkSamples.empty()
        j, t, p, k = j[:m], t[:m], p[:m], k[:m]
        k_int = k.astype(np.int64)
        idx = k_int - base
        analog = ext[idx] + (p - k)[:, None] * (ext[idx + 1] - ext[idx])
        fs = cfg.full_scale_mps2
        sat = np.abs(analog) > fs
        value = np.clip(analog, -fs, fs)
        if cfg.noise_rms_mg > 0.0:
            value = value + cfg.noise_rms_mps2 * self.rng.standard_normal((m, 3))
        code, reading = quantise(value, config=cfg)
        self.next_j += m
        return GLinkSamples(index=j, tick=k_int + 1, t_true_s=t,
                            t_sensor_s=sensor_clock_s(j, config=cfg),
                            accel_analog_mps2=analog, accel_mps2=reading, code=code,
                            saturated=sat)


@given(rate=st.sampled_from(GLINK_SAMPLE_RATES_HZ),
       control_rate=st.sampled_from([250.0, 1000.0, 1234.5]),
       offset=st.floats(0.0, 0.05), ppm=st.floats(-500.0, 500.0),
       corner=st.sampled_from([None, 35.0, 500.0]), noise=st.sampled_from([0.0, 1.5]),
       n=st.integers(0, 900), cuts=st.lists(st.integers(0, 900), max_size=10),
       grid_ticks=st.sampled_from([None, 0, 1, 50, 2000]), seed=st.integers(0, 2**16))
@settings(max_examples=120, deadline=None)
def test_steps_on_the_grid_are_the_per_block_computation_bit_for_bit(
        rate: float, control_rate: float, offset: float, ppm: float, corner: float | None,
        noise: float, n: int, cuts: list[int], grid_ticks: int | None, seed: int) -> None:
    """Any blocking, a grid made ahead for any length (or grown by the steps), every field
    and the saturation counts as the per-block computation gives them."""
    cfg = GLinkConfig(sample_rate_hz=rate, control_rate_hz=control_rate, start_offset_s=offset,
                      clock_drift_ppm=ppm, anti_alias_hz=corner, noise_rms_mg=noise,
                      range_g=2.0, seed=seed)
    rng = np.random.default_rng(seed)
    truth = rng.normal(scale=15.0, size=(n, 3))
    glink, reference = GLink(config=cfg), _PerBlockGLink(cfg)
    if grid_ticks is not None:
        grid = glink.sample_grid(grid_ticks)
        assert len(grid) >= samples_until(grid_ticks, config=cfg)
    edges = sorted({0, n, *(c for c in cuts if c < n)})
    for a, b in itertools.pairwise(edges):
        assert_same(glink.step(truth[a:b]), reference.step(truth[a:b]))
    assert glink.n_samples == reference.next_j


@given(rate=st.sampled_from(GLINK_SAMPLE_RATES_HZ), offset=st.floats(0.0, 0.05),
       ppm=st.floats(-500.0, 500.0), n=st.integers(0, 3000), longer=st.integers(0, 3000))
@settings(max_examples=60, deadline=None)
def test_sample_grid_is_the_elementwise_formulas_and_bounds_the_samples(
        rate: float, offset: float, ppm: float, n: int, longer: int) -> None:
    cfg = clean(sample_rate_hz=rate, start_offset_s=offset, clock_drift_ppm=ppm)
    stop = samples_until(n, config=cfg)
    grid = SampleGrid.of(stop, config=cfg)
    j = np.arange(stop, dtype=np.int64)
    t = sample_instants_s(j, config=cfg)
    k = np.floor(t * cfg.control_rate_hz)
    for got, want in ((grid.index, j), (grid.t_true_s, t), (grid.floor_tick, k),
                      (grid.t_sensor_s, sensor_clock_s(j, config=cfg)),
                      (grid.base_tick, k.astype(np.int64)),
                      (grid.weight[:, 0], t * cfg.control_rate_hz - k),
                      (grid.tick, k.astype(np.int64) + 1)):
        assert got.tobytes() == want.tobytes()
        assert not got.flags.writeable
    # a longer grid has this one as its prefix (elementwise: the length changes no bits)
    long = SampleGrid.of(stop + longer, config=cfg)
    assert long.t_true_s[:stop].tobytes() == grid.t_true_s.tobytes()
    assert long.weight[:stop].tobytes() == grid.weight.tobytes()
    # every sample of n ticks is numbered below the bound
    assert len(glink_batch(np.zeros((n, 3)), config=cfg)) <= stop
