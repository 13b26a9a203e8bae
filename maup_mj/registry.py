"""Resolve a policy name or checkpoint path to a policy object (used by every CLI command)."""

from __future__ import annotations

from pathlib import Path

from maup_mj.baselines import BASELINES, Policy
from maup_mj.params import PAPER_POWER, MAUPConfig
from maup_mj.physics_bound import PhysicsOraclePolicy

CHECKPOINTS = Path(__file__).resolve().parent / "checkpoints"

SHIPPED_SPEEDS_MPS = (10.0, 15.0, 20.0)
"""Speeds V a shipped Tiny MAUP was trained for (power set ``paper``, M = 2, T = 200)."""

SHIPPED_POWER_SET = PAPER_POWER.name
"""Power set the shipped policies were trained with."""


SHIPPED_STEMS = {"tiny-maup": "tiny_maup", "tiny-maup-kinematic": "tiny_maup_kinematic"}
"""Shipped policy names and their file stems: ``tiny-maup`` trained on the MuJoCo physics,
``tiny-maup-kinematic`` the same network trained on the paper's kinematic model (for
comparison on physics)."""


def shipped_checkpoint(speed_mps: float, name: str = "tiny-maup") -> Path:
    """The shipped policy ``name`` trained for ``speed_mps`` (``checkpoints/{stem}_v{V}.pt``)."""
    return CHECKPOINTS / f"{SHIPPED_STEMS[name]}_v{speed_mps:g}.pt"


SHIPPED_POLICIES: dict[str, Path] = {name: shipped_checkpoint(20.0, name) for name in SHIPPED_STEMS}
"""Trained policies that ship with the package, by name (the file for the default scenario;
:func:`load_policy` picks the one trained for the scenario's speed)."""


def _shipped_for(spec: str, config: MAUPConfig | None) -> Path:
    """The shipped checkpoint of ``spec`` for ``config``'s speed and power set."""
    if config is None:
        return SHIPPED_POLICIES[spec]
    speed = config.scenario.speed_mps
    available = [v for v in SHIPPED_SPEEDS_MPS if shipped_checkpoint(v, spec).is_file()]
    listing = ", ".join(f"V = {v:g} m/s" for v in available) or "none"
    if config.power.name != SHIPPED_POWER_SET:
        raise ValueError(
            f"no shipped {spec!r} for power set {config.power.name!r}: the shipped policies "
            f"were trained with {SHIPPED_POWER_SET!r} at {listing} (make policy); train one "
            "with `maup-mj train` for this set"
        )
    path = shipped_checkpoint(speed, spec)
    if not path.is_file():
        raise ValueError(
            f"no shipped {spec!r} trained for V = {speed:g} m/s; shipped: {listing} "
            f"(power set {SHIPPED_POWER_SET!r}); pass --speed with one of them or a checkpoint"
        )
    return path


PHYSICS_POLICIES = ("physics-oracle",)
"""Baselines that measure the physics stack (:mod:`maup_mj.physics_bound`)."""


def policy_names() -> list[str]:
    """Names accepted by :func:`load_policy` besides checkpoint paths."""
    return sorted(BASELINES) + list(PHYSICS_POLICIES) + sorted(SHIPPED_POLICIES)


def _folder_message(path: Path) -> str:
    """The error for a ``--policy`` that names a folder, suggesting a checkpoint in it."""
    found = sorted(path.glob("*.pt")) + sorted(path.glob("checkpoints/*.pt"))
    hint = f" such as {str(found[0])!r}" if found else ""
    return (
        f"policy {str(path)!r} is a folder, not a checkpoint file; pass a .pt file{hint} "
        "written by maup-mj train or prune"
    )


def load_policy(spec: str, config: MAUPConfig | None = None) -> Policy:
    """Return the baseline or trained policy named ``spec``.

    Args:
        spec: "hover", "random", "oracle", a shipped policy name ("tiny-maup") or the path
            of a checkpoint written by ``maup-mj train`` / ``maup-mj prune``.
        config: Scenario the policy will act in; checkpoints are checked against it.

    Raises:
        ValueError: for an unknown name, a missing file or an incompatible checkpoint.
    """
    if spec in BASELINES:
        return BASELINES[spec]()
    if spec == "physics-oracle":
        return PhysicsOraclePolicy()
    path = _shipped_for(spec, config) if spec in SHIPPED_POLICIES else Path(spec)
    if spec not in SHIPPED_POLICIES and not (path.suffix == ".pt" or path.exists()):
        raise ValueError(
            f"unknown policy {spec!r}; expected one of {policy_names()} or a checkpoint path"
        )
    if path.is_dir():
        raise ValueError(_folder_message(path))
    if not path.is_file():
        raise ValueError(f"policy checkpoint {str(path)!r} does not exist")
    from maup_mj.train.checkpoint import CheckpointPolicy  # deferred: imports torch

    return CheckpointPolicy(path, config=config)
