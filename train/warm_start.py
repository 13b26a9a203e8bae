"""Where a learner starts: freshly initialised (:func:`untrained_checkpoint`), or from
another run's networks (:func:`initialise_from`, ``maup-mj train --init-from``), with the
first layers adapted to observation or state fields that run did not have.
"""

from __future__ import annotations

from typing import Any

import torch
from maup_mj.train.checkpoint import env_layouts, make_checkpoint
from maup_mj.train.maddpg import MADDPG
from maup_mj.train.train_args import Args, make_config, make_learner

from maup_mj.task import BatchedMAUPEnv


def untrained_checkpoint(args: Args) -> dict[str, Any]:
    """Checkpoint of a freshly initialised learner for ``args`` (seeded): a valid starting
    point for export, pruning and tests without training."""
    torch.manual_seed(args.seed)
    config = make_config(args)
    env = BatchedMAUPEnv(config, 1, args.backend, args.backend_kwargs)
    learner = make_learner(args, env.n_uavs, env.obs_dim, env.state_dim, env.action_dim)
    checkpoint = make_checkpoint(learner, config, env, args)
    env.close()
    return checkpoint


def remap_input_columns(
    weight: torch.Tensor, old_layout: list[tuple[str, int]], new_layout: list[tuple[str, int]]
) -> torch.Tensor:
    """First-layer weight (..., out, in_old) re-indexed for inputs laid out as ``new_layout``.

    Columns of fields present in both layouts are copied; new fields get zero weights, so
    the network initially ignores them (e.g. the velocity the MuJoCo backend adds).

    Raises:
        ValueError: if a field changes size or an old field is missing from the new layout.
    """
    old_offsets: dict[str, tuple[int, int]] = {}
    start = 0
    for name, size in old_layout:
        old_offsets[name] = (start, size)
        start += size
    if start != weight.shape[-1]:
        raise ValueError(f"layout {old_layout} has {start} inputs, weight has {weight.shape[-1]}")
    new_names = {name for name, _ in new_layout}
    lost = [name for name, _ in old_layout if name not in new_names]
    if lost:
        raise ValueError(
            f"input fields {lost} of the checkpoint are missing in the new layout {new_layout}"
        )
    columns = []
    for name, size in new_layout:
        if name in old_offsets:
            offset, old_size = old_offsets[name]
            if old_size != size:
                raise ValueError(
                    f"input field {name!r} has size {old_size} in the checkpoint, {size} now"
                )
            columns.append(weight[..., offset : offset + size])
        else:
            columns.append(torch.zeros((*weight.shape[:-1], size), dtype=weight.dtype))
    return torch.cat(columns, dim=-1)


def initialise_from(learner: MADDPG, checkpoint: dict[str, Any], env: Any) -> None:
    """Load a checkpoint's networks into ``learner`` (fresh optimisers), adapting the first
    layers to new observation/state fields; without stored critics only the actor is loaded.

    Raises:
        ValueError: different algorithm, UAV count, hidden widths or incompatible layouts.
    """
    if checkpoint["algo"] != learner.algo:
        raise ValueError(
            f"--init-from checkpoint is {checkpoint['algo']!r}, this run trains {learner.algo!r}"
        )
    if checkpoint["n_uavs"] != learner.n_agents or checkpoint["hidden"] != learner.hidden:
        raise ValueError(
            f"--init-from checkpoint has M = {checkpoint['n_uavs']}, hidden = {checkpoint['hidden']}; "
            f"this run has M = {learner.n_agents}, hidden = {learner.hidden}"
        )
    obs_layout, state_layout = env_layouts(env)
    old_obs = [tuple(item) for item in checkpoint.get("obs_layout") or []]
    old_state = [tuple(item) for item in checkpoint.get("state_layout") or []]
    if not old_obs:
        raise ValueError("--init-from checkpoint has no obs_layout")
    actions = [("actions", learner.n_agents * learner.action_dim)]
    own_action = [("own_action", learner.action_dim)]
    if learner.centralised_critic:
        old_critic, new_critic = old_state + actions, state_layout + actions
    else:
        old_critic, new_critic = old_obs + own_action, obs_layout + own_action

    def adapted(state: dict[str, torch.Tensor], old: list, new: list) -> dict[str, torch.Tensor]:
        state = dict(state)
        state["fc1.weight"] = remap_input_columns(state["fc1.weight"], old, new)
        return state

    actor_state = adapted(checkpoint["actor"], old_obs, obs_layout)
    learner.actor.load_state_dict(actor_state)
    learner.actor_target.load_state_dict(actor_state)
    stored = checkpoint.get("learner")
    if stored is not None:
        if checkpoint.get("td3", False) != (learner.n_critics == 2):
            raise ValueError("--init-from checkpoint and this run differ in --td3 (critic count)")
        if checkpoint.get("critic_hidden") != learner.critic_hidden:
            raise ValueError(
                f"--init-from checkpoint has critic width {checkpoint.get('critic_hidden')}, "
                f"this run {learner.critic_hidden} (--critic-hidden)"
            )
        learner.critic.load_state_dict(adapted(stored["critic"], old_critic, new_critic))
        learner.critic_target.load_state_dict(
            adapted(stored["critic_target"], old_critic, new_critic)
        )
    learner.reset_optimizers()
