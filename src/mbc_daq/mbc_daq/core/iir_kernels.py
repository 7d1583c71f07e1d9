"""scipy's IIR filter kernels called without their public wrappers, for streaming filters.

``scipy.signal.sosfilt`` and ``lfilter`` validate their arguments through the array-API
layer, move and reshape axes and copy the state on every call: for the G-Link's blocks of
≈ 120 samples × 3 axes that costs several times the filtering itself. A streaming filter
checks its arguments once and keeps its state in the kernel's own layout, so it can call the
kernel the wrapper ends in — the same compiled routine on the same values, so the same bits.

These are scipy's private modules (``scipy.signal._sosfilt``, ``scipy.signal._sigtools``):
scipy is pinned in requirements/runtime.txt, and tests/mbc_daq/test_iir_kernels.py checks
both functions against the public ones bit for bit (NaN, ±inf, ±0.0, subnormals included),
so an upgrade that changes them fails there.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.signal._sigtools import _linear_filter
from scipy.signal._sosfilt import _sosfilt

FloatArray = npt.NDArray[np.float64]


def sos_state_layout(zi: FloatArray) -> FloatArray:
    """sosfilt's ``zi`` for axis 0 — (n_sections, 2) for (n,) blocks or (n_sections, 2,
    channels) for (n, channels) — as ``sosfilt_rows`` keeps it: (channels, n_sections, 2),
    C-contiguous, a copy (1 channel for (n,) blocks)."""
    z = np.asarray(zi, dtype=np.float64)
    state = np.moveaxis(z, (0, 1), (-2, -1))
    return np.array(state.reshape(-1, z.shape[0], 2), dtype=np.float64, order="C")


def sosfilt_rows(sos: FloatArray, x: FloatArray, state: FloatArray) -> FloatArray:
    """``sosfilt(sos, x, axis=0, zi=...)``'s output for an (n,) or (n, channels) float64 block
    (n ≥ 1: sosfilt refuses an empty one),
    its final state written over ``state`` (``sos_state_layout``'s layout).

    ``sos``: (n_sections, 6) float64, C-contiguous and writable (the kernel's buffer type)."""
    rows = np.array(x.T if x.ndim == 2 else x[None, :], dtype=np.float64, order="C")
    _sosfilt(sos, rows, state)  # filters rows (one per channel) and state in place
    out: FloatArray = rows.T if x.ndim == 2 else rows[0]
    return out


def lfilter_axis0(b: FloatArray, a: FloatArray, x: FloatArray, zi: FloatArray
                  ) -> tuple[FloatArray, FloatArray]:
    """``lfilter(b, a, x, axis=0, zi=zi)`` for float64 1-D ``b`` and ``a`` with len(a) > 1
    (the recursive path) and ``zi`` of x's shape with ``max(len(a), len(b)) − 1`` rows:
    (y, zf)."""
    y, zf = _linear_filter(b, a, x, 0, zi)
    return y, zf
