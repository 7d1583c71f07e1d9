"""The paper's design of experiments: counts, ids, order, infeasible rows, grids, reference."""

from __future__ import annotations

import pytest

from mbc_profiles.core.doe import (
    DoeError,
    DoeGrid,
    Trial,
    format_number,
    reference_candidate_ids,
    trial_id,
)
from mbc_profiles.core.profiles import (
    Family,
    M1Params,
    ProfileDesign,
    modification_1,
    modification_2,
    modification_3,
)
from mbc_profiles.paper_design import arm_trials, paper_doe, paper_grid
from tests.paper import ARMS

# Written out as text, independently of the code's number formatting.
ZETAS = ["0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9"]
R_N = {"L363": ["0", "0.5", "1", "1.5", "2", "2.5", "3"],
       "L500": ["0", "0.5", "1", "1.5", "2", "2.5", "3", "3.5", "4", "4.5", "5", "5.5", "6",
                "6.5", "7", "7.5", "8", "8.5", "9", "9.5", "10"]}


def design(trial: Trial) -> ProfileDesign:
    """A paper trial's move, which is a trapezoidal ProfileDesign."""
    assert isinstance(trial.profile, ProfileDesign)
    return trial.profile


def _expected_ids(arm: str) -> list[str]:
    ids = [f"{arm}-M1-rz{rz}-z{z}-rc{rc}" for rz in "123" for z in ZETAS for rc in "02"]
    ids += [f"{arm}-M2-rn{rn}" for rn in R_N[arm]]
    ids += [f"{arm}-M3-rz{rz}-z{z}" for rz in "123" for z in ZETAS]
    return ids


def _by_family(trials: list[Trial]) -> dict[Family, int]:
    counts = dict.fromkeys(Family, 0)
    for t in trials:
        counts[Family(t.family)] += 1
    return counts


def test_counts_per_arm() -> None:
    l363 = list(arm_trials("L363"))
    l500 = list(arm_trials("L500"))
    assert _by_family(l363) == {Family.M1: 54, Family.M2: 7, Family.M3: 27, Family.TRAPEZOID: 0}
    assert _by_family(l500) == {Family.M1: 54, Family.M2: 21, Family.M3: 27,
                                Family.TRAPEZOID: 0}
    assert len(l363) == 88 and len(l500) == 102
    assert paper_grid("L363").counts == (54, 7, 27) and paper_grid("L500").counts == (54, 21, 27)
    assert len(list(paper_doe())) == 190


def test_ids_and_order_are_the_tables() -> None:
    ids = [t.trial_id for t in paper_doe()]
    assert ids == _expected_ids("L363") + _expected_ids("L500")
    assert len(set(ids)) == len(ids)
    assert ids[0] == "L363-M1-rz1-z0.1-rc0" and ids[1] == "L363-M1-rz1-z0.1-rc2"
    assert ids[54] == "L363-M2-rn0" and ids[88] == "L500-M1-rz1-z0.1-rc0"
    assert "L363-M1-rz2-z0.3-rc0" in ids and "L363-M2-rn1.5" in ids
    assert "L500-M3-rz1-z0.1" in ids


def test_deterministic_and_ids_match_designs() -> None:
    first, second = list(paper_doe()), list(paper_doe())
    assert first == second
    for t in first:
        assert t.trial_id == trial_id(t.arm_key, t.family, t.params)
        assert t.trial_id.startswith(t.arm_key + "-" + t.family + "-")
        arm = ARMS[t.arm_key]
        assert design(t).theta_m_rad == arm.theta_m_rad and design(t).t_m_s == arm.t_m_s
        assert design(t).f1_hz == arm.design_f1_hz


def test_trials_carry_the_family_designs() -> None:
    trials = {t.trial_id: t for t in paper_doe()}
    arm = ARMS["L363"]
    task = {"theta_m_rad": arm.theta_m_rad, "t_m_s": 1.0, "f1_hz": 6.839}
    assert design(trials["L363-M1-rz2-z0.3-rc0"]) == modification_1(r_z=2.0, zeta=0.3, r_c=0.0,
                                                                   **task)
    assert design(trials["L363-M2-rn1.5"]) == modification_2(r_n=1.5, **task)
    assert design(trials["L363-M3-rz3-z0.7"]) == modification_3(r_z=3.0, zeta=0.7, **task)
    assert design(trials["L500-M1-rz1-z0.1-rc0"]).params == M1Params(1.0, 0.1, 0.0)
    assert design(trials["L500-M1-rz1-z0.1-rc0"]).f1_hz == 4.173


def test_infeasible_rows_are_reported_with_reason() -> None:
    # L500 M2: t_n = 1 / (2 · 4.173) = 0.1198179 s, t_d = 0.75 − r_n t_n > 0 ⇔ r_n < 6.2595:
    # r_n = 6 is the last feasible row (t_d = 0.03109 s); 6.5 … 10 (8 rows) are infeasible.
    m2 = [t for t in arm_trials("L500") if t.family == Family.M2]
    bad = [t for t in m2 if not design(t).feasible]
    assert [t.trial_id for t in bad] == [f"L500-M2-rn{rn}" for rn in R_N["L500"][13:]]
    six = next(t for t in m2 if t.trial_id == "L500-M2-rn6")
    assert design(six).feasible and design(six).t_d_s == pytest.approx(0.03109274, rel=1e-6)
    # r_n = 6.5: t_d = 0.75 − 6.5 · 0.1198179 = −0.02882 s
    assert design(bad[0]).feasibility.reason == (
        "t_a = t_d = -0.02882 s ≤ 0: r_n t_n = 0.7788 s reaches t_m/2 = 0.75 s; r_n must be "
        "< t_m / (2 t_n) = 6.2595; lower r_n or lengthen t_m")
    # L363 M2 never runs out of time: 3 · 0.0731101 = 0.219 s < 0.5 s
    assert all(design(t).feasible for t in arm_trials("L363") if t.family == Family.M2)
    # M3 r_z = 3, ζ = 0.9: t_1m = 3 / (2 f1 √0.19) = 0.5032 s > 0.5 (L363), 0.8246 s > 0.75 (L500)
    infeasible = [t.trial_id for t in paper_doe() if not design(t).feasible]
    assert infeasible == ["L363-M3-rz3-z0.9"] + [t.trial_id for t in bad] + ["L500-M3-rz3-z0.9"]
    m3 = {t.trial_id: t for t in paper_doe()}["L363-M3-rz3-z0.9"]
    assert "t_1m = r_z π / w_d = 0.5032 s" in design(m3).feasibility.reason


def test_reference_candidates() -> None:
    assert reference_candidate_ids("L363", grid=paper_grid("L363")) == (
        "L363-M1-rz1-z0.1-rc0", "L363-M1-rz1-z0.1-rc2")
    assert reference_candidate_ids("L500", grid=paper_grid("L500")) == (
        "L500-M1-rz1-z0.1-rc0", "L500-M1-rz1-z0.1-rc2")
    ids = {t.trial_id for t in paper_doe()}
    assert set(reference_candidate_ids("L363", grid=paper_grid("L363"))) <= ids
    assert reference_candidate_ids("L363", grid=DoeGrid(m1_r_c=(0.0,))) == (
        "L363-M1-rz1-z0.1-rc0",)
    with pytest.raises(DoeError, match="reference"):
        reference_candidate_ids("L363", grid=DoeGrid(m1_zeta=(0.2, 0.3)))


def test_format_number_is_stable() -> None:
    assert format_number(0.1 * 3) == "0.3"  # 0.30000000000000004
    assert [format_number(x) for x in (1.0, 0.0, -0.0, 1.5, 10.0, 2.5e-5, 1e12)] == [
        "1", "0", "0", "1.5", "10", "2.5e-5", "1e12"]
    grid = DoeGrid(m1_zeta=tuple(0.1 * i for i in range(1, 4)), m1_r_z=(1,), m1_r_c=(0,))
    ids = [t.trial_id for t in arm_trials("L363", grid=grid) if t.family == Family.M1]
    assert ids == ["L363-M1-rz1-z0.1-rc0", "L363-M1-rz1-z0.2-rc0", "L363-M1-rz1-z0.3-rc0"]
    trap = {"t_a_s": 0.2, "t_c_s": 0.5, "t_d_s": 0.3}
    assert trial_id("L363", "TRAP", trap) == "L363-TRAP-ta0.2-tc0.5-td0.3"
    assert trial_id("L500", "M3", {"r_z": 2.0, "zeta": 0.25}) == "L500-M3-rz2-z0.25"
    assert trial_id("L500", "M2", {"r_n": 0.5}) == "L500-M2-rn0.5"


def test_grids_and_f1_are_configurable() -> None:
    grid = DoeGrid(m1_r_z=(2.0,), m1_zeta=(0.5,), m1_r_c=(0.0, 1.0), m2_r_n=(0.0, 0.25),
                   m3_r_z=(1.0, 2.0), m3_zeta=(0.2,))
    trials = list(arm_trials("L363", grid=grid, f1_hz=6.85))
    assert [t.trial_id for t in trials] == [
        "L363-M1-rz2-z0.5-rc0", "L363-M1-rz2-z0.5-rc1", "L363-M2-rn0", "L363-M2-rn0.25",
        "L363-M3-rz1-z0.2", "L363-M3-rz2-z0.2"]
    assert all(design(t).f1_hz == 6.85 for t in trials)
    only_l500 = list(paper_doe(arms=["L500"], grids={"L500": grid}, f1_hz={"L500": 4.187}))
    assert [t.trial_id[:5] for t in only_l500] == ["L500-"] * 6
    assert design(only_l500[0]).f1_hz == 4.187
    reversed_order = [t.arm_key for t in paper_doe(arms=["L500", "L363"])]
    assert reversed_order[0] == "L500" and reversed_order[-1] == "L363"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"m1_r_z": ()}, "m1_r_z grid is empty"),
        ({"m1_zeta": (0.1, 1.0)}, r"m1_zeta value 1.0 is outside the allowed range \(0.0, 1.0\)"),
        ({"m3_zeta": (0.0,)}, "m3_zeta"),
        ({"m1_r_z": (0.0, 1.0)}, "m1_r_z value 0.0"),
        ({"m1_r_c": (-1.0,)}, "m1_r_c"),
        ({"m2_r_n": (0.5, float("nan"))}, "m2_r_n value nan"),
        ({"m3_r_z": (float("inf"),)}, "m3_r_z"),
        ({"m1_zeta": (0.3, 0.1 * 3)}, "m1_zeta grid repeats 0.3"),
    ],
)
def test_grid_validation(kwargs: dict[str, tuple[float, ...]], message: str) -> None:
    with pytest.raises(DoeError, match=message):
        DoeGrid(**kwargs)


def test_sweep_option_validation() -> None:
    with pytest.raises(DoeError, match="shipped tasks are for L363, L500"):
        list(arm_trials("L999"))
    with pytest.raises(DoeError, match="f1_hz"):
        list(arm_trials("L363", f1_hz=0.0))
    with pytest.raises(DoeError, match="not in the sweep"):
        list(paper_doe(arms=["L363"], grids={"L500": DoeGrid()}))
    with pytest.raises(DoeError, match="repeats"):
        list(paper_doe(arms=["L363", "L363"]))
    with pytest.raises(DoeError, match="empty"):
        list(paper_doe(arms=[]))
