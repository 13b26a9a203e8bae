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
(:class:`~maup_mj.momentum_rotor.RotorPowerModel`), and the shaft power times the control period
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
called). It is the only slot loop; its cascade, :mod:`maup_mj.controllers.cascade`, is tested
against a NumPy oracle (tests/test_compiled.py). MuJoCo warnings are checked at every slot's
start and end. Physics chunks (:mod:`maup_mj.mujoco_chunks`) step in parallel with ``threads``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import fields, replace

import mujoco
import numpy as np

from maup_mj import mujoco_arguments as arguments
from maup_mj.backend import SlotResult
from maup_mj.controllers.gains import ControllerGains, RateGains
from maup_mj.controllers.governor import ReferenceGovernor
from maup_mj.controllers.pid import CascadedPIDController
from maup_mj.limits import check_backend_limits
from maup_mj.mj_step_call import mj_step_address
from maup_mj.momentum_rotor import RotorPowerModel
from maup_mj.mujoco_chunks import (
    SlotLoopArrays,
    build_physics_chunks,
    chunk_layouts,
    fused_chunk,
    reset_chunk,
    rotor_constants,
)
from maup_mj.mujoco_divergence import check_warnings, diverged_drone_error, first_failure
from maup_mj.mujoco_pickling import PicklableBackend
from maup_mj.mujoco_slot import (
    SlotAccounts,
    SlotEnergy,
    run_segment,
    segment_ends,
    slot_result,
    waypoint_outcome,
)
from maup_mj.params import CONTROL_HZ, DEFAULT_WAYPOINT_MODE, MAX_ACCEL_MPS2, PHYSICS, MAUPConfig
from maup_mj.propulsion import Propulsion
from maup_mj.rotor_power import RotorPowerBuffers
from maup_mj.swarm_model import SwarmModel, flight_disable_flags

BEMT_GAINS = ControllerGains(rate=RateGains(kp_yaw_per_s=2.0))
"""Default gains with the bemt rotor: the yaw-rate gain 2 /s instead of 8 /s. The motors'
reaction torque J dOmega/dt, which the momentum models do not have, acts at once when the ESC
changes a rotor's speed; with a high gain the yaw loop then chatters at the control rate's
Nyquist frequency in fast flight (the rotor commands alternate every control period and the
electrical power doubles). Measured at 30 m/s level flight: 8 and 4 /s chatter, 3 /s does
not; 2 /s keeps a factor of about 2 from the edge."""

DEFAULT_DRONES_PER_MODEL = 8
"""Drones per physics chunk (the fastest size measured, see :mod:`maup_mj.mujoco_chunks`)."""


class MujocoBackend(PicklableBackend):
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
            (default): :func:`~maup_mj.mujoco_arguments.default_threads`. Results do not
            depend on it (tested bit for bit).
        skip_unused_physics: Set the bits of :func:`~maup_mj.swarm_model.flight_disable_flags`
            and, with the bemt rotor, fly models without motors and sensors (and, without an
            arena, without drone geoms, sites and cameras): bit-identical, only faster.
        waypoint_mode: ``"stop"`` (fly, then hover on the waypoint) or ``"through"`` (arrive
            at the waypoint at the slot end and carry on); see
            :mod:`maup_mj.controllers.governor`.
        split_worlds: With fewer worlds than ``threads`` and no arena (default), each
            world's drones go into ``threads`` models or more (at most ``drones_per_model``
            each): one world steps on every core, bit-identically. False keeps each world in
            one model (world 0 whole in :attr:`data`).

    Attributes:
        swarm: Swarm model of the first physics chunk (all worlds when there is one chunk;
            element names always carry the batch-wide world and drone index).
        model: Its compiled model.
        data: Its data (world 0, or its first part if split; :meth:`positions_m` reads all).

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
        waypoint_mode: str = DEFAULT_WAYPOINT_MODE,
        skip_unused_physics: bool = True,
        split_worlds: bool = True,
    ) -> None:
        arguments.check_problem(config, n_worlds)
        arguments.check_positive("control_hz", control_hz, "Hz")
        arguments.check_positive("max_accel_mps2", max_accel_mps2, "m/s^2")
        rotor_model, rotor_speed_mode = arguments.resolve_rotor_model(rotor_model, rotor_speed_mode)
        if gains is None:
            gains = BEMT_GAINS if rotor_model == "bemt" else ControllerGains()
        elif not isinstance(gains, ControllerGains):
            raise ValueError(f"gains must be a ControllerGains, got {type(gains).__name__}")
        # Speed and wind the vehicle can fly, also when the backend is built directly.
        check_backend_limits(config, "mujoco", {"gains": gains, "wind_mps": wind_mps})
        wind = arguments.checked_wind(wind_mps)
        arguments.check_drones_per_model(drones_per_model)
        threads = arguments.resolved_threads(threads)
        arguments.check_waypoint_mode(waypoint_mode)

        self.config = config
        self.n_worlds = int(n_worlds)
        self.n_uavs = config.scenario.n_uavs
        self._n = self.n_worlds * self.n_uavs
        parts = arguments.parts_per_world(
            split_worlds and arena is None, self.n_worlds, self.n_uavs, threads, drones_per_model
        )
        motors = not (rotor_model == "bemt" and skip_unused_physics)
        visuals = motors or arena is not None  # an arena's model is rendered
        self._build_physics(drones_per_model, arena, camera_fovy_deg, parts, (motors, visuals))
        self._set_clocks(control_hz, max_accel_mps2)
        self.wind_mps = wind
        self.power_every_physics_step = bool(power_every_physics_step)
        self.rotor_speed_mode = rotor_speed_mode
        self.rotor_model = rotor_model
        self._build_rotor_power()
        self.threads = threads
        self._thread_pool: ThreadPoolExecutor | None = None
        self.bemt = rotor_model == "bemt"
        self._build_propulsion()
        self._build_control(gains, waypoint_mode)
        self._skip_unused_physics(skip_unused_physics)
        self._physics_steps = 0
        self._is_reset = False
        self._build_fused_chunks()

    # -------------------------------------------------------------------------- construction

    def _build_physics(
        self,
        drones_per_model: int | None,
        arena: object | None,
        camera_fovy_deg: float | None,
        parts_per_world: int,
        keep: tuple[bool, bool],
    ) -> None:
        """The physics chunks and the first chunk's swarm, model and data; ``keep`` =
        (motors, visuals): see :func:`maup_mj.mujoco_chunks.build_physics_chunks`."""
        worlds = arguments.worlds_per_chunk(
            self.n_worlds, self.n_uavs, drones_per_model, arena is not None
        )
        layouts = chunk_layouts(self.n_worlds, self.n_uavs, worlds, parts_per_world)
        self._chunks = build_physics_chunks(
            self.config, self.n_worlds, layouts, arena, camera_fovy_deg, *keep
        )
        self.swarm: SwarmModel = self._chunks[0].swarm
        self.model: mujoco.MjModel = self.swarm.model
        self.data: mujoco.MjData = self._chunks[0].data

    def _set_clocks(self, control_hz: float, max_accel_mps2: float) -> None:
        """Physics timestep, control period and slot as integer step counts."""
        timestep = float(self.model.opt.timestep)
        steps, periods = arguments.clock_ratios(timestep, control_hz, self.config.scenario.slot_s)
        self.timestep_s = timestep
        self.physics_steps_per_control = steps
        self.control_period_s = steps * timestep
        self.control_steps_per_slot = periods
        self.control_hz = 1.0 / self.control_period_s
        self.max_accel_mps2 = float(max_accel_mps2)

    def _build_rotor_power(self) -> None:
        """Vehicle, fuselage drag coefficient and momentum rotor power model."""
        vehicle = self.swarm.vehicle
        self.vehicle = vehicle
        power = self.config.power
        self.drag_coefficient_kgpm = self.config.fuselage_drag_coefficient_kgpm(self.rotor_model)
        self.power_model = RotorPowerModel.from_params(
            power,
            hover_thrust_n=vehicle.hover_thrust_n,
            n_rotors=vehicle.n_rotors,
            rotor_speed_mode=self.rotor_speed_mode,
            newton_steps=PHYSICS.induced_newton_steps,
        )

    def _build_control(self, gains: ControllerGains, waypoint_mode: str) -> None:
        """Cascaded PID, reference governor and the compiled rotor power buffers."""
        props = self.vehicle.to_controller(self.drag_coefficient_kgpm)
        if self.propulsion is not None:  # the mixer's k_m: the propeller's own Q / T
            props = replace(props, yaw_moment_m=self.propulsion.hover_torque_per_thrust_m)
        n = self._n
        self.controller = CascadedPIDController(props, gains, n, self.control_period_s)
        self.reference = ReferenceGovernor(n, waypoint_mode)
        self.waypoint_mode = waypoint_mode
        self._compiled_power = RotorPowerBuffers(self.power_model, n)

    def _skip_unused_physics(self, skip: bool) -> None:
        """Skip the MuJoCo stages that cannot change a flight (see flight_disable_flags)."""
        self.flight_disable_flags = 0
        if skip:
            model = self._chunks[0].swarm.model
            self.flight_disable_flags = flight_disable_flags(model, rotor_forces_applied=self.bemt)
            for chunk in self._chunks:
                chunk.swarm.model.opt.disableflags |= self.flight_disable_flags

    def _build_propulsion(self) -> None:
        """The bemt propulsion unit (if used) and the per-drone rotor and scratch buffers."""
        density, hover_thrust = self.config.power.air_density_kgpm3, self.vehicle.hover_thrust_n
        self.propulsion: Propulsion | None = (
            Propulsion.default(density, hover_thrust) if self.bemt else None
        )
        n, rotors = self._n, self.vehicle.n_rotors
        self.rotor_speed_radps = np.zeros((n, rotors))
        self._rotor_speed_cmd = np.zeros((n, rotors))
        self._electrical_w = np.zeros(n)
        self._yaw_ref = np.zeros(n)
        self._thrust_command = np.zeros((n, rotors))
        self._induced_guess = np.zeros((n, rotors))
        self._qpos_buffer = np.zeros((n, 7))
        self._qvel_buffer = np.zeros((n, 6))
        self._hub_buffer = np.zeros((n, rotors, 3))
        self._thrust_buffer = np.zeros((n, rotors))

    def _build_fused_chunks(self) -> None:
        """Prepare the compiled slot loop (:func:`maup_mj.compiled.fused_slot_kernel`).

        Raises:
            RuntimeError: If MuJoCo's C library cannot be located.
            ValueError: If the vehicle does not have 4 rotors (the mixer is written for 4).
        """
        self._mj_step_address = mj_step_address()
        if self.vehicle.n_rotors != 4:
            raise ValueError(
                f"the compiled controller and mixer need 4 rotors, the vehicle has "
                f"{self.vehicle.n_rotors}"
            )
        samples = self.physics_steps_per_control if self.power_every_physics_step else 1
        self._accounts = SlotAccounts.allocate(
            self._compiled_power, self.bemt, self.control_period_s / samples, self.control_period_s
        )
        arrays = SlotLoopArrays(
            governor=self.reference.state,
            controller=self.controller,
            thrust_command=self._thrust_command,
            yaw_ref=self._yaw_ref,
            power=self._compiled_power,
            rotor_constants=(
                *rotor_constants(self.propulsion),
                np.ascontiguousarray(self.vehicle.rotor_positions_m, dtype=np.float64),
                np.asarray(self.vehicle.yaw_signs, dtype=np.float64),
            ),
            rotor_state=(
                self.rotor_speed_radps,
                self._rotor_speed_cmd,
                self._accounts.electrical_j,
                self._accounts.shaft_j,
                self._electrical_w,
            ),
            totals=self._accounts.totals,
        )
        self._fused_chunks = [fused_chunk(chunk, arrays) for chunk in self._chunks]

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

    def rotor_inflow_mps(self) -> np.ndarray:
        """Hub air velocities in the rotor frames at the latest power sample, (B, M, 4, 3)
        [m/s] (a copy; momentum rotor models, which read them from the velocimeters)."""
        if self.bemt:
            raise ValueError("the bemt rotor's inflow is computed in the slot loop, not measured")
        hub, _ = self._rotor_sensors()
        return np.array(hub).reshape(self.n_worlds, self.n_uavs, self.vehicle.n_rotors, 3)

    def induced_velocities_mps(self) -> np.ndarray:
        """Induced velocity of every rotor at the latest power sample, (B, M, 4) [m/s] (a copy;
        momentum rotor models, the warm start of the next sample's Newton step)."""
        shape = (self.n_worlds, self.n_uavs, self.vehicle.n_rotors)
        return np.array(self._induced_guess).reshape(shape)

    def slot_energy(self) -> SlotEnergy:
        """Energy spent since the current slot started, each term (B, M) [J] (see
        :class:`SlotEnergy`; callable from an observer, see :meth:`fly_slot`)."""
        spent = self._accounts.energy_so_far()
        shape = (self.n_worlds, self.n_uavs)
        return SlotEnergy(
            **{f.name: getattr(spent, f.name).reshape(shape) for f in fields(SlotEnergy)}
        )

    def electrical_power_w(self) -> np.ndarray:
        """Battery power of every drone at the latest rotor sample, (B, M) [W] (a copy).

        Only the bemt rotor has a motor; with the momentum models this raises ValueError.
        """
        if not self.bemt:
            raise ValueError(f"rotor model {self.rotor_model!r} has no motor (electrical power)")
        return self._electrical_w.reshape(self.n_worlds, self.n_uavs).copy()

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
        motor = 0.0 if self.bemt else self.vehicle.hover_thrust_n
        for chunk in self._chunks:
            reset_chunk(chunk, qpos[chunk.drones], motor)
        self.controller.reset()
        self.reference.hold(position, 0.0)
        hover = self.vehicle.hover_thrust_n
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
            diagnostics listed in :data:`~maup_mj.mujoco_slot.EXTRA_KEYS`.

        Raises:
            ValueError: On bad arguments or before :meth:`reset`.
            ~maup_mj.mujoco_divergence.SimulationDivergedError: If the simulation diverges.
        """
        if not self._is_reset:
            raise ValueError("call reset() before fly_slot()")
        bm = (self.n_worlds, self.n_uavs)
        target, mask = arguments.checked_slot_inputs(target_xy_m, active, bm)
        observer_steps = arguments.observer_steps(observer, observer_period_s, self.timestep_s)
        t0 = self.time_s
        check_warnings(self._chunks, t0, t0, self.n_uavs)
        goal = self._set_waypoints(target, mask, t0)
        totals = self._run_slot(t0, observer, observer_steps)
        return self._slot_result(totals, goal, mask, t0)

    def close(self) -> None:
        """Stop the worker threads, if any (MuJoCo frees its memory with the objects)."""
        if self._thread_pool is not None:
            self._thread_pool.shutdown()
            self._thread_pool = None

    # ---------------------------------------------------------------------------- one slot

    def _set_waypoints(self, target: np.ndarray, mask: np.ndarray, t0: float) -> np.ndarray:
        """Give the active drones' governors their waypoints; the goals (N, 3) [m].

        The reference keeps its position and velocity; only the goal changes, so the
        reference velocity is continuous across the slot boundary. Inactive drones hold.
        """
        scenario = self.config.scenario
        reference = self.reference
        goal = np.empty((self._n, 3))
        goal[:, :2] = target.reshape(self._n, 2)
        goal[:, 2] = scenario.altitude_m
        reference.set_waypoints(
            goal, t0, scenario.slot_s, scenario.speed_mps, self.max_accel_mps2, mask
        )
        return np.where(mask[:, None], goal, reference.state.goal_m)

    def _run_slot(
        self, t0: float, observer: Callable[[float], None] | None, observer_steps: int
    ) -> dict[str, np.ndarray]:
        """Control, physics and power sampling for one slot in compiled code: one kernel call
        per chunk and segment.

        A segment runs up to the next observer time (the whole slot without an observer);
        every chunk finishes the segment before the observer sees them, so the observer
        finds all chunks at the same simulated time. The last segment also runs the slot's
        end-of-slot check and bookkeeping (no separate call per chunk).
        """
        total = self.physics_steps_per_control * self.control_steps_per_slot
        self._accounts.zero()
        timing = self._slot_timing(t0)
        begin = 0
        for end in segment_ends(total, observer_steps, self._physics_steps):
            self._run_fused_segment(begin, end, end == total, timing, t0)
            self._physics_steps += end - begin
            begin = end
            if observer is not None and self._physics_steps % observer_steps == 0:
                observer(self.time_s)
        t_end = t0 + self.control_steps_per_slot * self.control_period_s
        check_warnings(self._chunks, t_end, t0, self.n_uavs)
        self._induced_guess[:] = self._compiled_power.induced_velocity_mps
        return self._accounts.terms()

    def _slot_timing(self, t0: float) -> tuple:
        """The clock and air arguments of the slot kernel."""
        k = self.physics_steps_per_control
        return (
            k,
            1 if self.power_every_physics_step else k,
            float(t0),
            self.control_period_s,
            self._accounts.sample_dt_s,
            self.drag_coefficient_kgpm,
            self.wind_mps,
            self.reference.acceleration_lead_s,
            self.reference.through_speed_factor,
        )

    def _run_fused_segment(
        self, begin: int, end: int, finish: bool, timing: tuple, t0: float
    ) -> None:
        """Physics steps [begin, end) of the slot in every chunk; raise on a divergence
        (the failure the slot meets first, see :func:`~maup_mj.mujoco_divergence.first_failure`).
        """
        chunks = self._fused_chunks
        threads = min(self.threads, len(chunks)) if end > begin else 1
        if threads > 1 and self._thread_pool is None:
            # The calling thread steps chunks too: the pool holds the other threads.
            self._thread_pool = ThreadPoolExecutor(
                threads - 1, thread_name_prefix="maup-mj-physics"
            )
        workers = (self._thread_pool, threads) if threads > 1 else (None, 1)
        constants = (self._mj_step_address, self.bemt, self.timestep_s)
        codes = run_segment(chunks, constants, (begin, end, finish), timing, workers)
        failure = first_failure(chunks, codes)
        if failure is not None:
            step, index, reason = failure
            t = t0 + step * self.control_period_s
            raise diverged_drone_error(t, t0, index, reason, self.n_worlds, self.n_uavs)

    def _slot_result(
        self, terms: dict[str, np.ndarray], goal: np.ndarray, mask: np.ndarray, t0: float
    ) -> SlotResult:
        """The slot's result from its terms, the goals (N, 3) [m] and the (N,) mask."""
        bm = (self.n_worlds, self.n_uavs)
        qpos, qvel = self._state()
        end_position = np.array(qpos[:, :3])
        state = self.reference.state
        slot = (t0, self.config.scenario.slot_s)
        through = self.waypoint_mode == "through"
        outcome = waypoint_outcome(
            end_position, goal, state.position_m, state.arrival_s, slot, through
        )
        end_state = (end_position.reshape(*bm, 3), np.array(qvel[:, :3]).reshape(*bm, 3))
        return slot_result(terms, outcome, end_state, mask.reshape(bm), slot[1], self.bemt)
