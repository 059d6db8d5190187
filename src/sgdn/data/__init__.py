"""Datasets, labels, synthetic scenes, splits and the train/eval transforms.

``open_dataset("cornell:PATH")`` (and the other ``format:PATH`` specs, :mod:`sgdn.data.spec`)
is the entry point; every dataset follows :class:`sgdn.data.dataset.GraspDataset`.

* samples and labels: :mod:`~sgdn.data.sample`, :mod:`~sgdn.data.labels` (the authors' text
  format, labels from rectangles), :mod:`~sgdn.data.labeller` (the geometric three-finger
  labeller), :mod:`~sgdn.data.relabel`;
* loaders and writers: :mod:`~sgdn.data.cornell`, :mod:`~sgdn.data.jacquard`,
  :mod:`~sgdn.data.sgdn_format`, :mod:`~sgdn.data.synth`, :mod:`~sgdn.data.writers`;
* geometry of crops: :mod:`~sgdn.data.affine` (maps, used at inference too),
  :mod:`~sgdn.data.warp`, :mod:`~sgdn.data.crops`; training only: :mod:`~sgdn.data.transforms`
  (the pipelines), :mod:`~sgdn.data.pipeline` (compact targets), :mod:`~sgdn.data.splits`,
  :mod:`~sgdn.data.benchmark`.
"""

from sgdn.data.sample import GraspLabel, GroundTruth, Sample
from sgdn.data.spec import open_dataset

__all__ = ["GraspLabel", "GroundTruth", "Sample", "open_dataset"]
