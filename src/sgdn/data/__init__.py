"""Datasets, labels, synthetic scenes, splits and augmentation.

``open_dataset("cornell:PATH")`` (and the other ``format:PATH`` specs) is the entry point.
"""

from sgdn.data.sample import GraspLabel, GroundTruth, Sample
from sgdn.data.spec import open_dataset

__all__ = ["GraspLabel", "GroundTruth", "Sample", "open_dataset"]
