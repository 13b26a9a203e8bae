"""maup-mj: a physics-grounded MuJoCo quadrotor swarm for energy-efficient UAV traffic
monitoring, built around the MAUP / Tiny MAUP paper."""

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

__version__ = "0.1.0"

__all__ = [
    "PAPER_POWER",
    "ZENG_POWER",
    "CommParams",
    "MAUPConfig",
    "PowerParams",
    "RewardParams",
    "ScenarioParams",
    "__version__",
    "power_params",
]
