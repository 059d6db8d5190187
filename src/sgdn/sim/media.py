"""Pictures of trials: videos of a few trials and a contact sheet of detections with outcomes.

Frames are RGB ``uint8``. Videos are MP4 when ``imageio-ffmpeg`` is installed (it is a
dependency of sgdn), else GIF. In the contact sheet each tile is the observed top view with
the proposed triangle (:func:`sgdn.detect.drawing.draw_grasps`: apex red, base blue) and a
caption: green ``ok`` for a success, red the failure reason.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sgdn.detect.drawing import draw_grasps, save_png
from sgdn.extras import require
from sgdn.geometry import TriangleGrasp
from sgdn.sim.scene import TOP_CAMERA, VIEW_CAMERA
from sgdn.sim.world import World

VIDEO_FPS = 25
FRAME_SIZE = (240, 320)  # rows, columns of the oblique view
SHORT_REASONS = {
    "no grasp detected": "no grasp",
    "collision on approach": "collision",
    "nothing between the fingers": "empty",
    "slip during lift": "slip",
}


class FrameRecorder:
    """Collects, each time it is called, the oblique view beside the top view (gripper shown)."""

    def __init__(self) -> None:
        self.frames: list[np.ndarray] = []

    def __call__(self, world: World) -> None:
        import cv2

        view = world.frame(VIEW_CAMERA, FRAME_SIZE)
        top = world.frame(TOP_CAMERA, (world.settings.camera.image_size,) * 2)
        top = cv2.resize(top, (FRAME_SIZE[0], FRAME_SIZE[0]), interpolation=cv2.INTER_NEAREST)
        self.frames.append(np.concatenate([view, top], axis=1))


def frame_interval(timestep_s: float) -> int:
    """Physics steps between video frames for :data:`VIDEO_FPS` in simulated time."""
    return max(1, round(1.0 / (VIDEO_FPS * timestep_s)))


def write_video(frames: list[np.ndarray], stem: str | Path) -> Path:
    """``stem.mp4`` (``stem.gif`` without ffmpeg) of ``frames``; the path written."""
    imageio = require("sim", "imageio.v2")

    if not frames:
        raise ValueError(f"no frames to write for {stem}")
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    try:
        import imageio_ffmpeg  # noqa: F401  (the MP4 writer's backend)

        path = stem.with_suffix(".mp4")
        imageio.mimwrite(path, frames, fps=VIDEO_FPS, macro_block_size=8)
    except ImportError:
        path = stem.with_suffix(".gif")
        imageio.mimwrite(path, frames, duration=1000 / VIDEO_FPS, loop=0)
    return path


def _tile(rgb: np.ndarray, record: dict, zoom: float) -> np.ndarray:
    import cv2

    grasps = [TriangleGrasp.from_dict(record["grasp"])] if record["grasp"] else []
    tile = draw_grasps(rgb, grasps, zoom=zoom)
    ok = record["outcome"] == "success"
    caption = "ok" if ok else SHORT_REASONS.get(record["reason"], record["reason"])
    colour = (40, 220, 60) if ok else (240, 50, 50)
    cv2.rectangle(tile, (0, 0), (tile.shape[1] - 1, 15), (0, 0, 0), -1)
    text = f"#{record['index']} {record['object_kind']}: {caption}"
    cv2.putText(tile, text, (3, 11), cv2.FONT_HERSHEY_SIMPLEX, 0.38, colour, 1, cv2.LINE_AA)
    return tile


def contact_sheet(images: list[np.ndarray], records: list[dict], columns: int = 8) -> np.ndarray:
    """A grid of :func:`_tile` pictures, one per trial, in record order."""
    if len(images) != len(records) or not images:
        raise ValueError("a contact sheet needs one image per trial record, and at least one")
    zoom = max(1.0, 192 / images[0].shape[0])
    tiles = [_tile(rgb, record, zoom) for rgb, record in zip(images, records, strict=True)]
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (-len(tiles) % columns)
    rows = [np.concatenate(tiles[i : i + columns], axis=1) for i in range(0, len(tiles), columns)]
    return np.concatenate(rows, axis=0)


def write_contact_sheet(path: str | Path, images: list[np.ndarray], records: list[dict]) -> Path:
    return save_png(path, contact_sheet(images, records))
