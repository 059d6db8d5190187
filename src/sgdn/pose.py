"""From a triangle grasp in the image to the full 7D gripper configuration (paper section III-A).

The oriented base-fixed triangle projects back to a 3D position, a 3D orientation and the
gripper opening: the centre ``(x, y)`` and the depth give the position, the angle ``theta`` and
the surface normal at the point give the orientation, the height ``omega`` with the depth and
the focal length gives the opening in metres.

Conventions:

* Pixels: ``x`` = column (right), ``y`` = row (down); ``theta`` radians counter-clockwise on
  screen towards the single-finger apex, i.e. the image direction ``(cos theta, -sin theta)``.
* Camera frame (OpenCV pinhole): ``x`` right, ``y`` down, ``z`` forward along the optical
  axis; a pixel ``(u, v)`` at depth ``z`` is ``((u - cx) z / fx, (v - cy) z / fy, z)``.
  Intrinsics are ``(fx, fy, cx, cy)`` in pixels.
* Depth maps are ``float [H, W]`` in metres along the optical axis (``z``), or Euclidean range
  from the camera centre when ``depth_is_range=True`` (Cornell's generated ``d.tiff``). Zero,
  negative and non-finite values are missing.
* World frame (only when ``camera_to_world``, a ``4 x 4`` homogeneous transform, is given):
  ``z`` points up, away from the table.
* Gripper frame (the columns of :attr:`GripperPose.rotation`): ``z`` = approach direction,
  into the surface (minus the surface normal, which points towards the camera); ``x`` = closing
  direction, from the two-finger base towards the single-finger apex (the image direction
  ``theta`` carried onto the surface plane); ``y = z x x`` (right-handed), along the two-finger
  base.

Which base ``d`` wins: the triangle base in image pixels comes from the model (the value it was
trained and validated with, ``data.gripper_base_px``) until depth and intrinsics give the scale
of a grasp; then, with a physical gripper (:class:`sgdn.gripper.Gripper`, metres), its base
wins for that grasp (``d_px = base_m / metres per pixel`` at its depth, across ``theta``), and
a grasp that needs more opening than its stroke gets no pose.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sgdn.geometry import TriangleGrasp, direction
from sgdn.gripper import Gripper

NORMAL_RADIUS_PX = 4
"""Half-size of the window of depth pixels a plane is fitted to for the surface normal."""


@dataclass(frozen=True)
class GripperPose:
    """A 7D grasp: 3D position, 3D orientation and opening (see the module's conventions).

    * ``position``: ``(3,)`` metres, in ``frame`` (``"camera"`` or ``"world"``);
    * ``rotation``: ``(3, 3)`` rotation whose columns are the gripper's x (closing, towards the
      apex), y (along the base) and z (approach) axes in ``frame``;
    * ``opening``: gripper opening in metres (the triangle height ``omega`` at the grasp depth);
    * ``base``: the triangle base ``d`` in metres at the grasp depth (across ``theta``);
    * ``depth``: the depth value used, metres along the optical axis;
    * ``depth_source``: ``"pixel"`` (the grasp pixel's depth) or ``"neighbourhood"`` (it was
      missing and the nearest valid depth within ``search_radius`` was used);
    * ``normal_source``: ``"surface"`` (plane fitted to the depth around the point),
      ``"table"`` (``top_down=True``) or ``"camera"`` (too few valid depths for a plane: the
      approach falls back to the optical axis);
    * ``grasp``: the image-space triangle it came from.
    """

    position: np.ndarray
    rotation: np.ndarray
    opening: float
    base: float
    depth: float
    depth_source: str
    normal_source: str
    frame: str
    grasp: TriangleGrasp

    @property
    def approach(self) -> np.ndarray:
        """The approach direction (gripper z axis) in ``frame``."""
        return self.rotation[:, 2]

    @property
    def closing(self) -> np.ndarray:
        """The closing direction towards the single finger (gripper x axis) in ``frame``."""
        return self.rotation[:, 0]

    def quaternion(self) -> np.ndarray:
        """The orientation as a unit quaternion ``(x, y, z, w)``."""
        return rotation_to_quaternion(self.rotation)

    @classmethod
    def from_dict(cls, data: dict, grasp: TriangleGrasp) -> GripperPose:
        """Inverse of :meth:`as_dict` (the image-space ``grasp`` is given separately)."""
        return cls(
            position=np.asarray(data["position"], np.float64),
            rotation=np.asarray(data["rotation"], np.float64),
            opening=float(data["opening"]),
            base=float(data["base"]),
            depth=float(data["depth"]),
            depth_source=str(data["depth_source"]),
            normal_source=str(data["normal_source"]),
            frame=str(data["frame"]),
            grasp=grasp,
        )

    def as_dict(self) -> dict:
        """JSON-friendly form: position, quaternion (x, y, z, w), rotation rows, opening, ..."""
        return {
            "frame": self.frame,
            "position": [float(v) for v in self.position],
            "quaternion_xyzw": [float(v) for v in self.quaternion()],
            "rotation": [[float(v) for v in row] for row in self.rotation],
            "opening": float(self.opening),
            "base": float(self.base),
            "depth": float(self.depth),
            "depth_source": self.depth_source,
            "normal_source": self.normal_source,
        }


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` of a ``3 x 3`` rotation matrix (``w >= 0``)."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = s / 4
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def check_intrinsics(intrinsics: Sequence[float]) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` as floats, each finite and the focal lengths > 0; a ValueError
    naming the first value that is not."""
    values = tuple(float(v) for v in np.asarray(intrinsics, dtype=np.float64).reshape(-1))
    if len(values) != 4:
        raise ValueError(
            f"intrinsics must be 4 finite numbers (fx, fy, cx, cy), got {intrinsics!r}"
        )
    for key, value in zip(("fx", "fy", "cx", "cy"), values, strict=True):
        if not math.isfinite(value):
            raise ValueError(f"intrinsics {key} must be a finite number (pixels), got {value}")
    for key, value in zip(("fx", "fy"), values[:2], strict=True):
        if value <= 0:
            raise ValueError(f"intrinsics {key} (a focal length) must be > 0, got {value}")
    return values  # type: ignore[return-value]


def check_camera_to_world(transform: Any) -> np.ndarray:
    """``camera_to_world`` as a finite ``4 x 4`` float64 transform; a ValueError otherwise."""
    try:
        matrix = np.asarray(transform, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"camera_to_world must be a 4x4 transform of numbers, got {transform!r}"
        ) from None
    if matrix.shape != (4, 4):
        raise ValueError(f"camera_to_world must be a 4x4 transform, got shape {matrix.shape}")
    if not np.isfinite(matrix).all():
        raise ValueError("camera_to_world must be finite, got NaN or infinite entries")
    return matrix


def pixel_rays(cols: np.ndarray, rows: np.ndarray, intrinsics: Sequence[float]) -> np.ndarray:
    """Rays ``[..., 3]`` with ``z = 1`` through pixels ``(col, row)`` (camera frame)."""
    fx, fy, cx, cy = check_intrinsics(intrinsics)
    cols, rows = np.asarray(cols, np.float64), np.asarray(rows, np.float64)
    return np.stack([(cols - cx) / fx, (rows - cy) / fy, np.ones_like(cols)], axis=-1)


def depth_to_z(depth: np.ndarray, intrinsics: Sequence[float], is_range: bool) -> np.ndarray:
    """Depth along the optical axis from a depth map (a copy; range maps are converted)."""
    z = np.asarray(depth, dtype=np.float64)
    if not is_range:
        return z.copy()
    rows, cols = np.mgrid[0 : z.shape[0], 0 : z.shape[1]]
    return z / np.linalg.norm(pixel_rays(cols, rows, intrinsics), axis=-1)


def _valid(z: np.ndarray) -> np.ndarray:
    return np.isfinite(z) & (z > 0)


def _find_depth(z: np.ndarray, row: int, col: int, search_radius: int) -> tuple[float, str]:
    """Depth at ``(row, col)``, else the median of the nearest valid depths within the radius."""
    height, width = z.shape
    if 0 <= row < height and 0 <= col < width and _valid(z[row, col]):
        return float(z[row, col]), "pixel"
    r0, r1 = max(0, row - search_radius), min(height, row + search_radius + 1)
    c0, c1 = max(0, col - search_radius), min(width, col + search_radius + 1)
    if r0 < r1 and c0 < c1:
        rows, cols = np.mgrid[r0:r1, c0:c1]
        dist2 = (rows - row) ** 2 + (cols - col) ** 2
        ok = _valid(z[r0:r1, c0:c1]) & (dist2 <= search_radius**2)
        if ok.any():
            nearest = ok & (dist2 == dist2[ok].min())
            return float(np.median(z[r0:r1, c0:c1][nearest])), "neighbourhood"
    raise ValueError(
        f"no valid depth at grasp pixel (x={col}, y={row}) or within {search_radius} px of it "
        f"in the {height}x{width} depth map (zero, negative and non-finite values are missing); "
        "fill depth holes or pass a larger search_radius"
    )


def _surface_normal(
    z: np.ndarray, row: int, col: int, intrinsics: Sequence[float], radius: int
) -> np.ndarray | None:
    """Unit normal (towards the camera) of a plane fitted to the depth around the point."""
    height, width = z.shape
    r0, r1 = max(0, row - radius), min(height, row + radius + 1)
    c0, c1 = max(0, col - radius), min(width, col + radius + 1)
    rows, cols = np.mgrid[r0:r1, c0:c1]
    window = z[r0:r1, c0:c1]
    ok = _valid(window)
    if ok.sum() < 6:
        return None
    points = pixel_rays(cols[ok], rows[ok], intrinsics) * window[ok][:, None]
    centred = points - points.mean(axis=0)
    _, singular, vt = np.linalg.svd(centred, full_matrices=False)
    if singular[1] < 1e-9 * max(singular[0], 1e-12):  # collinear points: no plane
        return None
    normal = vt[2]
    return -normal if normal @ points.mean(axis=0) > 0 else normal


def _closing_axis(
    point: np.ndarray, normal: np.ndarray, grasp: TriangleGrasp, intrinsics: Sequence[float]
) -> np.ndarray:
    """The image direction ``theta`` carried onto the plane through ``point`` with ``normal``:
    the 3D direction from the point to where the ray one pixel along ``theta`` meets the plane."""
    step = direction(grasp.theta)
    ray = pixel_rays(grasp.x + step[0], grasp.y + step[1], intrinsics)
    denominator = float(normal @ ray)
    if abs(denominator) > 1e-9:
        along = ray * (float(normal @ point) / denominator) - point
    else:  # the plane is seen edge-on: project the image direction instead
        along = np.array([step[0], step[1], 0.0])
    along = along - (along @ normal) * normal
    norm = np.linalg.norm(along)
    if norm < 1e-12:
        raise ValueError(f"the grasp direction theta={grasp.theta:.3f} is along the approach axis")
    return along / norm


def grasp_to_pose(
    grasp: TriangleGrasp,
    depth: np.ndarray,
    intrinsics: Sequence[float],
    camera_to_world: np.ndarray | None = None,
    top_down: bool = False,
    search_radius: int = 5,
    normal_radius: int = NORMAL_RADIUS_PX,
    depth_is_range: bool = False,
    gripper: Gripper | None = None,
) -> GripperPose:
    """The 7D gripper pose of ``grasp`` (original-image pixels) from a depth map.

    * position: the grasp pixel back-projected at its depth (or, when that depth is missing,
      the nearest valid depth within ``search_radius`` pixels, reported as
      ``depth_source="neighbourhood"``); ``ValueError`` when there is none;
    * orientation: approach = minus the surface normal of a plane fitted to the depths within
      ``normal_radius`` pixels, or the table normal when ``top_down`` (world ``-z`` with
      ``camera_to_world``, else the optical axis); closing axis = ``theta`` carried onto the
      plane perpendicular to the approach (see :func:`_closing_axis`);
    * opening: ``omega`` pixels at depth ``z`` along ``theta``,
      ``omega * z * sqrt((cos(theta) / fx)^2 + (sin(theta) / fy)^2)`` metres; the base ``d``
      likewise across ``theta`` (``sin`` and ``cos`` swapped);
    * with ``gripper`` (:class:`sgdn.gripper.Gripper`): the returned pose's ``grasp`` carries
      the gripper's base in pixels at this depth, ``base`` is ``gripper.base_m``, and an opening
      wider than ``gripper.stroke_m`` (when given) raises ``ValueError`` (which ``d`` wins: module
      docstring).

    The result is in the camera frame, or the world frame when ``camera_to_world`` is given.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth must be an [H, W] map in metres, got shape {depth.shape}")
    fx, fy, _, _ = check_intrinsics(intrinsics)
    z = depth_to_z(depth, intrinsics, depth_is_range)
    row, col = int(round(grasp.y)), int(round(grasp.x))
    z_point, depth_source = _find_depth(z, row, col, int(search_radius))
    point = pixel_rays(grasp.x, grasp.y, intrinsics) * z_point

    cam_from_world = None
    if camera_to_world is not None:
        cam_from_world = check_camera_to_world(camera_to_world)[:3, :3].T
    if top_down:
        up = cam_from_world @ np.array([0.0, 0.0, 1.0]) if cam_from_world is not None else None
        normal, normal_source = (up if up is not None else np.array([0.0, 0.0, -1.0])), "table"
    else:
        normal = _surface_normal(z, row, col, intrinsics, int(normal_radius))
        normal_source = "surface"
        if normal is None:
            normal, normal_source = np.array([0.0, 0.0, -1.0]), "camera"
    normal = normal / np.linalg.norm(normal)
    x_axis = _closing_axis(point, normal, grasp, intrinsics)
    z_axis = -normal
    rotation = np.stack([x_axis, np.cross(z_axis, x_axis), z_axis], axis=1)
    c, s = math.cos(grasp.theta), math.sin(grasp.theta)
    opening = grasp.width * z_point * math.hypot(c / fx, s / fy)
    metres_across = z_point * math.hypot(s / fx, c / fy)  # per pixel along the base
    if gripper is not None:
        if gripper.stroke_m is not None and opening > gripper.stroke_m:
            raise ValueError(
                f"the grasp at (x={grasp.x:.1f}, y={grasp.y:.1f}) needs an opening of "
                f"{opening:.4f} m, more than the gripper's stroke {gripper.stroke_m:.4f} m"
            )
        grasp = replace(grasp, base=gripper.base_m / metres_across)
    base = grasp.base * metres_across

    frame = "camera"
    if camera_to_world is not None:
        transform = np.asarray(camera_to_world, dtype=np.float64)
        point = transform[:3, :3] @ point + transform[:3, 3]
        rotation = transform[:3, :3] @ rotation
        frame = "world"
    return GripperPose(
        position=point,
        rotation=rotation,
        opening=float(opening),
        base=float(base),
        depth=z_point,
        depth_source=depth_source,
        normal_source=normal_source,
        frame=frame,
        grasp=grasp,
    )
