"""The family registry: a trial's move rebuilt from its family tag, parameters and task."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mbc_plant.arm_files import paper_arm
from mbc_plant.trial_descriptor import TrialDescriptor
from mbc_profiles.core.doe import DoeError, make_defined_trial, make_trial, rebuild_trial
from mbc_profiles.core.families import (
    FAMILIES,
    DefinedMove,
    FamilyError,
    FamilyParam,
    FamilySpec,
    MoveTask,
    build_profile,
    family_spec,
    parse_trial_id,
    register_family,
    trial_id,
)
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.profiles import modification_1, modification_3, trapezoid
from mbc_profiles.core.records import record_from_run
from mbc_profiles.core.smooth_profiles import CycloidalProfile
from mbc_profiles.core.trajectory import position_samples, trajectory_profile
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.paper_design import paper_doe
from mbc_profiles.trial_msg import build_descriptor

TASK = MoveTask(theta_m_rad=math.radians(60.0), t_m_s=1.0, design_f1_hz=6.839)


def test_paper_families_build_the_closed_form_designs() -> None:
    assert build_profile("M1", {"r_z": 2.0, "zeta": 0.3, "r_c": 0.0}, TASK) == modification_1(
        theta_m_rad=TASK.theta_m_rad, t_m_s=1.0, f1_hz=6.839, r_z=2.0, zeta=0.3, r_c=0.0)
    assert build_profile("M3", {"zeta": 0.7, "r_z": 3.0}, TASK) == modification_3(
        theta_m_rad=TASK.theta_m_rad, t_m_s=1.0, f1_hz=6.839, r_z=3.0, zeta=0.7)
    trap = build_profile("TRAP", {"t_a_s": 0.3, "t_c_s": 0.2, "t_d_s": 0.5},
                         MoveTask(theta_m_rad=1.0, t_m_s=1.0, design_f1_hz=None))
    assert trap == trapezoid(theta_m_rad=1.0, t_a_s=0.3, t_c_s=0.2, t_d_s=0.5)


@given(r_z=st.floats(0.1, 3.0), zeta=st.floats(0.05, 0.95), r_c=st.floats(0.0, 3.0))
def test_every_paper_trial_is_rebuilt_from_its_tag_params_and_task(r_z: float, zeta: float,
                                                                   r_c: float) -> None:
    trial = make_trial("L363", "M1", {"r_z": r_z, "zeta": zeta, "r_c": r_c}, task=TASK)
    assert build_profile(trial.family, trial.params, trial.task) == trial.profile
    assert list(trial.params) == ["r_z", "zeta", "r_c"]


def test_the_paper_design_rebuilds_trial_by_trial() -> None:
    for trial in paper_doe():
        assert build_profile(trial.family, trial.params, trial.task) == trial.profile
        assert trial_id(trial.arm_key, trial.family, trial.params) == trial.trial_id


def test_errors_name_the_family_and_its_parameters() -> None:
    with pytest.raises(FamilyError, match=r"unknown profile family 'M9'; known: M1, M2, M3, TRAP"):
        family_spec("M9")
    with pytest.raises(FamilyError, match=r"takes parameters r_z, zeta; missing: zeta; "
                                          r"unknown: r_n"):
        build_profile("M3", {"r_z": 1.0, "r_n": 2.0}, TASK)
    with pytest.raises(FamilyError, match=r"r_n = nan must be a finite number"):
        build_profile("M2", {"r_n": math.nan}, TASK)
    with pytest.raises(FamilyError, match="needs a design frequency"):
        build_profile("M2", {"r_n": 1.0}, MoveTask(theta_m_rad=1.0, t_m_s=1.0,
                                                   design_f1_hz=None))
    with pytest.raises(FamilyError, match="registered already"):
        register_family(FAMILIES["M1"])


def _cycloid(params: Mapping[str, float], task: MoveTask) -> MotionProfile:
    return CycloidalProfile(theta_m_rad=task.theta_m_rad * params["fraction"], t_m_s=task.t_m_s)


def test_a_registered_family_runs_through_the_batch_engine_and_the_descriptor(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """No branch on the family anywhere: a new tag runs, records and describes itself."""
    spec = FamilySpec(tag="CYC", title="cycloidal", build=_cycloid, needs_design_f1=False,
                      params=(FamilyParam("fraction", "f"),))
    monkeypatch.setitem(FAMILIES, "CYC", spec)
    trial = make_trial("L363", "CYC", {"fraction": 0.5}, task=TASK)
    assert trial.trial_id == "L363-CYC-f0.5"
    settings = SweepSettings(t_r_s=0.5)
    run = run_trial(trial, plant=settings.build_plant(paper_arm("L363")), settings=settings)
    record = record_from_run(run, length_mm=363)
    assert record.status == "ok" and record.family == "CYC" and record.params == {
        "fraction": 0.5}
    assert (record.t_a_s, record.t_c_s, record.t_d_s) == (None, None, None)
    # cycloid: ω_max = 2 θ_m / t_m at τ = 1/2
    assert record.omega_max_radps == pytest.approx(2.0 * TASK.theta_m_rad * 0.5, rel=1e-12)
    assert record.rms_mps2 is not None and record.rms_mps2 > 0.0
    descriptor = build_descriptor(trial, arm=paper_arm("L363"), task=None, settings=settings,
                                  sweep_id="s", trial_index=0,
                                  bag_dir=tmp_path, progress_every_ticks=50)
    again = TrialDescriptor.from_json(descriptor.to_json())
    assert again == descriptor and again.t_a_s is None
    rebuilt = build_profile(again.family, again.params, MoveTask(
        theta_m_rad=again.theta_m_rad, t_m_s=again.t_m_s, design_f1_hz=again.design_f1_hz))
    assert rebuilt == trial.profile


def test_the_trajectory_family_is_defined_by_data_through_the_registry() -> None:
    """The second path: the move from its samples, the id from their digest, the record's
    parameters from the move; refused where parameters are expected."""
    design = modification_3(theta_m_rad=TASK.theta_m_rad, t_m_s=1.0, f1_hz=6.839, r_z=1.0,
                            zeta=0.1)
    t = [k / 1000.0 for k in range(1001)]
    samples = position_samples(t, design.theta_rad(t), source="m3.csv")
    trial = make_defined_trial("L363", "trajectory", samples.to_dict(), task=TASK,
                               control_rate_hz=1000.0)
    assert trial.trial_id == f"L363-trajectory-{samples.digest[:10]}"
    assert trial.profile == trajectory_profile(samples, theta_m_rad=TASK.theta_m_rad,
                                               t_m_s=1.0, control_rate_hz=1000.0)
    assert trial.profile.feasible and trial.params == {
        "n_samples": 1001.0, "t_end_s": 1.0, "theta_end_rad": trial.params["theta_end_rad"]}
    assert abs(trial.params["theta_end_rad"] - TASK.theta_m_rad) < 1e-12
    again = rebuild_trial("L363", "trajectory", {}, task=TASK, definition=trial.definition,
                          control_rate_hz=1000.0)
    assert again.trial_id == trial.trial_id and again.profile == trial.profile
    assert parse_trial_id(trial.trial_id) == ("L363", "trajectory", {})
    with pytest.raises(FamilyError, match="family trajectory is defined by data"):
        build_profile("trajectory", {}, TASK)
    with pytest.raises(FamilyError, match="family M2 is built from its parameters"):
        make_defined_trial("L363", "M2", samples.to_dict(), task=TASK, control_rate_hz=1e3)
    with pytest.raises(DoeError, match="family M2 is built from its parameters"):
        rebuild_trial("L363", "M2", {"r_n": 1.0}, task=TASK, definition=samples.to_dict(),
                      control_rate_hz=1e3)
    with pytest.raises(FamilyError, match="give exactly one of build"):
        FamilySpec(tag="X", title="x", params=(), build=_cycloid,
                   defined=family_spec("trajectory").defined)
    with pytest.raises(FamilyError, match="give exactly one of build"):
        FamilySpec(tag="X", title="x", params=())
    assert isinstance(family_spec("trajectory").defined, DefinedMove)


def test_opt_ids_are_the_sha256_digest_of_the_weights_and_paper_ids_unchanged() -> None:
    """Sixteen listed weights made ids of ~260 characters (a bag directory's name may hold
    255 bytes); the digest id is short, the same for equal weights, and another for weights
    one ulp apart. The paper's ids still list their parameters."""
    weights = [0.1 * i + 1.0 / 3.0 for i in range(16)]
    params = {f"w{i + 1}": w for i, w in enumerate(weights)}
    digest = hashlib.sha256(json.dumps(weights).encode()).hexdigest()[:12]
    assert trial_id("L363", "OPT10", params) == f"L363-OPT10-h{digest}"
    nudged = dict(params, w7=math.nextafter(params["w7"], 2.0))
    assert trial_id("L363", "OPT10", nudged) != trial_id("L363", "OPT10", params)
    assert trial_id("L363", "M1", {"r_z": 2.0, "zeta": 0.3, "r_c": 0.0}) == "L363-M1-rz2-z0.3-rc0"
    with pytest.raises(FamilyError, match="digest, which cannot be read back"):
        parse_trial_id(f"L363-OPT10-h{digest}")


def test_the_rest_family_commands_nothing() -> None:
    rest = build_profile("REST", {}, TASK)
    t = [0.0, 0.3, 0.99, 2.0]
    assert rest.t_m_s == TASK.t_m_s and rest.feasible
    assert list(rest.omega_radps(t)) == [0.0] * 4 and rest.omega_max_radps == 0.0
