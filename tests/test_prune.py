"""Tests of Tiny MAUP pruning: exact sparsity, permanent masks, consistent targets,
gradual schedule, fine-tuning, the sweep and the storage formulas."""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import assert_drawn_figure, tiny_args
from maup_mj.train.checkpoint import CheckpointPolicy, load_checkpoint, save_checkpoint
from maup_mj.train.maddpg import MADDPG
from maup_mj.train.networks import Actor
from maup_mj.train.prune import (
    PruneArgs,
    add_prune_command,
    gradual_schedule,
    make_permanent,
    prune_actor,
    prune_checkpoint,
    prune_learner,
    run_sweep,
    sparsity_report,
)
from maup_mj.train.size import index_bytes, layer_bytes
from maup_mj.train.train_args import Args
from maup_mj.train.trainer import train
from maup_mj.train.warm_start import untrained_checkpoint
from torch.nn.utils import prune


@pytest.fixture(scope="module")
def checkpoint_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained run (its critics are needed for fine-tuning)."""
    out = tmp_path_factory.mktemp("prune_source")
    args = tiny_args(
        out, eval_every=0, eval_episodes=2, checkpoint_every=Args.checkpoint_every
    )  # one evaluation, at the end; the default checkpointing
    return Path(train(args)["checkpoint"])


def zeros_per_member_and_layer(actor: Actor) -> list[list[int]]:
    return [
        [int((layer.weight[i] == 0).sum()) for layer in actor.layers()]
        for i in range(actor.n_agents)
    ]


@pytest.mark.parametrize("sparsity", [0.0, 0.5, 0.8, 0.95])
def test_layer_scope_reaches_exact_sparsity_per_uav_and_layer(sparsity: float) -> None:
    torch.manual_seed(0)
    actor = Actor(n_agents=3, obs_dim=5, action_dim=3, hidden=16)
    prune_actor(actor, sparsity, "layer")
    make_permanent(actor)
    for counts in zeros_per_member_and_layer(actor):
        for layer, zeros in zip(actor.layers(), counts, strict=True):
            assert zeros == round(sparsity * layer.weight[0].numel())


def test_global_scope_reaches_exact_total_and_prunes_smallest() -> None:
    torch.manual_seed(1)
    actor = Actor(2, 5, 3, 32)
    magnitudes = torch.cat([layer.weight.detach().abs().flatten() for layer in actor.layers()])
    prune_actor(actor, 0.9, "global")
    make_permanent(actor)
    weights = torch.cat([layer.weight.detach().flatten() for layer in actor.layers()])
    assert int((weights == 0).sum()) == round(0.9 * weights.numel())
    kept = magnitudes[weights != 0]
    dropped = magnitudes[weights == 0]
    assert kept.min() >= dropped.max()


def test_masks_are_permanent_and_targets_consistent() -> None:
    torch.manual_seed(0)
    learner = MADDPG(2, 5, 7, 3, hidden=16)
    prune_learner(learner, 0.8, "layer")
    for actor in (learner.actor, learner.actor_target):
        assert all(prune.is_pruned(layer) for layer in actor.layers())
    for layer, target_layer in zip(
        learner.actor.layers(), learner.actor_target.layers(), strict=True
    ):
        assert torch.equal(layer.weight_mask, target_layer.weight_mask)
        assert torch.equal(layer.weight, target_layer.weight)
    make_permanent(learner.actor)
    make_permanent(learner.actor_target)
    keys = set(learner.actor.state_dict())
    assert keys == {
        f"{name}.{kind}" for name in ("fc1", "fc2", "fc_mu") for kind in ("weight", "bias")
    }
    assert not any(prune.is_pruned(layer) for layer in learner.actor.layers())


def test_gradual_schedule_is_cubic_and_masks_nested() -> None:
    schedule = gradual_schedule(0.9, 4)
    assert schedule[-1] == pytest.approx(0.9)
    assert schedule == sorted(schedule)
    assert schedule[0] == pytest.approx(0.9 * (1 - 0.75**3))
    torch.manual_seed(0)
    actor = Actor(2, 5, 3, 16)
    previous = None
    for sparsity in schedule:
        prune_actor(actor, sparsity, "layer")
        make_permanent(actor)
        zeros = torch.cat([(layer.weight == 0).flatten() for layer in actor.layers()])
        if previous is not None:
            assert torch.all(zeros[previous])  # once pruned, always pruned
        previous = zeros


def test_prune_checkpoint_finetunes_keeps_sparsity_and_loads(
    checkpoint_path: Path, tmp_path: Path
) -> None:
    source = load_checkpoint(checkpoint_path)
    pargs = PruneArgs(
        checkpoint=str(checkpoint_path),
        sparsity=0.8,
        schedule="gradual",
        steps=2,
        finetune_episodes=8,
        worlds=4,
        eval_episodes=2,
    )
    pruned = prune_checkpoint(source, 0.8, pargs)
    report = pruned["pruning"]
    assert report["finetune_episodes"] == 8
    assert report["measured_sparsity"] == pytest.approx(0.8, abs=0.005)
    # Fine-tuning kept every pruned connection at zero, in the actor and its target.
    actor_weights = [pruned["actor"][f"{n}.weight"] for n in ("fc1", "fc2", "fc_mu")]
    target_weights = [
        pruned["learner"]["actor_target"][f"{n}.weight"] for n in ("fc1", "fc2", "fc_mu")
    ]
    for actor_w, target_w in zip(actor_weights, target_weights, strict=True):
        assert torch.equal(actor_w == 0, target_w == 0)
    fc1 = actor_weights[0]
    assert [int((fc1[i] == 0).sum()) for i in range(2)] == [round(0.8 * fc1[0].numel())] * 2
    assert not torch.equal(pruned["actor"]["fc2.bias"], source["actor"]["fc2.bias"])  # it did learn
    path = save_checkpoint(tmp_path / "pruned.pt", pruned)
    policy = CheckpointPolicy(path)
    assert policy.name == "maup-s0.8-h16"
    assert pruned["evaluation"]["episodes"] == 2


def test_finetuning_without_critics_is_refused(checkpoint_path: Path) -> None:
    source = load_checkpoint(checkpoint_path)
    no_critics = {k: v for k, v in source.items() if k != "learner"}
    with pytest.raises(ValueError, match="critics"):
        prune_checkpoint(no_critics, 0.5, PruneArgs(checkpoint="x", finetune_episodes=4))
    oneshot = prune_checkpoint(no_critics, 0.5, PruneArgs(checkpoint="x", eval_episodes=2))
    assert oneshot["pruning"]["measured_sparsity"] == pytest.approx(0.5, abs=0.01)


def test_sweep_writes_csv_and_png(checkpoint_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    pargs = PruneArgs(
        checkpoint=str(checkpoint_path), out=str(out), sweep="0,0.5,0.9", eval_episodes=2
    )
    rows = run_sweep(pargs)
    assert [r["target_sparsity"] for r in rows] == [0.0, 0.5, 0.9]
    with (out / "sweep.csv").open() as handle:
        table = list(csv.DictReader(handle))
    assert len(table) == 3 and "bytes_int8_csr" in table[0] and "ratio" in table[0]
    assert_drawn_figure(out / "sweep.png", (10.0, 4.0))
    csr = [r["bytes_int8_csr"] for r in rows]
    assert csr[0] > csr[1] > csr[2]
    assert rows[0]["nonzeros_per_uav"] == rows[0]["weights_per_uav"]
    assert (out / "sparsity_0.90.pt").is_file()
    with pytest.raises(ValueError, match="sweep"):
        PruneArgs(checkpoint="x", sweep="0,1.5").sweep_values()


def test_storage_formulas() -> None:
    weight = np.zeros((4, 300))
    weight[0, :10] = 1.0
    weight[3, 299] = -2.0
    assert layer_bytes(weight, "float32") == 4 * 1200 + 16
    assert layer_bytes(weight, "int8") == 1200 + 16 + 4
    assert layer_bytes(weight, "int8", per_channel=True) == 1200 + 16 + 16
    # 11 nonzeros: int8 values, uint16 columns (300 > 256), uint8 row pointers, bias, scale.
    assert layer_bytes(weight, "csr") == 11 + 2 * 11 + 1 * 5 + 16 + 4
    assert index_bytes(255) == 1 and index_bytes(256) == 2 and index_bytes(70000) == 4
    with pytest.raises(ValueError, match="format"):
        layer_bytes(weight, "fp16")


def test_sparsity_report_of_dense_actor() -> None:
    report = sparsity_report(Actor(2, 5, 3, 16))
    assert report["sparsity"] == 0.0
    assert report["weights_per_uav"] == 5 * 16 + 16 * 16 + 16 * 3
    assert report["bytes_float32_dense"] == 4 * (report["weights_per_uav"] + 16 + 16 + 3)


def test_prune_command_and_argument_errors(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    add_prune_command(parser.add_subparsers())
    ns = parser.parse_args(
        "prune --checkpoint a.pt --sparsity 0.8 --schedule gradual --finetune-episodes 100 --backend kinematic "
        "--out o --sweep 0,0.5 --scope global".split()
    )
    assert (ns.sparsity, ns.schedule, ns.finetune_episodes, ns.scope, ns.sweep) == (
        0.8,
        "gradual",
        100,
        "global",
        "0,0.5",
    )
    with pytest.raises(ValueError, match="sparsity"):
        PruneArgs(checkpoint="x", sparsity=1.0)
    with pytest.raises(ValueError, match="schedule"):
        PruneArgs(checkpoint="x", schedule="cosine")
    checkpoint = untrained_checkpoint(Args(hidden=16))
    path = save_checkpoint(tmp_path / "untrained.pt", checkpoint)
    ns = parser.parse_args(
        f"prune --checkpoint {path} --sparsity 0.5 --eval-episodes 1 --out {tmp_path / 'p.pt'}".split()
    )
    assert ns.func(ns) == 0
    assert load_checkpoint(tmp_path / "p.pt")["pruning"]["sparsity"] == 0.5


def test_kinematic_checkpoint_pruned_with_mujoco_finetuning(checkpoint_path: Path) -> None:
    """The shipped-policy recipe: a kinematic checkpoint (no velocity input) is fine-tuned
    on the MuJoCo stack while pruned; the velocity columns start at zero and are pruned."""
    source = load_checkpoint(checkpoint_path)
    pargs = PruneArgs(
        checkpoint=str(checkpoint_path),
        sparsity=0.8,
        finetune_episodes=2,
        worlds=2,
        eval_episodes=1,
        backend="mujoco",
    )
    pruned = prune_checkpoint(source, 0.8, pargs)
    assert pruned["backend"] == "mujoco"
    assert pruned["obs_dim"] == source["obs_dim"] + 3
    assert pruned["pruning"]["measured_sparsity"] == pytest.approx(0.8, abs=0.005)
    assert np.isfinite(pruned["evaluation"]["energy_j"])


@pytest.mark.parametrize("scope", ["layer", "global"])
def test_gradual_without_finetuning_prunes_what_oneshot_prunes(
    checkpoint_path: Path, scope: str
) -> None:
    """What the prune command tells a user who asks for --schedule gradual without
    fine-tuning: the connections it removes are those of one-shot pruning."""
    source = load_checkpoint(checkpoint_path)
    actors = {}
    for schedule in ("oneshot", "gradual"):
        pargs = PruneArgs(
            checkpoint=str(checkpoint_path), sparsity=0.8, schedule=schedule, steps=4,
            scope=scope, eval_episodes=1,
        )  # fmt: skip
        actors[schedule] = prune_checkpoint(source, 0.8, pargs)["actor"]
    for key, weight in actors["oneshot"].items():
        assert torch.equal(weight, actors["gradual"][key]), key
