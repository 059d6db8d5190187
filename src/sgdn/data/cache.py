"""Training images decoded and resized once: :class:`ResizedCache`, keyed by file and scale.

Real photos are large (1024 x 1024 Jacquard PNG and TIFF files, 640 x 480 Cornell PNGs) and a
model trains on them at a fraction of their pixels, so decoding every file at every epoch makes
training wait for data. The cache resizes each sample once by
:func:`sgdn.data.crops.image_scale` (area interpolation for the image; rectangles and region
labels through the same affine, :mod:`sgdn.data.warp`) and keeps it in a folder as ``.npz``
(compressed, no pickle), named by a hash of the sample's cache key (a file's path, size and
modification time; a synthetic scene's seed and settings: :func:`sgdn.data.dataset.cache_key`)
and of the scale; a changed file or another scale gets a new entry. Workers and later runs
share the folder.

Cached samples carry no depth or mask (the training item has none) and their ``affine`` maps
the original image's pixels to the cached ones. Samples of datasets without a cache key are
resized on every access.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from sgdn.data.crops import image_scale
from sgdn.data.dataset import DatasetView, GraspDataset, cache_key
from sgdn.data.labels import RegionRule, label_from_rectangles
from sgdn.data.sample import GraspLabel, Sample
from sgdn.data.warp import apply_affine

_LABEL_FIELDS = ("confidence", "angles", "any_angle", "width")


def resize_sample(sample: Sample, factor: float) -> Sample:
    """``sample`` at ``factor`` of its pixels (no depth or mask): image by area interpolation,
    rectangles and label through the matching pixel-centre affine."""
    import cv2

    height, width = sample.image.shape[:2]
    size = (max(1, round(width * factor)), max(1, round(height * factor)))
    sx, sy = size[0] / width, size[1] / height
    affine = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5]])
    bare = replace(sample, image=sample.image[:1, :1], depth=None, mask=None)
    out = apply_affine(bare, affine, (size[1], size[0]))
    image = cv2.resize(sample.image, size, interpolation=cv2.INTER_AREA)
    return replace(out, image=image)


class ResizedCache(DatasetView):
    """``dataset`` (a :class:`~sgdn.data.dataset.GraspDataset`) with every sample resized by
    ``image_scale(shape, scale, long_side, sample.pixel_scale)``, cached in ``folder`` (module docstring). With
    ``region`` (:class:`~sgdn.data.labels.RegionRule`), samples without a region label get
    theirs from their rectangles before they are stored (Jacquard's thousands of rectangles
    per scene then cost once, not at every epoch)."""

    def __init__(
        self,
        dataset: GraspDataset,
        folder: str | Path,
        scale: float,
        long_side: int | None,
        region: RegionRule | None = None,
    ) -> None:
        super().__init__(dataset)
        self.region = region
        self.folder = Path(folder).expanduser()
        self.folder.mkdir(parents=True, exist_ok=True)
        self.scale, self.long_side = float(scale), long_side

    def entry(self, index: int) -> Path | None:
        """The cache file of sample ``index`` (None when its dataset gives it no key)."""
        key = cache_key(self.dataset, index)
        if key is None:
            return None
        key = f"{key}|{self.scale}|{self.long_side}|{self.region!r}"
        return self.folder / f"{hashlib.sha1(key.encode()).hexdigest()}.npz"

    def __getitem__(self, index: int) -> Sample:
        entry = self.entry(index)
        if entry is not None and entry.is_file():
            try:
                return _load(entry)
            except (OSError, ValueError, KeyError):  # a damaged entry: make it again
                entry.unlink(missing_ok=True)
        sample = self.dataset[index]
        factor = image_scale(sample.image.shape, self.scale, self.long_side, sample.pixel_scale)
        resized = replace(resize_sample(sample, factor), pixel_scale=None)  # at the training size
        if self.region is not None and resized.label is None:  # made once, not every epoch
            label = label_from_rectangles(
                resized.rectangles, resized.image.shape[:2], resized.directional, self.region
            )
            resized = replace(resized, label=label)
        if entry is not None:
            _store(entry, resized)
        return resized


def _store(path: Path, sample: Sample) -> None:
    arrays = {
        "image": sample.image,
        "rectangles": sample.rectangles,
        "negative_rectangles": sample.negative_rectangles,
        "affine": sample.affine,
        "text": np.array([sample.image_id, sample.object_id or "", sample.source]),
        "flags": np.array([sample.directional, sample.object_id is not None]),
    }
    if sample.label is not None:
        arrays.update({f"label_{k}": getattr(sample.label, k) for k in _LABEL_FIELDS})
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    with open(partial, "wb") as handle:
        np.savez_compressed(handle, **arrays)
    os.replace(partial, path)  # atomic: workers may write the same entry at once


def _load(path: Path) -> Sample:
    with np.load(path, allow_pickle=False) as data:
        image_id, object_id, source = (str(v) for v in data["text"])
        directional, has_object = (bool(v) for v in data["flags"])
        label = None
        if "label_confidence" in data:
            label = GraspLabel(**{k: data[f"label_{k}"] for k in _LABEL_FIELDS})
        return Sample(
            image_id=image_id,
            image=data["image"],
            rectangles=data["rectangles"],
            negative_rectangles=data["negative_rectangles"],
            directional=directional,
            label=label,
            object_id=object_id if has_object else None,
            source=source,
            affine=data["affine"],
        )
