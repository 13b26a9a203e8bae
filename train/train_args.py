"""The arguments of ``maup-mj train`` (:class:`Args`, with the source of every default)
and the scenario and learner they select.

Defaults the paper gives: learning rate (1e-4, its final choice after Fig. 3; Table II uses
5e-4), soft-update rate 0.01, hidden widths 128 / 64 / 32 / 16. The paper is silent on the
rest; we take them from the MADDPG / DDPG / TD3 literature or from the structure of this
problem, and say which in each field's docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from maup_mj.train.ddpg import LEARNERS
from maup_mj.train.maddpg import MADDPG, LearnerParams

from maup_mj.options import ScenarioOptions
from maup_mj.params import (
    DEFAULT_ROTOR_MODEL,
    DEFAULT_WAYPOINT_MODE,
    ROTOR_MODELS,
    WAYPOINT_MODES,
    MAUPConfig,
)
from maup_mj.task import BACKEND_NAMES

DEFAULT_WORLDS = {"kinematic": 16, "mujoco": 8}
"""Parallel worlds per environment step when ``--worlds`` is not given."""
POSITIVE_INTS = (
    "episodes",
    "hidden",
    "batch_size",
    "buffer_size",
    "updates_per_step",
    "eval_episodes",
)
"""Integer fields of :class:`Args` that must be >= 1."""
NON_NEGATIVE_INTS = ("warmup_episodes", "eval_every", "checkpoint_every")
"""Integer fields of :class:`Args` that must be >= 0 (0 switches the feature off)."""


@dataclass(frozen=True)
class Args(ScenarioOptions):
    """Arguments of ``maup-mj train`` (each field is a ``--flag``; see docstrings); the
    scenario fields (``uavs``, ``speed``, ...) come from :class:`ScenarioOptions`."""

    # ---- experiment
    out: str = "runs/maup"
    """output folder: checkpoints/, train.csv, eval.csv, tensorboard/, args.json"""
    seed: int = 1
    """seed of Python, NumPy, torch and the environments' start positions"""
    algo: str = "maup"
    """'maup' (MADDPG with centralised critics, the paper's method) or 'ddpg' (each UAV alone)"""
    td3: bool = False
    """TD3 modifications (twin critics, target smoothing 0.2/0.5, actor delay 2; Fujimoto et al.
    2018): MATD3 with --algo maup, TD3 with --algo ddpg"""
    backend: str = "kinematic"
    """slot dynamics: 'kinematic' (eq. 5) or 'mujoco' (physics)"""
    rotor_model: str = DEFAULT_ROTOR_MODEL
    """rotor physics of the MuJoCo backend (see docs/physics.md)"""
    waypoint_mode: str = DEFAULT_WAYPOINT_MODE
    """MuJoCo backend: 'stop' flies, then hovers on each waypoint; 'through' arrives at the
    waypoint at the slot end and carries on"""
    threads: int | None = None
    """MuJoCo backend: threads stepping the physics chunks in parallel (default: the cores
    available to the process; results do not depend on it, so a resumed run may change it)"""
    worlds: int | None = None
    """parallel worlds B per environment step (None: 16 kinematic, 8 mujoco)"""
    episodes: int = 2000
    """training episodes, counted per world (one round of B worlds completes B episodes)"""

    # ---- networks (paper)
    hidden: int = 128
    """actor hidden width H of both layers: 128 MAUP; 64 / 32 / 16 Tiny MAUP (paper Table II)"""
    critic_hidden: int | None = None
    """critic hidden width (training only, never deployed); None: max(--hidden, 128). A 16-wide
    critic resolves the few-percent energy differences poorly (Tiny MAUP at V = 15 m/s: 1.076
    vs 1.0003 after 480 episodes with a 128-wide critic)"""

    # ---- update (paper)
    lr: float = 1e-4
    """Adam learning rate of the actors (paper: 1e-4 after Fig. 3; Table II lists 5e-4)"""
    critic_lr: float | None = None
    """Adam learning rate of the critics; None: 10 x --lr, the actor/critic ratio of DDPG
    (Lillicrap et al. 2016: 1e-4 / 1e-3). The paper gives one rate; with the critic at 1e-4
    too, 2,000 episodes are not enough to learn the boundary"""
    tau: float = 0.01
    """soft-update rate of the target networks (paper, Fig. 4)"""

    # ---- update (not in the paper: literature)
    gamma: float = 0.95
    """discount factor (MADDPG, Lowe et al. 2017). Leaving the area is penalised in the slot
    it happens, so a short horizon loses nothing and keeps Q targets well conditioned"""
    batch_size: int = 256
    """minibatch of world transitions per update (CleanRL DDPG/TD3: 256; Lowe et al.: 1024)"""
    buffer_size: int = 1_000_000
    """replay capacity in world transitions (DDPG, Lillicrap et al. 2016: 1e6)"""
    updates_per_step: int = 1
    """gradient updates per environment step of B worlds"""
    overlap_updates: bool = False
    """run each step's updates in a second thread while the physics steps (they then sample
    the buffer one step behind: reproducible, but a different run than without)"""
    max_grad_norm: float | None = 0.5
    """gradient-norm clip of every network update (MADDPG reference code: 0.5); None: off"""
    pre_tanh_l2: float = 1e-3
    """weight of the squared pre-tanh actor output in the actor loss (MADDPG reference code,
    Lowe et al. 2017): keeps tanh from saturating, so a policy that settled on hovering early
    can still learn to fly"""
    reward_offset: float = 1.0
    """subtracted from the reward before learning: the hover reward, so Q values sit near 0"""
    reward_scale: float = 10.0
    """multiplies the offset reward: a few-percent energy difference becomes O(0.1-1)"""

    # ---- exploration (not in the paper)
    warmup_episodes: int = 32
    """episodes (per world) of uniform random actions before learning starts (the
    'learning_starts' of CleanRL); with --init-from the policy acts instead"""
    noise_start: float = 0.5
    """std of the Gaussian noise added to each action component after warm-up (on [-1, 1])"""
    noise_end: float = 0.02
    """std at the end of the annealing"""
    noise_decay_fraction: float = 0.6
    """fraction of the training episodes (after warm-up) over which the std decays linearly"""

    # ---- evaluation, checkpoints, logs
    eval_every: int = 200
    """episodes between deterministic evaluations (noise off); 0: only at the end"""
    eval_episodes: int = 16
    """episodes per evaluation (fixed start positions: seed + 1,000,000)"""
    checkpoint_every: int = 500
    """episodes between writes of checkpoints/last.pt (also written at the end); 0: only at
    the end"""
    save_replay: bool = False
    """also write checkpoints/replay.npz so --resume continues bit-exactly (large file)"""
    init_from: str | None = None
    """checkpoint whose networks initialise this run (e.g. pretrain on kinematic, fine-tune on
    mujoco; new observation fields start with zero weights)"""
    resume: bool = False
    """continue the run in --out from checkpoints/last.pt with all its stored arguments,
    --episodes included; only --out, --episodes, --progress, --tensorboard and --save-replay
    may be given anew (another stored option with a different value is an error)"""
    overwrite: bool = False
    """start afresh in an --out that already holds a run, deleting its checkpoints, logs and
    tensorboard/ (without it, or --resume, an existing run is refused)"""
    torch_threads: int = 1
    """torch CPU threads (1 is reproducible and fastest for these small networks)"""
    progress: bool | None = None
    """show a tqdm progress bar on stderr (default: on when stderr is a terminal and the CI
    environment variable is unset)"""
    tensorboard: bool = True
    """write TensorBoard scalars to <out>/tensorboard"""

    def __post_init__(self) -> None:
        _check_choices(self)
        _check_counts(self)
        _check_ranges(self)
        _check_run_options(self)

    @property
    def backend_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the backend: the physics options on MuJoCo, none otherwise."""
        if self.backend != "mujoco":
            return {}
        return {"rotor_model": self.rotor_model, "waypoint_mode": self.waypoint_mode}

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """:attr:`backend_kwargs` plus the physics threads (on MuJoCo, when given)."""
        if self.backend != "mujoco" or self.threads is None:
            return self.backend_kwargs
        return {**self.backend_kwargs, "threads": self.threads}

    @property
    def critic_width(self) -> int:
        """Critic hidden width actually used."""
        return self.critic_hidden if self.critic_hidden is not None else max(self.hidden, 128)

    @property
    def n_worlds(self) -> int:
        """Parallel worlds B actually used."""
        return self.worlds or DEFAULT_WORLDS[self.backend]

    @property
    def n_rounds(self) -> int:
        """Training rounds of B episodes each: ``episodes`` rounded up to whole rounds."""
        return math.ceil(self.episodes / self.n_worlds)

    def learner_params(self) -> LearnerParams:
        """The update hyper-parameters these arguments select."""
        return LearnerParams(
            gamma=self.gamma,
            tau=self.tau,
            actor_lr=self.lr,
            critic_lr=self.critic_lr if self.critic_lr is not None else 10.0 * self.lr,
            max_grad_norm=self.max_grad_norm,
            twin_critics=self.td3,
            policy_delay=2 if self.td3 else 1,
            target_policy_noise=0.2 if self.td3 else 0.0,
            target_noise_clip=0.5,
            pre_tanh_l2=self.pre_tanh_l2,
        )


# --------------------------------------------------------------------- validation
def _check_choices(args: Args) -> None:
    """Raise ValueError for an algorithm, backend or physics option that does not exist."""
    choices: tuple[tuple[str, Any], ...] = (
        ("algo", sorted(LEARNERS)),
        ("backend", BACKEND_NAMES),
        ("rotor_model", ROTOR_MODELS),
        ("waypoint_mode", WAYPOINT_MODES),
    )
    for name, allowed in choices:
        value = getattr(args, name)
        if value not in allowed:
            raise ValueError(f"{name} = {value!r}; expected one of {allowed}")


def _check_counts(args: Args) -> None:
    """Raise ValueError for a count (episodes, widths, worlds, ...) out of its range."""
    for minimum, names in ((1, POSITIVE_INTS), (0, NON_NEGATIVE_INTS)):
        for name in names:
            value = getattr(args, name)
            if not isinstance(value, int) or value < minimum:
                raise ValueError(f"{name} = {value!r} must be an integer >= {minimum}")
    for name in ("worlds", "threads"):
        value = getattr(args, name)
        if value is not None and (not isinstance(value, int) or value < 1):
            raise ValueError(f"{name} = {value!r} must be an integer >= 1")
    width = args.critic_hidden
    if width is not None and (not isinstance(width, int) or width < 1):
        raise ValueError(f"critic_hidden = {width!r} must be >= 1")


def _check_ranges(args: Args) -> None:
    """Raise ValueError for an exploration, reward or thread setting out of its range."""
    for name in ("noise_start", "noise_end"):
        if not 0.0 <= getattr(args, name) <= 2.0:
            raise ValueError(f"{name} = {getattr(args, name)!r} must lie in [0, 2]")
    if not 0.0 < args.noise_decay_fraction <= 1.0:
        raise ValueError(f"noise_decay_fraction = {args.noise_decay_fraction!r} must lie in (0, 1]")
    if not args.reward_scale > 0.0:
        raise ValueError(f"reward_scale = {args.reward_scale!r} must be > 0")
    if args.torch_threads < 1:
        raise ValueError(f"torch_threads = {args.torch_threads!r} must be >= 1")


def _check_run_options(args: Args) -> None:
    """Raise ValueError for a bad seed or for --resume together with --overwrite."""
    if not isinstance(args.seed, int) or args.seed < 0:
        raise ValueError(f"--seed {args.seed!r}: the seed must be an integer >= 0")
    if args.resume and args.overwrite:
        raise ValueError(
            "--resume and --overwrite exclude each other: --resume continues the run in "
            "--out, --overwrite deletes it"
        )


# --------------------------------------------------------------------- what they select
def make_config(args: Args) -> MAUPConfig:
    """The scenario the arguments describe (shared with the other commands)."""
    return args.to_config()


def make_learner(
    args: Args, n_agents: int, obs_dim: int, state_dim: int, action_dim: int
) -> MADDPG:
    """MADDPG or DDPG learner for the arguments' algorithm and widths."""
    return LEARNERS[args.algo](
        n_agents,
        obs_dim,
        state_dim,
        action_dim,
        hidden=args.hidden,
        critic_hidden=args.critic_width,
        params=args.learner_params(),
    )
