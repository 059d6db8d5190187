"""What the detector takes and gives: :class:`DetectRequest` (one image and its settings) and
:class:`Detection` (its grasps, directions and poses in the image's own pixels)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgdn.geometry import TriangleGrasp
from sgdn.pose import GripperPose


@dataclass
class Detection:
    """Detections of one image, in its original pixel coordinates.

    * ``grasps``: best first (one for ``top_k=1``, up to ``top_k`` peaks otherwise); empty when
      no pixel exceeds the confidence threshold ("no grasp");
    * ``angles``: per grasp, every likely direction at its point (radians, best first);
    * ``poses``: per grasp, its :class:`~sgdn.pose.GripperPose`, or None where it could not be
      computed (``pose_errors`` says why); None when no depth/intrinsics were given;
    * ``affine``: the 2x3 map from original to network-input pixels;
    * ``maps``: when requested, ``{"confidence", "angle", "width"}`` float arrays at the
      network input (grasp probability, most probable angle in radians, width in pixels).
    """

    grasps: list[TriangleGrasp]
    angles: list[tuple[float, ...]]
    image_size: tuple[int, int]  # (height, width)
    affine: np.ndarray
    poses: list[GripperPose | None] | None = None
    pose_errors: list[str | None] | None = None
    maps: dict[str, np.ndarray] | None = None

    @property
    def best(self) -> TriangleGrasp | None:
        """The most confident grasp, or None when there is none."""
        return self.grasps[0] if self.grasps else None

    def as_dict(self) -> dict:
        """JSON-friendly form (grasps as PRED.json records, poses as :meth:`GripperPose.as_dict`)."""
        out: dict[str, Any] = {
            "image_size": {"height": self.image_size[0], "width": self.image_size[1]},
            "grasps": [g.as_dict() for g in self.grasps],
            "angles": [list(a) for a in self.angles],
            "affine": np.asarray(self.affine, np.float64).tolist(),
        }
        if self.poses is not None:
            out["poses"] = [p.as_dict() if p is not None else None for p in self.poses]
            out["pose_errors"] = self.pose_errors
        return out

    @classmethod
    def from_dict(cls, data: dict) -> Detection:
        """Inverse of :meth:`as_dict` (and of the service's answer, which has its keys)."""
        size = data["image_size"]
        grasps = [TriangleGrasp.from_dict(g) for g in data["grasps"]]
        poses = None
        if data.get("poses") is not None:
            poses = [
                None if p is None else GripperPose.from_dict(p, g)
                for p, g in zip(data["poses"], grasps, strict=True)
            ]
        return cls(
            grasps=grasps,
            angles=[tuple(a) for a in data.get("angles", [[] for _ in grasps])],
            image_size=(int(size["height"]), int(size["width"])),
            affine=np.asarray(data["affine"], np.float64),
            poses=poses,
            pose_errors=data.get("pose_errors"),
        )


@dataclass
class DetectRequest:
    """One image to detect in, with its own settings (see :meth:`GraspDetector.detect`).

    ``rgb`` is ``uint8 [H, W, 3]``; ``depth`` ``float [H, W]`` metres and ``intrinsics``
    ``(fx, fy, cx, cy)`` give 7D poses; ``confidence_threshold`` None keeps the model's;
    ``pixel_scale`` the image's object size relative to a 640 x 480 Cornell photo when known
    (:attr:`sgdn.data.sample.Sample.pixel_scale`; it then replaces ``data.augment.long_side``).
    """

    rgb: np.ndarray
    depth: np.ndarray | None = None
    intrinsics: Any = None
    top_k: int = 1
    confidence_threshold: float | None = None
    camera_to_world: np.ndarray | None = None
    top_down: bool = False
    return_maps: bool = False
    pixel_scale: float | None = None

    def check(self) -> DetectRequest:
        """This request, its settings checked: a ValueError saying what was expected for an
        image under :data:`~sgdn.detect.inputs.MIN_IMAGE_SIDE` px a side, a depth map that is
        not ``[H, W]`` of the image's size, ``top_k`` that is not a whole number >= 1,
        intrinsics that are not finite with ``fx, fy > 0``, or a non-finite ``camera_to_world``
        ``confidence_threshold`` or ``pixel_scale``."""
        from sgdn.detect.inputs import check_image_side, parse_intrinsics
        from sgdn.pose import check_camera_to_world

        check_image_side(*np.shape(self.rgb)[:2])
        _check_top_k(self.top_k)
        if self.depth is not None:
            _check_depth(np.asarray(self.depth), np.shape(self.rgb)[:2])
        if self.intrinsics is not None:
            parse_intrinsics(self.intrinsics)
        if self.camera_to_world is not None:
            check_camera_to_world(self.camera_to_world)
        threshold = self.confidence_threshold
        if threshold is not None and not (
            isinstance(threshold, int | float) and 0 <= threshold < 1
        ):
            raise ValueError(f"confidence_threshold must be a number in [0, 1), got {threshold!r}")
        scale = self.pixel_scale
        if scale is not None and not (isinstance(scale, int | float) and 0 < scale < math.inf):
            raise ValueError(f"pixel_scale must be a number > 0 (or None), got {scale!r}")
        return self


def _check_top_k(top_k: Any) -> None:
    whole = isinstance(top_k, int | np.integer) and not isinstance(top_k, bool)
    if not whole or top_k < 1:
        raise ValueError(f"top_k must be a whole number >= 1 (grasps per image), got {top_k!r}")


def _check_depth(depth: np.ndarray, image_shape: tuple[int, ...]) -> None:
    if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.number):
        raise ValueError(
            f"depth must be a float [H, W] map in metres, got {depth.dtype} of shape {depth.shape}"
            + (
                "; for an [H, W, 3] array pass one channel, depth[..., 0]"
                if depth.ndim == 3
                else ""
            )
        )
    if depth.shape != tuple(image_shape):
        raise ValueError(
            f"depth is {depth.shape[1]} x {depth.shape[0]} but the image is {image_shape[1]} x "
            f"{image_shape[0]}: give the depth map of this image, at its size"
        )
