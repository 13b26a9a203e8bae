"""Vehicle numbers read from a compiled MuJoCo model (the MJCF is their one source of truth).

:func:`read_vehicle` reads one quadrotor of a compiled :class:`mujoco.MjModel` (the standalone
``assets/quadrotor.xml`` or one drone of a composed swarm, selected by its name prefix) into a
frozen :class:`VehicleProperties`; :meth:`VehicleProperties.to_controller` converts it to the
controller's :class:`~maup_mj.controllers.vehicle.QuadrotorProperties`. Nothing is re-typed:
mass and inertia come from the body, rotor positions from the thrust sites, the rotor radius
from the rotor disc geoms, k_m and the yaw signs from the actuator gears, the thrust limit from
the control range, the motor lag from the actuator dynamics and gravity from ``model.opt``.
"""

from __future__ import annotations

import importlib.resources
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import mujoco
import numpy as np

if TYPE_CHECKING:
    from maup_mj.controllers.vehicle import QuadrotorProperties


def _assets_dir() -> Path:
    """The MJCF folder: package data ``maup_mj.assets`` of an installed wheel (pyproject maps
    the top-level ``assets/`` there), else ``assets/`` beside the package (source checkout and
    editable installs)."""
    try:
        # A namespace package (assets/ has no __init__.py): joinpath gives the real file.
        packaged = importlib.resources.files("maup_mj.assets").joinpath("quadrotor.xml")
    except ModuleNotFoundError:
        packaged = None
    if isinstance(packaged, Path) and packaged.is_file():
        return packaged.parent
    return Path(__file__).resolve().parent.parent / "assets"


ASSETS_DIR = _assets_dir()
"""Folder holding the MJCF models and textures (see :func:`_assets_dir`)."""

QUADROTOR_XML = ASSETS_DIR / "quadrotor.xml"
"""The quadrotor model (MuJoCo Menagerie layout)."""

N_ROTORS = 4
BODY_NAME = "quadrotor"
JOINT_NAME = "root"
IMU_SITE = "imu"
CAMERA_NAME = "nadir"
"""The default downward camera: gimbal-stabilised (MuJoCo ``mode="track"``), straight down in
the world frame whatever the attitude; used for rendering and the camera footprints."""
BODY_CAMERA_NAME = "down"
"""The body-fixed downward camera (looks along body -z, so it tilts with the UAV)."""
CAMERA_NAMES = (CAMERA_NAME, BODY_CAMERA_NAME)


_FILTER_DYNAMICS = (int(mujoco.mjtDyn.mjDYN_FILTER), int(mujoco.mjtDyn.mjDYN_FILTEREXACT))


def rotor_site_name(index: int) -> str:
    """Name of rotor ``index``'s thrust site (its hub, z axis along the rotor axis)."""
    return f"thrust_{index}"


def rotor_geom_name(index: int) -> str:
    """Name of rotor ``index``'s disc geom (size[0] is the rotor radius)."""
    return f"rotor_{index}"


def motor_name(index: int) -> str:
    """Name of rotor ``index``'s motor actuator (ctrl = thrust in N)."""
    return f"motor_{index}"


def rotor_velocimeter_name(index: int) -> str:
    """Name of the velocimeter on rotor ``index``'s thrust site."""
    return f"rotor_vel_{index}"


def motor_thrust_sensor_name(index: int) -> str:
    """Name of the actuatorfrc sensor of rotor ``index``'s motor."""
    return f"motor_thrust_{index}"


@dataclass(frozen=True)
class VehicleProperties:
    """Rigid-body, rotor and motor numbers of one quadrotor, read from a compiled model.

    Attributes:
        mass_kg: Mass of the quadrotor body subtree [kg].
        inertia_kgm2: Principal moments of inertia about body x, y, z [kg m^2].
        rotor_positions_m: Rotor hub positions relative to the centre of mass, in the body
            frame, one (x, y, z) per rotor [m].
        rotor_radius_m: Rotor radius R [m].
        yaw_signs: +1 or -1 per rotor: the body yaw torque of rotor i is
            ``yaw_signs[i] * yaw_moment_m * T_i``.
        yaw_moment_m: k_m, yaw reaction torque per newton of thrust [m].
        thrust_min_n: Lower end of the per-rotor thrust range [N].
        thrust_max_n: Upper end of the per-rotor thrust range [N].
        motor_time_constant_s: First-order motor lag time constant [s].
        gravity_mps2: Magnitude of gravity of the model [m/s^2].
        timestep_s: Physics timestep of the model [s].
    """

    mass_kg: float
    inertia_kgm2: tuple[float, float, float]
    rotor_positions_m: tuple[tuple[float, float, float], ...]
    rotor_radius_m: float
    yaw_signs: tuple[int, ...]
    yaw_moment_m: float
    thrust_min_n: float
    thrust_max_n: float
    motor_time_constant_s: float
    gravity_mps2: float
    timestep_s: float

    @property
    def n_rotors(self) -> int:
        """Number of rotors."""
        return len(self.rotor_positions_m)

    @property
    def weight_n(self) -> float:
        """Weight m g [N]."""
        return self.mass_kg * self.gravity_mps2

    @property
    def hover_thrust_n(self) -> float:
        """Per-rotor thrust in hover, m g / n_rotors [N]."""
        return self.weight_n / self.n_rotors

    @property
    def rotor_disc_area_m2(self) -> float:
        """Total disc area of all rotors, n pi R^2 [m^2]."""
        return self.n_rotors * np.pi * self.rotor_radius_m**2

    @property
    def arm_length_m(self) -> float:
        """Mean horizontal distance from the centre of mass to a rotor hub [m]."""
        positions = np.asarray(self.rotor_positions_m)
        return float(np.mean(np.hypot(positions[:, 0], positions[:, 1])))

    def hover_rotor_speed_radps(self, tip_speed_mps: float) -> float:
        """Hover rotor speed Omega_h = U_tip / R [rad/s] for a blade tip speed [m/s]."""
        return tip_speed_mps / self.rotor_radius_m

    def to_controller(self, drag_coefficient_kgpm: float = 0.0) -> QuadrotorProperties:
        """The controller's view of this vehicle.

        Args:
            drag_coefficient_kgpm: 0.5 rho S_FP of the fuselage drag F = -c |v| v [kg/m]
                (a feedforward term of the controller).
        """
        # deferred: imports numba
        from maup_mj.controllers.vehicle import QuadrotorProperties

        return QuadrotorProperties(
            mass_kg=self.mass_kg,
            inertia_kgm2=np.array(self.inertia_kgm2),
            rotor_positions_m=np.array(self.rotor_positions_m),
            yaw_signs=np.array(self.yaw_signs, dtype=np.float64),
            yaw_moment_m=self.yaw_moment_m,
            thrust_max_n=self.thrust_max_n,
            gravity_mps2=self.gravity_mps2,
            drag_coefficient_kgpm=drag_coefficient_kgpm,
        )


def load_quadrotor_model(path: Path | str = QUADROTOR_XML) -> mujoco.MjModel:
    """Compile the quadrotor MJCF (default: ``assets/quadrotor.xml``)."""
    return mujoco.MjModel.from_xml_path(str(path))


def _object_id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    index = mujoco.mj_name2id(model, obj, name)
    if index < 0:
        kind = mujoco.mju_type2Str(obj)
        raise ValueError(f"the model has no {kind} named {name!r}")
    return index


def _is_identity_quat(quat: np.ndarray) -> bool:
    return bool(np.allclose(np.abs(quat), [1.0, 0.0, 0.0, 0.0], atol=1e-9))


class _Rotor(NamedTuple):
    """One rotor as the model defines it (see :class:`VehicleProperties`)."""

    position_m: tuple[float, ...]
    radius_m: float
    yaw_sign: int
    yaw_moment_m: float
    thrust_range_n: tuple[float, ...]
    time_constant_s: float


def read_vehicle(model: mujoco.MjModel, prefix: str = "") -> VehicleProperties:
    """Read the quadrotor whose element names start with ``prefix`` from a compiled model.

    Args:
        model: Compiled model holding the quadrotor (alone or inside a swarm).
        prefix: Name prefix of that quadrotor, e.g. ``""`` for ``assets/quadrotor.xml`` or
            ``"drone_0/"`` in a composed swarm.

    Raises:
        ValueError: If an expected element is missing or the model breaks an assumption the
            controller and the power model rely on (rotor axes along body z, identical
            rotors, filter motor dynamics, diagonal inertia, gravity along -z).
    """
    body = _vehicle_body(model, prefix)
    rotors = [_read_rotor(model, prefix, body, i) for i in range(N_ROTORS)]
    _check_identical_rotors(rotors)
    g = _gravity_mps2(model)
    inertia = model.body_inertia[body]
    first = rotors[0]
    return VehicleProperties(
        mass_kg=float(model.body_subtreemass[body]),
        inertia_kgm2=(float(inertia[0]), float(inertia[1]), float(inertia[2])),
        rotor_positions_m=tuple(rotor.position_m for rotor in rotors),
        rotor_radius_m=first.radius_m,
        yaw_signs=tuple(rotor.yaw_sign for rotor in rotors),
        yaw_moment_m=first.yaw_moment_m,
        thrust_min_n=first.thrust_range_n[0],
        thrust_max_n=first.thrust_range_n[1],
        motor_time_constant_s=first.time_constant_s,
        gravity_mps2=g,
        timestep_s=float(model.opt.timestep),
    )


def _vehicle_body(model: mujoco.MjModel, prefix: str) -> int:
    """Id of the vehicle body, checked to be one rigid body with body-aligned inertia axes."""
    body = _object_id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + BODY_NAME)
    mass = float(model.body_subtreemass[body])
    if not np.isclose(mass, model.body_mass[body], rtol=1e-12):
        raise ValueError(
            f"body {prefix + BODY_NAME!r} has massive child bodies (subtree mass {mass} kg, "
            f"body mass {model.body_mass[body]} kg); the vehicle must be one rigid body"
        )
    if not _is_identity_quat(model.body_iquat[body]):
        raise ValueError(
            f"body {prefix + BODY_NAME!r} has inertia axes rotated from the body axes "
            f"(iquat {model.body_iquat[body].tolist()}); set diaginertia in the body frame"
        )
    return body


def _read_rotor(model: mujoco.MjModel, prefix: str, body: int, index: int) -> _Rotor:
    """Rotor ``index``: its thrust site, disc geom and motor, checked."""
    site_name = prefix + rotor_site_name(index)
    site = _object_id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
    if model.site_bodyid[site] != body:
        raise ValueError(f"site {site_name!r} is not on the vehicle body")
    if not _is_identity_quat(model.site_quat[site]):
        raise ValueError(
            f"site {site_name!r} is rotated "
            f"(quat {model.site_quat[site].tolist()}); rotor axes must be the body z axis"
        )
    position = tuple(float(v) for v in model.site_pos[site] - model.body_ipos[body])
    geom = _object_id(model, mujoco.mjtObj.mjOBJ_GEOM, prefix + rotor_geom_name(index))
    name = prefix + motor_name(index)
    actuator = _object_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
    gear = _check_motor(model, actuator, name, site, site_name)
    return _Rotor(
        position_m=position,
        radius_m=float(model.geom_size[geom, 0]),
        yaw_sign=1 if gear[5] > 0 else -1,
        yaw_moment_m=abs(float(gear[5])),
        thrust_range_n=tuple(float(v) for v in model.actuator_ctrlrange[actuator]),
        time_constant_s=float(model.actuator_dynprm[actuator, 0]),
    )


def _check_motor(
    model: mujoco.MjModel, actuator: int, name: str, site: int, site_name: str
) -> np.ndarray:
    """Check that motor actuator ``name`` is a lagged thrust on ``site`` with a yaw reaction
    torque and a thrust range; returns its gear."""
    if model.actuator_trntype[actuator] != mujoco.mjtTrn.mjTRN_SITE or (
        model.actuator_trnid[actuator, 0] != site
    ):
        raise ValueError(f"actuator {name!r} must act on site {site_name!r}")
    gear = model.actuator_gear[actuator]
    if not np.allclose(gear[:5], [0.0, 0.0, 1.0, 0.0, 0.0]) or gear[5] == 0.0:
        raise ValueError(
            f"actuator {name!r} gear {gear.tolist()} must be '0 0 1 0 0 +-k_m' (thrust along "
            "the rotor axis, yaw reaction torque k_m per newton)"
        )
    if (
        int(model.actuator_dyntype[actuator]) not in _FILTER_DYNAMICS
        or model.actuator_gaintype[actuator] != mujoco.mjtGain.mjGAIN_FIXED
        or model.actuator_gainprm[actuator, 0] != 1.0
        or model.actuator_biastype[actuator] != mujoco.mjtBias.mjBIAS_NONE
    ):
        raise ValueError(
            f"actuator {name!r} must be a first-order filter with unit gain and no bias "
            "(force = act = lagged thrust command)"
        )
    if not model.actuator_ctrllimited[actuator]:
        raise ValueError(f"actuator {name!r} must have a ctrlrange (the thrust range)")
    return gear


def _check_identical_rotors(rotors: Sequence[_Rotor]) -> None:
    """Raise ValueError unless all rotors share one radius, k_m, thrust range and lag."""
    for label, values in (
        ("rotor radius", [rotor.radius_m for rotor in rotors]),
        ("yaw moment k_m", [rotor.yaw_moment_m for rotor in rotors]),
        ("thrust range", [rotor.thrust_range_n for rotor in rotors]),
        ("motor time constant", [rotor.time_constant_s for rotor in rotors]),
    ):
        if any(not np.allclose(v, values[0], rtol=1e-12) for v in values):
            raise ValueError(f"all rotors must share one {label}, got {values}")


def _gravity_mps2(model: mujoco.MjModel) -> float:
    """Magnitude of the model's gravity [m/s^2], checked to point along -z."""
    gravity = np.asarray(model.opt.gravity, dtype=np.float64)
    g = float(np.linalg.norm(gravity))
    if g <= 0.0 or not np.allclose(gravity[:2], 0.0) or gravity[2] >= 0.0:
        raise ValueError(f"gravity must point along -z, got {gravity.tolist()} m/s^2")
    return g


def yaw_moment_for_power(
    vehicle: VehicleProperties, hover_power_w: float, tip_speed_mps: float
) -> float:
    """k_m that makes the yaw reaction torque match a power set's hover shaft power [m].

    Each rotor absorbs the torque Q = P_hover / (n Omega_h) at the hover thrust W / n, so
    k_m = Q / T = P_hover / (Omega_h W) with Omega_h = U_tip / R.

    Args:
        vehicle: The vehicle (rotor radius, weight).
        hover_power_w: Hover shaft power of all rotors, P0 + Pi [W].
        tip_speed_mps: Blade tip speed in hover U_tip [m/s].
    """
    if not (np.isfinite(hover_power_w) and hover_power_w > 0.0):
        raise ValueError(f"hover_power_w must be a finite number > 0, got {hover_power_w!r}")
    if not (np.isfinite(tip_speed_mps) and tip_speed_mps > 0.0):
        raise ValueError(f"tip_speed_mps must be a finite number > 0, got {tip_speed_mps!r}")
    return hover_power_w / (vehicle.hover_rotor_speed_radps(tip_speed_mps) * vehicle.weight_n)
