"""Training and validation of SGDN (paper section V-C), from a laptop CPU to several GPUs.

* :func:`train_one_epoch` and :func:`evaluate` are short and return dicts;
* :func:`fit` runs an experiment into a run directory::

    RUN_DIR/config.yaml            the resolved ExperimentConfig
    RUN_DIR/splits/train.txt       image ids, one a line (and val.txt)
    RUN_DIR/metrics.csv            one row per epoch (loss terms, validation accuracy, speed)
    RUN_DIR/tensorboard/           TensorBoard events
    RUN_DIR/curves.png             training curves
    RUN_DIR/checkpoints/last.pt    written every epoch (resume from it)
    RUN_DIR/checkpoints/best.pt    best validation accuracy so far

Validation uses the rectangle metric (:mod:`sgdn.metric`) on the un-augmented held-out split:
the eval transform's crop, the best grasp per image (:func:`sgdn.detect.postprocess.best_grasps`,
network-input pixels), mapped back to original pixels through the inverse of the batch's
``affine``, compared with ``dataset.ground_truth(image_id)``.

Under ``torchrun`` (``WORLD_SIZE > 1``) the process group is NCCL on GPU and gloo on CPU; a
:class:`~torch.utils.data.distributed.DistributedSampler` splits the training data; rank 0
validates and writes every file. Determinism: the sampler order, the augmentation draws and
dropout are seeded from ``(train.seed, epoch)``, so a resumed run continues exactly.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader, Dataset
from torch.utils.data.distributed import DistributedSampler

from sgdn.config import ExperimentConfig, dump_config
from sgdn.geometry import DEFAULT_BASE_PX
from sgdn.io import atomic_write, atomic_write_text
from sgdn.metric import MetricSettings, evaluate_predictions
from sgdn.model import build_model
from sgdn.model.losses import LOSS_TERMS, SGDNLoss, check_finite
from sgdn.train.checkpoint import load_checkpoint, save_checkpoint, set_rng_state, unwrap_model

TERMS = ("confidence", "angle", "width", "total")


# --------------------------------------------------------------------------------------------
# Devices, precision, distributed


@dataclasses.dataclass
class Runtime:
    """Where and how this process trains."""

    device: torch.device
    amp_dtype: torch.dtype | None  # bf16 autocast on GPU, None = float32
    channels_last: bool
    rank: int = 0
    world_size: int = 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def resolve_device(name: str = "auto") -> torch.device:
    """``"auto"``: CUDA when available (the local rank's GPU under torchrun), else CPU."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    device = torch.device(name)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"train.device={name!r} but no CUDA device is available")
        if device.index is None:
            device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", 0)))
    return device


def make_runtime(cfg: ExperimentConfig) -> Runtime:
    """Device, precision and process group of this process (``torchrun`` sets WORLD_SIZE)."""
    device = resolve_device(cfg.train.device)
    amp_dtype = None
    if device.type == "cuda" and cfg.train.amp in ("auto", "bf16"):
        if torch.cuda.is_bf16_supported():
            amp_dtype = torch.bfloat16
        elif cfg.train.amp == "bf16":
            raise ValueError("train.amp=bf16 but this GPU does not support bfloat16")
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if world_size > 1 and not dist.is_initialized():
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    channels_last = cfg.train.channels_last and device.type == "cuda"
    return Runtime(device, amp_dtype, channels_last, rank, world_size)


def _autocast(runtime: Runtime):
    if runtime.amp_dtype is None:
        return contextlib.nullcontext()
    return torch.autocast(device_type=runtime.device.type, dtype=runtime.amp_dtype)


def _all_reduce_mean(values: torch.Tensor, runtime: Runtime) -> torch.Tensor:
    if runtime.distributed:
        values = values.clone()
        dist.all_reduce(values)
        values /= runtime.world_size
    return values


def epoch_seed(seed: int, epoch: int) -> int:
    """The seed of one epoch (sampler order, augmentation, dropout)."""
    return (int(seed) * 1_000_003 + int(epoch)) % (2**63 - 1)


# --------------------------------------------------------------------------------------------
# Data


def split_indices(dataset, cfg: ExperimentConfig) -> tuple[list[int], list[int]]:
    """Train and held-out positions of ``dataset`` for ``cfg.data`` (split, fraction, seed).

    Uses :func:`sgdn.data.splits.make_split`: image-wise shuffles image ids; object-wise holds
    out whole objects and refuses datasets without object ids.
    """
    from sgdn.data.splits import make_split

    split = make_split(dataset, cfg.data.split, cfg.data.test_fraction, cfg.data.split_seed)
    return split.indices(dataset)


def target_datasets(
    cfg: ExperimentConfig, train_source, val_source, train_indices, val_indices
) -> tuple[Dataset, Dataset]:
    """Train (augmented) and validation (eval crop, never augmented) target datasets."""
    from sgdn.data.pipeline import GraspTargetDataset
    from sgdn.data.transforms import build_eval_transform, build_train_transform

    augment = cfg.data.augment
    if augment.crop_size != cfg.model.input_size:
        raise ValueError(
            f"data.augment.crop_size ({augment.crop_size}) must equal model.input_size "
            f"({cfg.model.input_size}): the crop is the network input"
        )
    eval_transform = build_eval_transform(cfg.model.input_size, cfg.data.eval_crop, augment.scale)
    train = GraspTargetDataset(train_source, build_train_transform(augment), train_indices)
    val = GraspTargetDataset(val_source, eval_transform, val_indices)
    return train, val


class EpochIndexSampler(torch.utils.data.Sampler):
    """Yields ``(epoch, index)`` pairs of a :class:`DistributedSampler` (this rank's share).

    Carrying the epoch with every index lets :class:`SeededItems` seed each item from
    ``(seed, epoch, index)`` inside persistent worker processes.
    """

    def __init__(self, sampler: DistributedSampler) -> None:
        self.sampler = sampler
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)
        self.sampler.set_epoch(epoch)

    def __iter__(self):
        return ((self.epoch, int(i)) for i in self.sampler)

    def __len__(self) -> int:
        return len(self.sampler)


class SeededItems(Dataset):
    """``items[(epoch, i)] = dataset[i]`` drawn with torch's RNG seeded by (seed, epoch, i).

    Augmentation is then a function of the seed, the epoch and the image alone: identical with
    any number of workers or ranks, and after a resume. The caller's RNG is left untouched.
    """

    def __init__(self, dataset: Dataset, seed: int) -> None:
        self.dataset = dataset
        self.seed = int(seed)

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, key):
        epoch, index = key
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed((epoch_seed(self.seed, epoch) * 1_000_003 + int(index)) % 2**63)
            return self.dataset[index]


def _loader(dataset, runtime: Runtime, cfg: ExperimentConfig, sampler=None, drop_last=False):
    workers = int(cfg.train.num_workers)
    if workers > 0:
        # forked workers set cv2 to one thread (sgdn.data.pipeline); doing that in a child of
        # a process whose cv2 thread pool has run hangs, so shrink the pool before the fork
        import cv2

        cv2.setNumThreads(1)
    return DataLoader(
        dataset,
        batch_size=cfg.train.batch_size,
        sampler=sampler,
        shuffle=False,
        num_workers=workers,
        pin_memory=runtime.device.type == "cuda",
        drop_last=drop_last,
        persistent_workers=workers > 0,  # no worker start-up wait at each epoch
        prefetch_factor=4 if workers > 0 else None,
    )


def train_loader(dataset, runtime: Runtime, cfg: ExperimentConfig) -> DataLoader:
    """This rank's shuffled share of ``dataset``; call ``loader.sampler.set_epoch(e)`` first.

    Order and augmentation are seeded by ``(train.seed, epoch)``; workers persist across
    epochs and prefetch 4 batches each.
    """
    sampler = DistributedSampler(
        dataset, runtime.world_size, runtime.rank, shuffle=True, seed=cfg.train.seed
    )
    if len(sampler) < 2:
        raise ValueError(
            f"each process needs >= 2 training images per epoch (BatchNorm); this one has "
            f"{len(sampler)} of {len(dataset)}"
        )
    # BatchNorm needs >= 2 samples: drop a last short batch when there are full ones.
    drop_last = len(sampler) >= cfg.train.batch_size
    items = SeededItems(dataset, cfg.train.seed)
    return _loader(items, runtime, cfg, EpochIndexSampler(sampler), drop_last)


def _any_rank(flag: bool, runtime: Runtime) -> bool:
    """True when ``flag`` is true on any rank (so every rank takes the same branch)."""
    if not runtime.distributed:
        return bool(flag)
    value = torch.tensor([float(flag)], device=runtime.device)
    dist.all_reduce(value, op=dist.ReduceOp.MAX)
    return bool(value.item() > 0)


def _to_device(batch: Mapping[str, torch.Tensor], runtime: Runtime):
    device = runtime.device
    moved = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
    images = moved["image"].float().div_(255.0)
    if runtime.channels_last:
        images = images.contiguous(memory_format=torch.channels_last)
    return images, moved


# --------------------------------------------------------------------------------------------
# One epoch, one validation


def train_one_epoch(
    model: nn.Module,
    loss_fn: SGDNLoss,
    loader: Iterable,
    optimizer: torch.optim.Optimizer,
    runtime: Runtime,
    epoch: int,
    max_steps: int | None = None,
    deadline: float | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """One pass over ``loader``; returns mean loss terms, samples/s, data-wait share, indices.

    Stops with ``FloatingPointError`` naming the term when a loss is not finite (checked on
    the values averaged over all ranks, so every rank stops together).
    """
    model.train()
    sums = torch.zeros(len(TERMS), dtype=torch.float64)
    steps = samples = 0
    wait = 0.0
    seen: list[int] = []
    bar = _progress(loader, epoch, progress and runtime.is_main)
    start = fetched = time.perf_counter()
    for batch in bar:
        wait += time.perf_counter() - fetched
        images, targets = _to_device(batch, runtime)
        with _autocast(runtime):
            outputs = model(images)
        terms = loss_fn(outputs, targets)
        optimizer.zero_grad(set_to_none=True)
        terms["total"].backward()
        values = _all_reduce_mean(torch.stack([terms[t].detach().float() for t in TERMS]), runtime)
        check_finite(
            dict(zip(TERMS, values, strict=True)), f"at epoch {epoch + 1} step {steps + 1}"
        )
        optimizer.step()
        sums += values.double().cpu()
        steps += 1
        samples += images.shape[0]
        seen.extend(batch["index"].tolist())
        elapsed = time.perf_counter() - start
        if hasattr(bar, "set_postfix"):
            bar.set_postfix(loss=f"{sums[3] / steps:.4f}", samples_s=f"{samples / elapsed:.1f}")
        late = deadline is not None and time.time() > deadline
        if (max_steps and steps >= max_steps) or _any_rank(late, runtime):
            break
        fetched = time.perf_counter()
    seconds = time.perf_counter() - start
    means = (sums / max(steps, 1)).tolist()
    result = {f"train_{t}": means[i] for i, t in enumerate(TERMS)}
    result.update(
        steps=steps,
        samples=samples * runtime.world_size,
        seconds=seconds,
        samples_per_s=samples * runtime.world_size / max(seconds, 1e-9),
        data_wait_fraction=wait / max(seconds, 1e-9),
        seen_indices=seen,
    )
    return result


@torch.no_grad()
def evaluate(
    model: nn.Module,
    loss_fn: SGDNLoss,
    loader: Iterable,
    dataset,
    runtime: Runtime,
    confidence_threshold: float = 0.5,
    settings: MetricSettings | None = None,
    base_px: float = DEFAULT_BASE_PX,
) -> dict[str, Any]:
    """Validation loss terms and rectangle-metric accuracy of the best grasp per image.

    ``dataset`` is the original (untransformed) dataset: ``image_ids[index]`` names the image
    of each batch item and ``ground_truth(image_id)`` is in original pixels.
    """
    model.eval()
    sums = torch.zeros(len(TERMS), dtype=torch.float64)
    steps = 0
    predictions: dict[str, list] = {}
    for batch in loader:
        images, targets = _to_device(batch, runtime)
        with _autocast(runtime):
            outputs = model(images)
        terms = loss_fn(outputs, targets)
        sums += torch.stack([terms[t].float() for t in TERMS]).double().cpu()
        steps += 1
        predictions.update(
            batch_predictions(outputs, batch, dataset, confidence_threshold, base_px)
        )
    truth = {image_id: dataset.ground_truth(image_id) for image_id in predictions}
    metric = evaluate_predictions(predictions, truth, settings or MetricSettings())
    means = (sums / max(steps, 1)).tolist()
    result = {f"val_{t}": means[i] for i, t in enumerate(TERMS)}
    result.update(
        val_accuracy=metric["accuracy"],
        val_images=metric["num_images"],
        val_no_grasp=sum(1 for g in predictions.values() if not g),
    )
    return result


def gripper_base_px(cfg: ExperimentConfig, dataset) -> float:
    """Triangle base ``d`` in original pixels: ``data.gripper_base_px``, else the dataset's
    (synthetic scenes scale it with their size), else the paper's 40 px."""
    if cfg.data.gripper_base_px is not None:
        return float(cfg.data.gripper_base_px)
    if getattr(dataset, "gripper_base_px", None) is not None:
        return float(dataset.gripper_base_px)
    scene_cfg = getattr(dataset, "cfg", None)
    if hasattr(scene_cfg, "gripper_px"):
        return float(scene_cfg.gripper_px().base_px)
    return float(DEFAULT_BASE_PX)


def batch_predictions(
    outputs,
    batch: Mapping[str, torch.Tensor],
    dataset,
    confidence_threshold: float = 0.5,
    base_px: float = DEFAULT_BASE_PX,
) -> dict[str, list]:
    """``{image_id: [best grasp in original pixels]}`` (``[]``: no pixel above the threshold).

    The best grasp per image comes in network-input pixels from
    :func:`sgdn.detect.postprocess.best_grasps` and is mapped back through the inverse of the
    batch's ``affine`` (original pixel -> input pixel) with :func:`map_grasp`; its base is
    ``base_px`` (original pixels: the gripper's, not the network's).
    """
    from sgdn.data.affine import invert_affine, map_grasp
    from sgdn.detect.postprocess import best_grasps

    predictions = {}
    grasps = best_grasps(outputs, confidence_threshold=confidence_threshold)
    for grasp, affine, index in zip(grasps, batch["affine"], batch["index"], strict=True):
        image_id = dataset.image_ids[int(index)]
        back = invert_affine(affine.double().cpu().numpy())
        if grasp is None:
            predictions[image_id] = []
        else:
            predictions[image_id] = [dataclasses.replace(map_grasp(grasp, back), base=base_px)]
    return predictions


def _progress(loader, epoch: int, enabled: bool):
    if not enabled:
        return loader
    from tqdm.auto import tqdm

    return tqdm(loader, desc=f"epoch {epoch + 1}", leave=False, dynamic_ncols=True)


# --------------------------------------------------------------------------------------------
# Run directory outputs

CSV_COLUMNS = (
    "epoch",
    "lr",
    *(f"train_{t}" for t in TERMS),
    *(f"val_{t}" for t in TERMS),
    "val_accuracy",
    "samples_per_s",
    "data_wait_fraction",
    "seconds",
)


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
    for term in TERMS:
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


def _tensorboard(run_dir: Path, purge_step: int | None):
    from torch.utils.tensorboard import SummaryWriter

    return SummaryWriter(str(run_dir / "tensorboard"), purge_step=purge_step)


def _summary_line(row: dict, epochs: int, budget: str = "") -> str:
    """One log line per epoch; ``budget`` (e.g. ``"2.1/6.5 min"``) replaces ``/epochs``."""
    count = f"{row['epoch']} (time budget {budget})" if budget else f"{row['epoch']}/{epochs}"
    text = (
        f"epoch {count}  loss {row['train_total']:.4f} "
        f"(confidence {row['train_confidence']:.4f} angle {row['train_angle']:.4f} "
        f"width {row['train_width']:.4f})"
    )
    if row.get("val_total") is not None:
        text += f"  val loss {row['val_total']:.4f}  val acc {100 * row['val_accuracy']:.1f}%"
        if row.get("val_no_grasp"):
            text += f" ({row['val_no_grasp']}/{row['val_images']} without a grasp above threshold)"
    return text + (
        f"  lr {row['lr']:.3g}  {row['samples_per_s']:.1f} samples/s  {row['seconds']:.1f}s"
    )


def write_split_lists(run_dir: Path, train_ids: list[str], val_ids: list[str]) -> None:
    atomic_write_text(run_dir / "splits" / "train.txt", "".join(f"{i}\n" for i in train_ids))
    atomic_write_text(run_dir / "splits" / "val.txt", "".join(f"{i}\n" for i in val_ids))


# --------------------------------------------------------------------------------------------
# The whole run


def _scheduler(optimizer, cfg: ExperimentConfig):
    return torch.optim.lr_scheduler.MultiStepLR(
        optimizer, list(cfg.train.lr_milestones), gamma=cfg.train.lr_gamma
    )


def _sources(cfg, dataset, train_dataset, val_dataset):
    """(train source, val source, train indices, val indices) of the original datasets."""
    if (train_dataset is None) != (val_dataset is None):
        raise ValueError("pass both train_dataset and val_dataset, or neither")
    if train_dataset is not None:
        return train_dataset, val_dataset, None, None
    if dataset is None:
        if not cfg.data.spec:
            raise ValueError("no data: set data.spec (sgdn train --data FORMAT:PATH)")
        from sgdn.data import open_dataset

        dataset = open_dataset(cfg.data.spec)
    train_idx, val_idx = split_indices(dataset, cfg)
    return dataset, dataset, train_idx, val_idx


def fit(
    cfg: ExperimentConfig,
    out_dir: str | Path,
    resume: bool = False,
    progress: bool = True,
    dataset=None,
    train_dataset=None,
    val_dataset=None,
    log=print,
) -> dict[str, Any]:
    """Train ``cfg`` into the run directory ``out_dir`` (layout in the module docstring).

    Data: ``cfg.data.spec`` opened and split by ``cfg.data.split``; or ``dataset`` (split
    here); or ``train_dataset`` and ``val_dataset`` (original, untransformed sgdn datasets:
    ``len``, ``[i] -> Sample``, ``image_ids``, ``ground_truth(image_id)``). ``resume``
    continues from ``out_dir/checkpoints/last.pt`` (model, optimizer, scheduler, epoch, RNG).
    ``train.max_minutes`` caps the wall-clock time. Returns a summary dict (history, best).
    """
    started = time.time()
    run_dir = Path(out_dir)
    runtime = make_runtime(cfg)
    if runtime.device.type == "cpu":
        torch.set_flush_denormal(True)  # denormal floats slow CPU convolutions many times over
    torch.manual_seed(cfg.train.seed)
    train_src, val_src, train_idx, val_idx = _sources(cfg, dataset, train_dataset, val_dataset)
    train_set, val_set = target_datasets(cfg, train_src, val_src, train_idx, val_idx)
    model = build_model(cfg.model).to(runtime.device)
    if runtime.channels_last:
        model = model.to(memory_format=torch.channels_last)
    loss_fn = SGDNLoss(cfg.loss, cfg.model.num_angle_bins).to(runtime.device)
    optimizer = torch.optim.Adam(
        model.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay
    )
    scheduler = _scheduler(optimizer, cfg)
    start_epoch, history, best = 0, [], {"accuracy": -1.0, "epoch": None}
    if resume:
        start_epoch, history, best = _restore(run_dir, model, optimizer, scheduler, cfg)
        log(f"resuming {run_dir} after epoch {start_epoch}")
    trained = nn.parallel.DistributedDataParallel(model) if runtime.distributed else model
    if runtime.is_main:
        _prepare_run_dir(run_dir, cfg, train_set, val_set)
    writer = _tensorboard(run_dir, start_epoch + 1) if runtime.is_main else None
    deadline = started + 60 * cfg.train.max_minutes if cfg.train.max_minutes else None
    base_px = gripper_base_px(cfg, val_src)
    # what GraspDetector.from_checkpoint reads: the base in network-input pixels
    detector = {"base": base_px * cfg.data.augment.scale}
    if runtime.is_main:
        precision = "bf16" if runtime.amp_dtype is torch.bfloat16 else "float32"
        log(
            f"training {cfg.name}: {cfg.model.backbone}, k = {cfg.model.num_angle_bins}, "
            f"{cfg.model.input_size} px, on {runtime.device} ({precision}) x "
            f"{runtime.world_size} process(es); {len(train_set)} train / {len(val_set)} "
            f"validation images; run directory {run_dir}"
        )
    stopped, seen = "epochs", []
    loader = train_loader(train_set, runtime, cfg)
    val_loader = _loader(val_set, runtime, cfg) if runtime.is_main else None
    for epoch in range(start_epoch, cfg.train.epochs):
        torch.manual_seed(epoch_seed(cfg.train.seed, epoch))  # dropout
        loader.sampler.set_epoch(epoch)
        row = {"epoch": epoch + 1, "lr": optimizer.param_groups[0]["lr"]}
        row.update(
            train_one_epoch(
                trained, loss_fn, loader, optimizer, runtime, epoch,
                cfg.train.max_steps_per_epoch, deadline, progress,
            )
        )  # fmt: skip
        seen.append(row.pop("seen_indices"))
        scheduler.step()
        out_of_time = _any_rank(deadline is not None and time.time() > deadline, runtime)
        last = epoch + 1 == cfg.train.epochs or out_of_time
        if runtime.is_main and ((epoch + 1) % cfg.train.val_every == 0 or last):
            threshold = cfg.train.confidence_threshold
            row.update(
                evaluate(model, loss_fn, val_loader, val_src, runtime, threshold, None, base_px)
            )
        if runtime.is_main:
            history.append(row)
            best = _write_epoch(
                run_dir, row, history, best, model, optimizer, scheduler, cfg, writer, detector
            )
            budget = ""
            if deadline is not None:
                budget = f"{(time.time() - started) / 60:.1f}/{cfg.train.max_minutes:g} min"
            log(_summary_line(row, cfg.train.epochs, budget))
        if runtime.distributed:
            dist.barrier()
        if out_of_time:
            stopped = "max_minutes"
            break
    if writer is not None:
        writer.close()
    return {
        "run_dir": str(run_dir),
        "epochs_completed": history[-1]["epoch"] if history else start_epoch,
        "best_accuracy": best["accuracy"],
        "best_epoch": best["epoch"],
        "history": history,
        "stopped": stopped,
        "seen_indices": seen,
        "rank": runtime.rank,
        "model": model,
    }


def _prepare_run_dir(run_dir: Path, cfg: ExperimentConfig, train_set, val_set) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / "config.yaml", dump_config(cfg))
    train_ids = [train_set.dataset.image_ids[i] for i in train_set.indices]
    val_ids = [val_set.dataset.image_ids[i] for i in val_set.indices]
    write_split_lists(run_dir, train_ids, val_ids)


def _write_epoch(
    run_dir, row, history, best, model, optimizer, scheduler, cfg, writer, detector
) -> dict:
    """Metrics, curves, TensorBoard and checkpoints after one epoch (rank 0 only)."""
    for key, value in row.items():
        if key != "epoch" and isinstance(value, (int, float)) and math.isfinite(value):
            writer.add_scalar(key.replace("_", "/", 1), value, row["epoch"])
    writer.flush()
    if row.get("val_accuracy") is not None and row["val_accuracy"] > best["accuracy"]:
        best = {"accuracy": row["val_accuracy"], "epoch": row["epoch"]}
        extra = {"history": history, "best": best, "detector": detector}
        save_checkpoint(
            run_dir / "checkpoints" / "best.pt", model, None, None, row["epoch"], cfg, extra
        )
    extra = {"history": history, "best": best, "detector": detector}
    if row["epoch"] % cfg.train.checkpoint_every == 0 or row["epoch"] == cfg.train.epochs:
        save_checkpoint(
            run_dir / "checkpoints" / "last.pt",
            model,
            optimizer,
            scheduler,
            row["epoch"],
            cfg,
            extra,
        )
    write_metrics_csv(run_dir / "metrics.csv", history)
    plot_curves(run_dir / "curves.png", history)
    return best


def _restore(run_dir: Path, model, optimizer, scheduler, cfg: ExperimentConfig):
    """Load ``last.pt`` into the model/optimizer/scheduler; (epoch, history, best)."""
    path = run_dir / "checkpoints" / "last.pt"
    state = load_checkpoint(path, map_location="cpu")
    stored = state["config"]["model"]
    current = dataclasses.asdict(cfg.model)
    differs = [
        k for k in stored if k not in ("pretrained", "backbone_weights")
        and _plain(stored[k]) != _plain(current.get(k))
    ]  # fmt: skip
    if differs:
        raise ValueError(f"{path}: the checkpoint's model differs from the config in {differs}")
    unwrap_model(model).load_state_dict(state["model"])
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    set_rng_state(state["rng"])
    extra = state.get("extra", {})
    best = dict(extra.get("best") or {"accuracy": -1.0, "epoch": None})
    return int(state["epoch"]), list(extra.get("history", [])), best


def _plain(value):
    return list(value) if isinstance(value, (tuple, list)) else value


__all__ = [
    "LOSS_TERMS",
    "Runtime",
    "evaluate",
    "fit",
    "make_runtime",
    "resolve_device",
    "split_indices",
    "train_one_epoch",
]
