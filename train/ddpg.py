"""DDPG baseline (Lillicrap et al. 2016): every UAV learns alone from its own observation.

The paper compares MAUP with DDPG applied independently to each UAV. The only difference
to :class:`~maup_mj.train.maddpg.MADDPG` is what the critic sees: Q_i(o_i, a_i) instead of
Q_i(s, a_1, ..., a_M). Targets, losses, masking, soft updates and the optional TD3
modifications are inherited unchanged.
"""

from __future__ import annotations

import torch
from maup_mj.train.maddpg import MADDPG


class DDPG(MADDPG):
    """Independent DDPG learners, one per UAV (see module docstring)."""

    algo = "ddpg"
    centralised_critic = False

    def critic_input_dim(self) -> int:
        """Decentralised critic input: the agent's own observation and action."""
        return self.obs_dim + self.action_dim

    def critic_features(
        self, obs: torch.Tensor, state: torch.Tensor, joint_actions: torch.Tensor
    ) -> torch.Tensor:
        """(N, M, obs_dim + action_dim): agent i's observation and its own action, the
        diagonal ``joint_actions[:, i, i]``."""
        agents = torch.arange(self.n_agents, device=joint_actions.device)
        own_actions = joint_actions[:, agents, agents]
        return torch.cat([obs, own_actions], dim=-1)


LEARNERS: dict[str, type[MADDPG]] = {"maup": MADDPG, "ddpg": DDPG}
"""Learner class by the trainer's ``--algo`` name."""
