"""Resuming from a summary.json written before trials had ``residual_metrics``.

The field was added without a schema bump: the resume check reads rows whose keys are a
subset of TrialRecord's fields, so an old row loads with ``residual_metrics = None`` (the
report then shows ``—``); a row with a field this code does not know is still refused.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from mbc_profiles.core.doe import DoeGrid
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.request import SweepRequest
from mbc_profiles.sweep.resume import ResumeMismatchError, load_resume_state, request_identity


def request() -> SweepRequest:
    """One feasible and one infeasible M3 trial (r_z = 3, ζ = 0.9 cannot be run); no
    reference, so that no reference candidate is added (issue 11 item 6)."""
    grid = DoeGrid(m1_r_z=(1.0,), m1_zeta=(0.1,), m1_r_c=(0.0,), m2_r_n=(1.0,),
                   m3_r_z=(2.0, 3.0), m3_zeta=(0.9,))
    return SweepRequest(arms=("L363",), families=("M3",), grids=(("L363", grid),),
                        settings=SweepSettings(t_r_s=0.5), reference=("none",))


def old_summary(req: SweepRequest) -> dict[str, Any]:
    """The batch summary, as a graph sweep's of the request, with every row's metrics gone."""
    data: dict[str, Any] = json.loads(run_batch_sweep(req, sweep_id="old").to_json())
    data["engine"] = "graph"
    data["extra"] = {"request": request_identity(req)}
    assert any(t["residual_metrics"] is not None for t in data["trials"])
    for t in data["trials"]:
        del t["residual_metrics"]
    return data


def test_old_rows_without_residual_metrics_resume(tmp_path: Path) -> None:
    req = request()
    data = old_summary(req)
    (tmp_path / "summary.json").write_text(json.dumps(data), encoding="utf-8")
    state = load_resume_state(tmp_path, req, software=data["software"])
    assert state is not None
    infeasible = state.kept["L363-M3-rz3-z0.9"]
    assert infeasible.status == "infeasible" and infeasible.residual_metrics is None
    # the ok row has no bag (batch): it is run again, not refused
    assert "ok but no bag" in state.redo["L363-M3-rz2-z0.9"]


def test_a_row_with_an_unknown_field_is_still_refused(tmp_path: Path) -> None:
    req = request()
    data = old_summary(req)
    data["trials"][0]["residual_metrics_v2"] = {}
    (tmp_path / "summary.json").write_text(json.dumps(data), encoding="utf-8")
    with pytest.raises(ResumeMismatchError, match=r"trial 'L363-M3-rz2-z0.9': unknown "
                                                  r"field\(s\) residual_metrics_v2; choose"):
        load_resume_state(tmp_path, req, software=data["software"])
