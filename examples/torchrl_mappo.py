"""MAPPO with TorchRL on the PettingZoo MAUP env: decentralised actors with shared
parameters, a centralised critic over all UAVs' observations (the torchrl multi-agent PPO
recipe).

``done_agents="keep"`` keeps every UAV in ``agents`` until the episode ends (a UAV that left
the area gets zero observations and reward), so TorchRL's ``PettingZooWrapper`` sees a fixed
group ``uav`` of M agents and needs no action masks.

Run: ``python examples/torchrl_mappo.py --iterations 50 --frames 1000`` (the defaults are a
smoke-test budget that learns nothing useful). Needs TorchRL (and its TensorDict), which the
``dev`` extra installs: ``pip install -e ".[dev]"``.
"""

from __future__ import annotations

import argparse
import json
import warnings
from typing import TYPE_CHECKING

import maup_mj
from maup_mj.optional import require

if TYPE_CHECKING:
    import torch
    from tensordict import TensorDictBase
    from torchrl.data import TensorDictReplayBuffer
    from torchrl.envs import TransformedEnv
    from torchrl.modules import MultiAgentMLP, ProbabilisticActor
    from torchrl.objectives import ClipPPOLoss

GROUP = "uav"


# TorchRL warns that it was tested with another PettingZoo version; the wrapper works here.
warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")


def make_env(config: maup_mj.MAUPConfig, seed: int) -> TransformedEnv:
    """The MAUP parallel env wrapped for TorchRL (one group "uav", episode returns summed)."""
    from torchrl.envs import RewardSum, TransformedEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = PettingZooWrapper(
        maup_mj.parallel_env(config=config, done_agents="keep"),
        group_map={GROUP: [f"uav_{i}" for i in range(config.scenario.n_uavs)]},
        use_mask=False,
        seed=seed,
    )
    return TransformedEnv(
        env, RewardSum(in_keys=[env.reward_key], out_keys=[(GROUP, "episode_reward")])
    )


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--iterations", type=int, default=2, help="collect/train rounds")
    parser.add_argument("--frames", type=int, default=64, help="environment steps per round")
    parser.add_argument("--uavs", type=int, default=2)
    parser.add_argument("--slots", type=int, default=8, help="episode length T")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    require("torch", "tensordict", "torchrl")
    return train(args)


# The torch and torchrl imports below are deferred until the arguments parsed: --help needs
# none of them.


def _mlp(env: TransformedEnv, n_outputs: int, *, centralised: bool) -> MultiAgentMLP:
    """Two hidden layers of 64 tanh units per UAV, parameters shared by all UAVs; with
    ``centralised`` every UAV's output sees all UAVs' observations."""
    from torch import nn
    from torchrl.modules import MultiAgentMLP

    return MultiAgentMLP(
        n_agent_inputs=env.observation_spec[GROUP, "observation"].shape[-1],
        n_agent_outputs=n_outputs,
        n_agents=env.full_action_spec[GROUP, "action"].shape[-2],
        centralised=centralised,
        share_params=True,
        depth=2,
        num_cells=64,
        activation_class=nn.Tanh,
    )


def make_actor(env: TransformedEnv) -> ProbabilisticActor:
    """Decentralised stochastic actor (tanh-squashed Gaussian), shared by every UAV."""
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torch import nn
    from torchrl.modules import ProbabilisticActor, TanhNormal

    action_spec = env.full_action_spec[GROUP, "action"]
    net = nn.Sequential(
        _mlp(env, 2 * action_spec.shape[-1], centralised=False), NormalParamExtractor()
    )
    return ProbabilisticActor(
        TensorDictModule(
            net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")]
        ),
        spec=action_spec,
        in_keys=[(GROUP, "loc"), (GROUP, "scale")],
        out_keys=[(GROUP, "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=True,
    )


def make_loss(env: TransformedEnv, actor: ProbabilisticActor) -> ClipPPOLoss:
    """Clipped PPO loss with a centralised critic (each UAV's value from all observations)
    and GAE (gamma 0.99, lambda 0.95)."""
    from tensordict.nn import TensorDictModule
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    critic = TensorDictModule(
        _mlp(env, 1, centralised=True),
        in_keys=[(GROUP, "observation")],
        out_keys=[(GROUP, "state_value")],
    )
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, entropy_coeff=1e-3)
    loss.set_keys(
        reward=env.reward_key,
        action=env.action_key,
        sample_log_prob=(GROUP, "action_log_prob"),
        value=(GROUP, "state_value"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    return loss


def _update(
    loss: ClipPPOLoss,
    optimiser: torch.optim.Optimizer,
    buffer: TensorDictReplayBuffer,
    batch: TensorDictBase,
) -> None:
    """Advantages of one collected batch, then 2 epochs of 2 minibatches of half of it."""
    import torch

    with torch.no_grad():
        loss.value_estimator(
            batch,
            params=loss.critic_network_params,
            target_params=loss.target_critic_network_params,
        )
    buffer.extend(batch.reshape(-1))
    for _ in range(2 * 2):
        terms = loss(buffer.sample())
        total = terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"]
        optimiser.zero_grad()
        total.backward()
        torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
        optimiser.step()


def train(args: argparse.Namespace) -> dict[str, float]:
    """Train MAPPO for ``args.iterations`` rounds; print and return a summary."""
    import torch
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, SamplerWithoutReplacement, TensorDictReplayBuffer

    torch.manual_seed(args.seed)
    config = maup_mj.MAUPConfig(
        scenario=maup_mj.ScenarioParams(n_uavs=args.uavs, n_slots=args.slots)
    )
    env = make_env(config, args.seed)
    actor = make_actor(env)
    loss = make_loss(env, actor)
    optimiser = torch.optim.Adam(loss.parameters(), lr=3e-4)
    collector = Collector(
        env,
        actor,
        frames_per_batch=args.frames,
        total_frames=args.frames * args.iterations,
        auto_register_policy_transforms=True,
    )
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(args.frames),
        sampler=SamplerWithoutReplacement(),
        batch_size=args.frames // 2,
    )
    frames, mean_return = 0, float("nan")
    for batch in collector:
        _update(loss, optimiser, buffer, batch)
        collector.update_policy_weights_()
        frames += batch.numel()
        done = batch.get(("next", GROUP, "done"))
        if done.any():
            mean_return = float(batch.get(("next", GROUP, "episode_reward"))[done].mean())
    collector.shutdown()
    summary = {"frames": float(frames), "mean_episode_return": mean_return}
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
