"""Openings that clear the object: a grasp's width made at least the object's cross-section.

A gripper that closes along ``theta`` must open wider than the object it closes on, or a
finger lands on it. The width head learns openings from the labelled objects only; on an
object of another size it can be far too narrow (0 to 76 px against 28 to 176 px on held-out
Jacquard objects). Where there is depth, the object under a grasp is known without a label:
the pixels above the table plane (:func:`sgdn.data.crops.depth_foreground`). So
:func:`clear_object` widens each grasp to at least that foreground's extent along its closing
line through the grasp centre (:func:`cross_section`), and leaves it as it is when its centre
is not on the foreground or there is no usable depth.

Conventions: pixels ``(x, y)`` = (column, row); ``theta`` is the direction of the triangle's
height (counter-clockwise on screen, so a step along it is ``(cos theta, -sin theta)``); widths
are pixels of the same image as the mask.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from sgdn.data.crops import TableForeground, table_foreground
from sgdn.geometry import TriangleGrasp

OPENINGS = ("depth", "network")
"""``"depth"``: the network's width, widened to clear the object where depth shows it
(:func:`clear_object`); ``"network"``: the width head's output alone (the paper)."""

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
    if depth is None or not grasps:
        return grasps
    depth = np.asarray(depth, np.float32)
    if image_size is not None and tuple(depth.shape[:2]) != tuple(image_size[:2]):
        raise ValueError(
            f"depth map shape {depth.shape} does not match the image {tuple(image_size[:2])}"
        )
    if foreground is None or foreground.shape != depth.shape[:2]:
        foreground = table_foreground(depth)
    if foreground is None:
        return grasps
    mask = foreground.full()
    widened = []
    for grasp in grasps:
        extent = cross_section(mask, grasp.x, grasp.y, grasp.theta)
        widened.append(replace(grasp, width=extent) if extent > grasp.width else grasp)
    return widened
