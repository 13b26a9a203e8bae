"""Every ``maup-mj bench`` target runs end to end at a tiny budget and prints its table.

Figures are printed, never asserted (they depend on the machine and its load): the tests
check that each target produces every figure its table and the README rely on."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from maup_mj.bench.command import BENCHMARKS, TARGET_OPTIONS, target_names
from maup_mj.bench.distributed import available_executors, bench_distributed, print_distributed
from maup_mj.bench.kinematic import bench_kinematic, print_kinematic
from maup_mj.bench.peer import (
    DEFAULT_PEER_PYTHON,
    PEER_CONFIGS,
    bench_peer,
    peer_rates,
    print_peer,
)
from maup_mj.bench.physics import bench_physics, print_physics, stack_rate
from maup_mj.cli import main
from maup_mj.mujoco_arguments import resolved_threads
from maup_mj.params import MAUPConfig


def test_physics_target_measures_every_figure(capsys: pytest.CaptureFixture[str]) -> None:
    # A minibatch of 8 is filled by the warm-up round, so the measured round learns: one
    # update per environment step.
    training = {"learning_rounds": 1, "worlds": 2, "slots": 20, "batch_size": 8}
    figures = bench_physics(0.05, configs=((2, 1),), scaling=(3, 1), training=training)
    print_physics(figures)
    (row,) = figures["configs"]
    for key in ("bare_steps_per_s", "stack_steps_per_s", "bare_flight_options_steps_per_s",
                "single_thread_stack_steps_per_s", "single_thread_loop_steps_per_s",
                "ratio", "ratio_flight_options",
                "bare_with_motors_steps_per_s", "ratio_with_motors"):  # fmt: skip
        assert math.isfinite(row[key]) and row[key] > 0.0, key
    assert row["threads"] >= 1 and row["flight_disable_flags"] > 0
    for key in ("training", "training_overlapped"):
        entry = figures[key]
        # One round of at most T = 20 steps, one update per step once the buffer holds 8.
        assert entry["episodes"] == 2 and 1 <= entry["updates"] <= entry["steps"] <= 20, key
        assert entry["slots_per_episode"] == 20 and 0.0 < entry["update_share"] < 1.0, key
        for rate in ("env_slots_per_s", "updates_per_s", "episodes_per_hour",
                     "learner_updates_per_s"):  # fmt: skip
            assert math.isfinite(entry[rate]) and entry[rate] > 0.0, (key, rate)
        assert entry["env_slots_per_s"] == pytest.approx(2 * entry["steps"] / entry["wall_s"])
    assert figures["training_overlapped"]["overlap_updates"] is True
    scaling = figures["scaling"]
    assert (scaling["worlds"], scaling["drones_per_world"]) == (3, 1)
    assert scaling["all_core_speedup"] > 0.0 and scaling["stack_steps_per_s"] > 0.0
    printed = capsys.readouterr().out
    assert "MJCF as written" in printed and "all cores at 3 x 1" in printed
    assert "(--overlap-updates)" in printed and "mj_step a no-op" in printed
    assert "while learning" in printed and "updates/s" in printed
    # The independent figure exists exactly where the worlds divide among several threads
    # (2 worlds over 2 threads, 3 worlds over 3).
    independent = row["threads"] > 1 and 2 % row["threads"] == 0
    assert ("independent_steps_per_s" in row) == independent
    split = scaling["threads"] > 1 and 3 % scaling["threads"] == 0
    assert ("independent_steps_per_s" in scaling) == split
    if independent:
        assert row["independent_steps_per_s"] > 0.0 and row["parallel_efficiency"] > 0.0
        assert "independent single-thread backends" in printed


def test_independent_backends_share_the_worlds_out_evenly() -> None:
    from maup_mj.bench.physics import independent_backends, independent_rate

    config = MAUPConfig().with_scenario(n_uavs=1)
    assert independent_backends(config, 3, 2) == [] and independent_backends(config, 4, 1) == []
    backends = independent_backends(config, 4, 2)
    try:
        assert [(b.n_worlds, b.threads) for b in backends] == [(2, 1), (2, 1)]
        assert independent_rate(backends, 0.0) > 0.0
    finally:
        for backend in backends:
            backend.close()


def test_the_loop_alone_holds_the_drones_still_and_mujoco_is_given_back() -> None:
    from maup_mj.bench.physics import _loop_rate, reset_inside
    from maup_mj.mj_step_call import mj_step_address, no_op_step_address
    from maup_mj.mujoco_backend import MujocoBackend

    backend = MujocoBackend(MAUPConfig().with_scenario(n_uavs=2), 1)
    rng = np.random.default_rng(0)
    reset_inside(backend, rng)
    start = backend.positions_m().copy()
    backend._mj_step_address = no_op_step_address()
    backend.fly_slot(start[..., :2] + 5.0, np.ones((1, 2), dtype=bool))
    np.testing.assert_array_equal(backend.positions_m(), start)  # no physics happened
    assert backend.electrical_power_w().min() > 0.0  # but the rotors and motors ran
    backend._mj_step_address = mj_step_address()
    assert _loop_rate(backend, rng, 0.05) > 0.0
    assert backend._mj_step_address == mj_step_address()
    start = backend.positions_m().copy()
    backend.fly_slot(start[..., :2] + 5.0, np.ones((1, 2), dtype=bool))
    assert np.linalg.norm(backend.positions_m() - start, axis=-1).min() > 4.0


def test_kinematic_target_measures_every_figure(capsys: pytest.CaptureFixture[str]) -> None:
    figures = bench_kinematic(0.05)
    print_kinematic(figures)
    assert all(value > 0.0 for value in figures.values())
    assert "UAV-slots/s" in capsys.readouterr().out


def test_render_target_times_every_camera(
    gl_backend: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from maup_mj.bench.render import bench_render, print_render

    figures = bench_render(sizes=((160, 120),), frames=3, video_slots=1, verbose=False)
    assert {"camera_fps", "settings_fps", "video", "gl_backend"} <= set(figures)
    assert all(fps > 0.0 for row in figures["camera_fps"].values() for fps in row.values())
    assert capsys.readouterr().out == ""  # verbose=False prints nothing
    print_render(figures)
    assert "frames per second by render settings at 160x120" in capsys.readouterr().out


def test_distributed_target_times_each_executor(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = tmp_path / "one_eval.toml"
    sweep.write_text('kind = "eval"\nseeds = [0]\n[eval]\nepisodes = 1\nslots = 2\n')
    figures = bench_distributed(sweep=sweep, repeats=1, max_concurrent=1)
    print_distributed(figures)
    assert list(figures["runs"]) == list(available_executors())
    for (run,) in figures["runs"].values():
        assert run["ok"] == 1 and run["wall_s"] > 0.0 and run["trials"][0]["cpu_s"] > 0.0
    out = capsys.readouterr().out
    assert "identical results across executors and runs: True" in out
    assert "local: sweep wall" in out
    if "ray" in figures["runs"]:
        assert "ray init_s" in out and len(figures["ray_startup"]) == 1


def test_every_target_is_a_command_line_choice() -> None:
    assert set(BENCHMARKS) == {"physics", "kinematic", "render", "distributed", "peer", "compare"}
    with pytest.raises(SystemExit):
        main(["bench", "nonsense"])


def test_bench_all_leaves_out_the_peer_and_the_comparison_with_a_revision() -> None:
    assert target_names("all") == ["physics", "kinematic", "render", "distributed"]
    assert target_names("peer") == ["peer"]
    assert target_names("compare") == ["compare"]


def test_the_peer_target_says_how_to_set_the_peer_up(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="make bench-peer"):
        bench_peer(0.1, peer_python=tmp_path / "missing" / "python")
    # This interpreter has no Crazyflow: the peer script fails, and the error says where.
    with pytest.raises(RuntimeError, match="the peer benchmark failed") as failure:
        peer_rates(Path(sys.executable), 0.1, ((1, 1),))
    assert "crazyflow" in str(failure.value) or "jax" in str(failure.value)


def test_the_peer_comparison_times_our_stack_on_every_core() -> None:
    rate, threads = stack_rate(1, 2, 0.1)
    assert rate > 0.0 and threads == resolved_threads(None)


@pytest.mark.skipif(not DEFAULT_PEER_PYTHON.exists(), reason="needs `make bench-peer`'s .venv-peer")
def test_bench_peer_end_to_end(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    peer_python = DEFAULT_PEER_PYTHON.absolute()
    monkeypatch.chdir(tmp_path)
    figures = bench_peer(0.3, peer_python)
    assert not list(tmp_path.iterdir())  # MuJoCo's log of the peer's model building stays out
    assert [(row["worlds"], row["drones_per_world"]) for row in figures["configs"]] == list(
        PEER_CONFIGS
    )
    assert figures["peer"]["versions"]["crazyflow"] == "0.4.0"
    for row in figures["configs"]:
        assert row["stack_steps_per_s"] > 0 < row["peer_steps_per_s"]
        assert abs(row["peer_mean_altitude_m"] - 1.0) < 0.2  # the peer's drones hover
    print_peer(figures)
    assert "crazyflow 0.4.0" in capsys.readouterr().out


def fake_run(seconds: float, **options: Any) -> dict[str, Any]:
    return {"seconds": seconds, **options}


def fake_show(figures: dict[str, Any]) -> None:
    print("fake table", sorted(figures))


def test_bench_command_passes_seconds_and_target_options(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(BENCHMARKS, "fake", (__name__, "fake_run", "fake_show"))
    monkeypatch.setitem(TARGET_OPTIONS, "fake", ("repeats", "sweep"))
    assert main(["bench", "fake", "--json", "--seconds", "0.5", "--repeats", "3"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["seconds"] == 0.5 and figures["repeats"] == 3
    assert figures["sweep"].endswith("tiny.toml")
    assert main(["bench", "fake"]) == 0
    assert capsys.readouterr().out == "fake table ['repeats', 'seconds', 'sweep']\n"
    assert main(["bench", "fake", "--seconds", "0"]) == 2
    assert "--seconds must be > 0" in capsys.readouterr().err


def test_training_figure_refuses_a_run_that_never_learned() -> None:
    from maup_mj.bench.training import bench_training

    with pytest.raises(RuntimeError, match="no update"):
        bench_training(1, worlds=1, slots=2, batch_size=1000)
    with pytest.raises(ValueError, match="learning_rounds"):
        bench_training(0)
