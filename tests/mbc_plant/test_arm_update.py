"""The calibrated arm (mbc_plant.core.arm_update) and the definition writer
(mbc_plant.core.definition_io.definition_yaml).

The truths are plants built independently of the solver: the shipped L363 geometry with its
Rayleigh α, β doubled by dataclasses.replace, calibrated to 6.85 Hz; its coupled pole is what
a recording shows, and the solver must find 6.85 Hz and 2 α, 2 β back from it alone.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_plant.arm_files import paper_arm, read_arm_mapping, shipped_arm_files
from mbc_plant.core.arm_update import (
    ArmUpdateError,
    RayleighDamping,
    arm_for_coupled_mode_1,
    coupled_pole,
    updated_arm_mapping,
)
from mbc_plant.core.definition_io import (
    DefinitionError,
    definition_yaml,
    differences,
    load_yaml_mapping,
)
from mbc_plant.core.plant import PlantModel, coupled_mode_1
from tests.strategies import printable_text

ARM = paper_arm("L363")
G = ARM.geometry


def _pole(geometry: Any, target_hz: float) -> tuple[float, float]:
    return coupled_mode_1(PlantModel.build(geometry, rig=ARM.rig(), calibrate_f1_hz=target_hz,
                                           n_modes=ARM.n_modes, n_elements=ARM.n_elements))


def test_doubled_damping_and_the_target_are_found_from_the_coupled_pole_alone() -> None:
    doubled = dataclasses.replace(G, rayleigh_alpha_per_s=2 * G.rayleigh_alpha_per_s,
                                  rayleigh_beta_s=2 * G.rayleigh_beta_s)
    f_n, zeta = _pole(doubled, 6.85)
    assert f_n < 6.85 * 0.9995 and zeta > 1.9 * _pole(G, 6.85)[1]  # what the solver must undo
    fit = arm_for_coupled_mode_1(ARM, f_n_hz=f_n, zeta=zeta)
    assert fit.mode1_target_hz == pytest.approx(6.85, rel=1e-8)
    assert fit.damping_factor == pytest.approx(2.0, rel=1e-7)
    assert fit.damping.alpha_per_s == pytest.approx(2 * G.rayleigh_alpha_per_s, rel=1e-7)
    assert fit.damping.beta_s == pytest.approx(2 * G.rayleigh_beta_s, rel=1e-7)
    assert (fit.f_n_hz, fit.zeta) == pytest.approx((f_n, zeta), rel=1e-9)


def test_the_arms_own_pole_gives_the_arm_back() -> None:
    f_n, zeta = coupled_pole(ARM, rig=ARM.rig(), mode1_target_hz=6.85,
                             damping=RayleighDamping(G.rayleigh_alpha_per_s, G.rayleigh_beta_s))
    fit = arm_for_coupled_mode_1(ARM, f_n_hz=f_n, zeta=zeta)
    assert fit.mode1_target_hz == pytest.approx(6.85, rel=1e-9)
    assert fit.damping_factor == pytest.approx(1.0, rel=1e-8) and fit.steps <= 10


def test_an_undamped_arm_takes_stiffness_proportional_damping() -> None:
    undamped = dataclasses.replace(ARM, geometry=dataclasses.replace(
        G, rayleigh_alpha_per_s=0.0, rayleigh_beta_s=0.0))
    fit = arm_for_coupled_mode_1(undamped, f_n_hz=5.0, zeta=0.03)
    assert fit.damping.alpha_per_s == 0.0 and fit.damping.beta_s > 0.0
    geometry = dataclasses.replace(G, rayleigh_alpha_per_s=0.0,
                                   rayleigh_beta_s=fit.damping.beta_s)
    assert _pole(geometry, fit.mode1_target_hz) == pytest.approx((5.0, 0.03), rel=1e-8)
    # ζ ≈ β ω / 2 for a β-only mode 1 (the drive moves it little)
    assert fit.damping.beta_s == pytest.approx(2 * 0.03 / (2 * math.pi * 5.0), rel=0.05)


@pytest.mark.parametrize(("f_n", "zeta", "message"), [
    (0.0, 0.02, "f_n_hz = 0.0 must be a finite frequency > 0 Hz"),
    (math.nan, 0.02, "f_n_hz = nan must be"),
    (6.8, 0.0, "zeta = 0.0 must lie in (0, 0.5)"),
    (6.8, 0.7, "zeta = 0.7 must lie in (0, 0.5)"),
])
def test_values_out_of_range_are_refused(f_n: float, zeta: float, message: str) -> None:
    with pytest.raises(ArmUpdateError) as exc:
        arm_for_coupled_mode_1(ARM, f_n_hz=f_n, zeta=zeta)
    assert message in str(exc.value)


def test_the_updated_mapping_differs_from_the_file_in_the_identified_fields_only() -> None:
    base = read_arm_mapping(shipped_arm_files()["L363"])
    mapping, arm = updated_arm_mapping(base, mode1_target_hz=6.2,
                                       damping=RayleighDamping(0.004, 0.002))
    assert sorted(differences(base, mapping)) == [
        "calibration.mode1_target_hz: 6.85 there, 6.2 now",
        "damping.rayleigh_alpha_per_s: 0.00171 there, 0.004 now",
        "damping.rayleigh_beta_s: 0.00085 there, 0.002 now"]
    assert arm.calibrate_f1_hz == 6.2 and arm.geometry.rayleigh_beta_s == 0.002
    assert base["calibration"] == {"mode1_target_hz": 6.85}  # the base is not touched
    assert dataclasses.replace(arm, calibrate_f1_hz=6.85, geometry=G) == ARM
    with pytest.raises(DefinitionError,
                       match=r"calibration\.mode1_target_hz = -1\.0 Hz must be > 0"):
        updated_arm_mapping(base, mode1_target_hz=-1.0)


_scalars = st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.integers(-10**9, 10**9),
                     printable_text(max_size=12),
                     st.booleans(), st.none())
_values = st.recursive(_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True), inner, max_size=4)),
    max_leaves=12)


@settings(max_examples=60, deadline=None)
@given(mapping=st.dictionaries(st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True), _values,
                               min_size=1, max_size=6),
       header=st.lists(st.from_regex(r"[ -~]{0,40}", fullmatch=True), max_size=3))
def test_a_written_definition_reads_back_equal(mapping: dict[str, Any],
                                               header: list[str]) -> None:
    """Every float (1e-05, 4.051e10, -0.0), int, text and nesting comes back as written;
    the header lines are comments."""
    text = definition_yaml(mapping, header=header)
    assert load_yaml_mapping(text, source="t") == mapping
    assert text.splitlines()[:len(header)] == [f"# {h}" if h else "#" for h in header]


def test_the_shipped_arm_written_out_is_the_shipped_arm() -> None:
    base = read_arm_mapping(shipped_arm_files()["L363"])
    _, arm = updated_arm_mapping(load_yaml_mapping(definition_yaml(base), source="t"),
                                       mode1_target_hz=6.85)
    assert arm == ARM
