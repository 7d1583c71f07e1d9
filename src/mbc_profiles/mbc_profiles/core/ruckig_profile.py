"""The jerk-limited rest-to-rest move computed by ruckig (issue 12): one DoF, 0 → θ_m in t_m.

ruckig (PyPI ``ruckig``, Berscheid & Kröger 2021) finds the time-optimal trajectory under a
speed, acceleration and jerk limit; given a ``minimum_duration`` it returns a trajectory of
that duration within the same limits instead, so the move is the task's (θ_m in t_m) and
compares with the other families on it. When even the time-optimal move needs more than t_m
the limits cannot make the task: :func:`ruckig_profile` raises :class:`RuckigProfileError`
naming the limits the fastest move reaches (those to raise).

The trajectory is ruckig's one profile of seven phases, each of constant jerk j_k for a
duration t_k, with the state (p_k, v_k, a_k) at each phase's start; :class:`RuckigProfile`
keeps these and evaluates the piecewise cubic at any times (vectorised, exact; ruckig's own
``Trajectory.at_time`` evaluates the same polynomials one time at a time). Since α is
continuous and piecewise linear, its peak |α| is at a phase boundary and ω's extremes are at a
boundary or where α crosses zero inside a phase (a_k + j_k τ = 0).

A time-optimal duration that exceeds t_m by rounding only (≤ :data:`DURATION_RTOL` relative,
as when t_m is computed from the limits in closed form) is accepted: the move then lasts t_m
and is at rest at θ_m from t_m on, as every profile (mbc_profiles.core.motion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import InputParameter, Result, Ruckig, Trajectory

from mbc_profiles.core.profiles import (
    FEASIBLE,
    Feasibility,
    FloatArray,
    ProfileArgumentError,
)

DURATION_RTOL = 1e-9
"""Relative excess of the time-optimal duration over t_m taken as rounding, not infeasibility."""


class RuckigProfileError(ProfileArgumentError):
    """A limit or task ruckig cannot make a move of; the message names the limit."""


@dataclass(frozen=True, kw_only=True)
class JerkLimits:
    """Speed, acceleration and jerk limits of a move, SI (rad/s, rad/s², rad/s³), each > 0."""

    max_speed_radps: float
    max_accel_radps2: float
    max_jerk_radps3: float

    def __post_init__(self) -> None:
        for name, value in (("max_speed_radps", self.max_speed_radps),
                            ("max_accel_radps2", self.max_accel_radps2),
                            ("max_jerk_radps3", self.max_jerk_radps3)):
            if not (math.isfinite(value) and value > 0.0):
                raise RuckigProfileError(f"{name} = {value!r}; give a finite limit > 0")


@dataclass(frozen=True)
class RuckigProfile:
    """A move of phases of constant jerk: durations t_k, jerks j_k, start states p_k, v_k,
    a_k (k = 0 … 6, plus the end state at index 7). Build it with :func:`ruckig_profile`."""

    theta_m_rad: float
    t_m_s: float
    limits: JerkLimits
    durations_s: tuple[float, ...]
    jerks_radps3: tuple[float, ...]
    positions_rad: tuple[float, ...]
    speeds_radps: tuple[float, ...]
    accels_radps2: tuple[float, ...]
    feasibility: Feasibility = FEASIBLE

    @property
    def feasible(self) -> bool:
        return self.feasibility.feasible

    def _starts(self) -> FloatArray:
        """t at each phase's start, and the end (8 values)."""
        return np.concatenate([[0.0], np.cumsum(self.durations_s)])

    def _phase(self, t_s: ArrayLike) -> tuple[FloatArray, NDArray[np.intp], FloatArray,
                                             NDArray[np.bool_]]:
        """(t, phase index, τ within it, moving mask) for t clipped into the move."""
        t = np.asarray(t_s, dtype=np.float64)
        if np.isnan(t).any():
            raise RuckigProfileError("t_s contains NaN; give finite times (±inf are allowed)")
        starts = self._starts()
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.durations_s) - 1)
        tau = np.clip(t, 0.0, self.t_m_s) - starts[k]
        moving = (t >= 0.0) & (t < self.t_m_s)
        return t, k, tau, moving

    def theta_rad(self, t_s: ArrayLike) -> FloatArray:
        t, k, tau, moving = self._phase(t_s)
        p, v, a, j = (np.asarray(x)[k] for x in (self.positions_rad, self.speeds_radps,
                                                 self.accels_radps2, self.jerks_radps3))
        theta = p + tau * (v + tau * (a / 2.0 + tau * j / 6.0))
        out = np.where(moving, theta, np.where(t >= self.t_m_s, self.theta_m_rad, 0.0))
        return np.asarray(out, dtype=np.float64)

    def omega_radps(self, t_s: ArrayLike) -> FloatArray:
        _, k, tau, moving = self._phase(t_s)
        v, a, j = (np.asarray(x)[k] for x in (self.speeds_radps, self.accels_radps2,
                                              self.jerks_radps3))
        return np.asarray(np.where(moving, v + tau * (a + tau * j / 2.0), 0.0),
                          dtype=np.float64)

    def alpha_radps2(self, t_s: ArrayLike) -> FloatArray:
        _, k, tau, moving = self._phase(t_s)
        a, j = (np.asarray(x)[k] for x in (self.accels_radps2, self.jerks_radps3))
        return np.asarray(np.where(moving, a + tau * j, 0.0), dtype=np.float64)

    def jerk_radps3(self, t_s: ArrayLike) -> FloatArray:
        _, k, _, moving = self._phase(t_s)
        return np.asarray(np.where(moving, np.asarray(self.jerks_radps3)[k], 0.0),
                          dtype=np.float64)

    @property
    def omega_max_radps(self) -> float:
        """The signed ω of largest magnitude: at a phase start or where α crosses zero."""
        starts = self._starts()[:-1]
        a, j, d = (np.asarray(x) for x in (self.accels_radps2[:-1], self.jerks_radps3,
                                           self.durations_s))
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = np.where(j != 0.0, -a / j, -1.0)
        inside = (tau > 0.0) & (tau < d)
        candidates = np.concatenate([starts, (starts + tau)[inside]])
        omega = self.omega_radps(candidates)
        return float(omega[np.argmax(np.abs(omega))])

    @property
    def peak_abs_alpha_radps2(self) -> float:
        """α is continuous and piecewise linear: its peak is at a phase boundary."""
        return float(np.max(np.abs(self.accels_radps2)))


def _input(theta_m_rad: float, limits: JerkLimits,
           minimum_duration_s: float | None) -> InputParameter:
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [theta_m_rad], [0.0], \
        [0.0]
    inp.max_velocity = [limits.max_speed_radps]
    inp.max_acceleration = [limits.max_accel_radps2]
    inp.max_jerk = [limits.max_jerk_radps3]
    inp.minimum_duration = minimum_duration_s
    return inp


def _trajectory(theta_m_rad: float, limits: JerkLimits,
                minimum_duration_s: float | None) -> Trajectory:
    trajectory = Trajectory(1)
    result = Ruckig(1).calculate(_input(theta_m_rad, limits, minimum_duration_s), trajectory)
    if result != Result.Working:
        raise RuckigProfileError(f"ruckig found no trajectory ({result}) for θ_m = "
                                 f"{theta_m_rad!r} rad within {limits}")
    return trajectory


def reached_limits(trajectory: Trajectory, limits: JerkLimits) -> tuple[str, ...]:
    """Which limits a trajectory's profile reaches (to 1e-9 relative): speed, acceleration,
    jerk (a rest-to-rest move always reaches its jerk limit)."""
    profile = trajectory.profiles[0][0]
    reached = []
    if max(abs(v) for v in profile.v) >= limits.max_speed_radps * (1 - 1e-9):
        reached.append(f"speed (max_speed = {limits.max_speed_radps:.6g} rad/s)")
    if max(abs(a) for a in profile.a) >= limits.max_accel_radps2 * (1 - 1e-9):
        reached.append(f"acceleration (max_accel = {limits.max_accel_radps2:.6g} rad/s²)")
    if max(abs(j) for j in profile.j) >= limits.max_jerk_radps3 * (1 - 1e-9):
        reached.append(f"jerk (max_jerk = {limits.max_jerk_radps3:.6g} rad/s³)")
    return tuple(reached)


def time_optimal_duration_s(theta_m_rad: float, limits: JerkLimits) -> float:
    """The shortest rest-to-rest move of θ_m within the limits (ruckig's), s."""
    return float(_trajectory(theta_m_rad, limits, None).duration)


def ruckig_profile(*, theta_m_rad: float, t_m_s: float, limits: JerkLimits) -> RuckigProfile:
    """ruckig's move 0 → θ_m of duration t_m within the limits; raises
    :class:`RuckigProfileError` naming the reached limits when the fastest takes longer."""
    if not math.isfinite(theta_m_rad) or theta_m_rad == 0.0:
        raise RuckigProfileError(f"theta_m_rad = {theta_m_rad!r}; give a finite angle ≠ 0")
    if not (math.isfinite(t_m_s) and t_m_s > 0.0):
        raise RuckigProfileError(f"t_m_s = {t_m_s!r}; give a motion time > 0 s")
    fastest = _trajectory(theta_m_rad, limits, None)
    if fastest.duration > t_m_s * (1.0 + DURATION_RTOL):
        raise RuckigProfileError(
            f"the fastest move within the limits takes {fastest.duration:.6g} s, more than "
            f"t_m = {t_m_s:.6g} s; it reaches the limit of "
            f"{', '.join(reached_limits(fastest, limits))}: raise those or lengthen t_m")
    trajectory = (fastest if fastest.duration >= t_m_s
                  else _trajectory(theta_m_rad, limits, t_m_s))
    sections = trajectory.profiles[0]
    if len(sections) != 1 or sections[0].brake.duration > 0.0:
        raise RuckigProfileError(f"ruckig returned {len(sections)} sections with a brake "
                                 "phase; a rest-to-rest move has one without")
    profile = sections[0]
    return RuckigProfile(theta_m_rad=theta_m_rad, t_m_s=t_m_s, limits=limits,
                         durations_s=tuple(profile.t), jerks_radps3=tuple(profile.j),
                         positions_rad=tuple(profile.p), speeds_radps=tuple(profile.v),
                         accels_radps2=tuple(profile.a))
