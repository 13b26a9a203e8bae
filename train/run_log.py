"""The logs of a training run: ``train.csv`` (one row per round), ``eval.csv`` (one row per
evaluation), TensorBoard scalars (``tensorboard/``) and the progress bar.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from maup_mj.train.episodes import RoundStats
from tqdm.auto import tqdm

from maup_mj.atomic import write_csv
from maup_mj.progress import show_progress

TRAIN_SCALARS = (
    "energy_j",
    "ratio",
    "out_of_area",
    "return",
    "distance_m",
    "slots_flown",
    "noise_std",
    "critic_loss",
    "actor_loss",
    "q_mean",
)
"""Per-round values written to TensorBoard (train.csv holds these and more)."""


class CsvLog:
    """Rows of scalars in a CSV file, rewritten atomically (:mod:`maup_mj.atomic`) after
    each row, so an interrupt or a full disk never leaves a half-written log."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._columns: list[str] | None = None
        self._rows: list[dict[str, Any]] = []
        if path.exists() and path.stat().st_size > 0:
            with path.open(newline="") as handle:
                reader = csv.DictReader(handle)
                self._columns = list(reader.fieldnames or [])
                self._rows = list(reader)

    def drop_after(self, episode: int) -> None:
        """Remove rows logged after ``episode`` (a resumed run repeats them)."""
        if self._columns is None:
            return
        self._rows = [row for row in self._rows if float(row["episode"]) <= episode]
        self._flush()

    def write(self, row: dict[str, float | int | str]) -> None:
        """Append ``row`` (its keys fix the columns of a new file)."""
        if self._columns is None:
            self._columns = list(row)
        self._rows.append(dict(row))
        self._flush()

    def _flush(self) -> None:
        assert self._columns is not None
        write_csv(self.path, self._rows, header=self._columns)


class _NoWriter:
    """Stand-in for SummaryWriter when TensorBoard logging is off."""

    def add_scalar(self, *args: Any, **kwargs: Any) -> None:
        pass

    def close(self) -> None:
        pass


LEARNER_METRICS = ("critic_loss", "actor_loss", "q_mean", "target_mean")
"""Learner metrics of train.csv, empty until the learner has made an update."""
EVAL_SCALARS = ("energy_j", "ratio", "out_of_area", "physics_ratio")
"""Evaluation values written to TensorBoard when the evaluation has them (eval.csv holds
these and more; ``physics_ratio`` exists on MuJoCo only)."""


def round_row(
    stats: RoundStats,
    *,
    episodes: int,
    round_number: int,
    updates: int,
    wall_s: float,
    noise_std: float,
    bound_j: float,
) -> dict[str, Any]:
    """The train.csv row of a round that ended after ``episodes`` episodes (per world)."""
    return {
        "episode": episodes,
        "round": round_number,
        "updates": updates,
        "wall_s": round(wall_s, 3),
        "steps": stats.steps,
        "update_s": round(stats.update_s, 6),
        "noise_std": round(noise_std, 5),
        "energy_j": float(stats.energy_j.mean()),
        "ratio": float(stats.energy_j.mean() / bound_j),
        "out_of_area": stats.out_of_area,
        "return": float(stats.returns.sum(axis=1).mean()),
        "distance_m": stats.mean_distance_m,
        "slots_flown": stats.mean_slots,
        **{key: stats.metrics.get(key, "") for key in LEARNER_METRICS},
    }


@dataclass
class RunLogs:
    """The CSV logs, TensorBoard writer and progress bar of one training run."""

    train: CsvLog
    evaluation: CsvLog
    writer: Any
    bar: Any

    @classmethod
    def open(
        cls,
        out: Path,
        *,
        tensorboard: bool,
        progress: bool | None,
        label: str,
        episodes: int,
        done: int,
    ) -> RunLogs:
        """Logs in ``out`` of a run of ``episodes`` episodes of which ``done`` are trained
        (rows after ``done``, which a resumed run repeats, are dropped; a new run has none).

        Args:
            tensorboard: Write TensorBoard scalars (else a writer that does nothing).
            progress: Show the progress bar (None: when stderr is a terminal and CI is unset).
            label: Progress bar text.
        """
        train, evaluation = CsvLog(out / "train.csv"), CsvLog(out / "eval.csv")
        train.drop_after(done)
        evaluation.drop_after(done)
        writer = _open_writer(out / "tensorboard") if tensorboard else _NoWriter()
        bar = tqdm(
            total=episodes, initial=done, unit="ep", desc=label, disable=not show_progress(progress)
        )
        return cls(train, evaluation, writer, bar)

    def log_round(self, row: dict[str, Any], worlds: int, noise_std: float) -> None:
        """Append a :func:`round_row` and advance the bar by the round's ``worlds`` episodes
        (showing the unrounded exploration ``noise_std``)."""
        self.train.write(row)
        for key in TRAIN_SCALARS:
            if isinstance(row[key], int | float):
                self.writer.add_scalar(f"train/{key}", row[key], row["episode"])
        self.bar.update(worlds)
        # "ratio" is against eq. 5's bound, also on MuJoCo (where the physics bound is lower).
        self.bar.set_postfix(
            eq5_ratio=f"{row['ratio']:.4f}", out=row["out_of_area"], noise=f"{noise_std:.3f}"
        )

    def log_evaluation(self, record: dict[str, Any]) -> None:
        """Append an evaluation record (with its ``episode``)."""
        self.evaluation.write(record)
        for key in EVAL_SCALARS:
            if key in record:
                self.writer.add_scalar(f"eval/{key}", record[key], record["episode"])

    def close(self) -> None:
        """Close the bar and the writer (the CSV files are complete after every row)."""
        self.bar.close()
        self.writer.close()


def _open_writer(folder: Path) -> Any:
    """A TensorBoard ``SummaryWriter`` on ``folder`` (tensorboard imported only when used)."""
    from torch.utils.tensorboard import SummaryWriter

    return SummaryWriter(str(folder))
