"""Vehicle numbers the low-level controller needs (filled from the compiled MuJoCo model)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _readonly_float(
    value: np.ndarray | list[float], name: str, shape: tuple[int, ...]
) -> np.ndarray:
    array = np.array(value, dtype=np.float64, copy=True)
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    array.setflags(write=False)
    return array


def _require_positive(value: float, name: str) -> None:
    if not (np.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class QuadrotorProperties:
    """Rigid-body and rotor numbers of one quadrotor, as seen by the controller.

    Frames: body x forward, y left, z up; every rotor thrusts along body +z.

    Attributes:
        mass_kg: Total mass [kg].
        inertia_kgm2: Principal moments of inertia about body x, y, z, shape (3,) [kg m^2].
        rotor_positions_m: Rotor hub positions in the body frame, shape (4, 3) [m].
        yaw_signs: +1/-1 per rotor, shape (4,): the body yaw torque of rotor i is
            ``yaw_signs[i] * yaw_moment_m * thrust_i``.
        yaw_moment_m: k_m, reaction torque per newton of thrust [N m / N = m].
        thrust_max_n: Per-rotor thrust limit [N].
        gravity_mps2: Magnitude of gravity [m/s^2].
        drag_coefficient_kgpm: 0.5 rho S_FP [kg/m]; the fuselage drag is F = -c |v| v. The
            controller uses it only as a feedforward.
    """

    mass_kg: float
    inertia_kgm2: np.ndarray
    rotor_positions_m: np.ndarray
    yaw_signs: np.ndarray
    yaw_moment_m: float
    thrust_max_n: float
    gravity_mps2: float
    drag_coefficient_kgpm: float = 0.0

    def __post_init__(self) -> None:
        _require_positive(self.mass_kg, "mass_kg")
        _require_positive(self.yaw_moment_m, "yaw_moment_m")
        _require_positive(self.thrust_max_n, "thrust_max_n")
        _require_positive(self.gravity_mps2, "gravity_mps2")
        if not (np.isfinite(self.drag_coefficient_kgpm) and self.drag_coefficient_kgpm >= 0.0):
            raise ValueError(
                f"drag_coefficient_kgpm must be a finite number >= 0, "
                f"got {self.drag_coefficient_kgpm!r}"
            )
        inertia = _readonly_float(self.inertia_kgm2, "inertia_kgm2", (3,))
        if np.any(inertia <= 0.0):
            raise ValueError(f"inertia_kgm2 must be > 0 on every axis, got {inertia.tolist()}")
        positions = _readonly_float(self.rotor_positions_m, "rotor_positions_m", (4, 3))
        signs = _readonly_float(self.yaw_signs, "yaw_signs", (4,))
        if not np.all(np.abs(signs) == 1.0):
            raise ValueError(f"yaw_signs must each be +1 or -1, got {signs.tolist()}")
        if signs.sum() != 0.0:
            raise ValueError(
                f"yaw_signs must hold two +1 and two -1 (balanced yaw), got {signs.tolist()}"
            )
        if self.thrust_max_n * 4.0 <= self.mass_kg * self.gravity_mps2:
            raise ValueError(
                f"4 * thrust_max_n = {4.0 * self.thrust_max_n} N cannot lift the weight "
                f"{self.mass_kg * self.gravity_mps2} N; thrust_max_n must exceed m g / 4"
            )
        object.__setattr__(self, "mass_kg", float(self.mass_kg))
        object.__setattr__(self, "yaw_moment_m", float(self.yaw_moment_m))
        object.__setattr__(self, "thrust_max_n", float(self.thrust_max_n))
        object.__setattr__(self, "gravity_mps2", float(self.gravity_mps2))
        object.__setattr__(self, "drag_coefficient_kgpm", float(self.drag_coefficient_kgpm))
        object.__setattr__(self, "inertia_kgm2", inertia)
        object.__setattr__(self, "rotor_positions_m", positions)
        object.__setattr__(self, "yaw_signs", signs)

    @property
    def weight_n(self) -> float:
        """Weight m g [N]."""
        return self.mass_kg * self.gravity_mps2

    @property
    def hover_thrust_n(self) -> float:
        """Per-rotor thrust in hover, m g / 4 [N] (for a symmetric layout)."""
        return self.weight_n / 4.0

    @classmethod
    def x_layout(
        cls,
        *,
        mass_kg: float,
        inertia_kgm2: np.ndarray | list[float],
        arm_length_m: float,
        yaw_moment_m: float,
        thrust_max_n: float,
        gravity_mps2: float,
        drag_coefficient_kgpm: float = 0.0,
    ) -> QuadrotorProperties:
        """A symmetric X quadrotor (rotors at +-45 deg and +-135 deg from body x).

        Rotor order: front-left, rear-left, rear-right, front-right (counter-clockwise seen
        from above). Yaw signs alternate +1, -1, +1, -1, so diagonal rotors spin alike.

        Args:
            mass_kg: Total mass [kg].
            inertia_kgm2: Principal moments (3,) [kg m^2].
            arm_length_m: Distance from the centre to each rotor hub [m].
            yaw_moment_m: k_m [m].
            thrust_max_n: Per-rotor thrust limit [N].
            gravity_mps2: Magnitude of gravity [m/s^2].
            drag_coefficient_kgpm: 0.5 rho S_FP [kg/m].
        """
        _require_positive(arm_length_m, "arm_length_m")
        angles = np.deg2rad([45.0, 135.0, 225.0, 315.0])
        positions = np.stack(
            [arm_length_m * np.cos(angles), arm_length_m * np.sin(angles), np.zeros(4)], axis=1
        )
        return cls(
            mass_kg=mass_kg,
            inertia_kgm2=np.asarray(inertia_kgm2, dtype=np.float64),
            rotor_positions_m=positions,
            yaw_signs=np.array([1.0, -1.0, 1.0, -1.0]),
            yaw_moment_m=yaw_moment_m,
            thrust_max_n=thrust_max_n,
            gravity_mps2=gravity_mps2,
            drag_coefficient_kgpm=drag_coefficient_kgpm,
        )
