"""A training run's folder is never lost by accident: --overwrite deletes the old run only
once the new one has started, a finished run resumes to "nothing to do", and a run's own
options (--overwrite, a target that is not a whole number of rounds) do not stop it from
being resumed."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from helpers import tiny_args
from maup_mj.train.trainer import train


def _files(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny run (2 rounds of 4 worlds)."""
    out = tmp_path_factory.mktemp("finished")
    train(tiny_args(out))
    return out


def test_overwrite_with_a_bad_input_keeps_the_old_run(finished: Path, tmp_path: Path) -> None:
    before = _files(finished)
    bad = tmp_path / "not_a_checkpoint.pt"
    bad.write_text("not a torch file")
    with pytest.raises(ValueError, match="not_a_checkpoint"):
        train(tiny_args(finished, overwrite=True, init_from=str(bad)))
    assert _files(finished) == before


def test_resuming_a_finished_run_changes_nothing(finished: Path, capsys) -> None:
    before = _files(finished)
    summary = train(tiny_args(finished, resume=True))
    assert "nothing to do" in capsys.readouterr().err
    assert summary["final_eval"] is not None
    assert summary == json.loads((finished / "summary.json").read_text())
    assert _files(finished) == before


def test_a_run_started_with_overwrite_resumes(tmp_path: Path) -> None:
    first = tiny_args(tmp_path, episodes=4)
    train(first)
    train(replace(first, overwrite=True))  # replaces the run; args.json records --overwrite
    summary = train(tiny_args(tmp_path, episodes=8, resume=True))
    assert summary["episodes"] == 8 and summary["final_eval"]["episode"] == 8


def test_a_target_that_is_not_whole_rounds_trains_whole_rounds_and_resumes(
    tmp_path: Path, capsys
) -> None:
    summary = train(tiny_args(tmp_path, episodes=3))
    assert summary["episodes"] == 4
    assert "--episodes 3 rounds up to 4" in capsys.readouterr().err
    resumed = train(tiny_args(tmp_path, episodes=3, resume=True))  # the stored target
    assert resumed["episodes"] == 4


def test_best_checkpoint_ranks_staying_longer_above_leaving_early() -> None:
    from maup_mj.train.episodes import improves_on

    left_early = {"out_of_area": 2, "slots_flown": 3.0, "ratio": 0.4}
    left_late = {"out_of_area": 2, "slots_flown": 9.0, "ratio": 0.9}
    stayed = {"out_of_area": 0, "slots_flown": 10.0, "ratio": 1.3}
    assert improves_on(left_late, left_early) and not improves_on(left_early, left_late)
    assert improves_on(stayed, left_late)
    assert improves_on({**stayed, "ratio": 1.2}, stayed)  # same UAVs and slots: the ratio
    old_best = {"out_of_area": 0, "ratio": 1.3}  # logged before slots_flown existed
    assert improves_on({**stayed, "ratio": 1.2}, old_best)
    assert not improves_on(stayed, old_best)


def test_a_physics_run_logs_the_ratio_to_the_physics_bound(tmp_path: Path) -> None:
    from maup_mj.reporting import read_csv_rows

    train(tiny_args(tmp_path, backend="mujoco", episodes=2, worlds=2, eval_episodes=2, slots=3))
    (row,) = read_csv_rows(tmp_path / "eval.csv")
    # The same energy over the lower of the two bounds: the physics one (149 W hover).
    assert row["physics_ratio"] > row["ratio"] > 0.0


def test_a_finished_run_whose_summary_was_lost_evaluates_once_more(tmp_path: Path) -> None:
    from maup_mj.reporting import read_csv_rows

    first = train(tiny_args(tmp_path))
    (tmp_path / "summary.json").unlink()
    again = train(tiny_args(tmp_path, resume=True))
    assert again["final_eval"] == first["final_eval"]  # deterministic: the same evaluation
    assert len(read_csv_rows(tmp_path / "eval.csv")) == 2  # logged once, not again
    assert json.loads((tmp_path / "summary.json").read_text())["final_eval"] is not None
