"""Per-control-period traces of flights on the MuJoCo backend's one slot loop.

:class:`~maup_mj.mujoco_backend.MujocoBackend` returns slot totals. The energy validation also
needs what happens inside a slot: the power, tilt and thrust at every control period of steady
level flight and of rest-to-rest hops. :class:`TraceRecorder` flies the backend's slots itself
(:meth:`MujocoBackend.fly_slot`, the fused compiled slot loop) with an observer called at the
end of every control period, which reads the backend's public accessors:

* positions, velocities and orientations at the end of the period;
* the rotor thrusts of the period's power sample (momentum rotor models; MuJoCo evaluates
  sensors at the start of each physics step, so with two physics steps per period the sample
  belongs to the middle of the period, see :mod:`maup_mj.mujoco_backend`);
* the energy spent in the period: the difference of the backend's slot energy accumulators
  (:meth:`MujocoBackend.slot_energy`) between consecutive observer calls, divided by the
  control period. This is the power the backend integrates, so a trace's energy over a slot is
  the slot's energy (tests/test_validation.py checks it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from maup_mj.backend import SlotResult
from maup_mj.mujoco_backend import MujocoBackend
from maup_mj.mujoco_slot import SlotEnergy


@dataclass(frozen=True)
class FlightTrace:
    """Samples of a flight, one per control period (taken at the end of the period).

    Drones are numbered world-major: drone ``b * M + i`` is drone i of world b. The power
    terms are means over the period (energy spent in it / period); what the legacy trace also
    recorded and nothing uses any more (the reference speed, the unclamped rotor power sum) is
    not kept.

    Attributes:
        time_s: Sample times, (S,) [s]; each sample stands for the period ending there.
        control_period_s: Control period [s].
        position_m: Centre-of-mass positions, (S, N, 3) [m].
        velocity_mps: World-frame velocities, (S, N, 3) [m/s].
        tilt_rad: Angle between body z and world z, (S, N) [rad].
        thrust_n: Total rotor thrust at the period's power sample (actuator forces after the
            motor lag), (S, N) [N]; NaN with the bemt rotor, whose thrust is not measured.
        power_w: Power charged to the slot energy: electrical with the bemt rotor, shaft with
            the momentum models, (S, N) [W].
        shaft_w: Shaft power, (S, N) [W] (equal to ``power_w`` for the momentum models).
        induced_w: Induced power summed over rotors, (S, N) [W] (0 with bemt).
        profile_w: Blade profile power summed over rotors, (S, N) [W] (0 with bemt).
        axial_w: Axial power T V_perp summed over rotors, (S, N) [W].
    """

    time_s: np.ndarray
    control_period_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    tilt_rad: np.ndarray
    thrust_n: np.ndarray
    power_w: np.ndarray
    shaft_w: np.ndarray
    induced_w: np.ndarray
    profile_w: np.ndarray
    axial_w: np.ndarray

    @classmethod
    def side_by_side(cls, traces: Sequence[FlightTrace]) -> FlightTrace:
        """One trace of the drones of ``traces`` (same sample times), in the given order.

        Raises:
            ValueError: If there is no trace or the sample times differ.
        """
        if not traces:
            raise ValueError("side_by_side needs at least one trace")
        first = traces[0]
        for trace in traces[1:]:
            if trace.control_period_s != first.control_period_s or not np.array_equal(
                trace.time_s, first.time_s
            ):
                raise ValueError("traces flown side by side must share their sample times")
        per_drone = {
            f.name: np.concatenate([getattr(t, f.name) for t in traces], axis=1)
            for f in fields(cls)
            if f.name not in ("time_s", "control_period_s")
        }
        return cls(time_s=first.time_s, control_period_s=first.control_period_s, **per_drone)

    def window(self, start_s: float, end_s: float) -> np.ndarray:
        """Bool mask (S,) of the samples whose periods lie inside [start_s, end_s] [s]."""
        tolerance = 1e-9
        begins = self.time_s - self.control_period_s
        return (begins >= start_s - tolerance) & (self.time_s <= end_s + tolerance)

    def energy_j(self, start_s: float, end_s: float) -> np.ndarray:
        """Energy charged to every drone from ``start_s`` to ``end_s``, (N,) [J].

        The power is held constant over each control period; periods cut by the interval
        ends count with the fraction inside it.
        """
        return self.integral(self.power_w, start_s, end_s)

    def integral(self, values: np.ndarray, start_s: float, end_s: float) -> np.ndarray:
        """Time integral of a per-period series ``values`` (S, ...) over [start_s, end_s]."""
        begins = self.time_s - self.control_period_s
        overlap = np.clip(np.minimum(self.time_s, end_s) - np.maximum(begins, start_s), 0.0, None)
        return np.tensordot(overlap, values, axes=(0, 0))

    def crossing_time_s(self, along_m: np.ndarray, axis: np.ndarray) -> np.ndarray:
        """When each drone's position along ``axis`` first reaches ``along_m``.

        Args:
            along_m: Positions along the axis to reach, (K, N) [m].
            axis: Unit vector per drone, (N, 3).

        Returns:
            Crossing times by linear interpolation of the samples, (K, N) [s]; NaN where
            the drone never gets there.
        """
        s = np.einsum("snk,nk->sn", self.position_m, axis)
        out = np.full(along_m.shape, np.nan)
        for i in range(s.shape[1]):
            track = np.maximum.accumulate(s[:, i])
            reached = along_m[:, i] <= track[-1]
            out[reached, i] = np.interp(along_m[reached, i], track, self.time_s)
        return out


def tilt_rad(quaternion_wxyz: np.ndarray) -> np.ndarray:
    """Angle between body z and world z of body-to-world quaternions (..., 4) [rad]."""
    q = np.asarray(quaternion_wxyz, dtype=np.float64)
    cos_tilt = 1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2)
    return np.arccos(np.clip(cos_tilt, -1.0, 1.0))


class TraceRecorder:
    """Flies a backend's slots and records a :class:`FlightTrace` of them (module docstring).

    Every slot flown through :meth:`fly_slot` is recorded; slots flown on the backend directly
    are not (the trace then has a gap, which :meth:`trace` does not hide).

    Args:
        backend: A MuJoCo backend, reset or not.
    """

    def __init__(self, backend: MujocoBackend) -> None:
        if not isinstance(backend, MujocoBackend):
            raise ValueError(f"backend must be a MujocoBackend, got {type(backend).__name__}")
        self.backend = backend
        self._samples: list[dict[str, np.ndarray]] = []
        self._times: list[float] = []
        self._spent: SlotEnergy | None = None

    def fly_slot(self, target_xy_m: np.ndarray, active: np.ndarray) -> SlotResult:
        """:meth:`MujocoBackend.fly_slot` with one trace sample per control period."""
        self._spent = None  # the backend zeroes its accumulators at the slot start
        return self.backend.fly_slot(
            target_xy_m,
            active,
            observer=self._observe,
            observer_period_s=self.backend.control_period_s,
        )

    def _observe(self, t_s: float) -> None:
        backend = self.backend
        n = backend.n_worlds * backend.n_uavs
        spent = backend.slot_energy()
        previous = self._spent
        self._spent = spent

        def power(name: str) -> np.ndarray:
            energy = getattr(spent, name).reshape(n)
            if previous is not None:
                energy = energy - getattr(previous, name).reshape(n)
            return energy / backend.control_period_s

        if backend.bemt:
            thrust = np.full(n, np.nan)
        else:
            thrust = backend.rotor_thrusts_n().reshape(n, -1).sum(axis=1)
        self._times.append(t_s)
        self._samples.append(
            {
                "position_m": backend.positions_m().reshape(n, 3),
                "velocity_mps": backend.velocities_mps().reshape(n, 3),
                "tilt_rad": tilt_rad(backend.orientations_wxyz().reshape(n, 4)),
                "thrust_n": thrust,
                "power_w": power("energy_j"),
                "shaft_w": power("shaft_j"),
                "induced_w": power("induced_j"),
                "profile_w": power("profile_j"),
                "axial_w": power("axial_j"),
            }
        )

    def trace(self) -> FlightTrace:
        """The samples recorded so far.

        Raises:
            ValueError: If no slot was recorded yet.
        """
        if not self._samples:
            raise ValueError("no slot recorded yet: fly one with fly_slot()")
        columns = {
            name: np.stack([sample[name] for sample in self._samples]) for name in self._samples[0]
        }
        return FlightTrace(
            time_s=np.array(self._times),
            control_period_s=self.backend.control_period_s,
            **columns,
        )
