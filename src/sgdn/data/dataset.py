"""What every sgdn dataset offers (:class:`GraspDataset`), and a dataset kept in memory.

The loaders (:mod:`sgdn.data.cornell`, :mod:`~sgdn.data.jacquard`, :mod:`~sgdn.data.sgdn_format`),
the synthetic scenes (:mod:`sgdn.data.synth`) and :class:`InMemoryDataset` all follow it, so
training, splits, evaluation and the writers use these names and never probe for others.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from sgdn.data.sample import GroundTruth, Sample


@runtime_checkable
class GraspDataset(Protocol):
    """A dataset of grasp images, indexed by position, named by image id.

    * ``name``: the format (``"cornell"``, ``"jacquard"``, ``"sgdn"``, ``"synth"``, ...);
    * ``image_ids``: one id per position (prediction files and split lists use them);
    * ``num_dropped_rectangles``: ground-truth records the loader skipped (Cornell's NaN
      rectangles), reported beside every score;
    * ``gripper_base_px``: the triangle base ``d`` of the gripper its images are labelled for,
      in image pixels, or None when the dataset does not say (training then uses the paper's
      40 px; see :func:`sgdn.train.trainer.resolve_gripper_base`);
    * ``dataset[i]`` -> :class:`~sgdn.data.sample.Sample`; ``ground_truth(image_id)`` without
      decoding the image where possible; ``object_id(image_id)`` for object-wise splits (None
      when unknown).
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
