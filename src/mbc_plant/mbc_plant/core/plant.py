"""The drive + arm plant as a streaming object (SPEC §1, §4 decision 1).

Chain: speed command (V, held over each control period, as the myRIO's DAC
holds it) → servo speed reference → digital PI speed loop at the drive's
speed-loop rate (current loop ideal: the PI output is motor torque, clamped
at the motor's maximum) → motor rotor + harmonic drive (ratio N, output-side
stiffness K_m) → reduced-modal arm (ArmModes).

Mechanics between speed-loop updates are integrated exactly (zero-order hold
on the torque, matrix exponential; mbc_plant.core.plant_matrices builds the maps). When no
speed-loop update of a control
period saturates, the whole period is one exact linear map; otherwise that
period is re-run update by update with the clamp and conditional integration
(anti-windup). The choice is made per period from the state alone, so any
blocking of the input gives bit-identical outputs.

Outputs for control tick k are the state at t_k = k / f_c, with accelerations
and torques as right-hand limits (the torque of the tick's first speed-loop
update, which already sees the command V_k).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbc_plant.core.constants import STANDARD_GRAVITY_MPS2
from mbc_plant.core.modal import (
    DEFAULT_N_ELEMENTS,
    DEFAULT_N_MODES,
    ArmModes,
    calibrate_stiffness_scale,
    in_plane_modes,
)
from mbc_plant.core.plant_matrices import (
    PlantMatrices,
    build_matrices,
    drive_inertia_output_kgm2,
    speed_loop_gains,
)
from mbc_plant.core.rig import ArmGeometry, Rig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

MAX_LINEAR_RUN = 512
"""Ticks taken as the linear map before their torques are checked (see DrivePlant.step)."""
FIRST_LINEAR_RUN = 1
"""The linear run's length after a reset or a tick on the clamped path (then it doubles)."""


class PlantInputError(ValueError):
    """The plant was given an input it cannot use."""


@dataclass(frozen=True)
class PlantOutputs:
    """One block of plant outputs, one row per control tick (SI units)."""

    joint_angle_rad: FloatArray
    """Gearbox output angle φ (motor encoder / N)."""
    joint_speed_radps: FloatArray
    joint_accel_radps2: FloatArray
    arm_root_angle_rad: FloatArray
    """Arm root angle φ + spring twist."""
    motor_torque_nm: FloatArray
    """At the motor shaft (the speed loop's output after the clamp)."""
    gearbox_torque_nm: FloatArray
    """Transmitted by the harmonic drive to the arm, K_m·(φ − θ_root)."""
    sensor_specific_force_mps2: FloatArray
    """(n, 3) as the accelerometer sees it: x along the bending direction (positive
    with joint rotation), y toward the joint axis, z up (reads +1 g at rest)."""
    sensor_elastic_accel_mps2: FloatArray
    """Bending-direction acceleration minus the rigid-body part x_s·φ̈."""
    sensor_deflection_m: FloatArray
    """Elastic bending deflection at the sensor, relative to the rigid arm on φ."""
    torque_saturated: BoolArray
    """A speed-loop update in this tick hit the motor's torque limit."""

    @property
    def sensor_bending_accel_mps2(self) -> FloatArray:
        return self.sensor_specific_force_mps2[:, 0]

    def __len__(self) -> int:
        return int(self.joint_angle_rad.size)


@dataclass(frozen=True)
class PlantModel:
    """Everything the plant needs, immutable: rig, arm modes and how they were made."""

    rig: Rig
    modes: ArmModes
    calibrated_to_f1_hz: float | None = None
    n_elements: int = DEFAULT_N_ELEMENTS

    @classmethod
    def build(cls, geometry: ArmGeometry, *, rig: Rig | None = None,
              calibrate_f1_hz: float | None = None, n_modes: int = DEFAULT_N_MODES,
              n_elements: int = DEFAULT_N_ELEMENTS,
              stiffness_scale: float | None = None) -> PlantModel:
        """Plant of one arm; with calibrate_f1_hz the bending stiffness is scaled so
        in-plane mode 1 (on the joint spring, output held) sits at that frequency; with
        stiffness_scale it is scaled by that factor (the two exclude each other)."""
        rig = rig if rig is not None else Rig()
        k_m = rig.gearbox.stiffness_nm_per_rad
        scale = 1.0
        if stiffness_scale is not None:
            if calibrate_f1_hz is not None:
                raise PlantInputError("give calibrate_f1_hz or stiffness_scale, not both")
            scale = stiffness_scale
        elif calibrate_f1_hz is not None:
            scale = calibrate_stiffness_scale(geometry, target_f1_hz=calibrate_f1_hz,
                                              joint_stiffness_nm_per_rad=k_m,
                                              n_elements=n_elements)
        modes = in_plane_modes(geometry, joint_stiffness_nm_per_rad=k_m, n_modes=n_modes,
                               n_elements=n_elements, stiffness_scale=scale)
        return cls(rig=rig, modes=modes, calibrated_to_f1_hz=calibrate_f1_hz,
                   n_elements=n_elements)

    @property
    def drive_inertia_output_kgm2(self) -> float:
        """Motor rotor inertia referred to the gearbox output, J_rotor·N²."""
        return drive_inertia_output_kgm2(self.rig)

    @property
    def speed_loop_gains(self) -> tuple[float, float]:
        """(K_p in N·m/(rad/s), K_i in N·m/rad) of the speed loop at the motor shaft."""
        return speed_loop_gains(self.rig, self.modes)


_MATRICES: dict[int, tuple[weakref.ref[PlantModel], PlantMatrices]] = {}


def matrices_of(model: PlantModel) -> PlantMatrices:
    """build_matrices(model.rig, model.modes), once per model object (a sweep runs every
    trial of an arm on one model; the matrix exponentials cost more than a short trial).
    Keyed by identity, as the model is immutable but holds arrays, and dropped when the
    model is collected."""
    key = id(model)
    hit = _MATRICES.get(key)
    if hit is not None and hit[0]() is model:
        return hit[1]
    matrices = build_matrices(model.rig, model.modes)

    def forget(_ref: weakref.ref[PlantModel]) -> None:
        _MATRICES.pop(key, None)

    _MATRICES[key] = (weakref.ref(model, forget), matrices)
    return matrices


def coupled_mode_1(model: PlantModel) -> tuple[float, float]:
    """(f_n in Hz, ζ) of the plant's coupled mode-1 pole: the eigenvalue λ of the one-tick map
    (drive and speed loop included) nearest the arm's clamped mode 1, s = ln λ · f_c, f_n =
    |s| / 2π, ζ = −Re s / |s|. The residual vibration rings at this pole (SPEC §8), which the
    servo-controlled joint moves ≈ 0.1 % from the clamped mode."""
    m = matrices_of(model)
    poles = np.log(np.linalg.eigvals(m.tick[: m.dim_z, : m.dim_z]).astype(complex))
    poles = poles * model.rig.control_rate_hz
    s = poles[np.argmin(np.abs(poles.imag - model.modes.omega_rad_s[0]))]
    return float(abs(s) / (2.0 * np.pi)), float(-s.real / abs(s))


@dataclass
class DrivePlant:
    """Streaming plant: `step(command_v)` advances one control tick per input value."""

    model: PlantModel
    matrices: PlantMatrices = field(init=False, repr=False)
    """The model's precomputed maps (matrices_of; plant_lockstep steps trials with them)."""
    _z: FloatArray = field(init=False, repr=False)
    _tick: int = field(init=False, default=0)
    _linear_run: int = field(init=False, repr=False, default=FIRST_LINEAR_RUN)
    """Ticks the next linear run takes before its torques are checked: it doubles up to
    MAX_LINEAR_RUN while no tick saturates and carries over from one step to the next, so
    a graph's run of ≈ 190 ticks is one run, not the eight of a doubling from 1 each call
    (any run length gives the same bits: each tick is the same product)."""
    _rows: FloatArray = field(init=False, repr=False, compare=False)
    """The steps' work buffer (see step), kept from one step to the next with a view of each
    row's product input and output made once: making two row views costs ≈ 0.2 µs, a
    quarter of a tick's product."""
    _ticks: list[tuple[FloatArray, FloatArray, int]] = field(init=False, repr=False,
                                                             compare=False)
    """For each tick k: the product input [z_k, V_k] (_rows[k, : dim_z + 1]), what its
    product writes (_rows[k + 1, : dim_z + substeps]) and where _rows[k + 1, dim_z] sits in
    the flat buffer (its T0_k, then V_{k+1})."""
    _eta_weights: FloatArray = field(init=False, repr=False, compare=False)
    """(root_shape, sensor_shape) of the modes as the rows of one matrix (see outputs)."""
    _flat: memoryview = field(init=False, repr=False, compare=False)
    """The work buffer's float64 as one flat memoryview (a slot read or written without
    making an array)."""

    def __post_init__(self) -> None:
        self.matrices = matrices_of(self.model)
        modes = self.model.modes
        self._eta_weights = np.stack((modes.root_shape, modes.sensor_shape))
        self._grow_rows(0)
        self.reset()

    def __getstate__(self) -> dict[str, Any]:
        # The row views alias the work buffer, which a copy or a pickle would not keep
        # (each view would become an array of its own): a copy builds its own buffer.
        state = dict(self.__dict__)
        for name in ("_rows", "_ticks", "_flat"):
            del state[name]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._grow_rows(0)

    def _grow_rows(self, n_ticks: int) -> None:
        """A work buffer for n_ticks ticks (and at least twice the previous one's)."""
        m = self.matrices
        width = m.dim_z + m.substeps
        self._rows = np.zeros((n_ticks + 1, width))
        slots = range(width + m.dim_z, (n_ticks + 1) * width, width)
        self._ticks = list(zip(self._rows[:-1, : m.dim_z + 1], self._rows[1:, :width], slots,
                               strict=True))
        self._flat = memoryview(self._rows.reshape(-1).data)

    def reset(self) -> None:
        """At rest at θ = 0 with the speed loop's integrator cleared."""
        self._z = np.zeros(self.matrices.dim_z)
        self._tick = 0
        self._linear_run = FIRST_LINEAR_RUN

    @property
    def tick(self) -> int:
        """Index of the next control tick to be consumed."""
        return self._tick

    def step(self, command_v: FloatArray) -> PlantOutputs:
        """Consume one speed-command value (V) per control tick; outputs at those ticks.

        Every tick is first taken as the exact linear map ``tick @ [z, V]`` (the very same
        matrix-vector product, so the same bits, whatever the blocking); the torques of a
        run of ticks are then checked at once, and from the first tick that would exceed
        the motor's limit on the clamped path resumes (see _run_linear).
        """
        v = np.asarray(command_v, dtype=float).ravel()
        if np.count_nonzero(np.isfinite(v)) != v.size:  # one C call, where .all() has a wrapper
            bad = int(np.flatnonzero(~np.isfinite(v))[0])
            raise PlantInputError(f"command_v[{bad}] = {v[bad]} is not a finite voltage")
        m = self.matrices
        dim_z = m.dim_z
        n_ticks = v.size
        # Row k: [z_k, V_k, T1_{k-1}, T2_{k-1}, ...]; tick k reads row k[: dim_z + 1] and
        # writes [z_{k+1}, T0_k, T1_k, ...] over row k + 1, whose V slot (holding T0_k
        # after the product) is then given back V_{k+1}.
        if self._rows.shape[0] <= n_ticks:
            self._grow_rows(max(n_ticks, 2 * (self._rows.shape[0] - 1)))
        rows = self._rows[: n_ticks + 1]
        rows.fill(0.0)  # as a new buffer would be: the step's only input is z and v
        rows[0, :dim_z] = self._z
        rows[:n_ticks, dim_z] = v
        torque0 = np.empty(n_ticks)
        saturated = np.zeros(n_ticks, dtype=bool)
        k = 0
        chunk = self._linear_run
        while k < n_ticks:
            end = min(n_ticks, k + chunk)
            first_bad = self._run_linear(rows, torque0, k, end)
            if first_bad is None:
                k = end
                chunk = min(2 * chunk, MAX_LINEAR_RUN)
                continue
            z_next, torque0[first_bad] = self.clamped_tick(rows[first_bad, :dim_z].copy(),
                                                            float(v[first_bad]))
            saturated[first_bad] = True
            rows[first_bad + 1, :dim_z] = z_next
            rows[first_bad + 1, dim_z] = v[first_bad + 1] if first_bad + 1 < n_ticks else 0.0
            k = first_bad + 1
            chunk = FIRST_LINEAR_RUN
        self._linear_run = chunk
        self._z = rows[n_ticks, :dim_z].copy()
        self._tick += n_ticks
        return self.outputs(rows[:n_ticks, :dim_z], torque0, saturated)

    def _run_linear(self, rows: FloatArray, torque0: FloatArray, start: int,
                    end: int) -> int | None:
        """Ticks start … end − 1 as the unclamped linear map on ``rows`` (the work buffer's
        first rows); the first whose torques exceed the limit (its successors' rows are then
        garbage), or None."""
        m = self.matrices
        dim_z = m.dim_z
        product = m.tick.dot
        flat = self._flat
        v_next = rows[start + 1: end + 1, dim_z].tolist()
        t0: list[float] = []
        keep = t0.append
        for (x, out, slot), v in zip(self._ticks[start:end], v_next, strict=True):
            product(x, out)
            keep(flat[slot])
            flat[slot] = v
        run = torque0[start:end]
        run[:] = t0
        torques = rows[start + 1: end + 1, dim_z: dim_z + m.substeps].copy()
        torques[:, 0] = run
        magnitude = np.abs(torques)
        # one maximum over the run first: ≤ the limit exactly when every tick's is (a NaN
        # fails both); the ticks' own only to find the first that exceeds it
        if np.maximum.reduce(magnitude, axis=None) <= m.t_max_nm:
            return None
        within = np.maximum.reduce(magnitude, axis=1) <= m.t_max_nm
        return start + int(within.argmin())

    def clamped_tick(self, z: FloatArray, v: float) -> tuple[FloatArray, float]:
        """One control period update by update, torque clamped, integrator held while
        the clamp is active in the direction of the error (anti-windup)."""
        m = self.matrices
        dim_x = m.dim_z - 1
        n_speed = (dim_x // 2)
        x = z[:dim_x].copy()
        integ = float(z[dim_x])
        first_torque = 0.0
        for j in range(m.substeps):
            error = m.v_to_rad_s * v - m.ratio * float(x[n_speed])
            raw = m.kp * error + integ
            torque = min(max(raw, -m.t_max_nm), m.t_max_nm)
            if torque == raw or (raw > 0.0) != (error > 0.0):
                integ += m.ki * m.h_s * error
            if j == 0:
                first_torque = torque
            x = m.ad @ x + m.bd * torque
        return np.concatenate([x, [integ]]), first_torque

    def outputs(self, states: FloatArray, torque0: FloatArray,
                saturated: BoolArray) -> PlantOutputs:
        """The outputs of a run from its augmented states z, first-substep torques and
        saturation flags (one row per tick)."""
        m = self.matrices
        modes = self.model.modes
        n = modes.n_modes
        # One row per state variable (a copy: states is the work buffer), so that every sum
        # over the state is a few calls over whole rows (_weighted_sum).
        x = states[:, : m.dim_z - 1].T.copy()
        # Accelerations (the lower half of ẋ = A x + b T), as right-hand limits: the product
        # with A, then np.outer(torque0, b) (its own definition: torque0[i]·b[j]) added.
        accel = _weighted_sum(x, m.a[n + 1:])
        accel += torque0[None, :] * m.b[n + 1:, None]
        phi = x[0]
        eta = x[1: n + 1]
        phi_dot = x[n + 1]
        phi_dd = accel[0]
        xs = modes.sensor_position_m
        elastic = _weighted_sum(accel[1:], modes.sensor_shape)
        # the root twist and the sensor deflection in one sum over the modes (each row's
        # sum the same operations as its own: the matrix form is the rows' vector forms)
        twist, deflection = _weighted_sum(eta, self._eta_weights)
        specific = np.empty((states.shape[0], 3))
        specific[:, 0] = xs * phi_dd + elastic
        specific[:, 1] = xs * phi_dot**2
        specific[:, 2] = STANDARD_GRAVITY_MPS2
        return PlantOutputs(  # rows of x and accel of their own: no field aliases another
            joint_angle_rad=phi,
            joint_speed_radps=phi_dot,
            joint_accel_radps2=phi_dd,
            arm_root_angle_rad=phi + twist,
            motor_torque_nm=torque0,
            gearbox_torque_nm=-modes.joint_stiffness_nm_per_rad * twist,
            sensor_specific_force_mps2=specific,
            sensor_elastic_accel_mps2=elastic,
            sensor_deflection_m=deflection,
            torque_saturated=saturated,
        )


def _weighted_sum(rows: FloatArray, w: FloatArray) -> FloatArray:
    """Σ_i rows[i] · w[i] (w a vector: one row out) or Σ_i rows[i] · w[:, i] (w a matrix:
    one row per row of w), for ``rows`` one row per term (L × n): ``np.add.reduce(x * w,
    axis=-1)`` or ``np.add.reduce(x[:, None, :] * w[None], axis=-1)`` of x = rowsᵀ, bit for
    bit (the test compares them).

    That reduction is what keeps the outputs the same bits whatever the number of ticks
    (BLAS picks its kernel by matrix shape, so a plain matrix product over a block of ticks
    can differ in the last bit from the same ticks stepped in other blocks; an elementwise
    product summed along its last axis cannot), but along a short last axis it costs numpy a
    loop per output element; here each product and each addition of numpy's order
    (_pairwise_sum) is one call over whole rows."""
    length = rows.shape[0]
    if length == 0 or length > _PAIRWISE_BLOCK:  # not the rig's (2 modes … 2·(modes + 1))
        x = np.ascontiguousarray(rows.T)  # the product's layout is the sum's order
        if w.ndim == 1:
            out: FloatArray = np.add.reduce(x * w, axis=-1)
            return out
        out = np.add.reduce(x[:, None, :] * w[None, :, :], axis=-1).T
        return out
    if w.ndim == 1:
        return _pairwise_sum([rows[i] * w[i] for i in range(length)])
    # every term rows[i] · w[:, i] at once, a (w rows × n) block per term, with the state's
    # value first as in the product above; flat, so that the additions' loops are 1-D
    n_out, n_ticks = w.shape[0], rows.shape[1]
    product = rows[:, None, :] * w.T[:, :, None]
    out = _pairwise_sum(list(product.reshape(length, n_out * n_ticks)))
    return out.reshape(n_out, n_ticks)


_PAIRWISE_BLOCK = 128
"""numpy's PW_BLOCKSIZE: up to this many terms its pairwise sum uses 8 accumulators."""


def _pairwise_sum(terms: list[FloatArray]) -> FloatArray:
    """np.add.reduce's sum of 1 … _PAIRWISE_BLOCK terms, elementwise, in numpy's order (a
    new array): the reduction starts from 0.0 and adds ``pairwise_sum`` of the terms —
    fewer than 8 one after the other from 0.0, otherwise 8 accumulators (term j, then every
    8th after it), joined ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)), then the rest
    one by one. Every sum of operands is the same IEEE addition in the same order, signed
    zeros included (0.0 + x is x except for x = −0.0, whose sum with 0.0 is 0.0 either
    way); a NaN stays a NaN, but which of two NaNs an addition keeps depends on the lane
    numpy's SIMD loop gives it, here as in any elementwise addition."""
    n = len(terms)
    if n < 8:
        acc = terms[0] + 0.0
        for term in terms[1:]:
            acc += term
        return acc
    whole = n - n % 8
    r = list(terms[:8])
    for i in range(8, whole, 8):
        r = [r[j] + terms[i + j] for j in range(8)]
    out = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for term in terms[whole:]:
        out += term
    out += 0.0  # the reduction's start; only turns an all −0.0 sum into 0.0
    return out


def simulate(model: PlantModel, command_v: FloatArray) -> PlantOutputs:
    """Batch run of a whole trial from rest (the same object the graph steps)."""
    return DrivePlant(model).step(command_v)
