"""Geometric labeller for the asymmetric three-finger gripper (beyond the paper).

A candidate grasp is a centre ``c = (x, y)``, a direction ``theta`` (radians, counter-clockwise
on screen, unit vector ``u = (cos theta, -sin theta)``; ``n`` is ``u`` turned by +90 degrees)
and an opening ``w`` (pixels). The single finger sits at the apex ``c + u * w / 2``, the two
fingers at the base corners ``c - u * w / 2 +- n * d / 2`` (``d`` = ``base_px``, 40). The
candidate is **feasible** when

1. ``w <= max_opening_px`` (150);
2. every fingertip footprint (a disc of ``finger_radius_px``, tested at its centre and 8
   points on its rim) lies inside the image on free space;
3. closing: walking from the apex to ``c`` and from the base midpoint to ``c`` the first
   occupied pixel belongs to the target object (so the opening is wider than the object along
   that line and the fingers meet it); walking from each base corner by ``w / 2`` along ``u``
   meets no other object before the target (a base finger beside a short object may meet
   nothing).

The gripper is a :class:`sgdn.gripper.GripperPixels` (its size in image pixels; by default
the paper's, :data:`sgdn.gripper.PAPER_GRIPPER`).

Occupancy maps are ``int32 [H, W]`` indexed ``[row, col]``: 0 = free, ``k > 0`` = object ``k``,
``-1`` = an obstacle that is not an object (wall, clutter). Directions where the two-finger side
has no room but the single finger fits become one-directional labels: the case the
three-finger representation exists for.
"""

from __future__ import annotations

import math

import numpy as np

from sgdn.data.labels import LabelBuilder
from sgdn.data.sample import GraspLabel
from sgdn.geometry import TWO_PI, circular_difference, direction, normal, wrap_angle
from sgdn.gripper import PAPER_GRIPPER, GripperPixels

OBSTACLE = -1


_RIM = np.array([[math.cos(a), math.sin(a)] for a in np.arange(8) * math.pi / 4])
_PATH_STEPS = 80  # samples per closing path (<= 1 px apart for openings up to 150 px)


def _lookup(occupancy: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Occupancy at ``(..., 2)`` points ``(x, y)``; outside the image counts as OBSTACLE."""
    height, width = occupancy.shape
    cols = np.rint(points[..., 0]).astype(np.int64)
    rows = np.rint(points[..., 1]).astype(np.int64)
    inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    out = np.full(cols.shape, OBSTACLE, np.int32)
    out[inside] = occupancy[rows[inside], cols[inside]]
    return out


def _first_hit(occupancy: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Id of the first occupied pixel on each segment ``start -> end`` (``(N, 2)``); 0 if none."""
    t = np.linspace(0.0, 1.0, _PATH_STEPS)[None, :, None]
    points = start[:, None, :] + (end - start)[:, None, :] * t
    ids = _lookup(occupancy, points)
    hit = ids != 0
    first = np.argmax(hit, axis=1)
    return np.where(hit.any(axis=1), ids[np.arange(len(ids)), first], 0)


def feasible_grasps(
    occupancy: np.ndarray,
    target_id: int,
    centers: np.ndarray,
    thetas: np.ndarray,
    openings: np.ndarray,
    gripper: GripperPixels = PAPER_GRIPPER,
) -> np.ndarray:
    """Whether each candidate ``(centers[i], thetas[i], openings[i])`` is feasible (module doc).

    ``centers`` ``(N, 2)`` of ``(x, y)``; ``thetas``, ``openings`` ``(N,)``. Returns bool ``(N,)``.
    """
    centers = np.asarray(centers, np.float64).reshape(-1, 2)
    thetas = np.broadcast_to(np.asarray(thetas, np.float64), (len(centers),))
    openings = np.broadcast_to(np.asarray(openings, np.float64), (len(centers),))
    if len(centers) == 0:
        return np.zeros(0, bool)
    u = direction(thetas)
    n = normal(thetas)  # u turned +90 deg on screen
    half = (openings / 2.0)[:, None]
    apex = centers + u * half
    base_mid = centers - u * half
    corners = [base_mid + n * gripper.base_px / 2.0, base_mid - n * gripper.base_px / 2.0]
    ok = openings <= gripper.max_opening_px
    rim = np.vstack([[0.0, 0.0], _RIM * gripper.finger_radius_px])  # (9, 2)
    for tip in [apex, *corners]:
        ok &= np.all(_lookup(occupancy, tip[:, None, :] + rim[None]) == 0, axis=1)
    ok &= _first_hit(occupancy, apex, centers) == target_id
    ok &= _first_hit(occupancy, base_mid, centers) == target_id
    for corner in corners:
        hit = _first_hit(occupancy, corner, corner + u * half)
        ok &= (hit == 0) | (hit == target_id)
    return ok


def spread_directions(thetas: np.ndarray, k: int = 4) -> list[float]:
    """Up to ``k`` of the directions ``thetas`` spread over them (farthest-point sampling on
    the circle, starting from the first), so every direction lies close to a chosen one."""
    thetas = np.asarray(thetas, np.float64).reshape(-1)
    if thetas.size <= k:
        return [float(t) for t in thetas]
    chosen = [0]
    dist = circular_difference(thetas, thetas[0])
    while len(chosen) < k:
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, circular_difference(thetas, thetas[nxt]))
    return [float(thetas[i]) for i in sorted(chosen)]


def disc_offsets(radius: float) -> np.ndarray:
    """Integer ``(dx, dy)`` offsets within ``radius`` pixels (the label footprint of a centre)."""
    r = int(math.ceil(radius))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    keep = dx**2 + dy**2 <= radius**2 + 1e-9
    return np.stack([dx[keep], dy[keep]], axis=1)


def footprint_pixels(centers: np.ndarray, radius: float, shape) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, cols)`` of the pixels within ``radius`` of the ``(N, 2)`` centres, in the image."""
    centers = np.asarray(centers, np.float64).reshape(-1, 2)
    pts = np.rint(centers)[:, None, :] + disc_offsets(radius)[None]
    pts = pts.reshape(-1, 2).astype(np.int64)
    inside = (pts[:, 0] >= 0) & (pts[:, 0] < shape[1]) & (pts[:, 1] >= 0) & (pts[:, 1] < shape[0])
    return pts[inside, 1], pts[inside, 0]


class GraspLabelAccumulator:
    """Collects feasible grasps into a triangle label and directional ground-truth rectangles."""

    def __init__(self, shape, label_radius_px: float, base_px: float) -> None:
        self.shape = tuple(int(v) for v in shape)
        self.builder = LabelBuilder(self.shape)
        self.label_radius_px = label_radius_px
        self.base_px = base_px
        self.rectangles: list[np.ndarray] = []

    def add_directions(self, centers, thetas_by_center: list[list[float]], opening: float):
        """Label pixels around each centre with its feasible directions (empty: not a grasp)."""
        groups: dict[tuple[float, ...], list[np.ndarray]] = {}
        for center, thetas in zip(np.asarray(centers), thetas_by_center, strict=True):
            if thetas:
                groups.setdefault(tuple(thetas), []).append(center)
        for thetas, group in groups.items():
            rows, cols = footprint_pixels(np.array(group), self.label_radius_px, self.shape)
            self.builder.add(rows, cols, list(thetas), opening)

    def add_any_angle(self, centers, opening: float) -> None:
        rows, cols = footprint_pixels(np.asarray(centers), self.label_radius_px, self.shape)
        self.builder.add(rows, cols, None, opening)

    def add_rectangles(self, centers, thetas, opening: float) -> None:
        """Directional ground-truth rectangles ``[x, y, theta, opening, base]``."""
        for (x, y), theta in zip(np.asarray(centers).reshape(-1, 2), thetas, strict=True):
            self.rectangles.append(
                np.array([x, y, wrap_angle(float(theta)), opening, self.base_px])
            )

    def finish(self) -> tuple[GraspLabel, np.ndarray]:
        rects = np.stack(self.rectangles) if self.rectangles else np.zeros((0, 5))
        return self.builder.finish(), rects


def refine_rectangles(
    rectangles: np.ndarray,
    occupancy: np.ndarray,
    gripper: GripperPixels = PAPER_GRIPPER,
) -> np.ndarray:
    """Directional rectangles from symmetric ones: keep ``theta`` and/or ``theta + pi`` where
    the three-finger grasp is feasible on ``occupancy`` (the target is the object under the
    rectangle centre). Returns ``(M, 5)`` with angles in ``[0, 2*pi)``; jaw becomes ``base_px``.
    """
    rects = np.asarray(rectangles, np.float64).reshape(-1, 5)
    out = []
    for x, y, angle, opening, _jaw in rects:
        target = int(_lookup(occupancy, np.array([x, y]))[()])
        if target <= 0:
            continue
        for theta in (angle, angle + math.pi):
            if feasible_grasps(occupancy, target, [[x, y]], [theta], [opening], gripper)[0]:
                out.append([x, y, wrap_angle(float(theta)), opening, gripper.base_px])
    return np.array(out, np.float64).reshape(-1, 5)


def occupancy_from(mask: np.ndarray | None, depth: np.ndarray | None, min_height_m: float = 0.005):
    """Occupancy map from an object mask (ids, or 255 for one object) and/or depth.

    Depth pixels nearer to the camera than the table by ``min_height_m`` and outside the mask
    become OBSTACLE; with no mask, depth blobs become object 1. The table is the surface fitted
    to the depth off the mask (a tilted camera, as in Jacquard, sees a depth ramp; a flat
    table gives the median depth); raised pixels within 2 px of the mask are its edge.
    """
    if mask is None and depth is None:
        raise ValueError("the geometric labeller needs a mask or a depth map")
    if mask is not None:
        occupancy = np.asarray(mask).astype(np.int32)
        if occupancy.max() == 255 and len(np.unique(occupancy)) == 2:
            occupancy = (occupancy > 0).astype(np.int32)
    else:
        occupancy = np.zeros(depth.shape, np.int32)
    if depth is not None:
        finite = np.isfinite(depth) & (depth > 0)
        if finite.any():
            background = finite if mask is None else finite & (occupancy == 0)
            table = _table_plane(depth, background if background.any() else finite)
            raised = finite & (depth < table - min_height_m)
            if mask is not None:  # the mask's 2 px rim is the object's edge, not an obstacle
                import cv2

                rim = cv2.dilate((occupancy > 0).astype(np.uint8), np.ones((5, 5), np.uint8))
                raised &= rim == 0
            occupancy[raised & (occupancy == 0)] = 1 if mask is None else OBSTACLE
    return occupancy


def _table_plane(depth: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Depth of the table surface fitted to ``depth[table]``, at every pixel: a quadratic in
    (col, row), so that a tilted camera's ramp and a range map's bowl (Cornell's depth is the
    Euclidean range, which grows off the optical axis) both fit; a plane was off by
    centimetres on Cornell and raised half of every photo above the table. Fitted three times,
    each dropping pixels more than 3 median deviations off the last fit."""
    rows, cols = np.nonzero(table)
    step = max(1, rows.size // 20000)
    rows, cols = rows[::step], cols[::step]
    values = depth[rows, cols].astype(np.float64)
    design = _surface_terms(cols, rows, depth.shape)
    keep = np.ones(values.size, bool)
    for _ in range(3):
        coef = np.linalg.lstsq(design[keep], values[keep], rcond=None)[0]
        residual = np.abs(design @ coef - values)
        keep = residual <= 3 * np.median(residual[keep]) + 1e-6
    grid_r, grid_c = np.indices(depth.shape)
    return _surface_terms(grid_c, grid_r, depth.shape) @ coef


def _surface_terms(cols: np.ndarray, rows: np.ndarray, shape) -> np.ndarray:
    """``(..., 6)`` terms ``c^2, r^2, c*r, c, r, 1`` of pixel coordinates scaled to [-0.5, 0.5]."""
    c = np.asarray(cols, np.float64) / shape[1] - 0.5
    r = np.asarray(rows, np.float64) / shape[0] - 0.5
    return np.stack([c * c, r * r, c * r, c, r, np.ones_like(c)], axis=-1)


def label_from_mask(
    mask: np.ndarray | None,
    depth: np.ndarray | None = None,
    gripper: GripperPixels = PAPER_GRIPPER,
    num_directions: int = 36,
    stride_px: int = 3,
    label_radius_px: float = 1.5,
    width_tolerance: float = 0.15,
) -> tuple[GraspLabel, np.ndarray]:
    """Triangle label and directional rectangles of a scene from its mask (and depth).

    For every object, candidate centres are the pixels of its medial axis (skeleton, every
    ``stride_px``-th); at each, ``num_directions`` directions are tried with opening = the
    object's chord through the centre along the direction + ``2 * clearance_px``. Directions
    whose chord is within ``width_tolerance`` of the thinnest chord at that centre (the grasp
    closes across the thin part) and that are :func:`feasible_grasps` are labelled.
    """
    from skimage.morphology import skeletonize

    occupancy = occupancy_from(mask, depth)
    acc = GraspLabelAccumulator(occupancy.shape, label_radius_px, gripper.base_px)
    thetas = np.arange(num_directions) * (TWO_PI / num_directions)
    for target in [int(i) for i in np.unique(occupancy) if i > 0]:
        skeleton = skeletonize(occupancy == target)
        rows, cols = np.nonzero(skeleton)
        if rows.size == 0:
            continue
        centers = np.stack([cols, rows], axis=1)[::stride_px].astype(np.float64)
        chords = _chords(occupancy == target, centers, thetas, gripper.max_opening_px)
        openings = chords + 2 * gripper.clearance_px
        thin = chords <= chords.min(axis=1, keepdims=True) * (1 + width_tolerance) + 1.0
        c_rep = np.repeat(centers, num_directions, axis=0)
        ok = feasible_grasps(
            occupancy, target, c_rep, np.tile(thetas, len(centers)), openings.reshape(-1), gripper
        ).reshape(len(centers), num_directions)
        ok &= thin
        for k, center in enumerate(centers):
            chosen = np.nonzero(ok[k])[0]
            if chosen.size == 0:
                continue
            width = float(openings[k, chosen].mean())
            if chosen.size == num_directions:
                acc.add_any_angle(center[None], width)
            else:
                acc.add_directions(center[None], [spread_directions(thetas[chosen])], width)
            acc.add_rectangles(np.repeat(center[None], chosen.size, 0), thetas[chosen], width)
    return acc.finish()


def _chords(inside: np.ndarray, centers: np.ndarray, thetas: np.ndarray, reach: float):
    """Extent ``(N, K)`` in pixels of the object ``inside`` along each line through a centre."""
    steps = np.arange(-reach / 2, reach / 2 + 1.0, 1.0)
    u = direction(thetas)  # (K, 2)
    pts = centers[:, None, None, :] + u[None, :, None, :] * steps[None, None, :, None]
    occ = _lookup(inside.astype(np.int32), pts) > 0  # (N, K, T)
    # contiguous run through the centre: walk outwards until the first free sample
    mid = len(steps) // 2
    fwd = np.cumprod(occ[..., mid:], axis=2).sum(axis=2)
    bwd = np.cumprod(occ[..., : mid + 1][..., ::-1], axis=2).sum(axis=2)
    return np.maximum(fwd + bwd - 1, 0).astype(np.float64)
