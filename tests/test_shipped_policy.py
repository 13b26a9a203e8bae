"""The shipped Tiny MAUP policy: what it is, and that its committed evaluation reproduces."""

import json

import pytest
import torch

from maup_mj.evaluation import evaluate, traffic_monitor
from maup_mj.params import MAUPConfig
from maup_mj.registry import SHIPPED_POLICIES, load_policy

CHECKPOINT = SHIPPED_POLICIES["tiny-maup"]


def test_shipped_policy_is_a_small_pruned_16_neuron_actor():
    assert CHECKPOINT.stat().st_size < 16_000
    checkpoint = torch.load(CHECKPOINT, weights_only=False)
    assert checkpoint["hidden"] == 16
    assert "learner" not in checkpoint
    assert checkpoint["pruning"]["measured_sparsity"] == pytest.approx(0.8, abs=0.005)
    weights = [v for k, v in checkpoint["actor"].items() if k.endswith("weight")]
    zeros = sum(int((w == 0).sum()) for w in weights)
    assert zeros / sum(w.numel() for w in weights) == pytest.approx(0.8, abs=0.01)


def test_committed_kinematic_evaluation_reproduces_from_its_seed():
    committed = json.loads((CHECKPOINT.parent / "tiny_maup_eval_kinematic.json").read_text())
    config = MAUPConfig()
    result = evaluate(
        load_policy("tiny-maup", config),
        config,
        "kinematic",
        committed["episodes"],
        committed["seed"],
        monitor=traffic_monitor(config.scenario, committed["seed"]),
    )
    assert result["energy_j"] == pytest.approx(committed["energy_j"], rel=1e-12)
    assert result["out_of_area"] == committed["out_of_area"] == 0
    assert result["ratio"] < 1.01


def test_shipped_policy_flies_the_mujoco_backend_near_hovering():
    """At V = 20 m/s hovering is the kinematic optimum the policy was trained towards; on the
    physics stack it must not cost more than 2 % above hovering in place (the kinematic bound
    does not apply to the bemt vehicle, whose hover power differs from eq. 4's P(0))."""
    config = MAUPConfig().with_scenario(n_slots=10)
    result = evaluate(load_policy("tiny-maup", config), config, "mujoco", 1, 0)
    hover = evaluate(load_policy("hover", config), config, "mujoco", 1, 0)
    assert result["out_of_area"] == 0
    assert result["energy_j"] <= 1.02 * hover["energy_j"]
