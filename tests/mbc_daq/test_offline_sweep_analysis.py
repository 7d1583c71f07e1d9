"""mbc_daq.offline.sweep_analysis: every bag below a directory, the reference and reductions
of reduction_table on the same arrays, problems reported beside the rest, duplicates refused,
the same document with any number of worker processes.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

from mbc_daq.analyze import EXIT_BAG_PROBLEM, EXIT_OK, EXIT_USAGE
from mbc_daq.bag import check_bag
from mbc_daq.core.analysis import (
    ReductionReport,
    ReferenceRule,
    TrialMeasurement,
    reduction_table,
    residual_rms,
    rule_to_mapping,
)
from mbc_daq.offline.errors import OfflineAnalysisError
from mbc_daq.offline.sweep_analysis import analyze_sweep
from tests.mbc_daq._offline import (
    FS,
    SWEEP,
    Signal,
    Sweep,
    decay_signal,
    descriptor,
    run_cli,
    run_json,
    write_bag,
)


def expected_report(signals: Mapping[str, Signal]) -> ReductionReport:
    rows = []
    for trial_id, sig in signals.items():
        d = descriptor(trial_id)
        t_m = 1.0 if d.arm == "L363" else 1.5
        rms = residual_rms(sig.t_s, sig.accel[:, 0], t_m_s=t_m, sample_rate_hz=FS).rms_mps2
        rows.append(TrialMeasurement(trial_id=trial_id, arm=d.arm, family=d.family,
                                     params=dict(d.params), rms_mps2=rms))
    return reduction_table(rows)


@pytest.fixture(scope="module")
def sweep_doc(tmp_path_factory: pytest.TempPathFactory, sweep: Sweep) -> dict[str, Any]:
    code, doc, err = run_json(tmp_path_factory.mktemp("sweep_json"), sweep.root)
    assert code == EXIT_OK, err
    return doc


def test_sweep_dir_gives_reduction_table_of_the_same_arrays(sweep_doc: dict[str, Any],
                                                             sweep: Sweep) -> None:
    doc = sweep_doc
    assert doc["mode"] == "sweep" and doc["version"] == 1 and not doc["problems"]
    assert [b["trial_id"] for b in doc["bags"]] == [t for t, _ in SWEEP]   # trial_index order
    want = expected_report(sweep.signals)
    assert doc["references"] == [
        {"arm": r.arm, "trial_id": r.trial_id, "rms_mps2": r.rms_mps2,
         "candidate_ids": list(r.candidate_ids), "saturated": r.saturated, "note": r.note}
        for r in want.references]
    assert doc["rows"] == [
        {"trial_id": r.trial_id, "arm": r.arm, "family": r.family, "rms_mps2": r.rms_mps2,
         "reduction_pct": r.reduction_pct, "saturated": r.saturated,
         "comparable": r.comparable, "is_reference": r.is_reference, "note": r.note}
        for r in want.rows]


def test_sweep_reference_and_reduction_by_hand(sweep_doc: dict[str, Any]) -> None:
    doc = sweep_doc
    rms = {b["trial_id"]: b["rms_mps2"] for b in doc["bags"]}
    refs = {r["arm"]: r for r in doc["references"]}
    # L363: the rc2 candidate rings more (amplitude 1.3 vs 1.0): it is the reference.
    assert rms["L363-M1-rz1-z0.1-rc2"] > rms["L363-M1-rz1-z0.1-rc0"]
    assert refs["L363"]["trial_id"] == "L363-M1-rz1-z0.1-rc2"
    assert refs["L500"]["trial_id"] == "L500-M1-rz1-z0.1-rc0"
    rows = {r["trial_id"]: r for r in doc["rows"]}
    for trial_id, row in rows.items():
        ref = rms[refs[trial_id[:4]]["trial_id"]]
        assert row["reduction_pct"] == pytest.approx((ref - rms[trial_id]) / ref * 100.0,
                                                     rel=1e-12)
    assert rows["L363-M1-rz1-z0.1-rc2"]["is_reference"]
    assert rows["L363-M1-rz1-z0.1-rc0"]["reduction_pct"] > 0.0
    best = {(b["arm"], b["family"]): b["trial_id"] for b in doc["best_by_family"]}
    assert best[("L363", "M1")] == "L363-M1-rz2-z0.1-rc0"


def test_sweep_with_an_incomplete_bag_reports_the_rest(tmp_path: Path, sweep: Sweep) -> None:
    root = tmp_path / "sweep"
    shutil.copytree(sweep.root / "20261213-000000-graph", root)
    broken = root / "L363" / "L363-M2-rn1"
    (broken / "metadata.yaml").unlink()
    code, doc, err = run_json(tmp_path, root)
    assert code == EXIT_BAG_PROBLEM
    assert [p["bag"] for p in doc["problems"]] == [str(broken.resolve())]
    assert check_bag(broken).reason in err
    assert len(doc["bags"]) == len(SWEEP) - 1
    signals = {k: v for k, v in sweep.signals.items() if k != "L363-M2-rn1"}
    assert [r["reduction_pct"] for r in doc["rows"]] == \
        [r.reduction_pct for r in expected_report(signals).rows]


def test_two_sweeps_under_one_root_are_refused_before_any_bag_is_read(tmp_path: Path,
                                                                      sweep: Sweep) -> None:
    root = tmp_path / "bags"
    shutil.copytree(sweep.root / "20261213-000000-graph" / "L500", root / "a")
    shutil.copytree(sweep.root / "20261213-000000-graph" / "L500", root / "b")
    for mcap in root.rglob("*.mcap"):  # the ids come from metadata.yaml alone
        mcap.unlink()
    code, out, err = run_cli(root)
    assert code == EXIT_USAGE and "one sweep directory at a time" in err and not out
    assert "incomplete" not in err                                    # no bag was read
    # Index 5 and 7 have the descriptor in custom_data too; index 6 only in /mbc/trial.
    for trial_id in ("L500-M1-rz1-z0.1-rc0", "L500-M2-rn0"):
        line = next(line for line in err.splitlines() if line.strip().startswith(trial_id))
        assert str((root / "a" / trial_id).resolve()) in line
        assert str((root / "b" / trial_id).resolve()) in line
    assert "2 trial id(s)" in err and "L500-M1-rz1-z0.1-rc2" not in err


def test_duplicates_only_the_trial_messages_name_are_refused_after_reading(
        tmp_path: Path, sweep: Sweep) -> None:
    root = tmp_path / "bags"
    bag = sweep.root / "20261213-000000-graph" / "L500" / "L500-M1-rz1-z0.1-rc2"
    shutil.copytree(bag, root / "a" / bag.name)
    shutil.copytree(bag, root / "b" / bag.name)
    code, _, err = run_cli(root, "--jobs", "1")
    assert code == EXIT_USAGE and "L500-M1-rz1-z0.1-rc2: " in err
    assert str((root / "a" / bag.name).resolve()) in err


def test_jobs_give_the_same_document(tmp_path: Path, sweep: Sweep,
                                     sweep_doc: dict[str, Any]) -> None:
    for jobs in ("1", "3"):
        code, doc, err = run_json(tmp_path, sweep.root, "--jobs", jobs)
        assert code == EXIT_OK, err
        assert doc == sweep_doc



def _ruled_sweep(root: Path, rules: Mapping[str, ReferenceRule]) -> dict[str, float]:
    """Four L363 bags whose descriptors carry the rule of their arm; their recomputed RMS."""
    trials = [("L363-M1-rz1-z0.1-rc0", 1.0), ("L363-M1-rz2-z0.1-rc0", 0.4),
              ("L363-M2-rn1", 0.2), ("L363-M2-rn2", 0.3)]
    rms = {}
    for index, (trial_id, amp) in enumerate(trials):
        sig = decay_signal(amp=amp, t_m_s=1.0, duration_s=4.2, seed=index)
        rule = rules.get(trial_id, rules["*"])
        desc = dataclasses.replace(descriptor(trial_id, index=index),
                                   reference_rule=json.dumps(rule_to_mapping(rule)))
        write_bag(root / trial_id, sig, desc=desc)
        rms[trial_id] = residual_rms(sig.t_s, sig.accel[:, 0], t_m_s=1.0,
                                     sample_rate_hz=FS).rms_mps2
    return rms


@pytest.mark.parametrize(("rule", "reference"), [
    (ReferenceRule(), "L363-M1-rz1-z0.1-rc0"),
    (ReferenceRule(params=(("r_z", 2.0), ("zeta", 0.1))), "L363-M1-rz2-z0.1-rc0"),  # a task's
    (ReferenceRule(named=("L363-M2-rn2",), strict_named=True), "L363-M2-rn2"),
    (ReferenceRule(enabled=False), None)])
def test_the_bags_rule_picks_the_reference(tmp_path: Path, rule: ReferenceRule,
                                           reference: str | None) -> None:
    """Whatever rule the sweep ran with, its bags carry it: the same reference and
    reductions offline (the default rule would pick L363-M1-rz1-z0.1-rc0 every time)."""
    rms = _ruled_sweep(tmp_path / "s", {"*": rule})
    analysis = analyze_sweep(tmp_path / "s", jobs=1)
    assert analysis.arm_rules == {"L363": rule}
    assert analysis.report.reference("L363").trial_id == reference
    for row in analysis.report.rows:
        want = None if reference is None else (rms[reference] - rms[row.trial_id]) / rms[
            reference] * 100.0
        assert row.reduction_pct == (None if want is None else pytest.approx(want, rel=1e-12))
        assert row.comparable


def test_bags_of_one_arm_with_different_rules_are_refused(tmp_path: Path) -> None:
    _ruled_sweep(tmp_path / "s", {"*": ReferenceRule(),
                                  "L363-M2-rn2": ReferenceRule(enabled=False)})
    with pytest.raises(OfflineAnalysisError, match="arm L363: the bags state different "
                                                   "reference rules"):
        analyze_sweep(tmp_path / "s", jobs=1)


def test_a_bag_with_a_bad_rule_is_a_problem_the_others_go_on(tmp_path: Path) -> None:
    sig = decay_signal(amp=1.0, t_m_s=1.0, duration_s=4.2, seed=1)
    desc = dataclasses.replace(descriptor("L363-M2-rn1"), reference_rule='{"enabled": 1}')
    write_bag(tmp_path / "s" / "L363-M2-rn1", sig, desc=desc)
    write_bag(tmp_path / "s" / "L363-M2-rn2", sig, desc=descriptor("L363-M2-rn2", index=1))
    analysis = analyze_sweep(tmp_path / "s", jobs=1)
    assert [a.trial_id for a in analysis.analyses] == ["L363-M2-rn2"]
    assert "L363-M2-rn1 reference_rule: the reference rule takes keys" in \
        analysis.problems[0].reason
