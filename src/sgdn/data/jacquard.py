"""Jacquard dataset loader (layout: ``../shared/data/jacquard-samples/README.md``).

Layout: ``PATH/**/<hash>/<k>_<hash>_RGB.png`` beside ``<k>_<hash>_perfect_depth.tiff``,
``<k>_<hash>_stereo_depth.tiff``, ``<k>_<hash>_mask.png`` and ``<k>_<hash>_grasps.txt``.
``grasps.txt`` lines are ``x;y;theta;opening;jaws`` (CRLF endings; x = column, y = row; theta
in degrees, clockwise on screen, so it is negated; consecutive lines with the same centre and
angle are one grasp with several jaw sizes: they are kept as separate rectangles, which the
rectangle metric treats as alternatives). The image id is ``<k>_<hash>``, the object id the
hash. Grasps are parallel-jaw (``directional=False``). Rectangles of zero area or wholly outside
the image are dropped (``num_dropped_rectangles``), scenes without ``grasps.txt`` left out
(``images_without_labels``), with one warning each (:mod:`sgdn.data.unusable`).
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import numpy as np

from sgdn.data.sample import GroundTruth, Sample
from sgdn.data.unusable import image_size_of, usable_rectangles, warn_dropped
from sgdn.geometry import GraspRectangle
from sgdn.io import read_number_lines

_GRASPS = re.compile(r"^(\d+)_(.+)_grasps\.txt$")


def read_jacquard_grasps(path: str | Path) -> np.ndarray:
    """``(N, 5)`` rectangles ``[x, y, angle, opening, jaw]`` from a ``grasps.txt``."""
    path = Path(path)
    expected = "'x;y;theta;opening;jaws' (five numbers)"
    rects = []
    for line_no, (x, y, theta, opening, jaw) in read_number_lines(path, 5, expected, sep=";"):
        try:
            rects.append(GraspRectangle.from_jacquard(x, y, theta, opening, jaw).as_array())
        except ValueError as error:
            raise ValueError(f"{path}:{line_no}: expected {expected}: {error}") from None
    return np.stack(rects) if rects else np.zeros((0, 5))


def read_depth_tiff(path: Path) -> np.ndarray:
    """A float32 depth TIFF (metres); LZW TIFFs decode with OpenCV or Pillow."""
    import cv2

    depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if depth is None:
        from PIL import Image

        try:
            with Image.open(path) as img:
                depth = np.asarray(img)
        except Exception as error:  # PIL raises many types for corrupt files; name the file
            raise ValueError(f"{path}: not a readable depth TIFF ({error})") from None
    return np.asarray(depth, np.float32)


class JacquardDataset:
    """Jacquard scenes; ``depth="perfect"`` (default) or ``"stereo"`` fills ``Sample.depth``."""

    name = "jacquard"
    gripper_base_px = None

    def __init__(self, root: str | Path, depth: str = "perfect") -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"Jacquard folder {self.root} does not exist")
        if depth not in ("perfect", "stereo", "none"):
            raise ValueError(f"depth must be 'perfect', 'stereo' or 'none', got {depth!r}")
        self.depth_kind = depth
        self._grasp_files: dict[str, Path] = {}
        self._object: dict[str, str] = {}
        for path in sorted(self.root.rglob("*_grasps.txt")):
            match = _GRASPS.match(path.name)
            if match:
                image_id = f"{match.group(1)}_{match.group(2)}"
                self._grasp_files[image_id] = path
                self._object[image_id] = match.group(2)
        if not self._grasp_files:
            raise FileNotFoundError(
                f"no Jacquard grasps under {self.root}: expected <hash>/<k>_<hash>_grasps.txt "
                "beside <k>_<hash>_RGB.png"
            )
        self.image_ids = list(self._grasp_files)
        counts: Counter = Counter()
        self._truth = {
            i: GroundTruth(
                usable_rectangles(
                    read_jacquard_grasps(p), image_size_of(self._file(i, "RGB.png")), counts
                )
            )
            for i, p in self._grasp_files.items()
        }
        self.num_dropped_rectangles = sum(counts.values())
        self.images_without_labels = [
            str(p) for p in sorted(self.root.rglob("*_RGB.png"))
            if p.name[: -len("_RGB.png")] not in self._grasp_files
        ]  # fmt: skip
        warn_dropped(self.root, counts, self.images_without_labels, "<id>_grasps.txt")

    def __len__(self) -> int:
        return len(self.image_ids)

    def object_id(self, image_id: str) -> str:
        return self._object[image_id]

    def ground_truth(self, image_id: str) -> GroundTruth:
        return self._truth[image_id]

    def _file(self, image_id: str, suffix: str) -> Path:
        return self._grasp_files[image_id].with_name(f"{image_id}_{suffix}")

    def cache_key(self, index: int) -> str:
        """The image file's path, size and time (:func:`sgdn.data.dataset.file_key`)."""
        from sgdn.data.dataset import file_key

        return file_key(self.source_file(index))

    def source_file(self, index: int) -> str:
        """The RGB file of scene ``index`` (not decoded)."""
        return str(self._file(self.image_ids[index], "RGB.png"))

    def __getitem__(self, index: int) -> Sample:
        import cv2

        image_id = self.image_ids[index]
        rgb_path = self._file(image_id, "RGB.png")
        bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise FileNotFoundError(f"cannot read Jacquard image {rgb_path}")
        depth, depth_path = None, None
        if self.depth_kind != "none":
            depth_path = self._file(image_id, f"{self.depth_kind}_depth.tiff")
            depth = read_depth_tiff(depth_path) if depth_path.exists() else None
        mask_path = self._file(image_id, "mask.png")
        mask = None
        if mask_path.exists():
            raw = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE)
            if raw is None:
                raise FileNotFoundError(f"cannot read Jacquard mask {mask_path}")
            mask = (raw > 127).astype(np.uint8)
        for name, found, path in (("depth", depth, depth_path), ("mask", mask, mask_path)):
            if found is not None and found.shape[:2] != bgr.shape[:2]:
                raise ValueError(
                    f"{path}: the {name} is {found.shape[1]} x {found.shape[0]} but the image is "
                    f"{bgr.shape[1]} x {bgr.shape[0]}: replace it with the scene's own {name}"
                )
        return Sample(
            image_id=image_id,
            image=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            rectangles=self._truth[image_id].rectangles,
            depth=depth,
            mask=mask,
            directional=False,
            object_id=self._object[image_id],
            source=str(rgb_path),
        )
