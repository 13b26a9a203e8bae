"""Low-level flight control (pure NumPy): reference trajectories, cascaded PID, X mixer."""

from .cascade import CascadedPIDController, ControlOutput, DroneState
from .gains import (
    AttitudeGains,
    ControllerGains,
    PositionGains,
    RateGains,
    VelocityGains,
)
from .mixer import XMixer
from .rotation import quaternion_to_matrix, yaw_to_quaternion
from .trajectory import ReferenceSample, WaypointReference
from .vehicle import QuadrotorProperties

__all__ = [
    "AttitudeGains",
    "CascadedPIDController",
    "ControlOutput",
    "ControllerGains",
    "DroneState",
    "PositionGains",
    "QuadrotorProperties",
    "RateGains",
    "ReferenceSample",
    "VelocityGains",
    "WaypointReference",
    "XMixer",
    "quaternion_to_matrix",
    "yaw_to_quaternion",
]
