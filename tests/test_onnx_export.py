"""ONNX export of the shipped policy: one self-contained file per UAV, no warning output,
and the README's size figure is that of the shipped actor."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from maup_mj.train.checkpoint import build_actor, load_checkpoint
from maup_mj.train.size import network_bytes

from maup_mj.registry import SHIPPED_POLICIES

README = Path(__file__).resolve().parents[1] / "README.md"


def test_onnx_export_is_one_silent_self_contained_file_per_uav(tmp_path: Path) -> None:
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    out = tmp_path / "onnx"
    code = (
        "from maup_mj.train.export import export_checkpoint\n"
        f"export_checkpoint({str(SHIPPED_POLICIES['tiny-maup'])!r}, 'onnx', {str(out)!r})\n"
    )
    result = subprocess.run(
        [sys.executable, "-W", "default", "-c", code],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout == "" and result.stderr == ""
    checkpoint = load_checkpoint(SHIPPED_POLICIES["tiny-maup"])
    files = sorted(p.name for p in out.iterdir())
    assert files == [f"actor_uav{k}.onnx" for k in range(checkpoint["n_uavs"])]
    # The file alone, copied elsewhere, is the whole model.
    lone = tmp_path / "elsewhere"
    lone.mkdir()
    shutil.copy(out / "actor_uav1.onnx", lone / "actor.onnx")
    session = ort.InferenceSession(str(lone / "actor.onnx"))
    obs = np.random.default_rng(0).uniform(-1, 1, (5, checkpoint["obs_dim"])).astype(np.float32)
    (action,) = session.run(["action"], {"observation": obs})
    with torch.no_grad():
        expected = build_actor(checkpoint).member(1)(torch.as_tensor(obs)).numpy()
    np.testing.assert_allclose(action, expected, atol=1e-5)


def test_readme_int8_size_is_that_of_the_shipped_actor() -> None:
    checkpoint = load_checkpoint(SHIPPED_POLICIES["tiny-maup"])
    actor = build_actor(checkpoint)
    sizes = {
        network_bytes(
            [m.weight.detach().numpy() for m in actor.member(k) if isinstance(m, torch.nn.Linear)],
            "int8",
        )
        for k in range(checkpoint["n_uavs"])
    }
    match = re.search(r"int8\s+weights (\d+) B per UAV", README.read_text())
    assert match is not None
    assert sizes == {int(match.group(1))}
