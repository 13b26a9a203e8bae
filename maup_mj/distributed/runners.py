"""The functions that run the built-in trial kinds in a worker process.

A runner takes the trial's options (a dict, every option resolved) and a scratch folder,
writes whatever files it likes into that folder and returns JSON-compatible metrics. This
module imports nothing heavy at the top: a worker imports what its trial kind needs only
(an ``eval`` trial of a baseline never loads torch).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from maup_mj.evaluation import evaluate
from maup_mj.options import ScenarioOptions
from maup_mj.registry import load_policy

FINAL_EVAL_OPTIONS = ("final_episodes", "final_seed", "final_checkpoint", "final_backend")
"""Options of a train trial that set the evaluation after training."""


def eval_config(options: dict[str, Any]) -> Any:
    """The :class:`maup_mj.params.MAUPConfig` of an eval trial's scenario options."""
    return ScenarioOptions.from_values(options).to_config(policy=options["policy"])


def run_eval_trial(options: dict[str, Any], work_dir: Path) -> dict[str, Any]:
    """Evaluate one policy in one scenario.

    Returns:
        The dict of :func:`maup_mj.evaluation.evaluate` (energy_j [J], bound_j [J], ratio,
        out_of_area, per-episode energies, settings, ...).
    """
    config = eval_config(options)
    policy = load_policy(options["policy"], config)
    return evaluate(policy, config, options["backend"], options["episodes"], options["seed"])


def run_train_trial(options: dict[str, Any], work_dir: Path) -> dict[str, Any]:
    """Train with ``options`` in ``work_dir``, then evaluate the chosen checkpoint.

    Returns:
        The evaluation dict of :func:`maup_mj.evaluation.evaluate` (energy_j [J], bound_j
        [J], ratio, out_of_area, ...) plus checkpoint (path in the trial folder),
        train_episodes, train_updates, best_eval_ratio and final_eval_ratio (the last and
        the best in-training evaluation).
    """
    # deferred: imports torch, numba
    from maup_mj.train.checkpoint import CheckpointPolicy
    from maup_mj.train.trainer import Args, train

    options = dict(options)
    final = {name: options.pop(name) for name in FINAL_EVAL_OPTIONS}
    args = Args(**{**options, "out": str(work_dir), "progress": False, "resume": False})
    summary = train(args)
    checkpoint = work_dir / "checkpoints" / f"{final['final_checkpoint']}.pt"
    policy = CheckpointPolicy(checkpoint)
    backend = final["final_backend"] or args.backend
    result = evaluate(
        policy, policy.config, backend, episodes=final["final_episodes"], seed=final["final_seed"]
    )
    result["checkpoint"] = checkpoint.relative_to(work_dir).as_posix()
    result["train_episodes"] = summary["episodes"]
    result["train_updates"] = summary["updates"]
    for name in ("best_eval", "final_eval"):
        result[f"{name}_ratio"] = (summary.get(name) or {}).get("ratio")
    return result
