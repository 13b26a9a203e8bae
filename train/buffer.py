"""Experience replay for M agents acting together in B parallel worlds.

One stored transition is one world's slot: every agent's observation, action, reward and
flags, plus the global state, so a sample draws the *same* transitions for all agents (what
MADDPG's centralised critics need). A world in which no UAV was active at the start of the
slot carries no information and is not stored; within a stored transition, ``active`` marks
the agents whose episode was still running (the learner masks the others out).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class ReplayBatch:
    """A sampled minibatch as float32 torch tensors (leading dimension: batch N).

    Attributes:
        obs: (N, M, obs_dim) observations o_t.
        state: (N, state_dim) global states s_t.
        actions: (N, M, action_dim) actions a_t actually taken (with exploration noise).
        rewards: (N, M) rewards r_t (after the trainer's reward scaling).
        next_obs: (N, M, obs_dim) observations o_{t+1}.
        next_state: (N, state_dim) global states s_{t+1}.
        terminated: (N, M) 1.0 where the agent's episode ended for good (left the area):
            no bootstrapping.
        truncated: (N, M) 1.0 where the time limit ended the episode (bootstrapped).
        active: (N, M) 1.0 where the agent was flying at time t (loss mask).
    """

    obs: torch.Tensor
    state: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    next_state: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    active: torch.Tensor


class ReplayBuffer:
    """A ring buffer of multi-agent transitions in NumPy arrays.

    Args:
        capacity: Maximum number of stored world transitions (the oldest are overwritten).
        n_agents: Agents M per world.
        obs_dim: Observation size of one agent.
        state_dim: Global state size.
        action_dim: Action size of one agent.
        rng: Generator used for sampling (seeded by the trainer).
    """

    def __init__(
        self,
        capacity: int,
        n_agents: int,
        obs_dim: int,
        state_dim: int,
        action_dim: int,
        rng: np.random.Generator,
    ) -> None:
        if not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"replay capacity = {capacity!r} must be an integer >= 1")
        self.capacity = capacity
        self.n_agents = n_agents
        self.obs_dim = obs_dim
        self.state_dim = state_dim
        self.action_dim = action_dim
        self.rng = rng
        m = n_agents
        # np.zeros maps untouched pages lazily, so a large capacity costs memory only when used.
        self.obs = np.zeros((capacity, m, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, m, obs_dim), dtype=np.float32)
        self.state = np.zeros((capacity, state_dim), dtype=np.float32)
        self.next_state = np.zeros((capacity, state_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, m, action_dim), dtype=np.float32)
        self.rewards = np.zeros((capacity, m), dtype=np.float32)
        self.terminated = np.zeros((capacity, m), dtype=bool)
        self.truncated = np.zeros((capacity, m), dtype=bool)
        self.active = np.zeros((capacity, m), dtype=bool)
        self.position = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        state: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        next_state: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        active: np.ndarray,
    ) -> int:
        """Store one slot of B worlds (leading dimension B on every argument).

        Args:
            obs: (B, M, obs_dim). state: (B, state_dim). actions: (B, M, action_dim).
            rewards: (B, M). next_obs, next_state: as obs and state, after the slot.
            terminated, truncated: (B, M) bool. active: (B, M) bool, flying before the slot.

        Returns:
            Number of world transitions stored (worlds with at least one active agent).
        """
        active = np.asarray(active, dtype=bool)
        expected = (active.shape[0], self.n_agents)
        if active.ndim != 2 or active.shape != expected:
            raise ValueError(f"active has shape {active.shape}, expected (B, {self.n_agents})")
        keep = np.flatnonzero(active.any(axis=1))
        n = keep.size
        if n == 0:
            return 0
        if n > self.capacity:
            keep = keep[-self.capacity :]
            n = keep.size
        slots = (self.position + np.arange(n)) % self.capacity
        self.obs[slots] = obs[keep]
        self.state[slots] = state[keep]
        self.actions[slots] = actions[keep]
        self.rewards[slots] = rewards[keep]
        self.next_obs[slots] = next_obs[keep]
        self.next_state[slots] = next_state[keep]
        self.terminated[slots] = terminated[keep]
        self.truncated[slots] = truncated[keep]
        self.active[slots] = active[keep]
        self.position = int((self.position + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)
        return n

    def sample(self, batch_size: int, device: torch.device | str = "cpu") -> ReplayBatch:
        """Draw ``batch_size`` transitions uniformly with replacement (same rows for all agents)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        index = self.rng.integers(0, self.size, size=batch_size)

        def tensor(array: np.ndarray) -> torch.Tensor:
            return torch.as_tensor(array[index], dtype=torch.float32, device=device)

        return ReplayBatch(
            obs=tensor(self.obs),
            state=tensor(self.state),
            actions=tensor(self.actions),
            rewards=tensor(self.rewards),
            next_obs=tensor(self.next_obs),
            next_state=tensor(self.next_state),
            terminated=tensor(self.terminated),
            truncated=tensor(self.truncated),
            active=tensor(self.active),
        )
