"""Butterworth low-pass of the post-processing (SPEC §1: 2nd order, 30 Hz cut-off).

Two forms of the same design (``scipy.signal.butter(..., output="sos")``, i.e.
the bilinear transform with pre-warping, so |H(f_c)| = 1/√2 exactly):

- ``CausalButterworth``: a streaming filter whose state is carried across
  blocks; with the default zero initial state it equals
  ``scipy.signal.sosfilt`` on the whole record (bit-identical in practice).
  ``initial="steady"`` starts in steady state at the first sample instead
  (equals ``sosfilt`` with ``zi = sosfilt_zi(sos) · x[0]``), which avoids a
  start-up transient on an axis that reads 1 g at rest.
- ``zero_phase_lowpass``: the offline forward-backward form applied to a
  recording (``scipy.signal.sosfiltfilt``): zero phase, magnitude |H|², so
  −6 dB at the cut-off. Padding choice: scipy's default odd (point-symmetric)
  extension about each end value, ``padlen = 3·(2·n_sections + 1)`` samples
  (9 for order 2), with the filter started in steady state at the padded edge.
  Odd extension keeps value and slope continuous at the record ends, so the
  end of the residual window (which is the end of the record) gets no step
  transient; it is what MATLAB's ``filtfilt`` does too (6 samples there).
  Both ``padtype`` and ``padlen`` are configurable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.signal import butter, sosfilt_zi, sosfiltfilt

from mbc_daq.core.iir_kernels import sos_state_layout, sosfilt_rows

FloatArray = npt.NDArray[np.float64]

POSTPROCESS_CUTOFF_HZ = 30.0
"""Cut-off of the recording's low-pass (SPEC §1)."""

POSTPROCESS_ORDER = 2
"""Order of the recording's low-pass (SPEC §1)."""

_MAX_ORDER = 12


class FilterConfigError(ValueError):
    """A filter design or call parameter is outside its allowed range."""


@dataclass(frozen=True)
class ButterworthDesign:
    """A digital Butterworth low-pass at a given sample rate."""

    sample_rate_hz: float
    cutoff_hz: float = POSTPROCESS_CUTOFF_HZ
    order: int = POSTPROCESS_ORDER
    _sos: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        fs = float(self.sample_rate_hz)
        if not (math.isfinite(fs) and fs > 0.0):
            raise FilterConfigError(f"sample_rate_hz = {self.sample_rate_hz!r} must be > 0 Hz")
        fc = float(self.cutoff_hz)
        if not (math.isfinite(fc) and 0.0 < fc < fs / 2.0):
            raise FilterConfigError(
                f"cutoff_hz = {self.cutoff_hz!r} must be in (0, {fs / 2.0:g}) Hz "
                f"(below Nyquist of sample_rate_hz = {fs:g})")
        if isinstance(self.order, bool) or not isinstance(self.order, int) or not (
                1 <= self.order <= _MAX_ORDER):
            raise FilterConfigError(f"order = {self.order!r} must be an integer in "
                                    f"[1, {_MAX_ORDER}]")
        sos = np.asarray(butter(self.order, fc, btype="low", fs=fs, output="sos"),
                         dtype=np.float64)
        sos.setflags(write=False)
        object.__setattr__(self, "_sos", sos)

    @property
    def sos(self) -> FloatArray:
        """Second-order sections (a fresh, writable copy: scipy needs writable buffers)."""
        return self._sos.copy()

    @property
    def n_sections(self) -> int:
        return int(self._sos.shape[0])

    @property
    def default_padlen(self) -> int:
        """scipy's sosfiltfilt default: 3·(2·n_sections + 1) (no trivial sections here)."""
        return 3 * (2 * self.n_sections + 1)


InitialState = Literal["zero", "steady"]


class CausalButterworth:
    """Streaming causal low-pass along axis 0 of (n,) or (n, channels) blocks."""

    def __init__(self, *, design: ButterworthDesign, initial: InitialState = "zero") -> None:
        if initial not in ("zero", "steady"):
            raise FilterConfigError(f"initial = {initial!r} must be 'zero' or 'steady'")
        self._design = design
        self._initial: InitialState = initial
        self._sos = design.sos  # the kernel's writable buffer, once
        self.reset()

    def reset(self) -> None:
        """Forget all state; the next block is treated as the start of a record."""
        self._zi: FloatArray | None = None
        self._channel_shape: tuple[int, ...] | None = None

    @property
    def design(self) -> ButterworthDesign:
        return self._design

    def step(self, block: npt.ArrayLike) -> FloatArray:
        """Filter the next samples; returns an array of the block's shape."""
        x = np.asarray(block, dtype=np.float64)
        if x.ndim not in (1, 2):
            raise FilterConfigError(
                f"block has shape {x.shape}; expected (n,) or (n, channels)")
        if self._channel_shape is not None and x.shape[1:] != self._channel_shape:
            raise FilterConfigError(
                f"block has channel shape {x.shape[1:]}, but this filter was started with "
                f"{self._channel_shape}; call reset() to change it")
        if x.shape[0] == 0:
            return x.copy()
        if self._zi is None:
            self._channel_shape = x.shape[1:]
            zi0 = sosfilt_zi(self._sos)  # (n_sections, 2), unit-input steady state
            if x.ndim == 2:
                zi0 = zi0[:, :, None] * np.ones(x.shape[1])
            zi = zi0 * x[0] if self._initial == "steady" else np.zeros_like(zi0)
            self._zi = sos_state_layout(zi)
        # sosfilt(sos, x, axis=0, zi=...) without its wrapper: the state stays in the
        # kernel's layout from block to block
        return sosfilt_rows(self._sos, x, self._zi)


def causal_lowpass(x: npt.ArrayLike, *, design: ButterworthDesign,
                   initial: InitialState = "zero") -> FloatArray:
    """Batch form of CausalButterworth over a whole record."""
    return CausalButterworth(design=design, initial=initial).step(x)


PadType = Literal["odd", "even", "constant"] | None


def zero_phase_lowpass(x: npt.ArrayLike, *, design: ButterworthDesign,
                       padtype: PadType = "odd", padlen: int | None = None) -> FloatArray:
    """Forward-backward (zero-phase) filtering of a whole record along axis 0.

    Raises FilterConfigError if the record is not longer than the padding.
    """
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim not in (1, 2):
        raise FilterConfigError(f"x has shape {arr.shape}; expected (n,) or (n, channels)")
    n_pad = design.default_padlen if padlen is None else padlen
    if padtype is not None and (isinstance(n_pad, bool) or n_pad < 0):
        raise FilterConfigError(f"padlen = {padlen!r} must be ≥ 0")
    if padtype is not None and arr.shape[0] <= n_pad:
        raise FilterConfigError(
            f"record has {arr.shape[0]} samples; zero-phase filtering with padlen = {n_pad} "
            f"needs more than {n_pad}")
    y = sosfiltfilt(design.sos, arr, axis=0, padtype=padtype,
                    padlen=n_pad if padtype is not None else None)
    out: FloatArray = np.asarray(y, dtype=np.float64)
    return out
