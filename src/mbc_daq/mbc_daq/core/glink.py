"""G-Link triaxial accelerometer model (SPEC §1 sensor row, issue 3 item 4).

(One module of a little over 400 lines: the sensor's signal chain is one model whose stages'
order is the physics, so it is read top to bottom in one place.)

The G-Link samples the plant's sensor-point specific force on its *own* clock.
The plant delivers that truth at the control ticks ``t_k = k / f_c``; the
sensor's j-th sample lies at a true (aligned PC) instant

    t_j = start_offset_s + j / (f_s · (1 + clock_drift_ppm · 1e-6))

and carries the sensor-clock time ``τ_j = j / f_s``.

Drift sign convention: ``clock_drift_ppm > 0`` means the sensor's oscillator
runs *fast*: over a PC interval T it produces ``T · f_s · (1 + ppm·1e-6)``
samples, and its clock reads ``τ = (t − start_offset_s) · (1 + ppm·1e-6)``,
i.e. it runs ahead of PC time. ``start_offset_s`` is the PC instant of the
sensor's first sample (τ = 0); it must be ≥ 0 because the truth stream starts
at tick 0.

Signal chain per sample, in this order (each stage documented where it is done):

1. anti-aliasing: a single real pole (not published; default 500 Hz,
   ``anti_alias_hz=None`` or 0 switches it off) applied to the truth stream,
   discretised *exactly* on the tick grid for an input that is linear between
   ticks (first-order hold). That hold is the same assumption the next stage
   makes, so a ramp input gives the analytic first-order ramp response at
   every tick to rounding. The filter starts in steady state at the first
   tick's value (no spurious 1 g transient on the vertical axis).
2. interpolation: the filtered value at ``t_j`` is interpolated linearly
   between the bracketing ticks ``k = floor(t_j · f_c)`` and ``k + 1``. The
   plant's state exists only at ticks; linear interpolation is exact for
   linear inputs, needs only one tick of look-ahead (so streaming is causal)
   and its error, ``h²/8 · |a''|``, is below 3e-4 relative for the ≤ 7 Hz
   first mode at 1 kHz. A sample is emitted only once tick ``k + 1`` has
   arrived (for ``t_j`` exactly on tick k this is still tick k + 1).
3. saturation: each axis is clipped to ±range_g·g (g = STANDARD_GRAVITY_MPS2).
   A sample-axis counts as saturated when the clip changes its value, i.e.
   ``|a| > range_g·g`` strictly; exactly ±10 g is in range.
4. white noise: Gaussian, ``noise_rms_mg`` per axis (default 1.5 mg, the middle
   of SPEC's 1–2 mg; comparable to the 12-bit quantisation noise LSB/√12 ≈
   1.41 mg). Drawn from ``numpy.random.default_rng(seed)`` per sample in order
   (x, y, z of sample 0, then sample 1, ...), so any blocking gives the same
   sequence. ``noise_rms_mg = 0`` draws nothing.
5. quantisation: ``bits`` (default 12) over ±range_g·g, mid-tread:
   ``LSB = 2·FS / 2**bits`` (4.883 mg), ``code = floor((a + FS)/LSB + 0.5)``
   (halves round up) clipped to ``[0, 2**bits − 1]``, reading
   ``−FS + code·LSB``. So code 2048 reads exactly 0, code 0 reads −10 g and
   the top code 4095 reads +10 g − 1 LSB (like the myRIO's analog output).
   Noise that pushes a reading past the rails clips in the code range but is
   *not* counted as saturation (the count is about the physical input).

Every stage is element-wise per sample index or a recursion carried across
blocks, so ``step`` over any blocking is bit-identical to one batch call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mbc_daq.core.iir_kernels import lfilter_axis0
from mbc_plant.core.constants import STANDARD_GRAVITY_MPS2
from mbc_plant.core.rig import Rig

FloatArray = npt.NDArray[np.float64]

GLINK_SAMPLE_RATES_HZ: tuple[float, ...] = (50.0, 100.0, 256.0, 512.0, 617.0)
"""The G-Link's selectable streaming rates (SPEC §1)."""

DEFAULT_SAMPLE_RATE_HZ = 617.0
"""The rate the rig used (a legacy streaming rate of the node, SPEC §1)."""

DEFAULT_RANGE_G = 10.0
"""Full scale ±10 g (SPEC §1)."""

DEFAULT_ADC_BITS = 12
"""ADC resolution (SPEC §1)."""

DEFAULT_ANTI_ALIAS_HZ = 500.0
"""Assumed single-pole anti-aliasing corner (not published, SPEC §1)."""

DEFAULT_NOISE_RMS_MG = 1.5
"""Assumed white-noise floor per axis, mg rms (SPEC §1 suggests 1–2 mg)."""

N_AXES = 3
"""x = bending/tangential, y = toward the joint, z = up."""

_DEFAULT_CONTROL_RATE_HZ = Rig().control_rate_hz
_MAX_DRIFT_PPM = 1.0e4


class GLinkConfigError(ValueError):
    """A G-Link configuration value is outside its allowed range or set."""


class GLinkInputError(ValueError):
    """A block handed to the G-Link has the wrong shape or non-finite values."""


def mg_to_mps2(value_mg: float) -> float:
    """Convert milli-g to m/s² with the standard gravity."""
    return value_mg * 1e-3 * STANDARD_GRAVITY_MPS2


def mps2_to_mg(value_mps2: float) -> float:
    """Convert m/s² to milli-g with the standard gravity."""
    return value_mps2 / (1e-3 * STANDARD_GRAVITY_MPS2)


def _finite(name: str, value: float) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise GLinkConfigError(f"{name} = {value!r} is not a number") from None
    if not math.isfinite(out):
        raise GLinkConfigError(f"{name} = {value!r} must be finite")
    return out


@dataclass(frozen=True)
class GLinkConfig:
    """Everything configurable about the emulated G-Link (see module docstring)."""

    sample_rate_hz: float = DEFAULT_SAMPLE_RATE_HZ
    """Nominal rate f_s; one of GLINK_SAMPLE_RATES_HZ."""
    control_rate_hz: float = _DEFAULT_CONTROL_RATE_HZ
    """Rate f_c of the truth ticks from the plant (the rig's control rate)."""
    start_offset_s: float = 0.0
    """True (PC) instant of the sensor's first sample, ≥ 0."""
    clock_drift_ppm: float = 0.0
    """Sensor clock rate error; > 0 = sensor clock fast (more samples per PC second)."""
    anti_alias_hz: float | None = DEFAULT_ANTI_ALIAS_HZ
    """Single-pole corner; None or 0 = off."""
    range_g: float = DEFAULT_RANGE_G
    bits: int = DEFAULT_ADC_BITS
    noise_rms_mg: float = DEFAULT_NOISE_RMS_MG
    """White noise per axis in mg rms (use mps2_to_mg for m/s²); 0 = none."""
    seed: int = 0
    """Seed of the noise generator (numpy default_rng)."""

    def __post_init__(self) -> None:
        try:
            rate = float(self.sample_rate_hz)
        except (TypeError, ValueError):
            rate = math.nan
        if rate not in GLINK_SAMPLE_RATES_HZ:
            allowed = ", ".join(f"{r:g}" for r in GLINK_SAMPLE_RATES_HZ)
            raise GLinkConfigError(
                f"sample_rate_hz = {self.sample_rate_hz!r} is not a G-Link rate; "
                f"allowed: {{{allowed}}} Hz")
        if _finite("control_rate_hz", self.control_rate_hz) <= 0.0:
            raise GLinkConfigError(
                f"control_rate_hz = {self.control_rate_hz!r} must be > 0 Hz")
        if _finite("start_offset_s", self.start_offset_s) < 0.0:
            raise GLinkConfigError(
                f"start_offset_s = {self.start_offset_s!r} must be ≥ 0 s "
                "(the truth stream starts at tick 0)")
        if abs(_finite("clock_drift_ppm", self.clock_drift_ppm)) > _MAX_DRIFT_PPM:
            raise GLinkConfigError(
                f"clock_drift_ppm = {self.clock_drift_ppm!r} is outside "
                f"[-{_MAX_DRIFT_PPM:g}, {_MAX_DRIFT_PPM:g}] ppm")
        if self.anti_alias_hz is not None and _finite("anti_alias_hz", self.anti_alias_hz) < 0:
            raise GLinkConfigError(
                f"anti_alias_hz = {self.anti_alias_hz!r} must be > 0 Hz, or 0/None for off")
        if _finite("range_g", self.range_g) <= 0.0:
            raise GLinkConfigError(f"range_g = {self.range_g!r} must be > 0 g")
        if isinstance(self.bits, bool) or not isinstance(self.bits, int) or not (
                1 <= self.bits <= 24):
            raise GLinkConfigError(f"bits = {self.bits!r} must be an integer in [1, 24]")
        if _finite("noise_rms_mg", self.noise_rms_mg) < 0.0:
            raise GLinkConfigError(f"noise_rms_mg = {self.noise_rms_mg!r} must be ≥ 0 mg")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise GLinkConfigError(f"seed = {self.seed!r} must be an integer ≥ 0")

    @property
    def anti_alias_enabled(self) -> bool:
        return self.anti_alias_hz is not None and self.anti_alias_hz > 0.0

    @property
    def full_scale_mps2(self) -> float:
        """±range_g expressed in m/s²."""
        return self.range_g * STANDARD_GRAVITY_MPS2

    @property
    def lsb_mps2(self) -> float:
        """Quantisation step 2·FS / 2**bits."""
        return 2.0 * self.full_scale_mps2 / (1 << self.bits)

    @property
    def noise_rms_mps2(self) -> float:
        return mg_to_mps2(self.noise_rms_mg)

    @property
    def true_rate_hz(self) -> float:
        """Sample rate in PC time: f_s · (1 + ppm·1e-6)."""
        return self.sample_rate_hz * (1.0 + self.clock_drift_ppm * 1e-6)


def sample_instants_s(index: npt.ArrayLike, *, config: GLinkConfig) -> FloatArray:
    """True (PC) instants t_j = offset + j / (f_s·(1 + ppm·1e-6)) of sample indices j."""
    j = np.asarray(index, dtype=np.float64)
    out: FloatArray = config.start_offset_s + j / config.true_rate_hz
    return out


def sensor_clock_s(index: npt.ArrayLike, *, config: GLinkConfig) -> FloatArray:
    """Sensor-clock times τ_j = j / f_s of sample indices j."""
    out: FloatArray = np.asarray(index, dtype=np.float64) / config.sample_rate_hz
    return out


def quantise(accel_mps2: npt.ArrayLike, *, config: GLinkConfig
             ) -> tuple[npt.NDArray[np.int32], FloatArray]:
    """ADC codes and their readings for values in m/s² (mapping in module docstring)."""
    fs = config.full_scale_mps2
    lsb = config.lsb_mps2
    top = (1 << config.bits) - 1
    x = np.asarray(accel_mps2, dtype=np.float64)
    # clip(floor((x + fs)/lsb + 0.5), 0, top) and −fs + code·lsb, in place on one buffer:
    # the same operations on the same values (clip is min(max(·, 0), top))
    code_f = x + fs
    code_f /= lsb
    code_f += 0.5
    np.floor(code_f, out=code_f)
    np.maximum(code_f, 0.0, out=code_f)
    np.minimum(code_f, float(top), out=code_f)
    reading: FloatArray = code_f * lsb
    reading += -fs
    return code_f.astype(np.int32), reading


def anti_alias_coefficients(*, corner_hz: float, control_rate_hz: float
                            ) -> tuple[float, float, float]:
    """(b0, b1, e) of y_k = e·y_{k−1} + b0·u_k + b1·u_{k−1}.

    Exact discretisation of ẏ = a(u − y), a = 2π·corner, for u linear between
    ticks (first-order hold): e = exp(−a h), b0 = 1 − (1 − e)/(a h),
    b1 = (1 − e) − b0. b0 + b1 + e = 1 (unit DC gain).
    """
    ah = 2.0 * math.pi * corner_hz / control_rate_hz
    e = math.exp(-ah)
    one_minus_e = -math.expm1(-ah)
    b0 = 1.0 - one_minus_e / ah
    b1 = one_minus_e - b0
    return b0, b1, e


@dataclass(frozen=True, eq=False)
class GLinkSamples:
    """Samples emitted by one step (or a whole trial), in index order.

    index: sample number j; tick: the tick whose arrival emits it, floor(t_j·f_c) + 1
    (non-decreasing: a step that ends at tick K emits the samples with tick ≤ K);
    t_true_s: aligned PC instant t_j; t_sensor_s: sensor
    clock τ_j; accel_analog_mps2: anti-aliased, interpolated truth before
    saturation, noise and quantisation (for diagnostics); accel_mps2: the
    quantised reading; code: ADC codes; saturated: per-axis clip flags. A step's index,
    tick and times are read-only views of the G-Link's SampleGrid.
    """

    index: npt.NDArray[np.int64]
    tick: npt.NDArray[np.int64]
    t_true_s: FloatArray
    t_sensor_s: FloatArray
    accel_analog_mps2: FloatArray
    accel_mps2: FloatArray
    code: npt.NDArray[np.int32]
    saturated: npt.NDArray[np.bool_]

    def __len__(self) -> int:
        return int(self.index.shape[0])

    def emitted_by(self, ticks: npt.ArrayLike
                   ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.int64]]:
        """For each of ``ticks``: how many of these samples had been emitted once it arrived
        (a prefix: they are in emission order), and how many of those saturated per axis
        (len(ticks) × 3). What steps ending at those ticks would have returned in all."""
        n = self.tick.searchsorted(ticks, side="right")  # the methods: no Python wrapper
        if not np.count_nonzero(self.saturated):  # the usual case: no count to accumulate
            return n, np.zeros((*np.shape(n), N_AXES), dtype=np.int64)
        saturated = np.zeros((len(self) + 1, N_AXES), dtype=np.int64)
        self.saturated.cumsum(axis=0, out=saturated[1:])
        return n, saturated[n]

    @staticmethod
    def empty() -> GLinkSamples:
        z3 = np.zeros((0, N_AXES), dtype=np.float64)
        return GLinkSamples(
            index=np.zeros(0, dtype=np.int64), tick=np.zeros(0, dtype=np.int64),
            t_true_s=np.zeros(0), t_sensor_s=np.zeros(0),
            accel_analog_mps2=z3, accel_mps2=z3.copy(),
            code=np.zeros((0, N_AXES), dtype=np.int32),
            saturated=np.zeros((0, N_AXES), dtype=np.bool_))

    @staticmethod
    def concatenate(parts: list[GLinkSamples]) -> GLinkSamples:
        """Join consecutive outputs (e.g. of several steps) into one record."""
        if not parts:
            return GLinkSamples.empty()
        return GLinkSamples(
            index=np.concatenate([p.index for p in parts]),
            tick=np.concatenate([p.tick for p in parts]),
            t_true_s=np.concatenate([p.t_true_s for p in parts]),
            t_sensor_s=np.concatenate([p.t_sensor_s for p in parts]),
            accel_analog_mps2=np.concatenate([p.accel_analog_mps2 for p in parts]),
            accel_mps2=np.concatenate([p.accel_mps2 for p in parts]),
            code=np.concatenate([p.code for p in parts]),
            saturated=np.concatenate([p.saturated for p in parts]))


@dataclass(frozen=True, eq=False)
class SampleGrid:
    """Where samples 0 … n − 1 fall, which depends on the configuration alone: the sample
    number j, its true instant t_j and sensor-clock time τ_j, the tick k = floor(t_j·f_c)
    before it (as the float the search uses and as an integer), the interpolation weight
    t_j·f_c − k and the tick whose arrival emits it, k + 1. Read-only arrays, each element
    the same operations on the same values as a step's (elementwise, so the same bits
    whatever the grid's length)."""

    index: npt.NDArray[np.int64]
    t_true_s: FloatArray
    t_sensor_s: FloatArray
    floor_tick: FloatArray
    """k = floor(t_j·f_c), float."""
    base_tick: npt.NDArray[np.int64]
    """k as an integer."""
    weight: FloatArray
    """(n, 1): t_j·f_c − k, a column to scale the three axes."""
    tick: npt.NDArray[np.int64]
    """k + 1: the tick that emits the sample."""

    def __len__(self) -> int:
        return int(self.index.shape[0])

    @staticmethod
    def of(n_samples: int, *, config: GLinkConfig) -> SampleGrid:
        j = np.arange(max(n_samples, 0), dtype=np.int64)
        t = sample_instants_s(j, config=config)
        p = t * config.control_rate_hz
        k = np.floor(p)
        k_int = k.astype(np.int64)
        grid = SampleGrid(index=j, t_true_s=t, t_sensor_s=sensor_clock_s(j, config=config),
                          floor_tick=k, base_tick=k_int, weight=(p - k)[:, None],
                          tick=k_int + 1)
        for array in (j, t, grid.t_sensor_s, k, k_int, grid.weight, grid.tick):
            array.flags.writeable = False
        return grid


def samples_until(n_ticks: int, *, config: GLinkConfig) -> int:
    """A bound on the samples ticks 0 … n_ticks − 1 emit (what a step's search starts from):
    every sample such a step can emit has a smaller number."""
    if n_ticks <= 0:
        return 0
    return max(math.floor(((n_ticks - 1) / config.control_rate_hz - config.start_offset_s)
                          * config.true_rate_hz) + 3, 0)


class GLink:
    """Streaming G-Link: feed truth blocks at the control ticks, get sensor samples.

    State: ticks seen, the anti-aliasing filter state, the last filtered tick,
    the next sample index, the noise generator and the saturation counts.
    ``reset()`` restores the state of a freshly constructed object.
    """

    def __init__(self, *, config: GLinkConfig | None = None) -> None:
        self._config = config if config is not None else GLinkConfig()
        cfg = self._config
        if cfg.anti_alias_enabled:
            assert cfg.anti_alias_hz is not None
            b0, b1, e = anti_alias_coefficients(
                corner_hz=cfg.anti_alias_hz, control_rate_hz=cfg.control_rate_hz)
            self._b: FloatArray | None = np.array([b0, b1])
            self._a: FloatArray = np.array([1.0, -e])
        else:
            self._b = None
            self._a = np.array([1.0])
        # The config is frozen: what step needs of it is derived once (its properties
        # recompute each time), the same floats.
        self._full_scale_mps2 = cfg.full_scale_mps2
        self._noise_rms_mps2 = cfg.noise_rms_mps2 if cfg.noise_rms_mg > 0.0 else None
        self._grid = SampleGrid.of(0, config=cfg)
        self.reset()

    def reset(self) -> None:
        """Back to the state before the first tick (noise generator reseeded)."""
        self._n_ticks = 0
        self._next_j = 0
        self._zi: FloatArray | None = None
        self._y_last = np.zeros(N_AXES)
        self._rng = np.random.default_rng(self._config.seed)
        self._sat_counts = np.zeros(N_AXES, dtype=np.int64)

    @property
    def config(self) -> GLinkConfig:
        return self._config

    def sample_grid(self, n_ticks: int) -> SampleGrid:
        """The grid of (at least) every sample ticks 0 … n_ticks − 1 can emit; steps read
        their samples' instants and weights from it, so a caller that knows the trial's
        length makes it once (it grows, doubling, when a step needs more)."""
        stop = samples_until(n_ticks, config=self._config)
        if stop > len(self._grid):
            self._grid = SampleGrid.of(max(stop, 2 * len(self._grid)), config=self._config)
        return self._grid

    @property
    def n_ticks(self) -> int:
        """Truth ticks consumed so far."""
        return self._n_ticks

    @property
    def n_samples(self) -> int:
        """Samples emitted so far."""
        return self._next_j

    @property
    def saturation_counts(self) -> tuple[int, int, int]:
        """Saturated samples per axis (x, y, z) so far."""
        c = self._sat_counts
        return int(c[0]), int(c[1]), int(c[2])

    @property
    def saturated(self) -> bool:
        """True once any axis of any sample has saturated."""
        return bool(self._sat_counts.any())

    def _filter(self, u: FloatArray) -> FloatArray:
        if self._b is None:
            return u
        if self._zi is None:
            # Steady state at the first tick's value: z = (1 − b0)·u_0.
            self._zi = ((1.0 - self._b[0]) * u[0])[None, :]
        y, self._zi = lfilter_axis0(self._b, self._a, u, self._zi)  # lfilter's own kernel
        return y

    def step(self, accel_mps2: npt.ArrayLike) -> GLinkSamples:
        """Consume the next ticks' specific force (n×3, m/s²); return the samples they complete."""
        u = np.asarray(accel_mps2, dtype=np.float64)
        if u.ndim == 1 and u.shape[0] == N_AXES:
            u = u[None, :]
        if u.ndim != 2 or u.shape[1] != N_AXES:
            raise GLinkInputError(
                f"accel_mps2 has shape {np.shape(accel_mps2)}; expected (n_ticks, 3) "
                "with columns x (bending), y (toward joint), z (up)")
        if u.shape[0] == 0:
            return GLinkSamples.empty()
        if np.count_nonzero(np.isfinite(u)) != u.size:  # one C call, where .all() has a wrapper
            raise GLinkInputError(
                f"accel_mps2 has non-finite values in ticks {self._n_ticks}…"
                f"{self._n_ticks + u.shape[0] - 1}")
        cfg = self._config
        y = self._filter(u)
        k0 = self._n_ticks
        if k0 > 0:
            ext = np.concatenate((self._y_last[None, :], y))
            base = k0 - 1
        else:
            ext = y
            base = 0
        self._n_ticks += u.shape[0]
        self._y_last = y[-1].copy()
        k_last = self._n_ticks - 1

        # Samples j ≥ next_j with floor(t_j·f_c) + 1 ≤ k_last; estimate, then select exactly.
        j0 = self._next_j
        j_end = samples_until(self._n_ticks, config=cfg)
        if j_end <= j0:
            return GLinkSamples.empty()
        grid = self._grid if j_end <= len(self._grid) else self.sample_grid(self._n_ticks)
        # a prefix, k + 1 ≤ k_last: t_j is rounded monotonically, so k never decreases with j
        m = int(grid.floor_tick[j0:j_end].searchsorted(float(k_last) - 1.0, side="right"))
        if m == 0:
            return GLinkSamples.empty()
        j1 = j0 + m
        idx = grid.base_tick[j0:j1] - base
        w = grid.weight[j0:j1]
        lo = ext.take(idx, axis=0)  # = ext[idx], without fancy indexing's overhead
        hi = ext[1:].take(idx, axis=0)  # = ext[idx + 1]
        analog = lo + w * (hi - lo)

        fs = self._full_scale_mps2
        sat = np.abs(analog) > fs
        if np.count_nonzero(sat):  # rare: a sum of booleans along an axis is not cheap
            self._sat_counts += sat.sum(axis=0)
        # np.clip's own definition, min(max(a, −fs), fs), without its Python wrapper
        value = np.minimum(np.maximum(analog, -fs), fs)
        if self._noise_rms_mps2 is not None:
            noise = self._rng.standard_normal((m, N_AXES))
            noise *= self._noise_rms_mps2
            value += noise  # value + rms·draw, as one expression would, in place
        code, reading = quantise(value, config=cfg)
        self._next_j = j1
        return GLinkSamples(
            index=grid.index[j0:j1], tick=grid.tick[j0:j1], t_true_s=grid.t_true_s[j0:j1],
            t_sensor_s=grid.t_sensor_s[j0:j1], accel_analog_mps2=analog, accel_mps2=reading,
            code=code, saturated=sat)


def glink_batch(accel_mps2: npt.ArrayLike, *, config: GLinkConfig | None = None
                ) -> GLinkSamples:
    """Run a fresh G-Link over a whole trial's truth (n_ticks×3) in one call."""
    return GLink(config=config).step(accel_mps2)
