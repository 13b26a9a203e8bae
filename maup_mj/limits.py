"""Physical limits of the MuJoCo stack that the scenario parameters alone cannot check.

:class:`maup_mj.params.ScenarioParams` bounds what holds on every backend (slot length,
speed, area). Two limits belong to the physics backend's vehicle and are checked here, by
the task, before a backend is built:

* **Flight speed.** The position controller bounds its horizontal velocity command at
  ``ControllerGains.max_speed_xy_mps`` (30 m/s by default). A scenario speed above it is
  not what the MuJoCo UAV flies (it peaks a little above the cap and spends less energy
  than the kinematic model charges for the asked speed), so it is an error on the MuJoCo
  backend; the kinematic backend evaluates eq. 4 at any speed up to the scenario bound.
* **Wind.** :data:`MAX_WIND_XY_MPS` bounds the horizontal wind: small multirotors are
  specified to hold position in winds of about 10-15 m/s, and a wind near the controller's
  speed cap would carry the UAV away however it is commanded (an unbounded wind pushed a
  UAV 800 km in one episode). :data:`MAX_WIND_Z_MPS` bounds the vertical wind at the
  controller's vertical speed cap (5 m/s by default), beyond which altitude cannot be held.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from maup_mj.params import MAUPConfig

MAX_WIND_XY_MPS = 15.0
"""Largest horizontal wind speed accepted by the MuJoCo backend [m/s] (module docstring)."""
MAX_WIND_Z_MPS = 5.0
"""Largest |vertical wind| accepted by the MuJoCo backend [m/s] (module docstring)."""


def check_backend_limits(
    config: MAUPConfig, backend: str, backend_kwargs: Mapping[str, Any] | None
) -> None:
    """Raise if the scenario asks the physics backend for more than its vehicle can fly.

    Raises:
        ValueError: speed above the controller's cap, or wind outside the bounds, on the
            MuJoCo backend (the message names the value, the limit and the fix).
    """
    if backend != "mujoco":
        return
    kwargs = dict(backend_kwargs or {})
    gains = kwargs.get("gains")
    if gains is None:
        # deferred: imports numba
        from maup_mj.controllers.gains import ControllerGains

        gains = ControllerGains()
    cap = float(getattr(gains, "max_speed_xy_mps", math.inf))
    speed = config.scenario.speed_mps
    if speed > cap:
        raise ValueError(
            f"speed {speed:g} m/s is above the {cap:g} m/s the MuJoCo position controller "
            f"flies (ControllerGains.max_speed_xy_mps); use --speed <= {cap:g} with --backend "
            "mujoco, or the kinematic backend"
        )
    wind = kwargs.get("wind_mps")
    if wind is None:
        return
    try:
        wx, wy, wz = (float(value) for value in wind)
    except (TypeError, ValueError):
        raise ValueError(
            f"wind_mps must be 3 finite numbers (x, y, z) in m/s, got {wind!r}"
        ) from None
    if not all(math.isfinite(value) for value in (wx, wy, wz)):
        raise ValueError(f"wind_mps must be 3 finite numbers (x, y, z) in m/s, got {wind!r}")
    horizontal = math.hypot(wx, wy)
    if horizontal > MAX_WIND_XY_MPS or abs(wz) > MAX_WIND_Z_MPS:
        raise ValueError(
            f"wind_mps = {tuple(wind)!r}: horizontal {horizontal:g} m/s, vertical {wz:g} m/s; "
            f"the MuJoCo UAV holds position up to {MAX_WIND_XY_MPS:g} m/s horizontal and "
            f"{MAX_WIND_Z_MPS:g} m/s vertical wind (see maup_mj.limits)"
        )
