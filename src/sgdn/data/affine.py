"""2x3 affine maps of pixels, directions, grasps and rectangles (used by training and inference).

Every transform of :mod:`sgdn.data` is one 2x3 affine ``A`` (float64) mapping an original pixel
``(x, y)`` (x = column, y = row, pixel centres at integers, as in ``cv2.warpAffine``) to the
output pixel ``A @ [x, y, 1]``. Angles are mapped through the linear part ``M`` of ``A``: a
direction ``theta`` (unit vector ``(cos theta, -sin theta)``, counter-clockwise on screen,
:func:`sgdn.geometry.direction`) becomes the direction of ``M @ (cos theta, -sin theta)``. So a
rotation by ``+phi`` (counter-clockwise on screen, like ``cv2.getRotationMatrix2D(center,
+degrees(phi), s)``) maps ``theta`` to ``theta + phi``, and a horizontal flip maps ``theta`` to
``pi - theta``. Widths scale with the length of ``M`` along the grasp direction, a triangle's
base with its length across it.
"""

from __future__ import annotations

import math

import numpy as np

from sgdn.geometry import TriangleGrasp, direction, normalize_symmetric_angle, wrap_angle


def similarity_affine(
    src_center: tuple[float, float],
    dst_center: tuple[float, float],
    angle: float = 0.0,
    scale: float = 1.0,
    hflip: bool = False,
) -> np.ndarray:
    """``2x3`` affine: optional mirror about ``src_center``'s column, then rotate by ``angle``
    (radians, counter-clockwise on screen) and scale about it, then move it to ``dst_center``.
    """
    cos, sin = math.cos(angle) * scale, math.sin(angle) * scale
    linear = np.array([[cos, sin], [-sin, cos]])  # cv2.getRotationMatrix2D's rotation
    if hflip:
        linear = linear @ np.diag([-1.0, 1.0])
    src = np.asarray(src_center, np.float64)
    offset = np.asarray(dst_center, np.float64) - linear @ src
    return np.hstack([linear, offset[:, None]])


def compose_affine(outer: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """The affine applying ``inner`` first, then ``outer``."""
    return (np.vstack([outer, [0.0, 0.0, 1.0]]) @ np.vstack([inner, [0.0, 0.0, 1.0]]))[:2]


def invert_affine(affine: np.ndarray) -> np.ndarray:
    """Inverse of a ``2x3`` affine (maps network-input pixels back to original pixels)."""
    full = np.vstack([np.asarray(affine, np.float64), [0.0, 0.0, 1.0]])
    return np.linalg.inv(full)[:2]


def map_points(points: np.ndarray, affine: np.ndarray) -> np.ndarray:
    """Map ``(N, 2)`` points ``(x, y)`` through ``affine``."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    affine = np.asarray(affine, np.float64)
    return pts @ affine[:, :2].T + affine[:, 2]


def map_angles(theta, affine: np.ndarray):
    """Map directions ``theta`` (radians, CCW on screen) through the affine's linear part.

    Returns angles in ``[0, 2*pi)`` (NaN stays NaN) and the length factor along each direction.
    """
    theta = np.asarray(theta, np.float64)
    linear = np.asarray(affine, np.float64)[:, :2]
    unit = direction(theta)
    dx, dy = unit[..., 0], unit[..., 1]
    mx = linear[0, 0] * dx + linear[0, 1] * dy
    my = linear[1, 0] * dx + linear[1, 1] * dy
    return wrap_angle(np.arctan2(-my, mx)), np.hypot(mx, my)


def map_grasp(grasp: TriangleGrasp, affine: np.ndarray) -> TriangleGrasp:
    """A triangle grasp mapped through ``affine``: centre, direction, width and base.

    Use ``map_grasp(g, invert_affine(sample.affine))`` to bring a prediction made on the
    network input back to original-image pixels.
    """
    ((x, y),) = map_points(np.array([[grasp.x, grasp.y]]), affine)
    theta, stretch = map_angles(grasp.theta, affine)
    _, stretch_base = map_angles(grasp.theta + math.pi / 2.0, affine)
    return TriangleGrasp(
        float(x),
        float(y),
        float(theta),
        float(grasp.width * stretch),
        base=float(grasp.base * stretch_base),
        score=grasp.score,
    )


def map_rectangles(rects: np.ndarray, affine: np.ndarray, directional: bool) -> np.ndarray:
    """``(N, 5)`` rectangles ``[x, y, angle, opening, jaw]`` mapped through ``affine``.

    Symmetric (parallel-jaw) angles are wrapped into ``[-pi/2, pi/2)``, directional ones into
    ``[0, 2*pi)``.
    """
    rects = np.asarray(rects, np.float64).reshape(-1, 5)
    if len(rects) == 0:
        return rects.copy()
    out = np.empty_like(rects)
    out[:, :2] = map_points(rects[:, :2], affine)
    angle, stretch = map_angles(rects[:, 2], affine)
    _, stretch_jaw = map_angles(rects[:, 2] + math.pi / 2.0, affine)
    if not directional:
        angle = np.array([normalize_symmetric_angle(a) for a in angle])
    out[:, 2] = angle
    out[:, 3] = rects[:, 3] * stretch
    out[:, 4] = rects[:, 4] * stretch_jaw
    return out
