"""The torch ``Dataset`` of compact training targets (the contract of :mod:`sgdn.encoding`).

An item is a dict of tensors for one image of ``H x W`` network-input pixels:

* ``"image"``: ``uint8 [3, H, W]`` RGB;
* ``"confidence"``: ``uint8 [H, W]`` (1 on grasp pixels, else 0); ``"angles"``:
  ``float16 [S, H, W]`` (NaN = empty slot);
  ``"any_angle"``: ``bool [H, W]``; ``"width"``: ``float16 [H, W]`` in pixels;
* ``"affine"``: ``float32 [2, 3]``, original pixel ``(x, y)`` -> input pixel;
* ``"index"``: ``int64`` scalar, the position in the wrapped dataset, so a trainer can look up
  ``dataset.image_ids[index]`` and ``dataset.ground_truth(image_id)``.

Items batch with the default ``collate`` and work in worker processes. Randomness comes from
torch's generator (one draw per item), so ``torch.manual_seed`` and DataLoader worker seeding
make augmentation reproducible and different per epoch and worker.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
import torch

from sgdn.data.labels import RegionRule, label_from_rectangles, label_to_targets
from sgdn.data.sample import Sample
from sgdn.data.transforms import EvalTransform, TrainTransform

Transform = Callable[[Sample, np.random.Generator], Sample]
_CV2_THREADS_SET_IN: int | None = None  # the process id whose cv2 thread count was set


def _cv2_pool_down_before_fork() -> None:
    """Before a fork (DataLoader workers): cv2's thread pool stopped, so that the child, which
    inherits no pool threads, can set its own thread count (setting it in a child forked from a
    process whose pool has run waits forever on the parent's threads). Restored after."""
    cv2 = sys.modules.get("cv2")
    if cv2 is None:
        return
    _POOL_BEFORE_FORK.append(cv2.getNumThreads())
    cv2.setNumThreads(1)


def _cv2_pool_back_after_fork() -> None:
    cv2 = sys.modules.get("cv2")
    if cv2 is not None and _POOL_BEFORE_FORK:
        cv2.setNumThreads(_POOL_BEFORE_FORK.pop())


_POOL_BEFORE_FORK: list[int] = []
os.register_at_fork(before=_cv2_pool_down_before_fork, after_in_parent=_cv2_pool_back_after_fork)


def _single_threaded_cv2_in_worker() -> None:
    """In a DataLoader worker, run cv2 on one thread (many workers share the cores; torch
    already limits its own threads there). Once per process; the main process is left alone."""
    global _CV2_THREADS_SET_IN
    if _CV2_THREADS_SET_IN == os.getpid() or torch.utils.data.get_worker_info() is None:
        return
    import cv2

    cv2.setNumThreads(1)
    _CV2_THREADS_SET_IN = os.getpid()


DEFAULT_REGION = RegionRule()


def sample_with_label(sample: Sample, region: RegionRule = DEFAULT_REGION) -> Sample:
    """``sample`` with a triangle label; one from its rectangles (by ``region``) when it has
    none."""
    if sample.label is not None:
        return sample
    label = label_from_rectangles(
        sample.rectangles, sample.image.shape[:2], directional=sample.directional, region=region
    )
    return replace(sample, label=label)


def sample_to_tensors(sample: Sample, index: int) -> dict[str, torch.Tensor]:
    """The item dict (module docstring) of a transformed, labelled sample."""
    targets = label_to_targets(sample.label)
    image = np.ascontiguousarray(np.asarray(sample.image, np.uint8).transpose(2, 0, 1))
    affine = np.eye(3)[:2] if sample.affine is None else sample.affine
    item = {"image": torch.from_numpy(image)}
    item.update({name: torch.from_numpy(np.ascontiguousarray(v)) for name, v in targets.items()})
    item["affine"] = torch.as_tensor(affine, dtype=torch.float32)
    item["index"] = torch.tensor(index, dtype=torch.int64)
    return item


class GraspTargetDataset(torch.utils.data.Dataset):
    """Compact training targets of ``dataset[indices[i]]`` after ``transform``.

    ``dataset``: any sgdn dataset (``len``, ``[i] -> Sample``); ``transform``: a train or eval
    transform of :mod:`sgdn.data.transforms` (``transform(sample, rng) -> Sample``);
    ``indices``: the positions to use (a split), all by default; ``region``: how rectangles
    become region labels.
    """

    def __init__(
        self,
        dataset,
        transform: Transform,
        indices: Sequence[int] | None = None,
        region: RegionRule = DEFAULT_REGION,
    ) -> None:
        self.dataset = dataset
        self.transform = transform
        self.region = region
        self.indices = list(range(len(dataset))) if indices is None else [int(i) for i in indices]
        for i in self.indices:
            if not 0 <= i < len(dataset):
                raise IndexError(f"index {i} is outside the dataset of {len(dataset)} samples")

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        _single_threaded_cv2_in_worker()
        index = self.indices[i]
        sample = sample_with_label(self.dataset[index], self.region)
        if isinstance(self.transform, TrainTransform | EvalTransform):
            # the item carries no depth or mask; only the object crop looks at the depth
            keep_depth = (
                isinstance(self.transform, EvalTransform) and self.transform.crop == "object"
            )
            sample = replace(sample, depth=sample.depth if keep_depth else None, mask=None)
        seed = int(torch.randint(0, 2**62, (1,)).item())
        out = self.transform(sample, np.random.default_rng(seed))
        return sample_to_tensors(out, index)
