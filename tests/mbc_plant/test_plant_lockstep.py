"""plant_lockstep.simulate_many (the batch engine's trials side by side) against simulate.

Every output must carry the same bits as the trial run alone, whatever the mix of lengths,
however saturation is scattered over the trials, and across groups.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_plant.core import plant_lockstep
from mbc_plant.core.plant import DrivePlant, PlantInputError, PlantModel, PlantOutputs, simulate
from mbc_plant.core.plant_lockstep import simulate_many
from mbc_plant.core.rig import Rig, ServoDrive
from tests.paper import ARMS


@functools.cache
def _plant(max_torque_nm: float) -> PlantModel:
    servo = dataclasses.replace(ServoDrive(), max_torque_nm=max_torque_nm)
    return PlantModel.build(ARMS["L363"].geometry, rig=Rig(servo=servo),
                            calibrate_f1_hz=ARMS["L363"].plant_f1_hz)


def _assert_identical(a: PlantOutputs, b: PlantOutputs) -> None:
    for f in dataclasses.fields(PlantOutputs):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert x.shape == y.shape, f.name
        assert x.tobytes() == y.tobytes(), f.name  # the bits, signed zeros included


def _assert_all_identical(model: PlantModel, commands: list[np.ndarray]) -> list[PlantOutputs]:
    got = list(simulate_many(model, commands))
    assert len(got) == len(commands)
    for command, outputs in zip(commands, got, strict=True):
        _assert_identical(outputs, simulate(model, command))
    return got


_segment = st.tuples(st.integers(1, 60), st.floats(-10.0, 10.0, allow_nan=False))
_command = st.lists(_segment, max_size=6).map(
    lambda segments: np.concatenate([np.zeros(0)] + [np.full(n, v) for n, v in segments]))


@settings(max_examples=20, deadline=None)
@given(commands=st.lists(_command, min_size=1, max_size=7),
       max_torque_nm=st.sampled_from([1.9, 0.3, 0.05]))
def test_trials_stepped_together_equal_each_alone_bit_for_bit(
        commands: list[np.ndarray], max_torque_nm: float) -> None:
    """Piecewise-constant commands of mixed lengths (empty ones too): at 0.05 N·m steps
    saturate for whole segments, at 1.9 N·m for a few ticks, in some trials and not others."""
    _assert_all_identical(_plant(max_torque_nm), commands)


def test_saturation_in_one_trial_leaves_the_others_on_the_linear_path() -> None:
    model = _plant(0.3)
    rng = np.random.default_rng(11)
    quiet = np.clip(np.cumsum(rng.normal(0.0, 0.01, 1500)), -2.0, 2.0)
    spiky = quiet.copy()
    spiky[[10, 700, 1499]] = [9.995, -10.0, 9.995]
    got = _assert_all_identical(model, [quiet, spiky, quiet[:900]])
    assert not got[0].torque_saturated.any() and not got[2].torque_saturated.any()
    assert 0 < np.count_nonzero(got[1].torque_saturated) < 50


def test_groups_of_bounded_memory_keep_the_commands_order(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A group holds the rows of ~2 trials here, so 5 trials run in several groups."""
    model = _plant(1.9)
    commands = [np.full(400 + 50 * i, 1.0 + i) for i in range(5)]
    row_bytes = DrivePlant(model).matrices.tick.shape[0] * 8
    monkeypatch.setattr(plant_lockstep, "_LOCKSTEP_GROUP_BYTES", 2 * 700 * row_bytes)
    groups: list[int] = []
    real_group = plant_lockstep._lockstep_group

    def counted(plant: DrivePlant, volts: list[np.ndarray]) -> Iterator[PlantOutputs]:
        groups.append(len(volts))
        return real_group(plant, volts)

    monkeypatch.setattr(plant_lockstep, "_lockstep_group", counted)
    got = _assert_all_identical(model, commands)
    assert groups == [2, 2, 1]
    assert [len(o) for o in got] == [400, 450, 500, 550, 600]


def test_a_non_finite_command_is_rejected_before_any_trial_runs() -> None:
    commands = [np.zeros(5), np.array([0.0, np.inf])]
    with pytest.raises(PlantInputError, match=r"commands_v\[1\]\[1\] = inf"):
        simulate_many(_plant(1.9), commands)
