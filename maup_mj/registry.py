"""Resolve a policy name or checkpoint path to a policy object (used by every CLI command)."""

from __future__ import annotations

from pathlib import Path

from maup_mj.baselines import BASELINES, Policy
from maup_mj.params import MAUPConfig

SHIPPED_POLICIES: dict[str, Path] = {
    "tiny-maup": Path(__file__).resolve().parent / "checkpoints" / "tiny_maup.pt",
}
"""Trained policies that ship with the package, by name."""


PHYSICS_POLICIES = ("physics-oracle",)
"""Baselines that measure the physics stack (:mod:`maup_mj.physics_bound`)."""


def policy_names() -> list[str]:
    """Names accepted by :func:`load_policy` besides checkpoint paths."""
    return sorted(BASELINES) + list(PHYSICS_POLICIES) + sorted(SHIPPED_POLICIES)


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
        from maup_mj.physics_bound import PhysicsOraclePolicy

        return PhysicsOraclePolicy()
    path = SHIPPED_POLICIES.get(spec, Path(spec))
    if spec not in SHIPPED_POLICIES and not (path.suffix == ".pt" or path.exists()):
        raise ValueError(
            f"unknown policy {spec!r}; expected one of {policy_names()} or a checkpoint path"
        )
    if not path.is_file():
        raise ValueError(f"policy checkpoint {str(path)!r} does not exist")
    from maup_mj.train.checkpoint import CheckpointPolicy  # training layer, imported on demand

    return CheckpointPolicy(path, config=config)
