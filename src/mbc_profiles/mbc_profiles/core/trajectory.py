"""A joint trajectory of one's own (SPEC §6): samples or waypoints → the command by cell averages.

**What a trajectory is.** Samples of one joint at times t_0 = 0 < t_1 < … < t_n (s), given as

* positions (rad), optionally with velocities (rad/s) and accelerations (rad/s²) at every
  sample — a ``trajectory_msgs/JointTrajectory`` or a ``t_s,theta_rad`` file; between two
  samples θ(t) is interpolated as ros2_controllers' joint_trajectory_controller does with its
  default ``spline`` method (``Trajectory::interpolate_between_points`` in
  ``joint_trajectory_controller/src/trajectory.cpp``; docs: "Trajectory Representation"):
  **linear** when the samples carry positions only, **cubic** Hermite when they carry
  velocities, **quintic** Hermite when they carry velocities and accelerations — the unique
  polynomials of degree 1, 3, 5 matching those values at both ends of each segment
  (:func:`scipy.interpolate.BPoly.from_derivatives` builds exactly these). The controller
  decides per segment; here every sample must carry the same fields (a file that mixes them
  is refused, naming the first sample that differs), and accelerations without velocities
  are refused (the controller has no interpolation for that case). Before t_0 the joint
  rests at its first position and after t_n at its last (the controller holds the last
  point). Positions are taken relative to the first sample: θ(t) = p(t) − p(t_0).
* speeds ω (rad/s) — a ``t_s,omega_radps`` file: ω is linear between samples and θ(t) its
  exact integral from θ(t_0) = 0 (the trapezoid rule at the samples).

**The command.** The myRIO holds one speed per control period [t_k, t_k+1), t_k = k / f_c.
A trajectory's command is the exact cell average of its speed,

    ω̄_k = f_c (θ(t_k+1) − θ(t_k)),

so the command's area Σ ω̄_k / f_c telescopes to θ(t_end) − θ(0): the joint is commanded
through exactly the trajectory's angle (to rounding, ≤ 1e-12 rad for a few thousand cells),
and ``theta_rad`` at every tick equals the integral of the commanded speed.
``omega_radps(t)`` returns the average of the cell holding t (a tick time within 1e-9 of a
cell of a tick counts as that tick), so :mod:`mbc_profiles.core.command` samples it
unchanged. The profile is built for one control rate f_c and is only meaningful at it.
The figures the rig check needs are the commanded cells' own: ``omega_max_radps`` is the
cell average of largest magnitude (signed) and ``peak_abs_alpha_radps2`` the largest step
between consecutive cells (from rest before the first and back to rest after the last)
times f_c, i.e. the slope of the command's piecewise-linear interpolation (for a trapezoid
sampled on the ticks, its ramp's α exactly).

**Checks.** Malformed data raise :class:`TrajectoryError` naming the field and sample: fewer
than :data:`MIN_SAMPLES` samples, a non-finite value, a time column that does not start at 0
or does not increase strictly. A well-formed trajectory the rig should not run is returned
*infeasible*, with a reason a user can act on (the sweep and its CLI refuse it, exit 2):

* it must start and end at rest: |ω(t_0⁺)| and |ω(t_n⁻)| (the interpolant's one-sided speeds:
  the given velocities, or the first and last segment's slopes for positions only) at most
  :data:`REST_TOL_FRACTION` of the commanded peak |ω̄|. 1 %: a smooth move sampled every h
  whose ramps last T starts with a slope ≈ α h / 2 = (h / 2T) ω_peak, so 1 kHz samples of
  ramps ≥ 50 ms pass; a truncated file (still moving at its end) fails;
* it must end at the task's θ_m: |θ(t_n) − θ_m| ≤ :data:`THETA_TOL_RAD` = 1e-6 rad (a file
  written with 6 decimals in rad rounds each position by ≤ 5e-7 rad; 1e-6 rad is about two
  counts of a 2¹⁷-count motor encoder seen through a 1:100 gear, 2π / 2¹⁷ / 100 = 4.8e-7
  rad); the command then moves the joint through exactly θ(t_n), so by at most that much
  beside θ_m;
* it must last no longer than the task's t_m (the residual window starts at t_m, as for
  every family; a shorter trajectory rests until t_m);
* the rig limits (±10 V, motor speed, motor and gearbox torque) are checked by
  :func:`mbc_profiles.core.command.check_rig_limits` from the figures above.

**Equal to a design, to what tolerance.** A trajectory whose θ(t) equals a trapezoid
design's, sampled on the control ticks (or finer, ticks included), has ω̄_k = the design's
cell averages, while the design's own command is the point sample u_k = ω(t_k). On a cell
where ω is linear, ω̄_k = (u_k + u_k+1) / 2 exactly; on a cell holding one of the design's
interior breakpoints (t_a, t_a + t_c) off the tick grid, ω̄_k − (u_k + u_k+1)/2 = Δα s (h − s)
/ (2h) for a slope change Δα at s into the cell, at most |Δα| h / 8 (h = 1 / f_c). The
chain from command to sensor is linear and time-invariant on the tick grid while nothing
saturates, so the response to ½(u + u shifted one tick earlier) is exactly ½(y(t) + y(t+h)),
and

    |RMS_traj − RMS_design| ≤ ½ RMS_W(y(·+h) − y) + RMS_W(G * e) ≈ π f1 h · RMS_design + ε_e,

the first term because the residual rings at the plant's f1 (|y(t+h) − y(t)| ≤ h |ẏ|,
RMS(ẏ) = 2π f1 RMS(y) for a ringing at f1); ε_e the residual of the breakpoint pulses
e (≤ |Δα| h / 8 for one cell each, a joint-angle pulse ≤ |Δα| h² / 8). At 1 kHz that is
2.2 % of the RMS for L363 (f1 = 6.85 Hz) and 1.3 % for L500, plus ε_e. The 12-bit output
then rounds the two commands differently (≤ ½ LSB each per tick), which is the rig's own
command resolution, not cell averaging: the tests isolate the cell averaging with a fine
output and check the rig's own 12-bit one separately (``tests/mbc_profiles/
test_trajectory_equivalence.py``; docs/TRAJECTORIES.md gives the figures).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BPoly

from mbc_profiles.core.profiles import FEASIBLE, Feasibility, FloatArray

MIN_SAMPLES = 2
"""Fewest samples a trajectory may have."""
THETA_TOL_RAD = 1e-6
"""Largest |θ(t_end) − θ_m| of a trajectory that ends at the task's θ_m (module doc)."""
REST_TOL_FRACTION = 0.01
"""Largest |ω| at either end of a trajectory at rest, as a fraction of its peak (module doc)."""
TICK_SNAP_CELLS = 1e-9
"""A time within this many cells of a tick belongs to the cell starting at that tick."""


class TrajectoryError(ValueError):
    """Trajectory data that cannot describe a move; the message names the field and sample."""


class SampleKind(StrEnum):
    """What a trajectory's samples hold (the interpolation follows from it)."""

    POSITIONS = "positions"
    """θ only: linear between samples."""
    POSITIONS_VELOCITIES = "positions_velocities"
    """θ and ω: cubic Hermite."""
    POSITIONS_VELOCITIES_ACCELERATIONS = "positions_velocities_accelerations"
    """θ, ω and α: quintic Hermite."""
    SPEEDS = "speeds"
    """ω only: ω linear between samples, θ its integral."""


def _column(name: str, values: Sequence[float] | ArrayLike, *, source: str,
            n: int | None) -> FloatArray:
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise TrajectoryError(f"{source}: {name} must be numbers ({error})") from None
    if arr.ndim != 1:
        raise TrajectoryError(f"{source}: {name} must be one column of numbers")
    if n is not None and arr.size != n:
        raise TrajectoryError(f"{source}: {name} has {arr.size} values for {n} samples; give "
                              "one per sample")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise TrajectoryError(f"{source}: {name}[{int(bad[0])}] = {float(arr[bad[0]])!r} is not a "
                              "finite number")
    return arr


@dataclass(frozen=True)
class TrajectorySamples:
    """One joint's samples, validated: time from 0, strictly increasing, finite values.

    ``source`` names where they came from (file, topic) for messages. Build with
    :func:`position_samples` or :func:`speed_samples`.
    """

    kind: SampleKind
    t_s: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]
    """Per sample: (θ,), (θ, ω), (θ, ω, α) or (ω,) per ``kind``."""
    source: str = "trajectory"

    @property
    def n_samples(self) -> int:
        return len(self.t_s)

    @property
    def digest(self) -> str:
        """SHA-256 of the samples' kind, times and values (not of the source's name)."""
        data = {"kind": self.kind.value, "t_s": self.t_s, "values": self.values}
        return hashlib.sha256(json.dumps(data).encode()).hexdigest()

    @property
    def t_end_s(self) -> float:
        return self.t_s[-1]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values that :meth:`from_dict` turns back into equal samples."""
        return {"kind": self.kind.value, "t_s": list(self.t_s),
                "values": [list(v) for v in self.values], "source": self.source}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrajectorySamples:
        try:
            kind = SampleKind(data["kind"])
            values = np.asarray(data["values"], dtype=np.float64)
            t_s = data["t_s"]
            source = str(data.get("source", "trajectory"))
        except (KeyError, TypeError, ValueError) as error:
            raise TrajectoryError(f"trajectory record is malformed: {error}") from None
        columns = [values[:, i] for i in range(values.shape[1])] if values.ndim == 2 else []
        if kind is SampleKind.SPEEDS:
            return speed_samples(t_s, columns[0] if columns else [], source=source)
        return position_samples(t_s, columns[0] if columns else [],
                                velocities=columns[1] if len(columns) > 1 else None,
                                accelerations=columns[2] if len(columns) > 2 else None,
                                source=source)


def _time_column(t_s: Sequence[float] | ArrayLike, *, source: str,
                 time_name: str) -> FloatArray:
    t = _column(time_name, t_s, source=source, n=None)
    if t.size < MIN_SAMPLES:
        raise TrajectoryError(f"{source}: {t.size} sample(s); a trajectory needs at least "
                              f"{MIN_SAMPLES} (its start and its end)")
    if t[0] != 0.0:
        raise TrajectoryError(f"{source}: {time_name}[0] = {float(t[0])!r}; the move starts at "
                              "t = 0 s: shift the times so the first is 0")
    steps = np.diff(t)
    bad = np.flatnonzero(~(steps > 0.0))
    if bad.size:
        i = int(bad[0]) + 1
        raise TrajectoryError(f"{source}: {time_name} is not strictly increasing: "
                              f"{time_name}[{i}] = {float(t[i])!r} ≤ {time_name}[{i - 1}] = "
                              f"{float(t[i - 1])!r}; sort the samples and remove repeated times")
    return t


def position_samples(t_s: Sequence[float] | ArrayLike, positions: Sequence[float] | ArrayLike,
                     *, velocities: Sequence[float] | ArrayLike | None = None,
                     accelerations: Sequence[float] | ArrayLike | None = None,
                     source: str = "trajectory", time_name: str = "t_s",
                     names: tuple[str, str, str] = ("positions", "velocities",
                                                     "accelerations")) -> TrajectorySamples:
    """θ samples, optionally with ω and α at every sample (names used in messages)."""
    t = _time_column(t_s, source=source, time_name=time_name)
    n = t.size
    cols = [_column(names[0], positions, source=source, n=n)]
    kind = SampleKind.POSITIONS
    if accelerations is not None and velocities is None:
        raise TrajectoryError(f"{source}: {names[2]} without {names[1]}; give velocities too "
                              "(quintic interpolation needs both) or drop the accelerations")
    if velocities is not None:
        cols.append(_column(names[1], velocities, source=source, n=n))
        kind = SampleKind.POSITIONS_VELOCITIES
    if accelerations is not None:
        cols.append(_column(names[2], accelerations, source=source, n=n))
        kind = SampleKind.POSITIONS_VELOCITIES_ACCELERATIONS
    return TrajectorySamples(kind=kind, t_s=tuple(float(x) for x in t),
                             values=tuple(tuple(float(c[i]) for c in cols) for i in range(n)),
                             source=source)


def speed_samples(t_s: Sequence[float] | ArrayLike, omega_radps: Sequence[float] | ArrayLike,
                  *, source: str = "trajectory", time_name: str = "t_s",
                  name: str = "omega_radps") -> TrajectorySamples:
    """ω samples (linear between them)."""
    t = _time_column(t_s, source=source, time_name=time_name)
    w = _column(name, omega_radps, source=source, n=t.size)
    return TrajectorySamples(kind=SampleKind.SPEEDS, t_s=tuple(float(x) for x in t),
                             values=tuple((float(x),) for x in w), source=source)


def angle_interpolant(samples: TrajectorySamples) -> BPoly:
    """θ(t) − θ(t_0) on [t_0, t_n] as a piecewise polynomial (module doc)."""
    t = np.asarray(samples.t_s)
    vals = np.asarray(samples.values)
    if samples.kind is SampleKind.SPEEDS:
        theta = BPoly.from_derivatives(t, vals[:, :1]).antiderivative()
        # A Bernstein basis sums to 1: subtracting θ(t_0) from every coefficient shifts θ.
        return BPoly(theta.c - float(theta(t[0])), theta.x)
    return BPoly.from_derivatives(t, vals - np.array([vals[0, 0]] + [0.0] * (vals.shape[1] - 1)))


def _cell_index(t: FloatArray, f_c: float) -> FloatArray:
    """Index k of the cell [t_k, t_k+1) holding each t (times at a tick snap to it)."""
    x = t * f_c
    nearest = np.rint(x)
    return np.where(np.abs(x - nearest) <= TICK_SNAP_CELLS * np.maximum(1.0, np.abs(x)),
                    nearest, np.floor(x))


def _fmt(x: float) -> str:
    return f"{x + 0.0:.4g}"


@dataclass(frozen=True)
class TrajectoryProfile:
    """A trajectory as the rig's move: a :class:`~mbc_profiles.core.motion.MotionProfile`.

    Build it with :func:`trajectory_profile`; ``cells`` holds ω̄_k for k = 0 … K − 1 (K
    cells cover the trajectory and its rest up to t_m).
    """

    samples: TrajectorySamples
    theta_m_rad: float
    t_m_s: float
    control_rate_hz: float
    cells_radps: tuple[float, ...]
    feasibility: Feasibility = FEASIBLE

    @functools.cached_property
    def _theta(self) -> BPoly:
        return angle_interpolant(self.samples)

    @property
    def feasible(self) -> bool:
        return self.feasibility.feasible

    @property
    def omega_max_radps(self) -> float:
        """The commanded cell average of largest magnitude, signed, rad/s."""
        cells = np.asarray(self.cells_radps)
        return float(cells[int(np.argmax(np.abs(cells)))]) if cells.size else 0.0

    @property
    def peak_abs_alpha_radps2(self) -> float:
        """Largest step between consecutive commanded cells (from and back to rest) × f_c."""
        padded = np.concatenate(([0.0], np.asarray(self.cells_radps), [0.0]))
        return float(np.abs(np.diff(padded)).max() * self.control_rate_hz)

    @property
    def theta_end_rad(self) -> float:
        """θ at the trajectory's last sample, rad (the commanded area)."""
        return float(self._theta(self.samples.t_end_s))

    def theta_rad(self, t_s: ArrayLike) -> FloatArray:
        """θ(t) of the trajectory: 0 before 0, its last value after its end, rad."""
        t = np.asarray(t_s, dtype=np.float64)
        if np.isnan(t).any():
            raise TrajectoryError("t_s contains NaN; give finite times (±inf are allowed)")
        t_end = self.samples.t_end_s
        inside = np.clip(t, 0.0, t_end)
        out = np.where(t <= 0.0, 0.0, np.where(t >= t_end, self.theta_end_rad,
                                               self._theta(inside)))
        return np.asarray(out, dtype=np.float64)

    def omega_radps(self, t_s: ArrayLike) -> FloatArray:
        """The command: the average speed of the control cell holding t, rad/s."""
        t = np.asarray(t_s, dtype=np.float64)
        if np.isnan(t).any():
            raise TrajectoryError("t_s contains NaN; give finite times (±inf are allowed)")
        cells = np.asarray(self.cells_radps)
        k = _cell_index(np.where(np.isfinite(t), t, -1.0), self.control_rate_hz)
        inside = (k >= 0) & (k < cells.size) & np.isfinite(t)
        out = np.zeros_like(t)
        out[inside] = cells[k[inside].astype(np.int64)]
        return out


def trajectory_params(profile: TrajectoryProfile) -> dict[str, float]:
    """What a trial's record shows of a trajectory as its parameters (floats, SI): its
    sample count, last time and final angle."""
    return {"n_samples": float(profile.samples.n_samples), "t_end_s": profile.samples.t_end_s,
            "theta_end_rad": profile.theta_end_rad}


def cell_averages(theta: BPoly, *, t_end_s: float, t_m_s: float,
                  control_rate_hz: float) -> FloatArray:
    """ω̄_k = f_c (θ(t_k+1) − θ(t_k)) for the cells covering [0, max(t_end, t_m)), rad/s."""
    span = max(t_end_s, t_m_s)
    n_cells = math.ceil(span * control_rate_hz - TICK_SNAP_CELLS * max(1.0, span))
    ticks = np.arange(n_cells + 1, dtype=np.float64) / control_rate_hz
    theta_k = theta(np.clip(ticks, 0.0, t_end_s))
    return np.asarray(control_rate_hz * np.diff(theta_k), dtype=np.float64)


def end_speeds_radps(theta: BPoly, samples: TrajectorySamples) -> tuple[float, float]:
    """(ω at t_0⁺, ω at t_n⁻): the interpolant's one-sided speeds at the two ends."""
    speed = theta.derivative()
    t = samples.t_s
    # Evaluate just inside each end segment's polynomial: BPoly uses the segment [x_i, x_i+1)
    # for x_i itself, and the last segment for t_n (extrapolation side), both one-sided.
    return float(speed(t[0])), float(speed(t[-1]))


def trajectory_profile(samples: TrajectorySamples, *, control_rate_hz: float,
                       theta_m_rad: float | None = None, t_m_s: float | None = None,
                       theta_tol_rad: float = THETA_TOL_RAD,
                       rest_tol_fraction: float = REST_TOL_FRACTION) -> TrajectoryProfile:
    """The trajectory as a move of the task (θ_m, t_m), with its checks (module doc).

    ``theta_m_rad`` None: no θ_m check (the move is the trajectory's own angle);
    ``t_m_s`` None: t_m is the trajectory's last time.
    """
    if not (math.isfinite(control_rate_hz) and control_rate_hz > 0.0):
        raise TrajectoryError(f"control_rate_hz = {control_rate_hz!r} must be > 0 Hz")
    if not (math.isfinite(theta_tol_rad) and theta_tol_rad >= 0.0):
        raise TrajectoryError(f"theta_tol_rad = {theta_tol_rad!r} must be ≥ 0 rad")
    if not (math.isfinite(rest_tol_fraction) and 0.0 <= rest_tol_fraction < 1.0):
        raise TrajectoryError(f"rest_tol_fraction = {rest_tol_fraction!r} is outside [0, 1)")
    src = samples.source
    theta = angle_interpolant(samples)
    t_end = samples.t_end_s
    t_m = t_end if t_m_s is None else float(t_m_s)
    if not (math.isfinite(t_m) and t_m > 0.0):
        raise TrajectoryError(f"t_m_s = {t_m_s!r} must be > 0 s")
    cells = cell_averages(theta, t_end_s=t_end, t_m_s=t_m, control_rate_hz=control_rate_hz)
    theta_end = float(theta(t_end))
    reasons: list[str] = []
    if t_end > t_m * (1.0 + 1e-12):
        reasons.append(f"{src} lasts {_fmt(t_end)} s, longer than the task's t_m = "
                       f"{_fmt(t_m)} s; end the trajectory by t_m or lengthen t_m")
    peak = float(np.abs(cells).max()) if cells.size else 0.0
    w0, w1 = end_speeds_radps(theta, samples)
    limit = rest_tol_fraction * peak
    if abs(w0) > limit:
        reasons.append(f"{src} does not start at rest: ω(0) = {_fmt(w0)} rad/s, more than "
                       f"{_fmt(rest_tol_fraction * 100)} % of its peak |ω| {_fmt(peak)} rad/s;"
                       " begin with the joint at rest (speed 0, or a repeated position)")
    if abs(w1) > limit:
        reasons.append(f"{src} does not end at rest: ω = {_fmt(w1)} rad/s at its last sample "
                       f"t = {_fmt(t_end)} s, more than {_fmt(rest_tol_fraction * 100)} % of "
                       f"its peak |ω| {_fmt(peak)} rad/s; end with the joint at rest (speed "
                       "0, or a repeated position)")
    theta_m = theta_end if theta_m_rad is None else float(theta_m_rad)
    if not math.isfinite(theta_m):
        raise TrajectoryError(f"theta_m_rad = {theta_m_rad!r} must be a finite angle")
    miss = theta_end - theta_m
    if abs(miss) > theta_tol_rad:
        side = "short of" if abs(theta_end) < abs(theta_m) else "beyond"
        reasons.append(
            f"{src} ends at θ = {theta_end:.6g} rad ({math.degrees(theta_end):.4g}°), "
            f"{abs(math.degrees(miss)):.4g}° {side} the task's θ_m = {theta_m:.6g} rad "
            f"({math.degrees(theta_m):.4g}°; tolerance {theta_tol_rad:g} rad): scale the "
            "positions (or speeds) so the move ends at θ_m, or set the task's θ_m to the "
            "trajectory's angle")
    return TrajectoryProfile(samples=samples, theta_m_rad=theta_m, t_m_s=t_m,
                             control_rate_hz=float(control_rate_hz),
                             cells_radps=tuple(float(c) for c in cells),
                             feasibility=Feasibility(tuple(reasons)))
