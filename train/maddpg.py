"""MAUP = MADDPG (Lowe et al. 2017) as the paper applies it (eqs. 14-17), optionally MATD3.

Each UAV i has a decentralised actor mu_i(o_i) (its own observation only, so it can run on
board) and a centralised critic Q_i(s, a_1, ..., a_M) (global state and every UAV's action,
used only during training). With target networks mu'_i, Q'_i:

* critic (eq. 14-15): minimise (Q_i(s, a) - y_i)^2 with
  y_i = r_i + gamma (1 - terminated_i) Q'_i(s', mu'_1(o'_1), ..., mu'_M(o'_M)).
  A UAV that left the area is *terminated* (no bootstrap); the time limit T only
  *truncates* the episode, so it bootstraps (the slot after T would be worth the same).
* actor (eq. 16): ascend Q_i(s, a_1, ..., mu_i(o_i), ..., a_M), the other agents' actions
  taken from the replay buffer as in Lowe et al.
* targets (eq. 17): theta' <- tau theta + (1 - tau) theta'.

Transitions of a UAV that was no longer flying are masked out of both losses.

Setting ``twin_critics`` / ``policy_delay`` / ``target_policy_noise`` gives MATD3
(Ackermann et al. 2019; TD3 of Fujimoto et al. 2018 per agent): the minimum of two critics
in the target, target-policy smoothing noise, and delayed actor and target updates.

:class:`maup_mj.train.ddpg.DDPG` reuses everything here and changes only what the critic
sees.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from maup_mj.train.buffer import ReplayBatch
from maup_mj.train.networks import Actor, Critic, hard_update, soft_update
from torch import nn


@dataclass(frozen=True)
class LearnerParams:
    """Hyper-parameters of the update step (defaults and their sources: trainer.Args).

    Attributes:
        gamma: Discount factor [-].
        tau: Soft-update rate of the target networks [-].
        actor_lr: Adam learning rate of the actors.
        critic_lr: Adam learning rate of the critics.
        max_grad_norm: Gradient-norm clip per network update; ``None`` disables it.
        twin_critics: Clipped double Q-learning (TD3 / MATD3).
        policy_delay: Critic updates per actor and target update (TD3 uses 2).
        target_policy_noise: Std of the Gaussian noise added to target actions (TD3: 0.2).
        target_noise_clip: Clip of that noise (TD3: 0.5).
        pre_tanh_l2: Weight of the mean squared pre-tanh actor output added to the actor
            loss (MADDPG reference code of Lowe et al.: 1e-3). It keeps the tanh out of deep
            saturation, where its gradient vanishes and a policy that settled on one end
            of an action range (e.g. d = 0 early in training) could not leave it.
    """

    gamma: float = 0.95
    tau: float = 0.01
    actor_lr: float = 1e-4
    critic_lr: float = 1e-4
    max_grad_norm: float | None = 0.5
    twin_critics: bool = False
    policy_delay: int = 1
    target_policy_noise: float = 0.0
    target_noise_clip: float = 0.5
    pre_tanh_l2: float = 1e-3

    def __post_init__(self) -> None:
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma = {self.gamma!r} must lie in [0, 1)")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau = {self.tau!r} must lie in (0, 1]")
        for name in ("actor_lr", "critic_lr"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} = {getattr(self, name)!r} must be > 0")
        if self.max_grad_norm is not None and not self.max_grad_norm > 0.0:
            raise ValueError(f"max_grad_norm = {self.max_grad_norm!r} must be > 0 or None")
        if not isinstance(self.policy_delay, int) or self.policy_delay < 1:
            raise ValueError(f"policy_delay = {self.policy_delay!r} must be an integer >= 1")
        if self.target_policy_noise < 0.0 or self.target_noise_clip < 0.0:
            raise ValueError("target_policy_noise and target_noise_clip must be >= 0")
        if self.pre_tanh_l2 < 0.0:
            raise ValueError(f"pre_tanh_l2 = {self.pre_tanh_l2!r} must be >= 0")


class MADDPG:
    """Actors, critics, their targets and optimisers for M agents (module docstring).

    Args:
        n_agents: Number of UAVs M.
        obs_dim: Observation size of one UAV.
        state_dim: Global state size.
        action_dim: Action size of one UAV (3).
        hidden: Hidden width of the actors (128 MAUP, 16 Tiny MAUP).
        critic_hidden: Hidden width of the critics (training only); ``None`` = ``hidden``.
        params: Update hyper-parameters.
        device: Torch device.
    """

    algo = "maup"
    centralised_critic = True

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        state_dim: int,
        action_dim: int,
        hidden: int,
        critic_hidden: int | None = None,
        params: LearnerParams | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.n_agents = n_agents
        self.obs_dim = obs_dim
        self.state_dim = state_dim
        self.action_dim = action_dim
        self.hidden = hidden
        self.critic_hidden = critic_hidden or hidden
        self.params = params or LearnerParams()
        self.device = torch.device(device)
        self.n_critics = 2 if self.params.twin_critics else 1

        self.actor = Actor(n_agents, obs_dim, action_dim, hidden).to(self.device)
        self.actor_target = Actor(n_agents, obs_dim, action_dim, hidden).to(self.device)
        members = self.n_critics * n_agents
        self.critic = Critic(members, self.critic_input_dim(), self.critic_hidden).to(self.device)
        self.critic_target = Critic(members, self.critic_input_dim(), self.critic_hidden).to(
            self.device
        )
        hard_update(self.actor_target, self.actor)
        hard_update(self.critic_target, self.critic)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=self.params.actor_lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=self.params.critic_lr)
        self.n_updates = 0
        self._eye = torch.eye(n_agents, dtype=torch.bool, device=self.device)[None, :, :, None]

    # ------------------------------------------------------------ what the critic sees
    def critic_input_dim(self) -> int:
        """Centralised critic input: global state and all M actions."""
        return self.state_dim + self.n_agents * self.action_dim

    def critic_features(
        self, obs: torch.Tensor, state: torch.Tensor, joint_actions: torch.Tensor
    ) -> torch.Tensor:
        """Inputs of the M critics, (N, M, critic_input_dim).

        Args:
            obs: (N, M, obs_dim) observations (unused by the centralised critic).
            state: (N, state_dim) global states.
            joint_actions: (N, M, M, action_dim); ``joint_actions[:, i]`` is the joint
                action that critic i evaluates (it differs between critics in the actor
                update, where only agent i's own action comes from its current policy).
        """
        n, m = joint_actions.shape[:2]
        return torch.cat([state[:, None, :].expand(n, m, -1), joint_actions.flatten(2)], dim=-1)

    def _q_values(
        self, critic: Critic, obs: torch.Tensor, state: torch.Tensor, joint_actions: torch.Tensor
    ) -> torch.Tensor:
        """Q values (N, n_critics, M)."""
        features = self.critic_features(obs, state, joint_actions)
        q = critic(features.repeat(1, self.n_critics, 1))
        return q.view(q.shape[0], self.n_critics, self.n_agents)

    # ------------------------------------------------------------ acting
    @torch.no_grad()
    def act(
        self, obs: np.ndarray, noise_std: float = 0.0, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Actions (B, M, action_dim) in [-1, 1] for observations (B, M, obs_dim).

        Exploration adds N(0, noise_std^2) to each of the three action components and
        clips to [-1, 1]. The direction is atan2(a_y, a_x), so this perturbs the heading
        smoothly everywhere (no wrap-around at w = 0 = 2 pi).
        """
        action = self.actor(torch.as_tensor(obs, dtype=torch.float32, device=self.device))
        action = action.cpu().numpy().astype(np.float64)
        if noise_std > 0.0:
            if rng is None:
                raise ValueError("exploration noise needs a random generator (rng)")
            action = action + rng.normal(0.0, noise_std, size=action.shape)
        return np.clip(action, -1.0, 1.0)

    # ------------------------------------------------------------ learning
    def update(self, batch: ReplayBatch) -> dict[str, float]:
        """One critic step and (every ``policy_delay`` calls) one actor and target step.

        Returns:
            Scalars for logging: critic_loss, q_mean, target_mean and, when the actor was
            updated, actor_loss.
        """
        p = self.params
        n, m = batch.actions.shape[:2]
        mask = batch.active
        n_active = mask.sum().clamp(min=1.0)
        target = self.td_targets(batch)

        taken_joint = batch.actions[:, None].expand(n, m, m, -1)
        q = self._q_values(self.critic, batch.obs, batch.state, taken_joint)
        critic_loss = (((q - target[:, None]) ** 2) * mask[:, None]).sum() / n_active
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self._clip(self.critic)
        self.critic_optimizer.step()
        self.n_updates += 1

        metrics = {
            "critic_loss": float(critic_loss.detach()),
            "q_mean": float((q.detach()[:, 0] * mask).sum() / n_active),
            "target_mean": float((target * mask).sum() / n_active),
        }
        if self.n_updates % p.policy_delay == 0:
            pre_tanh = self.actor.pre_tanh(batch.obs)
            policy_actions = torch.tanh(pre_tanh)
            # Critic i sees agent i's action from its current policy, the others' from the buffer.
            joint = torch.where(self._eye, policy_actions[:, None], batch.actions[:, None])
            q_policy = self._q_values(self.critic, batch.obs, batch.state, joint)[:, 0]
            actor_loss = -(q_policy * mask).sum() / n_active
            if p.pre_tanh_l2 > 0.0:
                squared = (pre_tanh**2).mean(dim=-1)
                actor_loss = actor_loss + p.pre_tanh_l2 * (squared * mask).sum() / n_active
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self._clip(self.actor)
            self.actor_optimizer.step()
            soft_update(self.actor_target, self.actor, p.tau)
            soft_update(self.critic_target, self.critic, p.tau)
            metrics["actor_loss"] = float(actor_loss.detach())
        return metrics

    @torch.no_grad()
    def td_targets(self, batch: ReplayBatch) -> torch.Tensor:
        """Critic targets y_i = r_i + gamma (1 - terminated_i) Q'_i(s', mu'(o')), (N, M).

        Truncation (the time limit) does not stop the bootstrap; termination (leaving the
        area) does. With twin critics the minimum of the two target critics is used and the
        target actions get clipped Gaussian smoothing noise (TD3).
        """
        p = self.params
        n, m = batch.actions.shape[:2]
        next_actions = self.actor_target(batch.next_obs)
        if p.target_policy_noise > 0.0:
            noise = (torch.randn_like(next_actions) * p.target_policy_noise).clamp(
                -p.target_noise_clip, p.target_noise_clip
            )
            next_actions = (next_actions + noise).clamp(-1.0, 1.0)
        next_joint = next_actions[:, None].expand(n, m, m, -1)
        next_q = self._q_values(self.critic_target, batch.next_obs, batch.next_state, next_joint)
        return batch.rewards + p.gamma * (1.0 - batch.terminated) * next_q.min(dim=1).values

    def _clip(self, network: nn.Module) -> None:
        if self.params.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(network.parameters(), self.params.max_grad_norm)

    def sync_targets(self) -> None:
        """Copy the online networks into the targets (after loading or pruning)."""
        hard_update(self.actor_target, self.actor)
        hard_update(self.critic_target, self.critic)

    def reset_optimizers(self) -> None:
        """Fresh Adam optimisers over the current parameters (needed after pruning, which
        replaces ``weight`` parameters by ``weight_orig``)."""
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=self.params.actor_lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=self.params.critic_lr)

    # ------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume learning exactly."""
        return {
            "actor": self.actor.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "n_updates": self.n_updates,
        }

    def load_state_dict(self, state: dict[str, Any], *, optimizers: bool = True) -> None:
        """Load :meth:`state_dict` output; ``optimizers=False`` loads only the networks
        (for fine-tuning from another run).

        Raises:
            ValueError: if a network's tensors do not fit this learner's shapes.
        """
        for name in ("actor", "actor_target", "critic", "critic_target"):
            if name not in state:
                raise ValueError(f"learner state lacks {name!r}")
            try:
                getattr(self, name).load_state_dict(state[name])
            except RuntimeError as error:
                raise ValueError(f"learner state {name!r} does not fit: {error}") from None
        if optimizers:
            self.actor_optimizer.load_state_dict(state["actor_optimizer"])
            self.critic_optimizer.load_state_dict(state["critic_optimizer"])
            self.n_updates = int(state.get("n_updates", 0))
