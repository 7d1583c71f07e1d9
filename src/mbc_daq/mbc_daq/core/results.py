"""A sweep's results: the typed records of ``summary.json`` and their one JSON codec.

One schema (version :data:`SCHEMA_VERSION`, docs/RESULTS.md field by field) for everyone:
the sweeps (mbc_profiles fills :class:`TrialRecord` from its trials and
:func:`SweepSummary.to_json` writes the file), resume (reads rows back with
:meth:`TrialRecord.from_mapping`), and the report, which reads these objects directly, in
process or through :func:`load_summary` from disk. It lives in mbc_daq, the lower of the
two packages that need it, and imports no ROS.

Decoding validates every field against its declared type and names it in the error
(``summary.json: trials[3] (L363-M2-rn1): rms_mps2 = 'x' is not a number``); unknown keys are
refused, and only fields with a default may be absent (rows written before
``residual_metrics`` existed read as ``None``). Encoding is ``dataclasses.asdict`` in field
order, floats as ``repr``, two-space indentation: loading a file and writing it again gives
the same bytes.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from mbc_daq.core.residual_metrics import ResidualMetrics

SCHEMA_VERSION = 1
"""The summary.json schema this code writes and reads."""

PLANT_VARIANTS_KEY = "plant_variants"
"""``extra`` key of a sweep with plant variants (SPEC §7 robustness): variant arm →
{"arm": its nominal arm, "f1_scale": …, "damping_scale": …}."""

STATUS_OK = "ok"
STATUS_INFEASIBLE = "infeasible"
STATUS_FAILED = "failed"
STATUSES = (STATUS_OK, STATUS_INFEASIBLE, STATUS_FAILED)
"""A trial's status: it ran; its design cannot be run; it was feasible but did not finish."""


class ResultsSchemaError(ValueError):
    """A summary.json (or one of its rows) does not match the schema; names the field."""


@dataclass(frozen=True)
class TrialRecord:
    """One row of results (SI units; None where a figure does not exist)."""

    trial_id: str
    arm: str
    length_mm: int
    family: str
    params: Mapping[str, float]
    status: str
    """One of :data:`STATUSES`."""
    feasible: bool
    reason: str
    t_a_s: float | None
    t_c_s: float | None
    t_d_s: float | None
    omega_max_radps: float | None
    peak_command_v: float | None
    rms_mps2: float | None
    saturation_count: int
    torque_saturated_ticks: int | None
    """None only in a report rebuilt from bags without the sweep's summary.json."""
    peak_motor_torque_nm: float | None
    peak_gearbox_torque_nm: float | None
    n_samples: int
    bag: str | None = None
    reduction_pct: float | None = None
    comparable: bool = False
    is_reference: bool = False
    note: str = ""
    residual_metrics: ResidualMetrics | None = None
    """Peak, settling time, spectrum peak and log-decrement damping of the residual window;
    None unless ok (and in rows written before this field existed)."""

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ResultsSchemaError(f"trial {self.trial_id}: status {self.status!r} is not "
                                     f"one of {', '.join(STATUSES)}")

    @property
    def has_rms(self) -> bool:
        """Whether the row has a usable residual RMS (finite, ≥ 0)."""
        r = self.rms_mps2
        return r is not None and math.isfinite(r) and r >= 0.0

    @classmethod
    def failed(cls, trial_id: str, *, arm: str, length_mm: int, family: str,
               params: Mapping[str, float], reason: str) -> TrialRecord:
        """A trial that could not be run to the end (the error is the reason)."""
        return cls(trial_id=trial_id, arm=arm, length_mm=length_mm,
                   family=family, params=dict(params), status=STATUS_FAILED, feasible=True,
                   reason=reason, t_a_s=None, t_c_s=None, t_d_s=None, omega_max_radps=None,
                   peak_command_v=None, rms_mps2=None, saturation_count=0,
                   torque_saturated_ticks=0, peak_motor_torque_nm=None,
                   peak_gearbox_torque_nm=None, n_samples=0)

    @classmethod
    def from_mapping(cls, data: Any, *, where: str = "trial") -> TrialRecord:
        """One entry of summary.json ``trials`` (ResultsSchemaError naming the field)."""
        return _decode(cls, data, where=where)


@dataclass(frozen=True)
class ArmSummary:
    """Per-arm facts every report states (None: not recorded where the data came from,
    e.g. a report rebuilt from bags alone)."""

    arm: str
    length_mm: int | None
    theta_m_deg: float | None
    t_m_s: float | None
    design_f1_hz: float | None
    plant_f1_hz: float | None
    """The plant as run (calibrated unless the sweep said otherwise)."""
    plant_f1_uncalibrated_hz: float | None
    plant_f1_calibrated_hz: float | None
    stiffness_scale: float | None
    reference_trial_id: str | None
    reference_rms_mps2: float | None
    reference_candidates: tuple[str, ...]
    reference_note: str = ""
    """Why there is no reference (or what is odd about it); empty when all is well."""


@dataclass(frozen=True)
class SweepSummary:
    """Everything in summary.json."""

    sweep_id: str
    engine: str
    software: Mapping[str, str]
    settings: Mapping[str, Any]
    arms: tuple[ArmSummary, ...]
    trials: tuple[TrialRecord, ...]
    complete: bool = True
    missing_trials: tuple[str, ...] = ()
    schema_version: int = SCHEMA_VERSION
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        seen: set[str] = set()
        for record in self.trials:
            if record.trial_id in seen:
                raise ResultsSchemaError(f"sweep {self.sweep_id}: trial {record.trial_id} "
                                         "appears twice")
            seen.add(record.trial_id)

    def to_json(self) -> str:
        """The text of summary.json (:class:`SummaryEncoder` writes the same text for a
        summary written again and again as it grows)."""
        return _JSON.encode(dataclasses.asdict(self)) + "\n"

    @classmethod
    def from_mapping(cls, data: Any, *, where: str = "summary") -> SweepSummary:
        """The summary of a parsed summary.json; refuses another schema_version first."""
        version = data.get("schema_version") if isinstance(data, Mapping) else None
        if version != SCHEMA_VERSION:
            raise ResultsSchemaError(
                f"{where}: schema_version {version!r} is not {SCHEMA_VERSION}; re-run the "
                "sweep with this version or use a matching mbc-rig")
        return _decode(cls, data, where=where)

    @classmethod
    def from_json(cls, text: str, *, where: str = "summary.json") -> SweepSummary:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ResultsSchemaError(f"{where} is not JSON: {err}") from None
        return cls.from_mapping(data, where=where)

    def trial(self, trial_id: str) -> TrialRecord:
        for record in self.trials:
            if record.trial_id == trial_id:
                return record
        raise KeyError(f"no trial {trial_id!r} in sweep {self.sweep_id}")

    def arm(self, key: str) -> ArmSummary:
        for arm in self.arms:
            if arm.arm == key:
                return arm
        raise KeyError(f"no arm {key!r} in sweep {self.sweep_id}; arms: "
                       f"{', '.join(a.arm for a in self.arms) or 'none'}")

    def arm_trials(self, key: str) -> tuple[TrialRecord, ...]:
        return tuple(t for t in self.trials if t.arm == key)

    def families(self, key: str) -> tuple[str, ...]:
        """The families of an arm in order of first appearance."""
        return tuple(dict.fromkeys(t.family for t in self.arm_trials(key)))


_JSON = json.JSONEncoder(indent=2, sort_keys=False, allow_nan=False)
"""summary.json's encoder: field order, floats as repr, two-space indentation."""


@dataclass(frozen=True)
class _Value:
    """A wrapper, so that ``dataclasses.asdict`` converts any value as it does a field."""

    value: Any


def _field_text(value: Any, indent: str) -> str:
    """``value`` as ``json.dumps(dataclasses.asdict(...))`` writes it where ``indent``
    (a newline and spaces) starts its lines: JSON strings hold no raw newline, so indenting
    is a replace."""
    return _JSON.encode(dataclasses.asdict(_Value(value))["value"]).replace("\n", indent)


class SummaryEncoder:
    """The text of summary.json, byte for byte :meth:`SweepSummary.to_json`'s, for a summary
    encoded again and again as it grows: a sweep checkpoints its summary after every trial.

    The text of each field, and within ``trials`` of each record (by trial id), is kept with
    the value's ``repr`` and used again while that is unchanged: a summary is strings,
    numbers, None, mappings, tuples and nested dataclasses, whose reprs differ wherever
    their JSON texts do (-0.0 and 0.0; 1, 1.0 and True). Only new or changed values are
    encoded: 2.4 ms at 190 trials instead of to_json's 16–25 ms (``json.dumps`` indents in
    pure Python), which once per trial is quadratic over a sweep, on the sweep process's
    core while its workers run. A value given again as the same object (a growing sweep's
    unchanged rows: mbc_profiles.core.records.summarise's ``rows_seen``) is not even
    ``repr``'d again: values are taken as immutable (frozen records, whose mappings nobody
    changes in place)."""

    def __init__(self) -> None:
        self._fields: dict[str, tuple[Any, str, str]] = {}
        """field name → (its value, the value's repr, its text)."""
        self._records: dict[str, tuple[Any, str, str]] = {}
        """trial id → (the record, its repr, its text)."""

    def encode(self, summary: SweepSummary) -> str:
        fields = []
        for spec in dataclasses.fields(summary):
            value = getattr(summary, spec.name)
            text = self._trials_text(value) if spec.name == "trials" and value else \
                self._cached(self._fields, spec.name, value, "\n  ")
            fields.append(f"\n  {_JSON.encode(spec.name)}: {text}")
        return "{" + ",".join(fields) + "\n}\n"

    def _trials_text(self, records: tuple[TrialRecord, ...]) -> str:
        known, self._records = self._records, {}
        texts = [self._cached(known, record.trial_id, record, "\n    ", keep=self._records)
                 for record in records]
        return "[\n    " + ",\n    ".join(texts) + "\n  ]"

    @staticmethod
    def _cached(known: dict[str, tuple[Any, str, str]], name: str, value: Any, indent: str,
                *, keep: dict[str, tuple[Any, str, str]] | None = None) -> str:
        entry = known.get(name)
        if entry is None or entry[0] is not value:
            key = repr(value)
            if entry is None or entry[1] != key:
                entry = (value, key, _field_text(value, indent))
            else:
                entry = (value, key, entry[2])
        (known if keep is None else keep)[name] = entry
        return entry[2]


def metrics_from_mapping(data: Any, *, where: str = "residual_metrics") -> ResidualMetrics:
    """ResidualMetrics from the JSON object of its fields (as summary.json and the analyzer's
    trial result carry them), every field checked."""
    return _decode(ResidualMetrics, data, where=where)


def load_summary(path: str | os.PathLike[str]) -> SweepSummary:
    """A summary.json from disk (OSError if unreadable, ResultsSchemaError if not schema 1)."""
    file = Path(path)
    return SweepSummary.from_json(file.read_text(encoding="utf-8"), where=str(file))


def write_json_atomic(path: Path, text: str) -> None:
    """Write text to path via a temporary file and rename, so readers never see half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, 0o644)  # mkstemp creates 0600; results are for everyone to read
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# -- the decoder: one parser per declared field type ---------------------------------------------

Record = TypeVar("Record")


def _fail(where: str, key: str, value: Any, what: str) -> ResultsSchemaError:
    return ResultsSchemaError(f"{where}: {key} = {value!r} {what}")


def _str(value: Any, where: str, key: str) -> str:
    if not isinstance(value, str):
        raise _fail(where, key, value, "is not a string")
    return value


def _bool(value: Any, where: str, key: str) -> bool:
    if not isinstance(value, bool):
        raise _fail(where, key, value, "is not true or false")
    return value


def _int(value: Any, where: str, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(where, key, value, "is not an integer")
    return value


def _float(value: Any, where: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(where, key, value, "is not a number")
    return float(value)


def _optional(parse: Callable[[Any, str, str], Any]) -> Callable[[Any, str, str], Any]:
    return lambda value, where, key: None if value is None else parse(value, where, key)


def _object(value: Any, where: str, key: str) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(where, key, value, "is not an object")
    return dict(value)


def _params(value: Any, where: str, key: str) -> dict[str, float]:
    return {str(k): _float(v, where, f"{key}.{k}") for k, v in _object(value, where, key).items()}


def _strings(value: Any, where: str, key: str) -> dict[str, str]:
    return {str(k): _str(v, where, f"{key}.{k}") for k, v in _object(value, where, key).items()}


def _list(value: Any, where: str, key: str) -> list[Any]:
    if not isinstance(value, list):
        raise _fail(where, key, value, "is not a list")
    return value


def _str_tuple(value: Any, where: str, key: str) -> tuple[str, ...]:
    return tuple(_str(v, where, f"{key}[{i}]") for i, v in enumerate(_list(value, where, key)))


def _records(cls: type[Record], *, label: str) -> Callable[[Any, str, str], tuple[Record, ...]]:
    """A parser of a list of ``cls`` objects; each error names the item by its ``label`` key."""
    def parse(value: Any, where: str, key: str) -> tuple[Record, ...]:
        out = []
        for i, item in enumerate(_list(value, where, key)):
            name = item.get(label) if isinstance(item, Mapping) else None
            out.append(_decode(cls, item, where=f"{where}: {key}[{i}]"
                                                + (f" ({name})" if name else "")))
        return tuple(out)
    return parse


_PARSERS: dict[str, Callable[[Any, str, str], Any]] = {
    "str": _str,
    "str | None": _optional(_str),
    "bool": _bool,
    "int": _int,
    "int | None": _optional(_int),
    "float": _float,
    "float | None": _optional(_float),
    "Mapping[str, float]": _params,
    "Mapping[str, str]": _strings,
    "Mapping[str, Any]": _object,
    "tuple[str, ...]": _str_tuple,
    "ResidualMetrics | None": _optional(
        lambda v, where, key: metrics_from_mapping(v, where=f"{where}: {key}")),
    "tuple[ArmSummary, ...]": _records(ArmSummary, label="arm"),
    "tuple[TrialRecord, ...]": _records(TrialRecord, label="trial_id"),
}
"""Field type (as declared, a string under ``from __future__ import annotations``) → parser."""


def _decode(cls: type[Record], data: Any, *, where: str) -> Record:
    """An instance of the dataclass ``cls`` from a JSON object, every field checked."""
    if not isinstance(data, Mapping):
        raise ResultsSchemaError(f"{where}: expected an object, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ResultsSchemaError(f"{where}: unknown field(s) {', '.join(map(str, unknown))}")
    values: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ResultsSchemaError(f"{where}: missing field {name!r}")
            continue
        values[name] = _PARSERS[str(f.type)](data[name], where, name)
    try:
        return cls(**values)
    except ResultsSchemaError as err:
        raise ResultsSchemaError(f"{where}: {err}") from None


__all__ = [
    "PLANT_VARIANTS_KEY",
    "SCHEMA_VERSION",
    "STATUSES",
    "STATUS_FAILED",
    "STATUS_INFEASIBLE",
    "STATUS_OK",
    "ArmSummary",
    "ResultsSchemaError",
    "SummaryEncoder",
    "SweepSummary",
    "TrialRecord",
    "load_summary",
    "metrics_from_mapping",
    "write_json_atomic",
]
