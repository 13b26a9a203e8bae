"""The main job end to end at a tiny budget: `maup-mj demo` writes a video and an energy
report with the kinematic and physics bounds and the baselines flown on physics."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import decode_video

from maup_mj.cli import main


@pytest.mark.render
def test_demo_writes_video_and_energy_report(gl_backend: str, tmp_path: Path) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--slots", "2", "--out", str(out)]) == 0
    report = json.loads((out / "energy_report.json").read_text())
    frames, _ = decode_video(out / "eval.mp4")
    assert len(frames) == report["frames"] and frames[0].std() > 0
    names = [row["policy"] for row in report["rows"]]
    assert names[0] == "tiny-maup" and {"hover", "oracle", "physics-oracle"} <= set(names)
    assert "tiny-maup-kinematic" in names  # the same network trained on eq. 5
    # Both policies on camera, side by side, frame for frame.
    import imageio_ffmpeg

    single = next(imageio_ffmpeg.read_frames(str(out / "eval.mp4")))
    joined = next(imageio_ffmpeg.read_frames(report["side_by_side"]))
    assert joined["size"][0] == 2 * single["size"][0]
    assert joined["size"][1] > single["size"][1]
    assert imageio_ffmpeg.count_frames_and_secs(report["side_by_side"])[0] == report["frames"]
    for row in report["rows"]:
        assert row["physics_energy_j"] > 0.0
        assert row["ratio_to_physics_bound"] == pytest.approx(
            row["physics_energy_j"] / row["physics_bound_j"]
        )
    # The physics oracle flies the physics bound (hovering at V = 15 m/s in stop mode).
    oracle = next(row for row in report["rows"] if row["policy"] == "physics-oracle")
    assert oracle["ratio_to_physics_bound"] == pytest.approx(1.0, abs=2e-3)
    markdown = (out / "energy_report.md").read_text()
    assert "physics bound" in markdown and "tiny-maup" in markdown
    # The flight / hover split is explained with the distances the policy commanded.
    assert 0.0 <= report["mean_distance_m"] <= 40.0
    assert f"{report['mean_distance_m']:.2f} m per UAV-slot" in markdown
