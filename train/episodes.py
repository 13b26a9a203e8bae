"""The episodes of a training run: one training round (a synchronised episode in each of
B worlds, acting with exploration noise, storing every slot and learning), its seed and
noise level, and the deterministic evaluation of the actors. Pruning's fine-tuning plays
the same rounds.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from maup_mj.train.buffer import ReplayBuffer
from maup_mj.train.checkpoint import ActorPolicy
from maup_mj.train.maddpg import MADDPG

from maup_mj.evaluation import evaluate
from maup_mj.params import MAUPConfig

if TYPE_CHECKING:
    from maup_mj.train.train_args import Args

EVAL_LOG_KEYS = (
    "energy_j",
    "ratio",
    "ratio_per_slot",
    "out_of_area",
    "slots_flown",
    "physics_ratio",
)
"""Values of an evaluation that a training run logs to eval.csv (with the episode); ``ratio``
is against eq. 5's bound, ``physics_ratio`` (MuJoCo only) against the physics bound."""


# --------------------------------------------------------------------- training rounds
def round_seed(seed: int, round_index: int) -> int:
    """Environment seed of training round ``round_index`` (independent streams per round)."""
    return int(np.random.SeedSequence([seed, round_index]).generate_state(1)[0])


def exploration_std(args: Args, episodes_done: int) -> float:
    """Linearly annealed exploration std after warm-up (see the noise_* arguments)."""
    learning = max(args.episodes - args.warmup_episodes, 1)
    progress = (episodes_done - args.warmup_episodes) / (args.noise_decay_fraction * learning)
    progress = min(max(progress, 0.0), 1.0)
    return args.noise_start + (args.noise_end - args.noise_start) * progress


class RoundAbandoned(Exception):
    """A stop was requested in the middle of a training round."""


@dataclass
class RoundStats:
    """What one round (one episode in each of B worlds) produced.

    Attributes:
        energy_j: (B,) energy of all UAVs per world [J].
        returns: (B, M) undiscounted environment return per UAV.
        out_of_area: UAVs that left the area, summed over worlds.
        mean_distance_m: Mean distance flown per active slot [m].
        mean_slots: Mean episode duration per UAV [slots] (shorter if UAVs left the area).
        metrics: Mean of each learner metric over the round's updates.
        updates: Gradient updates performed.
        steps: Environment steps (each flies all B worlds for one slot).
        update_s: Wall time spent in gradient updates (minibatch sampling included) [s];
            in the learner's thread with ``overlap_updates``, beside the physics.
    """

    energy_j: np.ndarray
    returns: np.ndarray
    out_of_area: int
    mean_distance_m: float
    mean_slots: float
    metrics: dict[str, float] = field(default_factory=dict)
    updates: int = 0
    steps: int = 0
    update_s: float = 0.0


def run_round(
    env: Any,
    learner: MADDPG,
    buffer: ReplayBuffer,
    rng: np.random.Generator,
    *,
    seed: int,
    noise_std: float,
    random_actions: bool,
    learn: bool,
    batch_size: int,
    updates_per_step: int,
    reward_offset: float,
    reward_scale: float,
    should_stop: Callable[[], bool] | None = None,
    overlap_updates: bool = False,
) -> RoundStats:
    """Play one synchronised episode in all worlds, storing transitions and learning.

    Args:
        env: A :class:`maup_mj.task.BatchedMAUPEnv`.
        learner: Acts (unless ``random_actions``) and is updated (if ``learn``).
        buffer: Receives every world's slot.
        rng: Exploration noise, random actions and replay sampling.
        seed: Environment reset seed.
        noise_std: Std of the Gaussian action noise.
        random_actions: Uniform random actions in [-1, 1]^3 (warm-up).
        learn: Perform ``updates_per_step`` updates per slot once the buffer holds a batch.
        batch_size: Minibatch size.
        updates_per_step: Updates per slot.
        reward_offset, reward_scale: Reward seen by the learner: (r - offset) * scale.
        should_stop: Polled before each step; True abandons the round.
        overlap_updates: Run each slot's updates in a second thread while the environment
            steps (see :class:`_Updates`).

    Raises:
        RoundAbandoned: ``should_stop()`` returned True.
    """
    obs, state = env.reset(seed=seed)
    shape = (env.n_worlds, env.n_uavs)
    tally = _RoundTally(energy_j=np.zeros(env.n_worlds), returns=np.zeros(shape))
    updates = _Updates(learner, buffer, batch_size, updates_per_step if learn else 0)
    with updates.overlapping(overlap_updates):
        while not env.done:
            if should_stop is not None and should_stop():
                raise RoundAbandoned
            active = env.active
            if random_actions:
                actions = rng.uniform(-1.0, 1.0, size=(*shape, env.action_dim))
            else:
                actions = learner.act(obs, noise_std, rng)
            step = updates.during(lambda actions=actions: env.step(actions))
            next_obs, next_state, reward, terminated, truncated, info = step
            learner_reward = (reward - reward_offset) * reward_scale
            buffer.add(
                obs, state, actions, learner_reward, next_obs, next_state, terminated,
                truncated, active,
            )  # fmt: skip
            tally.add_slot(info, reward, active)
            for metrics in updates.after_slot():
                tally.add_update(metrics)
            obs, state = next_obs, next_state
    return tally.stats(env.n_worlds * env.n_uavs, updates.elapsed_s)


class _Updates:
    """A round's gradient updates, ``per_slot`` per environment step once the buffer holds a
    batch.

    By default they run after each slot's transitions are stored, in series with the physics.
    Overlapped, they run in a second thread while the environment steps the slot (the
    physics kernels and torch both release the GIL), so their minibatches are drawn before
    that slot's transitions are stored: the updates see the buffer one slot behind. The
    actions of the next slot still come from the updated actors, and the buffer's generator
    draws in the same order, so an overlapped run is as reproducible as the default one, but
    not equal to it.
    """

    def __init__(self, learner: MADDPG, buffer: ReplayBuffer, batch_size: int, per_slot: int):
        self.learner, self.buffer = learner, buffer
        self.batch_size, self.per_slot = batch_size, per_slot
        self._pool: ThreadPoolExecutor | None = None
        self._done: list[dict[str, float]] = []
        self.elapsed_s = 0.0
        """Wall time spent sampling minibatches and updating so far [s]."""

    @contextmanager
    def overlapping(self, overlap: bool) -> Iterator[None]:
        """Overlap the updates with the environment steps inside the block (if ``overlap``)."""
        if overlap and self.per_slot > 0:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="maup-mj-learner")
        try:
            yield
        finally:
            if self._pool is not None:
                self._pool.shutdown()
                self._pool = None

    def during(self, step: Callable[[], Any]) -> Any:
        """``step()``; overlapped, this slot's updates run meanwhile (both finish first)."""
        if self._pool is None:
            return step()
        pending = self._pool.submit(self._update, self._batches())
        try:
            return step()
        finally:
            self._done = pending.result()

    def after_slot(self) -> list[dict[str, float]]:
        """The metrics of this slot's updates, running them now unless they overlapped."""
        if self._pool is not None:
            done, self._done = self._done, []
            return done
        return self._update(self._batches())

    def _update(self, batches: list[Any]) -> list[dict[str, float]]:
        """One update per minibatch, timed into :attr:`elapsed_s`; their metrics."""
        if not batches:
            return []
        started = time.perf_counter()
        metrics = [self.learner.update(batch) for batch in batches]
        self.elapsed_s += time.perf_counter() - started
        return metrics

    def _batches(self) -> list[Any]:
        """This slot's minibatches: ``per_slot`` of them once the buffer holds a batch."""
        if self.per_slot == 0 or len(self.buffer) < self.batch_size:
            return []
        started = time.perf_counter()
        batches = [self.buffer.sample(self.batch_size) for _ in range(self.per_slot)]
        self.elapsed_s += time.perf_counter() - started
        return batches


@dataclass
class _RoundTally:
    """Running sums of a round, turned into :class:`RoundStats` at its end."""

    energy_j: np.ndarray
    returns: np.ndarray
    distance_m: float = 0.0
    active_slots: int = 0
    out_of_area: int = 0
    metric_sums: dict[str, float] = field(default_factory=dict)
    metric_counts: dict[str, int] = field(default_factory=dict)
    updates: int = 0
    steps: int = 0

    def add_slot(self, info: dict[str, Any], reward: np.ndarray, active: np.ndarray) -> None:
        """Add one environment step: its energy, rewards, distances and departures."""
        self.steps += 1
        self.energy_j += info["energy_j"].sum(axis=1)
        self.returns += np.where(active, reward, 0.0)
        self.distance_m += float(info["distance_m"][active].sum())
        self.active_slots += int(active.sum())
        self.out_of_area += int(info["out_of_area"].sum())

    def add_update(self, metrics: dict[str, float]) -> None:
        """Add the metrics of one gradient update."""
        for key, value in metrics.items():
            self.metric_sums[key] = self.metric_sums.get(key, 0.0) + value
            self.metric_counts[key] = self.metric_counts.get(key, 0) + 1
        self.updates += 1

    def stats(self, uav_episodes: int, update_s: float) -> RoundStats:
        """The round's statistics; ``uav_episodes`` = worlds x UAVs, ``update_s`` the time
        its updates took [s]."""
        return RoundStats(
            energy_j=self.energy_j,
            returns=self.returns,
            out_of_area=self.out_of_area,
            mean_distance_m=self.distance_m / max(self.active_slots, 1),
            mean_slots=self.active_slots / uav_episodes,
            metrics={
                key: self.metric_sums[key] / self.metric_counts[key] for key in self.metric_sums
            },
            updates=self.updates,
            steps=self.steps,
            update_s=update_s,
        )


# --------------------------------------------------------------------- evaluation
def evaluate_actor(
    learner: MADDPG,
    config: MAUPConfig,
    backend: str,
    episodes: int,
    seed: int,
    name: str,
    backend_kwargs: dict[str, Any] | None = None,
    *,
    progress: bool | None = False,
) -> dict[str, Any]:
    """Deterministic evaluation (noise off) with :func:`maup_mj.evaluation.evaluate`
    (``progress``: its progress bar; None: when stderr is a terminal and CI is unset)."""
    return evaluate(
        ActorPolicy(learner.actor, name=name),
        config,
        backend,
        episodes=episodes,
        seed=seed,
        backend_kwargs=backend_kwargs,
        progress=progress,
    )


def eval_seed(seed: int) -> int:
    """Start-position seed of every evaluation of a run (the same for all of them)."""
    return seed + 1_000_000


def evaluation_record(result: dict[str, Any], episodes: int) -> dict[str, Any]:
    """The :data:`EVAL_LOG_KEYS` of an evaluation ``result``, and the training episode."""
    record = {key: result[key] for key in EVAL_LOG_KEYS if key in result}
    record["episode"] = episodes
    return record


def improves_on(record: dict[str, Any], best: dict[str, Any] | None) -> bool:
    """Whether an evaluation beats the best so far: fewer UAVs out of the area first, then
    more slots flown (among policies that lose UAVs, leaving early spends less energy, so
    the ratio alone would favour it), then the lower energy ratio."""
    if best is None:
        return True
    # A best stored before slots_flown was logged is compared without it.
    with_slots = "slots_flown" in record and "slots_flown" in best
    return _rank(record, with_slots) < _rank(best, with_slots)


def _rank(record: dict[str, Any], with_slots: bool) -> tuple[float, float, float]:
    slots = -float(record["slots_flown"]) if with_slots else 0.0
    return (record["out_of_area"], slots, record["ratio"])
