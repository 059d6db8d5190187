"""Training and validation of SGDN (paper section V-C), from a laptop CPU to several GPUs.

* :func:`train_one_epoch` and :func:`evaluate` are short and return dicts;
* :func:`fit` runs an experiment into a run directory (:mod:`sgdn.train.run_dir`), with the
  data of :mod:`sgdn.train.loaders` on the device of :mod:`sgdn.runtime`.

Validation uses the rectangle metric (:mod:`sgdn.metric`) on the un-augmented held-out split:
the eval transform's crop, the best grasp per image decoded and mapped back to original pixels
by :meth:`sgdn.decoding.GraspDecoder.from_config` of the run's config (the same decoder
``sgdn eval`` and :class:`~sgdn.detect.detector.GraspDetector` use), compared with
``dataset.ground_truth(image_id)``. The triangle base ``d`` is resolved once when a run starts
(:func:`resolve_gripper_base`) and stored in the config, so every checkpoint carries it.

Under ``torchrun`` (``WORLD_SIZE > 1``) a
:class:`~torch.utils.data.distributed.DistributedSampler` splits the training data; rank 0
validates and writes every file. Determinism: the sampler order, the augmentation draws and
dropout are seeded from ``(train.seed, epoch)``, so a resumed run continues exactly.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import nn

from sgdn.checkpoint import load_init_weights, validation_seen_by_start, without_weight_sources
from sgdn.config import ExperimentConfig
from sgdn.decoding import GraspDecoder
from sgdn.geometry import DEFAULT_BASE_PX
from sgdn.metric import MetricSettings, evaluate_predictions
from sgdn.model import build_model
from sgdn.model.losses import LOSS_TERMS, SGDNLoss, check_finite
from sgdn.pretrained import weights_file
from sgdn.runtime import Runtime, all_reduce_mean, any_rank, make_runtime, max_over_ranks
from sgdn.train.averaging import WeightAverage, averaged_or_trained
from sgdn.train.loaders import (
    epoch_seed,
    make_loader,
    split_indices,
    target_datasets,
    to_device,
    train_loader,
    warn_if_unlabelled,
)
from sgdn.train.run_dir import RunDirectory
from sgdn.train.schedule import TimeBudget, milestone_schedule

TERMS = LOSS_TERMS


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
    budget: TimeBudget | None = None,
    progress: bool = False,
    average: WeightAverage | None = None,
) -> dict[str, Any]:
    """One pass over ``loader``; returns mean loss terms, samples/s, data-wait share, indices.
    ``average`` (``train.ema_decay``) takes in the weights after every step. With a ``budget``
    (``train.max_minutes``) the pass stops once it is spent (:mod:`sgdn.train.schedule`).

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
        images, targets = to_device(batch, runtime)
        with runtime.autocast():
            outputs = model(images)
        terms = loss_fn(outputs, targets)
        optimizer.zero_grad(set_to_none=True)
        terms["total"].backward()
        values = all_reduce_mean(torch.stack([terms[t].detach().float() for t in TERMS]), runtime)
        check_finite(
            dict(zip(TERMS, values, strict=True)), f"at epoch {epoch + 1} step {steps + 1}"
        )
        optimizer.step()
        if average is not None:
            average.update()
        sums += values.double().cpu()
        steps += 1
        samples += images.shape[0]
        seen.extend(batch["index"].tolist())
        elapsed = time.perf_counter() - start
        if hasattr(bar, "set_postfix"):
            bar.set_postfix(loss=f"{sums[3] / steps:.4f}", samples_s=f"{samples / elapsed:.1f}")
        if (max_steps and steps >= max_steps) or _spent(budget, runtime):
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
    decoder: GraspDecoder,
    settings: MetricSettings | None = None,
) -> dict[str, Any]:
    """Validation loss terms and rectangle-metric accuracy of the best grasp per image.

    ``dataset`` is the original (untransformed) dataset: ``image_ids[index]`` names the image
    of each batch item and ``ground_truth(image_id)`` is in original pixels. ``decoder`` maps
    each image's best grasp back through the inverse of the batch's ``affine``. Openings are
    the width head's (``sgdn eval --opening network`` scores the same): validation measures
    the network, and does not widen them from depth as the detector does by default.
    """
    model.eval()
    sums = torch.zeros(len(TERMS), dtype=torch.float64)
    steps = 0
    predictions: dict[str, list] = {}
    for batch in loader:
        images, targets = to_device(batch, runtime)
        with runtime.autocast():
            outputs = model(images)
        terms = loss_fn(outputs, targets)
        sums += torch.stack([terms[t].float() for t in TERMS]).double().cpu()
        steps += 1
        grasps = decoder.grasps(outputs, batch["affine"])
        for index, found in zip(batch["index"].tolist(), grasps, strict=True):
            predictions[dataset.image_ids[index]] = found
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


def resolve_gripper_base(cfg: ExperimentConfig, dataset) -> ExperimentConfig:
    """``cfg`` with ``data.gripper_base_px``, the triangle base ``d`` in original-image pixels,
    set once: the config's own, else the dataset's (synthetic scenes scale it with their size),
    else the paper's 40 px (in the pixels of Cornell's 640 x 480 images)."""
    if cfg.data.gripper_base_px is not None:
        return cfg
    base = dataset.gripper_base_px if dataset.gripper_base_px is not None else DEFAULT_BASE_PX
    return dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, gripper_base_px=float(base)))


def _spent(budget: TimeBudget | None, runtime: Runtime) -> bool:
    """After a step: whether the budget is spent (every rank reads the largest budget used, so
    all stop together)."""
    if budget is None:
        return False
    return max_over_ranks(budget.used(), runtime) > 1


def _progress(loader, epoch: int, enabled: bool):
    if not enabled:
        return loader
    from tqdm.auto import tqdm

    return tqdm(loader, desc=f"epoch {epoch + 1}", leave=False, dynamic_ncols=True)


def _summary_line(row: dict, epochs: int, budget: str = "") -> str:
    """One log line per epoch; ``budget`` (e.g. ``"2.1/6.5 min"``) replaces ``/epochs``."""
    count = f"{row['epoch']} (time budget {budget})" if budget else f"{row['epoch']}/{epochs}"
    text = (
        f"epoch {count}  loss {row['train_total']:.4f} "
        f"(confidence {row['train_confidence']:.4f} angle {row['train_angle']:.4f} "
        f"width {row['train_width']:.4f} direction {row['train_direction']:.4f})"
    )
    if row.get("val_total") is not None:
        text += f"  val loss {row['val_total']:.4f}  val acc {100 * row['val_accuracy']:.1f}%"
        if row.get("val_no_grasp"):
            text += f" ({row['val_no_grasp']}/{row['val_images']} without a grasp above threshold)"
    return text + (
        f"  lr {row['lr']:.3g}  {row['samples_per_s']:.1f} samples/s  {row['seconds']:.1f}s"
    )


# --------------------------------------------------------------------------------------------
# The whole run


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
    warn_if_unlabelled(dataset, train_idx)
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
    overwrite: bool = False,
) -> dict[str, Any]:
    """Train ``cfg`` into the run directory ``out_dir`` (:mod:`sgdn.train.run_dir`).

    Data: ``cfg.data.spec`` opened and split by ``cfg.data.split``; or ``dataset`` (split
    here); or ``train_dataset`` and ``val_dataset`` (original, untransformed sgdn datasets,
    :class:`sgdn.data.dataset.GraspDataset`). ``resume`` continues from
    ``out_dir/checkpoints/last.pt`` (model, optimizer, scheduler, epoch, RNG).
    ``train.max_minutes`` caps the wall-clock time. A run directory that already holds a run is
    refused unless ``resume`` (continue it) or ``overwrite`` (delete its outputs first). Returns
    a summary dict (history, best, the resolved ``config``, the trained ``model``).
    """
    run = RunDirectory(out_dir)
    runtime = make_runtime(cfg.train)
    if runtime.is_main:  # the process that writes the run (the others would see its files)
        if not resume:
            run.claim(overwrite)  # before any work: never mix with or replace an earlier run
        run.check_writable()  # and never train an epoch it cannot save
    sources = _sources(cfg, dataset, train_dataset, val_dataset)
    with _flush_denormals(runtime.device):
        return _run(cfg, runtime, run, resume, progress, log, sources)


@contextlib.contextmanager
def _flush_denormals(device: torch.device):
    """On the CPU, flush denormal floats to zero while training (they slow convolutions many
    times over); the flag is process-wide, so IEEE floats come back afterwards."""
    if device.type != "cpu":
        yield
        return
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


def _run(cfg, runtime, run, resume, progress, log, sources) -> dict[str, Any]:
    """The body of :func:`fit` (same arguments, the sources resolved)."""
    started = time.time()
    torch.manual_seed(cfg.train.seed)
    train_src, val_src, train_idx, val_idx = sources
    cfg = resolve_gripper_base(cfg, val_src)
    train_set, val_set = target_datasets(cfg, train_src, val_src, train_idx, val_idx)
    # a resumed network, or one started from init weights, need not load pretrained ones first
    # (so a run resumes offline, without the weight files it started from)
    built = without_weight_sources(cfg.model) if resume or cfg.model.init_weights else cfg.model
    model = build_model(built).to(runtime.device)
    if runtime.channels_last:
        model = model.to(memory_format=torch.channels_last)
    loss_fn = SGDNLoss(cfg.loss, cfg.model.num_angle_bins).to(runtime.device)
    optimizer = torch.optim.Adam(
        model.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay
    )
    scheduler = milestone_schedule(optimizer, cfg.train.lr_milestones, cfg.train.lr_gamma)
    start_epoch = 0
    average = WeightAverage(model, cfg.train.ema_decay) if cfg.train.ema_decay else None
    say = log if runtime.is_main else (lambda _line: None)  # once, not once a process
    if resume:
        start_epoch = run.restore(model, optimizer, scheduler, cfg, average)
        say(f"resuming {run.path} after epoch {start_epoch}")
    elif cfg.model.init_weights:
        source = weights_file(cfg.model.init_weights)
        load_init_weights(model, source, cfg.model)
        named = "" if str(source) == cfg.model.init_weights else f" ({source})"
        say(f"network weights from {cfg.model.init_weights}{named}")
        seen = validation_seen_by_start(cfg, source) if runtime.is_main else []
        if seen:
            say(
                f"warning: the start {cfg.model.init_weights} trained on {' + '.join(seen)}, "
                f"which this run splits ({cfg.data.split}): its validation scores images the "
                "start has seen, not unseen objects (start elsewhere, e.g. "
                "model.init_weights=null, for an honest held-out score)"
            )
    trained = nn.parallel.DistributedDataParallel(model) if runtime.distributed else model
    if runtime.is_main:
        # one line an image (data.train_repeats lists some images several times)
        train_ids = list(dict.fromkeys(train_set.dataset.image_ids[i] for i in train_set.indices))
        val_ids = [val_set.dataset.image_ids[i] for i in val_set.indices]
        run.prepare(cfg, train_ids, val_ids)
        copies = "" if len(train_set) == len(train_ids) else f" ({len(train_set)} an epoch)"
        if note := run.open_tensorboard(start_epoch + 1):
            log(note)
        log(
            f"training {cfg.name}: {cfg.model.backbone}, k = {cfg.model.num_angle_bins}, "
            f"{cfg.model.input_size} px, on {runtime.device} ({runtime.precision}) x "
            f"{runtime.world_size} process(es); {len(train_ids)} train{copies} / "
            f"{len(val_set)} validation images; gripper base {cfg.data.gripper_base_px:g} px; "
            f"run directory {run.path}"
        )
    budget = TimeBudget.minutes(cfg.train.max_minutes, started)
    decoder = GraspDecoder.from_config(cfg)
    stopped, seen = "epochs", []
    loader = train_loader(train_set, runtime, cfg)
    val_loader = make_loader(val_set, runtime, cfg) if runtime.is_main else None
    for epoch in range(start_epoch, cfg.train.epochs):
        torch.manual_seed(epoch_seed(cfg.train.seed, epoch))  # dropout
        loader.sampler.set_epoch(epoch)
        row = {"epoch": epoch + 1, "lr": optimizer.param_groups[0]["lr"]}
        row.update(
            train_one_epoch(
                trained, loss_fn, loader, optimizer, runtime, epoch,
                cfg.train.max_steps_per_epoch, budget, progress, average,
            )
        )  # fmt: skip
        seen.append(row.pop("seen_indices"))
        scheduler.step()
        out_of_time = budget is not None and any_rank(budget.used() > 1, runtime)
        last = epoch + 1 == cfg.train.epochs or out_of_time
        if runtime.is_main and ((epoch + 1) % cfg.train.val_every == 0 or last):
            scored = averaged_or_trained(model, average)
            row.update(evaluate(scored, loss_fn, val_loader, val_src, runtime, decoder))
            val_terms = {t: torch.tensor(row[f"val_{t}"]) for t in TERMS}
            check_finite(val_terms, f"in validation after epoch {epoch + 1}")
        if runtime.is_main:
            run.write_epoch(row, model, optimizer, scheduler, cfg, average)
            spent = ""
            if budget is not None:
                spent = f"{(time.time() - started) / 60:.1f}/{cfg.train.max_minutes:g} min"
            log(_summary_line(row, cfg.train.epochs, spent))
        if runtime.distributed:
            dist.barrier()
        if out_of_time:
            stopped = "max_minutes"
            break
    run.close()
    history = run.history
    return {
        "run_dir": str(run.path),
        "epochs_completed": history[-1]["epoch"] if history else start_epoch,
        "best_accuracy": run.best["accuracy"],
        "best_epoch": run.best["epoch"],
        "history": history,
        "stopped": stopped,
        "seen_indices": seen,
        "rank": runtime.rank,
        "config": cfg,
        "model": averaged_or_trained(model, average),
    }


def describe_run(summary: dict, cfg: ExperimentConfig, out) -> str:
    """The final line: epochs run, why training stopped, and the best validation accuracy."""
    done = summary["epochs_completed"]
    if summary["stopped"] == "max_minutes":
        budget = f"train.max_minutes={cfg.train.max_minutes:g}"
        text = f"done: {done} epochs in {out}, stopped by the time budget {budget}; "
    else:
        text = f"done: {done} epochs in {out} (train.epochs={cfg.train.epochs}); "
    if summary["best_epoch"] is None:
        return text + "no validation ran"
    best = summary["best_accuracy"]
    return text + f"best validation accuracy {100 * best:.1f}% at epoch {summary['best_epoch']}"


__all__ = [
    "LOSS_TERMS",
    "describe_run",
    "evaluate",
    "fit",
    "resolve_gripper_base",
    "train_one_epoch",
]
