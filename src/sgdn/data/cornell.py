"""Cornell Grasp Dataset loader (layout and quirks: ``../shared/FORMATS.md``).

Layout: ``PATH/**/pcdXXXXr.png`` (RGB, 640 x 480) beside ``pcdXXXXcpos.txt`` and
``pcdXXXXcneg.txt``, 4 lines ``x y`` per rectangle (x = column, y = row; vertex 0 -> 1 is the
opening). Rectangles with NaN coordinates, of zero area or wholly outside the image are dropped
and counted in ``num_dropped_rectangles``; photos without their ``cpos`` file are left out and
listed in ``images_without_labels`` (one warning each, :mod:`sgdn.data.unusable`).
The image id is the file prefix, e.g. ``pcd0100``.

Depth (metres, float32) comes from ``pcdXXXXd.tiff`` when present, else from the point cloud
``pcdXXXX.txt`` (PCD ASCII; each point's ``index`` field gives the pixel, row = index // 640,
col = index % 640; depth = Euclidean range sqrt(x^2 + y^2 + z^2) / 1000, like the common tools'
d.tiff; holes are inpainted). Object ids come from ``z.txt`` (``<4-digit image id> <object id>
...`` lines, duplicates allowed) in the folder or its ``processedData`` sub-folder, or from
``z_path``; without it ``object_id`` is None and object-wise splits need the contiguous
approximation (:mod:`sgdn.data.splits`).
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import numpy as np

from sgdn.data.sample import GroundTruth, Sample
from sgdn.data.unusable import image_size_of, usable_rectangles, warn_dropped
from sgdn.geometry import GraspRectangle
from sgdn.io import read_number_lines, read_text_file

_ID_PATTERN = re.compile(r"^(pcd\d{4})cpos\.txt$")
_IMAGE = re.compile(r"^(pcd\d{4})r\.png$")


def read_cornell_rectangles(path: str | Path) -> tuple[np.ndarray, int]:
    """Read a ``cpos``/``cneg`` file into ``(N, 5)`` rectangles; returns (rectangles, dropped).

    Each rectangle is 4 consecutive ``x y`` lines. A rectangle with a NaN coordinate is dropped
    and counted. Malformed lines raise ``ValueError`` naming the file and the line.
    """
    path = Path(path)
    points = [values for _, values in read_number_lines(path, 2, "'x y' (two numbers)")]
    if len(points) % 4:
        raise ValueError(
            f"{path}: {len(points)} vertices is not a multiple of 4 (4 lines per rectangle)"
        )
    rects, dropped = [], 0
    for start in range(0, len(points), 4):
        corners = np.array(points[start : start + 4])
        if not np.all(np.isfinite(corners)):
            dropped += 1
            continue
        rects.append(GraspRectangle.from_cornell_corners(corners).as_array())
    return (np.stack(rects) if rects else np.zeros((0, 5))), dropped


class CornellDataset:
    """Cornell grasps, one :class:`~sgdn.data.sample.Sample` per ``pcdXXXX`` image."""

    name = "cornell"
    gripper_base_px = None  # the paper's 40 px are given in Cornell's pixels

    def __init__(
        self, root: str | Path, z_path: str | Path | None = None, depth: bool = True
    ) -> None:
        self.root = Path(root)
        self.load_depth = depth
        if not self.root.is_dir():
            raise FileNotFoundError(f"Cornell folder {self.root} does not exist")
        self._pos_files = {}
        for path in sorted(self.root.rglob("pcd*cpos.txt")):
            match = _ID_PATTERN.match(path.name)
            if match:
                self._pos_files[match.group(1)] = path
        if not self._pos_files:
            raise FileNotFoundError(
                f"no Cornell grasps under {self.root}: expected files like "
                "01/pcd0100cpos.txt beside 01/pcd0100r.png"
            )
        self.image_ids = list(self._pos_files)
        self._ground_truth: dict[str, GroundTruth] = {}
        counts: Counter = Counter()
        for image_id, path in self._pos_files.items():
            rects, with_nan = read_cornell_rectangles(path)
            counts["with NaN coordinates"] += with_nan
            size = image_size_of(path.with_name(f"{image_id}r.png"))
            rects = usable_rectangles(rects, size, counts)
            self._ground_truth[image_id] = GroundTruth(rects, directional=False)
        self._objects = read_z_file(z_path) if z_path else self._find_z_file()
        self.num_dropped_rectangles = sum(counts.values())
        self.images_without_labels = self._unlabelled_images()
        warn_dropped(self.root, counts, self.images_without_labels, "pcdXXXXcpos.txt")

    def _unlabelled_images(self) -> list[str]:
        """Cornell photos ``pcdXXXXr.png`` with no ``pcdXXXXcpos.txt`` (left out of the set)."""
        found = (p for p in sorted(self.root.rglob("pcd*r.png")) if _IMAGE.match(p.name))
        return [str(p) for p in found if _IMAGE.match(p.name).group(1) not in self._pos_files]

    def _find_z_file(self) -> dict[str, str]:
        for candidate in (self.root / "z.txt", self.root / "processedData" / "z.txt"):
            if candidate.exists():
                return read_z_file(candidate)
        return {}

    def object_id(self, image_id: str) -> str | None:
        """Object identity from z.txt, or None when no z.txt was found."""
        return self._objects.get(image_id)

    def __len__(self) -> int:
        return len(self.image_ids)

    def _depth(self, image_id: str, shape) -> np.ndarray | None:
        pos_path = self._pos_files[image_id]
        tiff = pos_path.with_name(f"{image_id}d.tiff")
        if tiff.exists():
            from sgdn.data.jacquard import read_depth_tiff

            return read_depth_tiff(tiff)
        cloud = pos_path.with_name(f"{image_id}.txt")
        return read_pcd_depth(cloud, shape) if cloud.exists() else None

    def ground_truth(self, image_id: str) -> GroundTruth:
        """Positive rectangles of ``image_id`` without reading the image."""
        return self._ground_truth[image_id]

    def cache_key(self, index: int) -> str:
        """The image file's path, size and time (:func:`sgdn.data.dataset.file_key`)."""
        from sgdn.data.dataset import file_key

        return file_key(self.source_file(index))

    def source_file(self, index: int) -> str:
        """The RGB file of image ``index`` (not decoded)."""
        image_id = self.image_ids[index]
        return str(self._pos_files[image_id].with_name(f"{image_id}r.png"))

    def __getitem__(self, index: int) -> Sample:
        import cv2

        image_id = self.image_ids[index]
        pos_path = self._pos_files[image_id]
        rgb_path = Path(self.source_file(index))
        bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise FileNotFoundError(f"cannot read Cornell image {rgb_path}")
        neg_path = pos_path.with_name(f"{image_id}cneg.txt")
        negatives = read_cornell_rectangles(neg_path)[0] if neg_path.exists() else np.zeros((0, 5))
        return Sample(
            image_id=image_id,
            image=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            rectangles=self._ground_truth[image_id].rectangles,
            depth=self._depth(image_id, bgr.shape[:2]) if self.load_depth else None,
            negative_rectangles=negatives,
            directional=False,
            object_id=self._objects.get(image_id),
            source=str(rgb_path),
        )


def read_z_file(path: str | Path) -> dict[str, str]:
    """``{"pcd0100": object_id}`` from a Cornell ``z.txt`` (duplicate lines must agree)."""
    path = Path(path)
    out: dict[str, str] = {}
    for line_no, line in enumerate(read_text_file(path, "text").splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) < 2 or not fields[0].isdigit():
            raise ValueError(
                f"{path}:{line_no}: expected '<4-digit image id> <object id> ...', got {line.strip()!r}"
            )
        image_id = f"pcd{int(fields[0]):04d}"
        if out.get(image_id, fields[1]) != fields[1]:
            raise ValueError(f"{path}:{line_no}: {image_id} has two object ids")
        out[image_id] = fields[1]
    return out


def read_pcd_depth(path: str | Path, shape=(480, 640)) -> np.ndarray:
    """Depth in metres ``float32 [H, W]`` from a Cornell PCD ASCII point cloud (module doc)."""
    import cv2

    path = Path(path)
    lines = read_text_file(path, "text").splitlines()
    fields, start = None, None
    for line_no, line in enumerate(lines, start=1):
        if line.startswith("FIELDS"):
            fields = line.split()[1:]
        if line.startswith("DATA"):
            if "ascii" not in line:
                raise ValueError(f"{path}:{line_no}: only 'DATA ascii' point clouds are supported")
            start = line_no
            break
    if fields is None or start is None or "index" not in fields:
        raise ValueError(
            f"{path}: expected a PCD header with 'FIELDS x y z rgb index' and 'DATA ascii'"
        )
    try:
        points = np.loadtxt(lines[start:], dtype=np.float64, ndmin=2)
    except ValueError as error:
        raise ValueError(f"{path}: malformed point line after line {start}: {error}") from None
    if points.shape[1] != len(fields):
        raise ValueError(
            f"{path}: points have {points.shape[1]} values, the header names {len(fields)}"
        )
    x, y, z = (points[:, fields.index(k)] for k in ("x", "y", "z"))
    index = points[:, fields.index("index")].astype(np.int64)
    height, width = shape
    depth = np.zeros(height * width, np.float32)
    keep = (index >= 0) & (index < height * width)
    depth[index[keep]] = np.sqrt(x[keep] ** 2 + y[keep] ** 2 + z[keep] ** 2) / 1000.0
    depth = depth.reshape(height, width)
    holes = (depth == 0).astype(np.uint8)
    if holes.any() and not holes.all():
        depth = cv2.inpaint(depth, holes, 1, cv2.INPAINT_NS)
    return depth
