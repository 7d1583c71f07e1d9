"""plant_matrices: each named step against what it promises (the mechanics, the speed loop,
the composed tick), on both arms."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_plant.core.plant import PlantModel, matrices_of
from mbc_plant.core.plant_matrices import (
    PlantMatrices,
    build_matrices,
    drive_inertia_output_kgm2,
    speed_loop_gains,
)
from tests.paper import ARMS

ARM_KEYS = sorted(ARMS)


@functools.cache
def _model(arm: str) -> PlantModel:
    return PlantModel.build(ARMS[arm].geometry, calibrate_f1_hz=ARMS[arm].plant_f1_hz)


@functools.cache
def _matrices(arm: str) -> PlantMatrices:
    model = _model(arm)
    return build_matrices(model.rig, model.modes)


@pytest.mark.parametrize("arm", ARM_KEYS)
def test_built_matrices_are_the_ones_the_plant_steps_with(arm: str) -> None:
    built, cached = _matrices(arm), matrices_of(_model(arm))
    for name in ("a", "b", "ad", "bd", "tick"):
        assert getattr(built, name).tobytes() == getattr(cached, name).tobytes(), name


@pytest.mark.parametrize("arm", ARM_KEYS)
def test_the_speed_loop_crosses_over_at_its_bandwidth_on_the_rigid_load(arm: str) -> None:
    model = _model(arm)
    servo, n = model.rig.servo, model.rig.gearbox.ratio
    kp, ki = speed_loop_gains(model.rig, model.modes)
    rigid_motor_inertia = servo.rotor_inertia_kgm2 + model.modes.joint_inertia_kgm2 / n**2
    w_bw = 2.0 * math.pi * servo.speed_loop_bandwidth_hz
    assert kp / rigid_motor_inertia == pytest.approx(w_bw, rel=1e-12)
    assert ki / kp == pytest.approx(w_bw / servo.speed_loop_integral_ratio, rel=1e-12)
    assert model.speed_loop_gains == (kp, ki)
    assert model.drive_inertia_output_kgm2 == drive_inertia_output_kgm2(model.rig) == \
        servo.rotor_inertia_kgm2 * n**2


@pytest.mark.parametrize("arm", ARM_KEYS)
def test_the_state_space_is_the_mechanics_of_the_joint_and_its_modes(arm: str) -> None:
    """ẋ = A x + B T with x = [q, q̇]: q̇ is the derivative of q, and a motor torque T drives
    the coupled mass matrix M (drive + joint inertia, each mode's participation) through the
    gear ratio, M q̈ = [N, 0 …] T, changing no position at once."""
    model, m = _model(arm), _matrices(arm)
    n1 = model.modes.n_modes + 1
    modes = model.modes
    mass = np.eye(n1)
    mass[0, 0] = drive_inertia_output_kgm2(model.rig) + modes.joint_inertia_kgm2
    mass[0, 1:] = mass[1:, 0] = modes.participation
    force = np.zeros(n1)
    force[0] = model.rig.gearbox.ratio
    np.testing.assert_allclose(mass @ m.b[n1:], force, rtol=1e-12, atol=1e-12)
    assert np.all(m.b[:n1] == 0.0)  # a torque changes accelerations, not positions, at once
    np.testing.assert_array_equal(m.a[:n1, n1:], np.eye(n1))


@pytest.mark.parametrize("arm", ARM_KEYS)
@settings(max_examples=25, deadline=None)
@given(z_scale=st.floats(min_value=-1.0, max_value=1.0),
       volts=st.floats(min_value=-10.0, max_value=10.0), seed=st.integers(0, 2**16))
def test_the_composed_tick_is_its_substeps_one_after_the_other(
        arm: str, z_scale: float, volts: float, seed: int) -> None:
    """tick @ [z, V] gives z after all substeps of e = kv·V − N·φ̇, T = Kp·e + I,
    x' = Ad x + Bd T, I' = I + Ki·h·e, and the torque T of each substep."""
    m = _matrices(arm)
    z = z_scale * np.random.default_rng(seed).standard_normal(m.dim_z)
    out = m.tick @ np.concatenate([z, [volts]])
    dim_x = m.dim_z - 1
    x, integ = z[:dim_x].copy(), float(z[dim_x])
    torques = []
    for _ in range(m.substeps):
        error = m.v_to_rad_s * volts - m.ratio * float(x[dim_x // 2])
        torque = m.kp * error + integ
        torques.append(torque)
        x = m.ad @ x + m.bd * torque
        integ += m.ki * m.h_s * error
    scale = 1.0 + float(np.max(np.abs(out)))
    np.testing.assert_allclose(out[:dim_x], x, rtol=1e-9, atol=1e-9 * scale)
    assert out[dim_x] == pytest.approx(integ, rel=1e-9, abs=1e-9 * scale)
    np.testing.assert_allclose(out[m.dim_z:], torques, rtol=1e-9, atol=1e-9 * scale)
