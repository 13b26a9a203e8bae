"""Compute presets of ``maup-mj reproduce`` and the paper's numbers they are measured against.

A :class:`Budget` says how many episodes, seeds and settings every experiment gets;
:data:`BUDGETS` holds the presets ``quick`` (tests), ``default`` and ``paper``.
"""

from __future__ import annotations

from dataclasses import dataclass

from maup_mj.params import ScenarioParams
from maup_mj.task import BACKEND_NAMES

BASE_SCENARIO = ScenarioParams()
"""The paper's base setting (M UAVs, speed V): every sweep of a budget includes it."""
BACKEND_CHOICES = (*BACKEND_NAMES, "both")
"""Values of ``--backend``."""
PAPER_STABLE_EPISODES = {128: 9000, 64: 11000, 32: 15000, 16: 20000}
"""Table II of the paper: episodes to a stable reward per hidden width."""


@dataclass(frozen=True)
class Budget:
    """How much compute each experiment gets.

    Attributes:
        name: Preset name.
        description: One line for the help text and the report.
        episodes: Training episodes of each kinematic run (per world).
        seeds: Training seeds of Figs. 3-5, the DDPG base run and Table II.
        sweep_seeds: Training seeds of the Figs. 6 / 8 runs away from the base setting.
        worlds: Parallel worlds B of the kinematic training runs.
        warmup_episodes: Episodes of uniform random actions before learning starts.
        eval_every: Episodes between in-training deterministic evaluations.
        eval_episodes: Episodes per in-training evaluation.
        slots: Slots per episode T of the base scenario.
        learning_rates: Fig. 3 actor learning rates.
        soft_updates: Fig. 4 soft-update rates.
        base_lr: Learning rate of every run that does not sweep it (paper: 1e-4).
        width_lr: Learning rate of the Table II runs (paper: 5e-4).
        widths: Table II hidden widths trained.
        width_episodes: Training episodes per width; widths missing here use ``episodes``.
        uav_counts: Fig. 6 numbers of UAVs.
        slot_counts: Fig. 7 numbers of slots.
        speeds: Fig. 8 flight speeds [m/s].
        final_episodes: Episodes of each kinematic final evaluation.
        train_final_episodes: Episodes of the kinematic evaluation each train trial ends with.
        mujoco_episodes: Episodes of each MuJoCo evaluation.
        physics_episodes: Episodes of each training run on MuJoCo (0: none).
        physics_learning_rates: Fig. 3 learning rates trained on MuJoCo (a subset of
            ``learning_rates``: each physics run costs about 30 times a kinematic one).
        physics_worlds: Parallel worlds of the MuJoCo training runs.
        physics_eval_every: Episodes between their in-training evaluations.
        physics_eval_episodes: Episodes per in-training evaluation on MuJoCo.
    """

    name: str
    description: str
    episodes: int
    seeds: tuple[int, ...]
    sweep_seeds: tuple[int, ...]
    worlds: int = 16
    warmup_episodes: int = 32
    eval_every: int = 32
    eval_episodes: int = 16
    slots: int = BASE_SCENARIO.n_slots
    learning_rates: tuple[float, ...] = (1e-4, 2e-4, 5e-4, 1e-3)
    soft_updates: tuple[float, ...] = (0.01, 0.1)
    base_lr: float = 1e-4
    width_lr: float = 5e-4
    widths: tuple[int, ...] = (128, 16)
    width_episodes: tuple[tuple[int, int], ...] = ()
    uav_counts: tuple[int, ...] = (1, 2, 3, 4, 5)
    slot_counts: tuple[int, ...] = (100, 125, 150, 175, 200)
    speeds: tuple[float, ...] = (10.0, 15.0, 20.0, 25.0, 30.0)
    final_episodes: int = 100
    train_final_episodes: int = 16
    mujoco_episodes: int = 4
    physics_episodes: int = 120
    physics_learning_rates: tuple[float, ...] = (1e-4, 1e-3)
    physics_worlds: int = 8
    physics_eval_every: int = 40
    physics_eval_episodes: int = 4

    def __post_init__(self) -> None:
        for name in ("episodes", "worlds", "eval_episodes", "slots", "final_episodes"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"budget {self.name!r}: {name} = {value!r} must be >= 1")
        if not set(self.physics_learning_rates) <= set(self.learning_rates):
            raise ValueError(
                f"budget {self.name!r}: physics_learning_rates {self.physics_learning_rates} "
                f"must be among learning_rates {self.learning_rates}"
            )
        if not self.seeds or not self.sweep_seeds:
            raise ValueError(f"budget {self.name!r}: seeds and sweep_seeds must not be empty")
        if (
            BASE_SCENARIO.n_uavs not in self.uav_counts
            or BASE_SCENARIO.speed_mps not in self.speeds
        ):
            raise ValueError(
                f"budget {self.name!r}: uav_counts {self.uav_counts} and speeds {self.speeds} "
                f"must include the base setting M = {BASE_SCENARIO.n_uavs}, "
                f"V = {BASE_SCENARIO.speed_mps} m/s"
            )
        if self.slots not in self.slot_counts:
            raise ValueError(
                f"budget {self.name!r}: slot_counts {self.slot_counts} must include "
                f"slots = {self.slots}"
            )

    def episodes_for_width(self, width: int) -> int:
        """Training episodes of the Table II run of hidden width ``width``."""
        return dict(self.width_episodes).get(width, self.episodes)


BUDGETS: dict[str, Budget] = {
    "quick": Budget(
        name="quick",
        description="tests only: a few episodes of 10 slots, numbers are not meaningful",
        episodes=32,
        seeds=(1,),
        sweep_seeds=(1,),
        worlds=8,
        warmup_episodes=8,
        eval_every=16,
        eval_episodes=4,
        slots=10,
        learning_rates=(1e-4, 1e-3),
        width_lr=1e-4,
        uav_counts=(1, 2),
        slot_counts=(5, 10),
        speeds=(10.0, 20.0),
        final_episodes=8,
        train_final_episodes=4,
        mujoco_episodes=2,
        physics_episodes=4,
        physics_learning_rates=(1e-4,),
        physics_worlds=4,
        physics_eval_every=4,
        physics_eval_episodes=2,
    ),
    "default": Budget(
        name="default",
        description="384 episodes per run, B = 16, 2 seeds: 39 CPU-minutes (about 20 min on 2 "
        "free cores); with --backend both also 6 MuJoCo trainings of 120 episodes",
        episodes=384,
        seeds=(1, 2),
        sweep_seeds=(1,),
    ),
    "paper": Budget(
        name="paper",
        description="the paper's episode counts (Table II), 3 seeds: for a cluster (--executor ray)",
        episodes=9000,
        seeds=(1, 2, 3),
        sweep_seeds=(1, 2, 3),
        eval_every=250,
        widths=(128, 64, 32, 16),
        width_episodes=tuple(PAPER_STABLE_EPISODES.items()),
        mujoco_episodes=16,
        physics_episodes=2000,
        physics_learning_rates=(1e-4, 2e-4, 5e-4, 1e-3),
        physics_eval_every=100,
        physics_eval_episodes=8,
    ),
}
"""Budget presets by name (``--budget``; ``--quick`` is ``--budget quick``)."""


def get_budget(name: str) -> Budget:
    """The preset ``name``.

    Raises:
        ValueError: naming the unknown preset and the valid ones.
    """
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r}; expected one of {sorted(BUDGETS)}")
    return BUDGETS[name]


def selected_backends(backend: str) -> tuple[str, ...]:
    """Backends whose figures are written for ``--backend`` (kinematic, mujoco or both).

    Raises:
        ValueError: for another value.
    """
    if backend not in BACKEND_CHOICES:
        raise ValueError(f"backend = {backend!r}; expected one of {list(BACKEND_CHOICES)}")
    return ("kinematic", "mujoco") if backend == "both" else (backend,)
