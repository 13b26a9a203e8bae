"""maup-mj: a physics-grounded MuJoCo quadrotor swarm for energy-efficient UAV traffic
monitoring, built around the MAUP / Tiny MAUP paper.

``import maup_mj`` registers the Gymnasium ids (:data:`GYM_ENV_IDS`, entry points given as
strings, so nothing else is imported; only with ``MUJOCO_GL`` or ``PYOPENGL_PLATFORM`` set is
MuJoCo imported as well, through :mod:`maup_mj.mujoco_import`, so that no rendering setting
can break the physics modules' own ``import mujoco``) and offers PettingZoo's module conventions:
:func:`parallel_env` (a :class:`maup_mj.env.MAUPParallelEnv`) and ``maup_mj.env(**kwargs)``
(the AEC view, through ``pettingzoo.utils.parallel_to_aec``). ``maup_mj.env`` is also the
module that defines the parallel environment; calling it builds the AEC environment.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from maup_mj.mujoco_import import import_early_if_rendering_is_configured
from maup_mj.params import (
    PAPER_POWER,
    ZENG_POWER,
    CommParams,
    MAUPConfig,
    PowerParams,
    RewardParams,
    ScenarioParams,
    power_params,
)

if TYPE_CHECKING:
    from maup_mj.env import MAUPParallelEnv

__version__ = "0.1.0"

GYM_ENV_IDS: dict[str, str] = {
    "maup_mj/MAUP-v0": "kinematic",
    "maup_mj/MAUP-MuJoCo-v1": "mujoco",
}
"""Registered Gymnasium ids and their backend. Each has an ``entry_point`` (the joint
single-agent view :class:`maup_mj.gym_env.MAUPJointEnv`, built by ``maup_mj.gym_env.make_<backend>``)
and a ``vector_entry_point`` (B worlds in one call, :class:`maup_mj.vector_env.MAUPVectorEnv`,
built by ``maup_mj.vector_env.make_<backend>``), and no ``TimeLimit``: the
environment truncates every episode after T = ``config.scenario.n_slots`` slots itself, for
any config, and ``env.spec.max_episode_steps`` reports that T. ``backend=`` may not name the
other id's backend (:func:`maup_mj.gym_env.complete_spec`)."""


def register_envs() -> None:
    """Register :data:`GYM_ENV_IDS` with Gymnasium (idempotent; run by ``import maup_mj``)."""
    import gymnasium

    for env_id, backend in GYM_ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point=f"maup_mj.gym_env:make_{backend}",
                vector_entry_point=f"maup_mj.vector_env:make_{backend}",
                # No TimeLimit: T = config.scenario.n_slots ends every episode (a fixed cap
                # would cut a config's longer episodes short).
                max_episode_steps=None,
                kwargs={"backend": backend},
            )


def parallel_env(**kwargs: Any) -> MAUPParallelEnv:
    """PettingZoo convention: the parallel environment, ``MAUPParallelEnv(**kwargs)``."""
    # deferred: `import maup_mj` imports no environment module
    from maup_mj.env import MAUPParallelEnv

    return MAUPParallelEnv(**kwargs)


def __getattr__(name: str) -> Any:
    # `maup_mj.env` is imported on first use; the module is callable (the AEC factory).
    if name == "env":
        return importlib.import_module("maup_mj.env")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


register_envs()
import_early_if_rendering_is_configured()

__all__ = [
    "GYM_ENV_IDS",
    "PAPER_POWER",
    "ZENG_POWER",
    "CommParams",
    "MAUPConfig",
    "PowerParams",
    "RewardParams",
    "ScenarioParams",
    "__version__",
    "env",
    "parallel_env",
    "power_params",
    "register_envs",
]
