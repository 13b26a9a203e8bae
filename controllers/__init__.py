"""Low-level flight control: waypoint governor, cascaded PID and X mixer (numba, also plain Python)."""

from .cascade_data import (
    CascadeDiagnostics,
    CascadeMemory,
    CascadeParams,
    ControlOutput,
    DroneState,
    ReferenceSample,
    cascade_params,
)
from .gains import (
    AttitudeGains,
    ControllerGains,
    PositionGains,
    RateGains,
    VelocityGains,
)
from .pid import CascadedPIDController
from .rotation import quaternion_to_matrix, yaw_to_quaternion
from .vehicle import QuadrotorProperties

__all__ = [
    "AttitudeGains",
    "CascadeDiagnostics",
    "CascadeMemory",
    "CascadeParams",
    "CascadedPIDController",
    "ControlOutput",
    "ControllerGains",
    "DroneState",
    "PositionGains",
    "QuadrotorProperties",
    "RateGains",
    "ReferenceSample",
    "VelocityGains",
    "cascade_params",
    "quaternion_to_matrix",
    "yaw_to_quaternion",
]
