"""DrivePlant.step's batched linear runs (issue 6) against the per-tick loop they replace.

The reference below is the loop DrivePlant.step ran before: per tick the product
``tick @ [z, V]``, its torques checked at once, the clamped path on a saturating tick. The
batched form must give the same bits for every output, however saturation is scattered.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_plant.core.constants import STANDARD_GRAVITY_MPS2
from mbc_plant.core.plant import (
    DrivePlant,
    PlantModel,
    PlantOutputs,
    _weighted_sum,
    matrices_of,
)
from mbc_plant.core.rig import Rig, ServoDrive
from tests.paper import ARMS
from tests.strategies import float64_specials, with_specials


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


# --- the outputs' sums: numpy's reduction, one call per term -----------------------------------

def _reduce_rows_dot(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """What DrivePlant.outputs summed with before _weighted_sum: x @ wᵀ (or x @ w) as an
    elementwise product reduced along its last axis by np.add.reduce."""
    product = x * w if w.ndim == 1 else x[:, None, :] * w[None, :, :]
    out: np.ndarray = np.add.reduce(product, axis=-1)
    return out


def _reference_outputs(plant: DrivePlant, states: np.ndarray, torque0: np.ndarray,
                       saturated: np.ndarray) -> PlantOutputs:
    """DrivePlant.outputs as it was computed before, row by row of the states."""
    m, modes = plant.matrices, plant.model.modes
    n = modes.n_modes
    x = states[:, : m.dim_z - 1]
    accel = _reduce_rows_dot(x, m.a[n + 1:]) + np.outer(torque0, m.b[n + 1:])
    phi, eta, phi_dot = x[:, 0], x[:, 1: n + 1], x[:, n + 1]
    phi_dd, eta_dd = accel[:, 0], accel[:, 1:]
    xs = modes.sensor_position_m
    elastic = _reduce_rows_dot(eta_dd, modes.sensor_shape)
    twist = _reduce_rows_dot(eta, modes.root_shape)
    specific = np.empty((states.shape[0], 3))
    specific[:, 0] = xs * phi_dd + elastic
    specific[:, 1] = xs * phi_dot**2
    specific[:, 2] = STANDARD_GRAVITY_MPS2
    return PlantOutputs(
        joint_angle_rad=phi.copy(), joint_speed_radps=phi_dot.copy(),
        joint_accel_radps2=phi_dd.copy(), arm_root_angle_rad=phi + twist,
        motor_torque_nm=torque0, gearbox_torque_nm=-modes.joint_stiffness_nm_per_rad * twist,
        sensor_specific_force_mps2=specific, sensor_elastic_accel_mps2=elastic,
        sensor_deflection_m=_reduce_rows_dot(eta, modes.sensor_shape),
        torque_saturated=saturated)


def _bits(a: np.ndarray) -> tuple[tuple[int, ...], str, bytes]:
    """Shape, type and bytes, every NaN written as one NaN: which of two NaNs an addition
    keeps depends on the lane numpy's SIMD loop gives it (x86 keeps the first operand's in
    the vector body, its compiled tail may keep the other), so neither the reduction nor
    the elementwise additions around it ever fixed a NaN's payload or sign."""
    out = np.array(a)
    if out.dtype.kind == "f":
        out[np.isnan(out)] = np.nan
    return out.shape, out.dtype.str, out.tobytes()


def _drawn(rng: np.random.Generator, shape: tuple[int, ...],
           specials: list[tuple[int, float]]) -> np.ndarray:
    """Values of every magnitude, a fifth of them ±0.0, with the drawn specials."""
    out = rng.normal(size=shape) * 10.0 ** rng.integers(-30, 30, size=shape)
    out[rng.random(shape) < 0.1] = -0.0
    out[rng.random(shape) < 0.1] = 0.0
    return with_specials(out, specials)


_SPECIALS = float64_specials(max_size=8)


@settings(max_examples=200, deadline=None)
@given(terms=st.one_of(st.integers(0, 20), st.sampled_from([24, 31, 32, 33, 127, 128, 129,
                                                             140])),
       n=st.integers(0, 30), outputs=st.sampled_from([None, 1, 3, 4]),
       seed=st.integers(0, 2**16), specials=_SPECIALS, w_specials=_SPECIALS)
def test_weighted_sum_is_numpys_reduction_bit_for_bit(terms: int, n: int, outputs: int | None,
                                                      seed: int,
                                                      specials: list[tuple[int, float]],
                                                      w_specials: list[tuple[int, float]]
                                                      ) -> None:
    """Any number of terms (fewer than 8, 8 accumulators and a tail, past numpy's block of
    128), any number of ticks, ±inf, ±0.0, subnormals and NaNs (see _bits)."""
    rng = np.random.default_rng(seed)
    x = _drawn(rng, (n, terms), specials)
    w = _drawn(rng, (terms,) if outputs is None else (outputs, terms), w_specials)
    with np.errstate(all="ignore"):
        want = _reduce_rows_dot(x, w)
        got = _weighted_sum(np.ascontiguousarray(x.T), w)
    assert _bits(got if outputs is None else got.T) == _bits(want)


def test_numpys_reduction_order_is_the_pairwise_one() -> None:
    """What _pairwise_sum reproduces, on values that tell the orders apart: fewer than 8
    terms one after the other, 8 in accumulator pairs, and 0.0 as the start."""
    big = 1e16  # 1e16 + 1 rounds back to 1e16 (ties to even), 1e16 + 2 does not
    assert np.add.reduce(np.array([[big, 1.0, 1.0]]), axis=-1)[0] == big
    assert np.add.reduce(np.array([[big] + [1.0] * 7]), axis=-1)[0] == big + 6.0
    assert math.copysign(1.0, np.add.reduce(np.array([[-0.0] * 8]), axis=-1)[0]) == 1.0


@settings(max_examples=40, deadline=None)
@given(n=st.integers(0, 250), seed=st.integers(0, 2**16), specials=_SPECIALS,
       modes=st.sampled_from([1, 2, 3, 5]))
def test_outputs_are_the_per_row_reduction_bit_for_bit(n: int, seed: int,
                                                       specials: list[tuple[int, float]],
                                                       modes: int) -> None:
    model = PlantModel.build(ARMS["L363"].geometry, calibrate_f1_hz=ARMS["L363"].plant_f1_hz,
                             n_modes=modes) if modes != 3 else _plant(40.0)
    plant = DrivePlant(model)
    rng = np.random.default_rng(seed)
    states = _drawn(rng, (n, plant.matrices.dim_z), specials)
    torque0 = _drawn(rng, (n,), [])
    saturated = rng.random(n) < 0.5
    with np.errstate(all="ignore"):
        got = plant.outputs(states, torque0, saturated)
        want = _reference_outputs(plant, states, torque0, saturated)
    for f in dataclasses.fields(PlantOutputs):
        assert _bits(getattr(got, f.name)) == _bits(getattr(want, f.name)), f.name
