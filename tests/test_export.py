"""Tests of deployment: int8 C export (compiled and run against PyTorch), ONNX export
(checked with onnxruntime) and the Tiny MAUP size table."""

from __future__ import annotations

import argparse
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from maup_mj.train.c_export import export_c
from maup_mj.train.checkpoint import build_actor, checkpoint_config, save_checkpoint
from maup_mj.train.export import add_export_command, export_checkpoint
from maup_mj.train.prune import make_permanent, prune_actor
from maup_mj.train.quantisation import (
    quantisation_error_bound,
    quantisation_error_std,
    quantise_layer,
    quantised_forward,
)
from maup_mj.train.size import (
    PAPER_SIZE_RATIOS,
    fit_quadratic_with_overhead,
    network_bytes,
    size_table,
)
from maup_mj.train.train_args import Args
from maup_mj.train.warm_start import untrained_checkpoint

from maup_mj.actions import decode_actions
from maup_mj.task import BatchedMAUPEnv

COMPILER = shutil.which("cc") or shutil.which("gcc")
needs_compiler = pytest.mark.skipif(COMPILER is None, reason="no C compiler (cc/gcc) on PATH")

C_MAIN = r"""
#include <stdio.h>
#include "maup_u{uav}_actor.h"
/* stdin: lines "x y other_x other_y ... slot obs[0..OBS_DIM-1]"; stdout: action, obs, decode. */
int main(void) {{
    float own[2], other[2 * (MAUP_U{uav}_N_UAVS - 1) + 1], obs[MAUP_U{uav}_OBS_DIM], mine[MAUP_U{uav}_OBS_DIM];
    float action[MAUP_U{uav}_ACTION_DIM], w, d;
    int i, slot;
    for (;;) {{
        if (scanf("%f %f", &own[0], &own[1]) != 2) return 0;
        for (i = 0; i < 2 * (MAUP_U{uav}_N_UAVS - 1); ++i) if (scanf("%f", &other[i]) != 1) return 1;
        if (scanf("%d", &slot) != 1) return 1;
        for (i = 0; i < MAUP_U{uav}_OBS_DIM; ++i) if (scanf("%f", &obs[i]) != 1) return 1;
        maup_u{uav}_forward(obs, action);
        maup_u{uav}_observation(own, other, slot, NULL, mine);
        maup_u{uav}_decode(action, &w, &d);
        for (i = 0; i < MAUP_U{uav}_ACTION_DIM; ++i) printf("%.9g ", action[i]);
        for (i = 0; i < MAUP_U{uav}_OBS_DIM; ++i) printf("%.9g ", mine[i]);
        printf("%.9g %.9g\n", w, d);
    }}
}}
"""


@pytest.fixture(scope="module")
def checkpoint() -> dict:
    """An actor with trained-like weights: untrained init, then 60 % pruned (so the CSR
    layout has work to do) -- the export must reproduce whatever weights it is given."""
    checkpoint = untrained_checkpoint(Args(hidden=16, uavs=3, seed=5))
    actor = build_actor(checkpoint)
    with torch.no_grad():
        for layer in actor.layers():
            layer.weight.mul_(3.0)  # larger pre-activations: tanh works in its non-linear range
    prune_actor(actor, 0.6, "layer")
    make_permanent(actor)
    return {**checkpoint, "actor": actor.state_dict()}


@pytest.fixture(scope="module")
def golden(checkpoint: dict) -> dict:
    """Golden inputs: observations of a real environment after a few random slots."""
    config = checkpoint_config(checkpoint)
    env = BatchedMAUPEnv(config, n_worlds=8)
    obs, _ = env.reset(seed=11)
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(4):
        positions = env.positions_m[..., :2]
        for b in range(env.n_worlds):
            for j in range(env.n_uavs):
                others = [positions[b, k] for k in range(env.n_uavs) if k != j]
                rows.append((j, positions[b, j], np.concatenate(others), env.slot, obs[b, j]))
        actions = rng.uniform(-0.3, 0.3, size=(env.n_worlds, env.n_uavs, 3))
        obs, *_ = env.step(actions)
    return {"rows": rows, "d_max": config.scenario.max_distance_m}


def run_c(
    checkpoint: dict, uav: int, golden: dict, tmp_path: Path, **options: object
) -> tuple[np.ndarray, ...]:
    record = export_c(checkpoint, uav, tmp_path, **options)
    main = tmp_path / f"main_{uav}.c"
    main.write_text(C_MAIN.format(uav=uav))
    binary = tmp_path / f"actor_{uav}"
    compiled = subprocess.run(
        [COMPILER, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I", str(tmp_path),
         "-o", str(binary), str(main), record["source"], "-lm"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert compiled.returncode == 0, compiled.stderr
    rows = [r for r in golden["rows"] if r[0] == uav]
    lines = []
    for _, own, others, slot, obs in rows:
        values = [*own, *others]
        lines.append(
            " ".join(f"{v:.9g}" for v in values) + f" {slot} " + " ".join(f"{v:.9g}" for v in obs)
        )
    result = subprocess.run(
        [str(binary)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True
    )
    output = np.array(
        [[float(x) for x in line.split()] for line in result.stdout.strip().splitlines()]
    )
    obs = np.array([r[4] for r in rows], dtype=np.float32)
    return output, obs, record


@needs_compiler
@pytest.mark.parametrize("layout", ["dense", "csr"])
@pytest.mark.parametrize("per_channel", [False, True])
def test_c_export_matches_pytorch_within_quantisation_tolerance(
    checkpoint: dict, golden: dict, tmp_path: Path, layout: str, per_channel: bool
) -> None:
    """Tolerances: (1) C vs the int8 network evaluated in float64: float32 rounding only,
    1e-5. (2) C vs the float PyTorch actor: 4 sigma of the first-order quantisation error
    (rounding errors uniform in +-s/2; quantisation_error_std), which must also lie within
    the rigorous worst-case bound, and in absolute terms within 5 % of the output range 2."""
    for uav in range(checkpoint["n_uavs"]):
        output, obs, record = run_c(
            checkpoint, uav, golden, tmp_path, layout=layout, per_channel=per_channel
        )
        c_action = output[:, :3]
        layers = record["layers"]
        np.testing.assert_allclose(c_action, quantised_forward(layers, obs), atol=1e-5, rtol=0)
        torch_action = build_actor(checkpoint).member(uav)(torch.as_tensor(obs)).detach().numpy()
        error = np.abs(c_action - torch_action)
        tolerance = 4.0 * quantisation_error_std(layers, obs) + 1e-5
        assert np.all(error <= tolerance), (error.max(), tolerance.min())
        assert np.all(error <= quantisation_error_bound(layers, obs) + 1e-5)
        assert error.max() <= 0.05 * 2.0
        assert error.max() > 0.0  # int8 weights really are used
        weights = [layer.q for layer in layers]
        assert record["weight_bytes"] == network_bytes(
            weights, "csr" if layout == "csr" else "int8", per_channel
        )


@needs_compiler
def test_c_observation_and_decode_match_python(
    checkpoint: dict, golden: dict, tmp_path: Path
) -> None:
    output, obs, _ = run_c(checkpoint, 1, golden, tmp_path)
    obs_dim = checkpoint["obs_dim"]
    np.testing.assert_allclose(output[:, 3 : 3 + obs_dim], obs, atol=2e-6)
    direction, distance = decode_actions(output[:, :3].astype(np.float64), golden["d_max"])
    np.testing.assert_allclose(output[:, 3 + obs_dim], direction, atol=1e-5)
    np.testing.assert_allclose(output[:, 4 + obs_dim], distance, atol=1e-4)


def test_quantisation_is_symmetric_int8() -> None:
    weight = np.array([[0.5, -1.0, 0.25], [0.01, 0.02, -0.04]], dtype=np.float32)
    tensor = quantise_layer(weight, np.zeros(2), "relu", per_channel=False)
    assert tensor.q.dtype == np.int8 and tensor.q[0, 1] == -127
    assert np.allclose(tensor.scale, 1.0 / 127)
    channel = quantise_layer(weight, np.zeros(2), "relu", per_channel=True)
    assert channel.q[1, 2] == -127 and channel.scale[1] == pytest.approx(0.04 / 127)
    assert np.all(
        np.abs(channel.q * channel.scale[:, None] - weight) <= channel.scale[:, None] / 2 + 1e-9
    )


def test_onnx_export_matches_pytorch(checkpoint: dict, tmp_path: Path) -> None:
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    path = save_checkpoint(tmp_path / "policy.pt", checkpoint)
    records = export_checkpoint(str(path), "onnx", str(tmp_path / "onnx"), uav=2)
    session = ort.InferenceSession(records[0]["onnx"])
    obs = (
        np.random.default_rng(0).uniform(-1, 1, size=(7, checkpoint["obs_dim"])).astype(np.float32)
    )
    (action,) = session.run(["action"], {"observation": obs})
    expected = build_actor(checkpoint).member(2)(torch.as_tensor(obs)).detach().numpy()
    np.testing.assert_allclose(action, expected, atol=1e-5)


def test_export_command_and_errors(checkpoint: dict, tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "policy.pt", checkpoint)
    parser = argparse.ArgumentParser()
    add_export_command(parser.add_subparsers())
    ns = parser.parse_args(
        f"export --checkpoint {path} --format c --out {tmp_path / 'c'} --quant per-channel".split()
    )
    assert ns.func(ns) == 0
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == [
        f"maup_u{k}_actor.{ext}" for k in range(3) for ext in ("c", "h")
    ]
    with pytest.raises(ValueError, match="--uav 3"):
        export_checkpoint(str(path), "c", str(tmp_path / "bad"), uav=3)
    with pytest.raises(ValueError, match="does not exist"):
        export_checkpoint(str(tmp_path / "missing.pt"), "c", str(tmp_path / "bad"))


def test_size_table_counts_and_paper_ratio_fit() -> None:
    table = size_table(obs_dim=5, state_dim=7, action_dim=3, n_uavs=2)
    by_width = {r["hidden"]: r for r in table["widths"]}
    for h, r in by_width.items():
        assert r["parameters"] == (5 + 1) * h + (h + 1) * h + (h + 1) * 3
        assert r["macs"] == 5 * h + h * h + h * 3
        assert r["bytes_float32"] == 4 * r["parameters"]
        assert r["bytes_int8"] == (5 * h + h * h + 3 * h) + 4 * (2 * h + 3) + 4 * 3
    assert by_width[16]["parameters_ratio"] == 1.0
    assert by_width[128]["paper_ratio"] == PAPER_SIZE_RATIOS[128]
    assert table["best_candidate"] in table["candidates"]
    fit = fit_quadratic_with_overhead()
    for width in (128, 64, 32):
        assert fit[f"ratio_{width}"] == pytest.approx(PAPER_SIZE_RATIOS[width], rel=0.02)
    assert fit["overhead_c_parameters"] > 0.0


def test_policy_export_drops_learner_state_and_acts_identically(
    checkpoint: dict, tmp_path: Path
) -> None:
    from maup_mj.train.checkpoint import CheckpointPolicy

    source = save_checkpoint(tmp_path / "full.pt", checkpoint)
    (record,) = export_checkpoint(str(source), "policy", str(tmp_path / "deploy"))
    deployed = torch.load(record["policy"], weights_only=False)
    assert "learner" not in deployed
    assert record["bytes"] < source.stat().st_size
    env = BatchedMAUPEnv(checkpoint_config(checkpoint), n_worlds=2)
    obs, _ = env.reset(seed=3)
    np.testing.assert_array_equal(
        CheckpointPolicy(record["policy"])(obs, env), CheckpointPolicy(checkpoint)(obs, env)
    )
