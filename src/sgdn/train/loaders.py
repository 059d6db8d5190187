"""Training and validation data for :func:`sgdn.train.trainer.fit`: splits, seeding, loaders.

* :func:`split_indices`: the train and held-out positions of a dataset (``data.split``);
* :func:`target_datasets`: the augmented training targets and the never-augmented validation
  targets (:class:`sgdn.data.pipeline.GraspTargetDataset`);
* :func:`train_loader`: this rank's shuffled share, each item's augmentation seeded by
  ``(train.seed, epoch, index)`` (:class:`SeededItems`), so a run is the same with any number of
  workers or ranks and after a resume;
* :func:`to_device`: a batch on the device, images as float ``[B, 3, H, W]`` in ``[0, 1]``.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch.utils.data import DataLoader, Dataset
from torch.utils.data.distributed import DistributedSampler

from sgdn.config import ExperimentConfig
from sgdn.runtime import Runtime


def epoch_seed(seed: int, epoch: int) -> int:
    """The seed of one epoch (sampler order, augmentation, dropout)."""
    return (int(seed) * 1_000_003 + int(epoch)) % (2**63 - 1)


def split_indices(dataset, cfg: ExperimentConfig) -> tuple[list[int], list[int]]:
    """Train and held-out positions of ``dataset`` for ``cfg.data`` (split, fraction, seed).

    Uses :func:`sgdn.data.splits.make_split`: image-wise shuffles image ids; object-wise holds
    out whole objects and refuses datasets without object ids.
    """
    from sgdn.data.splits import split_of

    return split_of(dataset, cfg.data).indices(dataset)


def warn_if_unlabelled(dataset, indices: list[int] | None) -> bool | None:
    """Warn when no training image of ``dataset`` (at ``indices``, None = all) has a grasp in
    its ground truth: the network would learn that nothing is graspable. Returns whether one
    has (the search stops at the first); None for datasets without ``ground_truth``."""
    if not hasattr(dataset, "ground_truth") or not hasattr(dataset, "image_ids"):
        return None
    indices = range(len(dataset)) if indices is None else indices
    labelled = any(_has_grasp(dataset.ground_truth(dataset.image_ids[i])) for i in indices)
    if len(indices) and not labelled:
        import warnings

        warnings.warn(
            f"none of the {len(indices)} training image(s) has a grasp in its labels (every "
            "rectangle or label is empty): the model would learn that nothing is graspable; "
            "check the label files",
            stacklevel=2,
        )
    return labelled


def _has_grasp(truth) -> bool:
    if len(truth.rectangles):
        return True
    return truth.label is not None and bool(truth.label.confidence.any())


def target_datasets(
    cfg: ExperimentConfig, train_source, val_source, train_indices, val_indices
) -> tuple[Dataset, Dataset]:
    """Train (augmented) and validation (eval crop, never augmented) target datasets."""
    from sgdn.data.labels import RegionRule
    from sgdn.data.pipeline import GraspTargetDataset
    from sgdn.data.transforms import build_eval_transform, build_train_transform

    data = cfg.data
    augment = data.augment
    if augment.crop_size != cfg.model.input_size:
        raise ValueError(
            f"data.augment.crop_size ({augment.crop_size}) must equal model.input_size "
            f"({cfg.model.input_size}): the crop is the network input"
        )
    region = RegionRule.from_config(data)
    eval_transform = build_eval_transform(
        cfg.model.input_size, cfg.detect.crop, augment.scale, augment.long_side
    )
    train_source, train_indices, augment = training_source(cfg, train_source, train_indices, region)
    train = GraspTargetDataset(train_source, build_train_transform(augment), train_indices, region)
    val = GraspTargetDataset(val_source, eval_transform, val_indices, region)
    return train, val


def training_source(cfg: ExperimentConfig, source, indices, region=None):
    """``(dataset, indices, augment)`` of the training split: ``data.extra_train`` scenes added
    (:class:`sgdn.data.dataset.ConcatDataset`), each image of part p of ``data.spec`` listed
    ``data.train_repeats[p]`` times (every copy augmented anew), and with ``data.cache_dir``
    every image decoded and resized once to the training scale, with its region label by
    ``region`` (:class:`sgdn.data.cache.ResizedCache`; the augmentation then zooms about the
    cached scale)."""
    from dataclasses import replace

    from sgdn.data.dataset import ConcatDataset, Subset

    data = cfg.data
    indices = list(range(len(source))) if indices is None else [int(i) for i in indices]
    copies = repeats_of(source, indices, data.train_repeats)
    if data.extra_train:
        from sgdn.data import open_dataset

        extra = open_dataset(data.extra_train)
        source = ConcatDataset([Subset(source, indices), extra])
        indices, copies = list(range(len(source))), copies + [1] * len(extra)
    indices = [i for i, n in zip(indices, copies, strict=True) for _ in range(n)]
    augment = data.augment
    if data.cache_dir:
        from sgdn.data.cache import ResizedCache

        source = ResizedCache(source, data.cache_dir, augment.scale, augment.long_side, region)
        augment = replace(augment, scale=1.0, long_side=None)
    return source, indices, augment


def repeats_of(source, indices: list[int], repeats: list[int] | None) -> list[int]:
    """How many times each of ``indices`` trains in an epoch: ``repeats[p]`` for an image of
    part p of ``source`` (a :class:`sgdn.data.dataset.ConcatDataset` of ``A+B+...``; any other
    dataset is one part); None: once each."""
    from sgdn.data.dataset import ConcatDataset

    if repeats is None:
        return [1] * len(indices)
    joined = isinstance(source, ConcatDataset)
    parts = source.datasets if joined else [source]
    if len(repeats) != len(parts):
        names = " + ".join(getattr(p, "name", "?") for p in parts)
        raise ValueError(
            f"data.train_repeats {list(repeats)} names {len(repeats)} part(s), but the data "
            f"has {len(parts)} ({names}): give one count per part of data.spec, in order"
        )
    return [int(repeats[source.part_of(i) if joined else 0]) for i in indices]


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


def make_loader(dataset, runtime: Runtime, cfg: ExperimentConfig, sampler=None, drop_last=False):
    """A DataLoader of ``train.batch_size`` with ``train.num_workers`` persistent workers."""
    workers = int(cfg.train.num_workers)  # forked workers run cv2 on one thread each, safely
    return DataLoader(  # (sgdn.data.pipeline stops cv2's pool around every fork)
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
    return make_loader(items, runtime, cfg, EpochIndexSampler(sampler), drop_last)


def to_device(batch: Mapping[str, torch.Tensor], runtime: Runtime):
    """``(images, targets)``: float images ``[B, 3, H, W]`` in ``[0, 1]`` (channels-last when the
    runtime asks) and every field of ``batch`` on the device."""
    device = runtime.device
    moved = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
    images = moved["image"].float().div_(255.0)
    if runtime.channels_last:
        images = images.contiguous(memory_format=torch.channels_last)
    return images, moved
