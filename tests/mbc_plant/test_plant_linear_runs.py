"""DrivePlant.step's batched linear runs (issue 6) against the per-tick loop they replace.

The reference below is the loop DrivePlant.step ran before: per tick the product
``tick @ [z, V]``, its torques checked at once, the clamped path on a saturating tick. The
batched form must give the same bits for every output, however saturation is scattered.
"""

from __future__ import annotations

import copy
import dataclasses
import functools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_plant.core.plant import DrivePlant, PlantModel, PlantOutputs, matrices_of
from mbc_plant.core.rig import Rig, ServoDrive
from tests.paper import ARMS


@functools.cache
def _plant(max_torque_nm: float) -> PlantModel:
    servo = dataclasses.replace(ServoDrive(), max_torque_nm=max_torque_nm)
    return PlantModel.build(ARMS["L363"].geometry, rig=Rig(servo=servo),
                            calibrate_f1_hz=ARMS["L363"].plant_f1_hz)


def _reference(model: PlantModel, command_v: np.ndarray) -> PlantOutputs:
    """The per-tick loop: one checked matrix-vector product per control tick."""
    plant = DrivePlant(model)
    m = matrices_of(model)
    v = np.asarray(command_v, dtype=float)
    states = np.empty((v.size, m.dim_z))
    torque0 = np.empty(v.size)
    saturated = np.zeros(v.size, dtype=bool)
    z = np.zeros(m.dim_z)
    zv = np.empty(m.dim_z + 1)
    for k in range(v.size):
        states[k] = z
        zv[: m.dim_z] = z
        zv[m.dim_z] = v[k]
        out = m.tick @ zv
        if np.max(np.abs(out[m.dim_z:])) <= m.t_max_nm:
            torque0[k] = out[m.dim_z]
            z = out[: m.dim_z]
        else:
            saturated[k] = True
            z, torque0[k] = plant.clamped_tick(z, float(v[k]))
    return plant.outputs(states, torque0, saturated)


def _assert_identical(a: PlantOutputs, b: PlantOutputs) -> None:
    for f in dataclasses.fields(PlantOutputs):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)


_segment = st.tuples(st.integers(1, 120), st.floats(-10.0, 10.0, allow_nan=False))


@settings(max_examples=25)
@given(segments=st.lists(_segment, min_size=1, max_size=12),
       max_torque_nm=st.sampled_from([1.9, 0.3, 0.05]))
def test_batched_runs_equal_the_per_tick_loop_bit_for_bit(
        segments: list[tuple[int, float]], max_torque_nm: float) -> None:
    """Piecewise-constant commands: steps saturate for a few ticks (1.9 N·m) up to whole
    segments (0.05 N·m), so clamped ticks fall at every position of a linear run."""
    model = _plant(max_torque_nm)
    command = np.concatenate([np.full(n, volts) for n, volts in segments])
    got = DrivePlant(model).step(command)
    want = _reference(model, command)
    _assert_identical(got, want)
    if max_torque_nm == 0.05 and np.max(np.abs(command)) > 1.0:
        assert got.torque_saturated.any()


def test_a_long_trial_with_isolated_saturated_ticks_is_bit_identical() -> None:
    """Longer than one linear run (512 ticks), saturating at a few scattered ticks."""
    model = _plant(0.3)
    rng = np.random.default_rng(7)
    command = np.clip(np.cumsum(rng.normal(0.0, 0.05, 3000)), -10.0, 10.0)
    command[[100, 1500, 2999]] = [9.995, -10.0, 9.995]
    got = DrivePlant(model).step(command)
    assert 0 < np.count_nonzero(got.torque_saturated) < 100
    _assert_identical(got, _reference(model, command))


def test_the_matrices_are_built_once_per_model_object() -> None:
    model = _plant(1.9)
    assert matrices_of(model) is matrices_of(model)
    assert DrivePlant(model).matrices is matrices_of(model)
    other = dataclasses.replace(model)
    assert matrices_of(other) is not matrices_of(model)
    np.testing.assert_array_equal(matrices_of(other).tick, matrices_of(model).tick)


@settings(max_examples=25)
@given(segments=st.lists(_segment, min_size=1, max_size=8),
       blocks=st.lists(st.integers(1, 400), min_size=1, max_size=12),
       max_torque_nm=st.sampled_from([1.9, 0.3, 0.05]))
def test_the_linear_run_carried_from_step_to_step_gives_the_per_tick_bits(
        segments: list[tuple[int, float]], blocks: list[int], max_torque_nm: float) -> None:
    """The run length goes on doubling from one step to the next (and restarts at a clamped
    tick and at reset): stepping in any blocks, saturating or not, is the per-tick loop."""
    model = _plant(max_torque_nm)
    command = np.concatenate([np.full(n, volts) for n, volts in segments])
    plant = DrivePlant(model)
    plant.step(command[::-1])  # a history, then reset: the next trial starts afresh
    plant.reset()
    parts, at = [], 0
    for size in blocks * (1 + command.size // sum(blocks)):
        if at >= command.size:
            break
        parts.append(plant.step(command[at:at + size]))
        at += size
    got = PlantOutputs(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                          for f in dataclasses.fields(PlantOutputs)})
    _assert_identical(got, _reference(model, command))


def test_a_copied_plant_steps_as_the_original() -> None:
    """The work buffer's row views are rebuilt for a copy (they would not alias a copied
    buffer): a plant copied mid-trial, shallow or deep, goes on with the same bits."""
    model = _plant(0.3)
    command = np.clip(np.cumsum(np.random.default_rng(3).normal(0.0, 0.2, 900)), -10.0, 10.0)
    command[[350, 600]] = [9.995, -10.0]  # saturating ticks after the copy
    plant = DrivePlant(model)
    plant.step(command[:300])
    twins = [copy.copy(plant), copy.deepcopy(plant)]
    want = plant.step(command[300:550])  # shorter than the first step: the same buffer
    assert want.torque_saturated.any()
    for twin in twins:
        _assert_identical(twin.step(command[300:550]), want)
