"""State of the fused slot loop (:mod:`maup_mj.compiled`): named tuples of per-drone arrays.

One row per drone of a physics chunk. numba reads the fields by name at compile time, so
there are no column offsets to keep; :mod:`maup_mj.mujoco_chunks` builds these tuples.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from maup_mj.bemt import TableGrid
from maup_mj.motor import MotorConstants
from maup_mj.rotor_power import MomentumRotorConstants


class DroneIndex(NamedTuple):
    """Where each drone of a chunk lives in its MjData arrays (int64 indices).

    Attributes:
        qpos: (n, 7) into ``qpos``: x, y, z, qw, qx, qy, qz.
        qvel: (n, 6) into ``qvel`` (and ``qfrc_applied``): world linear, body angular velocity.
        ctrl: (n, 4) into ``ctrl``: the motor actuators.
        force: (n, 3) into ``qfrc_applied``: the free joint's translational dofs.
        hub: (n, 4, 3) into ``sensordata``: hub velocimeter of rotor r, body axis c.
        thrust: (n, 4) into ``sensordata``: the motor force sensors.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    force: np.ndarray
    hub: np.ndarray
    thrust: np.ndarray


class PeriodState(NamedTuple):
    """What the loop reads at a control period start and holds over the period and between
    calls (scratch of one chunk, float64).

    Attributes:
        qpos: (n, 7) state copied from MjData. qvel: (n, 6).
        thrust_n: (n, 4) sampled rotor thrusts [N] (momentum models).
        v_perp_mps: (n, 4) sampled axial inflow [m/s]. v_par_mps: (n, 4) edgewise speed [m/s].
        drag_n: (n, 3) fuselage drag applied over the period [N].
        previous_m: (n, 3) position at the period start [m].
        wind_body_mps: (n, 3) wind in the body frame at the period start [m/s].
        in_flight: (n,) fraction of the period before the reference arrives [-].
        ref_velocity_mps: (n, 3) reference velocity of the last control period [m/s].
        rotor_sample: (:data:`ROTOR_SAMPLE_FIELDS`, n, 4) the bemt rotors' latest sample,
            passed between the passes of :func:`maup_mj.bemt_step.bemt_physics_step`;
            field-major, so that a pass over all rotors reads each field contiguously.
        preview: (n, :data:`PREVIEW_FIELDS`) the governor's acceleration previews, passed
            between the passes of the control period start (``compiled._governor_passes``).
        body_rows: (n, 9) each drone's rotation matrix (body to world, rows in turn) of the
            current physics step, computed once by the bemt rotors' first pass and used again
            by their last.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    thrust_n: np.ndarray
    v_perp_mps: np.ndarray
    v_par_mps: np.ndarray
    drag_n: np.ndarray
    previous_m: np.ndarray
    wind_body_mps: np.ndarray
    in_flight: np.ndarray
    ref_velocity_mps: np.ndarray
    rotor_sample: np.ndarray
    preview: np.ndarray
    body_rows: np.ndarray


class SlotTotals(NamedTuple):
    """Per-drone accumulators of one slot (zeroed by the backend at each slot start).

    Attributes:
        flight: (n,) in-flight energy: shaft power x in-flight fraction summed over samples
            [W] with the momentum models, electrical energy [J] with bemt.
        drag_j: (n,) drag work [J].
        peak_power_w: (n,) largest sampled power [W].
        peak_tilt_rad: (n,) largest tilt at a control period [rad].
        saturated_periods: (n,) control periods with a saturated mixer.
        max_tracking_m: (n,) largest |position - reference position| at a period start [m].
        speed_jump_mps: (n,) reference velocity change across the slot boundary [m/s].
        induced: (n, 4) per-rotor induced power summed over samples [W].
        axial: (n, 4) per-rotor axial power summed over samples [W] (bemt: energy [J]).
        profile: (n, 4) per-rotor profile power summed over samples [W].
    """

    flight: np.ndarray
    drag_j: np.ndarray
    peak_power_w: np.ndarray
    peak_tilt_rad: np.ndarray
    saturated_periods: np.ndarray
    max_tracking_m: np.ndarray
    speed_jump_mps: np.ndarray
    induced: np.ndarray
    axial: np.ndarray
    profile: np.ndarray


class MjArrays(NamedTuple):
    """The chunk's MjData buffers the loop reads and writes (live views)."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    qfrc_applied: np.ndarray
    sensordata: np.ndarray


class ControlRows(NamedTuple):
    """The chunk's rows of the waypoint governor and the cascaded PID controller.

    Attributes:
        governor: :class:`~maup_mj.controllers.governor.GovernorState` rows.
        params: :class:`~maup_mj.controllers.cascade_data.CascadeParams` (shared).
        memory: :class:`~maup_mj.controllers.cascade_data.CascadeMemory` rows.
        reference: :class:`~maup_mj.controllers.cascade_data.ReferenceSample` rows (written).
        thrust_n: (n, 4) mixer thrust commands [N] (written).
        diagnostics: :class:`~maup_mj.controllers.cascade_data.CascadeDiagnostics` rows.
        yaw_ref_rad: (n,) heading references [rad].
    """

    governor: tuple
    params: tuple
    memory: tuple
    reference: tuple
    thrust_n: np.ndarray
    diagnostics: tuple
    yaw_ref_rad: np.ndarray


class MomentumPower(NamedTuple):
    """The chunk's rows of a :class:`~maup_mj.rotor_power.RotorPowerBuffers` (see there)."""

    constants: MomentumRotorConstants
    scratch: np.ndarray  # (3, n, 4)
    induced_w: np.ndarray
    axial_w: np.ndarray
    profile_w: np.ndarray
    induced_velocity_mps: np.ndarray
    vortex_ring: np.ndarray
    shaft_w: np.ndarray
    unclamped_w: np.ndarray
    energy_j: np.ndarray
    unclamped_energy_j: np.ndarray
    vortex_ring_time_s: np.ndarray


class BemtRotors(NamedTuple):
    """The blade-element rotors on their motors (rotor model "bemt").

    Attributes:
        tables: (C_T, C_Q, C_H) on the grid of ``grid``.
        grid: The tables' grid and air constants.
        motor: The motor's kernel constants.
        positions_m: (4, 3) rotor hub positions in the body frame [m].
        yaw_signs: (4,) direction of each rotor's reaction torque about body z.
        speed_radps: (n, 4) rotor speeds [rad/s] (state).
        command_radps: (n, 4) commanded speeds [rad/s].
        electrical_j: (n,) battery energy of the slot [J]. shaft_j: (n,) shaft energy [J].
        electrical_w: (n,) battery power of the latest sample [W].
    """

    tables: tuple
    grid: TableGrid
    motor: MotorConstants
    positions_m: np.ndarray
    yaw_signs: np.ndarray
    speed_radps: np.ndarray
    command_radps: np.ndarray
    electrical_j: np.ndarray
    shaft_j: np.ndarray
    electrical_w: np.ndarray


N_ROTORS = 4
"""Rotors per drone."""

ROTOR_SAMPLE_FIELDS = 10
"""Values per rotor of ``PeriodState.rotor_sample``: hub air velocity (x, y, z; body frame)
[m/s], edgewise air speed [m/s], thrust [N], aerodynamic torque [N m], H-force [N]; then the
unsaturated motor step's new speed [rad/s], electrical power [W] and whether it solved the
step (1.0 or 0.0; :func:`maup_mj.motor.unsaturated_motor_step`)."""

PREVIEW_FIELDS = 12
"""Values per drone of ``PeriodState.preview``: the preview copy's position (3) [m], velocity
(3) [m/s] and time [s], its phase (0 no preview, 1 flying, 2 stopped on the goal), and the
governor's acceleration (3) [m/s^2] and time to stop [s] for the step itself."""


# Return codes; on a failure ``status`` holds (drone row, control period index, tilt [rad]).
SLOT_OK = 0
SLOT_NON_FINITE = 1  # a drone's qpos or qvel is not finite at a control period start
SLOT_TILTED = 2  # the largest tilt exceeds 90 deg after the controller step
