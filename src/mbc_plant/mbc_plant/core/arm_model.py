"""An arm as data (SPEC §6): the arm file format, its validation, its canonical form.

An arm file (YAML, docs/ARM_AND_TASK_FILES.md field by field) gives the link (length,
section, plies of named materials), the sensor, the joint stiffness, the drive (servo and
harmonic drive), Rayleigh damping, the model size and an optional mode-1 calibration target.
:func:`arm_from_text` reads it strictly (every field's path, unit and range in the message;
unknown keys refused) into an :class:`ArmModel`, the plant's one input besides the rig's
analog output and control rate. :func:`arm_to_mapping` is its canonical plain form (what the
trial descriptor carries and resume compares), read back by :func:`arm_from_mapping`, so an
arm round-trips exactly.

The paper's two arms are two such files shipped in ``share/mbc_plant/arms/``
(mbc_plant.arm_files finds them through the ament index; this module reads no paths).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from mbc_plant.core.definition_io import DefinitionError, Section, load_yaml_mapping
from mbc_plant.core.modal import DEFAULT_N_ELEMENTS, DEFAULT_N_MODES
from mbc_plant.core.rig import (
    ArmGeometry,
    HarmonicDrive,
    Ply,
    PlyLayer,
    Rig,
    RigParameterError,
    ServoDrive,
)

ARM_FILE_VERSION = 1
ARM_KEY = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,31}$")
"""An arm's name: it starts every trial id (``<arm>-<family>-…``), so no '-' in it."""

MAX_MODES = 12
MAX_ELEMENTS = 400


class ArmModelError(DefinitionError):
    """An arm file or definition is invalid; the message names the field path."""


@dataclass(frozen=True)
class ArmModel:
    """One arm on its drive: everything the plant is built from, but the rig's output stage
    and control rate (which the sweep sets)."""

    key: str
    geometry: ArmGeometry
    servo: ServoDrive
    gearbox: HarmonicDrive
    n_modes: int = DEFAULT_N_MODES
    n_elements: int = DEFAULT_N_ELEMENTS
    calibrate_f1_hz: float | None = None
    """Mode-1 calibration target (model updating); None: the first-principles plant."""
    published_sim_hz: tuple[float, ...] | None = None
    """Published simulated frequencies (the paper's Table 2), for the modal comparison only."""
    published_exp_hz: tuple[float, ...] | None = None
    """Published measured frequencies (Table 2), for the modal comparison only."""
    source: str = field(default="", compare=False)
    """Where it was read from (messages only)."""

    @property
    def length_mm(self) -> int:
        return round(self.geometry.length_m * 1000.0)

    @property
    def has_table2(self) -> bool:
        return self.published_sim_hz is not None and self.published_exp_hz is not None

    def rig(self, *, base: Rig | None = None) -> Rig:
        """The rig with this arm's drive: base's output and control rate, this servo and
        gearbox."""
        b = base if base is not None else Rig()
        return dataclasses.replace(b, servo=self.servo, gearbox=self.gearbox)


def _key_problem(text: str) -> str:
    return "" if ARM_KEY.match(text) else (
        "must start with a letter and hold only letters, digits and '_' (≤ 32 characters; "
        "it starts every trial id, where '-' separates fields)")


_MATERIAL_FIELDS: tuple[tuple[str, str], ...] = (
    ("density_kgpm3", "kg/m³"), ("e1_pa", "Pa"), ("e2_pa", "Pa"), ("e3_pa", "Pa"),
    ("nu12", "1"), ("nu13", "1"), ("nu23", "1"), ("g12_pa", "Pa"), ("g13_pa", "Pa"),
    ("g23_pa", "Pa"))

_SERVO_FIELDS: tuple[tuple[str, str], ...] = (
    ("vcm_rpm", "r/min"), ("vc_full_scale_v", "V"), ("speed_loop_bandwidth_hz", "Hz"),
    ("speed_loop_integral_ratio", "1"), ("speed_loop_rate_hz", "Hz"), ("rated_torque_nm", "N·m"),
    ("max_torque_nm", "N·m"), ("rated_speed_rpm", "r/min"), ("max_speed_rpm", "r/min"),
    ("rotor_inertia_kgm2", "kg·m²"))


def _material(s: Section) -> Ply:
    values: dict[str, float] = {}
    for name, unit in _MATERIAL_FIELDS:
        if name.startswith("nu"):
            values[name] = s.number(name, unit=unit, gt=-1.0, lt=1.0)
        else:
            values[name] = s.number(name, unit=unit, gt=0.0)
    s.done()
    return Ply(**values)


def _triple(values: tuple[float, ...] | None) -> tuple[float, float, float] | None:
    return None if values is None else (values[0], values[1], values[2])


def arm_from_mapping(data: Mapping[str, Any], *, source: str = "arm") -> ArmModel:
    """Validate a parsed arm file (or :func:`arm_to_mapping`'s dict) into an ArmModel."""
    top = Section(data, path="", source=source)
    version = top.integer("arm_file_version", low=1, high=ARM_FILE_VERSION)
    assert version == ARM_FILE_VERSION
    key = top.text("name", what="the arm's name, e.g. L420", check=_key_problem)
    length = top.number("length_m", unit="m", gt=0.0, le=10.0)
    section = top.section("section", what="width_m and thickness_m, m")
    width = section.number("width_m", unit="m", gt=0.0)
    thickness = section.number("thickness_m", unit="m", gt=0.0)
    section.done()
    materials_section = top.section("materials", what="named ply materials")
    materials: dict[str, Ply] = {}
    for name in materials_section.field_names():
        materials[str(name)] = _material(materials_section.section(
            str(name), what="a material's constants"))
    if not materials:
        raise ArmModelError(f"{source}: materials is empty: name at least one material")
    layers: list[PlyLayer] = []
    for ply in top.sections("plies", what="material, angle_deg, thickness_m per ply"):
        material = ply.text("material", what="the name of a material under materials",
                            check=lambda m: "" if m in materials else
                            f"is not under materials (known: {', '.join(materials)})")
        angle = ply.number("angle_deg", unit="deg", ge=-90.0, le=90.0)
        ply_t = ply.number("thickness_m", unit="m", gt=0.0)
        ply.done()
        layers.append(PlyLayer(material=materials[material], angle_deg=angle,
                               thickness_m=ply_t))
    total = sum(p.thickness_m for p in layers)
    if not math.isclose(total, thickness, rel_tol=1e-9):
        raise ArmModelError(f"{source}: plies: the thicknesses add up to {total:.6g} m, but "
                            f"section.thickness_m = {thickness:g} m; make them equal")
    sensor = top.section("sensor", what="mass_kg, distance_from_tip_m and its inertia")
    mass = sensor.number("mass_kg", unit="kg", ge=0.0)
    from_tip = sensor.number("distance_from_tip_m", unit="m", ge=0.0, le=length)
    inertias = _triple(sensor.numbers("rotary_inertias_kgm2", unit="kg·m²", length=3, ge=0.0,
                                      optional=True))
    if inertias is None:
        housing = _triple(sensor.numbers("housing_m", unit="m", length=3, ge=0.0))
        assert housing is not None
        mount = sensor.number("mount_offset_m", unit="m", ge=0.0, le=1.0)
    else:
        housing, mount = (0.0, 0.0, 0.0), 0.0  # unused: the inertias are given
    sensor.done()
    joint_k = top.number("joint_stiffness_nm_per_rad", unit="N·m/rad", gt=0.0)
    drive = top.section("drive", what="gear ratio, torque limits, VCM and the speed loop")
    ratio = drive.number("gear_ratio", unit="1", gt=0.0)
    max_out = drive.number("max_output_torque_nm", unit="N·m", gt=0.0)
    servo_values = {name: drive.number(name, unit=unit, gt=0.0) for name, unit in _SERVO_FIELDS}
    drive.done()
    damping = top.section("damping", what="rayleigh_alpha_per_s and rayleigh_beta_s")
    alpha = damping.number("rayleigh_alpha_per_s", unit="1/s", ge=0.0)
    beta = damping.number("rayleigh_beta_s", unit="s", ge=0.0)
    damping.done()
    model = top.optional_section("model")
    n_modes = DEFAULT_N_MODES if model is None else model.integer(
        "n_modes", low=1, high=MAX_MODES, default=DEFAULT_N_MODES)
    n_elements = DEFAULT_N_ELEMENTS if model is None else model.integer(
        "n_elements", low=4, high=MAX_ELEMENTS, default=DEFAULT_N_ELEMENTS)
    if model is not None:
        model.done()
    calibration = top.optional_section("calibration")
    target = None
    if calibration is not None:
        target = calibration.optional_number("mode1_target_hz", unit="Hz", gt=0.0)
        calibration.done()
    published = top.optional_section("published_frequencies_hz")
    sim = exp = None
    if published is not None:
        sim = published.numbers("simulated", unit="Hz", gt=0.0)
        exp = published.numbers("measured", unit="Hz", gt=0.0)
        published.done()
    top.done()
    try:
        geometry = ArmGeometry(
            length_m=length, width_m=width, thickness_m=thickness,
            layup_deg=tuple(p.angle_deg for p in layers), ply=layers[0].material,
            sensor_mass_kg=mass, sensor_offset_from_tip_m=from_tip, sensor_housing_m=housing,
            sensor_mount_offset_m=mount, rayleigh_alpha_per_s=alpha, rayleigh_beta_s=beta,
            plies=tuple(layers), sensor_inertias_kgm2=inertias)
        servo = ServoDrive(**servo_values)
        gearbox = HarmonicDrive(ratio=ratio, stiffness_nm_per_rad=joint_k,
                                max_output_torque_nm=max_out)
    except RigParameterError as err:
        raise ArmModelError(f"{source}: {err}") from None
    return ArmModel(key=key, geometry=geometry, servo=servo, gearbox=gearbox, n_modes=n_modes,
                    n_elements=n_elements, calibrate_f1_hz=target, published_sim_hz=sim,
                    published_exp_hz=exp, source=source)


def arm_from_text(text: str, *, source: str) -> ArmModel:
    """Parse an arm file's text (``source`` names it in every message)."""
    return arm_from_mapping(load_yaml_mapping(text, source=source), source=source)


def arm_to_mapping(arm: ArmModel) -> dict[str, Any]:
    """The canonical plain form of an arm (the file's structure; materials named m0, m1, …
    in order of first use): :func:`arm_from_mapping` gives the same ArmModel back."""
    g = arm.geometry
    names: dict[Ply, str] = {}
    for layer in g.layers:
        names.setdefault(layer.material, f"m{len(names)}")
    sensor: dict[str, Any] = {"mass_kg": g.sensor_mass_kg,
                              "distance_from_tip_m": g.sensor_offset_from_tip_m}
    if g.sensor_inertias_kgm2 is not None:
        sensor["rotary_inertias_kgm2"] = list(g.sensor_inertias_kgm2)
    else:
        sensor["housing_m"] = list(g.sensor_housing_m)
        sensor["mount_offset_m"] = g.sensor_mount_offset_m
    out: dict[str, Any] = {
        "arm_file_version": ARM_FILE_VERSION, "name": arm.key, "length_m": g.length_m,
        "section": {"width_m": g.width_m, "thickness_m": g.thickness_m},
        "materials": {name: dataclasses.asdict(ply) for ply, name in names.items()},
        "plies": [{"material": names[p.material], "angle_deg": p.angle_deg,
                   "thickness_m": p.thickness_m} for p in g.layers],
        "sensor": sensor,
        "joint_stiffness_nm_per_rad": arm.gearbox.stiffness_nm_per_rad,
        "drive": {"gear_ratio": arm.gearbox.ratio,
                  "max_output_torque_nm": arm.gearbox.max_output_torque_nm,
                  **{name: getattr(arm.servo, name) for name, _ in _SERVO_FIELDS}},
        "damping": {"rayleigh_alpha_per_s": g.rayleigh_alpha_per_s,
                    "rayleigh_beta_s": g.rayleigh_beta_s},
        "model": {"n_modes": arm.n_modes, "n_elements": arm.n_elements},
        "calibration": {"mode1_target_hz": arm.calibrate_f1_hz},
    }
    if arm.published_sim_hz is not None and arm.published_exp_hz is not None:
        out["published_frequencies_hz"] = {"simulated": list(arm.published_sim_hz),
                                           "measured": list(arm.published_exp_hz)}
    return out


def arm_to_json(arm: ArmModel) -> str:
    """The canonical form as compact JSON (floats as repr: exact)."""
    return json.dumps(arm_to_mapping(arm), allow_nan=False, separators=(",", ":"))


def arm_from_json(text: str, *, source: str = "arm definition") -> ArmModel:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise ArmModelError(f"{source}: not JSON: {err}") from None
    if not isinstance(data, dict):
        raise ArmModelError(f"{source}: not a JSON object")
    return arm_from_mapping(data, source=source)


def arm_digest(arm: ArmModel) -> str:
    """SHA-256 of the canonical JSON: equal exactly when the definitions are."""
    return hashlib.sha256(arm_to_json(arm).encode()).hexdigest()
