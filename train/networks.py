"""Actor and critic networks, one independent network per agent, evaluated together.

The paper's networks (MAUP and Tiny MAUP) are two-layer MLPs: two hidden layers of H
neurons (H = 128 for MAUP, 64 / 32 / 16 for the Tiny MAUP variants of Table II) with ReLU,
and a tanh output for the actor so actions lie in [-1, 1]^3 (:mod:`maup_mj.actions`).

Every UAV owns its actor and critic (no parameter sharing). Instead of a Python loop over
agents, the M networks of one role are stored as one *ensemble*: each layer holds a weight
of shape (M, out, in) and maps inputs (..., M, in) to (..., M, out) with one batched matrix
product. :meth:`Actor.member` extracts one agent's actor as a plain ``nn.Sequential`` of
``nn.Linear`` layers for export.
"""

from __future__ import annotations

import math

import torch
from torch import nn

PAPER_HIDDEN_WIDTHS = (128, 64, 32, 16)
"""Hidden widths of Table II of the paper: MAUP (128) and the Tiny MAUP variants."""


class EnsembleLinear(nn.Module):
    """``n_members`` independent affine maps, (..., n_members, in) -> (..., n_members, out).

    Initialised like ``nn.Linear`` (uniform in +-1/sqrt(in) for weights and biases), each
    member independently.

    Args:
        n_members: Number of independent layers (agents, or agents x twin critics).
        in_features: Input width.
        out_features: Output width.
    """

    def __init__(self, n_members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        for name, value in (
            ("n_members", n_members),
            ("in_features", in_features),
            ("out_features", out_features),
        ):
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} = {value!r} must be an integer >= 1")
        self.n_members = n_members
        self.in_features = in_features
        self.out_features = out_features
        self.weight = nn.Parameter(torch.empty(n_members, out_features, in_features))
        self.bias = nn.Parameter(torch.empty(n_members, out_features))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """nn.Linear's default: kaiming_uniform(a=sqrt(5)) == U(+-1/sqrt(in)), bias alike."""
        bound = 1.0 / math.sqrt(self.in_features)
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.einsum("...mi,moi->...mo", x, self.weight) + self.bias

    def member(self, index: int) -> nn.Linear:
        """A detached ``nn.Linear`` copy of member ``index``."""
        layer = nn.Linear(self.in_features, self.out_features)
        with torch.no_grad():
            layer.weight.copy_(self.weight[index])
            layer.bias.copy_(self.bias[index])
        return layer

    def extra_repr(self) -> str:
        return f"n_members={self.n_members}, in_features={self.in_features}, out_features={self.out_features}"


class Actor(nn.Module):
    """Deterministic policies mu_i(o_i) of M agents: obs (..., M, obs_dim) -> (..., M, act_dim).

    Args:
        n_agents: Number of agents M (one independent MLP each).
        obs_dim: Observation size of one agent.
        action_dim: Action size of one agent (3, see :mod:`maup_mj.actions`).
        hidden: Width of both hidden layers (128 MAUP, 16 Tiny MAUP).
    """

    def __init__(self, n_agents: int, obs_dim: int, action_dim: int, hidden: int) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.obs_dim = obs_dim
        self.action_dim = action_dim
        self.hidden = hidden
        self.fc1 = EnsembleLinear(n_agents, obs_dim, hidden)
        self.fc2 = EnsembleLinear(n_agents, hidden, hidden)
        self.fc_mu = EnsembleLinear(n_agents, hidden, action_dim)

    def pre_tanh(self, obs: torch.Tensor) -> torch.Tensor:
        """Output-layer activations before the tanh squashing, (..., M, act_dim)."""
        x = torch.relu(self.fc1(obs))
        x = torch.relu(self.fc2(x))
        return self.fc_mu(x)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.pre_tanh(obs))

    def layers(self) -> list[EnsembleLinear]:
        """The affine layers in evaluation order."""
        return [self.fc1, self.fc2, self.fc_mu]

    def member(self, index: int) -> nn.Sequential:
        """Agent ``index``'s actor as a plain ``nn.Sequential`` (Linear, ReLU, ..., Tanh)."""
        if not 0 <= index < self.n_agents:
            raise ValueError(f"agent index {index!r} outside [0, {self.n_agents - 1}]")
        return nn.Sequential(
            self.fc1.member(index),
            nn.ReLU(),
            self.fc2.member(index),
            nn.ReLU(),
            self.fc_mu.member(index),
            nn.Tanh(),
        )


class Critic(nn.Module):
    """Action values Q_k(x_k) of ``n_members`` critics: (..., n_members, in) -> (..., n_members).

    What x_k holds is the algorithm's choice: the global state and all actions for MADDPG's
    centralised critic, one agent's observation and action for DDPG.

    Args:
        n_members: Number of critics (agents, times two for twin critics).
        input_dim: Input size of one critic.
        hidden: Width of both hidden layers.
    """

    def __init__(self, n_members: int, input_dim: int, hidden: int) -> None:
        super().__init__()
        self.n_members = n_members
        self.input_dim = input_dim
        self.hidden = hidden
        self.fc1 = EnsembleLinear(n_members, input_dim, hidden)
        self.fc2 = EnsembleLinear(n_members, hidden, hidden)
        self.fc_q = EnsembleLinear(n_members, hidden, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = torch.relu(self.fc1(x))
        x = torch.relu(self.fc2(x))
        return self.fc_q(x).squeeze(-1)


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging theta' <- tau theta + (1 - tau) theta' (eq. 17 of the paper)."""
    with torch.no_grad():
        for target_param, param in zip(target.parameters(), source.parameters(), strict=True):
            target_param.lerp_(param, tau)


def hard_update(target: nn.Module, source: nn.Module) -> None:
    """Copy ``source``'s parameters into ``target``."""
    with torch.no_grad():
        for target_param, param in zip(target.parameters(), source.parameters(), strict=True):
            target_param.copy_(param)
