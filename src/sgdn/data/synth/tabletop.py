"""Drawing the ``"tabletop"`` style: domain-randomised to look like real tabletop photos
(:class:`sgdn.data.synth.config.SynthConfig`'s ``style``). Only what is drawn changes, never
what the labeller sees."""

from __future__ import annotations

import math

import numpy as np

from sgdn.data.synth.config import SynthConfig
from sgdn.data.synth.shapes import draw_parts
from sgdn.geometry import TWO_PI


def texture(rng: np.random.Generator, size: int, strength: float) -> np.ndarray:
    """``float32 [size, size]`` zero-mean texture: smooth blotches, fine grain, and stripes
    (wood, fabric, print) for half of the draws; about ``strength`` grey levels."""
    import cv2

    cells = int(rng.integers(3, 12))
    coarse = rng.normal(0, 1, (cells, cells)).astype(np.float32)
    tex = cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC)
    grain = rng.normal(0, 0.5, (size // 2, size // 2)).astype(np.float32)
    tex += cv2.resize(grain, (size, size), interpolation=cv2.INTER_LINEAR)
    if rng.random() < 0.5:
        angle, period = rng.uniform(0, math.pi), rng.uniform(3, 20)
        cols, rows = np.meshgrid(np.arange(size), np.arange(size))
        phase = (cols * math.cos(angle) + rows * math.sin(angle)) * TWO_PI / period
        tex += np.sin(phase).astype(np.float32)
    return tex * np.float32(strength)


def _tabletop_region(cfg: SynthConfig, rng, occupancy) -> np.ndarray:
    """``bool [H, W]`` table: a rotated rectangle holding every object with a margin, the floor
    outside it (some scenes are all table)."""
    import cv2

    size = cfg.image_size
    if rng.random() < 0.3 or not occupancy.any():
        return np.ones((size, size), bool)
    rows, cols = np.nonzero(occupancy)
    points = np.stack([cols, rows], axis=1).astype(np.float32)
    (cx, cy), (w, h), angle = cv2.minAreaRect(points)
    angle += float(rng.uniform(-15, 15))
    w, h = (
        max(w, h) * 1.5 + rng.uniform(20, 160) * cfg.scale,
        max(w, h) * 1.5 + rng.uniform(20, 160) * cfg.scale,
    )
    shift = rng.uniform(-0.25, 0.25, 2) * size
    box = cv2.boxPoints(((cx + shift[0], cy + shift[1]), (w, h), angle))
    table = np.zeros((size, size), np.uint8)
    cv2.fillConvexPoly(table, np.rint(box).astype(np.int32), 1)
    return (table > 0) | (occupancy != 0)


def render_tabletop(cfg: SynthConfig, rng, objects, walls, occupancy):
    """Domain-randomised rendering (``style="tabletop"``, :class:`SynthConfig`)."""
    import cv2

    size = cfg.image_size
    table = _tabletop_region(cfg, rng, occupancy)
    bright = rng.random() < 0.5  # white tables as in Cornell, or any colour
    table_colour = rng.uniform(190, 250, 3) if bright else rng.uniform(40, 230, 3)
    floor_colour = rng.uniform(20, 110, 3)
    img = np.where(table[..., None], table_colour, floor_colour).astype(np.float32)
    img += (texture(rng, size, rng.uniform(2, 14)) * np.where(table, 1.0, 2.0))[..., None]
    for _ in range(int(rng.integers(0, 4))):  # flat distractors: paper, stickers, stains
        stamp = np.zeros((size, size), np.uint8)
        centre = tuple(int(v) for v in rng.uniform(0, size, 2))
        axes = tuple(int(v) for v in rng.uniform(5, 40, 2) * cfg.scale)
        cv2.ellipse(stamp, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        flat = (stamp > 0) & table & (occupancy == 0)
        img[flat] = img[flat] * 0.5 + rng.uniform(0, 255, 3) * 0.5
    depth = np.where(table, cfg.camera_height_m, cfg.camera_height_m + 0.3).astype(np.float32)
    shade = np.zeros((size, size), np.float32)
    offset = tuple(rng.uniform(-6, 6, 2) * cfg.scale)
    for _, _, parts in objects:
        draw_parts(shade, parts, offset, 1.0)
    for x0, y0, x1, y1 in walls:
        shade[y0:y1, x0:x1] = 1.0
    sigma = float(rng.uniform(1, 6) * cfg.scale)
    shade = cv2.GaussianBlur(shade, (0, 0), sigma)
    img *= (1.0 - float(rng.uniform(0.15, 0.45)) * shade)[..., None]
    for x0, y0, x1, y1 in walls:
        img[y0:y1, x0:x1] = rng.uniform(120, 240, 3) + texture(rng, size, 6)[y0:y1, x0:x1, None]
        depth[y0:y1, x0:x1] = cfg.camera_height_m - 0.12
    for obj_id, _, _parts in objects:
        inside = occupancy == obj_id
        colours = rng.uniform(0, 255, (2, 3)).astype(np.float32)
        mix = np.clip(texture(rng, size, 1.0)[inside] * rng.uniform(0.2, 1.5) + 0.5, 0, 1)
        img[inside] = colours[0] * (1 - mix[:, None]) + colours[1] * mix[:, None]
        depth[inside] = cfg.camera_height_m - rng.uniform(0.02, 0.08)
    ramp = np.linspace(-1, 1, size, dtype=np.float32)
    gx, gy = rng.uniform(-0.35, 0.35, 2)
    vignette = 1 - rng.uniform(0, 0.3) * (ramp[None, :] ** 2 + ramp[:, None] ** 2) / 2
    img *= ((1 + gx * ramp[None, :] + gy * ramp[:, None]) * vignette).clip(0.3, 1.7)[..., None]
    img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.3, 1.5)))
    img += rng.normal(0, rng.uniform(1, 8), img.shape).astype(np.float32)
    depth += rng.normal(0, 0.001, depth.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8), depth
