"""Three-finger labels for any dataset: from its rectangles, its masks, or both.

* ``rectangles``: parallel-jaw rectangles become thin grasp regions across their middle with
  both directions ``theta`` and ``theta + pi`` (:func:`sgdn.data.labels.label_from_rectangles`);
* ``masks``: the geometric labeller (:func:`sgdn.data.labeller.label_from_mask`) on the mask
  and/or depth, one-directional where only one side has room;
* ``both``: the rectangles, keeping ``theta`` and / or ``theta + pi`` where the three-finger
  grasp is feasible on the mask (:func:`sgdn.data.labeller.refine_rectangles`);
* ``auto``: ``both`` when a sample has a mask or depth, else ``rectangles``.

The gripper is given in image pixels (:class:`sgdn.gripper.GripperPixels`; the paper's
40 px base and 150 px stroke by default): scale it with the image.
"""

from __future__ import annotations

from dataclasses import replace

from sgdn.data.dataset import GraspDataset
from sgdn.data.labeller import label_from_mask, occupancy_from, refine_rectangles
from sgdn.data.labels import label_from_rectangles
from sgdn.data.sample import GroundTruth, Sample
from sgdn.gripper import PAPER_GRIPPER, GripperPixels

LABEL_SOURCES = ("auto", "rectangles", "masks", "both")


def relabel_sample(sample: Sample, source: str = "auto", gripper: GripperPixels | None = None):
    """The sample with a new label (and directional rectangles when masks were used)."""
    if source not in LABEL_SOURCES:
        raise ValueError(f"label source must be one of {LABEL_SOURCES}, got {source!r}")
    has_geometry = sample.mask is not None or sample.depth is not None
    if source == "auto":
        source = "both" if has_geometry else "rectangles"
    if source in ("masks", "both") and not has_geometry:
        raise ValueError(f"{sample.source}: label source {source!r} needs a mask or depth map")
    gripper = gripper or PAPER_GRIPPER
    shape = sample.image.shape[:2]
    if source == "rectangles":
        label = label_from_rectangles(sample.rectangles, shape, directional=sample.directional)
        return replace(sample, label=label)
    if source == "masks":
        label, rects = label_from_mask(sample.mask, sample.depth, gripper)
        return replace(sample, label=label, rectangles=rects, directional=True)
    rects = sample.rectangles
    if not sample.directional:
        rects = refine_rectangles(rects, occupancy_from(sample.mask, sample.depth), gripper)
    label = label_from_rectangles(rects, shape, directional=True)
    return replace(sample, label=label, rectangles=rects, directional=True)


class RelabelledDataset:
    """The first ``limit`` samples of ``dataset`` (all when None), relabelled on access by
    :func:`relabel_sample`: a :class:`~sgdn.data.dataset.GraspDataset` whose gripper base is the
    labeller's. ``empty_labels`` collects the ids of the samples read so far whose new label has
    no grasp pixel (each once), for the caller to report."""

    def __init__(
        self,
        dataset: GraspDataset,
        source: str = "auto",
        gripper: GripperPixels | None = None,
        limit: int | None = None,
    ) -> None:
        if source not in LABEL_SOURCES:
            raise ValueError(f"label source must be one of {LABEL_SOURCES}, got {source!r}")
        if limit is not None and limit < 1:
            raise ValueError(f"limit must be >= 1 (or None for all), got {limit}")
        self.dataset, self.source = dataset, source
        self.gripper = gripper or PAPER_GRIPPER
        count = len(dataset) if limit is None else min(limit, len(dataset))
        self.image_ids = list(dataset.image_ids[:count])
        self.name = dataset.name
        self.num_dropped_rectangles = dataset.num_dropped_rectangles
        self.gripper_base_px = float(self.gripper.base_px)
        self.empty_labels: list[str] = []

    def __len__(self) -> int:
        return len(self.image_ids)

    def __getitem__(self, index: int) -> Sample:
        if not 0 <= index < len(self):
            raise IndexError(f"sample {index} of a relabelled dataset of {len(self)}")
        sample = relabel_sample(self.dataset[index], self.source, self.gripper)
        if sample.label.num_pixels == 0 and sample.image_id not in self.empty_labels:
            self.empty_labels.append(sample.image_id)
        return sample

    def ground_truth(self, image_id: str) -> GroundTruth:
        return self[self.image_ids.index(image_id)].ground_truth()

    def object_id(self, image_id: str) -> str | None:
        return self.dataset.object_id(image_id)
