"""Where a synthetic scene's walls and objects go (:func:`layout_scene`), in pixels."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sgdn.data.labeller import OBSTACLE
from sgdn.data.synth.config import SynthConfig
from sgdn.data.synth.shapes import draw_parts, extent, make_object


def _walls(cfg: SynthConfig, rng: np.random.Generator, occupancy: np.ndarray) -> list[tuple]:
    """Walls along borders: (x0, y0, x1, y1) boxes marked OBSTACLE in ``occupancy``."""
    size = cfg.image_size
    out = []
    if rng.random() < cfg.wall_prob:
        side = int(rng.integers(4))
        t = int(rng.uniform(14, 26) * cfg.scale)
        box = [
            (0, 0, t, size),
            (size - t, 0, size, size),
            (0, 0, size, t),
            (0, size - t, size, size),
        ][side]
        occupancy[box[1] : box[3], box[0] : box[2]] = OBSTACLE
        out.append(box)
    return out


def _place_objects(cfg: SynthConfig, rng: np.random.Generator, occupancy: np.ndarray):
    """Objects as (id, kind, parts in image coordinates); ``occupancy`` gets their ids."""
    import cv2

    size = cfg.image_size
    gap = max(1, int(round(cfg.min_gap_px * cfg.scale)))
    kernel = np.ones((2 * gap + 1, 2 * gap + 1), np.uint8)
    objects = []
    count = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    size_factor = float(rng.uniform(0.45, 1.0)) if cfg.style == "tabletop" else 1.0
    for obj_id in range(1, count + 1):
        kind = str(rng.choice(cfg.object_types))
        for _attempt in range(25):
            parts = make_object(kind, rng, cfg.scale * size_factor)
            reach = extent(parts)
            lo, hi = reach + 2, size - reach - 2
            if lo >= hi:
                continue
            x, y = rng.uniform(lo, hi, 2)
            if rng.random() < cfg.near_prob:
                x, y = _pushed(occupancy, parts, x, y, lo, hi, gap, rng)
            canvas = np.zeros_like(occupancy, dtype=np.uint8)
            draw_parts(canvas, parts, (x, y), 1)
            grown = cv2.dilate((occupancy != 0).astype(np.uint8), kernel)
            if np.any(canvas & grown):
                continue
            occupancy[canvas > 0] = obj_id
            placed = [replace(p, x=p.x + x, y=p.y + y) for p in parts]
            objects.append((obj_id, kind, placed))
            break
    return objects


def _pushed(occupancy, parts, x, y, lo, hi, gap, rng):
    """Slide the object from (x, y) towards the nearest occupied pixel until just short of it."""
    occupied = np.argwhere(occupancy != 0)
    if occupied.size == 0:
        return x, y
    pick = occupied[np.argmin(((occupied - [y, x]) ** 2).sum(axis=1))]
    heading = np.array([pick[1] - x, pick[0] - y], np.float64)
    dist = float(np.hypot(*heading))
    if dist < 1:
        return x, y
    heading /= dist
    canvas = np.zeros_like(occupancy, dtype=np.uint8)
    best = (x, y)
    for step in np.arange(0, dist, 2.0):
        cx, cy = x + heading[0] * step, y + heading[1] * step
        if not (lo <= cx <= hi and lo <= cy <= hi):
            break
        canvas[:] = 0
        draw_parts(canvas, parts, (cx, cy), 1)
        grown = np.zeros_like(canvas)
        grown[occupancy != 0] = 1
        if np.any(canvas[grown > 0]):
            break
        best = (cx, cy)
    # back off by the gap plus a random few pixels, so near but not always touching
    back = gap + float(rng.uniform(0, 6))
    return best[0] - heading[0] * back, best[1] - heading[1] * back


def layout_scene(cfg: SynthConfig, rng: np.random.Generator):
    """Where a scene's walls and objects go, in pixels (``x`` = column, ``y`` = row).

    Returns ``(walls, objects, occupancy)``: walls as ``(x0, y0, x1, y1)`` boxes along the
    border, objects as ``(id, kind, parts)`` with :data:`Part` lists in image coordinates, and
    the ``int32 [H, W]`` occupancy map (0 free, object ids, ``OBSTACLE`` for walls). Draws from
    ``rng`` exactly as :func:`generate_scene` does, so other renderers (``sgdn.sim``) can build
    the same layouts.
    """
    size = cfg.image_size
    occupancy = np.zeros((size, size), np.int32)
    walls = _walls(cfg, rng, occupancy)
    objects = _place_objects(cfg, rng, occupancy)
    return walls, objects, occupancy
