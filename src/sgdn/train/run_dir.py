"""The run directory of a training run: what :func:`sgdn.train.trainer.fit` writes, and resume.

::

    RUN_DIR/config.yaml            the resolved ExperimentConfig
    RUN_DIR/splits/train.txt       image ids, one a line (and val.txt)
    RUN_DIR/metrics.csv            one row per epoch (loss terms, validation accuracy, speed)
    RUN_DIR/tensorboard/           TensorBoard events
    RUN_DIR/curves.png             training curves
    RUN_DIR/checkpoints/last.pt    written every train.checkpoint_every epochs (resume from it)
    RUN_DIR/checkpoints/best.pt    best validation accuracy so far

Every file is written atomically (:mod:`sgdn.io`), so a crash leaves the previous version.
Only rank 0 writes.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path
from typing import Any

from sgdn.checkpoint import load_checkpoint, save_checkpoint, set_rng_state, unwrap_model
from sgdn.config import ExperimentConfig, dump_config
from sgdn.extras import MissingExtra, require
from sgdn.io import atomic_write, atomic_write_text, check_writable, remove_stale_temporaries
from sgdn.model.losses import LOSS_TERMS
from sgdn.train.averaging import TRAIN_WEIGHTS, averaged_or_trained

CSV_COLUMNS = (
    "epoch",
    "lr",
    *(f"train_{t}" for t in LOSS_TERMS),
    *(f"val_{t}" for t in LOSS_TERMS),
    "val_accuracy",
    "samples_per_s",
    "data_wait_fraction",
    "seconds",
)


class RunDirectory:
    """One run's folder (layout in the module docstring).

    ``history`` holds one dict per epoch (the CSV's columns and more); ``best`` is
    ``{"accuracy", "epoch"}`` of the best validation so far.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.history: list[dict] = []
        self.best: dict[str, Any] = {"accuracy": -1.0, "epoch": None}
        self._writer = None

    @property
    def last_checkpoint(self) -> Path:
        return self.path / "checkpoints" / "last.pt"

    @property
    def best_checkpoint(self) -> Path:
        return self.path / "checkpoints" / "best.pt"

    OUTPUTS = ("config.yaml", "splits", "metrics.csv", "tensorboard", "curves.png", "checkpoints")
    """What a run writes into its folder (and ``overwrite`` deletes)."""

    def claim(self, overwrite: bool = False) -> None:
        """Make sure a new run does not mix with or replace an earlier one.

        A folder that is missing or holds no file (empty folders only: what a run that stopped
        on a bad argument left) is fine. One with files is refused (they would be overwritten
        and TensorBoard would mix runs), unless ``overwrite``: then this run's outputs
        (:attr:`OUTPUTS`) are deleted; other files stay.
        """
        if self.path.exists() and not self.path.is_dir():
            raise NotADirectoryError(f"run directory {self.path} is a file")
        if not self.path.is_dir() or not any(not p.is_dir() for p in self.path.rglob("*")):
            return
        if not overwrite:
            raise FileExistsError(
                f"run directory {self.path} is not empty: continue its run with "
                f"sgdn train --resume {self.path}, choose a new --out, or pass --overwrite "
                "to delete its checkpoints, metrics and events"
            )
        for name in self.OUTPUTS:
            target = self.path / name
            if target.is_dir():
                shutil.rmtree(target)
            elif target.exists():
                target.unlink()

    def check_writable(self) -> None:
        """Refuse, before any training, a run folder or ``checkpoints/`` that cannot be written
        (a resumed run's too)."""
        for path in (self.path / "config.yaml", self.last_checkpoint):
            check_writable(path)

    def prepare(self, cfg: ExperimentConfig, train_ids: list[str], val_ids: list[str]) -> None:
        """Write the resolved config and the split lists; clear temporary files a killed
        checkpoint write left behind."""
        self.path.mkdir(parents=True, exist_ok=True)
        for folder in (self.path, self.path / "checkpoints"):
            remove_stale_temporaries(folder)
        atomic_write_text(self.path / "config.yaml", dump_config(cfg))
        splits = self.path / "splits"
        atomic_write_text(splits / "train.txt", "".join(f"{i}\n" for i in train_ids))
        atomic_write_text(splits / "val.txt", "".join(f"{i}\n" for i in val_ids))

    def open_tensorboard(self, first_epoch: int) -> str | None:
        """Start the TensorBoard writer; events after ``first_epoch`` of an earlier try go.

        Without the tensorboard extra no events are written (metrics.csv and curves.png are):
        returns the line that says so, else None."""
        try:
            require("tensorboard", "tensorboard")
        except MissingExtra as missing:
            return f"no TensorBoard events (metrics.csv and curves.png are written): {missing}"
        from torch.utils.tensorboard import SummaryWriter

        self._writer = SummaryWriter(str(self.path / "tensorboard"), purge_step=first_epoch)
        return None

    def write_epoch(
        self, row: dict, model, optimizer, scheduler, cfg: ExperimentConfig, average=None
    ) -> None:
        """Record one epoch: TensorBoard, checkpoints (best when it improved, last), CSV, curves.

        With ``average`` (:class:`sgdn.train.averaging.WeightAverage`) the checkpoints' ``model``
        is the averaged network and ``last.pt`` carries the trained weights beside it."""
        self.history.append(row)
        if self._writer is not None:
            for key, value in row.items():
                if key != "epoch" and isinstance(value, int | float) and math.isfinite(value):
                    self._writer.add_scalar(key.replace("_", "/", 1), value, row["epoch"])
            self._writer.flush()
        epoch = row["epoch"]
        saved = averaged_or_trained(model, average)
        if row.get("val_accuracy") is not None and row["val_accuracy"] > self.best["accuracy"]:
            self.best = {"accuracy": row["val_accuracy"], "epoch": epoch}
            save_checkpoint(self.best_checkpoint, saved, None, None, epoch, cfg, self._extra())
        if epoch % cfg.train.checkpoint_every == 0 or epoch == cfg.train.epochs:
            extra = self._extra() | ({} if average is None else average.extra_state())
            save_checkpoint(self.last_checkpoint, saved, optimizer, scheduler, epoch, cfg, extra)
        write_metrics_csv(self.path / "metrics.csv", self.history)
        plot_curves(self.path / "curves.png", self.history)

    def _extra(self) -> dict:
        return {"history": self.history, "best": self.best}

    def restore(self, model, optimizer, scheduler, cfg: ExperimentConfig, average=None) -> int:
        """Load ``last.pt`` into the model (and ``average``), optimizer, scheduler and RNGs, and
        the history and best so far; returns the number of epochs completed."""
        path = self.last_checkpoint
        state = load_checkpoint(path, map_location="cpu")
        stored = state["config"]["model"]
        current = dataclasses.asdict(cfg.model)
        differs = [
            k for k in stored if k not in ("pretrained", "backbone_weights", "init_weights")
            and _plain(stored[k]) != _plain(current.get(k))
        ]  # fmt: skip
        if differs:
            raise ValueError(f"{path}: the checkpoint's model differs from the config in {differs}")
        extra = state.get("extra", {})
        if average is None:
            if TRAIN_WEIGHTS in extra:
                raise ValueError(
                    f"{path}: the checkpoint was written with train.ema_decay (its model is the "
                    "average): resume it with the same train.ema_decay"
                )
            unwrap_model(model).load_state_dict(state["model"])
        else:
            average.restore(state["model"], extra, str(path))
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        set_rng_state(state["rng"])
        self.best = dict(extra.get("best") or {"accuracy": -1.0, "epoch": None})
        self.history = list(extra.get("history", []))
        return int(state["epoch"])

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def _plain(value):
    return list(value) if isinstance(value, tuple | list) else value


def write_metrics_csv(path: Path, history: list[dict]) -> None:
    """All epochs so far as CSV (rewritten atomically, so a resumed run continues the file)."""
    lines = [",".join(CSV_COLUMNS)]
    for row in history:
        lines.append(",".join(_csv_value(row.get(c)) for c in CSV_COLUMNS))
    atomic_write_text(path, "\n".join(lines) + "\n")


def _csv_value(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def plot_curves(path: Path, history: list[dict]) -> None:
    """PNG of the loss terms (train and validation) and the validation accuracy per epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_loss, ax_acc) = plt.subplots(1, 2, figsize=(11, 4))
    epochs = [row["epoch"] for row in history]
    for term in LOSS_TERMS:
        ax_loss.plot(epochs, [row[f"train_{term}"] for row in history], label=f"train {term}")
    val_rows = [row for row in history if row.get("val_total") is not None]
    ax_loss.plot(
        [r["epoch"] for r in val_rows],
        [r["val_total"] for r in val_rows],
        "k--o",
        label="val total",
    )
    ax_loss.set(xlabel="epoch", ylabel="loss", title="loss terms")
    ax_loss.set_yscale("log")
    ax_loss.legend(fontsize=8)
    ax_acc.plot([r["epoch"] for r in val_rows], [100 * r["val_accuracy"] for r in val_rows], "g-o")
    ax_acc.set(xlabel="epoch", ylabel="accuracy (%)", title="validation (rectangle metric)")
    ax_acc.set_ylim(0, 100)
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))
    plt.close(fig)
