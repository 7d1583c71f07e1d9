"""Typed codecs of the rig's report messages: ready, progress, plant status, trial result.

Every report travels as a diagnostic_msgs/DiagnosticStatus whose ``values`` are KeyValue
strings; this module is the one place that knows their keys, their order and how each value
is written, so the node that publishes a report and the node that reads it share one frozen
dataclass instead of a dict of strings parsed by key name. Each report has its fields
(``to_fields`` / ``from_fields``: the one place of its layout) and, built on them, the typed
message (``to_msg`` / ``from_msg``) and its CDR bytes (``to_cdr`` / ``from_cdr``, through
mbc_plant.rig_cdr: no message objects, for the reports sent every M ticks):

==========================  ===============================  ==========================
report (topic)              envelope (name, message, hw id)  publisher → readers
==========================  ===============================  ==========================
:class:`ReadyReport`        node, trial_id, sweep_id         rig nodes → server
(/mbc/ready)                level OK / WARN / ERROR
:class:`GLinkProgress`      node, trial_id, sweep_id         G-Link → analyzer (bagged)
(/glink/progress)
:class:`PlantStatus`        node, trial_id, sweep_id         plant → analyzer (bagged)
(/mbc/plant/status)
:class:`AnalyzerProgress`   node, trial_id, sweep_id         analyzer → server
(/mbc/analyzer/progress)
:class:`TrialResult`        trial_id, reason or "ok",        analyzer → server → sweep
(/mbc/trial_result)         sweep_id; level OK / ERROR
==========================  ===============================  ==========================

The wire format is what the nodes wrote before these codecs existed, byte for byte (two of
these topics are recorded in every bag): integers ``str``, floats ``repr`` (so they
round-trip exactly, ``nan`` and ``inf`` included), an absent value ``none``, a flag ``1`` or
``0``, the residual metrics as JSON. Decoding is strict: a missing, repeated, unknown or
unparsable key raises :class:`ReportError` naming the report, its sender and the key.

Like mbc_plant.trial_descriptor (whose envelope helpers it uses) it imports no ROS module at
module level, so plain-data modules (mbc_profiles.sweep.plan) can hold a TrialResult.
"""

from __future__ import annotations

import json
import operator
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, Self, TypeVar

from mbc_plant.rig_cdr import (
    CdrCodecError,
    DiagnosticFields,
    DiagnosticStatusEncoder,
    decode_diagnostic_status,
    encode_diagnostic_status,
)
from mbc_plant.trial_descriptor import (
    LEVEL_ERROR,
    LEVEL_OK,
    LEVEL_WARN,
    NONE_TEXT,
    diagnostic_status,
    status_level,
    status_pairs,
)

RESULT_OK = "ok"
RESULT_FAILED = "failed"
"""The ``status`` value of a trial result."""
FLAG_TRUE = "1"
FLAG_FALSE = "0"
DETAIL_KEY = "detail"
READY_LEVELS = (LEVEL_OK, LEVEL_WARN, LEVEL_ERROR)

T = TypeVar("T")
Metrics = dict[str, float | int | None]
"""The residual metrics of a trial result: mbc_daq.core.residual_metrics.ResidualMetrics as
a dict of its fields."""


class ReportError(ValueError):
    """A report message does not decode: the text names the report, its sender and the key."""


@dataclass(frozen=True)
class ValueCodec(Generic[T]):
    """How one value is written as a KeyValue string and read back (raising ValueError)."""

    encode: Callable[[T], str]
    decode: Callable[[str], T]


def _encode_float(value: float) -> str:
    return repr(float(value))  # float(): a numpy scalar's repr is "np.float64(…)"


def _decode_flag(text: str) -> bool:
    if text not in (FLAG_TRUE, FLAG_FALSE):
        raise ValueError(f"must be {FLAG_TRUE} or {FLAG_FALSE}")
    return text == FLAG_TRUE


def _decode_result_status(text: str) -> bool:
    if text not in (RESULT_OK, RESULT_FAILED):
        raise ValueError(f"must be {RESULT_OK} or {RESULT_FAILED}")
    return text == RESULT_OK


def _decode_metrics(text: str) -> Metrics:
    value = json.loads(text)
    if not isinstance(value, dict) or not all(
            v is None or (isinstance(v, int | float) and not isinstance(v, bool))
            for v in value.values()):
        raise ValueError("must be a JSON object of numbers or null")
    return value


def optional(codec: ValueCodec[T]) -> ValueCodec[T | None]:
    """The codec with None written as ``none``."""
    def encode(value: T | None) -> str:
        return NONE_TEXT if value is None else codec.encode(value)

    def decode(text: str) -> T | None:
        return None if text == NONE_TEXT else codec.decode(text)
    return ValueCodec(encode, decode)


INT: ValueCodec[int] = ValueCodec(lambda v: str(int(v)), int)
FLOAT: ValueCodec[float] = ValueCodec(_encode_float, float)
TEXT: ValueCodec[str] = ValueCodec(str, str)
FLAG: ValueCodec[bool] = ValueCodec(lambda v: FLAG_TRUE if v else FLAG_FALSE, _decode_flag)
RESULT_STATUS: ValueCodec[bool] = ValueCodec(
    lambda ok: RESULT_OK if ok else RESULT_FAILED, _decode_result_status)
METRICS: ValueCodec[Metrics] = ValueCodec(json.dumps, _decode_metrics)


class DiagnosticReport:
    """A report that travels as a DiagnosticStatus: the message and its bytes, both from the
    report's fields (``to_fields`` / ``from_fields``, defined by each report)."""

    REPORT: ClassVar[str]
    """What the report is called in error messages."""

    def to_fields(self) -> DiagnosticFields:
        raise NotImplementedError

    @classmethod
    def from_fields(cls, fields: DiagnosticFields) -> Self:
        raise NotImplementedError

    def to_msg(self) -> Any:
        f = self.to_fields()
        return diagnostic_status(level=f.level, name=f.name, message=f.message,
                                 hardware_id=f.hardware_id, pairs=f.values)

    @classmethod
    def from_msg(cls, status: Any) -> Self:
        return cls.from_fields(DiagnosticFields(
            level=status_level(status), name=str(status.name), message=str(status.message),
            hardware_id=str(status.hardware_id), values=tuple(status_pairs(status))))

    def to_cdr(self) -> bytes:
        """The serialized message: rclpy's bytes of ``to_msg()``, padding zeroed."""
        f = self.to_fields()
        return encode_diagnostic_status(level=f.level, name=f.name, message=f.message,
                                        hardware_id=f.hardware_id, values=f.values)

    @classmethod
    def from_cdr(cls, data: bytes) -> Self:
        """``from_msg`` of the deserialized message (ReportError also for bytes that are not
        a DiagnosticStatus)."""
        try:
            fields = decode_diagnostic_status(data)
        except CdrCodecError as err:
            raise ReportError(f"{cls.REPORT}: {err}") from None
        return cls.from_fields(fields)


class KeyValueReport(DiagnosticReport):
    """A frozen dataclass whose fields named in VALUES travel as KeyValues, in that order."""
    VALUES: ClassVar[tuple[tuple[str, str, ValueCodec[Any]], ...]]
    """(attribute, key, codec) of each value, in wire order."""

    def value_pairs(self) -> tuple[tuple[str, str], ...]:
        wire = _wire_layout(type(self))
        return tuple(zip(wire.keys, map(operator.call, wire.encoders, wire.get(self)),
                         strict=True))

    @classmethod
    def decode_values(cls, pairs: Iterable[tuple[str, str]], *, sender: str) -> dict[str, Any]:
        """The attributes of VALUES from a message's pairs (strict: see the module)."""
        pairs = tuple(pairs)
        wire = _wire_layout(cls)
        if tuple(map(_KEY, pairs)) == wire.keys:
            # the keys as written, in VALUES's order (every report the rig sends): each
            # value decoded by position; what does not parse is named by the loop below
            try:
                return dict(zip(wire.attrs, map(operator.call, wire.decoders,
                                                map(_VALUE, pairs)), strict=True))
            except (ValueError, TypeError):
                pass
        where = f"{cls.REPORT} from {sender!r}"
        text = unique_pairs(pairs, where=where)
        out: dict[str, Any] = {}
        for attr, key, codec in cls.VALUES:
            if key not in text:
                raise ReportError(f"{where}: key {key!r} is missing")
            raw = text.pop(key)
            try:
                out[attr] = codec.decode(raw)
            except (ValueError, TypeError) as err:
                raise ReportError(f"{where}: {key} = {raw!r} does not parse ({err})") from None
        if text:
            raise ReportError(f"{where}: unknown key(s) {', '.join(sorted(text))}")
        return out


_KEY = operator.itemgetter(0)
_VALUE = operator.itemgetter(1)


@dataclass(frozen=True)
class _WireLayout:
    """A KeyValueReport's VALUES as columns, in the wire order: what its values are encoded
    and decoded with, by position, without a Python loop over VALUES."""

    keys: tuple[str, ...]
    attrs: tuple[str, ...]
    get: Callable[[Any], tuple[Any, ...]]
    """The attributes' values."""
    encoders: tuple[Callable[[Any], str], ...]
    decoders: tuple[Callable[[str], Any], ...]


_WIRE_LAYOUTS: dict[type[KeyValueReport], _WireLayout] = {}


def _wire_layout(report: type[KeyValueReport]) -> _WireLayout:
    """The report's _WireLayout, built at its first use."""
    wire = _WIRE_LAYOUTS.get(report)
    if wire is None:
        wire = _WIRE_LAYOUTS[report] = _build_wire_layout(report)
    return wire


def _build_wire_layout(report: type[KeyValueReport]) -> _WireLayout:
    attrs = tuple(attr for attr, _, _ in report.VALUES)
    # attrgetter of two or more names gives a tuple; of one, the value itself
    get: Callable[[Any], tuple[Any, ...]] = operator.attrgetter(*attrs) if len(attrs) > 1 \
        else lambda obj: tuple(getattr(obj, attr) for attr in attrs)
    return _WireLayout(keys=tuple(key for _, key, _ in report.VALUES), attrs=attrs, get=get,
                       encoders=tuple(codec.encode for _, _, codec in report.VALUES),
                       decoders=tuple(codec.decode for _, _, codec in report.VALUES))


def unique_pairs(pairs: Iterable[tuple[str, str]], *, where: str) -> dict[str, str]:
    """The pairs as a dict; a key that appears twice is an error."""
    out: dict[str, str] = {}
    for key, value in pairs:
        if key in out:
            raise ReportError(f"{where}: key {key!r} appears twice")
        out[key] = value
    return out


def _check_level(fields: DiagnosticFields, expected: Iterable[int], *, where: str) -> int:
    level = fields.level
    if level not in tuple(expected):
        raise ReportError(f"{where}: level {level} is not one of {tuple(expected)}")
    return level


# -- /mbc/ready ------------------------------------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class ReadyReport(DiagnosticReport):
    """A rig node's answer to a trial descriptor: OK ready, WARN waiting, ERROR refused."""

    node: str
    trial_id: str
    sweep_id: str
    """Empty when the descriptor did not parse (the node does not know the sweep)."""
    level: int
    detail: str = ""
    """What it waits for, or why it refused; empty (no KeyValue) when ready."""

    REPORT: ClassVar[str] = "ready report"

    def __post_init__(self) -> None:
        if self.level not in READY_LEVELS:
            raise ReportError(f"{self.REPORT} from {self.node!r}: level {self.level} is not "
                              f"one of {READY_LEVELS}")

    def to_fields(self) -> DiagnosticFields:
        values = ((DETAIL_KEY, self.detail),) if self.detail else ()
        return DiagnosticFields(level=self.level, name=self.node, message=self.trial_id,
                                hardware_id=self.sweep_id, values=values)

    @classmethod
    def from_fields(cls, fields: DiagnosticFields) -> Self:
        where = f"{cls.REPORT} from {fields.name!r}"
        level = _check_level(fields, READY_LEVELS, where=where)
        values = unique_pairs(fields.values, where=where)
        detail = values.pop(DETAIL_KEY, "")
        if values:
            raise ReportError(f"{where}: unknown key(s) {', '.join(sorted(values))}")
        return cls(node=fields.name, trial_id=fields.message, sweep_id=fields.hardware_id,
                   level=level, detail=detail)


# -- node progress and status: name = node, message = trial_id, hardware_id = sweep_id -------

@dataclass(frozen=True, kw_only=True)
class NodeReport(KeyValueReport):
    """A report of level OK from a node about the trial it runs (the common envelope)."""

    node: str
    trial_id: str
    sweep_id: str

    def to_fields(self) -> DiagnosticFields:
        return DiagnosticFields(level=LEVEL_OK, name=self.node, message=self.trial_id,
                                hardware_id=self.sweep_id, values=self.value_pairs())

    @classmethod
    def cdr_encoder(cls, *, node: str, trial_id: str, sweep_id: str) -> Callable[..., bytes]:
        """``to_cdr`` of the reports with this envelope, as a function of the VALUES
        attributes (keywords): the same bytes, without making the report, its fields and
        its pairs (what a node that reports every M ticks calls)."""
        wire = _wire_layout(cls)
        encoder = DiagnosticStatusEncoder(level=LEVEL_OK, name=node, message=trial_id,
                                          hardware_id=sweep_id, keys=wire.keys)
        encode, codecs, attrs = encoder.encode, wire.encoders, wire.attrs
        names = set(attrs)

        def to_cdr(**values: Any) -> bytes:
            if values.keys() != names:
                raise TypeError(f"{cls.__name__} encoder takes {', '.join(attrs)}; got "
                                f"{', '.join(values)}")
            return encode(tuple(map(operator.call, codecs, map(values.__getitem__, attrs))))
        return to_cdr

    @classmethod
    def from_fields(cls, fields: DiagnosticFields) -> Self:
        sender = fields.name
        _check_level(fields, (LEVEL_OK,), where=f"{cls.REPORT} from {sender!r}")
        values = cls.decode_values(fields.values, sender=sender)
        return cls(node=sender, trial_id=fields.message, sweep_id=fields.hardware_id, **values)


@dataclass(frozen=True, kw_only=True)
class GLinkProgress(NodeReport):
    """/glink/progress: every M ticks and at the last, what the G-Link has emitted so far."""

    tick: int
    """The last tick processed."""
    n_samples: int
    """Samples emitted so far (on each of the three sample topics)."""
    saturation_x: int
    saturation_y: int
    saturation_z: int
    final: bool
    """True on the trial's last tick."""

    REPORT: ClassVar[str] = "G-Link progress"
    VALUES: ClassVar[tuple[tuple[str, str, ValueCodec[Any]], ...]] = (
        ("tick", "tick", INT), ("n_samples", "n_samples", INT),
        ("saturation_x", "saturation_x", INT), ("saturation_y", "saturation_y", INT),
        ("saturation_z", "saturation_z", INT), ("final", "final", FLAG))


@dataclass(frozen=True, kw_only=True)
class PlantStatus(NodeReport):
    """/mbc/plant/status: after the trial's last tick, the plant's peak figures."""

    n_ticks: int
    peak_motor_torque_nm: float
    peak_gearbox_torque_nm: float
    torque_saturated_ticks: int

    REPORT: ClassVar[str] = "plant status"
    VALUES: ClassVar[tuple[tuple[str, str, ValueCodec[Any]], ...]] = (
        ("n_ticks", "n_ticks", INT),
        ("peak_motor_torque_nm", "peak_motor_torque_nm", FLOAT),
        ("peak_gearbox_torque_nm", "peak_gearbox_torque_nm", FLOAT),
        ("torque_saturated_ticks", "torque_saturated_ticks", INT))


@dataclass(frozen=True, kw_only=True)
class AnalyzerProgress(NodeReport):
    """/mbc/analyzer/progress: flow control (``tick``) and, for a stalled trial's diagnosis,
    how many messages of each recorded topic the analyzer has received."""

    tick: int
    """Last tick fully recorded (−1: none yet)."""
    n_ticks: int
    glink_tick: int
    """Last G-Link progress tick whose samples have all arrived (−1: none yet)."""
    written: int
    """Messages written to the bag so far."""
    clock: int
    commands: int
    references: int
    joint_states: int
    truths: int
    imu: int
    imu_filtered: int
    time_references: int
    glink_progress: int
    plant_status: int

    REPORT: ClassVar[str] = "analyzer progress"
    VALUES: ClassVar[tuple[tuple[str, str, ValueCodec[Any]], ...]] = tuple(
        (name, name, INT) for name in (
            "tick", "n_ticks", "glink_tick", "written", "clock", "commands", "references",
            "joint_states", "truths", "imu", "imu_filtered", "time_references",
            "glink_progress", "plant_status"))


# -- /mbc/trial_result: name = trial_id, message = reason or "ok" ----------------------------

@dataclass(frozen=True, kw_only=True)
class TrialResult(KeyValueReport):
    """The analyzer's result of a trial: the live RMS and what the records need."""

    trial_id: str
    sweep_id: str
    ok: bool
    """status ``ok``; False (``failed``) when the RMS could not be computed or the bag not
    closed, with the reason."""
    reason: str
    rms_mps2: float | None
    residual_metrics: Metrics | None
    reduction_pct: float | None
    """Live, provisional: vs the reference among the trials the analyzer saw so far."""
    reference_trial_id: str | None
    n_samples: int
    n_window: int
    saturation_count: int
    """Saturated samples on the bending (x) axis."""
    saturation_y: int
    saturation_z: int
    bag: str
    n_messages: int
    peak_motor_torque_nm: float
    peak_gearbox_torque_nm: float
    torque_saturated_ticks: int

    REPORT: ClassVar[str] = "trial result"
    VALUES: ClassVar[tuple[tuple[str, str, ValueCodec[Any]], ...]] = (
        ("ok", "status", RESULT_STATUS), ("reason", "reason", TEXT),
        ("rms_mps2", "rms_mps2", optional(FLOAT)),
        ("residual_metrics", "residual_metrics", optional(METRICS)),
        ("reduction_pct", "reduction_pct", optional(FLOAT)),
        ("reference_trial_id", "reference_trial_id", optional(TEXT)),
        ("n_samples", "n_samples", INT), ("n_window", "n_window", INT),
        ("saturation_count", "saturation_count", INT), ("saturation_y", "saturation_y", INT),
        ("saturation_z", "saturation_z", INT), ("bag", "bag", TEXT),
        ("n_messages", "n_messages", INT),
        # the plant status's figures, in its order (PlantStatus.VALUES after n_ticks)
        *PlantStatus.VALUES[1:])

    @property
    def level(self) -> int:
        return LEVEL_OK if self.ok else LEVEL_ERROR

    def to_fields(self) -> DiagnosticFields:
        return DiagnosticFields(level=self.level, name=self.trial_id,
                                message=self.reason or RESULT_OK, hardware_id=self.sweep_id,
                                values=self.value_pairs())

    @classmethod
    def from_fields(cls, fields: DiagnosticFields) -> Self:
        sender = fields.name
        values = cls.decode_values(fields.values, sender=sender)
        result = cls(trial_id=sender, sweep_id=fields.hardware_id, **values)
        status_text = RESULT_STATUS.encode(result.ok)
        _check_level(fields, (result.level,),
                     where=f"{cls.REPORT} from {sender!r} (status {status_text})")
        return result


__all__ = ["FLAG", "FLOAT", "INT", "METRICS", "RESULT_FAILED", "RESULT_OK", "TEXT",
           "AnalyzerProgress", "DiagnosticReport", "GLinkProgress", "KeyValueReport", "Metrics",
           "NodeReport", "PlantStatus", "ReadyReport", "ReportError", "TrialResult", "ValueCodec",
           "optional", "unique_pairs"]
