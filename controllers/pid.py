"""The cascaded PID controller's Python API: :class:`CascadedPIDController`.

The math is the numba kernels of :mod:`maup_mj.controllers.cascade`; this class owns their
buffers, checks inputs and returns copies.
"""

from __future__ import annotations

import numpy as np

from .cascade import cascade_kernel, governed_control_kernel
from .cascade_data import (
    ControlOutput,
    DroneState,
    ReferenceSample,
    cascade_params,
    check_drone_count,
    new_cascade_diagnostics,
    new_cascade_memory,
    new_reference_sample,
)
from .gains import ControllerGains
from .governor import ReferenceGovernor
from .vehicle import QuadrotorProperties


class CascadedPIDController:
    """Position -> velocity -> attitude -> body-rate cascade for N identical quadrotors.

    Args:
        props: Vehicle properties.
        gains: Gains and limits.
        n_drones: Number of drones N (>= 1).
        dt_s: Controller period [s] (integrators and the rate derivative use it).

    Call the instance once per controller period with the measured state and the reference,
    or use :meth:`governed_step` to take the reference from a governor in the same compiled
    call. Attributes the kernels write: ``memory`` (:class:`CascadeMemory`), ``diagnostics``
    (:class:`CascadeDiagnostics`), ``reference_sample`` (:class:`ReferenceSample`, the
    governor's sample of the latest :meth:`governed_step`); ``params`` holds the constants.
    """

    def __init__(
        self, props: QuadrotorProperties, gains: ControllerGains, n_drones: int, dt_s: float
    ) -> None:
        self.params = cascade_params(props, gains, dt_s)
        self.props = props
        self.gains = gains
        self.n_drones = check_drone_count(n_drones)
        self.dt_s = float(dt_s)
        n = self.n_drones
        self.memory = new_cascade_memory(n)
        self.diagnostics = new_cascade_diagnostics(n)
        self.reference_sample = new_reference_sample(n)
        self.thrusts_n = np.zeros((n, 4))
        self._no_speed_limit = np.full(n, np.inf)
        self._yaw_buffer = np.zeros(n)

    @property
    def velocity_integral_mps2(self) -> np.ndarray:
        """Integral term of the velocity loop, (N, 3) [m/s^2] (a copy)."""
        return self.memory.velocity_integral_mps2.copy()

    @property
    def rate_integral_radps2(self) -> np.ndarray:
        """Integral term of the body-rate loop, (N, 3) [rad/s^2] (a copy)."""
        return self.memory.rate_integral_radps2.copy()

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zero the integrators and the rate-derivative memory of all drones or the masked ones.

        Args:
            mask: Optional (N,) bool array selecting the drones to reset.
        """
        if mask is None:
            sel: slice | np.ndarray = slice(None)
        else:
            sel = np.asarray(mask)
            if sel.shape != (self.n_drones,) or sel.dtype != np.bool_:
                raise ValueError(
                    f"mask must be a bool array of shape ({self.n_drones},), got "
                    f"{sel.dtype} {sel.shape}"
                )
        for array in self.memory:
            array[sel] = 0.0

    def _check_inputs(self, state: DroneState, ref: ReferenceSample) -> None:
        n = self.n_drones
        vec3, quat = (n, 3), (n, 4)
        for name, value, shape in (
            ("state.position_m", state.position_m, vec3),
            ("state.velocity_mps", state.velocity_mps, vec3),
            ("state.quaternion_wxyz", state.quaternion_wxyz, quat),
            ("state.angular_velocity_radps", state.angular_velocity_radps, vec3),
            ("ref.position_m", ref.position_m, vec3),
            ("ref.velocity_mps", ref.velocity_mps, vec3),
            ("ref.acceleration_mps2", ref.acceleration_mps2, vec3),
        ):
            if np.shape(value) != shape:
                raise ValueError(f"{name} must have shape {shape}, got {np.shape(value)}")
        if ref.speed_limit_mps is not None and np.shape(ref.speed_limit_mps) != (n,):
            raise ValueError(
                f"ref.speed_limit_mps must have shape ({n},), got {np.shape(ref.speed_limit_mps)}"
            )

    def _yaw_array(self, yaw_ref_rad: float | np.ndarray) -> np.ndarray:
        yaw = np.asarray(yaw_ref_rad, dtype=np.float64)
        if yaw.ndim == 0:
            self._yaw_buffer[:] = yaw
            return self._yaw_buffer
        if yaw.shape != (self.n_drones,):
            raise ValueError(
                f"yaw_ref_rad must be a scalar or shape ({self.n_drones},), got {yaw.shape}"
            )
        return yaw

    def __call__(
        self,
        state: DroneState,
        ref: ReferenceSample,
        yaw_ref_rad: float | np.ndarray = 0.0,
    ) -> ControlOutput:
        """One controller step.

        Args:
            state: Measured state of the N drones.
            ref: Reference sample for the same instant.
            yaw_ref_rad: Heading reference [rad] about world z, scalar or (N,).

        Returns:
            Rotor thrust commands and diagnostics (copies).
        """
        self._check_inputs(state, ref)
        speed_limit = (
            self._no_speed_limit
            if ref.speed_limit_mps is None
            else np.asarray(ref.speed_limit_mps, dtype=np.float64)
        )
        reference = ReferenceSample(
            np.asarray(ref.position_m, dtype=np.float64),
            np.asarray(ref.velocity_mps, dtype=np.float64),
            np.asarray(ref.acceleration_mps2, dtype=np.float64),
            speed_limit,
        )
        cascade_kernel(
            self.params,
            self.memory,
            np.asarray(state.position_m, dtype=np.float64),
            np.asarray(state.velocity_mps, dtype=np.float64),
            np.asarray(state.quaternion_wxyz, dtype=np.float64),
            np.asarray(state.angular_velocity_radps, dtype=np.float64),
            reference,
            self._yaw_array(yaw_ref_rad),
            self.thrusts_n,
            self.diagnostics,
        )
        d = self.diagnostics
        return ControlOutput(
            thrusts_n=self.thrusts_n.copy(),
            tilt_rad=d.tilt_rad.copy(),
            saturated=d.saturated.copy(),
            accel_cmd_mps2=d.accel_cmd_mps2.copy(),
            collective_n=d.collective_n.copy(),
            torques_nm=d.torques_nm.copy(),
            rate_cmd_radps=d.rate_cmd_radps.copy(),
        )

    def governed_step(
        self,
        governor: ReferenceGovernor,
        t_s: float,
        position: np.ndarray,
        velocity: np.ndarray,
        quat: np.ndarray,
        omega: np.ndarray,
        yaw_ref: np.ndarray,
        out_thrust: np.ndarray,
    ) -> None:
        """Reference governor step at ``t_s`` [s] + controller step, one compiled call.

        The sample lands in ``reference_sample``, the diagnostics in ``diagnostics``.

        Args:
            governor: The drones' governor (same N); its state advances by one controller
                period.
            t_s: Absolute time [s].
            position: (N, 3) world [m]. velocity: (N, 3) world [m/s]. quat: (N, 4)
                (w, x, y, z). omega: (N, 3) body [rad/s]. yaw_ref: (N,) [rad].
            out_thrust: (N, 4) rotor thrust commands [N], written.
        """
        governed_control_kernel(
            governor.state,
            float(t_s),
            self.dt_s,
            governor.acceleration_lead_s,
            governor.through_speed_factor,
            position,
            velocity,
            quat,
            omega,
            yaw_ref,
            self.params,
            self.memory,
            self.reference_sample,
            out_thrust,
            self.diagnostics,
        )
