"""The trial descriptor: what every node needs to reset for one trial, and its message codec.

Published by the server on ``/mbc/trial`` (diagnostic_msgs/DiagnosticStatus, transient_local)
at the start of every trial: ``name`` = trial_id, ``hardware_id`` = sweep id, ``message`` =
"trial <id>", ``level`` OK, ``values`` = one KeyValue per field below in a fixed order.
Floats are written with ``repr`` so they round-trip exactly; ``none`` stands for an absent
value; ``params`` is JSON. An *abort* is the same message with level STALE, the aborted
trial's id as name, ``message`` = "abort: <reason>" and no values.

It lives in mbc_plant (the lowest package) so the plant, the DAQ and the server share one
codec. It holds plain values only (no mbc_daq/mbc_profiles types): the G-Link node builds its
GLinkConfig from the ``daq_*`` fields, the plant node its PlantModel from ``arm``, ``rig.*``
and ``plant_*``; mbc_profiles.trial_msg builds descriptors from a Trial and SweepSettings.
Offline analysis (mbc_daq.offline) reads a bag's descriptor with this codec too: from its
``/mbc/trial`` message, else from metadata.yaml custom_data (:meth:`TrialDescriptor.to_json`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from mbc_plant.core.arm_model import ArmModel, ArmModelError, arm_from_json
from mbc_plant.core.rig import AnalogOutput, HarmonicDrive, Rig, ServoDrive
from mbc_plant.rig_cdr import DiagnosticFields, encode_diagnostic_status

DESCRIPTOR_VERSION = 3
"""2: the arm and task definitions travel (arm_definition, task_definition; issue 11).
3: the move's own definition (profile_definition: a trajectory's samples) and the arm's
reference rule (reference_rule) travel too."""
NONE_TEXT = "none"

LEVEL_OK = 0
LEVEL_WARN = 1
LEVEL_ERROR = 2
LEVEL_STALE = 3
"""diagnostic_msgs/DiagnosticStatus levels (bytes in the message)."""

_RIG_PARTS: tuple[tuple[str, type[Any]], ...] = (
    ("output", AnalogOutput), ("servo", ServoDrive), ("gearbox", HarmonicDrive))


class DescriptorError(ValueError):
    """A trial descriptor is incomplete or holds a value that does not parse or is out of
    range; the message names the key."""


@dataclass(frozen=True)
class TrialDescriptor:
    """Everything a trial's nodes must agree on (SI units; see the module docstring)."""

    trial_id: str
    sweep_id: str
    trial_index: int
    """Position of the trial in its sweep (0-based)."""
    arm: str
    family: str
    params: Mapping[str, float]
    design_f1_hz: float | None
    """Profile design frequency (None for a plain trapezoid)."""
    theta_m_rad: float
    t_m_s: float
    t_r_s: float
    t_a_s: float | None
    t_c_s: float | None
    t_d_s: float | None
    """A trapezoidal design's durations (the paper's families, TRAP); None for other moves."""
    omega_max_radps: float
    n_ticks: int
    control_rate_hz: float
    progress_every_ticks: int
    """M: the G-Link and the analyzer report progress every M ticks and at the last."""
    daq_rate_hz: float
    daq_start_offset_s: float
    daq_clock_drift_ppm: float
    daq_anti_alias_hz: float | None
    daq_range_g: float
    daq_bits: int
    noise_rms_mg: float
    noise_seed: int
    """The trial's own noise seed (mbc_profiles.core.trial.trial_seed)."""
    cutoff_hz: float
    filter_order: int
    plant_calibrate_f1_hz: float | None
    plant_n_modes: int
    plant_n_elements: int
    arm_definition: str
    """The arm's whole definition (mbc_plant.core.arm_model.arm_to_json): the plant is built
    from it, so a node started alone and a bag's re-analysis need no arm file."""
    task_definition: str
    """The task's whole definition as JSON (mbc_profiles.core.task.task_to_mapping), or
    '{}' for a trial that has none; read by mbc_profiles."""
    bag_dir: str
    rig: Rig = field(default_factory=Rig)
    """Output, servo and gearbox; its control rate is ``control_rate_hz``."""
    profile_definition: str = "{}"
    """A move defined by data rather than by ``params`` (the trajectory family: its samples,
    mbc_profiles.core.trajectory.TrajectorySamples.to_dict) as JSON, floats exactly
    (repr); '{}' for a family of parameters. mbc_profiles.trial_msg.trial_from_descriptor
    rebuilds the trial's move from family, params, the move fields and this."""
    reference_rule: str = "{}"
    """The rule that picks this trial's arm's reference (mbc_daq.core.analysis.rule_to_mapping:
    the task file's r_z, ζ, the sweep's reference:=none or named trial) as JSON; '{}' = not
    stated (the paper's rule). Offline analysis of the bags applies it."""

    def __post_init__(self) -> None:
        if not self.trial_id:
            raise DescriptorError("trial_id is empty")
        for name in ("n_ticks", "progress_every_ticks", "daq_bits", "filter_order",
                     "plant_n_modes", "plant_n_elements"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise DescriptorError(f"{name} = {value!r} must be an integer ≥ 1")
        if isinstance(self.trial_index, bool) or self.trial_index < 0:
            raise DescriptorError(f"trial_index = {self.trial_index!r} must be ≥ 0")
        if isinstance(self.noise_seed, bool) or self.noise_seed < 0:
            raise DescriptorError(f"noise_seed = {self.noise_seed!r} must be an integer ≥ 0")
        if self.design_f1_hz is not None and not (
                math.isfinite(self.design_f1_hz) and self.design_f1_hz > 0.0):
            raise DescriptorError(f"design_f1_hz = {self.design_f1_hz!r} must be finite and > 0")
        for name in ("t_m_s", "t_r_s", "control_rate_hz", "daq_rate_hz",
                     "daq_range_g", "cutoff_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise DescriptorError(f"{name} = {value!r} must be finite and > 0")
        if self.rig.control_rate_hz != self.control_rate_hz:
            raise DescriptorError(
                f"rig.control_rate_hz = {self.rig.control_rate_hz!r} differs from "
                f"control_rate_hz = {self.control_rate_hz!r}")
        if not self.bag_dir:
            raise DescriptorError("bag_dir is empty: the analyzer needs a directory")
        if self.arm_model.key != self.arm:
            raise DescriptorError(f"arm_definition names arm {self.arm_model.key!r}, not "
                                  f"arm = {self.arm!r}")
        for name in ("task_definition", "profile_definition", "reference_rule"):
            json_object(self, name)

    @functools.cached_property
    def arm_model(self) -> ArmModel:
        """The arm, parsed from arm_definition (DescriptorError naming the field)."""
        try:
            return _arm_of_definition(self.arm_definition)
        except ArmModelError as err:
            raise DescriptorError(str(err)) from None

    def json_field(self, name: str) -> dict[str, Any]:
        """A JSON-object field (task_definition, profile_definition, reference_rule) parsed."""
        return json_object(self, name)

    # -- codec -------------------------------------------------------------------------------

    def to_key_values(self) -> list[tuple[str, str]]:
        """(key, value) strings in the fixed order of the fields (rig.* last but bag_dir)."""
        pairs: list[tuple[str, str]] = [("descriptor_version", str(DESCRIPTOR_VERSION))]
        for f in dataclasses.fields(self):
            if f.name in ("trial_id", "sweep_id", "rig", "bag_dir"):
                continue
            value = getattr(self, f.name)
            if f.name == "params":
                text = json.dumps({k: float(v) for k, v in sorted(value.items())},
                                  allow_nan=False)
            else:
                text = _text(value)
            pairs.append((f.name, text))
        for part_name, _ in _RIG_PARTS:
            part = getattr(self.rig, part_name)
            for f in dataclasses.fields(part):
                pairs.append((f"rig.{part_name}.{f.name}", _text(getattr(part, f.name))))
        pairs.append(("bag_dir", self.bag_dir))
        return pairs

    @classmethod
    def from_key_values(cls, *, trial_id: str, sweep_id: str,
                        pairs: Iterable[tuple[str, str]]) -> TrialDescriptor:
        """Parse the values of a /mbc/trial message (see to_key_values)."""
        data: dict[str, str] = {}
        for key, value in pairs:
            if key in data:
                raise DescriptorError(f"key {key!r} appears twice")
            data[key] = value
        version = data.pop("descriptor_version", None)
        if version != str(DESCRIPTOR_VERSION):
            raise DescriptorError(f"descriptor_version = {version!r}; this node reads "
                                  f"version {DESCRIPTOR_VERSION} (update the nodes together)")
        kwargs: dict[str, Any] = {"trial_id": trial_id, "sweep_id": sweep_id}
        hints = {f.name: f for f in dataclasses.fields(cls)}
        for name, f in hints.items():
            if name in ("trial_id", "sweep_id", "rig"):
                continue
            if name not in data:
                raise DescriptorError(f"key {name!r} is missing")
            text = data.pop(name)
            kwargs[name] = _parse_field(name, str(f.type), text)
        parts: dict[str, Any] = {}
        for part_name, part_type in _RIG_PARTS:
            default = part_type()
            values: dict[str, Any] = {}
            for f in dataclasses.fields(part_type):
                key = f"rig.{part_name}.{f.name}"
                if key not in data:
                    raise DescriptorError(f"key {key!r} is missing")
                values[f.name] = _parse_like(key, getattr(default, f.name), data.pop(key))
            try:
                parts[part_name] = part_type(**values)
            except ValueError as err:
                raise DescriptorError(f"rig.{part_name}: {err}") from None
        if data:
            raise DescriptorError(f"unknown key(s) {', '.join(sorted(data))}")
        try:
            kwargs["rig"] = Rig(control_rate_hz=kwargs["control_rate_hz"], **parts)
        except ValueError as err:
            raise DescriptorError(f"rig: {err}") from None
        return cls(**kwargs)

    def to_mapping(self) -> dict[str, str]:
        """trial_id, sweep_id and every key/value as strings (e.g. for bag custom_data)."""
        return {"trial_id": self.trial_id, "sweep_id": self.sweep_id,
                **dict(self.to_key_values())}

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> TrialDescriptor:
        """Parse :meth:`to_mapping`'s dict (every value a string)."""
        values = dict(data)
        ids = {key: values.pop(key, None) for key in ("trial_id", "sweep_id")}
        for key, value in (*ids.items(), *values.items()):
            if not isinstance(value, str):
                raise DescriptorError(f"{key} = {value!r} must be a string")
        return cls.from_key_values(trial_id=str(ids["trial_id"]),
                                   sweep_id=str(ids["sweep_id"]), pairs=values.items())

    def to_json(self) -> str:
        """:meth:`to_mapping` as JSON: the descriptor in a bag's metadata.yaml custom_data."""
        return json.dumps(self.to_mapping(), allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> TrialDescriptor:
        """Parse :meth:`to_json`'s text."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise DescriptorError(f"not JSON: {err}") from None
        if not isinstance(data, dict):
            raise DescriptorError(f"{text[:40]!r}… is not a JSON object")
        return cls.from_mapping(data)


@functools.lru_cache(maxsize=16)
def _arm_of_definition(text: str) -> ArmModel:
    """An arm_definition parsed (an ArmModel is immutable): every trial of an arm carries the
    same text, which the sweep's plan and each node would otherwise validate anew (≈ 0.3 ms)."""
    return arm_from_json(text, source="descriptor arm_definition")


def json_object(descriptor: TrialDescriptor, name: str) -> dict[str, Any]:
    """The field ``name`` of a descriptor parsed as a JSON object (DescriptorError naming it)."""
    try:
        value = json.loads(getattr(descriptor, name))
    except json.JSONDecodeError as err:
        raise DescriptorError(f"{name} is not JSON: {err}") from None
    if not isinstance(value, dict):
        raise DescriptorError(f"{name} must be a JSON object")
    return value


def _text(value: Any) -> str:
    if value is None:
        return NONE_TEXT
    if isinstance(value, bool):
        raise DescriptorError(f"boolean {value!r} has no descriptor encoding")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise DescriptorError(f"{value!r} is not finite")
        return repr(value)
    return str(value)


def _parse_field(name: str, type_text: str, text: str) -> Any:
    optional = "None" in type_text
    if optional and text == NONE_TEXT:
        return None
    if name == "params":
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as err:
            raise DescriptorError(f"params is not JSON: {err}") from None
        if not isinstance(raw, dict) or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in raw.values()):
            raise DescriptorError(f"params = {text!r} must be a JSON object of numbers")
        return {str(k): float(v) for k, v in raw.items()}
    if type_text.startswith("int"):
        return _parse_int(name, text)
    if type_text.startswith("float"):
        return _parse_float(name, text)
    return text


def _parse_like(name: str, default: Any, text: str) -> Any:
    if isinstance(default, int) and not isinstance(default, bool):
        return _parse_int(name, text)
    return _parse_float(name, text)


def _parse_int(name: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise DescriptorError(f"{name} = {text!r} is not an integer") from None


def _parse_float(name: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise DescriptorError(f"{name} = {text!r} is not a number") from None
    if not math.isfinite(value):
        raise DescriptorError(f"{name} = {text!r} must be finite")
    return value


# -- DiagnosticStatus ------------------------------------------------------------------------
# The envelope of every rig message of this type (descriptor, abort, and the reports of
# mbc_plant.rig_reports). diagnostic_msgs is imported where a message is built, so that this
# module and rig_reports stay importable without ROS (plain-data modules hold descriptors).

def diagnostic_status(*, level: int, name: str, message: str, hardware_id: str,
                      pairs: Iterable[tuple[str, str]] = ()) -> Any:
    """A diagnostic_msgs/DiagnosticStatus with its KeyValues from (key, value) strings."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    return DiagnosticStatus(level=bytes([level]), name=name, message=message,
                            hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=v) for k, v in pairs])


def status_pairs(status: Any) -> list[tuple[str, str]]:
    """A DiagnosticStatus's KeyValues as (key, value) strings, in order."""
    return [(str(kv.key), str(kv.value)) for kv in status.values]


def _descriptor_fields(descriptor: TrialDescriptor) -> DiagnosticFields:
    return DiagnosticFields(level=LEVEL_OK, name=descriptor.trial_id,
                            message=f"trial {descriptor.trial_id}",
                            hardware_id=descriptor.sweep_id,
                            values=tuple(descriptor.to_key_values()))


def descriptor_to_status(descriptor: TrialDescriptor) -> Any:
    """The /mbc/trial message of a descriptor (level OK)."""
    f = _descriptor_fields(descriptor)
    return diagnostic_status(level=f.level, name=f.name, message=f.message,
                             hardware_id=f.hardware_id, pairs=f.values)


def descriptor_to_cdr(descriptor: TrialDescriptor) -> bytes:
    """The serialized :func:`descriptor_to_status` (rclpy's bytes, padding zeroed:
    mbc_plant.rig_cdr.encode_diagnostic_status), without building the message's ≈ 50
    KeyValue objects first."""
    f = _descriptor_fields(descriptor)
    return encode_diagnostic_status(level=f.level, name=f.name, message=f.message,
                                    hardware_id=f.hardware_id, values=f.values)


def abort_status(*, trial_id: str, sweep_id: str, reason: str) -> Any:
    """The /mbc/trial message that aborts a trial (level STALE): nodes stop and go idle."""
    return diagnostic_status(level=LEVEL_STALE, name=trial_id, message=f"abort: {reason}",
                             hardware_id=sweep_id)


def status_level(status: Any) -> int:
    """The level of a DiagnosticStatus as an int (rclpy gives a 1-byte bytes value)."""
    level = status.level
    return level[0] if isinstance(level, bytes | bytearray) else int(level)


def is_abort(status: Any) -> bool:
    return status_level(status) == LEVEL_STALE


def descriptor_from_status(status: Any) -> TrialDescriptor:
    """Parse a /mbc/trial message (not an abort)."""
    if is_abort(status):
        raise DescriptorError(f"/mbc/trial for {status.name!r} is an abort, not a descriptor")
    return TrialDescriptor.from_key_values(
        trial_id=str(status.name), sweep_id=str(status.hardware_id), pairs=status_pairs(status))
