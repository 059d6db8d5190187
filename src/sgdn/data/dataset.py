"""What every sgdn dataset offers (:class:`GraspDataset`), and a dataset kept in memory.

The loaders (:mod:`sgdn.data.cornell`, :mod:`~sgdn.data.jacquard`, :mod:`~sgdn.data.sgdn_format`),
the synthetic scenes (:mod:`sgdn.data.synth`) and :class:`InMemoryDataset` all follow it, so
training, splits, evaluation and the writers use these names and never probe for others.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Protocol, runtime_checkable

from sgdn.data.sample import GroundTruth, Sample


@runtime_checkable
class GraspDataset(Protocol):
    """A dataset of grasp images, indexed by position, named by image id.

    * ``name``: the format (``"cornell"``, ``"jacquard"``, ``"sgdn"``, ``"synth"``, ...);
    * ``image_ids``: one id per position (prediction files and split lists use them);
    * ``num_dropped_rectangles``: ground-truth records the loader skipped (NaN, zero-area or
      wholly outside the image: :mod:`sgdn.data.unusable`), reported beside every score;
    * ``gripper_base_px``: the triangle base ``d`` of the gripper its images are labelled for,
      in image pixels, or None when the dataset does not say (training then uses the paper's
      40 px; see :func:`sgdn.train.trainer.resolve_gripper_base`);
    * ``dataset[i]`` -> :class:`~sgdn.data.sample.Sample`; ``ground_truth(image_id)`` without
      decoding the image where possible; ``object_id(image_id)`` for object-wise splits (None
      when unknown).

    Datasets may also offer ``cache_key(index)``: a string that changes whenever sample
    ``index`` would (its file's path, size and time; a synthetic scene's seed and settings),
    which the training cache keys on (:func:`cache_key`).
    """

    name: str
    image_ids: list[str]
    num_dropped_rectangles: int
    gripper_base_px: float | None

    def __len__(self) -> int: ...

    def __getitem__(self, index: int) -> Sample: ...

    def ground_truth(self, image_id: str) -> GroundTruth: ...

    def object_id(self, image_id: str) -> str | None: ...


class InMemoryDataset:
    """Samples produced once and kept in memory (e.g. synthetic scenes, so their generation is
    not repeated every epoch); the :class:`GraspDataset` of ``samples``."""

    def __init__(
        self,
        samples: Sequence[Sample],
        name: str = "memory",
        gripper_base_px: float | None = None,
        num_dropped_rectangles: int = 0,
    ) -> None:
        self.samples = list(samples)
        self.image_ids = [s.image_id for s in self.samples]
        self._index = {image_id: i for i, image_id in enumerate(self.image_ids)}
        if len(self._index) != len(self.samples):
            raise ValueError("InMemoryDataset: two samples share an image id")
        self.name = name
        self.gripper_base_px = gripper_base_px
        self.num_dropped_rectangles = int(num_dropped_rectangles)

    @classmethod
    def of(cls, dataset: GraspDataset) -> InMemoryDataset:
        """Every sample of ``dataset``, read once."""
        return cls(
            [dataset[i] for i in range(len(dataset))],
            dataset.name,
            dataset.gripper_base_px,
            dataset.num_dropped_rectangles,
        )

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, index: int) -> Sample:
        return self.samples[index]

    def ground_truth(self, image_id: str) -> GroundTruth:
        return self.samples[self._index[image_id]].ground_truth()

    def object_id(self, image_id: str) -> str | None:
        return self.samples[self._index[image_id]].object_id


class DatasetView:
    """A :class:`GraspDataset` that wraps ``dataset``: its ids, name, gripper base, dropped
    count, ground truth and object ids are the wrapped one's; subclasses change the samples."""

    def __init__(self, dataset: GraspDataset) -> None:
        self.dataset = dataset
        self.image_ids = dataset.image_ids
        self.name = dataset.name
        self.gripper_base_px = dataset.gripper_base_px
        self.num_dropped_rectangles = dataset.num_dropped_rectangles

    def __len__(self) -> int:
        return len(self.image_ids)

    def __getitem__(self, index: int) -> Sample:
        return self.dataset[index]

    def ground_truth(self, image_id: str) -> GroundTruth:
        return self.dataset.ground_truth(image_id)

    def object_id(self, image_id: str) -> str | None:
        return self.dataset.object_id(image_id)


class Subset(DatasetView):
    """The samples of ``dataset`` at ``indices``, in that order (a :class:`GraspDataset`)."""

    def __init__(self, dataset: GraspDataset, indices: Sequence[int]) -> None:
        super().__init__(dataset)
        self.indices = [int(i) for i in indices]
        self.image_ids = [dataset.image_ids[i] for i in self.indices]

    def __getitem__(self, index: int) -> Sample:
        return self.dataset[self.indices[index]]

    def cache_key(self, index: int) -> str | None:
        return cache_key(self.dataset, self.indices[index])


class ConcatDataset:
    """Several datasets one after the other (a :class:`GraspDataset`; image ids must differ).

    ``name`` joins their names with ``+``; ``gripper_base_px`` is the first dataset's (the
    data a model is validated on comes first); dropped rectangles add up.
    """

    def __init__(self, datasets: Sequence[GraspDataset]) -> None:
        if not datasets:
            raise ValueError("ConcatDataset needs at least one dataset")
        self.datasets = list(datasets)
        self._where = [(d, i) for d in range(len(self.datasets)) for i in range(len(datasets[d]))]
        self.image_ids = [ds.image_ids[i] for ds in self.datasets for i in range(len(ds))]
        self._owner = {image_id: ds for ds in self.datasets for image_id in ds.image_ids}
        if len(self._owner) != len(self.image_ids):
            raise ValueError(
                f"the datasets {[ds.name for ds in self.datasets]} share image ids: "
                "they cannot be joined"
            )
        self.name = "+".join(ds.name for ds in self.datasets)
        self.gripper_base_px = self.datasets[0].gripper_base_px
        self.num_dropped_rectangles = sum(ds.num_dropped_rectangles for ds in self.datasets)

    def __len__(self) -> int:
        return len(self.image_ids)

    def __getitem__(self, index: int) -> Sample:
        which, inner = self._where[index]
        return self.datasets[which][inner]

    def part_of(self, index: int) -> int:
        """Which of the joined datasets (0, 1, ...) holds position ``index``."""
        return self._where[index][0]

    def cache_key(self, index: int) -> str | None:
        which, inner = self._where[index]
        return cache_key(self.datasets[which], inner)

    def ground_truth(self, image_id: str) -> GroundTruth:
        return self._owner[image_id].ground_truth(image_id)

    def object_id(self, image_id: str) -> str | None:
        return self._owner[image_id].object_id(image_id)


class PixelScaled(DatasetView):
    """``dataset`` with every sample's ``pixel_scale`` set to ``pixel_scale`` (a spec's
    ``@scale=S``: objects at S times their size in a 640 x 480 Cornell photo), a
    :class:`GraspDataset`; labels and ground truth stay in the images' own pixels."""

    def __init__(self, dataset: GraspDataset, pixel_scale: float) -> None:
        if not pixel_scale > 0:
            raise ValueError(f"@scale must be > 0 (e.g. @scale=0.7), got {pixel_scale}")
        super().__init__(dataset)
        self.pixel_scale = float(pixel_scale)

    def __getitem__(self, index: int) -> Sample:
        return replace(self.dataset[index], pixel_scale=self.pixel_scale)

    def cache_key(self, index: int) -> str | None:
        key = cache_key(self.dataset, index)
        return None if key is None else f"{key}|pixel_scale={self.pixel_scale}"


def cache_key(dataset: GraspDataset, index: int) -> str | None:
    """``dataset.cache_key(index)`` (see :class:`GraspDataset`), or None when the dataset
    offers none (its samples are then never cached)."""
    reader = getattr(dataset, "cache_key", None)
    return None if reader is None else reader(index)


def file_key(path: str | Path) -> str:
    """A cache key of a file: its absolute path, size and modification time."""
    stat = os.stat(path)
    return f"{os.path.abspath(path)}|{stat.st_size}|{stat.st_mtime_ns}"
