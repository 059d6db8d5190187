"""Pictures of grasps: triangles over the image, the network's maps beside it.

Colours (RGB): the single-finger apex and its edges in red, the two-finger base in blue, the
best grasp drawn thicker with a yellow outline, ground-truth rectangles in green. Coordinates
are original-image pixels (``x`` = column, ``y`` = row).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sgdn.geometry import TriangleGrasp, rectangle_corners_array
from sgdn.io import atomic_write

APEX_RGB = (230, 40, 40)  # single finger
BASE_RGB = (40, 90, 240)  # two fingers
BEST_RGB = (255, 220, 0)
TRUTH_RGB = (40, 200, 60)


def _pt(p) -> tuple[int, int]:
    return int(round(float(p[0]))), int(round(float(p[1])))


def draw_triangle(canvas: np.ndarray, grasp: TriangleGrasp, best: bool = False) -> None:
    """Draw one triangle in place on an RGB ``uint8 [H, W, 3]`` canvas."""
    import cv2

    apex = _pt(grasp.apex)
    left, right = (_pt(p) for p in grasp.base_corners)
    thickness = 2 if best else 1
    if best:
        outline = np.array([apex, left, right], np.int32)
        cv2.polylines(canvas, [outline], True, BEST_RGB, thickness + 3, cv2.LINE_AA)
    cv2.line(canvas, apex, left, APEX_RGB, thickness, cv2.LINE_AA)
    cv2.line(canvas, apex, right, APEX_RGB, thickness, cv2.LINE_AA)
    cv2.line(canvas, left, right, BASE_RGB, thickness + 1, cv2.LINE_AA)
    cv2.circle(canvas, apex, 2 + thickness, APEX_RGB, -1, cv2.LINE_AA)
    for p in (left, right):
        cv2.circle(canvas, p, 2 + thickness, BASE_RGB, -1, cv2.LINE_AA)


def draw_rectangles(canvas: np.ndarray, rectangles: np.ndarray, color=TRUTH_RGB) -> None:
    """Draw ``(N, 5)`` rectangles ``[x, y, angle, opening, jaw]`` in place."""
    import cv2

    for corners in rectangle_corners_array(np.asarray(rectangles).reshape(-1, 5)):
        cv2.polylines(canvas, [np.round(corners).astype(np.int32)], True, color, 1, cv2.LINE_AA)


def _zoomed(grasp: TriangleGrasp, zoom: float) -> TriangleGrasp:
    return TriangleGrasp(
        grasp.x * zoom, grasp.y * zoom, grasp.theta, grasp.width * zoom, grasp.base * zoom
    )


def draw_grasps(
    image: np.ndarray,
    grasps: Sequence[TriangleGrasp],
    ground_truth: np.ndarray | None = None,
    zoom: float = 1.0,
) -> np.ndarray:
    """A copy of the RGB image with ground truth (green) and grasps; ``grasps[0]`` highlighted.

    ``zoom`` enlarges the picture (nearest neighbour) before drawing, for small images.
    """
    import cv2

    canvas = np.ascontiguousarray(image.copy())
    if zoom != 1.0:
        size = (int(round(image.shape[1] * zoom)), int(round(image.shape[0] * zoom)))
        canvas = cv2.resize(canvas, size, interpolation=cv2.INTER_NEAREST)
    if ground_truth is not None and len(ground_truth):
        rects = np.asarray(ground_truth, np.float64).reshape(-1, 5).copy()
        rects[:, [0, 1, 3, 4]] *= zoom
        draw_rectangles(canvas, rects)
    grasps = [_zoomed(g, zoom) for g in grasps]
    for grasp in grasps[1:][::-1]:
        draw_triangle(canvas, grasp)
    if grasps:
        draw_triangle(canvas, grasps[0], best=True)
    return canvas


def colorize(values: np.ndarray, low: float, high: float, cmap: str = "viridis") -> np.ndarray:
    """RGB ``uint8`` picture of a float map scaled from ``[low, high]``."""
    import cv2

    scaled = np.clip((np.asarray(values, np.float64) - low) / max(high - low, 1e-12), 0, 1)
    codes = {"viridis": cv2.COLORMAP_VIRIDIS, "hsv": cv2.COLORMAP_HSV, "magma": cv2.COLORMAP_MAGMA}
    bgr = cv2.applyColorMap((scaled * 255).astype(np.uint8), codes[cmap])
    return bgr[:, :, ::-1].copy()


def render_maps(maps: dict[str, np.ndarray], height: int) -> np.ndarray:
    """Confidence (0-1), angle (0-2pi, cyclic colours) and width (px) maps side by side (angle
    and width dimmed where the grasp probability is <= 0.5), each resized to ``height`` rows and captioned."""
    import cv2

    confidence = maps["confidence"]
    angle = colorize(maps["angle"], 0.0, 2 * np.pi, "hsv")
    angle[confidence <= 0.5] //= 4
    width_max = max(float(maps["width"].max()), 1.0)
    width = colorize(maps["width"], 0.0, width_max, "magma")
    width[confidence <= 0.5] //= 4
    panels = [
        ("confidence", colorize(confidence, 0.0, 1.0)),
        ("angle", angle),
        (f"width 0-{width_max:.0f}px", width),
    ]
    out = []
    for caption, panel in panels:
        side = int(round(panel.shape[1] * height / panel.shape[0]))
        panel = cv2.resize(panel, (side, height), interpolation=cv2.INTER_NEAREST)
        cv2.putText(panel, caption, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
        out.append(panel)
    return np.concatenate(out, axis=1)


def overlay_panel(
    image: np.ndarray,
    grasps: Sequence[TriangleGrasp],
    maps: dict[str, np.ndarray] | None = None,
    ground_truth: np.ndarray | None = None,
    zoom: float = 1.0,
) -> np.ndarray:
    """The drawn image, with the network's maps beside it when given (see :func:`draw_grasps`
    for ``zoom``)."""
    drawn = draw_grasps(image, grasps, ground_truth, zoom)
    if maps is None:
        return drawn
    return np.concatenate([drawn, render_maps(maps, drawn.shape[0])], axis=1)


def save_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an RGB ``uint8`` image as PNG, atomically."""
    import cv2

    ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]))
    if not ok:
        raise ValueError(f"could not encode a {rgb.shape} image as PNG for {path}")
    return atomic_write(path, lambda f: f.write(data.tobytes()))
