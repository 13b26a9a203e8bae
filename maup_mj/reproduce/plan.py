"""Which trials ``maup-mj reproduce`` runs, and which figure each one serves.

Stage 1 (:func:`training_plan`) trains on the kinematic backend; stage 2
(:func:`evaluation_plan`) trains on MuJoCo from random initialisation
(:func:`physics_trainings`) and evaluates the stage-1 policies and the baselines in every
setting of Figs. 6-8. A trial that serves several figures (the base setting serves Figs. 3,
4, 6 and 8) runs once: :class:`Plan` deduplicates by trial key and keeps every
:class:`Role`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from maup_mj.reproduce.budgets import BASE_SCENARIO, Budget

TRAINED = ("maup", "ddpg")
"""Learned policies in Figs. 6-8 (trained with ``--algo``)."""
BASELINE_POLICIES = ("random", "hover", "oracle")
"""Baselines evaluated in every setting of Figs. 6-8."""
EVAL_SEED = 0
"""Start-position seed of every final evaluation (common random numbers across policies)."""
FIGURE_AXES: dict[str, tuple[str, str]] = {
    "fig6": ("uavs", "number of UAVs M"),
    "fig7": ("slots", "number of slots T"),
    "fig8": ("speed", "flight speed V [m/s]"),
}
"""Figs. 6-8: the scenario option each one sweeps and its axis label."""

TRAIN_LABELS = ("algo", "lr", "tau", "hidden", "uavs", "speed", "seed")
"""Options named in the id of a kinematic training trial."""
EVAL_LABELS = ("policy", "backend", "uavs", "slots", "speed")
"""Options named in the id of an evaluation trial."""
PHYSICS_LABELS = ("backend", "algo", "lr", "tau", "hidden", "seed")
"""Options named in the id of a training trial on MuJoCo."""

Run = tuple["Role", dict[str, Any]]
"""A trial to plan: its role and the options that differ from the budget's defaults."""
CheckpointKey = tuple[str, Any, str, int]
"""(figure, setting, policy, seed) of a stage-1 role."""


@dataclass(frozen=True)
class Role:
    """What one trial is for: a figure, a setting of it, a policy and a seed.

    Attributes:
        figure: "fig3", "fig4", "fig5", "table2", "ddpg", "fig6", "fig7", "fig8", or one
            of the physics trainings "physics-fig3", "physics-fig4", "physics-ddpg",
            "physics-table2".
        setting: The x value or the curve label (e.g. "lr=0.0001", 3, 20.0).
        policy: "maup", "ddpg" or a baseline name.
        seed: Training seed (None for baselines).
        backend: Backend of the evaluation ("kinematic" for trainings).
    """

    figure: str
    setting: Any
    policy: str
    seed: int | None
    backend: str = "kinematic"


@dataclass
class Plan:
    """Trials of one stage, deduplicated by key, with the roles each one plays."""

    trials: dict[str, Any] = field(default_factory=dict)
    roles: dict[str, list[Role]] = field(default_factory=dict)

    def add(self, trial: Any, role: Role) -> None:
        """Add ``trial`` (a :class:`maup_mj.distributed.Trial`) for ``role``."""
        self.trials.setdefault(trial.key, trial)
        self.roles.setdefault(trial.key, []).append(role)

    def reorder(self, key: Any) -> None:
        """Sort the trials by ``key(trial)`` (stable: equal keys keep their order)."""
        order = sorted(self.trials, key=lambda name: key(self.trials[name]))
        self.trials = {name: self.trials[name] for name in order}


def _train_options(budget: Budget, **overrides: Any) -> dict[str, Any]:
    """Options of a kinematic training trial of ``budget``, with ``overrides`` applied."""
    options: dict[str, Any] = {
        "algo": "maup",
        "episodes": budget.episodes,
        "worlds": budget.worlds,
        "warmup_episodes": budget.warmup_episodes,
        "eval_every": budget.eval_every,
        "eval_episodes": budget.eval_episodes,
        "checkpoint_every": 0,
        "tensorboard": False,
        "final_episodes": budget.train_final_episodes,
        "slots": budget.slots,
        "lr": budget.base_lr,
        "tau": 0.01,
    }
    options.update(overrides)
    return options


# --------------------------------------------------------------------- stage 1
def _base_setting_runs(budget: Budget) -> Iterator[Run]:
    """Figs. 3 / 4, the DDPG base run and Table II, for every seed."""
    for seed in budget.seeds:
        for lr in budget.learning_rates:
            yield Role("fig3", f"lr={lr:g}", "maup", seed), {"lr": lr, "seed": seed}
        for tau in budget.soft_updates:
            yield Role("fig4", f"tau={tau:g}", "maup", seed), {"tau": tau, "seed": seed}
        yield (
            Role("ddpg", f"ddpg lr={budget.base_lr:g}", "ddpg", seed),
            {"algo": "ddpg", "seed": seed},
        )
        for width in budget.widths:
            episodes = budget.episodes_for_width(width)
            options = {"lr": budget.width_lr, "hidden": width, "seed": seed, "episodes": episodes}
            yield Role("table2", width, "maup", seed), options


def _sweep_seeds(budget: Budget, at_base: bool) -> tuple[int, ...]:
    """Seeds of a Fig. 6 / 8 run: all at the base setting, the sweep seeds elsewhere."""
    return budget.seeds if at_base else budget.sweep_seeds


def _sweep_runs(budget: Budget) -> Iterator[Run]:
    """MAUP and DDPG at every number of UAVs (Fig. 6) and speed (Fig. 8)."""
    for algo in TRAINED:
        for uavs in budget.uav_counts:
            for seed in _sweep_seeds(budget, uavs == BASE_SCENARIO.n_uavs):
                yield Role("fig6", uavs, algo, seed), {"algo": algo, "uavs": uavs, "seed": seed}
        for speed in map(float, budget.speeds):
            for seed in _sweep_seeds(budget, speed == BASE_SCENARIO.speed_mps):
                yield Role("fig8", speed, algo, seed), {"algo": algo, "speed": speed, "seed": seed}


def training_plan(budget: Budget) -> Plan:
    """Stage 1: every kinematic training run, each with the figures it serves."""
    # deferred: imports torch, numba
    from maup_mj.distributed import make_trial

    plan = Plan()
    for runs in (_base_setting_runs(budget), _sweep_runs(budget)):
        for role, options in runs:
            trial = make_trial("train", _train_options(budget, **options), label_keys=TRAIN_LABELS)
            plan.add(trial, role)
    # Longest first (cost grows with the UAVs and the episodes), so the pool drains evenly.
    plan.reorder(lambda trial: -trial.options["uavs"] * trial.options["episodes"])
    return plan


# --------------------------------------------------------------------- stage 2
def physics_trainings(budget: Budget) -> list[tuple[Role, dict[str, Any]]]:
    """The training runs on MuJoCo from random initialisation (first seed of the budget):
    the budget's physics learning rates (Fig. 3), every Fig. 4 soft-update rate, the DDPG
    base run and the Table II widths, with the kinematic runs' settings and the budget's
    physics episodes."""
    seed = budget.seeds[0]
    physics = {
        "backend": "mujoco",
        "episodes": budget.physics_episodes,
        "worlds": budget.physics_worlds,
        "eval_every": budget.physics_eval_every,
        "eval_episodes": budget.physics_eval_episodes,
        "final_episodes": budget.mujoco_episodes,
        "seed": seed,
    }
    runs: list[Run] = [
        (Role("physics-fig3", f"lr={lr:g}", "maup", seed, "mujoco"), {"lr": lr})
        for lr in budget.physics_learning_rates
    ]
    runs += [
        (Role("physics-fig4", f"tau={tau:g}", "maup", seed, "mujoco"), {"tau": tau})
        for tau in budget.soft_updates
    ]
    ddpg = Role("physics-ddpg", f"ddpg lr={budget.base_lr:g}", "ddpg", seed, "mujoco")
    runs.append((ddpg, {"algo": "ddpg"}))
    runs += [
        (
            Role("physics-table2", width, "maup", seed, "mujoco"),
            {"lr": budget.width_lr, "hidden": width},
        )
        for width in budget.widths
    ]
    return [(role, _train_options(budget, **{**physics, **extra})) for role, extra in runs]


def _checkpoints(stage1: Plan, results: Mapping[str, Any]) -> dict[CheckpointKey, str]:
    """Best checkpoint path of every successful stage-1 role."""
    checkpoints: dict[CheckpointKey, str] = {}
    for key, roles in stage1.roles.items():
        result = results[key]
        if not result.ok:
            continue
        path = str(Path(result.folder) / "checkpoints" / "best.pt")
        for role in roles:
            checkpoints[(role.figure, role.setting, role.policy, role.seed)] = path
    return checkpoints


def _swept_values(budget: Budget, figure: str) -> list[Any]:
    """Values of the scenario option swept by ``figure`` (speeds as floats)."""
    values = {"fig6": budget.uav_counts, "fig7": budget.slot_counts, "fig8": budget.speeds}
    convert = float if FIGURE_AXES[figure][0] == "speed" else int
    return [convert(value) for value in values[figure]]


def _trained_in(figure: str, value: Any) -> tuple[str, Any]:
    """(figure, setting) of the stage-1 runs whose policies ``figure`` evaluates at ``value``.

    Fig. 7 (number of slots) evaluates the policies trained with the base number of UAVs.
    """
    if figure == "fig7":
        return "fig6", BASE_SCENARIO.n_uavs
    return figure, value


def _trained_checkpoints(
    ordered: Sequence[tuple[CheckpointKey, str]], trained: tuple[str, Any], algo: str
) -> list[tuple[int, str]]:
    """(seed, checkpoint) of the ``algo`` policies trained in ``trained`` (figure, setting)."""
    return [(key[3], path) for key, path in ordered if key[:3] == (*trained, algo)]


def _policy_evaluations(
    budget: Budget, checkpoints: Mapping[CheckpointKey, str], backends: Sequence[str]
) -> Iterator[tuple[Role, str, dict[str, Any]]]:
    """(role, policy, scenario option) of every evaluation of Figs. 6-8 on ``backends``."""
    ordered = sorted(checkpoints.items(), key=lambda item: str(item[0]))
    for figure, (option, _) in FIGURE_AXES.items():
        for value in _swept_values(budget, figure):
            trained = _trained_in(figure, value)
            scenario = {option: value}
            for backend in backends:
                for algo in TRAINED:
                    for seed, path in _trained_checkpoints(ordered, trained, algo):
                        yield Role(figure, value, algo, seed, backend), path, scenario
                for baseline in BASELINE_POLICIES:
                    yield Role(figure, value, baseline, None, backend), baseline, scenario


def _eval_options(
    budget: Budget, role: Role, policy: str, scenario: dict[str, Any]
) -> dict[str, Any]:
    """Options of the evaluation trial of ``policy`` for ``role``."""
    kinematic = role.backend == "kinematic"
    return {
        "policy": policy,
        "backend": role.backend,
        "episodes": budget.final_episodes if kinematic else budget.mujoco_episodes,
        "seed": EVAL_SEED,
        "slots": budget.slots,
        **scenario,
    }


def evaluation_plan(
    budget: Budget, stage1: Plan, results: dict[str, Any], backends: Sequence[str]
) -> Plan:
    """Stage 2: the trainings on MuJoCo and the evaluations of Figs. 6-8.

    Args:
        budget: The budget.
        stage1: The training plan.
        results: Trial key -> :class:`maup_mj.distributed.TrialResult` of stage 1.
        backends: Backends whose figures are wanted; kinematic evaluations always run (they
            are cheap and give the MuJoCo figures their kinematic reference).
    """
    from maup_mj.distributed import make_trial

    plan = Plan()
    physics = "mujoco" in backends
    eval_backends = ["kinematic", "mujoco"] if physics else ["kinematic"]
    checkpoints = _checkpoints(stage1, results)
    for role, policy, scenario in _policy_evaluations(budget, checkpoints, eval_backends):
        options = _eval_options(budget, role, policy, scenario)
        plan.add(make_trial("eval", options, label_keys=EVAL_LABELS), role)
    if physics and budget.physics_episodes > 0:
        for role, options in physics_trainings(budget):
            plan.add(make_trial("train", options, label_keys=PHYSICS_LABELS), role)
    # Physics trainings (long) first, then MuJoCo evaluations, then the cheap kinematic ones.
    plan.reorder(lambda trial: (trial.kind != "train", trial.options["backend"] != "mujoco"))
    return plan
