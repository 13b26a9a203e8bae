"""Slot dynamics in MuJoCo: rigid-body quadrotors, cascaded PID and the rotor power model.

One :meth:`MujocoBackend.fly_slot` is one slot of tau seconds of B worlds x M drones. At the
slot start every active drone's reference governor gets its new waypoint at the scenario
altitude (cruise speed V, acceleration limit a_max); the reference continues from its current
position and velocity (see :mod:`maup_mj.controllers.governor` for the ``stop`` and
``through`` waypoint modes). One vectorised cascaded PID call serves every drone of
every world at ``control_hz`` with a zero-order hold over k physics steps
(``mj_step(nstep=k)``); MuJoCo integrates the rigid bodies at the model's 500 Hz with the
motors' first-order lag. Fuselage drag F = -0.5 rho S_FP |v - w| (v - w) acts at each centre
of mass (held over the control period, like the motor commands). It is written as the
generalised force of the free joint's translational dofs (``qfrc_applied``): with the centre of
mass at the body origin (checked) that is exactly an ``xfrc_applied`` force at the centre of
mass, without MuJoCo's per-body Jacobian for ``xfrc_applied`` (about 10 % of an 8-drone step).

Energy: after every control period the rotor thrusts (actuator force after the lag) and the
rotor-hub velocities (velocimeters, wind removed) are fed to the rotor power model
(:class:`~maup_mj.rotor_power.RotorPowerModel`), and the shaft power times the control period
is added to the slot energy. MuJoCo evaluates sensors at the start of each physics step, so
the sample read after ``mj_step(nstep=2)`` belongs to the middle of the 2-step control period
(midpoint rule). Sampling after every physics step instead (``power_every_physics_step=True``)
changes slot energies by less than 0.01 % (measured in tests/test_mujoco_backend.py) for twice
the power evaluations, so the default samples once per control period. Energy spent before the
reference reaches the waypoint is flight energy, the rest hover energy (split inside the
control period that contains the arrival).

Hot path: the whole slot loop runs in compiled code,
:func:`maup_mj.compiled.fused_slot_kernel`: state read and checks, drag bookkeeping, the
reference governor (:mod:`maup_mj.controllers.governor`), cascaded PID and mixer, motor and
drag writes, MuJoCo's C ``mj_step`` (called through its address from numba) and the rotor
power, so Python runs once per physics chunk and slot, or once per chunk and observer segment
when an observer is given (every chunk reaches the observer time before the observer is
called). It is the only slot loop; the cascade it runs is :mod:`maup_mj.controllers.cascade`
(tested against a NumPy oracle in tests/test_compiled.py). MuJoCo warnings are
checked at every slot's start and end. The kernels release the GIL, so ``threads > 1`` steps
the chunks in parallel. Layout: the drones are simulated in "physics chunks", each one
:class:`mujoco.MjModel` of up to ``drones_per_model`` drones with its own
:class:`mujoco.MjData`. MuJoCo's site transmission costs O(n_actuators x n_dofs) per step, so
one model of 64 drones steps at about 350k drone-steps/s on this machine while models of 8
drones reach about 840k (``maup-mj bench physics`` prints both layouts).
``drones_per_model=None`` puts every world into one model.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
from pathlib import Path

import mujoco
import numpy as np

from maup_mj.backend import SlotResult
from maup_mj.bemt import TableGrid
from maup_mj.compiled import (
    BemtRotors,
    ControlRows,
    DroneIndex,
    MjArrays,
    MomentumPower,
    PeriodState,
    SlotTotals,
)
from maup_mj.controllers.cascade_data import rows_of
from maup_mj.controllers.gains import ControllerGains, RateGains
from maup_mj.controllers.governor import WAYPOINT_MODES, ReferenceGovernor, governor_rows
from maup_mj.controllers.pid import CascadedPIDController
from maup_mj.limits import check_backend_limits
from maup_mj.motor import MotorConstants
from maup_mj.params import (
    CONTROL_HZ,
    DEFAULT_ROTOR_MODEL,
    MAX_ACCEL_MPS2,
    ROTOR_MODELS,
    MAUPConfig,
)
from maup_mj.propulsion import Propulsion
from maup_mj.rotor_power import ROTOR_SPEED_MODES, RotorPowerModel
from maup_mj.swarm_model import SwarmModel, build_swarm, drone_prefix, flight_disable_flags

WAYPOINT_TOLERANCE_M = 0.5
"""A waypoint counts as reached when the drone ends the slot within this distance [m]."""

BEMT_GAINS = ControllerGains(rate=RateGains(kp_yaw_per_s=2.0))
"""Default gains with the bemt rotor: the yaw-rate gain 2 /s instead of 8 /s. The motors'
reaction torque J dOmega/dt, which the momentum models do not have, acts at once when the ESC
changes a rotor's speed; with a high gain the yaw loop then chatters at the control rate's
Nyquist frequency in fast flight (the rotor commands alternate every control period and the
electrical power doubles). Measured at 30 m/s level flight: 8 and 4 /s chatter, 3 /s does
not; 2 /s keeps a factor of about 2 from the edge."""

DEFAULT_DRONES_PER_MODEL = 8
"""Drones per physics chunk (the fastest size measured, see the module docstring)."""

EXTRA_KEYS: tuple[str, ...] = (
    "energy_induced_j",
    "energy_profile_j",
    "energy_axial_j",
    "energy_unclamped_j",
    "energy_shaft_j",
    "energy_electrical_j",
    "energy_drag_j",
    "mean_power_w",
    "peak_power_w",
    "peak_tilt_deg",
    "saturation_time_s",
    "tracking_error_m",
    "max_tracking_error_m",
    "waypoint_reached",
    "residual_distance_m",
    "arrival_time_s",
    "reference_speed_jump_mps",
    "vortex_ring_time_s",
)
"""Keys of :attr:`SlotResult.extras` of this backend, each (B, M)."""

INDUCED_NEWTON_STEPS = 1
"""Newton steps per power sample, warm-started from the previous sample's induced velocity.
The hub inflow changes little in one control period, so one quadratically converging step
tracks the root: over a 40 m hop the slot energy differs from 8 steps by 3e-6 relative, and
tests/test_mujoco_backend.py checks the result against a cold 50-step solve."""


class SimulationDivergedError(RuntimeError):
    """The physics produced a non-finite state, a MuJoCo warning or a drone tilted past 90 deg."""


def _integer_ratio(numerator: float, denominator: float) -> int | None:
    """``numerator / denominator`` if it is a positive integer (to 1e-9 relative), else None."""
    ratio = numerator / denominator
    count = round(ratio)
    if count < 1 or abs(ratio - count) > 1e-9 * max(ratio, 1.0):
        return None
    return int(count)


def _affine_view(array: np.ndarray, index: np.ndarray) -> np.ndarray | None:
    """A strided view ``v`` of the 1-D ``array`` with ``v[i, ...] == array[index[i, ...]]``.

    Returns None unless ``index`` is an affine function of its multi-index with non-negative
    steps (true for every block of a swarm's MjData: the drones are stored one after another).
    """
    index = np.asarray(index, dtype=np.int64)
    if array.ndim != 1 or not array.flags.c_contiguous or index.size == 0:
        return None
    origin = int(index.flat[0])
    steps = []
    for axis, size in enumerate(index.shape):
        if size == 1:
            steps.append(0)
            continue
        unit = [0] * index.ndim
        unit[axis] = 1
        steps.append(int(index[tuple(unit)]) - origin)
    grid = np.indices(index.shape).reshape(index.ndim, -1)
    predicted = origin + np.asarray(steps, dtype=np.int64) @ grid
    if min(steps) < 0 or not np.array_equal(predicted, index.ravel()):
        return None
    return np.lib.stride_tricks.as_strided(
        array[origin:],
        shape=index.shape,
        strides=tuple(step * array.itemsize for step in steps),
        writeable=True,
    )


class _Field:
    """Rows of one MjData array for the drones of a chunk: a live view when possible."""

    def __init__(self, array: np.ndarray, index: np.ndarray) -> None:
        self.array = array
        self.index = np.asarray(index, dtype=np.int64)
        self.view = _affine_view(array, self.index)

    def read(self) -> np.ndarray:
        """The values (a live view of MjData, or a copy when no view exists)."""
        return self.view if self.view is not None else self.array[self.index]

    def write(self, values: np.ndarray | float) -> None:
        if self.view is not None:
            self.view[...] = values
        else:
            self.array[self.index] = values


@dataclass
class _Chunk:
    """One physics chunk: a model of some worlds, its data and its read/write plans."""

    swarm: SwarmModel
    data: mujoco.MjData
    drones: slice  # rows of the global (N, ...) arrays
    qpos: _Field  # (n, 7)
    qvel: _Field  # (n, 6)
    ctrl: _Field  # (n, 4)
    act: _Field  # (n, 4)
    drag: _Field  # (n, 3): qfrc_applied of the free joints' translational dofs
    hub_velocity: _Field  # (n, 4, 3) velocimeters
    thrust: _Field  # (n, 4) actuatorfrc sensors
    warnings: object
    warning_count: int = 0

    @property
    def model(self) -> mujoco.MjModel:
        return self.swarm.model


@dataclass(frozen=True)
class _FusedChunk:
    """Arguments of :func:`maup_mj.compiled.fused_slot_kernel` for one physics chunk.

    The tuples hold views (MjData buffers, rows of the controller, reference and rotor power
    arrays) that stay valid for the backend's lifetime, so they are built once.
    """

    drones: slice
    model_address: int
    data_address: int
    index: DroneIndex
    mj_arrays: MjArrays
    controller: ControlRows
    power: MomentumPower
    rotor: BemtRotors
    held: PeriodState
    arrival_s: np.ndarray
    totals: SlotTotals
    status: np.ndarray


@dataclass(frozen=True)
class SlotEnergy:
    """Energy each drone has spent since the start of the current slot, one array per term [J].

    Read between slots, it is the last slot's; read from an observer during
    :meth:`MujocoBackend.fly_slot`, the part of the slot flown so far (the accumulators are
    zeroed at every slot start).

    Attributes:
        energy_j: What the slot is charged: electrical (battery) energy with the bemt rotor,
            shaft energy with the momentum models (which have no motor).
        shaft_j: Shaft energy (equal to ``energy_j`` for the momentum models).
        induced_j: Induced energy of the momentum models (0 with bemt, which does not split
            its power).
        profile_j: Blade profile energy of the momentum models (0 with bemt).
        axial_j: Axial energy, thrust x hub velocity along the rotor axis.
    """

    energy_j: np.ndarray
    shaft_j: np.ndarray
    induced_j: np.ndarray
    profile_j: np.ndarray
    axial_j: np.ndarray


class MujocoBackend:
    """MuJoCo physics backend of the MAUP task (implements :class:`maup_mj.backend.SlotBackend`).

    Args:
        config: Problem instance (scenario: M, H, tau, V; power: the power set).
        n_worlds: Number of independent worlds B.
        control_hz: Controller rate [Hz]; its period must be an integer multiple of the
            model timestep and the slot an integer multiple of the period.
        max_accel_mps2: Acceleration limit a_max of the reference trajectory [m/s^2].
        rotor_speed_mode: Legacy name of the momentum rotor models: "constant" or
            "fixed-pitch" (give this or ``rotor_model``, not both).
        rotor_model: One of :data:`maup_mj.params.ROTOR_MODELS` (default
            :data:`maup_mj.params.DEFAULT_ROTOR_MODEL`).
        gains: Controller gains (default :class:`ControllerGains`).
        arena: Scenery to attach the drones into (see :func:`maup_mj.swarm_model.build_swarm`);
            only allowed when every drone fits in one physics chunk.
        wind_mps: Uniform wind velocity in the world frame [m/s].
        camera_fovy_deg: Field of view of the downward cameras [deg] (None: MJCF value).
        drones_per_model: Largest number of drones per physics chunk (whole worlds per
            chunk; a world larger than this gets a chunk of its own); None: one model.
        power_every_physics_step: Evaluate the rotor power after every physics step instead
            of once per control period (slower; for accuracy checks).
        threads: Worker threads that step the physics chunks of the compiled slot loop in
            parallel (the kernels release the GIL); 1 steps them one after another; None
            (default): :func:`available_cores`. Results do not depend on it (tested bit for
            bit).
        skip_unused_physics: Set the MuJoCo disable bits of
            :func:`maup_mj.swarm_model.flight_disable_flags` (contacts and constraint solver
            when no contact is possible; sensors and actuation with the bemt rotor): the
            trajectory is bit-identical either way, only faster (False: MuJoCo's full
            pipeline, for comparison).
        waypoint_mode: ``"stop"`` (fly, then hover on the waypoint) or ``"through"`` (arrive
            at the waypoint at the slot end and carry on); see
            :mod:`maup_mj.controllers.governor`.

    Attributes:
        swarm: Swarm model of the first physics chunk (all worlds when there is one chunk;
            element names always carry the batch-wide world index).
        model: Its compiled model.
        data: Its data (holds world 0, the one to render).

    Raises:
        ValueError: On a bad argument, or clocks that are not integer multiples of each other.
    """

    name = "mujoco"
    observes_velocity = True

    def __init__(
        self,
        config: MAUPConfig,
        n_worlds: int = 1,
        *,
        control_hz: float = CONTROL_HZ,
        max_accel_mps2: float = MAX_ACCEL_MPS2,
        rotor_speed_mode: str | None = None,
        rotor_model: str | None = None,
        gains: ControllerGains | None = None,
        arena: object | None = None,
        wind_mps: Sequence[float] = (0.0, 0.0, 0.0),
        camera_fovy_deg: float | None = None,
        drones_per_model: int | None = DEFAULT_DRONES_PER_MODEL,
        power_every_physics_step: bool = False,
        threads: int | None = None,
        waypoint_mode: str = "stop",
        skip_unused_physics: bool = True,
    ) -> None:
        if not isinstance(config, MAUPConfig):
            raise ValueError(f"config must be a MAUPConfig, got {type(config).__name__}")
        if isinstance(n_worlds, bool) or not isinstance(n_worlds, int | np.integer) or n_worlds < 1:
            raise ValueError(f"n_worlds must be an int >= 1, got {n_worlds!r}")
        _check_positive("control_hz", control_hz, "Hz")
        _check_positive("max_accel_mps2", max_accel_mps2, "m/s^2")
        rotor_model, rotor_speed_mode = _resolve_rotor_model(rotor_model, rotor_speed_mode)
        if gains is None:
            gains = BEMT_GAINS if rotor_model == "bemt" else ControllerGains()
        elif not isinstance(gains, ControllerGains):
            raise ValueError(f"gains must be a ControllerGains, got {type(gains).__name__}")
        # Speed and wind the vehicle can fly, also when the backend is built directly.
        check_backend_limits(config, "mujoco", {"gains": gains, "wind_mps": wind_mps})
        wind = np.asarray(wind_mps, dtype=np.float64)
        if wind.shape != (3,) or not np.all(np.isfinite(wind)):
            raise ValueError(
                f"wind_mps must be 3 finite numbers (x, y, z) in m/s, got {wind_mps!r}"
            )
        if drones_per_model is not None and (
            isinstance(drones_per_model, bool)
            or not isinstance(drones_per_model, int | np.integer)
            or drones_per_model < 1
        ):
            raise ValueError(
                f"drones_per_model must be an int >= 1 or None, got {drones_per_model!r}"
            )

        if threads is None:
            threads = available_cores()
        if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or threads < 1:
            raise ValueError(f"threads must be an int >= 1 or None, got {threads!r}")
        if waypoint_mode not in WAYPOINT_MODES:
            raise ValueError(f"waypoint_mode {waypoint_mode!r} is not one of {WAYPOINT_MODES}")

        self.config = config
        self.n_worlds = int(n_worlds)
        self.n_uavs = config.scenario.n_uavs
        n = self.n_worlds * self.n_uavs
        self._n = n
        worlds_per_chunk = (
            self.n_worlds
            if drones_per_model is None
            else max(1, min(self.n_worlds, int(drones_per_model) // self.n_uavs))
        )
        if arena is not None and worlds_per_chunk < self.n_worlds:
            raise ValueError(
                f"an arena needs every drone in one physics model, but {self.n_worlds} worlds x "
                f"{self.n_uavs} drones exceed drones_per_model = {drones_per_model}; pass "
                "drones_per_model=None"
            )
        self._chunks = self._build_chunks(worlds_per_chunk, arena, camera_fovy_deg)
        self._stepping = [(chunk.model, chunk.data) for chunk in self._chunks]
        self.swarm: SwarmModel = self._chunks[0].swarm
        self.model: mujoco.MjModel = self.swarm.model
        self.data: mujoco.MjData = self._chunks[0].data

        timestep = float(self.model.opt.timestep)
        control_period = 1.0 / float(control_hz)
        steps = _integer_ratio(control_period, timestep)
        if steps is None:
            raise ValueError(
                f"the control period 1 / control_hz = {control_period:g} s must be an integer "
                f"multiple of the physics timestep {timestep:g} s"
            )
        periods = _integer_ratio(config.scenario.slot_s, steps * timestep)
        if periods is None:
            raise ValueError(
                f"the slot duration {config.scenario.slot_s:g} s must be an integer multiple of "
                f"the control period {steps * timestep:g} s"
            )
        self.timestep_s = timestep
        self.physics_steps_per_control = steps
        self.control_period_s = steps * timestep
        self.control_steps_per_slot = periods
        self.control_hz = 1.0 / self.control_period_s
        self.max_accel_mps2 = float(max_accel_mps2)
        self.wind_mps = wind
        self.power_every_physics_step = bool(power_every_physics_step)
        self.rotor_speed_mode = rotor_speed_mode
        self.rotor_model = rotor_model

        vehicle = self.swarm.vehicle
        self.vehicle = vehicle
        power = config.power
        self.drag_coefficient_kgpm = 0.5 * power.air_density_kgpm3 * power.flat_plate_area_m2
        self.power_model = RotorPowerModel.from_params(
            power,
            hover_thrust_n=vehicle.hover_thrust_n,
            n_rotors=vehicle.n_rotors,
            rotor_speed_mode=rotor_speed_mode,
            newton_steps=INDUCED_NEWTON_STEPS,
        )
        props = vehicle.to_controller(self.drag_coefficient_kgpm)
        self.threads = int(threads)
        self._thread_pool: ThreadPoolExecutor | None = None
        from maup_mj.rotor_power import RotorPowerBuffers

        self.controller = CascadedPIDController(props, gains, n, self.control_period_s)
        self.reference = ReferenceGovernor(n, waypoint_mode)
        self.waypoint_mode = waypoint_mode
        self._compiled_power = RotorPowerBuffers(self.power_model, n)
        self.bemt = rotor_model == "bemt"
        # Skip the MuJoCo stages that cannot change a flight (see flight_disable_flags).
        self.flight_disable_flags = 0
        if skip_unused_physics:
            model = self._chunks[0].swarm.model
            self.flight_disable_flags = flight_disable_flags(model, rotor_forces_applied=self.bemt)
            for chunk in self._chunks:
                chunk.swarm.model.opt.disableflags |= self.flight_disable_flags
        self.propulsion: Propulsion | None = None
        if self.bemt:
            self.propulsion = Propulsion.default(power.air_density_kgpm3, vehicle.hover_thrust_n)
        self.rotor_speed_radps = np.zeros((n, vehicle.n_rotors))
        self._rotor_speed_cmd = np.zeros((n, vehicle.n_rotors))
        self._electrical_j = np.zeros(n)
        self._electrical_w = np.zeros(n)
        self._shaft_j = np.zeros(n)
        self._yaw_ref = np.zeros(n)
        self._thrust_command = np.zeros((n, vehicle.n_rotors))
        self._induced_guess = np.zeros((n, vehicle.n_rotors))
        self._qpos_buffer = np.zeros((n, 7))
        self._qvel_buffer = np.zeros((n, 6))
        self._hub_buffer = np.zeros((n, vehicle.n_rotors, 3))
        self._thrust_buffer = np.zeros((n, vehicle.n_rotors))
        self._physics_steps = 0
        self._is_reset = False
        self._build_fused_chunks()

    def _build_chunks(
        self, worlds_per_chunk: int, arena: object | None, camera_fovy_deg: float | None
    ) -> list[_Chunk]:
        power = self.config.power
        chunks = []
        first_world = 0
        while first_world < self.n_worlds:
            worlds = min(worlds_per_chunk, self.n_worlds - first_world)
            # Each chunk's element names carry the batch-wide world index.
            swarm = build_swarm(
                worlds,
                self.n_uavs,
                power,
                arena=arena,
                camera_fovy_deg=camera_fovy_deg,
                first_world=first_world,
                total_worlds=self.n_worlds,
            )
            # A diverging state must surface as an error, not as a silent MuJoCo reset.
            swarm.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
            if np.any(swarm.model.body_ipos[swarm.body_ids.ravel()] != 0.0):
                raise ValueError("the vehicle's centre of mass must be at its body origin")
            data = mujoco.MjData(swarm.model)
            count = worlds * self.n_uavs
            offset = first_world * self.n_uavs
            rotors = swarm.actuator_ids.shape[-1]
            chunks.append(
                _Chunk(
                    swarm=swarm,
                    data=data,
                    drones=slice(offset, offset + count),
                    qpos=_Field(data.qpos, swarm.qpos_index.reshape(count, 7)),
                    qvel=_Field(data.qvel, swarm.qvel_index.reshape(count, 6)),
                    ctrl=_Field(data.ctrl, swarm.actuator_ids.reshape(count, rotors)),
                    act=_Field(data.act, swarm.act_index.reshape(count, rotors)),
                    drag=_Field(data.qfrc_applied, swarm.qvel_index.reshape(count, 6)[:, :3]),
                    hub_velocity=_Field(
                        data.sensordata, swarm.velocimeter_index.reshape(count, rotors, 3)
                    ),
                    thrust=_Field(
                        data.sensordata, swarm.thrust_sensor_index.reshape(count, rotors)
                    ),
                    warnings=data.warning,
                )
            )
            first_world += worlds
        return chunks

    def _build_fused_chunks(self) -> None:
        """Prepare the compiled slot loop (:func:`maup_mj.compiled.fused_slot_kernel`).

        Raises:
            RuntimeError: If MuJoCo's C library cannot be located.
            ValueError: If the vehicle does not have 4 rotors (the mixer is written for 4).
        """
        from maup_mj import compiled as kernels

        self._mj_step_address = kernels.mj_step_address()
        if self.vehicle.n_rotors != 4:
            raise ValueError(
                f"the compiled controller and mixer need 4 rotors, the vehicle has "
                f"{self.vehicle.n_rotors}"
            )
        n, rotors = self._n, self.vehicle.n_rotors
        self._slot_totals = SlotTotals(
            *(np.zeros(n) for _ in range(7)), *(np.zeros((n, rotors)) for _ in range(3))
        )
        governor = self.reference.state
        controller, power = self.controller, self._compiled_power
        if self.propulsion is not None:
            table = self.propulsion.table
            rotor_constants = (
                (table.ct, table.cq, table.ch),
                self.propulsion.grid(),
                self.propulsion.motor_constants(),
            )
        else:  # same types, never read
            dummy = np.zeros((2, 2))
            rotor_constants = (
                (dummy, dummy, dummy),
                TableGrid(*(0.0,) * len(TableGrid._fields)),
                MotorConstants(*(0.0,) * 8, False, False),
            )
        rotor_geometry = (
            np.ascontiguousarray(self.vehicle.rotor_positions_m, dtype=np.float64),
            np.asarray(self.vehicle.yaw_signs, dtype=np.float64),
        )
        fused = []
        for chunk in self._chunks:
            rows = chunk.drones
            count = rows.stop - rows.start
            data = chunk.data
            index = DroneIndex(
                *(
                    np.ascontiguousarray(field.index, dtype=np.int64)
                    for field in (
                        chunk.qpos,
                        chunk.qvel,
                        chunk.ctrl,
                        chunk.drag,
                        chunk.hub_velocity,
                        chunk.thrust,
                    )
                )
            )
            fused.append(
                _FusedChunk(
                    drones=rows,
                    model_address=int(chunk.model._address),
                    data_address=int(data._address),
                    index=index,
                    mj_arrays=MjArrays(
                        data.qpos,
                        data.qvel,
                        data.ctrl,
                        data.qfrc_applied,
                        data.sensordata,
                    ),
                    controller=ControlRows(
                        governor_rows(governor, rows),
                        controller.params,
                        rows_of(controller.memory, rows),
                        rows_of(controller.reference_sample, rows),
                        self._thrust_command[rows],
                        rows_of(controller.diagnostics, rows),
                        self._yaw_ref[rows],
                    ),
                    power=MomentumPower(
                        power.params,
                        np.zeros((3, count, rotors)),
                        power.induced_w[rows],
                        power.axial_w[rows],
                        power.profile_w[rows],
                        power.induced_velocity_mps[rows],
                        power.vortex_ring[rows],
                        power.shaft_w[rows],
                        power.unclamped_w[rows],
                        power.energy_j[rows],
                        power.unclamped_energy_j[rows],
                        power.vortex_ring_time_s[rows],
                    ),
                    rotor=BemtRotors(
                        *rotor_constants,
                        *rotor_geometry,
                        self.rotor_speed_radps[rows],
                        self._rotor_speed_cmd[rows],
                        self._electrical_j[rows],
                        self._shaft_j[rows],
                        self._electrical_w[rows],
                    ),
                    held=PeriodState(
                        np.zeros((count, 7)),
                        np.zeros((count, 6)),
                        *(np.zeros((count, rotors)) for _ in range(3)),
                        *(np.zeros((count, 3)) for _ in range(3)),
                        np.zeros(count),
                        np.zeros((count, 3)),
                    ),
                    arrival_s=governor.arrival_s[rows],
                    totals=SlotTotals(*(field[rows] for field in self._slot_totals)),
                    status=np.zeros(3),
                )
            )
        self._fused_chunks = fused

    # ----------------------------------------------------------------------------- accessors

    @property
    def time_s(self) -> float:
        """Simulated time since the last reset [s]."""
        return float(self.data.time)

    @property
    def datas(self) -> tuple[mujoco.MjData, ...]:
        """The MjData of every physics chunk (worlds in order)."""
        return tuple(chunk.data for chunk in self._chunks)

    @property
    def models(self) -> tuple[mujoco.MjModel, ...]:
        """The MjModel of every physics chunk (paired with :attr:`datas`)."""
        return tuple(chunk.model for chunk in self._chunks)

    @property
    def n_physics_models(self) -> int:
        """Number of physics chunks."""
        return len(self._chunks)

    def positions_m(self) -> np.ndarray:
        """Centre-of-mass positions of every drone, (B, M, 3) [m] (a copy)."""
        qpos, _ = self._state()
        return np.array(qpos[:, :3]).reshape(self.n_worlds, self.n_uavs, 3)

    def velocities_mps(self) -> np.ndarray:
        """World-frame velocities of every drone, (B, M, 3) [m/s] (a copy)."""
        _, qvel = self._state()
        return np.array(qvel[:, :3]).reshape(self.n_worlds, self.n_uavs, 3)

    def orientations_wxyz(self) -> np.ndarray:
        """Body-to-world quaternions (w, x, y, z) of every drone, (B, M, 4) [-] (a copy)."""
        qpos, _ = self._state()
        return np.array(qpos[:, 3:7]).reshape(self.n_worlds, self.n_uavs, 4)

    def rotor_thrusts_n(self) -> np.ndarray:
        """Rotor thrusts of every drone at the latest power sample, (B, M, 4) [N] (a copy).

        These are the actuator forces after the motor lag (MuJoCo's actuatorfrc sensors), from
        which the momentum models compute the rotor power. The bemt rotor's thrust comes from
        its rotor table inside the slot loop and is not kept: with it this raises ValueError.
        """
        if self.bemt:
            raise ValueError("the bemt rotor's thrust is computed in the slot loop, not measured")
        _, thrust = self._rotor_sensors()
        return np.array(thrust).reshape(self.n_worlds, self.n_uavs, self.vehicle.n_rotors)

    def slot_energy(self) -> SlotEnergy:
        """Energy spent since the current slot started, each term (B, M) [J] (see
        :class:`SlotEnergy`; callable from an observer, see :meth:`fly_slot`)."""
        spent = self._energy_so_far()
        shape = (self.n_worlds, self.n_uavs)
        return SlotEnergy(
            **{f.name: getattr(spent, f.name).reshape(shape) for f in fields(SlotEnergy)}
        )

    def _gather(self, field: str, buffer: np.ndarray) -> np.ndarray:
        """Field ``field`` of every chunk stacked over drones: a live view of MjData with one
        chunk, else concatenated into the preallocated ``buffer``."""
        chunks = self._chunks
        if len(chunks) == 1:
            return getattr(chunks[0], field).read()
        return np.concatenate([getattr(c, field).read() for c in chunks], out=buffer)

    def _state(self) -> tuple[np.ndarray, np.ndarray]:
        """qpos (N, 7) and qvel (N, 6) of every drone."""
        return self._gather("qpos", self._qpos_buffer), self._gather("qvel", self._qvel_buffer)

    def _rotor_sensors(self) -> tuple[np.ndarray, np.ndarray]:
        """Hub velocities in the rotor frames (N, 4, 3) [m/s] and thrusts (N, 4) [N]."""
        return (
            self._gather("hub_velocity", self._hub_buffer),
            self._gather("thrust", self._thrust_buffer),
        )

    # ---------------------------------------------------------------------------- protocol

    def reset(self, start_xy_m: np.ndarray) -> np.ndarray:
        """Place every drone at rest and level at (x, y, H), motors at the hover thrust.

        The motor commands and the motor (actuator) states are set to m g / 4, the
        controller integrators are zeroed and the references hold the start positions.

        Args:
            start_xy_m: Horizontal start positions, (B, M, 2) [m].

        Returns:
            Positions (B, M, 3) [m].
        """
        xy = np.asarray(start_xy_m, dtype=np.float64)
        shape = (self.n_worlds, self.n_uavs, 2)
        if xy.shape != shape or not np.all(np.isfinite(xy)):
            raise ValueError(f"start_xy_m must be a finite array of shape {shape}, got {xy.shape}")
        position = np.empty((self._n, 3))
        position[:, :2] = xy.reshape(self._n, 2)
        position[:, 2] = self.config.scenario.altitude_m
        qpos = np.zeros((self._n, 7))
        qpos[:, :3] = position
        qpos[:, 3] = 1.0
        hover = self.vehicle.hover_thrust_n
        for chunk in self._chunks:
            model, data = chunk.model, chunk.data
            mujoco.mj_resetData(model, data)
            chunk.qpos.write(qpos[chunk.drones])
            chunk.qvel.write(0.0)
            chunk.ctrl.write(0.0 if self.bemt else hover)
            chunk.act.write(0.0 if self.bemt else hover)
            data.xfrc_applied[:] = 0.0
            data.qfrc_applied[:] = 0.0
            mujoco.mj_forward(model, data)
            chunk.warning_count = int(np.sum(chunk.warnings.number))
        self.controller.reset()
        self.reference.hold(position, 0.0)
        self._induced_guess[:] = self.power_model.hover_induced_velocity_mps(hover)
        self._compiled_power.induced_velocity_mps[:] = self._induced_guess
        for fused in self._fused_chunks:
            for field in fused.held:  # the last reference velocity among them
                field.fill(0.0)
        if self.propulsion is not None:
            self.rotor_speed_radps[:] = self.propulsion.hover_speed_radps
            self._rotor_speed_cmd[:] = self.propulsion.hover_speed_radps
        self._physics_steps = 0
        self._is_reset = True
        return position.reshape(self.n_worlds, self.n_uavs, 3)

    def fly_slot(
        self,
        target_xy_m: np.ndarray,
        active: np.ndarray,
        *,
        observer: Callable[[float], None] | None = None,
        observer_period_s: float | None = None,
    ) -> SlotResult:
        """Fly one slot of tau seconds (see the module docstring).

        Args:
            target_xy_m: Horizontal waypoint of every drone, (B, M, 2) [m].
            active: (B, M) bool; inactive drones hover where they are and report zeros.
            observer: Optional callback, called with the simulated time [s] whenever it
                reaches a positive multiple of ``observer_period_s`` since the reset (for
                example to render a video frame of :attr:`data`, or to record a trace through
                the accessors :meth:`positions_m`, :meth:`velocities_mps`,
                :meth:`orientations_wxyz`, :meth:`rotor_thrusts_n`, :meth:`slot_energy` and
                :meth:`electrical_power_w`). It must not change the physics state.
            observer_period_s: Observer period [s], an integer multiple of the physics
                timestep; required with ``observer``.

        Returns:
            End positions and velocities, flight/hover energies and times, and the
            diagnostics listed in :data:`EXTRA_KEYS`.

        Raises:
            ValueError: On bad arguments or before :meth:`reset`.
            SimulationDivergedError: If the simulation diverges.
        """
        if not self._is_reset:
            raise ValueError("call reset() before fly_slot()")
        bm = (self.n_worlds, self.n_uavs)
        target = np.asarray(target_xy_m, dtype=np.float64)
        if target.shape != (*bm, 2) or not np.all(np.isfinite(target)):
            raise ValueError(
                f"target_xy_m must be a finite array of shape {(*bm, 2)}, got {target.shape}"
            )
        mask = np.asarray(active)
        if mask.shape != bm or mask.dtype != np.bool_:
            raise ValueError(
                f"active must be a bool array of shape {bm}, got {mask.dtype} {mask.shape}"
            )
        observer_steps = self._observer_steps(observer, observer_period_s)

        n = self._n
        scenario = self.config.scenario
        mask = mask.ravel()
        t0 = self.time_s
        self._check_warnings(t0, t0)
        reference = self.reference
        # The reference keeps its position and velocity; only the goal changes, so the
        # reference velocity is continuous across the slot boundary. Inactive drones hold.
        goal = np.empty((n, 3))
        goal[:, :2] = target.reshape(n, 2)
        goal[:, 2] = scenario.altitude_m
        tau = scenario.slot_s
        reference.set_waypoints(goal, t0, tau, scenario.speed_mps, self.max_accel_mps2, mask)
        goal = np.where(mask[:, None], goal, reference.state.goal_m)

        totals = self._run_slot(t0, observer, observer_steps)

        qpos, qvel = self._state()
        end_position = np.array(qpos[:, :3])
        tracking = np.linalg.norm(end_position - goal, axis=1)
        arrival = reference.state.arrival_s
        t_end = t0 + tau
        arrived = arrival <= t_end + 1e-9
        if self.waypoint_mode == "through":
            reached = tracking <= WAYPOINT_TOLERANCE_M
        else:
            reached = arrived & (tracking <= WAYPOINT_TOLERANCE_M)
        flight_time = np.clip(np.where(arrived, arrival, t_end) - t0, 0.0, tau)
        residual = np.linalg.norm(reference.state.position_m - goal, axis=1)
        on = mask.astype(np.float64)
        energy = totals["flight"] + totals["hover"]
        extras = {
            "energy_induced_j": totals["induced"],
            "energy_profile_j": totals["profile"],
            "energy_axial_j": totals["axial"],
            "energy_unclamped_j": totals["induced"] + totals["profile"] + totals["axial"],
            "energy_shaft_j": totals["shaft"],
            # Only the bemt rotor has a motor; the momentum models report 0 here.
            "energy_electrical_j": energy if self.bemt else np.zeros(n),
            "energy_drag_j": totals["drag"],
            "mean_power_w": energy / tau,
            "peak_power_w": totals["peak_power"],
            "peak_tilt_deg": np.degrees(totals["peak_tilt"]),
            "saturation_time_s": totals["saturation"],
            "tracking_error_m": tracking,
            "max_tracking_error_m": totals["max_tracking"],
            "waypoint_reached": reached.astype(np.float64),
            "residual_distance_m": residual,
            "arrival_time_s": flight_time,
            "reference_speed_jump_mps": totals["speed_jump"],
            "vortex_ring_time_s": totals["vortex"],
        }
        return SlotResult(
            position_m=end_position.reshape(*bm, 3),
            velocity_mps=np.array(qvel[:, :3]).reshape(*bm, 3),
            energy_flight_j=(totals["flight"] * on).reshape(bm),
            energy_hover_j=(totals["hover"] * on).reshape(bm),
            flight_time_s=(flight_time * on).reshape(bm),
            hover_time_s=((tau - flight_time) * on).reshape(bm),
            extras={key: (value * on).reshape(bm) for key, value in extras.items()},
        )

    def electrical_power_w(self) -> np.ndarray:
        """Battery power of every drone at the latest rotor sample, (B, M) [W] (a copy).

        Only the bemt rotor has a motor; with the momentum models this raises ValueError.
        """
        if not self.bemt:
            raise ValueError(f"rotor model {self.rotor_model!r} has no motor (electrical power)")
        return self._electrical_w.reshape(self.n_worlds, self.n_uavs).copy()

    def close(self) -> None:
        """Stop the worker threads, if any (MuJoCo frees its memory with the objects)."""
        if self._thread_pool is not None:
            self._thread_pool.shutdown()
            self._thread_pool = None

    # ----------------------------------------------------------------------------- internals

    def _observer_steps(
        self, observer: Callable[[float], None] | None, period_s: float | None
    ) -> int:
        if observer is None:
            if period_s is not None:
                raise ValueError("observer_period_s was given without an observer")
            return 0
        if not callable(observer):
            raise ValueError(f"observer must be callable, got {type(observer).__name__}")
        if period_s is None:
            raise ValueError("observer_period_s is required with an observer")
        if not (isinstance(period_s, int | float) and math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"observer_period_s must be a finite number > 0 s, got {period_s!r}")
        steps = _integer_ratio(float(period_s), self.timestep_s)
        if steps is None:
            raise ValueError(
                f"observer_period_s = {period_s:g} s must be an integer multiple of the physics "
                f"timestep {self.timestep_s:g} s"
            )
        return steps

    def _mj_step(self, steps: int) -> None:
        for model, data in self._stepping:
            mujoco.mj_step(model, data, steps)
        self._physics_steps += steps

    def _step_physics(
        self, steps: int, observer: Callable[[float], None] | None, observer_steps: int
    ) -> None:
        """``steps`` physics steps of every chunk, pausing for the observer at its multiples."""
        if not observer_steps:
            self._mj_step(steps)
            return
        remaining = steps
        while remaining:
            to_observer = observer_steps - self._physics_steps % observer_steps
            chunk = min(remaining, to_observer)
            self._mj_step(chunk)
            remaining -= chunk
            if chunk == to_observer:
                observer(self.time_s)

    def _write_controls(self, thrusts: np.ndarray, drag: np.ndarray) -> None:
        for chunk in self._chunks:
            rows = chunk.drones
            chunk.ctrl.write(thrusts[rows])
            chunk.drag.write(drag[rows])

    def _run_slot(
        self,
        t0: float,
        observer: Callable[[float], None] | None,
        observer_steps: int,
    ) -> dict[str, np.ndarray]:
        """The hot loop: control, physics and power sampling for one slot."""
        return self._run_slot_fused(t0, observer, observer_steps)

    def _run_slot_fused(
        self,
        t0: float,
        observer: Callable[[float], None] | None,
        observer_steps: int,
    ) -> dict[str, np.ndarray]:
        """:meth:`_run_slot_python` in compiled code: one kernel call per chunk and segment.

        A segment runs up to the next observer time (the whole slot without an observer);
        every chunk finishes the segment before the observer sees them, so the observer
        finds all chunks at the same simulated time, as in the Python loop.
        """

        k = self.physics_steps_per_control
        total = k * self.control_steps_per_slot
        steps_per_sample = 1 if self.power_every_physics_step else k
        sample_dt = self._sample_dt_s
        power = self._compiled_power
        power.reset_energy()
        self._electrical_j.fill(0.0)
        self._shaft_j.fill(0.0)
        totals = self._slot_totals
        for field in totals:
            field.fill(0.0)
        timing = (
            k,
            steps_per_sample,
            float(t0),
            self.control_period_s,
            sample_dt,
            self.drag_coefficient_kgpm,
            self.wind_mps,
            self.reference.acceleration_lead_s,
            self.reference.through_speed_factor,
        )
        stops: list[int] = []
        if observer_steps:
            first = observer_steps - self._physics_steps % observer_steps
            stops = list(range(first, total + 1, observer_steps))
        ends = stops if stops and stops[-1] == total else [*stops, total]
        begin = 0
        for end in ends:
            self._run_fused_segment(begin, end, False, timing, t0)
            self._physics_steps += end - begin
            begin = end
            if observer is not None and self._physics_steps % observer_steps == 0:
                observer(self.time_s)
        self._run_fused_segment(total, total, True, timing, t0)
        self._check_warnings(t0 + self.control_steps_per_slot * self.control_period_s, t0)

        self._induced_guess[:] = power.induced_velocity_mps
        if self.bemt:
            flight = totals.flight.copy()  # accumulated in J
        else:
            flight = totals.flight * sample_dt
        spent = self._energy_so_far()
        hover = np.maximum(spent.energy_j - flight, 0.0)
        return {
            "flight": spent.energy_j - hover,
            "hover": hover,
            "induced": spent.induced_j,
            "profile": spent.profile_j,
            "axial": spent.axial_j,
            "shaft": spent.shaft_j,
            "drag": totals.drag_j.copy(),
            "peak_power": totals.peak_power_w.copy(),
            "peak_tilt": totals.peak_tilt_rad.copy(),
            "saturation": totals.saturated_periods * self.control_period_s,
            "vortex": power.vortex_ring_time_s.copy(),
            "max_tracking": totals.max_tracking_m.copy(),
            "speed_jump": totals.speed_jump_mps.copy(),
        }

    @property
    def _sample_dt_s(self) -> float:
        """Duration credited to each rotor power sample [s] (a control period, or a physics
        step with ``power_every_physics_step``)."""
        samples = self.physics_steps_per_control if self.power_every_physics_step else 1
        return self.control_period_s / samples

    def _energy_so_far(self) -> SlotEnergy:
        """The slot loop's energy accumulators as energies, (N,) each [J] (copies)."""
        totals = self._slot_totals
        dt = self._sample_dt_s
        if self.bemt:
            energy = self._electrical_j.copy()
            shaft = self._shaft_j.copy()
            axial = totals.axial.sum(axis=1)  # accumulated in J
        else:
            energy = self._compiled_power.energy_j.copy()
            shaft = energy.copy()
            axial = totals.axial.sum(axis=1) * dt
        return SlotEnergy(
            energy_j=energy,
            shaft_j=shaft,
            induced_j=totals.induced.sum(axis=1) * dt,
            profile_j=totals.profile.sum(axis=1) * dt,
            axial_j=axial,
        )

    def _run_fused_segment(
        self, begin: int, end: int, finish: bool, timing: tuple, t0: float
    ) -> None:
        """Physics steps [begin, end) of the slot in every chunk; raise on a divergence.

        When chunks fail, the error names the failure the Python loop would meet first: the
        earliest control period, a non-finite state before a tilt, then the lowest drone
        index (the largest tilt among tilted drones).
        """
        from maup_mj import compiled as kernels

        def run(chunk: _FusedChunk) -> int:
            return kernels.fused_slot_kernel(
                self._mj_step_address,
                chunk.model_address,
                chunk.data_address,
                begin,
                end,
                finish,
                *timing,
                chunk.index,
                chunk.mj_arrays,
                chunk.controller,
                chunk.power,
                chunk.rotor,
                self.bemt,
                self.timestep_s,
                chunk.held,
                chunk.arrival_s,
                chunk.totals,
                chunk.status,
            )

        chunks = self._fused_chunks
        if self.threads > 1 and len(chunks) > 1 and end > begin:
            if self._thread_pool is None:
                self._thread_pool = ThreadPoolExecutor(
                    min(self.threads, len(chunks)), thread_name_prefix="maup-mj-physics"
                )
            codes = list(self._thread_pool.map(run, chunks))
        else:
            codes = [run(chunk) for chunk in chunks]
        failures = []
        for chunk, code in zip(chunks, codes, strict=True):
            if code != kernels.SLOT_OK:
                row, step, tilt = chunk.status
                tilted = code == kernels.SLOT_TILTED
                index = chunk.drones.start + int(row)
                failures.append((int(step), tilted, -tilt if tilted else 0.0, index))
        if failures:
            step, tilted, _, index = min(failures)
            reason = "tilted past 90 deg" if tilted else "has a non-finite position or velocity"
            self._raise_diverged(t0 + step * self.control_period_s, t0, index, reason)

    def _wind_in_body(self, quaternion_wxyz: np.ndarray) -> np.ndarray:
        """The wind vector in every drone's body frame, (N, 3) [m/s]."""
        w = quaternion_wxyz[:, :1]
        u = -quaternion_wxyz[:, 1:]  # conjugate: world -> body
        wind = np.broadcast_to(self.wind_mps, u.shape)
        cross = np.cross(u, wind)
        return wind + 2.0 * (w * cross + np.cross(u, cross))

    def _raise_diverged(self, t: float, t0: float, index: int, reason: str) -> None:
        b, i = divmod(index, self.n_uavs)
        name = drone_prefix(b, i, self.n_worlds)
        raise SimulationDivergedError(
            f"simulation diverged at t = {t:.3f} s (slot started at {t0:.3f} s): world {b}, "
            f"drone {i} ({name!r}) {reason}"
        )

    def _check_state(self, qpos: np.ndarray, qvel: np.ndarray, t: float, t0: float) -> None:
        """Raise if any drone has a non-finite position or velocity (one reduction if not)."""
        if not math.isfinite(float(qpos.sum() + qvel.sum())):
            bad = ~(np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1))
            self._raise_diverged(
                t, t0, int(np.argmax(bad)), "has a non-finite position or velocity"
            )

    def _check_warnings(self, t: float, t0: float) -> None:
        """Raise if a MuJoCo warning counter grew (checked at each slot's start and end).

        With MuJoCo's automatic reset disabled an unstable state stays non-finite, so the
        per-control-period finiteness check catches divergence without this slower check.
        """
        for index, chunk in enumerate(self._chunks):
            numbers = np.array(chunk.warnings.number)
            count = int(numbers.sum())
            if count != chunk.warning_count:
                chunk.warning_count = count
                kinds = [mujoco.mjtWarning(i).name for i in np.flatnonzero(numbers)]
                first = chunk.drones.start // self.n_uavs
                raise SimulationDivergedError(
                    f"simulation diverged at t = {t:.3f} s (slot started at {t0:.3f} s): MuJoCo "
                    f"warning(s) {kinds} (counts {numbers[numbers > 0].tolist()}) in physics "
                    f"model {index} (worlds {first}..)"
                )

    # ------------------------------------------------------------ pickling and copying
    # A backend pickles and deep-copies (SuperSuit's concat_vec_envs_v1, process-based
    # vectorisers): MjSpec cannot be pickled, so the state is the constructor arguments (an
    # arena as MJCF text and assets), the MuJoCo integration state of every physics chunk
    # (mj_getState / mj_setState) and, by attribute name, every writable NumPy array and
    # plain scalar of the backend and of the project objects it holds (controller,
    # reference, rotor power, chunk plans). Restoring rebuilds the backend with the same
    # arguments and copies the values into the new arrays in place, so the compiled slot
    # loop's views stay valid; process-specific scalars (C addresses) are not copied.

    def __new__(cls, *args: object, **kwargs: object) -> MujocoBackend:
        instance = super().__new__(cls)
        instance._constructor_arguments = (args, dict(kwargs))
        return instance

    def __getstate__(self) -> dict[str, object]:
        args, kwargs = self._constructor_arguments
        kwargs = dict(kwargs)
        if kwargs.get("arena") is not None:
            kwargs["arena"] = _PicklableArena.of(kwargs["arena"])
        signature = mujoco.mjtState.mjSTATE_INTEGRATION
        physics = []
        for chunk in self._chunks:
            state = np.empty(mujoco.mj_stateSize(chunk.model, signature))
            mujoco.mj_getState(chunk.model, chunk.data, state, signature)
            warnings_seen = [(int(w.number), int(w.lastinfo)) for w in chunk.data.warning]
            physics.append((state, warnings_seen))
        values: dict[str, object] = {}
        _collect_values(self, "", values, set(), 0)
        return {"arguments": (args, kwargs), "physics": physics, "values": values}

    def __setstate__(self, state: dict[str, object]) -> None:
        args, kwargs = state["arguments"]
        kwargs = dict(kwargs)
        if isinstance(kwargs.get("arena"), _PicklableArena):
            kwargs["arena"] = kwargs["arena"].spec()
        self.__init__(*args, **kwargs)
        self._constructor_arguments = (args, kwargs)
        signature = mujoco.mjtState.mjSTATE_INTEGRATION
        if len(state["physics"]) != len(self._chunks):
            raise ValueError("pickled backend has a different number of physics chunks")
        for chunk, (saved, warnings_seen) in zip(self._chunks, state["physics"], strict=True):
            mujoco.mj_setState(chunk.model, chunk.data, saved, signature)
            mujoco.mj_forward(chunk.model, chunk.data)
            for warning, (number, lastinfo) in zip(chunk.data.warning, warnings_seen, strict=True):
                warning.number, warning.lastinfo = number, lastinfo
        _restore_values(self, "", state["values"], set(), 0)


class _PicklableArena:
    """An arena (dm_control ``mjcf.RootElement`` or :class:`mujoco.MjSpec`) as MJCF text."""

    def __init__(self, xml: str, assets: dict[str, bytes]) -> None:
        self.xml = xml
        self.assets = assets

    @classmethod
    def of(cls, arena: object) -> _PicklableArena:
        if isinstance(arena, _PicklableArena):
            return arena
        if isinstance(arena, mujoco.MjSpec):
            return cls(arena.copy().to_xml(), dict(arena.assets))
        if hasattr(arena, "to_xml_string") and hasattr(arena, "get_assets"):
            return cls(arena.to_xml_string(), dict(arena.get_assets()))
        raise ValueError(f"cannot pickle an arena of type {type(arena).__name__}")

    def spec(self) -> mujoco.MjSpec:
        return mujoco.MjSpec.from_string(self.xml, assets=self.assets)


_STATE_DEPTH = 4
"""How deep :func:`_collect_values` follows project objects, lists and tuples."""


def _is_project_object(value: object) -> bool:
    return type(value).__module__.startswith("maup_mj") and hasattr(value, "__dict__")


def _is_plain_scalar(name: str, value: object) -> bool:
    # C addresses (of mj_step, MjModel, MjData) belong to the process, not the state.
    return isinstance(value, bool | int | float | np.generic) and "address" not in name


def _state_items(owner: object) -> list[tuple[str, object]]:
    if isinstance(owner, list | tuple):
        return [(f"[{index}]", item) for index, item in enumerate(owner)]
    return [
        (f".{name}", value)
        for name, value in vars(owner).items()
        if name not in ("_constructor_arguments", "_thread_pool")
    ]


def _collect_values(
    owner: object, path: str, out: dict[str, object], seen: set[int], depth: int
) -> None:
    """Copies of the writable arrays and plain scalars reachable from ``owner``, by path."""
    import dataclasses

    if id(owner) in seen:
        return
    seen.add(id(owner))
    frozen = dataclasses.is_dataclass(owner) and owner.__dataclass_params__.frozen
    for name, value in _state_items(owner):
        key = path + name
        if isinstance(value, np.ndarray):
            if value.flags.writeable:
                out[key] = value.copy()
        elif _is_plain_scalar(name, value) and not frozen and not isinstance(owner, tuple):
            out[key] = value
        elif depth < _STATE_DEPTH and (
            _is_project_object(value) or isinstance(value, list | tuple)
        ):
            _collect_values(value, key, out, seen, depth + 1)


def _restore_values(
    owner: object, path: str, values: dict[str, object], seen: set[int], depth: int
) -> None:
    """Write :func:`_collect_values`' copies back: arrays in place, scalars by attribute."""
    if id(owner) in seen:
        return
    seen.add(id(owner))
    for name, value in _state_items(owner):
        key = path + name
        if key in values:
            saved = values[key]
            if isinstance(value, np.ndarray) and value.shape == np.shape(saved):
                value[...] = saved
            elif isinstance(owner, list):
                owner[int(name[1:-1])] = saved
            elif not isinstance(owner, tuple):
                object.__setattr__(owner, name[1:], saved)
        elif depth < _STATE_DEPTH and (
            _is_project_object(value) or isinstance(value, list | tuple)
        ):
            _restore_values(value, key, values, seen, depth + 1)


def available_cores() -> int:
    """CPU cores this process may use: its affinity mask, capped by a cgroup CPU quota."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
        if quota != "max":
            cores = min(cores, max(1, math.floor(int(quota) / int(period))))
    except (OSError, ValueError):
        pass  # no cgroup v2 quota visible
    return max(1, cores)


def _resolve_rotor_model(rotor_model: str | None, rotor_speed_mode: str | None) -> tuple[str, str]:
    """(rotor model name, momentum rotor-speed mode) from either argument."""
    if rotor_speed_mode is not None:
        if rotor_model is not None:
            raise ValueError("give rotor_model or rotor_speed_mode, not both")
        if rotor_speed_mode not in ROTOR_SPEED_MODES:
            raise ValueError(
                f"rotor_speed_mode {rotor_speed_mode!r} is not one of {ROTOR_SPEED_MODES}"
            )
        name = {"constant": "momentum-constant-speed", "fixed-pitch": "momentum-fixed-pitch"}
        return name[rotor_speed_mode], rotor_speed_mode
    rotor_model = DEFAULT_ROTOR_MODEL if rotor_model is None else rotor_model
    if rotor_model not in ROTOR_MODELS:
        raise ValueError(f"rotor_model {rotor_model!r} is not one of {ROTOR_MODELS}")
    mode = "fixed-pitch" if rotor_model == "momentum-fixed-pitch" else "constant"
    return rotor_model, mode


def _row_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of two (N, 3) arrays, summed left to right.

    Unlike ``np.einsum`` (whose summation order depends on memory layout and CPU), this
    rounds exactly like the compiled slot loop.
    """
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _check_positive(name: str, value: object, unit: str) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ValueError(f"{name} must be a finite number > 0 {unit}, got {value!r}")
