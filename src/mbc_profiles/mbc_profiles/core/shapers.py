"""Input shapers (SPEC §7): impulse sequences for a design frequency and damping ratio.

A shaper is a sequence of impulses (amplitudes A_i ≥ 0 summing to 1, at times t_i ≥ 0,
t_0 = 0). Convolving a base velocity profile with it (:class:`ShapedProfile`) gives
ω(t) = Σ A_i ω_base(t − t_i): the same area θ_m, longer by the shaper's duration t_n, and a
residual vibration of a mode (f, ζ) reduced by the factor :func:`residual_vibration`.

The shapers, for a design frequency f and damping ratio ζ, with the damped period
T_d = 1 / (f √(1 − ζ²)) and K = exp(−ζπ / √(1 − ζ²)):

* **ZV** (Singer & Seering 1990, "Preshaping command inputs to reduce system vibration",
  J. Dyn. Sys. Meas. Control 112): [1, K] / (1 + K) at [0, T_d/2]; zero vibration at (f, ζ).
* **ZVD** (same paper, the derivative constraint too): [1, 2K, K²] / (1 + K)² at
  [0, T_d/2, T_d].
* **MZV** (the "modified ZV" of Klipper's input-shaper documentation and
  ``klippy/extras/shaper_defs.py``): three impulses at [0, 3/8, 3/4] T_d, amplitudes
  [1 − 1/√2, (√2 − 1) K', (1 − 1/√2) K'²] normalised, K' = exp(−¾ ζπ / √(1 − ζ²)); zero
  vibration at (f, ζ), shorter than ZVD (¾ T_d) and less robust.
* **EI** (extra-insensitive; Singhose, Seering & Singer 1994, "Residual vibration reduction
  using vector diagrams to generate shaped inputs", J. Mech. Design 116): three impulses at
  [0, t₂, T_d]; the vibration at (f, ζ) is the tolerance V (not zero) with zero slope, so
  the band below V is much wider. Default V = 5 %. Amplitudes and t₂ for a damped mode are
  curve fits in V and ζ.
* **2-hump and 3-hump EI** (Singhose, Porter, Tuttle & Seering 1997, "Vibration reduction
  using multi-hump input shapers", J. Dyn. Sys. Meas. Control 119; V = 5 %): four and five
  impulses over 1.5 T and 2 T (T = 1/f), amplitudes and times as cubic curve fits in ζ.

The curve-fit coefficients (EI, 2-hump, 3-hump) are those tabulated in Klipper's
``klippy/extras/shaper_defs.py``, the most widely run implementation; the tests check each
shaper against what it promises (zero or V residual vibration at the design mode, published
undamped amplitudes, the ordering of their insensitivity), not against those numbers.

Every formula is a short function below, :data:`SHAPERS` the registry by name. Each checks
the damping range over which its formula holds (the EI curve fits are polynomials fitted over
a limited range; outside it the vibration bound no longer holds, so such a ζ is refused, not
extrapolated).

Arguments outside their range raise :class:`ShaperArgumentError`, whose message names the
argument and the range; a sweep turns that into an infeasible design with that reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mbc_profiles.core.profiles import Feasibility, FloatArray, ProfileDesign

DEFAULT_EI_TOLERANCE = 0.05
EI_TOLERANCE_RANGE = (0.0, 0.2)


class ShaperArgumentError(ValueError):
    """A shaper's frequency, damping ratio or tolerance is outside its range."""


@dataclass(frozen=True)
class Shaper:
    """Impulses of one input shaper: amplitudes (sum 1) at times from 0, seconds."""

    name: str
    amplitudes: tuple[float, ...]
    times_s: tuple[float, ...]
    f_hz: float
    zeta: float

    @property
    def duration_s(self) -> float:
        """t_n: the time of the last impulse, by which the shaped profile is longer."""
        return self.times_s[-1]


def _normalised(name: str, amplitudes: Sequence[float], times_s: Sequence[float], *,
                f_hz: float, zeta: float) -> Shaper:
    total = math.fsum(amplitudes)
    return Shaper(name=name, amplitudes=tuple(a / total for a in amplitudes),
                  times_s=tuple(float(t) for t in times_s), f_hz=f_hz, zeta=zeta)


def _check(name: str, f_hz: float, zeta: float, max_zeta: float) -> None:
    if not (math.isfinite(f_hz) and f_hz > 0.0):
        raise ShaperArgumentError(f"{name}: f_hz = {f_hz!r}; give a frequency > 0 Hz")
    if not (math.isfinite(zeta) and 0.0 <= zeta < max_zeta):
        raise ShaperArgumentError(
            f"{name}: damping ratio zeta = {zeta!r} is outside [0, {max_zeta:g}), the range "
            f"over which the {name} formula holds")


def damped_period_s(f_hz: float, zeta: float) -> float:
    """T_d = 1 / (f √(1 − ζ²)): the damped period of the mode the shaper is designed for."""
    return 1.0 / (f_hz * math.sqrt(1.0 - zeta * zeta))


def decay_per_half_period(zeta: float, *, fraction: float = 1.0) -> float:
    """K = exp(−fraction · ζπ / √(1 − ζ²)): the decay of the mode over fraction · T_d/2."""
    return math.exp(-fraction * zeta * math.pi / math.sqrt(1.0 - zeta * zeta))


def zv(f_hz: float, zeta: float) -> Shaper:
    """ZV: [1, K] / (1 + K) at [0, T_d/2]."""
    _check("ZV", f_hz, zeta, 1.0)
    k = decay_per_half_period(zeta)
    return _normalised("ZV", [1.0, k], [0.0, 0.5 * damped_period_s(f_hz, zeta)],
                       f_hz=f_hz, zeta=zeta)


def zvd(f_hz: float, zeta: float) -> Shaper:
    """ZVD: [1, 2K, K²] / (1 + K)² at [0, T_d/2, T_d]."""
    _check("ZVD", f_hz, zeta, 1.0)
    k = decay_per_half_period(zeta)
    t_d = damped_period_s(f_hz, zeta)
    return _normalised("ZVD", [1.0, 2.0 * k, k * k], [0.0, 0.5 * t_d, t_d],
                       f_hz=f_hz, zeta=zeta)


def mzv(f_hz: float, zeta: float) -> Shaper:
    """MZV: [1 − 1/√2, (√2 − 1) K', (1 − 1/√2) K'²] at [0, 3/8, 3/4] T_d, K' = K^(3/4)."""
    _check("MZV", f_hz, zeta, 1.0)
    k = decay_per_half_period(zeta, fraction=0.75)
    t_d = damped_period_s(f_hz, zeta)
    outer = 1.0 - 1.0 / math.sqrt(2.0)
    return _normalised("MZV", [outer, (math.sqrt(2.0) - 1.0) * k, outer * k * k],
                       [0.0, 0.375 * t_d, 0.75 * t_d], f_hz=f_hz, zeta=zeta)


def ei(f_hz: float, zeta: float, *, tolerance: float = DEFAULT_EI_TOLERANCE) -> Shaper:
    """EI with vibration tolerance V: the damped curve fits of Singhose et al. (1997)."""
    _check("EI", f_hz, zeta, 0.4)
    low, high = EI_TOLERANCE_RANGE
    if not (math.isfinite(tolerance) and low < tolerance <= high):
        raise ShaperArgumentError(
            f"EI: tolerance = {tolerance!r} is outside ({low:g}, {high:g}]: give the "
            "residual vibration allowed at the design frequency as a fraction (0.05 = 5 %)")
    v, z = tolerance, zeta
    a1 = (0.24968 + 0.24961 * v) + (0.80008 + 1.23328 * v) * z + (0.49599 + 3.17316 * v) * z * z
    a3 = (0.25149 + 0.21474 * v) + (-0.83249 + 1.41498 * v) * z + (0.85181 - 4.90094 * v) * z * z
    t2 = (0.4999 + (0.46159 + 8.57843 * v) * v * z + (4.26169 - 108.644 * v) * v * z * z
          + (1.75601 + 336.989 * v) * v * z ** 3)
    t_d = damped_period_s(f_hz, zeta)
    return _normalised("EI", [a1, 1.0 - a1 - a3, a3], [0.0, t2 * t_d, t_d],
                       f_hz=f_hz, zeta=zeta)


# Multi-hump EI (V = 5 %): impulse i's amplitude and time (in periods T = 1/f) as cubic
# polynomials c0 + c1 ζ + c2 ζ² + c3 ζ³; rows are impulses, columns c0…c3.
_TWO_HUMP_TIMES = ((0.0, 0.0, 0.0, 0.0),
                   (0.49890, 0.16270, -0.54262, 6.16180),
                   (0.99748, 0.18382, -1.58270, 8.17120),
                   (1.49920, -0.09297, -0.28338, 1.85710))
_TWO_HUMP_AMPLITUDES = ((0.16054, 0.76699, 2.26560, -1.22750),
                        (0.33911, 0.45081, -2.58080, 1.73650),
                        (0.34089, -0.61533, -0.68765, 0.42261),
                        (0.15997, -0.60246, 1.00280, -0.93145))
_THREE_HUMP_TIMES = ((0.0, 0.0, 0.0, 0.0),
                     (0.49974, 0.23834, 0.44559, 12.4720),
                     (0.99849, 0.29808, -2.36460, 23.3990),
                     (1.49870, 0.10306, -2.01390, 17.0320),
                     (1.99960, -0.28231, 0.61536, 5.40450))
_THREE_HUMP_AMPLITUDES = ((0.11275, 0.76632, 3.29160, -1.44380),
                          (0.23698, 0.61164, -2.57850, 4.85220),
                          (0.30008, -0.19062, -2.14560, 0.13744),
                          (0.23775, -0.73297, 0.46885, -2.08650),
                          (0.11244, -0.45439, 0.96382, -1.46000))


def _cubic(coefficients: Sequence[float], zeta: float) -> float:
    c0, c1, c2, c3 = coefficients
    return c0 + zeta * (c1 + zeta * (c2 + zeta * c3))


def _multi_hump(name: str, f_hz: float, zeta: float, max_zeta: float,
                times: Sequence[Sequence[float]], amplitudes: Sequence[Sequence[float]]
                ) -> Shaper:
    _check(name, f_hz, zeta, max_zeta)
    period = 1.0 / f_hz
    return _normalised(name, [_cubic(row, zeta) for row in amplitudes],
                       [_cubic(row, zeta) * period for row in times], f_hz=f_hz, zeta=zeta)


def two_hump_ei(f_hz: float, zeta: float) -> Shaper:
    """2-hump EI (V = 5 %): four impulses over ≈ 1.5 periods."""
    return _multi_hump("2-hump EI", f_hz, zeta, 0.3, _TWO_HUMP_TIMES, _TWO_HUMP_AMPLITUDES)


def three_hump_ei(f_hz: float, zeta: float) -> Shaper:
    """3-hump EI (V = 5 %): five impulses over ≈ 2 periods."""
    return _multi_hump("3-hump EI", f_hz, zeta, 0.2, _THREE_HUMP_TIMES,
                       _THREE_HUMP_AMPLITUDES)


ShaperFormula = Callable[[float, float], Shaper]

# The registry, by the name used in trial ids and parameters.
SHAPERS: dict[str, ShaperFormula] = {
    "ZV": zv,
    "ZVD": zvd,
    "MZV": mzv,
    "EI": ei,
    "EI2": two_hump_ei,
    "EI3": three_hump_ei,
}


def residual_vibration_curve(shaper: Shaper, f_hz: ArrayLike, *, zeta: float) -> FloatArray:
    """Residual vibration of modes (f, ζ) after the shaper, relative to one unit impulse.

    V = e^(−ζω t_n) √((Σ A_i e^(ζω t_i) cos(ω_d t_i))² + (Σ A_i e^(ζω t_i) sin(ω_d t_i))²),
    ω = 2πf, ω_d = ω √(1 − ζ²) (Singer & Seering 1990): 0 = none left, 1 = as without
    shaping. Vectorised over f_hz.
    """
    omega = 2.0 * math.pi * np.asarray(f_hz, dtype=np.float64)[..., np.newaxis]
    omega_d = omega * math.sqrt(1.0 - zeta * zeta)
    t = np.asarray(shaper.times_s)
    weighted = np.asarray(shaper.amplitudes) * np.exp(zeta * omega * (t - shaper.duration_s))
    return np.asarray(np.hypot(np.sum(weighted * np.cos(omega_d * t), axis=-1),
                               np.sum(weighted * np.sin(omega_d * t), axis=-1)),
                      dtype=np.float64)


def residual_vibration(shaper: Shaper, *, f_hz: float, zeta: float) -> float:
    """:func:`residual_vibration_curve` at one frequency."""
    return float(residual_vibration_curve(shaper, f_hz, zeta=zeta))


@dataclass(frozen=True)
class ShapedProfile:
    """A base profile convolved with a shaper: ω(t) = Σ A_i ω_base(t − t_i).

    The base profile's own t_m is the task's t_m minus the shaper's duration, so the shaped
    profile ends at the task's t_m; its area is the base's θ_m because Σ A_i = 1.
    """

    base: ProfileDesign
    shaper: Shaper

    @property
    def t_m_s(self) -> float:
        return self.base.t_m_s + self.shaper.duration_s

    @property
    def theta_m_rad(self) -> float:
        return self.base.theta_m_rad

    @property
    def feasibility(self) -> Feasibility:
        return self.base.feasibility

    @property
    def feasible(self) -> bool:
        return self.base.feasible

    def _breakpoints(self) -> FloatArray:
        """Where a segment of ω starts: the base trapezoid's breakpoints after each impulse."""
        b = self.base
        own = np.array([0.0, b.t_a_s, b.t_a_s + b.t_c_s, b.t_m_s])
        return np.asarray((own[None, :] + np.asarray(self.shaper.times_s)[:, None]).ravel(),
                          dtype=np.float64)

    @property
    def omega_max_radps(self) -> float:
        """ω is piecewise linear (a sum of shifted trapezoids): it peaks at a breakpoint."""
        omega = self.omega_radps(self._breakpoints())
        return float(omega[np.argmax(np.abs(omega))])

    @property
    def peak_abs_alpha_radps2(self) -> float:
        """α is constant between breakpoints: its values are those at the midpoints (not at
        the breakpoints themselves, where t − t_i can round to either side of the base's)."""
        knots = np.unique(self._breakpoints())
        return float(np.max(np.abs(self.alpha_radps2(0.5 * (knots[1:] + knots[:-1])))))

    def _sum(self, evaluate: Callable[[ArrayLike], FloatArray], t_s: ArrayLike) -> FloatArray:
        t = np.asarray(t_s, dtype=np.float64)
        out = np.zeros_like(t)
        for amplitude, delay in zip(self.shaper.amplitudes, self.shaper.times_s, strict=True):
            out += amplitude * evaluate(t - delay)
        return out

    def omega_radps(self, t_s: ArrayLike) -> FloatArray:
        """Joint speed ω(t), rad/s."""
        return self._sum(self.base.omega_radps, t_s)

    def theta_rad(self, t_s: ArrayLike) -> FloatArray:
        """Joint angle θ(t), rad (0 before 0, θ_m from t_m on up to rounding)."""
        return self._sum(self.base.theta_rad, t_s)

    def alpha_radps2(self, t_s: ArrayLike) -> FloatArray:
        """Joint acceleration α(t), rad/s², right-continuous."""
        return self._sum(self.base.alpha_radps2, t_s)
