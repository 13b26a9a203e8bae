"""maup-mj: a physics-grounded MuJoCo quadrotor swarm for energy-efficient UAV traffic
monitoring, built around the MAUP / Tiny MAUP paper."""

import warnings

# `import mujoco` initialises glfw, which warns when no X display exists. maup-mj renders
# off-screen only (EGL / OSMesa, see maup_mj.rendering), so that warning is noise here.
warnings.filterwarnings("ignore", message=r".*DISPLAY environment variable is missing")

from maup_mj.params import (  # noqa: E402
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
