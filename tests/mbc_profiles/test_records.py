"""mbc_profiles.core.records.summarise over a growing sweep with ``rows_seen``: the same
summary as without it, and an unchanged row is the previous summary's object again (which the
summary encoder then keeps the text of)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_daq.core.analysis import REST_FAMILY
from mbc_daq.core.results import STATUS_FAILED, STATUS_OK, SummaryEncoder, TrialRecord
from mbc_profiles.core.records import summarise
from mbc_profiles.core.trial import SweepSettings

SETTINGS = SweepSettings()
FAMILIES = ("M1", "M2", REST_FAMILY)
RMS = st.one_of(st.none(), st.sampled_from((0.0, -0.0, 0.001, 0.5, 1.0, 2.0)),
                st.floats(0.0, 3.0))


@st.composite
def record(draw: st.DrawFn, trial_id: str) -> TrialRecord:
    """A row of arm L363 or L500; M1 rz1 z0.1 rows are the paper rule's reference candidates,
    REST rows sensor floors (within-noise notes); ties, 0.0 / -0.0 and failures drawn."""
    family = draw(st.sampled_from(FAMILIES))
    params = {"r_z": draw(st.sampled_from((1.0, 2.0))), "zeta": 0.1} if family == "M1" else {}
    rms = draw(RMS)
    return TrialRecord(
        trial_id=trial_id, arm=draw(st.sampled_from(("L363", "L500"))), length_mm=363,
        family=family, params=params, status=STATUS_FAILED if rms is None else STATUS_OK,
        feasible=True, reason="", t_a_s=None, t_c_s=None, t_d_s=None, omega_max_radps=None,
        peak_command_v=None, rms_mps2=rms, saturation_count=draw(st.sampled_from((0, 0, 2))),
        torque_saturated_ticks=0, peak_motor_torque_nm=None, peak_gearbox_torque_nm=None,
        n_samples=10)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), n=st.integers(1, 12))
def test_rows_seen_gives_the_same_summary_and_keeps_the_unchanged_rows(
        data: st.DataObject, n: int) -> None:
    """Rows added one by one, some redone (a new record object); every summary equals the one
    made without rows_seen (and its text), and a row whose record and figures did not change
    is the object of the summary before."""
    rows_seen: dict[str, tuple[TrialRecord, TrialRecord]] = {}
    encoder = SummaryEncoder()
    records: list[TrialRecord] = []
    previous: dict[str, tuple[TrialRecord, TrialRecord]] = {}
    for i in range(n):
        redo: int | None = None
        if len(records) > 0 and data.draw(st.booleans()):
            redo = data.draw(st.integers(0, len(records) - 1))
        if redo is None:
            records.append(data.draw(record(f"t{i}")))
        else:
            records[redo] = data.draw(record(records[redo].trial_id))
        kwargs = {"settings": SETTINGS, "plants": {}, "arms": {}, "tasks": {},
                  "sweep_id": "s", "engine": "graph", "software": {}}
        fresh = summarise(records, **kwargs)  # type: ignore[arg-type]
        kept = summarise(records, rows_seen=rows_seen, **kwargs)  # type: ignore[arg-type]
        assert kept == fresh
        assert encoder.encode(kept) == fresh.to_json()
        for source, row, again in zip(records, fresh.trials, kept.trials, strict=True):
            before = previous.get(source.trial_id)
            if before is not None and before[0] is source and repr(before[1]) == repr(row):
                assert again is before[1]
        previous = {r.trial_id: (r, row) for r, row in zip(records, kept.trials, strict=True)}
