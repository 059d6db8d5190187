"""The SGDN authors' region-label format (``../shared/FORMATS.md``).

Layout: ``PATH/**/<id>Label.txt`` (per-pixel lines, :mod:`sgdn.data.labels`) beside its image
``<id>r.png``, ``<id>.png`` or ``<id>.jpg``, found recursively; the image id is ``<id>``. Split
lists (``image-wise-train.txt``, ``object-wise-test.txt``, ...: one image name per line) in
``PATH`` are read into :attr:`SGDNLabelDataset.split_lists`.

Extensions written by ``sgdn synth`` / ``sgdn relabel`` (optional): ``<id>Rectangles.txt``,
lines ``x y theta opening jaw`` (directional rectangles, theta radians in ``[0, 2*pi)``),
``<id>d.tiff`` (float32 depth, metres), ``<id>mask.png`` (object ids) and ``objects.txt``
(``<id> <object id>`` per line).

**Scoring against region labels.** Without ``Rectangles.txt`` the ground truth is the region
label itself (``GroundTruth(rectangles=[], directional=True, label=...)``): the metric
(:func:`sgdn.metric.rectangles_from_label`) builds, from the label pixels within
``label_radius`` px of the predicted centre, one rectangle per pixel and label angle (centre =
the pixel, angle = the label direction, opening = the label width); unconstrained pixels match
any direction. A prediction is correct when its angle is within 30 degrees **on the circle**
(mod 2*pi, never by comparing bin indices) of one of them and the rectangle IoU exceeds 0.25.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from sgdn.data.labels import read_label_file
from sgdn.data.sample import GroundTruth, Sample
from sgdn.io import read_number_lines, read_text_file

_LABEL = re.compile(r"^(.+)Label\.txt$")
IMAGE_SUFFIXES = ("r.png", ".png", ".jpg", ".jpeg")


def read_rectangles_file(path: str | Path) -> np.ndarray:
    """``(N, 5)`` rectangles from ``x y theta opening jaw`` lines."""
    records = read_number_lines(path, 5, "'x y theta opening jaw'")
    rows = [values for _, values in records]
    return np.array(rows, np.float64).reshape(-1, 5)


def write_rectangles_file(path: str | Path, rectangles: np.ndarray) -> Path:
    from sgdn.io import atomic_write_text

    lines = [" ".join(f"{v:.4f}" for v in r) for r in np.asarray(rectangles).reshape(-1, 5)]
    return atomic_write_text(path, "\n".join(lines) + ("\n" if lines else ""))


EXIF_ORIENTATION = 0x0112  # values 5-8 turn the picture by 90 degrees


def image_size(path: Path) -> tuple[int, int]:
    """``(height, width)`` of the image as OpenCV decodes it (EXIF orientation applied), from
    the header, without decoding the pixels."""
    from PIL import Image

    with Image.open(path) as img:
        width, height = img.size
        turned = img.getexif().get(EXIF_ORIENTATION, 1) in (5, 6, 7, 8)
    return (width, height) if turned else (height, width)


class SGDNLabelDataset:
    """Images with the authors' per-pixel region labels (module docstring)."""

    name = "sgdn"

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"SGDN-label folder {self.root} does not exist")
        self._labels: dict[str, Path] = {}
        self._images: dict[str, Path] = {}
        for path in sorted(self.root.rglob("*Label.txt")):
            match = _LABEL.match(path.name)
            if not match:
                continue
            image_id = match.group(1)
            image = next(
                (
                    path.with_name(image_id + s)
                    for s in IMAGE_SUFFIXES
                    if path.with_name(image_id + s).exists()
                ),
                None,
            )
            if image is None:
                raise FileNotFoundError(
                    f"{path}: no image beside it (expected {image_id}r.png, {image_id}.png "
                    f"or {image_id}.jpg)"
                )
            if image_id in self._labels:
                raise ValueError(
                    f"image id {image_id} appears twice: {self._labels[image_id]}, {path}"
                )
            self._labels[image_id], self._images[image_id] = path, image
        if not self._labels:
            raise FileNotFoundError(
                f"no SGDN labels under {self.root}: expected <id>Label.txt beside <id>r.png "
                "(or <id>.png / <id>.jpg), in any sub-folder"
            )
        self.image_ids = list(self._labels)
        self.num_dropped_rectangles = 0
        self.gripper_base_px: float | None = None
        self._objects = self._read_objects()
        self.split_lists = self._read_split_lists()

    def _read_objects(self) -> dict[str, str]:
        path = self.root / "objects.txt"
        out: dict[str, str] = {}
        if path.exists():
            for line_no, line in enumerate(read_text_file(path, "text").splitlines(), start=1):
                fields = line.split()
                if not fields:
                    continue
                if len(fields) != 2:
                    raise ValueError(f"{path}:{line_no}: expected '<image id> <object id>'")
                out[fields[0]] = fields[1]
        return out

    def _read_split_lists(self) -> dict[str, list[str]]:
        known = set(self.image_ids)
        lists = {}
        for path in sorted(self.root.glob("*-t*.txt")):
            if not re.search(r"-(train|test)\.txt$", path.name):
                continue
            ids = []
            for line_no, line in enumerate(read_text_file(path, "text").splitlines(), start=1):
                name = line.strip()
                if not name:
                    continue
                image_id = _image_id_from_name(name, known)
                if image_id is None:
                    raise ValueError(f"{path}:{line_no}: {name!r} names no labelled image")
                ids.append(image_id)
            lists[path.stem] = ids
        return lists

    def __len__(self) -> int:
        return len(self.image_ids)

    def object_id(self, image_id: str) -> str | None:
        return self._objects.get(image_id)

    def _rect_path(self, image_id: str) -> Path:
        return self._labels[image_id].with_name(f"{image_id}Rectangles.txt")

    def _label(self, image_id: str, shape):
        return read_label_file(self._labels[image_id], shape)

    def ground_truth(self, image_id: str) -> GroundTruth:
        """Directional rectangles when written, else the region label (no image decode)."""
        rect_path = self._rect_path(image_id)
        if rect_path.exists():
            return GroundTruth(read_rectangles_file(rect_path), directional=True)
        shape = image_size(self._images[image_id])
        return GroundTruth(np.zeros((0, 5)), directional=True, label=self._label(image_id, shape))

    def cache_key(self, index: int) -> str:
        """The image file's path, size and time (:func:`sgdn.data.dataset.file_key`)."""
        from sgdn.data.dataset import file_key

        return file_key(self.source_file(index))

    def source_file(self, index: int) -> str:
        """The image file of ``index`` (not decoded)."""
        return str(self._images[self.image_ids[index]])

    def __getitem__(self, index: int) -> Sample:
        import cv2

        image_id = self.image_ids[index]
        path = self._images[image_id]
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise FileNotFoundError(f"cannot read image {path}")
        label = self._label(image_id, bgr.shape[:2])
        rect_path = self._rect_path(image_id)
        rects = read_rectangles_file(rect_path) if rect_path.exists() else np.zeros((0, 5))
        depth_path = self._labels[image_id].with_name(f"{image_id}d.tiff")
        mask_path = self._labels[image_id].with_name(f"{image_id}mask.png")
        depth = mask = None
        if depth_path.exists():
            from sgdn.data.jacquard import read_depth_tiff

            depth = read_depth_tiff(depth_path)
        if mask_path.exists():
            mask = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED)
        return Sample(
            image_id=image_id,
            image=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            rectangles=rects,
            depth=depth,
            mask=mask,
            directional=True,
            label=label,
            object_id=self._objects.get(image_id),
            source=str(path),
        )


def _image_id_from_name(name: str, known: set[str]) -> str | None:
    """The image id a split-list entry names (``pcd0100``, ``pcd0100r.png``, ``01/pcd0100.png``)."""
    stem = Path(name).name
    for suffix in (*IMAGE_SUFFIXES, "Label.txt"):
        if stem.endswith(suffix) and stem[: -len(suffix)] in known:
            return stem[: -len(suffix)]
    if stem in known:
        return stem
    stem = Path(stem).stem
    return stem if stem in known else None
