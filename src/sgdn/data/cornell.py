"""Cornell Grasp Dataset loader (layout and quirks: ``../shared/FORMATS.md``).

Layout: ``PATH/**/pcdXXXXr.png`` (RGB, 640 x 480) beside ``pcdXXXXcpos.txt`` and
``pcdXXXXcneg.txt``, 4 lines ``x y`` per rectangle (x = column, y = row; vertex 0 -> 1 is the
opening). Rectangles with NaN coordinates are dropped and counted in ``num_dropped_rectangles``.
The image id is the file prefix, e.g. ``pcd0100``.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from sgdn.data.sample import GroundTruth, Sample
from sgdn.geometry import GraspRectangle

_ID_PATTERN = re.compile(r"^(pcd\d{4})cpos\.txt$")


def read_cornell_rectangles(path: str | Path) -> tuple[np.ndarray, int]:
    """Read a ``cpos``/``cneg`` file into ``(N, 5)`` rectangles; returns (rectangles, dropped).

    Each rectangle is 4 consecutive ``x y`` lines. A rectangle with a NaN coordinate is dropped
    and counted. Malformed lines raise ``ValueError`` naming the file and the line.
    """
    path = Path(path)
    points: list[tuple[float, float]] = []
    for line_no, line in enumerate(path.read_text().splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 2:
            raise ValueError(
                f"{path}:{line_no}: expected 'x y' (two numbers), got {line.strip()!r}"
            )
        try:
            points.append((float(fields[0]), float(fields[1])))
        except ValueError:
            raise ValueError(
                f"{path}:{line_no}: expected 'x y' (two numbers), got {line.strip()!r}"
            ) from None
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

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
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
        self.num_dropped_rectangles = 0
        self._ground_truth: dict[str, GroundTruth] = {}
        for image_id, path in self._pos_files.items():
            rects, dropped = read_cornell_rectangles(path)
            self.num_dropped_rectangles += dropped
            self._ground_truth[image_id] = GroundTruth(rects, directional=False)
        if self.num_dropped_rectangles:
            warnings.warn(
                f"{self.root}: dropped {self.num_dropped_rectangles} rectangles with NaN coordinates",
                stacklevel=2,
            )

    def __len__(self) -> int:
        return len(self.image_ids)

    def ground_truth(self, image_id: str) -> GroundTruth:
        """Positive rectangles of ``image_id`` without reading the image."""
        return self._ground_truth[image_id]

    def __getitem__(self, index: int) -> Sample:
        import cv2

        image_id = self.image_ids[index]
        pos_path = self._pos_files[image_id]
        rgb_path = pos_path.with_name(f"{image_id}r.png")
        bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise FileNotFoundError(f"cannot read Cornell image {rgb_path}")
        neg_path = pos_path.with_name(f"{image_id}cneg.txt")
        negatives = read_cornell_rectangles(neg_path)[0] if neg_path.exists() else np.zeros((0, 5))
        return Sample(
            image_id=image_id,
            image=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            rectangles=self._ground_truth[image_id].rectangles,
            negative_rectangles=negatives,
            directional=False,
            source=str(rgb_path),
        )
