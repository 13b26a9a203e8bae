"""Brushless DC motor, ESC speed loop and battery draw of one rotor, as numba kernels.

The rotor speed Omega is the state. Per rotor, in SI units (docs/motor.md has the derivation,
the constants with their sources and the comparison with a manufacturer bench table):

* torque constant ``K_t = 60 / (2 pi Kv)`` [N m/A], equal to the back-EMF constant ``K_e``
  [V s/rad];
* average-value motor equation with the inductance neglected (electrical time constant
  L/R ~ 0.3 ms, well below the 4 ms step the simulator takes, one control period):
  terminal voltage ``V_m = K_e Omega + R I``;
* ESC: a PWM bridge, ``V_m = d V_bus`` with duty ``d`` in [0, 1], run as a closed-loop speed
  controller. It feeds the no-load current forward and adds a proportional speed term,
  ``I = I0 + K_p (Omega_cmd - Omega)``, limited to ``|I| <= I_max`` and to the currents the
  duty range can drive (``0 <= d <= 1``). ``K_p = J / (K_t tau_s)`` gives the small-signal
  speed-loop time constant ``tau_s``. Without an integrator the speed droops by
  ``Q / (K_t K_p)`` under a load torque ``Q`` (:func:`speed_droop`);
* rotor: ``J dOmega/dt = K_t (I - I0) - Q_load``. The current depends on the speed the step
  ends at (backward Euler, solved exactly over the piecewise-affine current law), so the step
  is stable and monotone (no overshoot) for any ``dt``; only the no-load loss torque
  ``K_t I0`` and the load torque are taken at the start of the step;
* battery: the bus draws ``I_bat = d I / eta_esc`` while motoring. With negative (braking)
  phase current the motor generates; the ESC returns ``eta_esc`` of that power to the battery
  only if ``regenerative`` is set, otherwise the battery current is clipped to zero and the
  braking energy is dissipated in the bridge and the windings.

Kernels take the parameters as one float64 array built by :func:`pack_motor_params` (or
:meth:`MotorParams.packed`); its layout is given by the ``P_*`` index constants. Scalar floats
in and out, so the kernels compile into a caller's njit loop.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numba

from maup_mj import numba_cache
from maup_mj.numba_cache import INLINED_OPTIONS, drop_stale_cache

DATA_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_MOTOR_FILE = DATA_DIR / "motor_tmotor_mn4014_kv400.json"
"""T-Motor MN4014 KV400 on 6S, each constant with its source."""

RPM_PER_RADPS = 60.0 / (2.0 * math.pi)

FRICTION_RAMP_RADPS = 1.0
"""Speed [rad/s] below which the no-load loss torque ``K_t I0`` (and its feedforward) fades
linearly to zero, so a stopped rotor commanded to zero neither turns backwards nor draws
current. Far below any flight speed (the APC 16x8E hovers at 259 rad/s)."""


class MotorConstants(NamedTuple):
    """The constants the kernels read, in SI units (numba takes the tuple as is).

    Attributes:
        torque_constant: K_t = K_e [N m/A] = [V s/rad].
        resistance: Winding resistance R [ohm].
        no_load_current: I0 [A].
        inertia: Rotor + propeller moment of inertia J [kg m^2].
        esc_efficiency: eta_esc [-].
        bus_voltage: Nominal battery voltage V_bus [V].
        max_current: Phase-current limit I_max [A].
        speed_gain: ESC speed-loop gain K_p [A/(rad/s)].
        active_braking: Negative phase current allowed (else freewheel only).
        regenerative: Braking power returned to the battery (else clipped to zero).
    """

    torque_constant: float
    resistance: float
    no_load_current: float
    inertia: float
    esc_efficiency: float
    bus_voltage: float
    max_current: float
    speed_gain: float
    active_braking: bool
    regenerative: bool


@dataclass(frozen=True)
class MotorParams:
    """Motor, ESC and battery constants of one rotor (identical for the four rotors).

    Every number has a source or a derivation in ``sources`` (keyed by field name), loaded
    with the values by :func:`load_motor_params`.

    Attributes:
        name: Label of the parameter set.
        kv_rpm_per_v: Speed constant Kv [rpm/V].
        winding_resistance_ohm: Phase-equivalent winding resistance R [ohm] (the
            manufacturer's "internal resistance").
        no_load_current_a: No-load (idle) current I0 [A], modelled as a constant loss
            torque ``K_t I0`` at every speed above :data:`FRICTION_RAMP_RADPS`.
        no_load_voltage_v: Voltage at which I0 was measured [V] (informational).
        rotor_inertia_kgm2: Moment of inertia of bell, shaft and propeller about the
            rotor axis, J [kg m^2].
        esc_efficiency: ESC efficiency eta_esc in (0, 1] [-].
        cells_in_series: Number of LiPo cells in series [-].
        cell_voltage_v: Nominal voltage per cell [V].
        max_current_a: Phase-current limit of motor and ESC, I_max [A].
        speed_loop_time_constant_s: Small-signal time constant of the ESC speed loop,
            tau_s [s].
        active_braking: If True the ESC may drive negative (braking) phase current, down to
            ``-I_max``; if False it only freewheels (current >= 0).
        regenerative: If True, braking power (times eta_esc) is returned to the battery;
            if False the battery current is clipped to zero while braking.
        sources: Source or derivation of each numeric field, keyed by field name.
    """

    name: str
    kv_rpm_per_v: float
    winding_resistance_ohm: float
    no_load_current_a: float
    no_load_voltage_v: float
    rotor_inertia_kgm2: float
    esc_efficiency: float
    cells_in_series: int
    cell_voltage_v: float
    max_current_a: float
    speed_loop_time_constant_s: float
    active_braking: bool = True
    regenerative: bool = False
    sources: dict[str, str] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        _require_positive("kv_rpm_per_v", self.kv_rpm_per_v, "rpm/V")
        _require_positive("winding_resistance_ohm", self.winding_resistance_ohm, "ohm")
        _require_finite("no_load_current_a", self.no_load_current_a)
        if self.no_load_current_a < 0.0:
            raise ValueError(
                f"MotorParams.no_load_current_a = {self.no_load_current_a!r} A must be >= 0"
            )
        _require_positive("no_load_voltage_v", self.no_load_voltage_v, "V")
        _require_positive("rotor_inertia_kgm2", self.rotor_inertia_kgm2, "kg m^2")
        _require_finite("esc_efficiency", self.esc_efficiency)
        if not 0.0 < self.esc_efficiency <= 1.0:
            raise ValueError(
                f"MotorParams.esc_efficiency = {self.esc_efficiency!r} must lie in (0, 1]"
            )
        if (
            not isinstance(self.cells_in_series, int)
            or isinstance(self.cells_in_series, bool)
            or self.cells_in_series < 1
        ):
            raise ValueError(
                f"MotorParams.cells_in_series = {self.cells_in_series!r} must be an integer >= 1"
            )
        _require_positive("cell_voltage_v", self.cell_voltage_v, "V")
        _require_positive("max_current_a", self.max_current_a, "A")
        if self.max_current_a <= self.no_load_current_a:
            raise ValueError(
                f"MotorParams.max_current_a = {self.max_current_a!r} A must exceed the no-load "
                f"current {self.no_load_current_a!r} A, or the motor can deliver no torque"
            )
        _require_positive("speed_loop_time_constant_s", self.speed_loop_time_constant_s, "s")
        for flag in ("active_braking", "regenerative"):
            if not isinstance(getattr(self, flag), bool):
                raise ValueError(f"MotorParams.{flag} must be a bool, got {getattr(self, flag)!r}")

    @property
    def torque_constant_nm_per_a(self) -> float:
        """K_t = 60 / (2 pi Kv) [N m/A], also the back-EMF constant K_e [V s/rad]."""
        return RPM_PER_RADPS / self.kv_rpm_per_v

    @property
    def battery_voltage_v(self) -> float:
        """Nominal pack voltage, cells x cell voltage [V]."""
        return self.cells_in_series * self.cell_voltage_v

    @property
    def speed_gain_a_per_radps(self) -> float:
        """ESC proportional speed gain K_p = J / (K_t tau_s) [A/(rad/s)]."""
        return self.rotor_inertia_kgm2 / (
            self.torque_constant_nm_per_a * self.speed_loop_time_constant_s
        )

    @property
    def no_load_speed_radps(self) -> float:
        """Unloaded speed at full duty on the nominal pack, (V_bus - I0 R) / K_e [rad/s]."""
        return (
            self.battery_voltage_v - self.no_load_current_a * self.winding_resistance_ohm
        ) / self.torque_constant_nm_per_a

    @property
    def mechanical_time_constant_s(self) -> float:
        """Open-loop (fixed-duty) time constant J R / (K_t K_e) of the bare motor [s]."""
        kt = self.torque_constant_nm_per_a
        return self.rotor_inertia_kgm2 * self.winding_resistance_ohm / (kt * kt)

    def packed(self) -> MotorConstants:
        """The constants of the kernels (see :func:`pack_motor_params`)."""
        return pack_motor_params(self)


def _require_finite(name: str, value: float) -> None:
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"MotorParams.{name} must be a finite number, got {value!r}")


def _require_positive(name: str, value: float, unit: str) -> None:
    _require_finite(name, value)
    if value <= 0.0:
        raise ValueError(f"MotorParams.{name} = {value!r} {unit} must be > 0")


def pack_motor_params(params: MotorParams) -> MotorConstants:
    """The constants the kernels need, from validated motor, ESC and battery constants."""
    return MotorConstants(
        torque_constant=float(params.torque_constant_nm_per_a),
        resistance=float(params.winding_resistance_ohm),
        no_load_current=float(params.no_load_current_a),
        inertia=float(params.rotor_inertia_kgm2),
        esc_efficiency=float(params.esc_efficiency),
        bus_voltage=float(params.battery_voltage_v),
        max_current=float(params.max_current_a),
        speed_gain=float(params.speed_gain_a_per_radps),
        active_braking=bool(params.active_braking),
        regenerative=bool(params.regenerative),
    )


def load_motor_params(path: str | Path | None = None, **overrides: Any) -> MotorParams:
    """Read a motor data file (``{"fields": {name: {value, unit, source}}}``).

    Args:
        path: JSON file; default :data:`DEFAULT_MOTOR_FILE` (T-Motor MN4014 KV400, 6S).
        **overrides: Field values replacing those of the file; their source becomes
            "set by the caller".

    Returns:
        The validated parameters, with ``sources`` filled from the file.

    Raises:
        ValueError: On an unknown format, an unknown field or a non-physical value.
    """
    data = json.loads(Path(path or DEFAULT_MOTOR_FILE).read_text())
    if data.get("format") != 1:
        raise ValueError(f"unsupported motor data format {data.get('format')!r} in {path}")
    values = {key: entry["value"] for key, entry in data["fields"].items()}
    sources = {key: entry["source"] for key, entry in data["fields"].items()}
    known = set(MotorParams.__dataclass_fields__) - {"name", "sources"}
    unknown = (set(values) | set(overrides)) - known
    if unknown:
        raise ValueError(f"unknown MotorParams fields: {sorted(unknown)}")
    values.update(overrides)
    sources.update(dict.fromkeys(overrides, "set by the caller"))
    return MotorParams(name=data["name"], sources=sources, **values)


def load_bench_test(path: str | Path | None = None) -> dict[str, Any]:
    """The manufacturer bench table stored with the motor constants (``bench_test``)."""
    return json.loads(Path(path or DEFAULT_MOTOR_FILE).read_text())["bench_test"]


# --- Kernels -----------------------------------------------------------------------------------
# The parameters are validated positive, so no division here is by zero (INLINED_OPTIONS'
# error_model="numpy" lets the fused loop skip the exception check after each call).
drop_stale_cache(__file__, [numba_cache.__file__])
_jit_inline = numba.njit(**INLINED_OPTIONS)


@_jit_inline
def _ramp(omega_radps: float) -> float:
    """Fade factor in [0, 1] of the no-load loss near standstill (FRICTION_RAMP_RADPS)."""
    return min(1.0, max(omega_radps, 0.0) / FRICTION_RAMP_RADPS)


@_jit_inline
def _phase_current(
    omega_radps: float, omega_cmd_radps: float, bus_voltage_v: float, params: MotorConstants
) -> float:
    """ESC phase current [A] at rotor speed ``omega`` for a (non-negative) speed command.

    Proportional speed law with no-load feedforward, clipped to the current limit and to the
    band the duty range allows: ``d = 1`` caps it at ``(V_bus - K_e Omega) / R``, ``d = 0``
    (phases shorted) floors it at ``-K_e Omega / R``. Non-increasing in ``omega``.
    """
    kt = params.torque_constant
    resistance = params.resistance
    max_current = params.max_current
    wanted = params.no_load_current * _ramp(omega_cmd_radps) + params.speed_gain * (
        omega_cmd_radps - omega_radps
    )
    upper = min(max_current, (bus_voltage_v - kt * omega_radps) / resistance)
    floor = -max_current if params.active_braking else 0.0
    lower = max(floor, -kt * omega_radps / resistance)
    if lower > upper:
        # Back-EMF above what full duty can oppose: the bridge diodes conduct.
        return upper
    return min(max(wanted, lower), upper)


@_jit_inline
def _bus_power(terminal_voltage_v: float, phase_current_a: float, params: MotorConstants) -> float:
    """Power drawn from the battery [W] for a given motor terminal voltage and current."""
    terminal_power = terminal_voltage_v * phase_current_a
    if terminal_power >= 0.0:
        return terminal_power / params.esc_efficiency
    if params.regenerative:
        return terminal_power * params.esc_efficiency
    return 0.0


@_jit_inline
def _backward_euler_start(
    omega_radps: float, load_torque_nm: float, dt_s: float, params: MotorConstants
) -> tuple[float, float]:
    """(scale, start) of the backward-Euler step omega' = start + scale I(omega'): scale
    [rad/s per A] = dt K_t / J, start [rad/s] the speed with the loss and load torques applied
    explicitly."""
    kt = params.torque_constant
    scale = dt_s * kt / params.inertia
    start = omega_radps - scale * (
        params.no_load_current * _ramp(omega_radps) + load_torque_nm / kt
    )
    return scale, start


@_jit_inline
def _piece_line(
    piece: int, command_radps: float, bus_voltage_v: float, params: MotorConstants
) -> tuple[float, float]:
    """(offset [A], slope [A s/rad]) of piece ``piece`` (0-4) of I(omega), affine on it."""
    kt = params.torque_constant
    if piece == 0:  # unsaturated speed law
        gain = params.speed_gain
        return params.no_load_current * _ramp(command_radps) + gain * command_radps, -gain
    if piece == 1:  # current limit
        return params.max_current, 0.0
    if piece == 2:  # full duty
        return bus_voltage_v / params.resistance, -kt / params.resistance
    if piece == 3:  # braking limit (or freewheel at zero current)
        return (-params.max_current if params.active_braking else 0.0), 0.0
    return 0.0, -kt / params.resistance  # zero duty, phases shorted


@_jit_inline
def _piece_solution(
    piece: int,
    scale: float,
    start: float,
    command_radps: float,
    bus_voltage_v: float,
    params: MotorConstants,
) -> tuple[float, float, float, bool]:
    """``(omega', I(omega'), residual, solved)`` of the step on piece ``piece``: the root of
    the piece's line, the ESC current there and |omega' - start - scale I(omega')|, which
    vanishes (``solved``) where the piece is the one I(omega') lies on."""
    offset, slope = _piece_line(piece, command_radps, bus_voltage_v, params)
    candidate = (start + scale * offset) / (1.0 - scale * slope)
    current = _phase_current(candidate, command_radps, bus_voltage_v, params)
    residual = abs(candidate - start - scale * current)
    return candidate, current, residual, residual <= 1e-12 * (1.0 + abs(candidate))


@_jit_inline
def _end_of_step(
    omega_radps: float,
    current_a: float,
    command_radps: float,
    bus_voltage_v: float,
    params: MotorConstants,
) -> tuple[float, float, float, float, float]:
    """The step's returns (:func:`motor_step_at_voltage`) from its solution ``omega_radps``
    and the current there; the rotor stops at zero speed (the ESC drives one direction)."""
    new_omega = max(omega_radps, 0.0)
    current = current_a
    if new_omega != omega_radps:
        current = _phase_current(new_omega, command_radps, bus_voltage_v, params)
    terminal_voltage = params.torque_constant * new_omega + params.resistance * current
    duty = min(max(terminal_voltage / bus_voltage_v, 0.0), 1.0)
    power = _bus_power(terminal_voltage, current, params)
    return new_omega, current, duty, power / bus_voltage_v, power


@_jit_inline
def motor_step_at_voltage(
    omega_radps: float,
    omega_cmd_radps: float,
    load_torque_nm: float,
    dt_s: float,
    bus_voltage_v: float,
    params: MotorConstants,
) -> tuple[float, float, float, float, float]:
    """Advance one rotor by ``dt_s`` on a given bus voltage (e.g. a sagging pack).

    Args:
        omega_radps: Rotor speed at the start of the step [rad/s], >= 0.
        omega_cmd_radps: Commanded rotor speed [rad/s]; negative commands act as 0.
        load_torque_nm: Aerodynamic torque opposing the rotation [N m], held over the step.
        dt_s: Step [s], > 0. Any size is stable; the simulator takes one control period (4 ms).
        bus_voltage_v: Battery voltage at the ESC [V], > 0.
        params: The kernels' constants (:func:`pack_motor_params`).

    Returns:
        ``(new_omega_radps, motor_current_a, duty, battery_current_a, electrical_power_w)``
        at the end of the step: rotor speed, phase current (negative while braking), duty in
        [0, 1], battery current and power drawn from the battery (``V_bus I_bat``; never
        negative unless regeneration is enabled).
    """
    command = max(omega_cmd_radps, 0.0)
    scale, start = _backward_euler_start(omega_radps, load_torque_nm, dt_s, params)
    # I(omega) is continuous, non-increasing and affine on each of five pieces, so the root is
    # the one piece solution whose residual vanishes; take the smallest residual.
    best_omega = omega_radps
    best_current = 0.0
    best_residual = math.inf
    for piece in range(5):
        candidate, current, residual, solved = _piece_solution(
            piece, scale, start, command, bus_voltage_v, params
        )
        if residual < best_residual:
            best_residual = residual
            best_omega = candidate
            best_current = current
        if solved:
            break  # this piece solves the step (the unsaturated one, usually the first)
    return _end_of_step(best_omega, best_current, command, bus_voltage_v, params)


@_jit_inline
def unsaturated_motor_step(
    omega_radps: float,
    omega_cmd_radps: float,
    load_torque_nm: float,
    dt_s: float,
    params: MotorConstants,
) -> tuple[bool, float, float]:
    """:func:`motor_step` where the ESC's speed law is not saturated, the usual case.

    Returns:
        ``(solved, new_omega_radps, electrical_power_w)``: where ``solved`` is False the
        step lies on another piece and only :func:`motor_step` gives it; where it is True
        the other two are :func:`motor_step`'s, bit for bit (the same operations). Free of
        loops and early returns, so that a loop over many rotors compiles to SIMD code.
    """
    command = max(omega_cmd_radps, 0.0)
    bus = params.bus_voltage
    scale, start = _backward_euler_start(omega_radps, load_torque_nm, dt_s, params)
    candidate, current, _, solved = _piece_solution(0, scale, start, command, bus, params)
    new_omega, _, _, _, power = _end_of_step(candidate, current, command, bus, params)
    return solved, new_omega, power


@_jit_inline
def motor_step(
    omega_radps: float,
    omega_cmd_radps: float,
    load_torque_nm: float,
    dt_s: float,
    params: MotorConstants,
) -> tuple[float, float, float, float, float]:
    """Advance one rotor by ``dt_s`` on the nominal pack voltage ``params.bus_voltage``.

    Same arguments and returns as :func:`motor_step_at_voltage` without ``bus_voltage_v``.
    """
    return motor_step_at_voltage(
        omega_radps, omega_cmd_radps, load_torque_nm, dt_s, params.bus_voltage, params
    )


@_jit_inline
def steady_state_at_voltage(
    omega_radps: float, load_torque_nm: float, bus_voltage_v: float, params: MotorConstants
) -> tuple[float, float, float, float, float]:
    """Operating point of a rotor held at ``omega_radps`` against ``load_torque_nm``.

    Args:
        omega_radps: Rotor speed [rad/s], >= 0.
        load_torque_nm: Load torque at that speed [N m].
        bus_voltage_v: Battery voltage at the ESC [V], > 0.
        params: The kernels' constants (:func:`pack_motor_params`).

    Returns:
        ``(current_a, voltage_v, duty, electrical_power_w, efficiency)``: phase current
        ``Q / K_t + I0``, motor terminal voltage ``K_e Omega + R I``, duty ``V_m / V_bus`` (not
        clipped: above 1 the point is out of reach on this pack, and ``current_a`` may also
        exceed ``I_max``), power drawn from the battery and the motor + ESC efficiency
        ``Q Omega / P_el`` (0 where either is not positive).
    """
    kt = params.torque_constant
    current = load_torque_nm / kt + params.no_load_current * _ramp(omega_radps)
    voltage = kt * omega_radps + params.resistance * current
    power = _bus_power(voltage, current, params)
    shaft = load_torque_nm * omega_radps
    efficiency = shaft / power if power > 0.0 and shaft > 0.0 else 0.0
    return current, voltage, voltage / bus_voltage_v, power, efficiency


@_jit_inline
def steady_state(
    omega_radps: float, load_torque_nm: float, params: MotorConstants
) -> tuple[float, float, float, float, float]:
    """:func:`steady_state_at_voltage` on the nominal pack voltage ``params.bus_voltage``."""
    return steady_state_at_voltage(omega_radps, load_torque_nm, params.bus_voltage, params)


@_jit_inline
def speed_droop(load_torque_nm: float, params: MotorConstants) -> float:
    """Steady speed shortfall ``Omega_cmd - Omega`` [rad/s] of the ESC loop under a load.

    ``Q / (K_t K_p) = Q tau_s / J`` while no limit is active; add it to the command to land on
    the wanted speed.
    """
    return load_torque_nm / (params.torque_constant * params.speed_gain)
