"""Openings that clear the object: a grasp's width made at least the object's cross-section.

A gripper that closes along ``theta`` must open wider than the object it closes on, or a
finger lands on it. The width head learns openings from the labelled objects only; on an
object of another size it can be far too narrow (0 to 76 px against 28 to 176 px on held-out
Jacquard objects). Where there is depth, the object under a grasp is known without a label:
the pixels above the table plane (:func:`sgdn.data.crops.depth_foreground`). So
:func:`clear_object` widens each grasp to at least that foreground's extent along its closing
line through the grasp centre (:func:`cross_section`), and leaves it as it is when its centre
is not on the foreground or there is no usable depth.

The centre line is the apex finger's; the two base fingers close on lines ``d / 2`` to either
side of it, where a box turned to the closing line or an L is wider than through the centre.
:func:`clear_fingers` (``opening="fingers"``, the default) also widens a grasp with a
fingertip on the foreground (each a disc of :data:`FINGER_FRACTION` of the base), by whole
pixels, until all three fingertips land off it and off everything else above the table (walls
included), within :func:`widening_limit`; where no such width exists (a fingertip on a wall,
say) the centre-line width stays.

Conventions: pixels ``(x, y)`` = (column, row); ``theta`` is the direction of the triangle's
height (counter-clockwise on screen, so a step along it is ``(cos theta, -sin theta)``); widths
are pixels of the same image as the mask.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from sgdn.config import OPENINGS, DetectConfig
from sgdn.data.crops import TableForeground, table_foreground
from sgdn.geometry import TriangleGrasp, direction, normal

# The openings (sgdn.config.OPENINGS): "depth": the network's width, widened to clear the object
# along the closing line where depth shows it (clear_object); "fingers": that, then widened until
# every fingertip lands off the object (clear_fingers); "network": the width head's alone (paper)
__all__ = ["DEFAULT_OPENING", "OPENINGS", "clear_fingers", "clear_object", "fingers_clear"]

DEFAULT_OPENING = DetectConfig.opening
"""The default ``detect.opening`` of the detector, the commands and the service."""

FINGER_FRACTION = 0.1
"""A fingertip's footprint radius as a fraction of the base ``d`` (the simulated gripper's
8 mm fingers on a 5 cm base are 0.08)."""

GAP_PX = 3
"""Foreground gaps up to this many pixels along the line (depth holes, edges) do not end it."""


def _run_length(on: np.ndarray, gap: int) -> int:
    """Steps from the start of ``on`` (``bool [N]``, step 1 first) to the last foreground
    pixel before a gap of more than ``gap`` background pixels (0: none)."""
    last, miss = 0, 0
    for step, value in enumerate(on, start=1):
        if value:
            last, miss = step, 0
        else:
            miss += 1
            if miss > gap:
                break
    return last


def cross_section(mask: np.ndarray, x: float, y: float, theta: float, gap: int = GAP_PX) -> float:
    """Length in pixels of the foreground run of ``mask`` (``bool [H, W]``) through ``(x, y)``
    along direction ``theta``: the pixels from one end to the other, both counted (a run of
    ``n`` pixels is ``n``); 0 when ``(x, y)`` is off the mask or outside the image.

    The line is sampled every pixel of its length (each sample rounded to the nearest pixel),
    so the result is a length along the line; gaps up to ``gap`` samples are bridged.
    Examples: a bar 20 pixels long and 5 high, a centre inside it: 20 along it (``theta =
    0``), 5 across it, 7 at 45 degrees (5 * sqrt(2) = 7.07).
    """
    height, width = mask.shape
    col, row = int(round(x)), int(round(y))
    if not (0 <= col < width and 0 <= row < height) or not mask[row, col]:
        return 0.0
    steps = np.arange(1, height + width)
    dx, dy = np.cos(theta), -np.sin(theta)
    ends = []
    for sign in (1.0, -1.0):
        cols = np.rint(x + sign * steps * dx).astype(np.int64)
        rows = np.rint(y + sign * steps * dy).astype(np.int64)
        inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
        stop = int(np.argmin(inside)) if not inside.all() else inside.size
        ends.append(_run_length(mask[rows[:stop], cols[:stop]], gap))
    return float(ends[0] + ends[1] + 1)


def clear_object(
    grasps: Sequence[TriangleGrasp],
    depth: np.ndarray | None,
    image_size=None,
    foreground: TableForeground | None = None,
) -> list[TriangleGrasp]:
    """``grasps`` (pixels of the depth image) with each width at least the cross-section of
    the object under it (module docstring); unchanged without usable depth (no table plane
    found) or where a grasp's centre is not on the object. ``image_size`` ``(height, width)``
    of the image the grasps are in, when given, must be the depth's. ``foreground``: the
    depth's :func:`sgdn.data.crops.table_foreground` when the caller has found it already."""
    grasps = list(grasps)
    found = _to_widen(grasps, depth, image_size, foreground)
    if found is None:
        return grasps
    mask = found.full()
    return [_widen_to_section(mask, grasp) for grasp in grasps]


def _to_widen(grasps: list, depth, image_size, foreground: TableForeground | None):
    """The :class:`TableForeground` that openings are widened on: None without grasps, without
    depth or without a table plane in it (the grasps then stay as they are)."""
    if depth is None or not grasps:
        return None
    return _table_foreground(depth, image_size, foreground)


def _table_foreground(depth, image_size, foreground: TableForeground | None):
    """The depth's :class:`TableForeground` (None: no table plane), sizes checked."""
    depth = np.asarray(depth, np.float32)
    if image_size is not None and tuple(depth.shape[:2]) != tuple(image_size[:2]):
        raise ValueError(
            f"depth map shape {depth.shape} does not match the image {tuple(image_size[:2])}"
        )
    if foreground is None or foreground.shape != depth.shape[:2]:
        foreground = table_foreground(depth)
    return foreground


def _widen_to_section(mask: np.ndarray, grasp: TriangleGrasp) -> TriangleGrasp:
    extent = cross_section(mask, grasp.x, grasp.y, grasp.theta)
    return replace(grasp, width=extent) if extent > grasp.width else grasp


def fingertips(grasp: TriangleGrasp, width: np.ndarray) -> np.ndarray:
    """``(N, 3, 2)`` ``(x, y)`` of the apex finger and the two base fingers of ``grasp`` opened
    to each of ``width`` ``(N,)``: :meth:`TriangleGrasp.vertices` at every width at once (the
    apex ``width / 2`` along ``theta`` from the centre, the base fingers ``width / 2`` back and
    ``d / 2`` to either side)."""
    u, n = direction(grasp.theta), normal(grasp.theta)
    half = np.asarray(width, np.float64).reshape(-1, 1, 1) / 2
    centre = np.array([grasp.x, grasp.y])
    side = np.array([[0.0, 0.0], n * grasp.base / 2, -n * grasp.base / 2])
    along = np.array([1.0, -1.0, -1.0])[:, None] * u
    return centre + along * half + side


def _touches(
    mask: np.ndarray, points: np.ndarray, radius: float, outside: bool = False
) -> np.ndarray:
    """Whether a disc of ``radius`` around each of ``points`` ``(..., 2)`` meets ``mask``
    (sampled at its centre and 8 rim points; a sample outside the image counts as
    ``outside``)."""
    rim = np.arange(8) * (np.pi / 4)
    offsets = np.vstack([[0.0, 0.0], radius * np.column_stack([np.cos(rim), np.sin(rim)])])
    samples = np.rint(points[..., None, :] + offsets).astype(np.int64)
    cols, rows = samples[..., 0], samples[..., 1]
    height, width = mask.shape
    inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    on = np.where(inside, mask[rows.clip(0, height - 1), cols.clip(0, width - 1)], outside)
    return on.any(axis=-1)


def widening_limit(width: float, base: float) -> float:
    """The widest :func:`clear_fingers` opens a grasp whose centre-line width is ``width``:
    twice it plus the base (a base finger on a box's corner clears within that)."""
    return 2.0 * width + base


def clear_fingers(
    grasps: Sequence[TriangleGrasp],
    depth: np.ndarray | None,
    image_size=None,
    foreground: TableForeground | None = None,
) -> list[TriangleGrasp]:
    """:func:`clear_object`, then each grasp with a fingertip (:func:`fingertips`, discs of
    :data:`FINGER_FRACTION` of the base) on the depth's foreground opened by whole pixels to
    the narrowest width at which no fingertip is on anything above the table
    (:meth:`TableForeground.raised`: walls and objects at the image border too) or outside the
    image (unseen, so not known to be free), up to :func:`widening_limit`; where none is clear
    within it the centre-line width stays. Same arguments and no-depth behaviour as
    :func:`clear_object`."""
    grasps = list(grasps)
    found = _to_widen(grasps, depth, image_size, foreground)
    if found is None:
        return grasps
    mask, raised = found.full(), found.raised()
    return [_clear_tips(mask, raised, grasp) for grasp in grasps]


def fingers_clear(
    grasps: Sequence[TriangleGrasp],
    depth: np.ndarray | None,
    image_size=None,
    foreground: TableForeground | None = None,
    clearance_px: float = 0.0,
) -> np.ndarray:
    """``bool (N,)``: whether each grasp's fingertips (as in :func:`clear_fingers`, at the
    grasp's width plus ``clearance_px`` a side: how much wider the gripper opens before it
    closes) land on nothing above the table and inside the image; all True without usable
    depth (nothing is known to be in the way)."""
    grasps = list(grasps)
    found = None if depth is None else _table_foreground(depth, image_size, foreground)
    if found is None or not grasps:
        return np.ones(len(grasps), bool)
    raised = found.raised()

    def clear(grasp: TriangleGrasp) -> bool:
        tips = fingertips(grasp, [grasp.width + 2 * clearance_px])
        return not _touches(raised, tips, _tip_radius(grasp), outside=True).any()

    return np.array([clear(grasp) for grasp in grasps], bool)


def _tip_radius(grasp: TriangleGrasp) -> float:
    """A fingertip's footprint radius in pixels (:data:`FINGER_FRACTION` of the base)."""
    return FINGER_FRACTION * grasp.base


def _clear_tips(mask: np.ndarray, raised: np.ndarray, grasp: TriangleGrasp) -> TriangleGrasp:
    """One grasp of :func:`clear_fingers`: ``mask`` the object foreground (the centre line's
    cross-section), ``raised`` everything above the table (where no fingertip may land)."""
    grasp = _widen_to_section(mask, grasp)
    radius = _tip_radius(grasp)
    if not _touches(mask, fingertips(grasp, [grasp.width]), radius).any():
        return grasp  # no fingertip on the object: nothing to clear
    widths = grasp.width + np.arange(widening_limit(grasp.width, grasp.base) - grasp.width + 1)
    free = ~_touches(raised, fingertips(grasp, widths), radius, outside=True).any(axis=1)
    return replace(grasp, width=float(widths[np.argmax(free)])) if free.any() else grasp
