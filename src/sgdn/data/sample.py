"""The common sample type every dataset loader returns, and the dense pixel-level grasp label.

Conventions: arrays are indexed ``[row, col]`` (``y``, ``x``); angles are radians,
counter-clockwise on screen, in ``[0, 2*pi)`` for triangle labels; widths are pixels.
Rectangles are ``(N, 5)`` float64 arrays ``[x, y, angle, opening, jaw]`` (see
:mod:`sgdn.geometry`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sgdn.encoding import MAX_ANGLES_PER_PIXEL


@dataclass
class GraspLabel:
    """Pixel-level triangle label of one image (paper section III-B), dense at image size.

    * ``confidence``: ``uint8 [H, W]``, 1 on grasp pixels.
    * ``angles``: ``float32 [S, H, W]``, label directions in ``[0, 2*pi)``; NaN = empty slot.
      One direction uses slot 0; two directions (``theta``, ``theta + pi``) use slots 0 and 1;
      overlapping regions union their angles into further slots.
    * ``any_angle``: ``bool [H, W]``, unconstrained pixels (round objects: any direction).
    * ``width``: ``float32 [H, W]``, the grasp width (triangle height) in pixels; 0 off-grasp.
    """

    confidence: np.ndarray
    angles: np.ndarray
    any_angle: np.ndarray
    width: np.ndarray

    def __post_init__(self) -> None:
        h, w = self.confidence.shape
        if self.angles.ndim != 3 or self.angles.shape[1:] != (h, w):
            raise ValueError(f"angles must be [S, {h}, {w}], got {self.angles.shape}")
        for name in ("any_angle", "width"):
            if getattr(self, name).shape != (h, w):
                raise ValueError(f"{name} must be [{h}, {w}], got {getattr(self, name).shape}")

    @classmethod
    def empty(cls, height: int, width: int, slots: int = MAX_ANGLES_PER_PIXEL) -> GraspLabel:
        """A label with no grasp pixel."""
        return cls(
            confidence=np.zeros((height, width), np.uint8),
            angles=np.full((slots, height, width), np.nan, np.float32),
            any_angle=np.zeros((height, width), bool),
            width=np.zeros((height, width), np.float32),
        )

    @property
    def shape(self) -> tuple[int, int]:
        return self.confidence.shape

    @property
    def num_pixels(self) -> int:
        """Number of labelled grasp pixels."""
        return int(self.confidence.sum())

    def bounds(self) -> tuple[int, int, int, int] | None:
        """``(r0, r1, c0, c1)``: the bounding box (ends exclusive) of the grasp pixels, or None."""
        any_row = np.flatnonzero(self.confidence.any(axis=1))
        if any_row.size == 0:
            return None
        any_col = np.flatnonzero(self.confidence[any_row[0] : any_row[-1] + 1].any(axis=0))
        return int(any_row[0]), int(any_row[-1]) + 1, int(any_col[0]), int(any_col[-1]) + 1


@dataclass
class GroundTruth:
    """What the rectangle metric compares a prediction with, for one image.

    ``rectangles`` ``(N, 5)`` ``[x, y, angle, opening, jaw]``. ``directional`` says whether their
    angles are directions in ``[0, 2*pi)`` (three-finger labels) or only defined modulo ``pi``
    (parallel-jaw ground truth). ``label`` is the region label, used when scoring against
    pixel-level labels (see :func:`sgdn.metric.rectangles_from_label`).
    """

    rectangles: np.ndarray
    directional: bool = False
    label: GraspLabel | None = None


@dataclass
class Sample:
    """One image of a dataset, with named fields (never a positional tuple).

    * ``image_id``: the id the loader gives it (Cornell ``pcd0100``, Jacquard ``0_<hash>``,
      SGDN labels the prefix before ``Label.txt``); prediction files use it.
    * ``image``: ``uint8 [H, W, 3]`` RGB.
    * ``depth``: ``float32 [H, W]`` metres, or None.
    * ``mask``: ``uint8``/``int32 [H, W]`` object mask (0 = background), or None.
    * ``rectangles``: ``(N, 5)`` positive grasp rectangles for the metric.
    * ``negative_rectangles``: ``(M, 5)`` negative rectangles (Cornell), possibly empty.
    * ``directional``: whether ``rectangles`` carry directions in ``[0, 2*pi)``.
    * ``label``: the pixel-level triangle label, or None when the loader has none.
    * ``object_id``: object identity for object-wise splits, or None when unknown.
    * ``source``: the file the sample was read from, for messages.
    * ``affine``: ``float64 [2, 3]`` mapping the original image's pixel ``(x, y)`` to this
      sample's pixels after a transform (:mod:`sgdn.data.transforms`), or None (untransformed).
    * ``pixel_scale``: objects in ``image`` appear at this many times their size in the
      reference image (a 640 x 480 Cornell photo), e.g. 0.7 for crops published at 0.7 of the
      photo's pixels (a spec's ``@scale=S``, :mod:`sgdn.data.spec`); training and evaluation
      then resize by ``1 / pixel_scale`` in place of ``data.augment.long_side``. None: not
      stated (``long_side`` applies).
    """

    image_id: str
    image: np.ndarray
    rectangles: np.ndarray
    depth: np.ndarray | None = None
    mask: np.ndarray | None = None
    negative_rectangles: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    directional: bool = False
    label: GraspLabel | None = None
    object_id: str | None = None
    source: str = ""
    affine: np.ndarray | None = None
    pixel_scale: float | None = None

    def ground_truth(self) -> GroundTruth:
        return GroundTruth(self.rectangles, self.directional, self.label)
