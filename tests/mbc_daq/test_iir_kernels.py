"""scipy's filter kernels without their wrappers give the public functions' bits: sosfilt_rows
= sosfilt(..., axis=0, zi=...) and lfilter_axis0 = lfilter(..., axis=0, zi=...), outputs and
final states, on drawn blocks with NaN payloads, ±inf, ±0.0, subnormals and huge values."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import butter, lfilter, sosfilt

from mbc_daq.core.iir_kernels import lfilter_axis0, sos_state_layout, sosfilt_rows
from tests.strategies import float64_bits, float64_specials, with_specials


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def _block(n: int, channels: int | None, seed: int,
           specials: list[tuple[int, float]]) -> np.ndarray:
    return with_specials(np.random.default_rng(seed).normal(
        scale=10.0, size=(n,) if channels is None else (n, channels)), specials)


_SPECIALS = float64_specials(max_size=6)


@given(order=st.integers(1, 12), cutoff=st.floats(0.01, 0.99), n=st.integers(1, 300),
       channels=st.sampled_from([None, 1, 3]), seed=st.integers(0, 2**16),
       specials=_SPECIALS, zi_specials=_SPECIALS, transposed=st.booleans())
@settings(max_examples=150, deadline=None)
def test_sosfilt_rows_is_sosfilt(order: int, cutoff: float, n: int, channels: int | None,
                                 seed: int, specials: list[tuple[int, float]],
                                 zi_specials: list[tuple[int, float]],
                                 transposed: bool) -> None:
    sos = np.asarray(butter(order, cutoff, output="sos"), dtype=np.float64)
    x = _block(n, channels, seed, specials)
    if transposed and channels is not None:
        x = np.asfortranarray(x)  # a block that is not C-contiguous
    zi_shape = (sos.shape[0], 2) if channels is None else (sos.shape[0], 2, channels)
    zi = _block(int(np.prod(zi_shape)), None, seed + 1, zi_specials).reshape(zi_shape)
    want, want_zf = sosfilt(sos, x, axis=0, zi=zi)
    state = sos_state_layout(zi)
    got = sosfilt_rows(sos, x, state)
    assert got.shape == x.shape
    assert _bits(got) == _bits(want)
    assert _bits(state) == _bits(sos_state_layout(want_zf))


def test_sos_state_layout_is_one_row_per_channel() -> None:
    zi = np.arange(12.0).reshape(2, 2, 3)  # (sections, 2, channels)
    state = sos_state_layout(zi)
    assert state.shape == (3, 2, 2) and state.flags.c_contiguous
    assert state[1, 0, 1] == zi[0, 1, 1] and state[2, 1, 0] == zi[1, 0, 2]
    assert sos_state_layout(zi[:, :, 0]).shape == (1, 2, 2)
    state[0, 0, 0] = -1.0
    assert zi[0, 0, 0] == 0.0  # a copy


@given(b=st.lists(float64_bits(), min_size=1, max_size=3),
       a=st.lists(float64_bits(), min_size=2, max_size=3).filter(lambda a: a[0] != 0.0),
       n=st.integers(1, 300), channels=st.sampled_from([1, 3]), seed=st.integers(0, 2**16),
       specials=_SPECIALS, zi_specials=_SPECIALS)
@settings(max_examples=150, deadline=None)
def test_lfilter_axis0_is_lfilter(b: list[float], a: list[float], n: int, channels: int,
                                  seed: int, specials: list[tuple[int, float]],
                                  zi_specials: list[tuple[int, float]]) -> None:
    bb, aa = np.array(b), np.array(a)
    x = _block(n, channels, seed, specials)
    taps = max(len(a), len(b)) - 1
    zi = _block(taps * channels, None, seed + 1, zi_specials).reshape(taps, channels)
    with np.errstate(all="ignore"):
        want, want_zf = lfilter(bb, aa, x, axis=0, zi=zi)
        got, got_zf = lfilter_axis0(bb, aa, x, zi)
    assert _bits(got) == _bits(want)
    assert _bits(got_zf) == _bits(want_zf)


def test_lfilter_axis0_of_the_glinks_pole() -> None:
    """The G-Link's anti-aliasing stage: b = (b0, b1), a = (1, −e), a steady start."""
    b, a = np.array([0.2, 0.3]), np.array([1.0, -0.5])
    x = np.random.default_rng(0).normal(size=(400, 3))
    zi = ((1.0 - b[0]) * x[0])[None, :]
    want, want_zf = lfilter(b, a, x, axis=0, zi=zi)
    y1, z1 = lfilter_axis0(b, a, x[:150], zi)
    y2, z2 = lfilter_axis0(b, a, x[150:], z1)
    assert _bits(np.concatenate([y1, y2])) == _bits(want)
    assert _bits(z2) == _bits(want_zf)
