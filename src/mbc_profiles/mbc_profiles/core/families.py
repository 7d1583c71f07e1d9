"""Profile families by tag: how a trial's move is rebuilt from its family and parameters.

A trial is (arm, task, family tag, parameters as a name → float mapping); the registry
:data:`FAMILIES` maps each tag to a :class:`FamilySpec` whose ``build`` turns the parameters
and the move's task (:class:`MoveTask`: θ_m, t_m, the design f1) into a
:class:`~mbc_profiles.core.motion.MotionProfile`. The batch engine, the records, the trial
descriptor and the standalone server use only this, so a family added with
:func:`register_family` runs everywhere without a branch on its name.

The paper's families (SPEC §3) are registered here: M1 (r_z, ζ, r_c), M2 (r_n), M3 (r_z, ζ)
and TRAP (t_a, t_c, t_d, the plain trapezoid/triangle). A family's parameters are given in
its spec's order, which is also the order of the trial id's fields (``L363-M1-rz2-z0.3-rc0``)
and of the record's ``params``.

Beyond the paper (SPEC §7, issue 12), each for the task's θ_m and t_m and its design f1:

* ZV, ZVD, MZV, EI, EI2, EI3 (mbc_profiles.core.shapers): the shaper for (f1, ζ = ``zeta``)
  convolved with a symmetric trapezoid filling the rest of t_m, its cruise
  ``cruise_fraction`` of that (0: a triangle); EI also takes its ``tolerance`` V;
* SCURVE: the 7-segment S-curve (mbc_profiles.core.smooth_profiles.s_curve) with jerk time
  t_j = ``jerk_periods`` / f1 (1: the window's gain is zero at f1), symmetric, cruise
  ``cruise_fraction`` of t_m − t_j;
* RUCKIG: ruckig's jerk-limited move (mbc_profiles.core.ruckig_profile) of duration t_m
  (its ``minimum_duration``) within the limits ``speed_ratio`` · |θ_m| / t_m,
  ``accel_ratio`` · |θ_m| / t_m², ``jerk_ratio`` · |θ_m| / t_m³ (multiples of the task's
  natural scales, so one grid fits every task: a move exists only for ratios above 1, 4 and
  32, each with the others unlimited); infeasible, naming the limits to raise, when even the
  fastest move within them takes longer than t_m;
* POLY (4-5-6-7) and CYCLOIDAL: no parameters;
* REST: no motion over t_m (0 V; the sensor floor of SPEC §7, mbc_daq.core.analysis);
* OPT, OPT10, OPT20: the B-spline of :data:`OPT_WEIGHTS` inner weights ``w1`` … ``wN``
  (mbc_profiles.core.bspline.weights_profile: the shape, scaled to area θ_m). The three tags
  are the three designs of the comparison (nominal, minimax over plant f1 ± 10 %, ± 20 %;
  mbc_profiles.core.optimised finds the weights); the weights, not the optimisation's inputs,
  are the parameters, so any node rebuilds the very profile from the descriptor in
  microseconds, independent of the solver, its version and the plants it was run on. Their
  trial ids name the weights by a digest (:func:`params_digest`, ``L363-OPT10-h<12 hex>``):
  sixteen listed weights made ids of ~260 characters, longer than a bag directory's name
  may be (255 bytes); the descriptor and the record carry the weights in full.

A design that cannot be made (a shaper longer than t_m, ζ outside a formula's range, a jerk
time longer than the move) is returned infeasible with its reason, as the Modifications'.

**Families defined by data** (the second path). A move that no tuple of floats describes —
a joint trajectory's samples — registers a :class:`DefinedMove` instead of a builder: its
``build`` turns the *definition* (plain JSON values, carried exactly by the trial descriptor's
``profile_definition``) and the task into the move and the figures its record shows as
``params``; its ``id_suffix`` names the trial (``L363-trajectory-<digest>``).
:func:`mbc_profiles.core.doe.rebuild_trial` builds a trial of either kind, so the batch
engine, the descriptor, the server and resume take no branch on a family's name. The
``trajectory`` family (mbc_profiles.core.trajectory) is registered this way here.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from mbc_daq.core.analysis import REST_FAMILY
from mbc_profiles.core.bspline import BSplineProfile, weights_profile
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.profiles import (
    Family,
    Feasibility,
    ProfileDesign,
    modification_1,
    modification_2,
    modification_3,
    trapezoid,
)
from mbc_profiles.core.ruckig_profile import JerkLimits, RuckigProfile, ruckig_profile
from mbc_profiles.core.shapers import SHAPERS, ShapedProfile, Shaper, ei
from mbc_profiles.core.smooth_profiles import (
    CycloidalProfile,
    PolynomialProfile,
    SCurveProfile,
    s_curve,
)
from mbc_profiles.core.trajectory import (
    TrajectorySamples,
    trajectory_params,
    trajectory_profile,
)


class FamilyError(ValueError):
    """An unknown family tag, or parameters that do not fit the family; names them."""


@dataclass(frozen=True, kw_only=True)
class MoveTask:
    """The move a profile is designed for: θ_m in t_m, against the design frequency f1."""

    theta_m_rad: float
    t_m_s: float
    design_f1_hz: float | None
    """None only for a family that needs none (TRAP)."""


FamilyBuilder = Callable[[Mapping[str, float], MoveTask], MotionProfile]
"""(parameters by name, task) → the move; infeasible moves are returned, not raised."""


@dataclass(frozen=True)
class FamilyParam:
    """One parameter of a family: its name (as in records and descriptors) and its id tag."""

    name: str
    id_tag: str
    """Prefix of its value in the trial id, e.g. 'rz' in 'L363-M1-rz2-z0.3-rc0'."""


DefinedBuilder = Callable[[Mapping[str, Any], MoveTask, float],
                          tuple[MotionProfile, dict[str, float]]]
"""(definition, task, control rate f_c in Hz) → (the move, its record's parameters)."""


@dataclass(frozen=True)
class DefinedMove:
    """How a family defined by data builds its move (module doc: the second path)."""

    build: DefinedBuilder
    id_suffix: Callable[[Mapping[str, Any]], str]
    """The trial id's last field from the definition (it must hold no '-')."""


@dataclass(frozen=True)
class FamilySpec:
    """A profile family: its tag, its parameters in order, and how to build a move (from
    the parameters, ``build``; or, for a family defined by data, ``defined``)."""

    tag: str
    title: str
    params: tuple[FamilyParam, ...]
    build: FamilyBuilder | None = None
    needs_design_f1: bool = True
    defined: DefinedMove | None = None
    digest_id: bool = False
    """The trial id names the parameters by a digest (:func:`params_digest`) instead of
    listing them: for families of many parameters (the OPT weights), whose listed id would
    exceed a file name's 255 bytes (bags are named after trial ids)."""


    def __post_init__(self) -> None:
        if (self.build is None) == (self.defined is None):
            raise FamilyError(f"family {self.tag!r}: give exactly one of build (a family of "
                              "parameters) and defined (a family defined by data)")

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)


FAMILIES: dict[str, FamilySpec] = {}
"""Every known family by tag (the paper's, and any registered by another module)."""


def register_family(spec: FamilySpec) -> FamilySpec:
    """Add a family to :data:`FAMILIES` (a tag is registered once)."""
    if spec.tag in FAMILIES:
        raise FamilyError(f"family {spec.tag!r} is registered already")
    if not spec.tag or "-" in spec.tag:
        raise FamilyError(f"family tag {spec.tag!r} must be non-empty and hold no '-' "
                          "(trial ids use '-' between fields)")
    FAMILIES[spec.tag] = spec
    return spec


def family_spec(tag: str) -> FamilySpec:
    """The spec of a tag; the error lists the known tags."""
    try:
        return FAMILIES[tag]
    except KeyError:
        raise FamilyError(f"unknown profile family {tag!r}; known: "
                          f"{', '.join(FAMILIES)}") from None


def family_params(tag: str, params: Mapping[str, float]) -> dict[str, float]:
    """The parameters as floats in the family's order; names the missing or unknown ones."""
    spec = family_spec(tag)
    missing = [n for n in spec.param_names if n not in params]
    unknown = sorted(set(params) - set(spec.param_names))
    if missing or unknown:
        raise FamilyError(
            f"family {tag} takes parameters {', '.join(spec.param_names)}"
            + (f"; missing: {', '.join(missing)}" if missing else "")
            + (f"; unknown: {', '.join(unknown)}" if unknown else ""))
    out: dict[str, float] = {}
    for name in spec.param_names:
        value = params[name]
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                float(value)):
            raise FamilyError(f"family {tag} parameter {name} = {value!r} must be a finite "
                              "number")
        out[name] = float(value)
    return out


def build_profile(tag: str, params: Mapping[str, float], task: MoveTask) -> MotionProfile:
    """The move of a family for these parameters and task (infeasible designs included)."""
    spec = family_spec(tag)
    if spec.build is None:
        raise FamilyError(f"family {tag} is defined by data, not by parameters: build its "
                          "trials from their definition (mbc_profiles.core.doe.rebuild_trial)")
    values = family_params(tag, params)
    if spec.needs_design_f1 and task.design_f1_hz is None:
        raise FamilyError(f"family {tag} needs a design frequency f1 (design_f1_hz)")
    return spec.build(values, task)


def build_defined(tag: str, definition: Mapping[str, Any], task: MoveTask, *,
                  control_rate_hz: float) -> tuple[str, MotionProfile, dict[str, float]]:
    """(id suffix, move, record parameters) of a family defined by data."""
    spec = family_spec(tag)
    if spec.defined is None:
        raise FamilyError(f"family {tag} is built from its parameters "
                          f"({', '.join(spec.param_names)}), not from a definition")
    suffix = spec.defined.id_suffix(definition)
    profile, params = spec.defined.build(definition, task, control_rate_hz)
    return suffix, profile, params


def format_number(x: float) -> str:
    """Stable decimal text for ids: ≤ 10 significant digits, no trailing zeros, no '-0'."""
    if not math.isfinite(x):
        raise FamilyError(f"cannot format {x!r} in a trial id: values must be finite")
    text = f"{float(x):.10g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}e{int(exponent)}"
    return "0" if text in ("0", "-0") else text


DIGEST_ID_PREFIX = "h"
DIGEST_HEX_DIGITS = 12
"""A digest id's length: 48 bits of SHA-256 (two designs share an id with probability
≈ n² / 2⁴⁹: 2e-7 for ten thousand designs of one family on one arm)."""


def params_digest(params: Mapping[str, float], names: tuple[str, ...]) -> str:
    """The first DIGEST_HEX_DIGITS hex digits of the SHA-256 of the parameters in the
    family's order as a JSON array of floats (``repr``: the exact binary values), e.g.
    '[0.1, 0.25]'. Equal parameters give equal digests on every machine and Python."""
    text = json.dumps([float(params[n]) for n in names], allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:DIGEST_HEX_DIGITS]


def trial_id(arm_key: str, tag: str, params: Mapping[str, float]) -> str:
    """Readable, stable id of a trial: the arm, the family tag and each parameter's id tag
    and value in the family's order, e.g. 'L363-M1-rz2-z0.3-rc0', 'L363-TRAP-ta0.4-tc0-td0.4';
    for a :attr:`FamilySpec.digest_id` family the digest of its parameters instead,
    'L363-OPT10-h3f2a…' (its descriptor and record carry the parameters themselves)."""
    values = family_params(tag, params)
    spec = family_spec(tag)
    if spec.digest_id:
        return "-".join([arm_key, tag, DIGEST_ID_PREFIX + params_digest(values,
                                                                      spec.param_names)])
    fields = [f"{p.id_tag}{format_number(values[p.name])}" for p in spec.params]
    return "-".join([arm_key, tag, *fields])


_ID_NUMBER = r"(-?(?:\d+\.?\d*|\.\d+)(?:e-?\d+)?)"


def parse_trial_id(text: str) -> tuple[str, str, dict[str, float]]:
    """(arm, family tag, parameters) of a trial id of any registered family, on the grid or
    not: 'L363-M2-rn1.25' → ('L363', 'M2', {'r_n': 1.25}). FamilyError says what is wrong."""
    parts = text.split("-", 2)
    if len(parts) < 2:
        raise FamilyError(f"trial id {text!r} is not <arm>-<family>-<parameters>, e.g. "
                          "L363-M2-rn1.5")
    arm, tag = parts[0], parts[1]
    spec = family_spec(tag)
    rest = parts[2] if len(parts) == 3 else ""
    if spec.defined is not None:  # its id names the definition: checked against it later
        return arm, tag, {}
    if spec.digest_id:
        raise FamilyError(f"trial id {text!r}: family {tag} ids name their parameters by a "
                          "digest, which cannot be read back; the trial's parameters are in "
                          "its record (summary.json params) and its bag's descriptor")
    pattern = "-".join(re.escape(p.id_tag) + _ID_NUMBER for p in spec.params)
    match = re.fullmatch(pattern, rest)
    if match is None:
        example = "-".join(f"{p.id_tag}<{p.name}>" for p in spec.params)
        raise FamilyError(f"trial id {text!r}: family {tag} ids read {arm}-{tag}-{example}")
    return arm, tag, {p.name: float(v) for p, v in zip(spec.params, match.groups(), strict=True)}


def _f1(task: MoveTask) -> float:
    assert task.design_f1_hz is not None  # build_profile checked needs_design_f1
    return task.design_f1_hz


def _m1(p: Mapping[str, float], task: MoveTask) -> ProfileDesign:
    return modification_1(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s, f1_hz=_f1(task),
                          r_z=p["r_z"], zeta=p["zeta"], r_c=p["r_c"])


def _m2(p: Mapping[str, float], task: MoveTask) -> ProfileDesign:
    return modification_2(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s, f1_hz=_f1(task),
                          r_n=p["r_n"])


def _m3(p: Mapping[str, float], task: MoveTask) -> ProfileDesign:
    return modification_3(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s, f1_hz=_f1(task),
                          r_z=p["r_z"], zeta=p["zeta"])


def _trap(p: Mapping[str, float], task: MoveTask) -> ProfileDesign:
    """The durations are the parameters: t_m is their sum (the task's t_m is not used)."""
    return trapezoid(theta_m_rad=task.theta_m_rad, t_a_s=p["t_a_s"], t_c_s=p["t_c_s"],
                     t_d_s=p["t_d_s"])


def _trajectory(definition: Mapping[str, Any], task: MoveTask,
                control_rate_hz: float) -> tuple[MotionProfile, dict[str, float]]:
    """The samples as the task's move (θ_m, t_m): checked, infeasible with the reasons."""
    samples = TrajectorySamples.from_dict(dict(definition))
    profile = trajectory_profile(samples, theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s,
                                 control_rate_hz=control_rate_hz)
    return profile, trajectory_params(profile)


def _trajectory_id(definition: Mapping[str, Any]) -> str:
    """The first 10 hex digits of the samples' SHA-256 (a changed file is another trial)."""
    return TrajectorySamples.from_dict(dict(definition)).digest[:10]


for _spec in (
        FamilySpec(tag=Family.M1.value, title="Modification-1", build=_m1,
                   params=(FamilyParam("r_z", "rz"), FamilyParam("zeta", "z"),
                           FamilyParam("r_c", "rc"))),
        FamilySpec(tag=Family.M2.value, title="Modification-2", build=_m2,
                   params=(FamilyParam("r_n", "rn"),)),
        FamilySpec(tag=Family.M3.value, title="Modification-3", build=_m3,
                   params=(FamilyParam("r_z", "rz"), FamilyParam("zeta", "z"))),
        FamilySpec(tag=Family.TRAPEZOID.value, title="trapezoid", build=_trap,
                   needs_design_f1=False,
                   params=(FamilyParam("t_a_s", "ta"), FamilyParam("t_c_s", "tc"),
                           FamilyParam("t_d_s", "td"))),
        FamilySpec(tag=Family.TRAJECTORY.value, title="trajectory", params=(),
                   needs_design_f1=False,
                   defined=DefinedMove(build=_trajectory, id_suffix=_trajectory_id))):
    register_family(_spec)


def symmetric_trapezoid(theta_m_rad: float, t_m_s: float,
                        cruise_fraction: float) -> ProfileDesign:
    """t_c = cruise_fraction · t_m, the rest split evenly into t_a = t_d (0: a triangle)."""
    t_c = cruise_fraction * t_m_s
    ramp = 0.5 * (t_m_s - t_c)
    return trapezoid(theta_m_rad=theta_m_rad, t_a_s=ramp, t_c_s=t_c, t_d_s=ramp)


IDENTITY_SHAPER = Shaper(name="none", amplitudes=(1.0,), times_s=(0.0,), f_hz=math.inf,
                         zeta=0.0)


def infeasible_shaped(task: MoveTask, reason: str) -> ShapedProfile:
    """A shaped design that cannot be made: the task's t_m and θ_m, infeasible for reason."""
    base = symmetric_trapezoid(task.theta_m_rad, task.t_m_s, 0.0)
    return ShapedProfile(base=dataclasses.replace(base, feasibility=Feasibility((reason,))),
                         shaper=IDENTITY_SHAPER)


def shaped_design(shaper: Shaper, task: MoveTask, *, cruise_fraction: float) -> ShapedProfile:
    """The shaper ∗ a symmetric trapezoid of t_m − the shaper's duration (the shaped move
    lasts t_m); infeasible with its reason when the shaper leaves no time."""
    if not 0.0 <= cruise_fraction < 1.0:
        return infeasible_shaped(task, f"cruise_fraction = {cruise_fraction!r} is outside "
                                       "[0, 1)")
    base_t = task.t_m_s - shaper.duration_s
    if base_t <= 0.0:
        return infeasible_shaped(task, f"{shaper.name}: the shaper lasts "
                                       f"{shaper.duration_s:.4g} s, not less than t_m = "
                                       f"{task.t_m_s:.4g} s; lengthen t_m")
    return ShapedProfile(base=symmetric_trapezoid(task.theta_m_rad, base_t, cruise_fraction),
                         shaper=shaper)


def _shaper_builder(name: str) -> FamilyBuilder:
    formula = SHAPERS[name]

    def build(p: Mapping[str, float], task: MoveTask) -> ShapedProfile:
        try:
            shaper = (ei(_f1(task), p["zeta"], tolerance=p["tolerance"]) if name == "EI"
                      else formula(_f1(task), p["zeta"]))
        except ValueError as exc:  # ζ, f1 or V outside the formula's range: a reason
            return infeasible_shaped(task, str(exc))
        return shaped_design(shaper, task, cruise_fraction=p["cruise_fraction"])
    return build


def _scurve(p: Mapping[str, float], task: MoveTask) -> SCurveProfile | ShapedProfile:
    try:
        return s_curve(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s,
                       t_j_s=p["jerk_periods"] / _f1(task), accel_fraction=0.5,
                       cruise_fraction=p["cruise_fraction"])
    except ValueError as exc:  # a jerk time or cruise outside the move: a reason
        return infeasible_shaped(task, f"SCURVE: {exc}")


RUCKIG_RATIOS: tuple[tuple[str, str, int], ...] = (
    ("speed_ratio", "max speed", 1), ("accel_ratio", "max acceleration", 2),
    ("jerk_ratio", "max jerk", 3))
"""RUCKIG's parameters: (name, the limit it sets, n): the limit is ratio · |θ_m| / t_mⁿ."""


def natural_scale(task: MoveTask, n: int) -> float:
    """|θ_m| / t_mⁿ: the task's natural speed (n = 1), acceleration (2) and jerk (3)."""
    return abs(task.theta_m_rad) / task.t_m_s**n


def _ruckig(p: Mapping[str, float], task: MoveTask) -> RuckigProfile | ShapedProfile:
    bad = [f"{name} = {p[name]!r}" for name, _, _ in RUCKIG_RATIOS if not p[name] > 0.0]
    if bad:
        return infeasible_shaped(task, f"RUCKIG: {', '.join(bad)}; give ratios > 0 (limits "
                                       "as multiples of |θ_m|/t_m, |θ_m|/t_m², |θ_m|/t_m³)")
    v, a, j = (p[name] * natural_scale(task, n) for name, _, n in RUCKIG_RATIOS)
    try:
        return ruckig_profile(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s,
                              limits=JerkLimits(max_speed_radps=v, max_accel_radps2=a,
                                                max_jerk_radps3=j))
    except ValueError as exc:  # limits too low for t_m, θ_m = 0: a reason
        return infeasible_shaped(task, f"RUCKIG (speed_ratio {p['speed_ratio']:.6g}, "
                                       f"accel_ratio {p['accel_ratio']:.6g}, jerk_ratio "
                                       f"{p['jerk_ratio']:.6g}): {exc}")


def _poly(p: Mapping[str, float], task: MoveTask) -> PolynomialProfile:
    return PolynomialProfile(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s)


def _cycloidal(p: Mapping[str, float], task: MoveTask) -> CycloidalProfile:
    return CycloidalProfile(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s)


def _rest(p: Mapping[str, float], task: MoveTask) -> CycloidalProfile:
    """No motion over the task's t_m: ω ≡ 0, the command 0 V (a cycloid of θ_m = 0)."""
    return CycloidalProfile(theta_m_rad=0.0, t_m_s=task.t_m_s)


OPT_WEIGHTS = 16
"""Inner weights (= interior knots) of the registered OPT families (docs/COMPARE.md: the
reduction against the knot count, measured)."""
OPT_FAMILIES: tuple[str, ...] = ("OPT", "OPT10", "OPT20")


def weight_names(n: int) -> tuple[str, ...]:
    """'w1' … 'wN'."""
    return tuple(f"w{i}" for i in range(1, n + 1))


def weights_of(params: Mapping[str, float]) -> tuple[float, ...]:
    """The weights w1 … wN of an OPT family's parameters, in order."""
    return tuple(params[n] for n in weight_names(len(params)))


def _optimised(p: Mapping[str, float], task: MoveTask) -> BSplineProfile:
    return weights_profile(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s,
                           weights=weights_of(p))


_SHAPER_TITLES = {"ZV": "ZV shaper", "ZVD": "ZVD shaper", "MZV": "MZV shaper",
                  "EI": "EI shaper", "EI2": "2-hump EI shaper", "EI3": "3-hump EI shaper"}
_OPT_TITLES = {"OPT": "optimised B-spline (nominal)",
               "OPT10": "optimised B-spline (minimax, plant f1 ±10 %)",
               "OPT20": "optimised B-spline (minimax, plant f1 ±20 %)"}

for _name in SHAPERS:
    register_family(FamilySpec(
        tag=_name, title=f"{_SHAPER_TITLES[_name]} ∗ trapezoid", build=_shaper_builder(_name),
        params=(FamilyParam("zeta", "z"),
                *((FamilyParam("tolerance", "v"),) if _name == "EI" else ()),
                FamilyParam("cruise_fraction", "c"))))
register_family(FamilySpec(tag="SCURVE", title="7-segment S-curve", build=_scurve,
                           params=(FamilyParam("jerk_periods", "k"),
                                   FamilyParam("cruise_fraction", "c"))))
register_family(FamilySpec(tag="RUCKIG", title="ruckig jerk-limited move", build=_ruckig,
                           needs_design_f1=False,
                           params=(FamilyParam("speed_ratio", "v"),
                                   FamilyParam("accel_ratio", "a"),
                                   FamilyParam("jerk_ratio", "j"))))
register_family(FamilySpec(tag="POLY", title="4-5-6-7 polynomial", build=_poly, params=(),
                           needs_design_f1=False))
register_family(FamilySpec(tag="CYCLOIDAL", title="cycloidal", build=_cycloidal, params=(),
                           needs_design_f1=False))
register_family(FamilySpec(tag=REST_FAMILY, title="no motion (the sensor floor)", build=_rest,
                           params=(), needs_design_f1=False))
for _name in OPT_FAMILIES:
    register_family(FamilySpec(tag=_name, title=_OPT_TITLES[_name], build=_optimised,
                               needs_design_f1=False, digest_id=True,
                               params=tuple(FamilyParam(n, f"{n}_")
                                            for n in weight_names(OPT_WEIGHTS))))
