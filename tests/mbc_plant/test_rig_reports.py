"""mbc_plant.rig_reports: every report round-trips through its message exactly, the wire text
is what the nodes wrote before the codecs (the bags record two of these topics), and a bad
message is refused naming the key."""

from __future__ import annotations

import math
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from mbc_plant.rig_cdr_encoders import diagnostic_status_cdr
from mbc_plant.rig_reports import (
    AnalyzerProgress,
    GLinkProgress,
    PlantStatus,
    ReadyReport,
    ReportError,
    TrialResult,
)
from mbc_plant.trial_descriptor import LEVEL_ERROR, LEVEL_OK, LEVEL_WARN, status_pairs
from tests.strategies import ros_text

names = ros_text(max_size=20)
counts = st.integers(-1, 2**40)
any_float = st.floats(allow_nan=True, allow_infinity=True)
metrics = st.none() | st.dictionaries(
    ros_text(min_size=1, max_size=12),
    st.none() | st.integers(-(2**53), 2**53) | st.floats(allow_nan=False), max_size=6)
# text that is not "none" where None has that spelling
optional_text = st.none() | names.filter(lambda t: t != "none")


def _envelope() -> dict[str, Any]:
    return {"node": names, "trial_id": names, "sweep_id": names}


reports: dict[type[Any], st.SearchStrategy[Any]] = {
    ReadyReport: st.builds(ReadyReport, level=st.sampled_from([LEVEL_OK, LEVEL_WARN,
                                                               LEVEL_ERROR]),
                           detail=names, **_envelope()),
    GLinkProgress: st.builds(GLinkProgress, tick=counts, n_samples=counts,
                             saturation_x=counts, saturation_y=counts, saturation_z=counts,
                             final=st.booleans(), **_envelope()),
    PlantStatus: st.builds(PlantStatus, n_ticks=counts, peak_motor_torque_nm=any_float,
                           peak_gearbox_torque_nm=any_float, torque_saturated_ticks=counts,
                           **_envelope()),
    AnalyzerProgress: st.builds(AnalyzerProgress, **{
        name: counts for name in ("tick", "n_ticks", "glink_tick", "written", "clock",
                                  "commands", "references", "joint_states", "truths", "imu",
                                  "imu_filtered", "time_references", "glink_progress",
                                  "plant_status")}, **_envelope()),
    TrialResult: st.builds(
        TrialResult, trial_id=names, sweep_id=names, ok=st.booleans(), reason=names,
        rms_mps2=st.none() | any_float, residual_metrics=metrics,
        reduction_pct=st.none() | any_float, reference_trial_id=optional_text,
        n_samples=counts, n_window=counts, saturation_count=counts, saturation_y=counts,
        saturation_z=counts, bag=names, n_messages=counts, peak_motor_torque_nm=any_float,
        peak_gearbox_torque_nm=any_float, torque_saturated_ticks=counts),
}
any_report = st.one_of(*reports.values())


def _wire(report: Any) -> DiagnosticStatus:
    """The report as the receiving node gets it: through CDR (rclpy's serializer)."""
    return deserialize_message(serialize_message(report.to_msg()), DiagnosticStatus)


def _same(a: Any, b: Any) -> bool:
    """Equal, with nan equal to nan (a float field may carry one)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


@given(report=any_report)
def test_every_report_round_trips_through_its_message(report: Any) -> None:
    back = type(report).from_msg(_wire(report))
    assert all(_same(getattr(back, f), getattr(report, f))
               for f in report.__dataclass_fields__)
    if not any(isinstance(v, float) and math.isnan(v) for v in vars(report).values()):
        assert back == report


@given(report=st.one_of(reports[GLinkProgress], reports[PlantStatus],
                        reports[AnalyzerProgress], reports[TrialResult]), data=st.data())
def test_a_missing_key_is_named(report: Any, data: st.DataObject) -> None:
    status = report.to_msg()
    pairs = status_pairs(status)
    key, _ = data.draw(st.sampled_from(pairs))
    status.values = [KeyValue(key=k, value=v) for k, v in pairs if k != key]
    with pytest.raises(ReportError, match=f"key {key!r} is missing"):
        type(report).from_msg(status)


@pytest.mark.parametrize(("edit", "needle"), [
    (lambda p: [*p, ("extra", "1")], r"unknown key\(s\) extra"),
    (lambda p: [*p, p[0]], r"key 'tick' appears twice"),
    (lambda p: [("tick", "seven"), *p[1:]], r"tick = 'seven' does not parse"),
    (lambda p: [*p[:-1], ("final", "yes")], r"final = 'yes' does not parse \(must be 1 or 0"),
])
def test_bad_values_are_refused_naming_report_sender_and_key(edit: Any, needle: str) -> None:
    status = GLinkProgress(node="glink", trial_id="t", sweep_id="s", tick=3, n_samples=2,
                           saturation_x=0, saturation_y=0, saturation_z=0,
                           final=False).to_msg()
    status.values = [KeyValue(key=k, value=v) for k, v in edit(status_pairs(status))]
    with pytest.raises(ReportError, match=f"^G-Link progress from 'glink': {needle}"):
        GLinkProgress.from_msg(status)


def _result(**changes: Any) -> TrialResult:
    values: dict[str, Any] = dict(
        trial_id="L363-M1-rz1-z0.1-rc0", sweep_id="s1", ok=True, reason="",
        rms_mps2=6.446308986104563, residual_metrics={"peak_mps2": 19.5, "n": 20,
                                                      "settling_time_s": None},
        reduction_pct=None, reference_trial_id=None, n_samples=2468, n_window=1851,
        saturation_count=0, saturation_y=1, saturation_z=2, bag="/out/L363-M1-rz1-z0.1-rc0",
        n_messages=12345, peak_motor_torque_nm=0.09519754900172916,
        peak_gearbox_torque_nm=0.4232268186968286, torque_saturated_ticks=0)
    values.update(changes)
    return TrialResult(**values)


def test_the_trial_result_is_written_as_the_analyzer_wrote_it() -> None:
    """Same keys, same order, floats by repr, None as none, metrics as JSON; the envelope."""
    status = _result().to_msg()
    assert (status.level, status.name, status.message, status.hardware_id) == \
        (bytes([LEVEL_OK]), "L363-M1-rz1-z0.1-rc0", "ok", "s1")
    assert status_pairs(status) == [
        ("status", "ok"), ("reason", ""), ("rms_mps2", "6.446308986104563"),
        ("residual_metrics", '{"peak_mps2": 19.5, "n": 20, "settling_time_s": null}'),
        ("reduction_pct", "none"), ("reference_trial_id", "none"), ("n_samples", "2468"),
        ("n_window", "1851"), ("saturation_count", "0"), ("saturation_y", "1"),
        ("saturation_z", "2"), ("bag", "/out/L363-M1-rz1-z0.1-rc0"), ("n_messages", "12345"),
        ("peak_motor_torque_nm", "0.09519754900172916"),
        ("peak_gearbox_torque_nm", "0.4232268186968286"), ("torque_saturated_ticks", "0")]
    failed = _result(ok=False, reason="residual RMS: too short", rms_mps2=None).to_msg()
    assert (failed.level, failed.message) == (bytes([LEVEL_ERROR]), "residual RMS: too short")
    assert status_pairs(failed)[0] == ("status", "failed")


def test_a_result_whose_level_contradicts_its_status_is_refused() -> None:
    status = _result().to_msg()
    status.level = bytes([LEVEL_ERROR])
    with pytest.raises(ReportError, match=r"trial result from 'L363-M1-rz1-z0.1-rc0' "
                                          r"\(status ok\): level 2"):
        TrialResult.from_msg(status)


def _legacy(name: str, message: str, hardware_id: str, values: dict[str, str]) -> bytes:
    """The bytes the nodes published before the codecs: a DiagnosticStatus built by hand."""
    return diagnostic_status_cdr(DiagnosticStatus(
        level=bytes([LEVEL_OK]), name=name, message=message, hardware_id=hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in values.items()]))


def test_the_bagged_reports_have_the_bytes_of_before() -> None:
    """/glink/progress and /mbc/plant/status are recorded: their CDR bytes must not move."""
    glink = GLinkProgress(node="glink", trial_id="t1", sweep_id="s1", tick=49, n_samples=31,
                          saturation_x=1, saturation_y=0, saturation_z=2, final=True)
    assert diagnostic_status_cdr(glink.to_msg()) == _legacy("glink", "t1", "s1", {
        "tick": "49", "n_samples": "31", "saturation_x": "1", "saturation_y": "0",
        "saturation_z": "2", "final": "1"})
    peak = 0.1 + 0.2  # a float whose repr is long
    plant = PlantStatus(node="plant", trial_id="t1", sweep_id="s1", n_ticks=50,
                        peak_motor_torque_nm=peak, peak_gearbox_torque_nm=2.0,
                        torque_saturated_ticks=3)
    assert diagnostic_status_cdr(plant.to_msg()) == _legacy("plant", "t1", "s1", {
        "n_ticks": "50", "peak_motor_torque_nm": repr(peak), "peak_gearbox_torque_nm": "2.0",
        "torque_saturated_ticks": "3"})


def test_a_numpy_float_is_written_as_a_float() -> None:
    np = pytest.importorskip("numpy")
    plant = PlantStatus(node="plant", trial_id="t", sweep_id="s", n_ticks=1,
                        peak_motor_torque_nm=np.float64(1.5),
                        peak_gearbox_torque_nm=np.float64(2.5), torque_saturated_ticks=0)
    assert dict(status_pairs(plant.to_msg()))["peak_motor_torque_nm"] == "1.5"


def test_ready_has_a_detail_only_when_not_ok() -> None:
    ok = ReadyReport(node="plant", trial_id="t", sweep_id="s", level=LEVEL_OK).to_msg()
    assert list(ok.values) == []
    waiting = ReadyReport(node="plant", trial_id="t", sweep_id="s", level=LEVEL_WARN,
                          detail="waiting: publisher /mbc/joint_states").to_msg()
    assert status_pairs(waiting) == [("detail", "waiting: publisher /mbc/joint_states")]
    with pytest.raises(ReportError, match=r"ready report from 'plant': level 3"):
        ReadyReport(node="plant", trial_id="t", sweep_id="s", level=3)


# -- to_cdr / from_cdr: the message's bytes without message objects ---------------------------

@given(report=any_report)
def test_to_cdr_is_the_serialized_message(report: Any) -> None:
    """The bytes the nodes published (and the bags recorded) before: diagnostic_status_cdr of
    to_msg, which is rclpy's serializer with zeroed padding (test_rig_cdr_encoders)."""
    data = report.to_cdr()
    assert data == diagnostic_status_cdr(report.to_msg())
    assert deserialize_message(data, DiagnosticStatus) == report.to_msg()


@given(report=any_report)
def test_from_cdr_is_from_msg_of_the_deserialized_message(report: Any) -> None:
    data = report.to_cdr()
    back = type(report).from_cdr(data)
    expected = type(report).from_msg(deserialize_message(data, DiagnosticStatus))
    assert all(_same(getattr(back, f), getattr(expected, f))
               for f in report.__dataclass_fields__)
    # and from rclpy's own bytes (their padding not zeroed)
    rclpy_back = type(report).from_cdr(bytes(serialize_message(report.to_msg())))
    assert all(_same(getattr(rclpy_back, f), getattr(report, f))
               for f in report.__dataclass_fields__)


def test_from_cdr_refuses_bytes_that_are_not_a_status_with_a_report_error() -> None:
    data = GLinkProgress(node="glink", trial_id="t", sweep_id="s", tick=3, n_samples=2,
                         saturation_x=0, saturation_y=0, saturation_z=0, final=False).to_cdr()
    with pytest.raises(ReportError, match=r"^G-Link progress: .*cut short"):
        GLinkProgress.from_cdr(data[:-1])


def test_from_cdr_checks_what_from_msg_checks() -> None:
    """A report of another type's keys is refused the same way through both."""
    data = GLinkProgress(node="glink", trial_id="t", sweep_id="s", tick=3, n_samples=2,
                         saturation_x=0, saturation_y=0, saturation_z=0, final=True).to_cdr()
    with pytest.raises(ReportError, match=r"^plant status from 'glink': key 'n_ticks' is "
                                          r"missing"):
        PlantStatus.from_cdr(data)


_NODE_REPORTS = (GLinkProgress, PlantStatus, AnalyzerProgress)


@given(report=st.one_of(*(reports[cls] for cls in _NODE_REPORTS)))
def test_a_node_reports_cdr_encoder_writes_its_to_cdr(report: Any) -> None:
    """The envelope fixed once, the VALUES attributes as keywords: to_cdr's bytes."""
    cls = type(report)
    encode = cls.cdr_encoder(node=report.node, trial_id=report.trial_id,
                             sweep_id=report.sweep_id)
    values = {attr: getattr(report, attr) for attr, _, _ in cls.VALUES}
    assert encode(**values) == report.to_cdr()
    assert encode(**values) == encode(**dict(reversed(values.items())))  # keywords, any order


def test_a_node_reports_cdr_encoder_takes_exactly_its_values() -> None:
    encode = GLinkProgress.cdr_encoder(node="glink", trial_id="t", sweep_id="s")
    values = dict(tick=1, n_samples=2, saturation_x=0, saturation_y=0, saturation_z=0,
                  final=False)
    with pytest.raises(TypeError, match="takes tick, n_samples"):
        encode(**{k: v for k, v in values.items() if k != "final"})
    with pytest.raises(TypeError, match="takes tick"):
        encode(**values, extra=1)
